"""Stage refine: factor-graph refinement of frame poses and apple landmarks (GTSAM), with diagnostics."""

from __future__ import annotations

import logging
import time
from dataclasses import replace
from functools import partial
from pathlib import Path

import gtsam
import numpy as np
import pyarrow as pa

from schemas import landmarks as ls
from schemas.errors import StageError
from schemas.reports.georef import GeorefReport
from schemas.table import TableRef
from stages.common.poses import Poses
from stages.common.tf_tree import camera_lidar
from stages.refine.config import CrossSideConfig, DuplicatesConfig, RefineConfig
from stages.refine.covariance import landmark_covariances
from stages.refine.diagnostics import observation_errors_px, summarise
from stages.refine.duplicates import Duplicates, find_duplicates, merge_landmarks
from stages.refine.evaluate import evaluate
from stages.refine.gnss import prior_report
from stages.refine.graph import Closures, Graph, initial_values, paper_graph
from stages.refine.ground_tilt import GroundTilt, ground_tilt, scan_slopes
from stages.refine.imu import imu_factors, relevelled
from stages.refine.imu_factors import ImuFactors
from stages.refine.pairing import combine, find_cross_side, find_fragments
from stages.refine.problem import Problem, build_problem
from stages.refine.solvers import SOLVERS, SolveResult, Solver
from stages.refine.state import State, extract
from stages.refine.switches import find_switches, split_landmarks
from stages.refine.tables import landmarks_table, observations_table, poses_table

log = logging.getLogger(__name__)


