"""Artifact schemas, value types and errors: the bottom layer every other package imports."""

from schemas.errors import PipelineError, SchemaError
from schemas.table import Column, TableRef, TableSchema, read_table

__all__ = ["Column", "PipelineError", "SchemaError", "TableRef", "TableSchema", "read_table"]
