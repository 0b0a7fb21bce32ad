"""The camera renderer: one ray per pixel through the scene (a true per-pixel z-buffer), shaded, exposed, encoded.

Shading is physically motivated rather than exact: Lambertian leaves (two
sided, with transmitted light when back-lit), bark and ground with procedural
texture, Fuji apples with a Blinn-Phong highlight, canopy shadows from
:mod:`sim.canopy_light`, a sky with the sun's glow (strong back-light when the
camera faces the sun), auto-exposure, lens blur, motion blur along the image
motion during the exposure, sensor noise and JPEG encoding.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from schemas.ground_truth import SceneClass
from sim import appearance as ap
from sim.appearance import Appearance, apple_colour, sky_radiance, value_noise
from sim.camera import CameraModel
from sim.canopy_light import CanopyLight
from sim.orchard import Orchard
from sim.params import CameraParams
from sim.rng import stream
from sim.scene import Scene

SUN = np.array([3.2, 3.05, 2.85], np.float32)
"""direct sun irradiance relative to a white diffuser's exposure target [-]"""
SKYLIGHT = np.array([0.50, 0.56, 0.66], np.float32)
"""diffuse sky irradiance [-]"""
LEAF_TRANSMISSION = 0.45
"""fraction of the sun's irradiance a back-lit leaf passes on to the camera side [-]"""
APPLE_SPECULAR = 0.35
"""strength of the apples' specular highlight [-]"""
EXPOSURE_KEY = 0.20
"""auto-exposure target of the mean linear radiance [-]"""
GAMMA_STEPS = 4096
GAMMA_LUT = (np.linspace(0.0, 1.0, GAMMA_STEPS, dtype=np.float32) ** np.float32(1 / 2.2)) * np.float32(255.0)
"""display gamma 1/2.2 as a lookup table over linear values in [0, 1]"""


@dataclass(frozen=True)
class Frame:
    """One rendered image and its z-buffer labels."""

    bgr: np.ndarray
    """``(H, W, 3)`` uint8 image"""
    apple: np.ndarray
    """``(H * W,)`` int64 apple index of each pixel's first hit (-1: not an apple)"""
    depth: np.ndarray
    """``(H * W,)`` float32 depth along the optical axis (inf: sky) [m]"""


