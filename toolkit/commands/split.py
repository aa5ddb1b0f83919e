"""``grasptk split ROOT --kind image|object|legacy --folds 5 --seed 0 --out splits.json``."""

from __future__ import annotations

import argparse
from dataclasses import dataclass

from toolkit.config import add_config_args, num, resolve
from toolkit.errors import UserError

HELP = "make a seeded image-wise, object-wise or legacy Cornell split and save it as JSON"


@dataclass
class SplitConfig:
    """Options of ``grasptk split`` (see :mod:`toolkit.cornell.splits` for the rules)."""

    root: str = ""
    kind: str = "image"
    folds: int = num(5, 2, 1000)
    seed: int = num(0, 0, None)
    val_fraction: float = num(0.1, 0.0, 0.9)
    group_size: int = num(5, 1, 100_000)
    test_fraction: float = num(0.1, 0.0, 0.9)
    out: str = "splits.json"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("root", nargs="?", default=None, help="Cornell root (folders 01..10 or flat)")
    parser.add_argument("--kind", choices=["image", "object", "legacy"], default=None,
                        help="image-wise k-fold, object-wise k-fold (z.txt objects) or the sorted "
                             "90/10 split (default image)")
    parser.add_argument("--folds", type=int, default=None, help="number of folds (default 5)")
    parser.add_argument("--seed", type=int, default=None, help="shuffle seed (default 0)")
    parser.add_argument("--val-fraction", type=float, default=None,
                        help="share of each fold's non-test images used for validation (default 0.1)")
    parser.add_argument("--group-size", type=int, default=None,
                        help="object-wise without z.txt: images per pseudo-object of consecutive "
                             "numbers (default 5)")
    parser.add_argument("--test-fraction", type=float, default=None,
                        help="legacy split: share of the sorted ids at the end used as test (default 0.1; "
                             "0: no test part, every id trains or validates)")
    parser.add_argument("--out", default=None, help="split JSON to write (default splits.json)")
    add_config_args(parser)


def run(args: argparse.Namespace) -> int:
    from toolkit.cornell.splits import make_split, save_split
    from toolkit.data import open_dataset

    cfg = resolve(SplitConfig, args, {
        "root": args.root, "kind": args.kind, "folds": args.folds, "seed": args.seed,
        "val_fraction": args.val_fraction, "group_size": args.group_size,
        "test_fraction": args.test_fraction, "out": args.out,
    })
    if not cfg.root:
        raise UserError("no Cornell root given (positional ROOT or 'root:' in --config)")
    ds = open_dataset(cfg.root)
    split = make_split(ds, cfg.kind, folds=cfg.folds, seed=cfg.seed, val_fraction=cfg.val_fraction,
                       group_size=cfg.group_size, test_fraction=cfg.test_fraction)
    save_split(split, cfg.out)
    seed = "" if split.seed is None else f", seed {split.seed}"
    print(f"{split.kind} split of {split.n_images} images{seed}, groups: {split.group_rule}")
    for line in split.summary_lines():
        print(line)
    for w in split.warnings:
        print(f"warning: {w}")
    print(f"wrote {cfg.out}")
    return 0
