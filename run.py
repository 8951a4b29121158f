"""Vectorize an image from the checkout: ``python run.py [key=value ...]``, the same as the
installed ``layervec`` command (``layervec/app.py``)."""
import sys

from layervec.app import *  # noqa: F401,F403  (the tests and benchmarks use run.execute and friends)
from layervec.app import _images_in, _sweep_jobs, cli  # noqa: F401

if __name__ == "__main__":
    sys.exit(cli())
