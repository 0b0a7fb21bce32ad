"""Tracker benchmark on the synthetic twin, shaped like the paper's Table 1 (TrackEval, MOTChallenge 2D boxes).

Generates the twin once with the sim package (``sim.generate``, into ``CACHE/PRESET``), reads its bag through the
pipeline's own ``ingest`` and ``georef`` stages, detects apples with the ``detect`` stage (the
``color`` backend by default; ``--detections truth`` feeds the labelled truth boxes instead, to
separate association from detection), then runs every tracker through the ``track`` stage and
scores its MOTChallenge export with TrackEval (``MotChallenge2DBox``, IoU 0.5, no MOT17
preprocessing) against the twin's MOT truth. The ``points`` tracker runs with each motion-prior
mode (poses, velocity, none). frames/s is the track stage's wall time over the run's frames in one
process (serial partitions; for the ``points`` tracker it includes reading and decoding the JPEG
frames). The machine may be shared: timings are noisy, rerun for stable numbers.

    python bench/track.py [--cache /tmp/bench-cache] [--preset demo] [--width W --height H --fps F --duration S]
                          [--detections color|truth]
                          [--trackers points hungarian sort bytetrack] [--modes poses velocity none]
                          [--no-sequential] [--json out.json] [--rebuild]
"""

from __future__ import annotations

import argparse
import configparser
import json
import logging
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

import pyarrow as pa  # noqa: E402
import pyarrow.parquet as pq  # noqa: E402

log = logging.getLogger("bench.track")


@dataclass
class Twin:
    """A generated twin and the pipeline inputs read from its bag (cached as Parquet beside it)."""

    folder: Path
    frames: object
    """TableRef of the FRAMES artifact"""
    camera: pa.Table
    frame_poses: pa.Table
    gt_file: Path
    seq_length: int
    size: tuple[int, int]
    fps: float

    @property
    def n_frames(self) -> int:
        return self.frames.num_rows


def ensure_twin(cache: Path, preset: str, **overrides) -> Path:
    """The twin's output folder under ``cache``, generated with the sim package when absent.

    ``overrides`` (width_px, height_px, fps, max_duration_s) go to ``sim.with_overrides`` and name the folder.
    """
    from sim import generate, with_overrides
    from sim import preset as sim_preset

    tag = "".join(f"-{k.split('_')[0]}{v:g}" for k, v in sorted(overrides.items()) if v is not None)
    out = cache / f"{preset}{tag}"
    if not (out / "truth" / "scene.json").is_file():
        params = with_overrides(sim_preset(preset), **overrides)
        log.info("generating the twin %s into %s", preset + tag, out)
        generate(params, out, seed=0)
    return out


def load_twin(folder: Path, rebuild: bool = False) -> Twin:
    """Ingest and geo-reference the twin's bag with the pipeline's stages (cached under ``folder/inputs``)."""
    from schemas import georef as gs
    from schemas import sensors as ss
    from schemas.ground_truth import read_scene, truth_path
    from schemas.table import TableRef, read_table

    scene = read_scene(folder / "truth")
    inputs = folder / "inputs"
    names = {"frames": ss.FRAMES, "camera": ss.CAMERA, "frame_poses": gs.FRAME_POSES}
    if rebuild or not all((inputs / f"{n}.parquet").is_file() for n in names):
        _ingest(folder / scene["bag"], inputs)
    ini = configparser.ConfigParser()
    ini.read(truth_path(folder / "truth", "mot_seqinfo"))
    seq = ini["Sequence"]
    return Twin(folder, TableRef(str(inputs / "frames.parquet"), ss.FRAMES),
                read_table(str(inputs / "camera.parquet"), ss.CAMERA),
                read_table(str(inputs / "frame_poses.parquet"), gs.FRAME_POSES),
                truth_path(folder / "truth", "mot_gt"), int(seq["seqLength"]),
                (int(seq.get("imWidth", 0)), int(seq.get("imHeight", 0))), float(seq.get("frameRate", "nan")))


