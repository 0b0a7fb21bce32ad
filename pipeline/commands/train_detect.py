"""``orchard train-detect``: train the project's apple detector on the real training split and twin orchards."""

from __future__ import annotations

import argparse
from pathlib import Path

from pipeline.argtypes import finite_float, positive_int

EPILOG = """examples:
  orchard train-detect                                   (the committed model: real split + twins 1002-1004)
  orchard train-detect --steps 300 --out /tmp/det --twin-cache build/detect-twin     (a smoke run)
  orchard train-detect --steps 800 --mosaic 0.5 --out /tmp/det-mosaic --no-export    (an ablation)

Data: the AppleBBCH81 training split (--real, 1,178 tiles of 640x640, CC BY 4.0; never the 30 evaluation
tiles) and twin orchards (sim preset demo, --twin-seeds >= 1000, never the demo's, calib's or tiny's orchards),
each recorded for --twin-duration s and cached in --twin-cache. --val-share of the photos and of the orchards
(whole photos, whole orchards) are held out for validation. The network is exported to ONNX at each
--export-size (the onnx backend's detect.onnx.input_size) as OUT/apple_det_<size>.onnx, with OUT/training.json
(settings, data, losses, validation metrics, wall time). Reproducible from --seed.
"""

MIN_TRAINING_SEED = 1000
"""orchard seeds below this are the project's runs' (demo 0, calib 1, tiny 0): never trained on"""
REAL_SCALE = 0.5
"""inference gain of a 640 px AppleBBCH81 tile (detect.onnx.input_size 320 in eval-detect) [-]"""