def refine(frame_poses: pa.Table, camera: pa.Table, landmarks_init: pa.Table, observations: pa.Table,
           truth: Path | None, *, config: RefineConfig, georef: GeorefReport | None = None,
           imu: pa.Table | None = None, lidar: TableRef | None = None, transforms: pa.Table | None = None,
           sensor_frames: pa.Table | None = None, tracks: pa.Table | None = None) -> dict:
    """Refine poses and landmarks jointly (paper section 3.9).

    Inputs: ``frame_poses`` (schemas.georef.FRAME_POSES: fused camera-to-ENU poses, ENU translation priors;
    frames with a non-finite pose are left out), ``camera`` (schemas.sensors.CAMERA), ``landmarks_init`` and
    ``observations`` (schemas.landmarks; accepted landmarks and their observations), ``truth`` (the synthetic
    twin's truth folder, or None) and optionally ``georef`` (the georef report, whose ENU origin places the
    truth in the run's frame), and ``imu`` (schemas.sensors.IMU, or None or empty: no IMU factors; the gyro
    and AHRS roll/pitch factors of :mod:`stages.refine.imu` join every solve after the first), with ``lidar``
    (schemas.sensors.LIDAR, lazy), ``transforms`` and ``sensor_frames`` (ingest's /tf_static and sensor frame
    ids) the LiDAR's ground levels an estimated camera-IMU rotation (:mod:`stages.refine.ground_tilt`).
    ``tracks`` (schemas.perception.TRACKS, or None) tells which boxes were detections and which the tracker
    carried on without one (:mod:`stages.refine.switches` uses it).

    Outputs: ``poses_refined`` (every frame with a finite pose), ``landmarks_refined`` (every accepted
    landmark, with its 3x3 marginal covariance [m^2]) and ``refine_report`` (solver, convergence, timings,
    what was left out, diagnostics before/after, and the evaluation against truth when given).
    """
    t0 = time.perf_counter()
    problem, dropped = build_problem(frame_poses, camera, landmarks_init, observations,
                                     inliers_only=config.observations == "inliers", tracks=tracks)
    problem0 = problem
    report: dict = {"solver": config.solver, "dropped": dropped,
                    "problem": {"frames": problem.n_frames, "landmarks": problem.n_landmarks,
                                "observations": int(len(problem.obs_frame))}}
    if problem.n_frames == 0:
        report["status"] = "nothing to refine: no frame has a finite pose"
        log.warning("refine: %s", report["status"])
        return {"poses_refined": ls.POSES_REFINED.empty(), "landmarks_refined": ls.LANDMARKS_REFINED.empty(),
                "observations_refined": observations, "refine_report": report}
    t1 = time.perf_counter()
    solve = SOLVERS.lookup(config.solver)
    rounds: list[dict] = []
    graph, result = _solve(problem, config, solve)
    first = _state(problem, result)
    level = partial(_ground_tilt, imu, lidar, transforms, sensor_frames, camera, problem, config=config)
    tilt = level(first)
    tilts = [tilt] if tilt is not None else []
    inertial = imu_factors(imu, first.R, first.t, problem.stamp_ns, config.imu, tilt)
    if inertial is not None:
        # the better poses take a tighter merge threshold (RefineConfig.imu.association_max_median_px)
        config = config.model_copy(update={"association": config.association.model_copy(
            update={"max_median_px": config.imu.association_max_median_px})})
        graph, result = _solve(problem, config, solve, inertial=inertial, start=first)
        for _ in range(config.imu.ground_tilt.rounds - 1 if tilt is not None else 0):
            state = _state(problem, result)
            again = level(state)
            if again is None:
                break
            tilts.append(again)
            if np.degrees(np.hypot(again.roll_rad, again.pitch_rad)) < config.imu.ground_tilt.min_correction_deg:
                break
            inertial = relevelled(imu, inertial, again, state.R, state.t, problem.stamp_ns, config.imu)
            graph, result = _solve(problem, config, solve, inertial=inertial, start=state)
    if tilts:
        report["ground_tilt"] = [_tilt_report(t) for t in tilts]
    closures = None
    cs = config.association.cross_side
    for _ in range(cs.alignment_rounds if cs.enabled and cs.mode == "closure" else 0):
        state = _state(problem, result)
        closures = _closures(problem, graph, result.values, state, cs)
        graph, result = _solve(problem, config, solve, closures, inertial, start=state)
    new_id = _first_new_id(landmarks_init, observations)
    for _ in range(config.association.rounds):
        entering, sw = problem.n_landmarks, config.association.switches
        state = _state(problem, result)
        split = find_switches(problem, state, sw)
        splits = []
        if split.records:
            log.info("refine association: %d landmarks split where their track switched apples", len(split.records))
            problem, ids = split_landmarks(problem, split, new_id, sw.max_views)
            splits = [{**r, "new_landmark": int(i)} for r, i in zip(split.records, ids.tolist(), strict=True)]
            # the new landmarks start at their prior points, the others where the last solve left them
            start = State(state.R, state.t, np.vstack([state.X, problem.point[len(state.X):]]))
            graph, result = _solve(problem, config, solve, closures, inertial, start=start)
            state = _state(problem, result)
        assoc, _ = _associate(problem, graph, result.values, state, config.association)
        rounds.append({"landmarks": entering, "splits": splits, "pairs_tested": assoc.tested,
                       "pairs_passed": assoc.passed, "groups": len(assoc.merges),
                       "merged": int(sum(len(m["merged"]) for m in assoc.merges)), "merges": assoc.merges})
        if not assoc.merges:
            break
        closures = _remap(closures, assoc.survivor)
        problem = merge_landmarks(problem, assoc, config.association.max_views)
        start = State(state.R, state.t, state.X[assoc.survivor == np.arange(len(assoc.survivor))])
        graph, result = _solve(problem, config, solve, closures, inertial, start=start)
    report["problem"]["factors"] = graph.kinds
    report["association"] = {"rounds": rounds, "landmarks_in": report["problem"]["landmarks"],
                             "landmarks_out": problem.n_landmarks}
    t2 = time.perf_counter()
    before = State(problem.R, problem.t, problem.point)
    after = extract(result.values, problem.n_frames, problem.n_landmarks)
    cov = landmark_covariances(graph, result.values)
    t3 = time.perf_counter()
    report["gnss_priors"] = prior_report(problem, after.t, config)
    report.update({
        "status": "refined", "converged": result.converged, "iterations": result.iterations,
        "error_initial": result.initial_error, "error_final": result.final_error, "error_history": result.history,
        "solver_phases": result.phases,
        "timing_s": {"build": t1 - t0, "solve": t2 - t1, "covariance": t3 - t2},
        "diagnostics": summarise(problem, before, after, config.between_translation_sigma_m,
                                 config.between_rotation_sigma_deg, config.worst_frames),
    })
    if truth is not None:
        report["evaluation"] = evaluate(Path(truth), problem, before, after, config, georef)
    eb, ea = observation_errors_px(problem, before), observation_errors_px(problem, after)
    rp = report["diagnostics"]["reprojection_px"]
    log.info("refine (%s): %d frames, %d landmarks, %d observations; reprojection median %.2f -> %.2f px, "
             "%d iterations%s", config.solver, problem.n_frames, problem.n_landmarks, len(problem.obs_frame),
             rp["before"].get("median", float("nan")), rp["after"].get("median", float("nan")), result.iterations,
             "" if result.converged else " (not converged)")
    return {"poses_refined": poses_table(problem, before, after),
            "landmarks_refined": landmarks_table(problem, after, cov, eb, ea),
            "observations_refined": observations_table(observations, problem0, problem), "refine_report": report}


