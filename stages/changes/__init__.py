"""Across dates: one block's apples on two dates aligned, re-identified and classified (matched, gone, new)."""

from stages.changes.config import ChangesConfig
from stages.changes.stage import Changes, DateMap, apple_changes

__all__ = ["Changes", "ChangesConfig", "DateMap", "apple_changes"]
