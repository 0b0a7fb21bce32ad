"""``orchard eval-detect``: precision, recall, F1 and AP50 of a detector backend on a labelled image set."""

from __future__ import annotations

import argparse
from pathlib import Path

from pipeline.argtypes import finite_float, positive_int

EPILOG = """examples:
  orchard eval-detect ../shared/data/apple_images_applebbch81      (the project's trained detector, the default)
  orchard eval-detect ../shared/data/apple_images_applebbch81 --backend color --figures /tmp/figs --json /tmp/m.json
  orchard eval-detect DATASET --backend onnx --model yolov8n-apple.onnx --runtime onnxruntime
  orchard eval-detect ../shared/data/apple_images_applebbch81 --model stages/detect/weights/apple_det_320.onnx \
      --input-size 320                     (the project's trained detector at the 640 px tiles' trained scale)
  orchard eval-detect DATASET --config data/runs/demo.yaml        (the run's detect section)
  orchard eval-detect ../shared/data/apple_images_applebbch81_train --backend color --fit-score
                                           (refit detect.color.score_weights; never on an evaluation set)

  orchard sim tiny --out /tmp/twin && orchard eval-detect /tmp/twin
                                           (the twin: its bag's frames against truth/mot/gt/gt.txt)
  orchard eval-detect TRUTH/mot --frames data/artifacts/RUN/ingest/frames.parquet --stride 10
                                           (MOT truth with the frames of an ingested run)

DATASET: a folder with images/ + labels_yolo/ (or labels/) YOLO txt, a COCO instances.json, MOT
ground truth gt/gt.txt with its frames in img1/ or in a FRAMES artifact (--frames), or a twin folder
written by `orchard sim` (its bag is read by ingest; the camera's fx sets the expected apple size).
"""


def register(subparsers) -> None:
    p = subparsers.add_parser("eval-detect", help="score a detector against labelled boxes (P, R, F1, AP50)",
                              epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("dataset", metavar="DATASET", type=Path,
                   help="labelled image folder (YOLO txt, COCO, MOT) or a twin folder from `orchard sim`")
    p.add_argument("--backend", choices=("color", "onnx"), help="detector backend (default: the config's; onnx, the project's trained model, "
                   "unless --diameter-px names the color backend's apple size)")
    p.add_argument("--model", metavar="PATH", help="ONNX model file (sets --backend onnx)")
    p.add_argument("--runtime", choices=("opencv", "onnxruntime"), help="ONNX inference engine")
    p.add_argument("--class-id", type=int, metavar="N", help="class index of apples in the model and the labels")
    p.add_argument("--input-size", type=positive_int, metavar="PX",
                   help="ONNX network input side (the model's; default: the config's, the project model's 640x368)")
    p.add_argument("--format", choices=("auto", "yolo", "coco", "mot"), default="auto", help="label format")
    p.add_argument("--frames", type=Path, metavar="PARQUET",
                   help="images of MOT ground truth from a FRAMES artifact (a run's ingest/frames.parquet)")
    p.add_argument("--iou", type=finite_float(0.0, 1.0), default=0.5, help="IoU for a hit (default 0.5: AP50)")
    p.add_argument("--conf", type=float, metavar="T", help="operating score threshold (default: the config's; 0.39 for the project's model, "
                   "else the paper's 0.55)")
    p.add_argument("--diameter-px", type=float, metavar="PX", help="expected apple diameter for the color backend (sets --backend color)")
    p.add_argument("--config", type=Path, metavar="YAML", help="detect settings: a run config or a bare detect section")
    p.add_argument("--figures", type=Path, metavar="DIR", help="write one figure per image (true and predicted boxes)")
    p.add_argument("--json", type=Path, metavar="FILE", help="write the metrics as JSON")
    p.add_argument("--limit", type=positive_int, metavar="N", help="only the first N images (by name, after --stride)")
    p.add_argument("--stride", type=positive_int, default=1, metavar="K", help="every K-th image only (long sequences)")
    p.add_argument("--fit-score", action="store_true",
                   help="fit the color score weights on DATASET and print them as YAML (a tuning set only)")
    p.set_defaults(func=cmd_eval_detect)


def _config(args):
    from pipeline.config import validate_section
    from pipeline.errors import ConfigError
    from pipeline.yamlsafe import load_config_yaml, read_config_text
    from stages.detect.config import DetectConfig

    data: dict = {}
    if args.config is not None:
        doc = load_config_yaml(read_config_text(args.config, str(args.config)), str(args.config)) or {}
        if not isinstance(doc, dict):
            raise ConfigError(f"{args.config}: a detect config is a mapping, got {type(doc).__name__}")
        from pipeline.config import EXTENDS, RunConfig, run_config_data

        # a run config (it has run-level sections) contributes its detect section, with the runs it extends;
        # anything else is one
        if set(doc) & {*RunConfig.model_fields, EXTENDS}:
            data = dict(run_config_data(args.config, str(args.config)).get("detect") or {})
        else:
            data = dict(doc)
        onnx = data.get("onnx")
        if isinstance(onnx, dict) and isinstance(onnx.get("model_path"), str):
            # a run config names the committed models as ${PROJECT}/..., the project root (as `orchard run` reads it)
            from pipeline.runs import expand_project

            root = Path(__file__).resolve().parents[2]
            data["onnx"] = {**onnx, "model_path": expand_project(onnx["model_path"], root)}
    if args.model:
        data["backend"] = "onnx"
        data.setdefault("onnx", {})["model_path"] = args.model
    if args.diameter_px is not None and not args.model:
        data["backend"] = "color"
    if args.backend:
        data["backend"] = args.backend
    if args.runtime:
        data.setdefault("onnx", {})["runtime"] = args.runtime
    if args.class_id is not None:
        data.setdefault("onnx", {})["class_id"] = args.class_id
    if args.input_size is not None:
        data.setdefault("onnx", {})["input_size"] = args.input_size
    if args.conf is not None:
        data["conf_threshold"] = args.conf
    if args.diameter_px is not None:
        data.setdefault("color", {})["apple_diameter_px"] = args.diameter_px
    return validate_section(DetectConfig, data, f"{args.config or 'command line'}: detect")


def cmd_eval_detect(args) -> int:
    import tempfile

    with tempfile.TemporaryDirectory(prefix="orchard-eval-detect-") as tmp:
        return _evaluate(args, Path(tmp))


def _evaluate(args, tmp: Path) -> int:
    import json

    import numpy as np

    from stages.detect import with_expected_size
    from stages.detect.evaluation_set import load_evaluation_set
    from stages.ingest import ingest_camera

    cfg = _config(args)
    # the pipeline layer joins the stages: a twin's bag is read by ingest, on behalf of detect's loader
    data = load_evaluation_set(args.dataset, args.format, class_id=args.class_id or 0, frames=args.frames,
                               stride=args.stride, limit=args.limit, read_camera=ingest_camera, workdir=tmp)
    cfg, size = with_expected_size(cfg, data.camera)
    if args.fit_score:
        return _fit(data.items, cfg, args)
    from stages.detect.eval_dataset import box_diameters, evaluate_dataset

    run = evaluate_dataset(data.items, cfg, iou_threshold=args.iou)
    m = run.metrics
    diam = box_diameters(run.truths)
    expected = cfg.color.apple_diameter_px or cfg.color.fallback_diameter_px
    print(f"dataset   {args.dataset}  ({m.images} images, {m.true_boxes} true boxes, median true diameter "
          f"{np.median(diam) if len(diam) else float('nan'):.1f} px)")
    print(f"detector  {cfg.backend}" + (
        f" (expected apple diameter {expected:.1f} px, from {size['apple_diameter_source']})"
        if cfg.backend == "color" else f" ({cfg.onnx.model_file}, {cfg.onnx.runtime})"))
    print(f"at score >= {m.score_threshold:.2f}, IoU >= {m.iou_threshold:.2f}:  precision {_num(m.precision)}  "
          f"recall {_num(m.recall)}  F1 {_num(m.f1)}  (TP {m.tp}, FP {m.fp}, FN {m.fn})")
    print(f"AP{round(m.iou_threshold * 100)} {_num(m.ap)}   best F1 {_num(m.best_f1)} at score "
          f"{_num(m.best_f1_threshold)}")
    print(f"detector time {1e3 * run.seconds / max(m.images, 1):.1f} ms/image (decode excluded; single process)")
    if run.undecodable:
        print(f"undecodable images: {len(run.undecodable)} (first: {', '.join(run.undecodable[:5])})")
    if args.json:
        doc = {"dataset": str(args.dataset), "backend": cfg.backend, "config": cfg.model_dump(mode="json"),
               "median_true_diameter_px": float(np.median(diam)) if len(diam) else None,
               "ms_per_image": 1e3 * run.seconds / max(m.images, 1), "undecodable": run.undecodable,
               **m.to_dict()}
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(doc, indent=1))
    if args.figures:
        _figures(args.figures, data.items, run, m)
    return 0


