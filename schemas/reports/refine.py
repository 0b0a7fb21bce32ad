"""The ``refine_report.json`` report: the factor-graph problem, solver convergence, diagnostics, evaluation."""

from __future__ import annotations

from pydantic import Field

from schemas.reports.base import Report, Section
from schemas.reports.common import Distribution, OptFloat


class Dropped(Section):
    """What build_problem left out of the graph."""

    frames_non_finite_pose: int
    frames_non_finite_pose_ids: list[int]
    frames_without_prior: int
    observations_frame_without_pose: int
    observations_non_finite: int
    observations_outlier: int
    observations_unknown_landmark: int


class Problem(Section):
    """Size of the first graph (landmarks before association) and its factors per kind."""

    frames: int
    landmarks: int
    observations: int
    factors: dict[str, int] | None = Field(None, description="factors per kind in the final graph")


class LandmarkMerge(Section):
    kept: int = Field(description="landmark id that survives")
    merged: list[int] = Field(description="landmark ids folded into it")
    union_median_px: list[float] = Field(description="median reprojection of the union through each view [px]")


class LandmarkSplit(Section):
    landmark: int = Field(description="landmark id split where its track switched apples; it keeps the longer part")
    new_landmark: int = Field(description="id of the landmark the other part became")
    cut_frame: int = Field(description="first frame of the later part")
    views: list[int] = Field(description="observations of the earlier and the later part")
    part_median_px: list[float] = Field(description="median reprojection of each part at its own point [px]")
    rise_px: float = Field(description="how much the point of both parts raises one part's median [px]")
    separation_px: float = Field(description="median distance between the two parts' points in the images [px]")
    apart_m: float = Field(description="distance between the two parts' points at the solved poses [m]")


class AssociationRound(Section):
    landmarks: int = Field(description="landmarks entering the round")
    splits: list[LandmarkSplit] = Field(default_factory=list,
                                        description="landmarks split before the merging (refine.association.switches)")
    pairs_tested: int
    pairs_passed: int
    groups: int
    merged: int = Field(description="landmarks folded away")
    merges: list[LandmarkMerge]


class Association(Section):
    """Landmark association after the solve (one apple, one landmark)."""

    rounds: list[AssociationRound]
    landmarks_in: int
    landmarks_out: int


class GnssPriors(Section):
    """How each ENU translation prior was weighted (refine.gnss) and how the robust loss treated it."""

    weighting: str = Field(description="refine.gnss.weighting: 'reported' (fix status and covariance) or 'fixed'")
    loss: str = Field(description="refine.gnss.loss on the prior factors")
    priors: int = Field(description="frames with an ENU prior")
    with_reported_sigma: int = Field(description="priors whose fixes reported a covariance")
    by_status: dict[str, int] = Field(description="priors per NavSatStatus.status of their fixes ('none': unknown)")
    sigma_h_m: Distribution = Field(description="horizontal sigma of each prior factor [m]")
    sigma_u_m: Distribution = Field(description="vertical sigma of each prior factor [m]")
    whitened_residual: Distribution = Field(description="prior residual / its sigma at the solution (Mahalanobis)")
    downweighted: int = Field(description="priors the robust loss weights below 0.5 at the solution")
    downweighted_frame_ids: list[int] = Field(description="the first 20 of them")


class Timing(Section):
    """Wall time per phase [s]."""

    build: float
    solve: float
    covariance: float


class BeforeAfter(Section):
    before: Distribution
    after: Distribution


class LargestCorrection(Section):
    frame_id: int
    dt_m: float = Field(description="translation change [m]")
    dR_deg: float = Field(description="rotation change [deg]")


class PoseCorrection(Section):
    dt_m: Distribution = Field(description="translation change per pose [m]")
    dR_deg: Distribution = Field(description="rotation change per pose [deg]")
    largest: list[LargestCorrection]


