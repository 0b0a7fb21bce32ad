"""Base class of every stage's config model, and the field types that refuse values that cannot be true.

Every float of a stage config is finite (``allow_inf_nan=False``: NaN and ``.inf`` are refused where the
config is read, not deep inside a solver). The annotated types below add what a plain range cannot say:
geodetic coordinates, ordered ``(low, high)`` ranges and projected coordinate reference systems.
"""

from __future__ import annotations

from typing import Annotated

from pydantic import AfterValidator, BaseModel, ConfigDict, Field


class StageConfig(BaseModel):
    """Parameters of one stage. Subclasses document every field with its unit."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]
"""a finite float (every float of a StageConfig is one; this type is for models outside it)"""
PositiveFiniteFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]
"""a finite float above 0"""
LatitudeDeg = Annotated[float, Field(ge=-90.0, le=90.0, allow_inf_nan=False)]
"""geodetic latitude [deg], -90 to 90"""
LongitudeDeg = Annotated[float, Field(ge=-180.0, le=180.0, allow_inf_nan=False)]
"""geodetic longitude [deg], -180 to 180"""


def _ordered(pair: tuple[float, float]) -> tuple[float, float]:
    low, high = pair
    if not low < high:
        raise ValueError(f"a (low, high) range needs low < high, got ({low}, {high}): the bounds are reversed "
                         f"or equal")
    return pair


OrderedRange = Annotated[tuple[FiniteFloat, FiniteFloat], AfterValidator(_ordered)]
"""a finite ``(low, high)`` range with low < high"""


def _projected(code: int) -> int:
    from pyproj import CRS
    from pyproj.exceptions import CRSError

    try:
        crs = CRS.from_epsg(code)
    except CRSError:
        raise ValueError(f"EPSG:{code} is not a known coordinate reference system") from None
    if not crs.is_projected:
        raise ValueError(f"EPSG:{code} ({crs.name}) is not a projected CRS: grid cells and distances are in "
                         f"metres, so use a projected one (a UTM zone, e.g. EPSG:32722), or leave it unset")
    return code


ProjectedEpsg = Annotated[int, Field(gt=0), AfterValidator(_projected)]
"""EPSG code of a projected coordinate reference system (metres on the ground)"""


def require_ordered(model: BaseModel, low: str, high: str, unit: str, strict: bool = True) -> None:
    """Raise ``ValueError`` unless field ``low`` of ``model`` is below (``strict``) or at most field ``high``:
    for a model validator of two fields that bound one range."""
    a, b = getattr(model, low), getattr(model, high)
    if a is not None and b is not None and not (a < b if strict else a <= b):
        raise ValueError(f"{low} {a} must be {'below' if strict else 'at most'} {high} {b} [{unit}]: the range is "
                         f"reversed")