def _first_new_id(landmarks_init: pa.Table, observations: pa.Table) -> int:
    """The id of the first landmark a split creates: above every track id of the run's landmarks and
    observations (accepted or not), so that no id names two landmarks."""
    ids = [t.column("track_id").to_numpy() for t in (landmarks_init, observations) if t.num_rows]
    return int(max(int(a.max()) for a in ids)) + 1 if ids else 0


def _tilt_report(tilt: GroundTilt) -> dict:
    return {"roll_deg": float(np.degrees(tilt.roll_rad)), "pitch_deg": float(np.degrees(tilt.pitch_rad)),
            "scans": list(tilt.scans), "spread_deg": float(np.degrees(tilt.spread_rad)),
            "terrain_slope_deg": [float(np.degrees(v)) for v in tilt.terrain_rad]}


def _ground_tilt(samples: pa.Table | None, lidar: TableRef | None, transforms: pa.Table | None,
                 sensor_frames: pa.Table | None, camera: pa.Table, problem: Problem, first: State, *,
                 config: RefineConfig) -> GroundTilt | None:
    """The tilt of solved poses ``first`` from the LiDAR's ground, when it is to level an estimated camera-IMU
    rotation (``samples``: the IMU table)."""
    imu = config.imu
    if not (imu.enabled and imu.ground_tilt.enabled and imu.camera_imu_rotation is None) or lidar is None \
            or lidar.num_rows == 0 or samples is None or samples.num_rows == 0:
        return None  # nothing to level: no estimated camera-IMU rotation (the LiDAR is not read)
    cam_frame = camera.column("camera_frame")[0].as_py() if camera.num_rows else ""
    T_cl = camera_lidar(transforms, sensor_frames, cam_frame)
    if T_cl is None:
        log.info("refine: ground tilt: /tf_static has no chain from the LiDAR to the camera; the camera-IMU tilt "
                 "stays the alignment's")
        return None
    poses = Poses.from_arrays(first.R, first.t, problem.frame_id, problem.stamp_ns)
    return ground_tilt(scan_slopes(lidar, poses, T_cl, imu.ground_tilt), imu.ground_tilt)