class BetweenResiduals(Section):
    """Between-factor residuals against the fused relative motions (empty with fewer than two frames)."""

    translation_m: Distribution | None = None
    rotation_deg: Distribution | None = None
    translation_normalised: Distribution | None = Field(None, description="translation / its sigma")
    rotation_normalised: Distribution | None = Field(None, description="rotation / its sigma")


class BetweenBeforeAfter(Section):
    before: BetweenResiduals
    after: BetweenResiduals


class WorstFrame(Section):
    frame_id: int
    median_after_px: OptFloat
    median_before_px: OptFloat
    observations: int


class Diagnostics(Section):
    reprojection_px: BeforeAfter = Field(description="reprojection error per observation [px]")
    pose_correction: PoseCorrection
    between_residuals: BetweenBeforeAfter
    enu_prior_residual_m: BeforeAfter = Field(description="pose centre to its ENU prior [m]")
    worst_frames: list[WorstFrame] = Field(description="largest median reprojection error after refinement")


class ApeStats(Section):
    """evo APE statistics (unit of the field holding them)."""

    max: float
    mean: float
    median: float
    min: float
    rmse: float
    sse: float
    std: float


class PoseApe(Section):
    translation_m: ApeStats
    rotation_deg: ApeStats


class PosesEvaluation(Section):
    fused: PoseApe
    refined: PoseApe


class MatchedError(Section):
    matched: int
    unmatched_landmarks: int
    error_m: Distribution = Field(description="landmark to matched true apple [m]")


class PairedError(Section):
    landmarks: int = Field(description="landmarks matched to the same apple before and after")
    initial_error_m: Distribution
    refined_error_m: Distribution


class LandmarksEvaluation(Section):
    initial: MatchedError
    refined: MatchedError
    paired: PairedError


class CountEvaluation(Section):
    landmarks: int
    true_apples_seen: int = Field(description="true apples visible in at least min_frames frames")
    min_frames: int
    true_apples: int
    ratio: OptFloat = Field(description="landmarks / true_apples_seen")


class Evaluation(Section):
    """Against the synthetic twin's truth, or ``skipped`` and why."""

    frame: str = Field(description="in which ENU frame truth was compared")
    frames_compared: int
    median_fused_offset_m: OptFloat = Field(description="median fused camera to true camera distance [m]")
    skipped: str | None = None
    poses: PosesEvaluation | None = None
    landmarks: LandmarksEvaluation | None = None
    count: CountEvaluation | None = None


class GroundTilt(Report):
    """The first solve's tilt measured on the LiDAR's ground; it levels the estimated camera-IMU rotation."""

    roll_deg: float = Field(description="tilt about the driving direction (right-hand rule) [deg]")
    pitch_deg: float = Field(description="tilt about the vehicle's left axis (right-hand rule) [deg]")
    scans: list[int] = Field(description="straight-driving scans fitted, one way and the other")
    spread_deg: float = Field(description="per-scan spread (MAD-sd) of the ground's rise to the left [deg]")
    terrain_slope_deg: list[float] = Field(description="the terrain's slope across and along the passes [deg]")


class RefineReport(Report):
    """``refine_report.json``; everything after ``problem`` is absent when there was nothing to refine."""

    solver: str = Field(description="refine.solver")
    dropped: Dropped
    problem: Problem
    status: str = Field(description="'refined' or why nothing was refined")
    association: Association | None = None
    ground_tilt: list[GroundTilt] | None = Field(None, description="each levelling round's measured tilt")
    gnss_priors: GnssPriors | None = None
    converged: bool | None = None
    iterations: int | None = None
    error_initial: float | None = Field(None, description="graph error before the solve")
    error_final: float | None = None
    error_history: list[float] | None = Field(None, description="graph error after each iteration")
    solver_phases: dict[str, float] | None = Field(None, description="solver-specific phase figures")
    timing_s: Timing | None = None
    diagnostics: Diagnostics | None = None
    evaluation: Evaluation | None = None
