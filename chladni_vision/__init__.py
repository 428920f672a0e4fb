"""chladni-vision: measure Chladni patterns from photographs.

    >>> import chladni_vision as cv
    >>> result = cv.analyse("samples/clean.jpg", rig="samples/clean.rig.json")
    >>> result.m, result.n, result.model, result.confidence

Heavy modules (OpenCV, SciPy, scikit-image) load on first use, so importing
the package and ``chladni --help`` stay instant.
"""
from __future__ import annotations

__version__ = "0.1.0"

__all__ = ["analyse", "Result", "__version__"]


def __getattr__(name):
    if name == "analyse":
        from .pipeline import analyse

        return analyse
    if name == "Result":
        from .result import Result

        return Result
    raise AttributeError(f"module 'chladni_vision' has no attribute {name!r}")