def _ingest(bag: Path, inputs: Path) -> None:
    from schemas import sensors as ss
    from stages.georef import GeorefConfig, georef
    from stages.ingest import IngestConfig, ingest

    inputs.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    writer = pq.ParquetWriter(str(inputs / "frames.parquet.tmp"), ss.FRAMES.arrow())
    small: dict[str, list[pa.Table]] = {}
    for name, chunk in ingest([bag], config=IngestConfig()):
        if name == "frames":
            writer.write_table(chunk)  # one chunk = one row group, as the engine writes it
        elif isinstance(chunk, pa.Table):
            small.setdefault(name, []).append(chunk)
    writer.close()
    tables = {k: pa.concat_tables(v) for k, v in small.items()}
    geo = georef(tables["gnss"], tables["poses_fused"], tables["frame_index"], config=GeorefConfig())
    pq.write_table(tables["camera"], str(inputs / "camera.parquet"))
    pq.write_table(geo["frame_poses"], str(inputs / "frame_poses.parquet"))
    (inputs / "frames.parquet.tmp").replace(inputs / "frames.parquet")
    log.info("ingest + georef of %s: %.1f s", bag, time.perf_counter() - t0)


def detections(twin: Twin, source: str, rebuild: bool = False) -> tuple[pa.Table, float]:
    """DETECTIONS of the twin (cached) and the detect stage's frames/s (NaN when read from the cache)."""
    from schemas import perception as ps
    from schemas.table import read_table

    path = twin.folder / "inputs" / f"detections_{source}.parquet"
    if path.is_file() and not rebuild:
        return read_table(str(path), ps.DETECTIONS), float("nan")
    t0 = time.perf_counter()
    if source == "truth":
        table = truth_detections(twin)
    else:
        from stages.detect import DetectConfig, detect

        table = detect(twin.frames, twin.camera, config=DetectConfig(backend=source))["detections"]
    fps = twin.n_frames / (time.perf_counter() - t0)
    pq.write_table(table, str(path))
    return table, fps


def truth_detections(twin: Twin) -> pa.Table:
    """The labelled truth boxes as detections (score 1): a perfect detector."""
    from schemas import perception as ps
    from stages.common.mot import read_mot_truth

    gt = read_mot_truth(twin.gt_file)
    order = np.lexsort((gt[:, 1], gt[:, 0]))
    gt = gt[order]
    fid = gt[:, 0].astype(np.int64) - 1
    det_id = np.concatenate([np.arange(c) for c in np.unique(fid, return_counts=True)[1]]) if len(fid) else []
    return ps.DETECTIONS.table({"frame_id": fid, "det_id": det_id, "x1_px": gt[:, 2], "y1_px": gt[:, 3],
                                "x2_px": gt[:, 2] + gt[:, 4], "y2_px": gt[:, 3] + gt[:, 5],
                                "score": np.ones(len(fid)), "class_id": np.zeros(len(fid))})


def run_trackers(twin: Twin, det: pa.Table, variants: dict[str, dict], mot_dir: Path) -> dict[str, dict]:
    """Run each named track-config variant; returns name -> {fps, mot path, report}."""
    from stages.common.mot import write_mot
    from stages.track import TrackConfig, track

    out = {}
    for name, cfg in variants.items():
        config = TrackConfig.model_validate(cfg)
        t0 = time.perf_counter()
        res = track(twin.frames, det, twin.frame_poses, twin.camera, config=config)
        wall = time.perf_counter() - t0
        path = mot_dir / f"{name}.txt"
        write_mot(res["tracks"], path)
        out[name] = {"fps": twin.n_frames / wall, "wall_s": wall, "mot": path, "report": res["track_report"]}
        log.info("%-16s %6.1f frames/s, %d tracks", name, out[name]["fps"], res["track_report"]["tracks"]["kept"])
    return out


