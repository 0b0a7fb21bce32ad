"""The base of every JSON report model, and its validation on write and read with one-line errors.

A report is checked like a Parquet artifact: when a stage returns it (a model
instance or a plain dict) and when another stage reads it from disk. A
mismatch raises :class:`schemas.errors.ReportSchemaError` naming the file,
the field path and the offending value.
"""

from __future__ import annotations

import json
from typing import Any, TypeVar

from pydantic import BaseModel, ConfigDict, ValidationError

from schemas.errors import ReportSchemaError

R = TypeVar("R", bound="Report")


class Section(BaseModel):
    """A fixed-structure section of a report: unknown keys are errors, values immutable once built."""

    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)


class Report(Section):
    """A whole JSON report (one ``<name>.json`` artifact)."""


def validate_report(model: type[R], doc: Any, where: str) -> R:
    """``doc`` (a ``model`` instance or a JSON-like dict) as a validated ``model``; ``where`` names the file.

    Raises :class:`ReportSchemaError` with the first failing field path and value, in one line.
    """
    if isinstance(doc, BaseModel):  # checked by its JSON document, like a dict
        doc = report_json(doc)
    try:
        # strict on the JSON text: a number written as a string ("32722") is an error, not coerced
        return model.model_validate_json(json.dumps(doc, allow_nan=False), strict=True)
    except (TypeError, ValueError) as exc:
        if isinstance(exc, ValidationError):
            raise ReportSchemaError(f"{where}: {_first_error(exc, model)}") from None
        raise ReportSchemaError(f"{where}: not a JSON document: {exc}") from None


def report_json(report: BaseModel) -> dict:
    """The JSON document of a report: the keys its builder set (optional sections left out stay out),
    under their JSON names."""
    return report.model_dump(mode="json", by_alias=True, exclude_unset=True)


def _first_error(exc: ValidationError, model: type[BaseModel]) -> str:
    errs = exc.errors(include_url=False)
    e = errs[0]
    path = ".".join(str(p) for p in e["loc"]) or "<document>"
    value = "missing" if e["type"] == "missing" else repr(e.get("input"))[:80]
    more = f" (and {len(errs) - 1} more)" if len(errs) > 1 else ""
    return f"{model.__name__} field {path} = {value}: {e['msg']}{more}"
