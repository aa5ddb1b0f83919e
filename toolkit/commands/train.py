"""``grasptk train CONFIG.yaml [--set key=value ...] [--resume]``: one Ultralytics training run.

    grasptk train configs/train/grasps-obb.yaml --set epochs=5 --set augment.degrees=90
    grasptk train configs/train/grasps-obb.yaml --resume     # continue training/<name>/
    grasptk train training/grasps-obb --resume               # the same, from the run folder
    grasptk train train/grasps-obb                           # a shipped config by name (any folder)

See :mod:`toolkit.train` for the config keys and the run folder's contents.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import yaml

from toolkit.config import apply_overrides, load_yaml, packaged_config, packaged_config_names
from toolkit.errors import UserError

HELP = "train an OBB/detection model or the grasp network from a YAML config (runs land in training/<run>/)"

#: keys a saved run config carries beyond the training config itself
_RUN_KEYS = ("run_dir", "dataset", "toolkit_version", "init_sha256")


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("config_file", nargs="?", metavar="CONFIG",
                        help="training config YAML, a shipped one by name (train/edges-obb), "
                             "or, with --resume, a run folder")
    parser.add_argument("--config", dest="config_opt", metavar="FILE", help="same as CONFIG")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override one config value (repeatable), e.g. --set epochs=3")
    parser.add_argument("--resume", action="store_true", help="continue the run from its weights/last.pt")


def load_config(source: str | Path, overrides: list[str] | None = None) -> tuple[dict, str, str, bool]:
    """Config mapping from a YAML file or a run folder's ``config.yaml``.

    Returns:
        ``(config, where, default_name, from_run_dir)``.
    """
    p = Path(source)
    if p.is_dir():
        cfg_file = p / "config.yaml"
        if not cfg_file.is_file():
            raise UserError(f"{p}: not a run folder (no config.yaml)")
        raw = {k: v for k, v in load_yaml(cfg_file).items() if k not in _RUN_KEYS}
        raw["project"], raw["name"] = str(p.resolve().parent), p.resolve().name
        return apply_overrides(raw, overrides), str(cfg_file), p.name, True
    if not p.exists() and str(source) in packaged_config_names():
        shipped = packaged_config(str(source))
        return apply_overrides(load_yaml(shipped), overrides), f"{source} (shipped)", p.name, False
    return apply_overrides(load_yaml(p), overrides), str(p), p.stem, False


def run(args: argparse.Namespace) -> int:
    source = args.config_file or args.config_opt
    if not source:
        raise UserError("a training config is required: grasptk train CONFIG.yaml")
    config, where, default_name, from_run = load_config(source, args.overrides)
    if from_run and not args.resume:
        raise UserError(f"{source}: a run folder; add --resume to continue it, or give a config YAML")
    if config.get("task") == "grasp-network":
        return _train_grasp_network(config, args.resume)
    from toolkit.train import train

    result = train(config, where=where, default_name=default_name, resume=args.resume)
    m = result.metrics
    line = f"run {result.run_dir}: mAP50 {m.get('map50')}, mAP50-95 {m.get('map50_95')}"
    if "cornell" in m and "accuracy" in m["cornell"]:
        line += f", Cornell accuracy (val) {m['cornell']['accuracy']:.3f}"
    print(line)
    print(yaml.safe_dump({"metrics": str(result.run_dir / "metrics.json")}, sort_keys=False).strip())
    return 0


def _train_grasp_network(config: dict, resume: bool) -> int:
    """``task: grasp-network`` configs: the toolkit's own GR-ConvNet-style run (toolkit.models.grasp_network)."""
    from toolkit.models.grasp_network import default_run_dir, train_run

    run_dir = default_run_dir(config)
    m = train_run(config, run_dir, resume=resume)
    test = (m.get("test") or {}).get("accuracy")
    print(f"run {run_dir}: Cornell accuracy (val, {m['protocol']} protocol, exact IoU, top-1) "
          f"{m['best_val_accuracy']:.3f} at epoch {m['best_epoch']}"
          + (f"; test part, scored once: {test:.3f}" if test is not None else ""))
    print(yaml.safe_dump({"metrics": str(Path(run_dir) / "metrics.json")}, sort_keys=False).strip())
    return 0