def variants_for(trackers: list[str], modes: list[str], sequential: bool) -> dict[str, dict]:
    """Track-config variants: ``points`` once per motion-prior mode (and, with ``sequential``, once in a
    single window, to measure what the window stitching costs), each baseline once."""
    v: dict[str, dict] = {}
    for t in trackers:
        if t == "points":
            for m in modes:
                v[f"points[{m}]"] = {"tracker": "points", "motion_prior": {"mode": m}}
            if sequential:
                v[f"points[{modes[0]},1 window]"] = {"tracker": "points", "motion_prior": {"mode": modes[0]},
                                                    "windows": {"frames": 0}}
        else:
            v[t] = {"tracker": t}
    return v


def format_table(scores: dict, runs: dict, title: str) -> str:
    head = f"{'Tracker':<24}{'HOTA':>7}{'DetA':>7}{'AssA':>7}{'MOTA':>7}{'IDF1':>7}{'#IDs':>7}{'#GT IDs':>9}" \
           f"{'IDSW':>6}{'frames/s':>10}"
    lines = [title, head, "-" * len(head)]
    for name, s in scores.items():
        lines.append(f"{name:<24}{s.hota:7.2f}{s.deta:7.2f}{s.assa:7.2f}{s.mota:7.2f}{s.idf1:7.2f}{s.ids:7d}"
                     f"{s.gt_ids:9d}{s.id_switches:6d}{runs[name]['fps']:10.1f}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cache", type=Path, default=Path("/tmp/bench-cache"), help="twin and intermediate files")
    ap.add_argument("--preset", default="demo", help="twin preset (sim.preset names: tiny, demo, paper)")
    ap.add_argument("--width", type=int, help="override the preset's camera width [px]")
    ap.add_argument("--height", type=int, help="override the preset's camera height [px]")
    ap.add_argument("--fps", type=float, help="override the preset's frame rate [1/s]")
    ap.add_argument("--duration", type=float, help="stop the twin's recording after this long [s]")
    ap.add_argument("--detections", default="color", help="detect backend (color, onnx) or 'truth'")
    ap.add_argument("--trackers", nargs="+", default=["points", "hungarian", "sort", "bytetrack"])
    ap.add_argument("--modes", nargs="+", default=["poses", "velocity", "none"], help="points motion-prior modes")
    ap.add_argument("--no-sequential", action="store_true", help="skip the single-window run of points")
    ap.add_argument("--json", type=Path, help="also write the table as JSON here")
    ap.add_argument("--rebuild", action="store_true", help="re-ingest and re-detect instead of using the cache")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")

    from stages.track.evaluate import evaluate_mot

    twin = load_twin(ensure_twin(args.cache, args.preset, width_px=args.width, height_px=args.height, fps=args.fps,
                                 max_duration_s=args.duration), args.rebuild)
    det, det_fps = detections(twin, args.detections, args.rebuild)
    runs = run_trackers(twin, det, variants_for(args.trackers, args.modes, not args.no_sequential), twin.folder / "mot" / args.detections)
    scores = evaluate_mot(twin.gt_file, twin.seq_length, {k: v["mot"] for k, v in runs.items()},
                          twin.folder / "trackeval" / args.detections, seq=args.preset, image_size=twin.size)
    title = (f"Tracking on the twin's {args.preset} preset ({twin.n_frames} frames {twin.size[0]}x{twin.size[1]} at "
             f"{twin.fps:g} fps, "
             f"detections: {args.detections}, {det.num_rows} boxes"
             + (f", detect {det_fps:.1f} frames/s" if np.isfinite(det_fps) else "") + ")\n"
             "TrackEval MotChallenge2DBox, IoU 0.5; HOTA/DetA/AssA/MOTA/IDF1 in %")
    print(format_table(scores, runs, title))
    if args.json:
        args.json.write_text(json.dumps({k: {**scores[k].as_dict(), "frames_per_s": runs[k]["fps"],
                                             "report": runs[k]["report"]} for k in scores}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
