"""Two views of a textured point world and a LiDAR scene with posts: the revisit tests' small worlds.

Camera a is at the origin looking along +z (optical frame); camera b is ``X_b = R X_a + t``: a yaw of a few
degrees and a sideways baseline, like two frames of one corridor pass. The points sit 3-5 m ahead; each carries a
few Gaussian spots on its plane (facing camera a), rendered perspective-correct in both views.
"""

from __future__ import annotations

import numpy as np

from schemas.types import Intrinsics

K = Intrinsics(400.0, 400.0, 320.0, 240.0, 640, 480)
BLOBS = 5
"""texture spots per point"""
SPREAD_M = 0.05
"""spots lie within this distance of their point on the point's plane [m] (5 px at 4 m)"""


def rot_y(deg: float) -> np.ndarray:
    a = np.radians(deg)
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(deg: float) -> np.ndarray:
    a = np.radians(deg)
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def relative_motion(yaw_deg: float = 3.0, baseline_m: float = 0.3) -> tuple[np.ndarray, np.ndarray]:
    """``R, t`` of camera b relative to a: a yaw about the camera's y axis and a baseline mostly along x."""
    R = rot_y(yaw_deg)
    centre_b = np.array([baseline_m, 0.0, 0.05 * baseline_m])  # camera b's centre in camera a [m]
    return R, -R @ centre_b


def points(n: int = 300, seed: int = 0) -> np.ndarray:
    """``(n, 3)`` points [m, camera a] 3-5 m ahead, spread over both cameras' fields of view."""
    rng = np.random.default_rng(seed)
    z = rng.uniform(3.0, 5.0, n)
    u = rng.uniform(60, K.width - 60, n)
    v = rng.uniform(40, K.height - 40, n)
    return np.stack([(u - K.cx) / K.fx * z, (v - K.cy) / K.fy * z, z], 1)


def project(X: np.ndarray) -> np.ndarray:
    return np.stack([K.fx * X[:, 0] / X[:, 2] + K.cx, K.fy * X[:, 1] / X[:, 2] + K.cy], 1)


def texture(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each point's texture: ``BLOBS`` Gaussian spots on the plane facing camera a through the point, as
    offsets ``(n, BLOBS, 2)`` [m] from the point, sigmas ``(n, BLOBS)`` [m] and signed amplitudes [grey]."""
    rng = np.random.default_rng(seed + 1)
    off = rng.uniform(-SPREAD_M, SPREAD_M, (n, BLOBS, 2))
    sig = rng.uniform(0.01, 0.02, (n, BLOBS))
    amp = rng.choice([-1.0, 1.0], (n, BLOBS)) * rng.uniform(50, 110, (n, BLOBS))
    return off, sig, amp


def spots(X_a: np.ndarray, seed: int = 0) -> np.ndarray:
    """``(n * BLOBS, 3)`` spot centres [m, camera a]: the 3D points a keypoint can lie on."""
    off, _, _ = texture(len(X_a), seed)
    return (X_a[:, None, :] + np.concatenate([off, np.zeros(off.shape[:2] + (1,))], -1)).reshape(-1, 3)


def render(X_a: np.ndarray, R: np.ndarray, t: np.ndarray, seed: int = 0) -> np.ndarray:
    """Grey image ``(H, W) uint8`` of the textured points seen by the camera ``X = R X_a + t``.

    Each pixel near a point is traced back to that point's plane ``z_a = Z`` (facing camera a) and shaded by the
    texture there, so both views see one rigid, perspective-correct surface; far points are drawn first."""
    off, sig, amp = texture(len(X_a), seed)
    img = np.full((K.height, K.width), 128.0)
    X = X_a @ R.T + t
    uv = project(X)
    C = -R.T @ t                                      # this camera's centre [m, camera a]
    for i in np.argsort(-X[:, 2]):
        r = int(np.ceil(K.fx * (SPREAD_M + 3 * 0.02) / X[i, 2]))
        c0, c1 = max(int(uv[i, 0]) - r, 0), min(int(uv[i, 0]) + r + 2, K.width)
        r0, r1 = max(int(uv[i, 1]) - r, 0), min(int(uv[i, 1]) + r + 2, K.height)
        if c0 >= c1 or r0 >= r1:
            continue
        cc, rr = np.meshgrid(np.arange(c0, c1), np.arange(r0, r1))
        d = np.stack([(cc - K.cx) / K.fx, (rr - K.cy) / K.fy, np.ones(cc.shape)], -1) @ R  # rays in camera a
        P = C + ((X_a[i, 2] - C[2]) / d[..., 2])[..., None] * d
        q = P[..., :2] - X_a[i, :2]
        shade = (amp[i] * np.exp(-((q[..., None, :] - off[i]) ** 2).sum(-1) / (2 * sig[i] ** 2))).sum(-1)
        img[r0:r1, c0:c1] = 128.0 + shade
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


def two_views(yaw_deg: float = 3.0, baseline_m: float = 0.3, n: int = 300, seed: int = 0):
    """``img_a, img_b, spots (n * BLOBS, 3) [m, camera a], R, t``."""
    X_a = points(n, seed)
    R, t = relative_motion(yaw_deg, baseline_m)
    return render(X_a, np.eye(3), np.zeros(3), seed), render(X_a, R, t, seed), spots(X_a, seed), R, t


def post_scene(seed: int = 0) -> np.ndarray:
    """``(n, 3)`` LiDAR points [m]: ground, a wall and posts of different radii, ~5 cm spacing."""
    rng = np.random.default_rng(seed)
    g = rng.uniform(-6, 6, (14000, 2))
    ground = np.c_[g, np.zeros(len(g))]
    w = rng.uniform([-6, 0], [6, 2.5], (6000, 2))
    wall = np.c_[w[:, 0], np.full(len(w), 3.0), w[:, 1]]
    posts = []
    for k in range(8):
        cx, cy, r = rng.uniform(-5, 5), rng.uniform(-5, 2), rng.uniform(0.08, 0.3)
        a, z = rng.uniform(0, 2 * np.pi, 800), rng.uniform(0, rng.uniform(1.0, 2.5), 800)
        posts.append(np.c_[cx + r * np.cos(a), cy + r * np.sin(a), z])
    return np.vstack([ground, wall, *posts])
