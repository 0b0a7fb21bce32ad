"""Extra CLI sub-commands, one module each, every module exposing ``register(subparsers)``.

``register`` adds a sub-parser whose ``func(args) -> int`` does the work,
importing heavy libraries inside ``func`` so ``orchard --help`` stays fast.
"""

COMMANDS: list[str] = ["calibrate", "changes", "docs", "eval_detect", "placerec", "sim", "sim_layout", "train_branches", "train_detect", "train_placerec"]
"""module names (in this package) whose sub-commands the CLI adds"""
