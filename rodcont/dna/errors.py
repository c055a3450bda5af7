"""Exceptions of the DNA analysis package.

All of them derive from :class:`DNAError`, itself a :class:`ValueError`, so that a
command-line front end can catch one class and turn it into a one-line message.
"""

from __future__ import annotations

__all__ = ["DNAError", "DataError", "NoLinearRegimeError", "ExtractionError"]


class DNAError(ValueError):
    """Base class of every error raised on bad input or unusable data."""


class DataError(DNAError):
    """The input data file or array is malformed (bad column, NaN, negative value...)."""


class NoLinearRegimeError(DNAError):
    """No linear (plectonemic) regime could be found on a response curve."""


class ExtractionError(DNAError):
    """The fitted slope / intercept cannot be inverted into (theta, rho, K3/K0)."""
