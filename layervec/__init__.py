"""layervec: raster image in, layered SVG out.

    import layervec
    result = layervec.vectorize("photo.png", num_paths=128)
    result.svg            # the SVG text
    result.save("out")    # the same run folder as the command line writes

The command line is ``layervec [key=value ...]`` (``layervec --help``).
"""
from pipeline.errors import UserError

from layervec.api import Layer, Result, vectorize

__all__ = ["Layer", "Result", "UserError", "vectorize"]

def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("layervec")
    except PackageNotFoundError:  # a checkout that was never installed
        return "0+checkout"


__version__ = _version()
