"""The folder source: frames directory, intrinsics text file, pose CSV and GNSS CSV.

Images are referenced by path (not copied); their stamps come from their file
names (integer nanoseconds, e.g. ``1741000000123456789.jpg``).
"""

from __future__ import annotations

import csv
import math
import re
from collections.abc import Iterator
from pathlib import Path

from schemas.errors import InputDataError, InputNotFoundError
from stages.ingest.collect import Collector
from stages.ingest.config import FolderSource, IngestConfig
from stages.ingest.frame_checks import encoded_frame

IMAGE_SUFFIXES = {".jpg", ".jpeg", ".png", ".bmp", ".webp"}


def read_folder(root: Path, source: FolderSource, config: IngestConfig) -> Iterator[tuple[str, object]]:
    """Stream a folder recording into ingest outputs ``(name, chunk)``."""
    if not root.is_dir():
        raise InputNotFoundError(f"folder source not found: {root}")
    col = Collector(config)
    frames_dir = root / source.frames_dir
    if not frames_dir.is_dir():
        raise InputNotFoundError(f"{root}: frames folder {source.frames_dir!r} not found (ingest.source.frames_dir)")
    col.role("image", str(frames_dir), "file")
    col.role("camera_info", str(root / source.intrinsics), "text")
    col.set_camera(read_intrinsics(root / source.intrinsics))
    col.role("poses", str(root / source.poses_csv), "csv")
    c = source.columns
    for row_no, row in _csv_rows(root / source.poses_csv, [c.stamp_ns, c.x, c.y, c.z, c.qx, c.qy, c.qz, c.qw]):
        stamp = _int(row, c.stamp_ns, root / source.poses_csv, row_no)
        vals = tuple(_float(row, k, root / source.poses_csv, row_no) for k in (c.x, c.y, c.z, c.qx, c.qy, c.qz, c.qw))
        col.add_row("poses_fused", "poses", stamp, vals)
    if source.gnss_csv:
        gpath = root / source.gnss_csv
        col.role("gnss", str(gpath), "csv")
        need = [c.stamp_ns, c.latitude, c.longitude, c.altitude] + ([c.status] if c.status else [])
        for row_no, row in _csv_rows(gpath, need):
            status = int(_float(row, c.status, gpath, row_no)) if c.status else 0
            col.add_row("gnss", "gnss", _int(row, c.stamp_ns, gpath, row_no),
                        (_float(row, c.latitude, gpath, row_no), _float(row, c.longitude, gpath, row_no),
                         _float(row, c.altitude, gpath, row_no), status, 1, [math.nan] * 9, 0))
    files = []
    for p in frames_dir.iterdir():
        if p.suffix.lower() in IMAGE_SUFFIXES:
            if not re.fullmatch(r"\d+", p.stem):
                raise InputDataError(f"{p}: frame file name must be its stamp in integer nanoseconds")
            files.append((int(p.stem), p))
    files.sort()
    for stamp, p in files:
        fmt, w, h, problem = encoded_frame(p.read_bytes(), p.suffix.lower().lstrip("."))
        yield from col.add_frame(stamp, fmt, w, h, None, path=str(p.resolve()), problem=problem)
    yield from col.finish([str(root)])


def read_intrinsics(path: Path) -> dict:
    """Parse an intrinsics file: ``fx fy cx cy width height`` or ``key: value`` lines."""
    if not path.is_file():
        raise InputNotFoundError(f"intrinsics file not found: {path}")
    text = path.read_text().strip()
    keys = ("fx", "fy", "cx", "cy", "width", "height")
    vals: dict[str, float] = {}
    if ":" in text or "=" in text:
        for line in text.splitlines():
            m = re.match(r"\s*(\w+)\s*[:=]\s*([-+0-9.eE]+)", line)
            if m:
                vals[m.group(1).lower()] = float(m.group(2))
    else:
        nums = text.split()
        if len(nums) >= 6:
            vals = dict(zip(keys, map(float, nums[:6])))
    missing = [k for k in keys if k not in vals]
    if missing:
        raise InputDataError(f"{path}: intrinsics file lacks {missing}; expected 'fx fy cx cy width height'")
    if vals["fx"] <= 0 or vals["fy"] <= 0:
        raise InputDataError(f"{path}: focal lengths must be positive, got fx={vals['fx']} fy={vals['fy']} px")
    return {"camera_frame": "camera", "width_px": int(vals["width"]), "height_px": int(vals["height"]),
            "fx_px": vals["fx"], "fy_px": vals["fy"], "cx_px": vals["cx"], "cy_px": vals["cy"],
            "distortion_model": "none", "distortion": []}


def _csv_rows(path: Path, required: list[str]) -> Iterator[tuple[int, dict]]:
    if not path.is_file():
        raise InputNotFoundError(f"CSV file not found: {path}")
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        header = reader.fieldnames or []
        missing = [k for k in required if k not in header]
        if missing:
            raise InputDataError(f"{path}: CSV lacks column(s) {missing} (has {header}); set ingest.source.columns")
        for i, row in enumerate(reader, start=2):
            yield i, row


def _float(row: dict, key: str, path: Path, row_no: int) -> float:
    try:
        return float(row[key])
    except (TypeError, ValueError):
        raise InputDataError(f"{path}:{row_no}: column {key!r} has non-numeric value {row[key]!r}") from None


def _int(row: dict, key: str, path: Path, row_no: int) -> int:
    try:
        return int(row[key])
    except (TypeError, ValueError):
        raise InputDataError(f"{path}:{row_no}: column {key!r} must be an integer stamp in ns, got {row[key]!r}") from None
