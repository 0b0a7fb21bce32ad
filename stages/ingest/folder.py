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
from stages.ingest.paths import check_folder_path, check_regular_file
from stages.ingest.values import check_camera, check_fix, check_stamp, image_side

IMAGE_SUFFIXES = {".jpg", ".jpeg", ".png", ".bmp", ".webp"}


def read_folder(root: Path, source: FolderSource, config: IngestConfig) -> Iterator[tuple[str, object]]:
    """Stream a folder recording into ingest outputs ``(name, chunk)``."""
    if not root.exists():
        raise InputNotFoundError(f"folder source not found: {root}")
    check_folder_path(root)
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
            status = _status(row, c.status, gpath, row_no) if c.status else 0
            lat, lon, alt = (_float(row, k, gpath, row_no) for k in (c.latitude, c.longitude, c.altitude))
            check_fix(lat, lon, alt, f"{gpath}:{row_no}")
            col.add_row("gnss", "gnss", _int(row, c.stamp_ns, gpath, row_no),
                        (lat, lon, alt, status, 1, [math.nan] * 9, 0))
    files = []
    for p in frames_dir.iterdir():
        if p.suffix.lower() in IMAGE_SUFFIXES:
            if not re.fullmatch(r"\d{1,19}", p.stem):
                raise InputDataError(f"{p}: frame file name must be its stamp in integer nanoseconds")
            check_regular_file(p, "a frame")
            files.append((check_stamp(int(p.stem), str(p), "frame stamp (file name)"), p))
    files.sort()
    for stamp, p in files:
        fmt, w, h, problem = encoded_frame(p.read_bytes(), p.suffix.lower().lstrip("."))
        yield from col.add_frame(stamp, fmt, w, h, None, path=str(p.resolve()), problem=problem)
    yield from col.finish([str(root)])


def read_intrinsics(path: Path) -> dict:
    """Parse an intrinsics file: ``fx fy cx cy width height`` or ``key: value`` lines."""
    if not path.is_file():
        raise InputNotFoundError(f"intrinsics file not found: {path}")
    text = _read_text(path).strip()
    keys = ("fx", "fy", "cx", "cy", "width", "height")
    vals: dict[str, float] = {}
    if ":" in text or "=" in text:
        for line in text.splitlines():
            m = re.match(r"\s*(\w+)\s*[:=]\s*([-+0-9.eE]+)", line)
            if m:
                vals[m.group(1).lower()] = _number(m.group(2), path, m.group(1))
    else:
        nums = text.split()
        if len(nums) >= 6:
            vals = {k: _number(v, path, k) for k, v in zip(keys, nums[:6])}
    missing = [k for k in keys if k not in vals]
    if missing:
        raise InputDataError(f"{path}: intrinsics file lacks {missing}; expected 'fx fy cx cy width height'")
    return check_camera({"camera_frame": "camera", "width_px": image_side(vals["width"], str(path), "width"),
                         "height_px": image_side(vals["height"], str(path), "height"),
                         "fx_px": vals["fx"], "fy_px": vals["fy"], "cx_px": vals["cx"], "cy_px": vals["cy"],
                         "distortion_model": "none", "distortion": []}, str(path))


def _number(text: str, path: Path, key: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise InputDataError(f"{path}: intrinsics {_short(key, 30)} = {_short(text, 30)} is not a number") from None


def _csv_rows(path: Path, required: list[str]) -> Iterator[tuple[int, dict]]:
    if not path.is_file():
        raise InputNotFoundError(f"CSV file not found: {path}")
    row_no = 1
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            reader = csv.DictReader(fh)
            header = reader.fieldnames or []
            missing = [k for k in required if k not in header]
            if missing:
                raise InputDataError(f"{path}: CSV lacks column(s) {_short(missing)} (has {_short(header)}); "
                                     f"set ingest.source.columns")
            for row_no, row in enumerate(reader, start=2):
                yield row_no, row
    except UnicodeDecodeError as exc:
        raise InputDataError(f"{path}: not UTF-8 text: byte {exc.start} of a block after row {row_no} is "
                             f"invalid") from None
    except csv.Error as exc:
        raise InputDataError(f"{path}:{row_no + 1}: malformed CSV: {exc}") from None


def _read_text(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputDataError(f"{path}: not UTF-8 text: byte {exc.start} is invalid") from None


def _float(row: dict, key: str, path: Path, row_no: int) -> float:
    try:
        return float(row[key])
    except (TypeError, ValueError):
        raise InputDataError(f"{path}:{row_no}: column {key!r} has non-numeric value {_short(row[key])}") from None


def _int(row: dict, key: str, path: Path, row_no: int) -> int:
    try:
        value = int(row[key])
    except (TypeError, ValueError):
        raise InputDataError(f"{path}:{row_no}: column {key!r} must be an integer stamp in ns, got "
                             f"{_short(row[key])}") from None
    return check_stamp(value, f"{path}:{row_no}", f"column {key!r}")


def _status(row: dict, key: str, path: Path, row_no: int) -> int:
    """A NavSatStatus.status value: a whole number from -1 (no fix) to 2 (GBAS/RTK)."""
    value = _float(row, key, path, row_no)
    if not (math.isfinite(value) and value == int(value) and -1 <= value <= 2):
        raise InputDataError(f"{path}:{row_no}: column {key!r} = {value} is not a NavSatStatus.status "
                             f"(-1 no fix, 0 fix, 1 SBAS, 2 GBAS/RTK)")
    return int(value)


def _short(value: object, limit: int = 60) -> str:
    """A short, escaped ``repr`` of a value read from a file, for an error message."""
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."
