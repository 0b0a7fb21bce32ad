"""Run names and the folders a run reads from and writes to."""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from pipeline.errors import RunNameError

RUN_NAME = re.compile(r"[A-Za-z0-9_-]+")
MAX_RUN_NAME = 100
"""longest run name [characters]: it becomes file names (``<RUN>.yaml``, ``<RUN>.lock``), at most 255 bytes"""


def check_run_name(name: str) -> str:
    """Return ``name`` if it is a valid run name, else raise :class:`RunNameError` (no path traversal)."""
    if not isinstance(name, str) or not RUN_NAME.fullmatch(name):
        shown = repr(name) if len(repr(name)) <= 60 else repr(name)[:57] + "..."
        raise RunNameError(f"invalid run name {shown}: use letters, digits, '_' and '-' only ([A-Za-z0-9_-]+)")
    if len(name) > MAX_RUN_NAME:
        raise RunNameError(f"invalid run name {name[:20]!r}... ({len(name)} characters): at most {MAX_RUN_NAME}")
    return name


PROJECT = "${PROJECT}"
"""the token that stands for the project root in a run config's paths (``${PROJECT}/stages/detect/weights/...``)"""


def expand_project(path: str, root: Path) -> str:
    """``path`` with :data:`PROJECT` replaced by the project ``root``."""
    return path.replace(PROJECT, str(root))


@dataclass(frozen=True)
class RunPaths:
    """Where a run lives under the project root.

    - ``data/runs/<RUN>.yaml``: the run config
    - ``data/raw/<RUN>/``: raw inputs (bags, folders)
    - ``data/artifacts/<RUN>/<stage>/``: stage artifacts and manifests
    - ``reports/<RUN>/``: deliverables (GeoPackage, KML, GeoTIFF, HTML report)
    """

    root: Path
    run: str

    def __post_init__(self) -> None:
        check_run_name(self.run)
        object.__setattr__(self, "root", Path(self.root).resolve())

    @property
    def config(self) -> Path:
        return self.root / "data" / "runs" / f"{self.run}.yaml"

    @property
    def raw(self) -> Path:
        return self.root / "data" / "raw" / self.run

    @property
    def artifacts(self) -> Path:
        return self.root / "data" / "artifacts" / self.run

    @property
    def reports(self) -> Path:
        return self.root / "reports" / self.run

    def rel(self, p: Path) -> str:
        """``p`` relative to the project root when it is inside it (for messages)."""
        try:
            return str(Path(p).resolve().relative_to(self.root))
        except ValueError:
            return str(p)


def available_runs(root: Path) -> list[str]:
    d = Path(root) / "data" / "runs"
    return sorted(p.stem for p in d.glob("*.yaml") if RUN_NAME.fullmatch(p.stem)) if d.is_dir() else []
