"""The detector's box size against its score: correcting each view's box to the fruit's silhouette.

A detector's box of a fully visible fruit and of one half hidden behind a leaf differ in size, and its score
differs with them: the less of the fruit shows, the smaller the box and the lower the score. Per view ``i``
of apple ``k`` the box extent ``b_ki`` relates to the silhouette extent ``s_ki`` (:func:`size.silhouette_extent`)
as

    ln b_ki = ln s_ki + ln c + beta (score_ki - 1) + noise

with ``c`` the box-to-silhouette ratio at score 1 (a property of the detector: how far its box reaches past
the fruit's rim) and ``beta`` the score response. The true radius is one number per apple, so ``beta`` is
measured by the run itself without any truth: the slope of the per-view log radius against the score, within
apples (each apple's own mean removed; pooled least squares over apples with at least ``min_views`` scored
views). ``c`` cannot be: every box of a run could be too large by the same factor; it is a setting
(:class:`SizeConfig.box_scale`), 1 for a detector whose boxes are the fruit's outline. The corrected box is
``b / (c exp(beta (score - 1)))``, the size the box would have at score 1, divided by ``c``.

On the calibration twin (seed 1, colour detector; ``python -m bench.sizing calib``) the per-view log ratio of
the box radius to the true radius runs from -0.26 at score 0.55-0.60 to +0.14 at 0.95-1.0 (the colour
detector's box of a fully visible fruit is ~15 % wider than its silhouette), and the within-apple slope is
0.84. That slope is diluted by the score's own frame-to-frame noise (regression dilution): an apple whose
every view scores low is a persistently hidden one, and the pair fitted against calib's truth is steeper
(slope 1.5 at scale 1.22, the twin runs' setting: identity-paired radius MAE 4.70 mm against 5.32 mm with
the run's own slope at scale 1.1).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from stages.yieldmap.size import view_radius
from stages.yieldmap.views import SizeViews


def score_slope(views: SizeViews, fx: float, fy: float, model: str = "perspective", min_views: int = 3) -> float:
    """Within-apple least-squares slope of the per-view log radius on the detector score [1 / score unit];
    0.0 without scores or without an apple of ``min_views`` scored views whose scores differ."""
    if views.score is None:
        return 0.0
    ok = views.valid & np.isfinite(views.score)
    n = ok.sum(axis=1)
    ok &= (n >= min_views)[:, None]
    if not ok.any():
        return 0.0
    cam = np.where(ok[..., None], views.cam_m, 1.0)
    lr = np.log(np.maximum(view_radius(views.w_px, views.h_px, cam, fx, fy, model), 1e-12))
    s = np.where(ok, views.score, 0.0)
    cnt = np.maximum(ok.sum(axis=1, keepdims=True), 1)
    ds = np.where(ok, s - s.sum(axis=1, keepdims=True) / cnt, 0.0)
    dl = np.where(ok, lr - np.where(ok, lr, 0.0).sum(axis=1, keepdims=True) / cnt, 0.0)
    sxx = float(np.sum(ds * ds))
    return float(np.sum(ds * dl) / sxx) if sxx > 0 else 0.0


def corrected(views: SizeViews, slope: float, box_scale: float) -> SizeViews:
    """The views with every box scaled to the fruit's silhouette: ``/ (box_scale exp(slope (score - 1)))``
    (views without a score keep their box up to ``box_scale``)."""
    score = views.score if views.score is not None else np.full(views.w_px.shape, np.nan)
    gain = box_scale * np.exp(slope * (np.where(np.isfinite(score), score, 1.0) - 1.0))
    return dataclasses.replace(views, w_px=views.w_px / gain, h_px=views.h_px / gain)
