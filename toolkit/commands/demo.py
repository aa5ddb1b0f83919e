"""``grasptk demo [--quick] [--data ROOT [--split FILE --fold K]] [--out DIR]``: the whole toolkit end to end.

What ``make demo`` runs. With no ``--cornell`` it generates a seeded synthetic scene set in the
Cornell layout (the embedded default); then it checks the set (``info``), makes an object-wise
split, converts the label datasets (edges/corners, household objects, grasps), trains the
edge/corner model, the grasp model and the household detector with small CPU configs and exports
them as ONNX bundles (skipped with ``--quick``), runs all four planners with their training-free
sources (and the model sources when models were trained) on the held-out folds, and writes the
evaluation report. ``--split FILE`` (a ``grasptk split`` file, or one written by hand in that
format) fixes which scenes train and which test; the models train on ``--fold K`` (default 0).
Every step prints what it does; a step that cannot run is reported as skipped with the reason,
and the run goes on.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from pathlib import Path

from toolkit.config import add_config_args, num, resolve
from toolkit.errors import UserError

HELP = "run the toolkit end to end (synthetic scenes by default) and write the evaluation report"


@dataclass(frozen=True)
class DemoOptions:
    out: str = "eval/demo"
    cornell: str = ""
    scenes: int = num(120, 1, 100_000)
    seed: int = num(0, 0, None)
    folds: int = num(5, 2, 100)
    quick: bool = False
    train: bool = True
    workers: int = num(2, 1, 256)
    epochs: int = num(0, 0, 100_000)  # 0: the training configs' own value
    split: str = ""  # a split file; default: an object-wise split of `folds` folds
    fold: int = num(0, 0, 99)  # the fold the models train on (and are scored on)


QUICK = {"scenes": 40, "folds": 3, "train": False}


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--quick", action="store_true", default=None,
                        help="small run (40 scenes, 3 folds, no training): a smoke test in under 5 minutes")
    parser.add_argument("--data", "--cornell", dest="cornell", metavar="ROOT",
                        help="run on this dataset root (Cornell, synthetic or own-data layout; --cornell "
                             "is an alias) instead of generated synthetic scenes")
    parser.add_argument("--out", help="output folder (default eval/demo)")
    parser.add_argument("--scenes", type=int, help="synthetic scenes to generate (default 120)")
    parser.add_argument("--seed", type=int, help="seed for scenes and split (default 0)")
    parser.add_argument("--workers", type=int, help="processes (default 2)")
    parser.add_argument("--no-train", dest="train", action="store_false", default=None, help="skip training")
    parser.add_argument("--split", help="split file (grasptk split) deciding which scenes train and test")
    parser.add_argument("--fold", type=int, help="fold of the split the models train on (default 0)")
    add_config_args(parser)


class Steps:
    """Prints numbered steps with timings and records skipped ones."""

    def __init__(self) -> None:
        self.n = 0
        self.skipped: list[tuple[str, str]] = []
        self.t_start = time.perf_counter()

    def start(self, what: str) -> float:
        self.n += 1
        print(f"[{self.n}] {what} ...", flush=True)
        return time.perf_counter()

    def done(self, t0: float, note: str = "") -> None:
        print(f"    done in {time.perf_counter() - t0:.1f} s{': ' + note if note else ''}", flush=True)

    def skip(self, what: str, reason: str) -> None:
        self.skipped.append((what, reason))
        print(f"    skipped: {reason}", flush=True)


def _scenes(opts: DemoOptions, out: Path, steps: Steps) -> Path:
    if opts.cornell:
        root = Path(opts.cornell)
        if not root.exists():
            raise UserError(f"{root}: no such Cornell root")
        return root
    t0 = steps.start(f"generating {opts.scenes} synthetic Cornell-layout scenes (seed {opts.seed})")
    from toolkit.synth import generate_dataset

    root = out / "scenes"
    generate_dataset(root, n_scenes=opts.scenes, seed=opts.seed, workers=opts.workers)
    steps.done(t0, str(root))
    return root


def run(args: argparse.Namespace) -> int:
    base = dict(QUICK) if args.quick else {}
    fields = {k: getattr(args, k, None) for k in ("out", "cornell", "scenes", "seed", "workers", "train", "quick",
                                                  "split", "fold")}
    data = {**base, **{k: v for k, v in fields.items() if v is not None}}
    opts = resolve(DemoOptions, argparse.Namespace(config=args.config, overrides=args.overrides), data)
    out = Path(opts.out)
    out.mkdir(parents=True, exist_ok=True)
    steps = Steps()

    root = _scenes(opts, out, steps)

    t0 = steps.start(f"checking {root} (grasptk info)")
    from toolkit.commands.info import format_summary
    from toolkit.cornell.validate import inspect_dataset
    from toolkit.data import open_dataset

    ds = open_dataset(root)
    info = inspect_dataset(ds, decode_images=False)
    print("    " + format_summary(info).replace("\n", "\n    "))
    steps.done(t0)

    from toolkit.cornell.splits import load_split, make_object_split, save_split

    if opts.split:
        t0 = steps.start(f"split from {opts.split}")
        split = load_split(opts.split)
        missing = sorted(set(split.all_ids()) - set(ds.ids))
        if missing:
            raise UserError(f"{opts.split}: {len(missing)} scene(s) not in {root} (e.g. {missing[0]})")
    else:
        t0 = steps.start(f"object-wise {opts.folds}-fold split (seed {opts.seed})")
        split = make_object_split(ds, folds=opts.folds, seed=opts.seed)
    if not 0 <= opts.fold < len(split.folds):
        raise UserError(f"--fold {opts.fold}: the split has folds 0..{len(split.folds) - 1}")
    save_split(split, out / "split.json")
    for line in split.summary_lines():
        print("    " + line)
    steps.done(t0, str(out / "split.json"))

    from toolkit.demo_steps import convert_and_train

    model_specs = convert_and_train(root, out, split, opts, steps)

    t0 = steps.start("planning and scoring all four planners on the held-out folds")
    from toolkit.commands.bench import format_table
    from toolkit.evaluation import RunSpec, evaluate_planners

    specs = [RunSpec("features", "labeller"), RunSpec("sbconvnet", "geometric"),
             RunSpec("primitives"), RunSpec("cutting_plane")]
    specs += model_specs
    metrics = evaluate_planners(root, specs, split, list(range(len(split.folds))), out / "report",
                                protocols=("full",), iou_modes=("exact",), workers=opts.workers)
    steps.done(t0)
    for s in metrics["skipped"]:
        steps.skipped.append((s["run"], s["reason"]))
    print()
    print(format_table(metrics["summary"]) if metrics["summary"] else "no planner could run")
    if steps.skipped:
        print("\nskipped:")
        for what, why in steps.skipped:
            print(f"  {what}: {why}")
    total = time.perf_counter() - steps.t_start
    print(f"\nreport: {(out / 'report' / 'report.html').resolve()}")
    print(f"summary: {(out / 'report' / 'summary.md').resolve()}  (demo took {total / 60:.1f} min)")
    return 0
