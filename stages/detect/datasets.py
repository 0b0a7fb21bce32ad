"""Labelled detection sets on disk: images with YOLO txt labels, a COCO json, or MOT ground truth.

Layouts read by :func:`load_dataset` (``DATASET`` is a folder):

- **YOLO**: images in ``DATASET/images/`` (or ``DATASET/`` itself), one
  ``<stem>.txt`` per image in ``labels_yolo/``, ``labels/`` or beside the image,
  lines ``class cx cy w h`` normalised to ``[0, 1]``. An image without a label
  file has no apples (the YOLO convention for background images).
- **COCO**: ``DATASET/instances.json`` (or ``DATASET`` is that file), ``bbox``
  ``[x, y, w, h]`` in px, images resolved in ``images/`` beside the json.
- **MOT**: ``DATASET/gt/gt.txt`` (or ``DATASET`` is that file) in
  MOTChallenge form ``frame, id, x, y, w, h, conf, class, visibility`` [px],
  ``frame`` 1-based (``frame_id + 1``), class 1 the apples; rows with ``conf == 0``
  are "ignore" rows and are skipped. Images are ``img1/<frame:06d>.jpg`` (or .png)
  beside ``gt/``, or the frames of a FRAMES artifact (``frames=``, e.g. a run's
  ``ingest/frames.parquet``: how the twin's bag is evaluated).

Boxes come back as ``x1, y1, x2, y2`` in pixels of the image.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Literal

import numpy as np

from schemas.errors import InputDataError, InputNotFoundError
from stages.common.mot import read_mot_truth

log = logging.getLogger(__name__)

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp")
Format = Literal["auto", "yolo", "coco", "mot"]


@dataclass(frozen=True)
class LabelledImage:
    """One image file and its true boxes ``(M, 4)``: ``x1, y1, x2, y2`` [px], or normalised to [0, 1]."""

    name: str
    path: Path
    boxes: np.ndarray
    normalized: bool = False
    """``boxes`` are fractions of the image size (YOLO); :meth:`boxes_px` scales them"""
    frame: tuple[int, int] | None = None
    """``(row_group, frame_id)`` when the image is a frame of the FRAMES artifact at ``path``"""

    def boxes_px(self, width: int, height: int) -> np.ndarray:
        """The true boxes in pixels of a ``width x height`` image."""
        b = np.asarray(self.boxes, np.float64).reshape(-1, 4)
        return b * np.array([width, height, width, height], np.float64) if self.normalized else b


def load_dataset(path: Path, fmt: Format = "auto", class_id: int = 0, frames: Path | None = None
                 ) -> list[LabelledImage]:
    """The labelled images of ``path``, sorted by name.

    ``class_id`` selects the YOLO class (MOT: class ``class_id + 1``; COCO: the 'apple' category);
    ``frames`` (a FRAMES Parquet artifact) supplies the images of MOT ground truth.
    """
    path = Path(path)
    if not path.exists():
        raise InputNotFoundError(f"detection dataset {path} does not exist")
    if fmt == "auto":
        fmt = "mot" if frames is not None else _detect_format(path)
    if fmt == "coco":
        return _load_coco(path / "instances.json" if path.is_dir() else path)
    if fmt == "mot":
        gt_file = path / "gt" / "gt.txt" if path.is_dir() else path
        rows = read_mot_truth(gt_file, mot_class=class_id + 1)
        return _mot_frames(gt_file, rows, Path(frames)) if frames is not None else _mot_images(gt_file, rows)
    return _load_yolo(path, class_id)


def _detect_format(path: Path) -> Format:
    if path.is_file():
        return "coco" if path.suffix == ".json" else "mot"
    if (path / "instances.json").is_file():
        return "coco"
    if (path / "gt" / "gt.txt").is_file():
        return "mot"
    return "yolo"


def _images(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)


def _load_yolo(root: Path, class_id: int) -> list[LabelledImage]:
    img_dir = root / "images" if (root / "images").is_dir() else root
    label_dirs = [d for d in (root / "labels_yolo", root / "labels", img_dir) if d.is_dir()]
    images = _images(img_dir)
    if not images:
        raise InputNotFoundError(f"{img_dir}: no images ({', '.join(IMAGE_SUFFIXES)}) for a YOLO dataset")
    out = []
    for img in images:
        label = next((d / f"{img.stem}.txt" for d in label_dirs if (d / f"{img.stem}.txt").is_file()), None)
        boxes = _read_yolo_txt(label, class_id) if label is not None else np.zeros((0, 4))
        out.append(LabelledImage(img.name, img, boxes, normalized=True))
    log.info("%s: %d images, %d boxes (YOLO txt)", root, len(out), sum(len(x.boxes) for x in out))
    return out


def _read_yolo_txt(label: Path, class_id: int) -> np.ndarray:
    rows = []
    for n, line in enumerate(label.read_text().splitlines(), 1):
        parts = line.split()
        if not parts:
            continue
        try:
            cls, cx, cy, w, h = int(float(parts[0])), *map(float, parts[1:5])
        except (ValueError, TypeError):
            raise InputDataError(f"{label}:{n}: YOLO label line {line!r} is not 'class cx cy w h'") from None
        if len(parts) < 5 or w < 0 or h < 0:
            raise InputDataError(f"{label}:{n}: YOLO label line {line!r} needs 'class cx cy w h' with w, h >= 0")
        if cls == class_id:
            rows.append((cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2))
    return np.asarray(rows, np.float64).reshape(-1, 4)


def _load_coco(file: Path) -> list[LabelledImage]:
    try:
        doc = json.loads(file.read_text())
        images, anns, cats = doc["images"], doc.get("annotations", []), doc.get("categories", [])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise InputDataError(f"{file}: not a COCO instances file ({type(exc).__name__}: {exc})") from None
    apple = [c["id"] for c in cats if str(c.get("name", "")).lower() == "apple"]
    keep = set(apple) if apple else ({cats[0]["id"]} if len(cats) == 1 else None)
    if keep is None:
        raise InputDataError(f"{file}: categories {[c.get('name') for c in cats]} have no 'apple' and are not one")
    img_dir = file.parent / "images" if (file.parent / "images").is_dir() else file.parent
    by_image: dict[int, list] = {im["id"]: [] for im in images}
    for a in anns:
        if a.get("category_id") in keep and not a.get("iscrowd", 0):
            x, y, w, h = (float(v) for v in a["bbox"])
            if a["image_id"] not in by_image:
                raise InputDataError(f"{file}: annotation {a.get('id')} refers to unknown image_id {a['image_id']}")
            by_image[a["image_id"]].append((x, y, x + w, y + h))
    out = []
    for im in sorted(images, key=lambda i: i["file_name"]):
        p = img_dir / im["file_name"]
        if not p.is_file():
            raise InputNotFoundError(f"{file}: image {im['file_name']!r} not found in {img_dir}")
        out.append(LabelledImage(im["file_name"], p, np.asarray(by_image[im["id"]], np.float64).reshape(-1, 4)))
    log.info("%s: %d images, %d boxes (COCO)", file, len(out), sum(len(x.boxes) for x in out))
    return out


def _mot_boxes(rows: np.ndarray, frame: int) -> np.ndarray:
    r = rows[rows[:, 0].astype(int) == frame]
    return np.stack([r[:, 2], r[:, 3], r[:, 2] + r[:, 4], r[:, 3] + r[:, 5]], 1) if len(r) else np.zeros((0, 4))


def _mot_images(gt_file: Path, rows: np.ndarray) -> list[LabelledImage]:
    img_dir = gt_file.parent.parent / "img1"
    if not img_dir.is_dir():
        raise InputNotFoundError(f"{gt_file}: MOT ground truth needs its frames in {img_dir} (or a FRAMES artifact)")
    out = []
    for img in _images(img_dir):
        if img.stem.isdigit():
            out.append(LabelledImage(img.name, img, _mot_boxes(rows, int(img.stem))))
    log.info("%s: %d frames, %d boxes (MOT)", gt_file, len(out), sum(len(x.boxes) for x in out))
    return out


def _mot_frames(gt_file: Path, rows: np.ndarray, frames: Path) -> list[LabelledImage]:
    import pyarrow.parquet as pq

    from schemas.sensors import FRAMES
    from schemas.table import TableRef

    n = TableRef(str(frames), FRAMES).num_rows  # also checks the file against the FRAMES schema
    f = pq.ParquetFile(str(frames))
    out = []
    for g in range(f.metadata.num_row_groups):
        for fid in f.read_row_group(g, columns=["frame_id"]).column(0).to_pylist():
            out.append(LabelledImage(f"{fid + 1:06d}", frames, _mot_boxes(rows, fid + 1), frame=(g, fid)))
    log.info("%s: %d frames of %s, %d boxes (MOT)", gt_file, n, frames, sum(len(x.boxes) for x in out))
    return out

def read_image(item: LabelledImage, reduction: int = 1) -> tuple[np.ndarray | None, np.ndarray]:
    """The decoded BGR image (``None`` when undecodable) and its true boxes in pixels of that image.

    ``reduction``: a JPEG is decoded that many times smaller (:func:`stages.common.images.decode_frame`).
    """
    from stages.common.images import decode_frame

    if item.frame is not None:
        row = _row_group(str(item.path), item.frame[0])[item.frame[1]]
        image = decode_frame(*row, reduction=reduction)
    else:
        enc = "png" if item.path.suffix.lower() == ".png" else "jpeg"
        image = decode_frame(enc, 0, 0, None, str(item.path), reduction=reduction)
    if image is None:
        return None, np.zeros((0, 4))
    return image, item.boxes_px(image.shape[1], image.shape[0])


@lru_cache(maxsize=2)
def _row_group(path: str, group: int) -> dict[int, tuple]:
    """Decoder arguments ``(encoding, width, height, image, path)`` by frame id of one FRAMES row group.

    Cached: images are read in frame order, so one row group serves its frames in turn.
    """
    import pyarrow.parquet as pq

    t = pq.ParquetFile(path).read_row_group(group)
    cols = [t.column(c).to_pylist() for c in ("encoding", "width_px", "height_px", "image", "path")]
    return {fid: row for fid, *row in zip(t.column("frame_id").to_pylist(), *cols, strict=True)}
