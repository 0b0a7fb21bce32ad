"""Configuration of the placerec stage: keyframes, row segments, descriptors, the FAISS index, the query."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from stages.config import StageConfig


class ScanContextConfig(StageConfig):
    """Scan Context (Kim & Kim, IROS 2018): max height per polar bin, a ring key, a column-shift distance."""

    rings: int = Field(20, ge=2)
    """radial bins [count] (the paper's 20)"""
    sectors: int = Field(60, ge=4)
    """azimuthal bins [count] (the paper's 60, 6 deg each)"""
    max_range_m: float = Field(20.0, gt=0)
    """outer radius of the last ring [m]. Scan Context's 80 m is for streets; an orchard block's corridors are
    3.5 m apart and a 16-beam scan holds little beyond ~20 m. Chosen on the training twins (orchards 1000 and
    1001, two dates each, never the evaluation orchards; `python -m bench.placerec_recall --seeds 1000 1001
    --methods scan_context --sc-range R`): Recall@1 at 10 m / same corridor 0.746 (R = 10 m), 0.807 (15),
    0.801 (20), 0.734 (40), 0.686 (80)"""
    height_offset_m: float = 2.0
    """added to every point's height so the ground is above zero; empty bins hold 0 (Scan Context's 2 m) [m]"""
    candidates: int = Field(10, ge=1)
    """nearest ring keys re-ranked by the column-shift distance (the paper's 10) [count]"""


class IndexConfig(StageConfig):
    """The FAISS index of the key vectors."""

    kind: Literal["auto", "flat", "ivfpq"] = "auto"
    """flat L2 (exact), IVF-PQ (approximate, compact), or auto: IVF-PQ from ivfpq_min_entries on"""
    ivfpq_min_entries: int = Field(50_000, ge=1)
    """database size from which auto picks IVF-PQ [entries]"""
    nlist: int = Field(0, ge=0)
    """IVF inverted lists; 0: 4 * sqrt(entries) [count]"""
    nprobe: int = Field(16, ge=1)
    """inverted lists visited per query [count]"""
    pq_m: int = Field(10, ge=1)
    """PQ sub-quantisers; the largest divisor of the key length not above this is used [count]"""
    pq_bits: int = Field(8, ge=1, le=16)
    """bits per sub-quantiser code [bits]"""
    seed: int = Field(0, ge=0)
    """k-means seed of the IVF-PQ training (same keys, same index)"""


class PlacerecConfig(StageConfig):
    """Place recognition across traversals: keyframes, segments, descriptors, index and the cross-run query."""

    keyframe_spacing_m: float = Field(0.5, gt=0)
    """a scan becomes a keyframe each time the travelled distance passes a multiple of this (the paper's
    0.5 m anchor spacing) [m]"""
    turn_deg_per_m: float = Field(8.0, gt=0)
    """heading change per metre of travel above which a keyframe is in a turn, not a row segment [deg/m]"""
    heading_window_m: float = Field(1.0, gt=0)
    """travel either side of a keyframe over which its heading and turn rate are measured [m]"""
    max_pose_gap_s: float = Field(0.5, gt=0)
    """a scan needs fused poses within this time on both sides to get a position [s]"""
    descriptor: Literal["scan_context", "scdce3d", "mean_pool"] = "scan_context"
    """scan_context (handcrafted, no training), scdce3d (the paper's network) or mean_pool (its
    PointNetVLAD-like mean-pooling baseline); learned ones load ``weights``"""
    weights: str | None = None
    """weights of a learned descriptor (torch state dict); unset: the committed
    stages/placerec/weights/<descriptor>.pt"""
    points_per_scan: int = Field(4096, ge=16)
    """points a learned descriptor reads per scan, sampled deterministically (the paper's 10k) [count]"""
    scan_context: ScanContextConfig = ScanContextConfig()
    """Scan Context bins and re-ranking"""
    index: IndexConfig = IndexConfig()
    """the FAISS index"""
    reference_run: str | None = None
    """query every keyframe against this run's placerec index (written by its own placerec stage); unset: no query"""
    top_k: int = Field(5, ge=1)
    """candidates kept per query keyframe (Recall@5) [count]"""
