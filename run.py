"""Vectorize an image from the checkout: ``python run.py [key=value ...]``, the same as the
installed ``layervec`` command (``layervec/app.py``)."""
import sys

from layervec.app import cli, execute, register_resolvers  # noqa: F401  (the benchmarks and tests call these)

if __name__ == "__main__":
    sys.exit(cli())
