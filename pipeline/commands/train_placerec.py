"""``orchard train-placerec``: train SCDCE-3D and the mean-pooling baseline on twin orchards on two dates."""

from __future__ import annotations

import argparse
from pathlib import Path

from pipeline.argtypes import finite_float, positive_int

EPILOG = """examples:
  orchard train-placerec                                   (orchards 1000-1003, both models, 2000 steps)
  orchard train-placerec --seeds 1000 1001 --steps 50 --out /tmp/weights --cache /tmp/twins

Each orchard seed (>= 1000: never the demo's, calib's or tiny's orchards, never an evaluation orchard of
bench/placerec_recall.py, which uses 2000+) is recorded on two dates with sim.scans.twin_dates (LiDAR only):
the first date, and a month later with grown fruit, a sparser canopy and the drive reversed. The weights go to
OUT/<model>.pt with OUT/MODEL_CARD.md (data, seeds, settings, final losses). Reproducible from --seed.
"""

MIN_TRAINING_SEED = 1000
"""orchard seeds below this are the project's runs' (demo 0, calib 1, tiny 0) and others': never trained on"""


def register(subparsers) -> None:
    from stages.placerec.train import TrainSettings

    p = subparsers.add_parser("train-placerec", help="train the learned place descriptors on twin orchards",
                              epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, nargs="+", default=[1000, 1001, 1002, 1003], metavar="N",
                   help="orchard seeds to train on (each >= 1000)")
    p.add_argument("--preset", default="demo", help="sim preset of the orchards (default demo)")
    p.add_argument("--models", nargs="+", default=["scdce3d", "mean_pool"], choices=("scdce3d", "mean_pool"))
    p.add_argument("--steps", type=positive_int, default=TrainSettings.steps, help="optimiser steps per model")
    p.add_argument("--points", type=positive_int, default=TrainSettings.points, help="points per scan")
    p.add_argument("--lr", type=finite_float(low=0.0), default=TrainSettings.lr, help="AdamW initial learning rate")
    p.add_argument("--seed", type=int, default=0, help="training seed (batches, yaw, sampling, initial weights)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="weights folder (default: stages/placerec/weights, the committed ones)")
    p.add_argument("--cache", type=Path, default=None, metavar="DIR", help="keep the twins' scans here")
    p.set_defaults(func=cmd_train)


def training_set(preset_name: str, seeds: list[int], cache: Path | None):
    """The scans of every orchard on both dates with their truth (positions, corridor classes)."""
    import numpy as np

    from sim import preset
    from sim.scans import cached_twin_dates
    from stages.placerec.train import TrainingSet

    P, XY, SEG, ORC, REC = [], [], [], [], []
    for o, seed in enumerate(seeds):
        for r, k in enumerate(cached_twin_dates(preset(preset_name), seed, cache)):
            P += k.points
            XY.append(k.T_world_lidar[:, :2, 3])
            SEG.append(k.corridor)
            ORC.append(np.full(len(k.points), o))
            REC.append(np.full(len(k.points), r))
    seg = np.concatenate(SEG)
    classes = np.unique(seg[seg >= 0])
    seg = np.where(seg >= 0, np.searchsorted(classes, seg), -1)
    return TrainingSet(points=P, xy=np.concatenate(XY), segment=seg, orchard=np.concatenate(ORC),
                       recording=np.concatenate(REC))


def cmd_train(args) -> int:
    import json
    import time

    from pipeline.errors import ConfigError
    from stages.placerec.learned import WEIGHTS_DIR, save_weights
    from stages.placerec.train import TrainSettings, train

    low = [s for s in args.seeds if s < MIN_TRAINING_SEED]
    if low:
        raise ConfigError(f"--seeds {low}: training orchards must have seeds >= {MIN_TRAINING_SEED} (lower seeds are "
                          "the demo's, calib's and tiny's)")
    import torch

    torch.set_num_threads(1)  # two shared cores: one thread per training process
    out = args.out or WEIGHTS_DIR
    out.mkdir(parents=True, exist_ok=True)
    data = training_set(args.preset, args.seeds, args.cache)
    settings = TrainSettings(steps=args.steps, points=args.points, seed=args.seed, lr=args.lr)
    card = {"data": {"preset": args.preset, "orchard_seeds": args.seeds, "dates": "first + LATER_DATE (sim.scans)",
                     "scans": len(data.points), "segments": int(data.segment.max()) + 1},
            "settings": {k: v for k, v in settings.__dict__.items()}, "models": {}}
    for kind in args.models:
        t0 = time.perf_counter()
        model, hist = train(kind, data, settings)
        path = save_weights(model, kind, settings.arch, out / f"{kind}.pt")
        tail = hist[-25:]
        card["models"][kind] = {"file": path.name, "size_bytes": path.stat().st_size,
                                "parameters": int(sum(p.numel() for p in model.parameters())),
                                "wall_s": round(time.perf_counter() - t0, 1),
                                "final_triplet_loss": round(sum(h[0] for h in tail) / len(tail), 4),
                                "final_segment_nll": round(sum(h[1] for h in tail) / len(tail), 4)}
        print(f"{kind}: {path} ({card['models'][kind]['wall_s']} s, triplet {card['models'][kind]['final_triplet_loss']},"
              f" segment NLL {card['models'][kind]['final_segment_nll']})")
    (out / "training.json").write_text(json.dumps(card, indent=2) + "\n")
    return 0