def register(subparsers) -> None:
    from stages.detect.train.augment import AugmentSettings
    from stages.detect.train.settings import TrainSettings

    a, t = AugmentSettings(), TrainSettings()
    p = subparsers.add_parser("train-detect", help="train the apple detector (ONNX for the onnx backend)",
                              epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--real", type=Path, default=Path("../shared/data/apple_images_applebbch81_train"),
                   metavar="DIR", help="real training split (YOLO labels)")
    p.add_argument("--twin-seeds", type=int, nargs="*", default=[1002, 1003, 1004], metavar="N",
                   help="twin orchard seeds (each >= 1000); none: real images only")
    p.add_argument("--twin-duration", type=finite_float(1.0), default=30.0, metavar="S",
                   help="seconds of driving recorded per twin orchard")
    p.add_argument("--twin-stride", type=positive_int, default=2, metavar="K", help="every K-th twin frame")
    p.add_argument("--twin-cache", type=Path, default=Path("build/detect-twin"), metavar="DIR",
                   help="where the twin recordings are generated and the decoded samples cached (reused)")
    p.add_argument("--val-share", type=finite_float(0.0, 0.5), default=0.1,
                   help="share of photos / orchards held out for validation")
    p.add_argument("--steps", type=positive_int, default=t.steps, help="optimiser steps")
    p.add_argument("--stop-at-step", type=positive_int, default=None, metavar="K",
                   help="stop after K steps of the --steps schedule (reproduces a run that hit --max-minutes)")
    p.add_argument("--max-minutes", type=finite_float(0.0), default=None, metavar="MIN",
                   help="fit the schedule to this much training wall time at the end of the warm-up, and stop "
                        "when it is spent (a shared machine's budget; training.json records the steps)")
    p.add_argument("--init", type=Path, default=None, metavar="PT",
                   help="start from this apple_det.pt (a second stage continuing a first run) instead of --seed's "
                        "initial weights")
    p.add_argument("--export-from", type=Path, default=None, metavar="PT",
                   help="no training: validate and export this apple_det.pt (with its box-size calibration)")
    p.add_argument("--per-source", type=positive_int, default=t.per_source, help="crops per source per batch")
    p.add_argument("--crop", type=positive_int, default=t.crop, help="training crop side [px]")
    p.add_argument("--lr", type=finite_float(0.0), default=t.lr, help="peak AdamW learning rate")
    p.add_argument("--seed", type=int, default=0, help="seed of the initial weights and the batches")
    p.add_argument("--split-seed", type=int, default=0,
                   help="seed of the validation split (keep it across stages, so validation stays held out)")
    p.add_argument("--threads", type=positive_int, default=2, help="torch threads")
    p.add_argument("--scale", type=finite_float(0.05), nargs=2, default=a.scale_range, metavar=("LO", "HI"),
                   help="random scale range relative to the inference scale")
    p.add_argument("--hflip", type=finite_float(0.0, 1.0), default=a.hflip, help="horizontal flip probability")
    p.add_argument("--colour", type=finite_float(0.0), default=1.0,
                   help="multiplier of the hue/saturation/brightness jitter (0: none)")
    p.add_argument("--blur", type=finite_float(0.0, 1.0), default=a.blur, help="Gaussian blur probability")
    p.add_argument("--mosaic", type=finite_float(0.0, 1.0), default=a.mosaic, help="mosaic probability")
    p.add_argument("--export-size", type=input_size, nargs="*", default=[(320, 320), (512, 320), (640, 368)],
                   metavar="WxH", help="ONNX input sizes to export (multiples of 16; default 320 for the 640 px "
                                       "tiles, 512x320 for the twin, 640x368 for 1280x720 field frames)")
    p.add_argument("--no-export", action="store_true", help="validate only (ablations)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="output folder (default: stages/detect/weights, the committed model)")
    p.set_defaults(func=cmd_train_detect)


def input_size(text: str) -> tuple[int, int]:
    """``"320"`` -> (320, 320); ``"512x320"`` -> (512, 320); each a positive multiple of 16 [px]."""
    parts = text.lower().split("x")
    try:
        w, h = (int(parts[0]), int(parts[-1])) if len(parts) <= 2 else (0, 0)
    except ValueError:
        w = h = 0
    if w <= 0 or h <= 0 or w % 16 or h % 16:
        raise argparse.ArgumentTypeError(f"{text!r}: an input size is S or WxH, positive multiples of 16 px")
    return w, h


def model_name(size: tuple[int, int]) -> str:
    """``apple_det_320.onnx`` for a square input, ``apple_det_512x320.onnx`` otherwise."""
    w, h = size
    return f"apple_det_{w}.onnx" if w == h else f"apple_det_{w}x{h}.onnx"


def twin_samples(seeds: list[int], duration: float, stride: int, cache: Path) -> list:
    """The twin orchards' frames with their MOT truth (generated into ``cache`` when absent)."""
    import pickle

    from sim import generate, preset, with_overrides
    from stages.detect.datasets import read_image
    from stages.detect.evaluation_set import load_evaluation_set
    from stages.detect.train.data import Sample
    from stages.ingest import ingest_camera

    out = []
    for seed in seeds:
        cached = cache / f"seed{seed}-stride{stride}.pkl"
        if cached.is_file():
            out += pickle.loads(cached.read_bytes())
            continue
        folder = cache / f"seed{seed}"
        if not (folder / "truth" / "scene.json").is_file():
            generate(with_overrides(preset("demo"), max_duration_s=duration), folder, seed=seed, workers=1)
        work = cache / f"seed{seed}-frames"
        work.mkdir(parents=True, exist_ok=True)
        data = load_evaluation_set(folder, stride=stride, read_camera=ingest_camera, workdir=work)
        frames = [Sample(image, boxes, "twin", str(seed)) for image, boxes in map(read_image, data.items)
                  if image is not None]
        cached.write_bytes(pickle.dumps(frames, protocol=5))
        out += frames
    return out


def real_samples(folder: Path, cache: Path) -> list:
    """The real training tiles with their boxes, resized to their inference scale as the letterbox does
    (cached in ``cache``: decoding 1,178 JPEG tiles is minutes on a shared CPU)."""
    import pickle

    import cv2

    from stages.detect.datasets import load_dataset, read_image
    from stages.detect.train.data import Sample, photo_of

    cached = cache / f"real-{REAL_SCALE}.pkl"
    if cached.is_file():
        return pickle.loads(cached.read_bytes())
    out = []
    for item in load_dataset(folder):
        image, boxes = read_image(item)
        if image is None:
            continue
        h, w = image.shape[:2]
        size = (round(w * REAL_SCALE), round(h * REAL_SCALE))
        small = cv2.resize(image, size, interpolation=cv2.INTER_LINEAR)
        out.append(Sample(small, boxes * REAL_SCALE, "real", photo_of(item.name)))
    cache.mkdir(parents=True, exist_ok=True)
    cached.write_bytes(pickle.dumps(out, protocol=5))
    return out


def cmd_train_detect(args) -> int:
    import json
    import time

    import numpy as np

    from pipeline.errors import ConfigError

    low = [s for s in args.twin_seeds if s < MIN_TRAINING_SEED]
    if low:
        raise ConfigError(f"--twin-seeds {low}: training orchards must have seeds >= {MIN_TRAINING_SEED} (lower "
                          "seeds are the demo's, calib's and tiny's)")
    import torch

    from stages.detect.train.augment import AugmentSettings
    from stages.detect.train.data import split_groups
    from stages.detect.train.export import export_onnx
    from stages.detect.train.model import AppleNet, parameter_count
    from stages.detect.train.settings import TrainSettings
    from stages.detect.train.train import box_size_ratio, train, validate

    torch.set_num_threads(args.threads)
    base = AugmentSettings()
    augment = AugmentSettings(scale_range=tuple(args.scale), hflip=args.hflip, hue_deg=base.hue_deg * args.colour,
                              saturation=base.saturation * args.colour, value=base.value * args.colour,
                              blur=args.blur, mosaic=args.mosaic)
    settings = TrainSettings(steps=args.steps, per_source=args.per_source, crop=args.crop, lr=args.lr, seed=args.seed,
                             augment=augment)
    t0 = time.perf_counter()
    samples = real_samples(args.real, args.twin_cache) + twin_samples(args.twin_seeds, args.twin_duration, args.twin_stride,
                                                     args.twin_cache)
    train_set, val_set = split_groups(samples, args.val_share, np.random.default_rng(args.split_seed))
    pools = [[s for s in train_set if s.source == src] for src in ("real", "twin")]
    t_data = time.perf_counter() - t0
    init_from = args.export_from or args.init
    init = torch.load(str(init_from), map_location="cpu", weights_only=True)["state"] if init_from else None
    if args.export_from:
        net, history = AppleNet(settings.arch), []
        net.load_state_dict(init)
        net.eval()
    else:
        net, history = train(pools, settings, stop_at_step=args.stop_at_step,
                             max_wall_s=None if args.max_minutes is None else 60.0 * args.max_minutes, init=init)
    t_train = time.perf_counter() - t0 - t_data
    ratio = box_size_ratio(net, val_set)
    box_gain = 1.0 / ratio
    print(f"validation: predicted / true box side {ratio:.3f} (median of matches at IoU >= 0.5): box gain "
          f"{box_gain:.3f} in the export")
    metrics = validate(net, val_set, box_gain=box_gain)
    for source, m in metrics.items():
        print(f"validation {source}: {m['images']} images, {m['true_boxes']} boxes: AP50 {m['ap50']:.3f}, "
              f"P {m['precision']:.3f} R {m['recall']:.3f} F1 {m['f1']:.3f} at 0.55 (best F1 {m['best_f1']:.3f} "
              f"at {m['best_f1_threshold']:.2f})")
    out = args.out or Path(__file__).resolve().parents[2] / "stages" / "detect" / "weights"
    out.mkdir(parents=True, exist_ok=True)
    files = {}
    if not args.no_export:
        if not args.export_from:
            torch.save({"arch": settings.arch.to_dict(), "state": net.state_dict()}, out / "apple_det.pt")
        for w, h in args.export_size:
            path = out / model_name((w, h))
            files[path.name] = {"input_size": w, "input_height": h,
                                "sha256": export_onnx(net, w, h, path, box_gain), "size_bytes": path.stat().st_size}
            print(f"exported {path} ({files[path.name]['size_bytes']} bytes)")
    tail = history[-100:]
    doc = {"command": "orchard train-detect " + " ".join(_argv(args)), "settings": settings.to_dict(),
           "data": {"real": str(args.real), "twin_seeds": args.twin_seeds, "twin_duration_s": args.twin_duration,
                    "twin_stride": args.twin_stride, "real_scale": REAL_SCALE, "twin_scale": 1.0,
                    "train": _counts(train_set), "validation": _counts(val_set),
                    "split_seed": args.split_seed, "validation_groups": sorted({f"{s.source}:{s.group}" for s in val_set})},
           "init": str(init_from) if init_from else None, "export_only": bool(args.export_from),
           "box_size_ratio": round(ratio, 4), "box_gain": round(box_gain, 4), "steps_done": len(history), "schedule_steps": history[-1]["schedule_steps"] if history else 0,
           "reproduce": f"--steps {history[-1]['schedule_steps'] if history else 0} --stop-at-step {len(history)} "
                        "(no --max-minutes; the other settings as above)",
           "parameters": parameter_count(net), "threads": args.threads,
           "wall_s": {"data": round(t_data, 1), "train": round(t_train, 1)},
           "final_loss": {"heat": round(float(np.mean([h["heat"] for h in tail])), 4),
                          "box": round(float(np.mean([h["box"] for h in tail])), 4)} if tail else None,
           "validation": metrics, "files": files}
    trained = args.export_from.parent / "training.json" if args.export_from else None
    if trained is not None and trained.is_file():
        # an export of an earlier run: that run's record, with this export's calibration, metrics and files
        doc = {**json.loads(trained.read_text()), "export_command": doc["command"],
               **{k: doc[k] for k in ("box_size_ratio", "box_gain", "validation", "files")}}
    (out / "training.json").write_text(json.dumps(doc, indent=2) + "\n")
    print(f"{out / 'training.json'}: {parameter_count(net)} parameters, training {t_train:.0f} s")
    return 0


def _counts(samples: list) -> dict:
    return {src: {"images": sum(s.source == src for s in samples),
                  "boxes": int(sum(len(s.boxes) for s in samples if s.source == src))} for src in ("real", "twin")}


def _argv(args) -> list[str]:
    import sys

    return sys.argv[sys.argv.index("train-detect") + 1:] if "train-detect" in sys.argv else []


__all__ = ["register"]
