"""Errors of the extrinsic calibration (each also a builtin through its :mod:`schemas.errors` base)."""

from __future__ import annotations

from schemas.errors import InputDataError


class BoardNotFoundError(InputDataError):
    """Raised when a view's image shows too few of the board's markers, or its scan no board plane or holes."""


class CalibrationFitError(InputDataError):
    """Raised when too few views survive to fit the extrinsic, or the fit's residual exceeds its bound."""