class Renderer:
    """Renders frames of one scene for one camera."""

    def __init__(self, scene: Scene, orchard: Orchard, app: Appearance, light: CanopyLight, camera: CameraModel,
                 params: CameraParams, seed: int, noise_seed: int | None = None):
        """``seed``: the orchard's (textures); ``noise_seed``: the recording's sensor noise (None: ``seed``)."""
        self.scene = scene
        self.o = orchard
        self.app = app
        self.light = light
        self.cam = camera
        self.p = params
        self.seed = seed
        self.noise_seed = seed if noise_seed is None else noise_seed
        n = camera.width * camera.height * 3
        # a bank of sensor noise, sliced at a per-frame random offset (cheaper than fresh draws per frame)
        self._noise = stream(self.noise_seed, "render.noise_bank").standard_normal(n + 65_536, dtype=np.float32)
        self._noise *= np.float32(params.noise_dn)
        b = orchard.branches
        ax = b.p1 - b.p0
        self._axis = (ax / np.linalg.norm(ax, axis=1, keepdims=True)).astype(np.float32)

    def render(self, T_wc: np.ndarray, frame_id: int, blur_px: tuple[float, float]) -> Frame:
        """Render the view of camera pose ``T_wc (4, 4)``; ``blur_px`` is the image motion during the exposure."""
        import cv2

        cam = self.cam
        R = T_wc[:3, :3].astype(np.float32)
        o = T_wc[:3, 3]
        rays = cam.rays
        # world directions: R @ (x, y, 1) for every pixel, as three fused multiply-adds
        d = rays[:, 0:1] * R[:, 0] + rays[:, 1:2] * R[:, 1] + R[:, 2]
        hits = self.scene.cast(o.astype(np.float32), d)
        n = len(d)
        rad = np.empty((n, 3), np.float32)
        miss = hits.cls < 0
        if miss.any():
            dm = d[miss]
            rad[miss] = sky_radiance(dm / np.linalg.norm(dm, axis=1, keepdims=True), self.light.sun_enu)
        hit = np.flatnonzero(~miss)
        if len(hit):
            dh = d[hit]
            P = o.astype(np.float32)[None] + hits.t[hit, None] * dh
            view = dh / np.linalg.norm(dh, axis=1, keepdims=True)
            rad[hit] = self._shade(P, view, hits.cls[hit], hits.obj[hit], o)
        img = rad.reshape(cam.height, cam.width, 3)
        gain = min(max(EXPOSURE_KEY / max(float(img.mean()), 1e-4) ** 0.8, 0.2), 6.0)
        img = cv2.filter2D(img, -1, _blur_kernel(*blur_px))
        # exposure and display gamma through a lookup table over 12-bit linear codes
        np.multiply(img, np.float32(gain * (GAMMA_STEPS - 1)), out=img)
        np.clip(img, 0, GAMMA_STEPS - 1, out=img)
        out = GAMMA_LUT[img.astype(np.int16)]
        rng = stream(self.noise_seed, "render.frame", frame_id)
        off = int(rng.integers(0, 65_536))
        out += self._noise[off:off + out.size].reshape(out.shape)
        np.clip(out, 0, 255, out=out)
        bgr = cv2.cvtColor(out.astype(np.uint8), cv2.COLOR_RGB2BGR)
        apple = np.where(hits.cls == SceneClass.FRUIT, hits.obj, -1)
        return Frame(bgr=bgr, apple=apple, depth=hits.t)

    def _shade(self, P: np.ndarray, view: np.ndarray, cls: np.ndarray, obj: np.ndarray, eye: np.ndarray) -> np.ndarray:
        """Linear radiance ``(N, 3)`` of hit points ``P`` (ENU) seen from ``eye`` along unit ``view`` directions."""
        sun = self.light.sun_enu.astype(np.float32)
        alb = np.empty((len(P), 3), np.float32)
        nrm = np.empty((len(P), 3), np.float32)
        app = self.app
        back = np.zeros(0, np.int64)

        m = np.flatnonzero(cls == SceneClass.GROUND)
        if len(m):
            x, y = P[m, 0], P[m, 1]
            _, vg = self.o.frame.from_enu(x, y)
            strip = np.abs(vg - self.o.rows.v_m[self.o.rows.nearest_row(vg)]) < 0.6
            g = value_noise(x * 0.7, y * 0.7, self.seed)
            w = np.clip(1.6 * g - 0.3 - 0.5 * strip, 0, 1)[:, None]
            fine = 0.7 + 0.6 * value_noise(x * 9.0, y * 9.0, self.seed + 1)[:, None]
            alb[m] = (ap.SOIL + w * (ap.GRASS - ap.SOIL)) * fine
            nrm[m] = (0.0, 0.0, 1.0)

        m = np.flatnonzero((cls == SceneClass.TRUNK) | (cls == SceneClass.BRANCH))
        if len(m):
            b = obj[m]
            a = self._axis[b]
            w = (P[m] - self.o.branches.p0[b]).astype(np.float32)
            r = w - np.einsum("nc,nc->n", w, a)[:, None] * a
            nrm[m] = r / np.maximum(np.linalg.norm(r, axis=1, keepdims=True), 1e-6)
            tex = 0.75 + 0.5 * value_noise(P[m, 0] * 40 + P[m, 2] * 17, P[m, 1] * 40 - P[m, 2] * 23, self.seed + 2)
            alb[m] = app.bark[b] * tex[:, None]

        m = np.flatnonzero(cls == SceneClass.LEAF)
        if len(m):
            lf = obj[m]
            nl = self.o.leaves.normal[lf].astype(np.float32)
            under = np.einsum("nc,nc->n", nl, view[m]) > 0  # the camera sees the underside
            nf = np.where(under[:, None], -nl, nl)
            nrm[m] = nf
            alb[m] = np.where(under[:, None], app.leaf_under[lf], app.leaf_albedo[lf])
            # sun on the far side of the blade: light transmitted through it
            back = m[(nf @ sun) < 0]

        m = np.flatnonzero(cls == SceneClass.FRUIT)
        if len(m):
            a = obj[m]
            nloc = (P[m] - self.o.apples.centre[a]).astype(np.float32)
            nloc /= np.maximum(np.linalg.norm(nloc, axis=1, keepdims=True), 1e-6)
            nrm[m] = nloc
            alb[m] = apple_colour(app, a, nloc)
        fruit = m

        u, v, z = self.light.local(P, eye)
        T = self.light.sun(u, v, z)
        S = self.light.sky(u, v, z)
        ndl = nrm @ sun
        direct = np.maximum(ndl, 0.0)
        direct[back] = LEAF_TRANSMISSION * np.abs(ndl[back])
        direct *= T
        amb = S * (0.6 + 0.4 * nrm[:, 2])
        L = alb * (direct[:, None] * SUN + amb[:, None] * SKYLIGHT)
        if len(fruit):
            # waxy Fuji skin: a Blinn-Phong highlight
            h = sun[None] - view[fruit]
            h /= np.maximum(np.linalg.norm(h, axis=1, keepdims=True), 1e-6)
            hl = np.maximum(np.einsum("nc,nc->n", nrm[fruit], h), 0.0)
            L[fruit] += (APPLE_SPECULAR * T[fruit] * hl ** 40 * (ndl[fruit] > 0))[:, None] * SUN
        return L


def _blur_kernel(dx: float, dy: float) -> np.ndarray:
    """Lens blur (Gaussian, 0.55 px) convolved with a line of length ``|(dx, dy)|`` px along that motion."""
    import cv2

    length = float(np.hypot(dx, dy))
    half = int(np.ceil(length / 2)) + 2
    size = 2 * half + 1
    k = np.zeros((size, size), np.float32)
    steps = max(int(np.ceil(length * 4)), 1)
    for s in np.linspace(-0.5, 0.5, steps + 1) if length > 0.25 else [0.0]:
        x, y = half + s * dx, half + s * dy
        x0, y0 = int(np.floor(x)), int(np.floor(y))
        fx, fy = x - x0, y - y0
        k[y0, x0] += (1 - fx) * (1 - fy)
        k[y0, x0 + 1] += fx * (1 - fy)
        k[y0 + 1, x0] += (1 - fx) * fy
        k[y0 + 1, x0 + 1] += fx * fy
    k = cv2.GaussianBlur(k, (0, 0), 0.55)
    return k / k.sum()