def _num(v) -> str:
    """A metric for printing; NaN (undefined: no detections or no true boxes) prints as n/a."""
    return "n/a" if v is None or v != v else f"{v:.3f}"


def _figures(folder: Path, items, run, m) -> None:
    import cv2

    from stages.detect.datasets import read_image
    from stages.detect.figures import draw_evaluation

    folder.mkdir(parents=True, exist_ok=True)
    for item, (boxes, scores), truth in zip(items, run.predictions, run.truths, strict=True):
        image, _ = read_image(item)
        if image is None:
            continue
        fig = draw_evaluation(image, boxes, scores, truth, iou_threshold=m.iou_threshold,
                              score_threshold=m.score_threshold)
        cv2.imwrite(str(folder / f"{Path(item.name).stem}.png"), fig)
    print(f"figures   {folder}/ ({len(items)} images: true boxes cyan = found, magenta = missed; "
          "detections green = hit, red = false)")


def _fit(items, cfg, args) -> int:
    import yaml

    from pipeline.errors import ConfigError
    from stages.detect.calibrate import fit_color_score
    from stages.detect.datasets import read_image

    if cfg.backend != "color":
        raise ConfigError("--fit-score fits the color backend's score; drop --backend onnx / --model")
    samples = [s for s in (read_image(i) for i in items) if s[0] is not None]
    weights, m = fit_color_score(samples, cfg, iou_threshold=args.iou)
    print(f"# fitted on {len(samples)} images of {args.dataset} ({m.true_boxes} true boxes): on the fit set "
          f"AP{round(args.iou * 100)} {m.ap:.3f}, F1 {m.f1:.3f} at {m.score_threshold:.2f} "
          f"(best F1 at {m.best_f1_threshold:.2f})")
    print(yaml.safe_dump({"detect": {"color": {"score_weights": [round(w, 4) for w in weights]}}},
                         default_flow_style=None, sort_keys=False), end="")
    return 0


__all__ = ["register"]
