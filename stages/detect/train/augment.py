"""Training augmentation: one random affine warp (scale, crop, horizontal flip) into a square crop, colour
jitter in HSV, Gaussian blur, and a 2x2 mosaic of four such crops.

Every random draw comes from the ``numpy.random.Generator`` passed in, so a seed fixes the batches.
Images are BGR uint8; boxes ``(M, 4)`` are ``x1, y1, x2, y2`` [px].
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

PAD = 114
"""grey of the area outside the source image (the letterbox padding the network sees at inference)"""


@dataclass(frozen=True)
class AugmentSettings:
    """Which augmentations run, and how strongly."""

    scale_range: tuple[float, float] = (0.7, 1.5)
    """the image is resized by a log-uniform factor in this range, relative to its inference scale [-]"""
    hflip: float = 0.5
    """probability of a horizontal flip [-]"""
    hue_deg: float = 6.0
    """hue shift, uniform in +- this [deg]"""
    saturation: float = 0.35
    """saturation gain, log-uniform in exp(+- this) [-]"""
    value: float = 0.35
    """brightness gain, log-uniform in exp(+- this) [-]"""
    blur: float = 0.25
    """probability of a Gaussian blur of sigma 0.5-1.5 px [-]"""
    mosaic: float = 0.0
    """probability that a training crop is a 2x2 mosaic of four half-size crops [-]"""
    min_visible: float = 0.4
    """a box cut by the crop is kept when at least this share of its area stays inside [-]"""

    def to_dict(self) -> dict:
        return asdict(self)


def warp_crop(image: np.ndarray, boxes: np.ndarray, size: int, scale: float, rng: np.random.Generator,
              settings: AugmentSettings) -> tuple[np.ndarray, np.ndarray]:
    """A ``size x size`` crop of ``image`` resized by ``scale`` times a random factor, at a random place,
    maybe mirrored; the boxes that stay visible enough, in crop pixels."""
    import cv2

    lo, hi = settings.scale_range
    s = scale * float(np.exp(rng.uniform(np.log(lo), np.log(hi))))
    h, w = image.shape[:2]
    # the crop's top-left corner in the scaled image: anywhere that keeps some image inside the crop
    ox = rng.uniform(min(0.0, w * s - size), max(0.0, w * s - size))
    oy = rng.uniform(min(0.0, h * s - size), max(0.0, h * s - size))
    flip = rng.random() < settings.hflip
    sx = -s if flip else s
    tx = (size + ox) if flip else -ox
    # boxes are in edge coordinates (pixel i spans [i, i + 1]), warpAffine maps pixel centres (index i):
    # u' = sx u + tx for edges is i' = sx i + tx + (sx - 1) / 2 for centres
    m = np.array([[sx, 0.0, tx + (sx - 1) / 2], [0.0, s, -oy + (s - 1) / 2]], np.float64)
    crop = cv2.warpAffine(image, m, (size, size), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                          borderValue=(PAD, PAD, PAD))
    b = np.asarray(boxes, np.float64).reshape(-1, 4)
    xs = b[:, [0, 2]] * sx + tx
    out = np.stack([xs.min(1), b[:, 1] * s - oy, xs.max(1), b[:, 3] * s - oy], 1)
    return crop, keep_visible(out, size, settings.min_visible)


def keep_visible(boxes: np.ndarray, size: int, min_visible: float) -> np.ndarray:
    """Boxes clipped to the ``size x size`` crop, those with under ``min_visible`` of their area inside dropped."""
    area = np.prod(np.clip(boxes[:, 2:] - boxes[:, :2], 0, None), 1)
    clipped = np.clip(boxes, 0, size)
    inside = np.prod(np.clip(clipped[:, 2:] - clipped[:, :2], 0, None), 1)
    keep = (inside >= min_visible * np.maximum(area, 1e-9)) & (np.min(clipped[:, 2:] - clipped[:, :2], 1) >= 2.0)
    return clipped[keep]


def jitter_colour(crop: np.ndarray, rng: np.random.Generator, settings: AugmentSettings) -> np.ndarray:
    """Hue shift, saturation and brightness gains (HSV, OpenCV's 0-180 hue), then maybe a Gaussian blur."""
    import cv2

    hsv = cv2.cvtColor(crop, cv2.COLOR_BGR2HSV).astype(np.float32)
    hsv[..., 0] = (hsv[..., 0] + rng.uniform(-settings.hue_deg, settings.hue_deg) / 2.0) % 180.0
    hsv[..., 1] *= np.exp(rng.uniform(-settings.saturation, settings.saturation))
    hsv[..., 2] *= np.exp(rng.uniform(-settings.value, settings.value))
    out = cv2.cvtColor(np.clip(hsv, 0, 255).astype(np.uint8), cv2.COLOR_HSV2BGR)
    if rng.random() < settings.blur:
        out = cv2.GaussianBlur(out, (0, 0), rng.uniform(0.5, 1.5))
    return out


def mosaic(parts: list[tuple[np.ndarray, np.ndarray]], size: int) -> tuple[np.ndarray, np.ndarray]:
    """Four ``size/2`` crops with their boxes tiled 2x2 into one ``size x size`` crop."""
    half = size // 2
    canvas = np.empty((size, size, 3), np.uint8)
    boxes = []
    for k, (crop, b) in enumerate(parts):
        oy, ox = (k // 2) * half, (k % 2) * half
        canvas[oy:oy + half, ox:ox + half] = crop
        boxes.append(np.asarray(b, np.float64).reshape(-1, 4) + [ox, oy, ox, oy])
    return canvas, np.concatenate(boxes)
