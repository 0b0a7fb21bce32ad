"""Parameters of the branches stage: geometry tokens, capsules, the vehicle's swept volume (paper 000)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from stages.config import StageConfig


class TokenConfig(StageConfig):
    """Geometry tokens: adaptive cells, their neighbourhoods and covariance eigen-features (paper 000 Eq. 2-3)."""

    near_cell_m: float = Field(0.024, gt=0)
    """cell side below ``near_range_m`` from the drive [m] (issue 15: 24 mm)"""
    far_cell_m: float = Field(0.048, gt=0)
    """cell side beyond ``far_range_m`` [m] (issue 15: 48 mm); linear in range between the two"""
    near_range_m: float = Field(0.8, ge=0)
    """range up to which cells are ``near_cell_m`` [m] (issue 15: 0.8 m)"""
    far_range_m: float = Field(3.0, gt=0)
    """range from which cells are ``far_cell_m`` [m] (issue 15: 3 m)"""
    neighbours: int = Field(32, ge=4)
    """most neighbours of a token's covariance [-] (paper: 32)"""
    radius_cells: float = Field(5.0, gt=0)
    """neighbours lie within this many of the token's own cell sides [-] (120 mm near): on the calibration
    twin (seed 1, its map built with its true poses) 5 rather than 3 took the capsules' precision from 2.3 to
    6.3 % and the 41-94 mm recall from 4.8 to 8.4 %; the twin's 16-beam scans cross a trunk in rings ~5 cm
    apart, so a smaller ball sees rings, not a line"""
    coarse_factor: int = Field(4, ge=1)
    """second scale: cells this many times wider (96 mm near), whose features a token takes when they are
    more linear than its own (a trunk is thicker than the fine neighbourhood is long); 1: one scale only [-]"""
    min_neighbours: int = Field(6, ge=3)
    """a token with fewer neighbours has no reliable covariance (paper: a median needs six agreeing samples)"""


class ScaleOrderConfig(StageConfig):
    """Coefficients of the scale order (paper 000 Eq. 5). The paper fixes them after validation and does not
    publish them; here each term spans about [0, 1] over its range (radius 0-``max_radius_m``, range
    0-``workspace_m``) and the four weigh the same. Only the learned mixer consumes it (its second stream)."""

    alpha_per_m: float = Field(10.0, ge=0)
    """α: weight of the provisional radius [1/m] (1 / 0.10 m, the thickest branch's radius)"""
    beta: float = Field(1.0, ge=0)
    """β: weight of the anisotropy deficit 1 - linearity [-]"""
    gamma_per_m: float = Field(1.0 / 3.5, ge=0)
    """γ: weight of the range to the drive [1/m] (1 / 3.5 m, the workspace crop)"""
    delta: float = Field(1.0, ge=0)
    """δ: weight of the (subtracted) confidence [-]"""


class CapsuleConfig(StageConfig):
    """Branch-likeness, centreline segments and radii (paper 000 §Multi-Head Geometry Decoder, geometric)."""

    min_linearity: float = Field(0.45, gt=0, lt=1)
    """a token is branch-like when its linearity (λ1 - λ2) / λ1 is at least this [-]"""
    max_scattering: float = Field(0.3, gt=0, le=1)
    """and its scattering λ3 / λ1 at most this [-] (a leaf clump scatters). With 0.45 / 0.3 rather than
    0.6 / 0.15, on a quarter of the calibration twin's true-pose map (seed 1): recall of observed 41-94 mm
    cylinders 8.4 -> 22.9 %, 6-10 mm 0 -> 3.2 %, Chamfer 143 -> 130 mm, precision 6.3 -> 4.0 %, ten times the
    capsules (a safety map prefers false obstacles to missed ones)"""
    link_cells: float = Field(2.0, gt=0)
    """branch-like tokens closer than this many near-cell sides join one chain (DBSCAN radius) [-]"""
    max_offset_m: float = Field(0.03, gt=0)
    """a chain is split until each piece is straight: its tokens' RMS distance from its axis at most this [m]"""
    min_tokens: int = Field(4, ge=2)
    """fewest tokens of a capsule (paper: four or more anchors) [-]"""
    min_length_m: float = Field(0.02, gt=0)
    """fragments shorter than this are kept only within ``near_clearance_m`` of the swept volume [m]
    (paper: 20 mm)"""
    near_clearance_m: float = Field(0.15, gt=0)
    """the near band of short fragments [m] (paper: 0.15 m)"""
    max_radius_m: float = Field(0.10, gt=0)
    """radii are clipped to this [m] (the paper's thickest branch is 94 mm across)"""
    noise_m: float = Field(0.0, ge=0)
    """range noise removed in quadrature from the median orthogonal distance: r = sqrt(max(d² - σ², 0)) [m]"""


