"""The ``apple_changes.json`` report: how date B's map was aligned onto date A's and what changed."""

from __future__ import annotations

from pydantic import Field

from schemas.reports.base import Report, Section


class AlignmentSection(Section):
    """Date B's map moved onto date A's."""

    yaw_deg: float = Field(description="block yaw of date B's map onto date A's [deg]")
    translation_m: list[float] = Field(description="block translation east, north, up [m]")
    pairs: int = Field(description="mutual-nearest pairs of the last block fit")
    local_offset_median_m: float = Field(description="median length of the local offsets after the block fit [m]")
    matched_distance_median_m: float | None = Field(description="median distance of the matched pairs after "
                                                    "alignment [m]; null without matches")


class CountsSection(Section):
    """Apples per status (schemas.changes.STATUSES)."""

    matched: int
    gone: int
    new: int
    unseen_on_b: int
    unseen_on_a: int


class GrowthSection(Section):
    """Radius change of the matched apples."""

    block_median_mm: float = Field(description="median radius change of the confident pairs (the size term's "
                                   "centre) [mm]")
    median_mm: float | None = Field(description="median radius change of all matched apples [mm]")
    mean_sd_mm: float | None = Field(description="mean standard deviation of one apple's change [mm]")


class TruthSection(Section):
    """Against the twins' apple identities (both dates synthetic): evaluation only."""

    apples_on_both: int = Field(description="true apples with a landmark on both dates")
    correct_pairs: int = Field(description="matched pairs whose two landmarks are the same true apple")
    matched_pairs: int = Field(description="all matched pairs")
    precision: float | None = Field(description="correct pairs / matched pairs")
    recall: float | None = Field(description="apples on both dates with a correct pair / apples on both dates")
    growth_mae_mm: float | None = Field(description="mean absolute error of the measured radius change of the "
                                        "correct pairs against the true change [mm]")
    growth_bias_mm: float | None = Field(description="mean signed error of that change [mm]")
    true_growth_median_mm: float | None = Field(description="median true radius change of those apples [mm]")
    gone_true_share: float | None = Field(description="apples called gone that truly dropped (not in date B's "
                                          "truth) / apples called gone")


class ChangesReport(Report):
    """``apple_changes.json``."""

    run_a: str
    run_b: str
    alignment: AlignmentSection
    counts: CountsSection
    growth: GrowthSection
    truth: TruthSection | None = None
