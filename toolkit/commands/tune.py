"""``grasptk tune CONFIG --space SPACE.yaml --samples N``: a training search on Ray Tune.

    grasptk tune configs/train/grasps-obb.yaml --space configs/tune/obb-space.yaml --samples 8
    grasptk tune configs/train/grasps-obb.yaml --space S.yaml --samples 32 --address auto
    grasptk train training/grasps-obb/tune/best.yaml            # train the best configuration

CONFIG is a ``grasptk train`` config (``--set`` overrides it, e.g. ``--set epochs=5``). See
:mod:`toolkit.tune` for the space format and the files written under ``training/<run>/tune/``.
"""

from __future__ import annotations

import argparse

from toolkit.errors import UserError

HELP = "search training settings with Ray Tune (Ultralytics' integration); best config -> training/<run>/tune/best.yaml"


def configure(parser: argparse.ArgumentParser) -> None:
    from toolkit.tune import SEARCHERS

    parser.add_argument("config_file", metavar="CONFIG", help="training config YAML (as for grasptk train)")
    parser.add_argument("--space", required=True, metavar="SPACE.yaml",
                        help="search space: key: {uniform|loguniform|randint|quniform: [..]} or {choice: [..]}")
    parser.add_argument("--samples", type=int, default=8, help="trials to run (default 8)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override one config value (repeatable), e.g. --set epochs=3")
    parser.add_argument("--grace-period", type=int, default=10,
                        help="epochs each trial runs before ASHA may stop it (default 10, at most epochs)")
    parser.add_argument("--search", default="random", choices=list(SEARCHERS),
                        help="search algorithm (default random; others need their package installed)")
    parser.add_argument("--address", default=None, metavar="auto|HOST:PORT|ray://HOST:PORT",
                        help="Ray cluster to join; default: start a local Ray with --cpus CPUs")
    parser.add_argument("--cpus", type=int, default=2, help="CPUs of the local Ray (default 2)")


def run(args: argparse.Namespace) -> int:
    from toolkit.commands.train import load_config
    from toolkit.executor import require_ray
    from toolkit.tune import run_tune

    require_ray()  # before any work: the one line that says how to install it
    config, where, default_name, from_run = load_config(args.config_file, args.overrides)
    if from_run:
        raise UserError(f"{args.config_file}: a run folder; give the training config YAML")
    if config.get("task") == "grasp-network":
        raise UserError(f"{where}: grasptk tune searches Ultralytics trainings (task obb or detect)")
    result = run_tune(config, args.space, args.samples, where=where, default_name=default_name,
                      grace_period=args.grace_period, search=args.search, address=args.address,
                      cpus=args.cpus)
    s = result.summary
    print(f"{s['n_trials']} trial(s), {s['n_scored']} scored; best {s['best_trial']}: {s['metric']} "
          f"{s['best_score']:.4f} (val) with {s['best_values']}")
    print(f"wrote {result.tune_dir}/ (trials.csv, summary.json); train the best: grasptk train {result.best_yaml}")
    return 0
