"""``orchard train-branches``: train the learned branch mixer (paper 000) on small twin orchards."""

from __future__ import annotations

import argparse
from pathlib import Path

from pipeline.argtypes import finite_float, positive_int

EPILOG = """examples:
  orchard train-branches                          (the committed weights: twins 1000-1013, validation 1014-1015)
  orchard train-branches --seeds 1000 1001 --val-seeds 1002 --steps 20 --out /tmp/mixer    (a smoke run)

Each twin (seed >= 1000: never the demo's, calib's or tiny's orchards, never the held-out evaluation twins
2000+ of bench/branches.py) is the tiny preset's row with the demo's 16-beam LiDAR, its map built with the true
poses and labelled as a twin run's semantic map (pipeline.branch_twins), cached in --cache. The tokens are
the branches stage's with the twin runs' settings (use_wood_labels); their targets come from the twin's truth.
Writes OUT/branch_mixer.pt, OUT/training.json and OUT/MODEL_CARD.md (data, settings, validation metrics,
wall time, sha256). Reproducible from --seed (one torch thread).
"""


def register(subparsers) -> None:
    from stages.branches.mixer_settings import TrainSettings

    t = TrainSettings()
    p = subparsers.add_parser("train-branches", help="train the learned branch mixer on twin orchards",
                              epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, nargs="+", default=list(range(1000, 1014)), metavar="N",
                   help="training twin seeds (each >= 1000)")
    p.add_argument("--val-seeds", type=int, nargs="+", default=[1014, 1015], metavar="N",
                   help="validation twin seeds (each >= 1000, not among --seeds)")
    p.add_argument("--steps", type=positive_int, default=t.steps, help="optimiser steps")
    p.add_argument("--batch", type=positive_int, default=t.batch, help="windows per step")
    p.add_argument("--lr", type=finite_float(low=0.0), default=t.lr, help="AdamW initial learning rate")
    p.add_argument("--seed", type=int, default=t.seed, help="training seed (windows, initial weights)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="weights folder (default: stages/branches/weights, the committed ones)")
    p.add_argument("--cache", type=Path, default=Path("build/branch-twins"), metavar="DIR",
                   help="where the twins are generated and their maps kept (reused)")
    p.set_defaults(func=cmd_train)


def check_seeds(train: list[int], val: list[int]) -> None:
    from pipeline.branch_twins import MIN_TRAINING_SEED
    from pipeline.errors import ConfigError

    low = [s for s in train + val if s < MIN_TRAINING_SEED]
    if low:
        raise ConfigError(f"--seeds/--val-seeds {low}: twin seeds must be >= {MIN_TRAINING_SEED} (lower seeds are "
                          "the demo's, calib's and tiny's)")
    both = sorted(set(train) & set(val))
    if both:
        raise ConfigError(f"--val-seeds {both}: also training seeds; validation twins must be others")


def cmd_train(args) -> int:
    import json
    import logging
    import time

    check_seeds(args.seeds, args.val_seeds)
    import torch

    from pipeline.branch_twins import token_set, twin_map
    from stages.branches.config import BranchesConfig
    from stages.branches.labeller import WEIGHTS_DIR, WEIGHTS_FILE, sha256
    from stages.branches.mixer_model import MixerArch, parameter_count
    from stages.branches.mixer_settings import TrainSettings
    from stages.branches.mixer_train import evaluate, train

    logging.getLogger("stages.branches.mixer_train").setLevel(logging.INFO)
    torch.set_num_threads(1)  # two shared cores; and one thread gives the same weights for a seed
    out = args.out or WEIGHTS_DIR
    out.mkdir(parents=True, exist_ok=True)
    cfg = BranchesConfig(use_wood_labels=True)
    t0 = time.perf_counter()
    sets = [token_set(twin_map(s, args.cache), cfg) for s in args.seeds]
    val = [token_set(twin_map(s, args.cache), cfg) for s in args.val_seeds]
    t_data = time.perf_counter() - t0
    arch = MixerArch()
    settings = TrainSettings(steps=args.steps, batch=args.batch, lr=args.lr, seed=args.seed)
    t1 = time.perf_counter()
    model, hist = train(sets, arch, settings)
    t_train = time.perf_counter() - t1
    path = out / WEIGHTS_FILE
    torch.save({"arch": arch.to_dict(), "state": model.state_dict()}, str(path))
    tail = hist[-25:]
    card = {"data": {"train_seeds": args.seeds, "val_seeds": args.val_seeds,
                     "train_tokens": int(sum(len(s.wood) for s in sets)),
                     "train_wood_share": round(float(sum(s.wood.sum() for s in sets) / sum(len(s.wood) for s in sets)), 4),
                     "twin": "sim preset tiny, LiDAR 16 x 512 (pipeline.branch_twins)", "data_s": round(t_data, 1)},
            "arch": arch.to_dict(), "parameters": parameter_count(model), "settings": settings.to_dict(),
            "train_s": round(t_train, 1), "final_losses": {k: round(sum(h[k] for h in tail) / len(tail), 4)
                                                           for k in tail[0]},
            "validation": evaluate(model, val), "training": evaluate(model, sets[:2]),
            "file": path.name, "size_bytes": path.stat().st_size, "sha256": sha256(path)}
    (out / "training.json").write_text(json.dumps(card, indent=2) + "\n")
    (out / "MODEL_CARD.md").write_text(model_card(card))
    print(f"{path} ({card['parameters']} parameters, {card['train_s']} s training): validation {card['validation']}")
    return 0


def model_card(card: dict) -> str:
    """MODEL_CARD.md of the weights, from training.json's ``card``."""
    d, v = card["data"], card["validation"]
    return f"""# Branch mixer (paper 000's token mixer, small)

File: `{card['file']}` ({card['size_bytes']} bytes), sha256 `{card['sha256']}`
(tests/test_branches_mixer.py checks it against this card and `stages/branches/labeller.py` WEIGHTS_SHA256, which must
be updated with new weights: the engine hashes the stage's sources, not its data files). Made by `orchard train-branches` (pipeline/commands/train_branches.py);
`training.json` beside it holds every number below.

## Model
A bidirectional selective-scan token mixer in plain PyTorch (stages/branches/mixer_model.py): Morton and scale
(Eq. 5) streams per block, a confidence gate (Eq. 9-10), a per-token head: branch logit, log radius, centreline
offset vote. {card['parameters']} parameters; architecture {card['arch']}.

## Data
Own twin data only (licence: the project's, Apache-2.0): twin orchards {d['train_seeds']} for training,
{d['val_seeds']} for validation ({d['twin']}), maps built with the true poses and labelled as a twin run's
semantic map; {d['train_tokens']} training tokens, {100 * d['train_wood_share']:.1f} % of them true wood.
Never the demo (seed 0), calib (seed 1), tiny (seed 0) or the held-out evaluation twins (2000+).

## Training
Settings {card['settings']}; {card['train_s']} s on one thread (shared 2-core machine), data {d['data_s']} s.
Final losses {card['final_losses']}.

## Validation (twins {d['val_seeds']}, tokens)
Accuracy {v['accuracy']}, wood precision {v['precision']}, recall {v['recall']}; centreline offset error
{v['offset_error_mm']} mm (without the vote: {v['offset_error_without_vote_mm']} mm).

## Evaluation against the geometric baseline
bench/branches_mixer.md (`python -m bench.branches --twins 2000-2005 --labeller geometric mixer`, and calib).
"""