class BoxConfig(StageConfig):
    """One box of the swept volume in the vehicle frame (x forward along the drive, y left, z up, origin on the
    ground under the camera's trajectory point shifted by ``VehicleConfig.camera_in_vehicle_m``)."""

    name: str = "vehicle"
    """what the box is (vehicle, boom, manipulator)"""
    min_m: tuple[float, float, float] = (-1.5, -0.7, 0.0)
    """lower corner [m, vehicle frame]; from the ground up, so that what the platform drove over (grass,
    ground the cloth filter left) lies inside the volume and is dropped as driven through"""
    max_m: tuple[float, float, float] = (1.0, 0.7, 2.0)
    """upper corner [m, vehicle frame]"""

    @model_validator(mode="after")
    def _ordered(self) -> BoxConfig:
        if any(a >= b for a, b in zip(self.min_m, self.max_m, strict=True)):
            raise ValueError(f"box {self.name!r}: min_m {self.min_m} must be below max_m {self.max_m} on every axis")
        return self


class VehicleConfig(StageConfig):
    """The swept volume: the boxes carried along the refined trajectory (paper 000 Eq. 6)."""

    boxes: tuple[BoxConfig, ...] = (BoxConfig(),)
    """vehicle, boom or manipulator boxes (default: a 2.5 x 1.4 x 2.0 m platform)"""
    camera_in_vehicle_m: tuple[float, float, float] = (0.0, 0.15, 1.75)
    """the trajectory's point (the camera centre) in the vehicle frame [m] (the twin's rig)"""
    margin_m: float = Field(0.06, ge=0)
    """safety margin m of Eq. 6 [m] (paper: 60 mm)"""
    hazard_clearance_m: float = Field(0.0)
    """a capsule is a hazard when its clearance d is below this [m]: 0 means the gap to the swept volume is
    under the margin"""
    heading_window_m: float = Field(0.5, gt=0)
    """the drive's direction at a pose is that of the chord through the poses this far before and after [m]"""
    sample_step_m: float = Field(0.02, gt=0)
    """spacing of the points along a centreline at which the distance to the volume is evaluated [m]"""


class MixerConfig(StageConfig):
    """The learned token mixer as the branch labeller (paper 000 §Geometry-Gated MambaMixer;
    :mod:`stages.branches.mixer_model`)."""

    weights: str = ""
    """weights file; empty: the committed ``stages/branches/weights/branch_mixer.pt`` (MODEL_CARD.md there)"""
    threshold: float = Field(0.5, gt=0, lt=1)
    """a token is branch-like when the mixer's branch probability is at least this [-]"""
    mode: Literal["replace", "filter", "union"] = "union"
    """``replace``: a token is branch-like by the mixer alone; ``filter``: by the geometric thresholds and the
    mixer both (the mixer only removes tokens)"""
    offset_votes: bool = True
    """move the centre of each token the mixer calls branch by its centreline offset vote before the capsules
    are fitted (paper: centreline segments from offset votes); off: the centres stay where the points are"""
    threads: int = Field(1, ge=1)
    """torch threads of the mixer [-]; one keeps the result byte-identical from machine to machine"""


class BranchesConfig(StageConfig):
    """Branch obstacles: geometry tokens, Morton order, capsules and clearance to the swept volume (paper 000)."""

    tokens: TokenConfig = TokenConfig()
    """the geometry tokens"""
    capsules: CapsuleConfig = CapsuleConfig()
    """centrelines and radii"""
    vehicle: VehicleConfig = VehicleConfig()
    """the vehicle's swept volume and margin"""
    workspace_m: float = Field(3.5, gt=0)
    """map points farther than this from the drive are cropped before tokens and Morton codes [m] (one row
    spacing: the rows either side)"""
    min_height_m: float = Field(0.15, ge=0)
    """map points lower than this above the local ground are left out [m]: ground clutter that the cloth filter
    keeps lies flat and looks linear along furrows"""
    clutter_height_m: float = Field(0.4, gt=0)
    """a capsule reaching into the swept volume whose top is lower than this above the local ground is dropped
    as driven over (ground clutter) [m]; a higher one stays a hazard"""
    labeller: Literal["geometric", "mixer"] = "geometric"
    """which tokens are branch-like: ``geometric`` (the thresholds of ``capsules``, the paper's baseline) or
    ``mixer`` (the learned token mixer of ``mixer``)"""
    mixer: MixerConfig = MixerConfig()
    """the learned labeller (used with ``labeller: mixer``)"""
    scale_order: ScaleOrderConfig = ScaleOrderConfig()
    """coefficients of the scale order the mixer's second stream follows (Eq. 5)"""
    morton_bits: int = Field(21, ge=4, le=21)
    """bits per axis of the Morton code b (Eq. 4) [-]; 21 fills a 63-bit integer"""
    use_wood_labels: bool = False
    """drop the map points the semantic stage labels leaf when it labels any point wood (fruit is always
    dropped). Off by default: a field run's labels come from the camera's colours alone, and on the
    calibration twin without the LiDAR reflectance bands 74 % of those wood labels were ground and 51 % of the
    true wood points were labelled leaf, 0.6 % wood. The twin runs, whose semantic map uses the reflectance
    bands, turn it on (their run files give the calib numbers)"""
