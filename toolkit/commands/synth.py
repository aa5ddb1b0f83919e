"""``grasptk synth --out DIR [--scenes N] [--seed S] [--config configs/synth.yaml] [--workers N] [--preview]
[--overwrite] [--executor local|ray [--address auto|HOST:PORT]]``.

A run that is stopped (Ctrl-C, SIGKILL, a failed task) resumes when started again with the same
seed, count and config: only missing scenes are rendered, and the set is byte-identical to one
uninterrupted run (:func:`toolkit.synth.dataset.generate_dataset`)."""

from __future__ import annotations

import argparse
import dataclasses
import time
from dataclasses import dataclass

from toolkit.config import add_config_args, num, resolve
from toolkit.errors import UserError
from toolkit.executor import add_executor_args, executor_from_args
from toolkit.synth.config import SynthConfig

HELP = "generate a synthetic Cornell-layout dataset with exact truth (masks, edges, corners, grasps)"


@dataclass
class SynthRun(SynthConfig):
    """Options of ``grasptk synth``: the generator's settings plus what to run."""

    out: str = ""
    scenes: int = num(100, 1, 1_000_000)
    seed: int = num(0, 0, None)
    workers: int = num(1, 1, 256)
    preview: bool = False
    overwrite: bool = False


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default=None, help="output folder (the Cornell root to create)")
    parser.add_argument("--scenes", type=int, default=None, help="number of scenes (default 100)")
    parser.add_argument("--seed", type=int, default=None, help="master seed (default 0)")
    parser.add_argument("--workers", type=int, default=None,
                        help="worker processes (default 1; the output does not depend on it)")
    parser.add_argument("--preview", action="store_true", default=None,
                        help="also write OUT/preview.png, a contact sheet with the rectangles drawn")
    parser.add_argument("--overwrite", action="store_true", default=None,
                        help="render every scene again (by default a re-run with the same seed, count and "
                             "config resumes: only missing scenes are rendered)")
    add_executor_args(parser)
    add_config_args(parser)


def synth_config(run: SynthRun) -> SynthConfig:
    """The generator part of a resolved :class:`SynthRun`."""
    return SynthConfig(**{f.name: getattr(run, f.name) for f in dataclasses.fields(SynthConfig)})


def run(args: argparse.Namespace) -> int:
    from toolkit.synth import generate_dataset
    from toolkit.synth.preview import write_preview

    cfg = resolve(SynthRun, args, {"out": args.out, "scenes": args.scenes, "seed": args.seed,
                                   "workers": args.workers, "preview": args.preview,
                                   "overwrite": args.overwrite})
    if not cfg.out:
        raise UserError("no output folder given (--out DIR or 'out:' in --config)")
    if cfg.scenes < 1:
        raise UserError(f"--scenes must be >= 1, got {cfg.scenes}")
    t0 = time.perf_counter()
    root = generate_dataset(cfg.out, n_scenes=cfg.scenes, seed=cfg.seed, config=synth_config(cfg),
                            workers=cfg.workers, progress=True, overwrite=cfg.overwrite,
                            executor=executor_from_args(args, workers=cfg.workers))
    dt = time.perf_counter() - t0
    print(f"wrote {cfg.scenes} scenes to {root} in {dt:.1f} s (seed {cfg.seed}, {cfg.workers} worker(s))")
    if cfg.preview:
        print(f"wrote {write_preview(root, n=cfg.output.preview_scenes)}")
    return 0
