"""The source a stage's result depends on: its package and every project package it imports, transitively.

A stage's code version is a hash of those files, so an edit anywhere a stage's code reaches (a shared
helper in ``stages/common``, a schema, the twin's ``sim`` package) makes the stage stale, and nobody has
to list the dependencies by hand. The imports are found with a regular expression over the source
(``import a.b`` and ``from a.b import c``, at any indentation, so imports inside functions count too):
freshness checks import none of the stage's code.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from functools import lru_cache
from pathlib import Path

from pipeline.hashing import sources_sha256

PROJECT_PACKAGES = ("stages", "schemas", "sim", "pipeline")
"""top-level packages of the project; imports of anything else (numpy, gtsam...) are not followed"""

ALWAYS = ("stages/common", "stages/config.py", "stages/parallel.py", "schemas")
"""counted for every stage whether it imports them or not: the contract layer and the shared helpers"""

_IMPORT = re.compile(r"^[ \t]*(?:from[ \t]+([A-Za-z_][\w.]*)[ \t]+import\b|import[ \t]+([A-Za-z_][\w.]*))", re.M)


def _unit(dotted: str, root: Path) -> Path | None:
    """The folder or file that stands for an imported module: a stage package (``stages.track.mot`` ->
    ``stages/track``) or a whole top-level package (``sim.render`` -> ``sim``); ``None`` outside the project."""
    parts = dotted.split(".")
    if parts[0] not in PROJECT_PACKAGES:
        return None
    if parts[0] == "stages":
        if len(parts) == 1:  # the bare namespace: its __init__, not every stage
            return root / "stages" / "__init__.py"
        p = root / "stages" / parts[1]
        return p if p.is_dir() else p.with_suffix(".py") if p.with_suffix(".py").is_file() else None
    p = root / parts[0]
    return p if p.is_dir() else None


def _module_file(module: str, root: Path) -> Path:
    """The file or package folder of a module outside the project packages (a test's own stage)."""
    p = root.joinpath(*module.split("."))
    for cand in (p, p.with_suffix(".py")):
        if cand.exists():
            return cand
    raise ValueError(f"stage module {module!r} is not under {root}")


def _files(unit: Path) -> list[Path]:
    return sorted(unit.rglob("*.py")) if unit.is_dir() else [unit]


@lru_cache(maxsize=4096)
def _imports(path: Path, mtime_ns: int, size: int) -> tuple[str, ...]:
    """The dotted names a source file imports (cached per file version: every stage reads the shared layer)."""
    return tuple(m.group(1) or m.group(2) for m in _IMPORT.finditer(path.read_text(encoding="utf-8")))


class _Scan:
    """One look at the source tree, shared by every stage whose version is asked for: each unit is listed and
    each file read once (a no-op run checks all stages, and they share the contract layer and the helpers)."""

    def __init__(self, root: Path):
        self.root = root
        self._files: dict[Path, list[Path]] = {}
        self._units: dict[Path, set[Path]] = {}

    def files(self, unit: Path) -> list[Path]:
        if unit not in self._files:
            self._files[unit] = _files(unit)
        return self._files[unit]

    def units(self, unit: Path) -> set[Path]:
        """The project units that the files of ``unit`` import."""
        if unit not in self._units:
            self._units[unit] = imported_units(self.files(unit), self.root)
        return self._units[unit]

    def sources(self, module: str) -> list[Path]:
        root = self.root
        start = _unit(module, root) or _module_file(module, root)
        seen: set[Path] = {start, *(root / a for a in ALWAYS if (root / a).exists())}
        todo = list(seen)
        while todo:
            found = self.units(todo.pop()) - seen
            seen |= found
            todo.extend(found)
        return sorted(f for u in seen for f in self.files(u))


def imported_units(files: list[Path], root: Path) -> set[Path]:
    """The project units (see :func:`_unit`) that ``files`` import."""
    out: set[Path] = set()
    for f in files:
        st = f.stat()
        for name in _imports(f, st.st_mtime_ns, st.st_size):
            u = _unit(name, root)
            if u is not None:
                out.add(u)
    return out


def stage_sources(module: str, root: Path) -> list[Path]:
    """Every source file the stage function in ``module`` (``"stages.refine"``) depends on, sorted."""
    return _Scan(root).sources(module)


def code_version(module: str, root: Path) -> str:
    """Hash of :func:`stage_sources` (relative paths and contents)."""
    return sources_sha256(stage_sources(module, root), root)


def code_versions(modules: Iterable[str], root: Path) -> dict[str, str]:
    """:func:`code_version` of each module, from one scan of the tree (each file read once)."""
    scan = _Scan(root)
    data: dict[Path, bytes] = {}

    def read(p: Path) -> bytes:
        if p not in data:
            data[p] = p.read_bytes()
        return data[p]

    return {m: sources_sha256(scan.sources(m), root, read=read) for m in dict.fromkeys(modules)}
