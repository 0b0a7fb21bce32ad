"""SIFT keypoints inside a mask and Lowe's ratio-test matches between two images."""

from __future__ import annotations

import numpy as np


def _gray(image: np.ndarray) -> np.ndarray:
    import cv2

    return image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)


def sift_matches(img_a: np.ndarray, img_b: np.ndarray, mask_a: np.ndarray, mask_b: np.ndarray,
                 ratio: float) -> tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates ``(n, 2), (n, 2)`` [px] of SIFT matches with both keypoints inside their masks that pass
    the ratio test (nearest descriptor distance < ``ratio`` x second nearest, matched from a to b), each pixel
    pair once."""
    import cv2

    sift = cv2.SIFT_create()
    kp_a, des_a = sift.detectAndCompute(_gray(img_a), mask_a.astype(np.uint8))
    kp_b, des_b = sift.detectAndCompute(_gray(img_b), mask_b.astype(np.uint8))
    empty = np.zeros((0, 2))
    if des_a is None or des_b is None or len(kp_b) < 2:
        return empty, empty
    pairs = cv2.BFMatcher(cv2.NORM_L2).knnMatch(des_a, des_b, k=2)
    good = [p[0] for p in pairs if len(p) == 2 and p[0].distance < ratio * p[1].distance]
    if not good:
        return empty, empty
    pa = np.array([kp_a[m.queryIdx].pt for m in good], np.float64)
    pb = np.array([kp_b[m.trainIdx].pt for m in good], np.float64)
    # SIFT gives one keypoint per dominant orientation: the same pixel pair twice would weigh it twice and can
    # make a RANSAC sample degenerate
    _, first = np.unique(np.round(np.c_[pa, pb], 2), axis=0, return_index=True)
    keep = np.sort(first)
    return pa[keep], pb[keep]