def _associate(problem: Problem, graph: Graph, values: gtsam.Values, state: State, config: DuplicatesConfig
               ) -> tuple[Duplicates, dict[str, int]]:
    """One association round at the solved ``state`` (``values``: the same, as the solver gave it): the
    reprojection-based merging of :mod:`stages.refine.duplicates`, then fragment and cross-side pairing
    (:mod:`stages.refine.pairing`) of the landmarks it left alone; and how many merges each rule made."""
    parts = {"reprojection": find_duplicates(problem, state, config)}
    rules = [(name, find, cfg) for name, find, cfg, on in (
        ("fragments", find_fragments, config.fragments, config.fragments.enabled),
        ("cross_side", find_cross_side, config.cross_side,
         config.cross_side.enabled and config.cross_side.mode == "merge")) if on]
    cov = landmark_covariances(graph, values) if rules else None
    taken = np.zeros(problem.n_landmarks, bool)
    for name, find, cfg in rules:
        for g in parts[next(reversed(parts))].groups:
            taken[g] = True
        parts[name] = find(problem, state, cov, cfg, taken.copy())
    kinds = {name: len(d.merges) for name, d in parts.items()}
    log.info("refine association: %s", ", ".join(f"{k} {v}" for k, v in kinds.items()))
    return combine(problem, list(parts.values())), kinds


def _closures(problem: Problem, graph: Graph, values: gtsam.Values, state: State, config: CrossSideConfig) -> Closures:
    """Cross-side pairs at the solved ``state`` (``values``: the same, as the solver gave it) as loop closures
    (:func:`stages.refine.graph.closure_factors`)."""
    cov = landmark_covariances(graph, values)
    d = find_cross_side(problem, state, cov, config)
    pairs = np.array(d.groups, np.int64).reshape(-1, 2)
    log.info("refine: %d cross-side loop closures between landmarks", len(pairs))
    return Closures(pairs, cov[pairs[:, 0]] + cov[pairs[:, 1]], config.closure_loss_k)


def _remap(closures: Closures | None, survivor: np.ndarray) -> Closures | None:
    """``closures`` on the landmark rows after a merge (``survivor``: the row each row joins); pairs whose two
    landmarks became one are dropped."""
    if closures is None:
        return None
    keep = np.flatnonzero(survivor == np.arange(len(survivor)))
    new_row = np.full(len(survivor), -1, np.int64)
    new_row[keep] = np.arange(len(keep))
    pairs = new_row[survivor[closures.pairs]]
    ok = pairs[:, 0] != pairs[:, 1]
    return Closures(pairs[ok], closures.cov[ok], closures.loss_k)


def _state(problem: Problem, result: SolveResult) -> State:
    return extract(result.values, problem.n_frames, problem.n_landmarks)


def _solve(problem: Problem, config: RefineConfig, solve: Solver, closures: Closures | None = None,
           inertial: ImuFactors | None = None, start: State | None = None) -> tuple[Graph, SolveResult]:
    """The paper's graph of ``problem`` (with the landmark ``closures`` and the IMU factors) and the solver's
    result on it, from the fused poses and the landmarks' prior points, or (``refine.warm_start``) from the
    state ``start`` of the solve before (rows as ``problem``'s)."""
    if inertial is not None:
        config = config.model_copy(update={"first_pose_rotation_sigma_deg": config.imu.gauge_rotation_sigma_deg,
                                           "first_pose_translation_sigma_m": config.imu.gauge_translation_sigma_m})
    graph = paper_graph(problem, config, closures, inertial.groups if inertial is not None else None)
    if start is not None and config.warm_start:
        graph = replace(graph, initial=initial_values(replace(problem, R=start.R, t=start.t, point=start.X)))
    try:
        t0 = time.perf_counter()
        result = solve(graph, config)
        log.debug("refine: solve of %d landmarks: %d iterations in %.2f s, error %.6g -> %.6g", problem.n_landmarks,
                  result.iterations, time.perf_counter() - t0, result.initial_error, result.final_error)
        return graph, result
    except RuntimeError as exc:  # GTSAM raises RuntimeError subclasses (indeterminant system, ...)
        raise StageError(f"refine: solver {config.solver!r} failed on {problem.n_frames} frames, "
                         f"{problem.n_landmarks} landmarks, {len(problem.obs_frame)} observations: {exc}") from exc


__all__ = ["RefineConfig", "refine"]
