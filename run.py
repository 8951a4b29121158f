"""Vectorize an image from the checkout: ``python run.py [key=value ...]``, the same as the
installed ``layervec`` command (``layervec/app.py``)."""
import sys

from layervec.app import cli

if __name__ == "__main__":
    sys.exit(cli())
