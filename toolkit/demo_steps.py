"""The demo's label-conversion and training steps (see :mod:`toolkit.commands.demo`).

Converted datasets land in ``<out>/datasets/{edges,objects,grasps}``, training runs in
``<out>/training/``, export bundles in ``<out>/training/<run>/export/``. Models are trained on
one fold's train part (``--fold K``, default 0; validation on its val part), so the planners that
use them are scored on that fold's test part only: the other folds' test scenes are in its
training data.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

#: the shipped training configs (``toolkit/configs/train``)
TRAIN_CONFIGS = Path(__file__).resolve().parent / "configs" / "train"

#: (dataset kind, training config, planner that uses the model, how it uses it)
MODELS = (
    ("edges", "edges-obb.yaml", "features", "source"),
    ("grasps", "grasps-obb.yaml", "sbconvnet", "source"),
    ("objects", "household-detect.yaml", "sbconvnet", "detector"),
)


def convert_datasets(root: Path, out: Path, split_path: Path, workers: int, steps, fold: int = 0) -> dict[str, Path]:
    """``grasptk convert edges|objects|grasps`` on one fold of the split; returns kind -> folder."""
    from toolkit.labels.dataset import run_conversion

    made = {}
    for kind in ("edges", "objects", "grasps"):
        t0 = steps.start(f"converting {kind} labels (fold {fold} train/val/test)")
        dest = out / "datasets" / kind
        manifest = run_conversion(kind, root, dest, split=str(split_path), fold=fold, part="split",
                                  workers=workers, progress=True)
        n = len(manifest.get("scenes", {}))
        steps.done(t0, f"{n} scenes, {len(manifest.get('skipped', []))} skipped -> {dest}")
        made[kind] = dest
    return made


def train_and_export(kind: str, config_name: str, dataset: Path, out: Path, epochs: int, steps) -> Path:
    """Train one small CPU model on ``dataset`` and export its ONNX bundle; returns the bundle."""
    from toolkit.config import load_yaml
    from toolkit.export import export_run
    from toolkit.train import train

    raw: dict[str, Any] = load_yaml(TRAIN_CONFIGS / config_name)
    raw.update({"data": str(dataset / "data.yaml"), "project": str(out / "training")})
    if epochs:
        raw["epochs"] = epochs
    t0 = steps.start(f"training {raw.get('name', kind)} ({raw['task']}, {raw['epochs']} epochs, imgsz {raw['imgsz']})")
    result = train(raw, where=str(TRAIN_CONFIGS / config_name), default_name=kind)
    m = result.metrics
    steps.done(t0, f"mAP50 (val) {m.get('map50', float('nan')):.3f} -> {result.run_dir}")
    t0 = steps.start(f"exporting {result.run_dir.name} to ONNX")
    bundle = export_run(result.run_dir, "onnx")
    steps.done(t0, str(bundle))
    return bundle


#: the demo's grasp-network run: full-image protocol (a planner has no ground truth to centre a
#: crop on), RGB-D, small enough for a few CPU minutes.
GRASP_NETWORK_DEMO = {"protocol": "full", "imgsz": 160, "epochs": 12}


def train_grasp_network(root: Path, split_path: Path, out: Path, epochs: int, steps, fold: int = 0) -> Path:
    """Train the grasp network on one fold of the split and export its bundle."""
    from toolkit.config import load_yaml
    from toolkit.models.grasp_network import export_bundle, train_run

    raw: dict[str, Any] = load_yaml(TRAIN_CONFIGS / "grasp-network.yaml")
    raw.update(GRASP_NETWORK_DEMO)
    raw.update({"data": str(root), "split": str(split_path), "fold": fold, "project": str(out / "training")})
    if epochs:
        raw["epochs"] = epochs
    run_dir = out / "training" / raw["name"]
    t0 = steps.start(f"training the grasp network ({raw['input']}, {raw['protocol']} image, {raw['epochs']} epochs, "
                     f"imgsz {raw['imgsz']})")
    m = train_run(raw, run_dir)
    steps.done(t0, f"val Cornell accuracy {m['best_val_accuracy']:.3f} (epoch {m['best_epoch']}) -> {run_dir}")
    t0 = steps.start("exporting the grasp network to ONNX")
    bundle = export_bundle(run_dir)
    steps.done(t0, str(bundle))
    return bundle


def convert_and_train(root: Path, out: Path, split, opts, steps) -> list:
    """Convert the label datasets and, unless ``opts.train`` is off, train and export the models.

    Returns:
        RunSpecs for the planners with model sources (evaluated on ``opts.fold`` only).
    """
    from toolkit.evaluation import RunSpec

    split_path = out / "split.json"
    try:
        datasets = convert_datasets(root, out, split_path, opts.workers, steps, opts.fold)
    except ModuleNotFoundError as exc:
        steps.skip("label conversion", f"module {exc.name} is not available")
        return []
    if not opts.train:
        steps.skipped.append(("training", "--quick or --no-train: planners run with training-free sources only"))
        return []
    bundles: dict[str, Path] = {}
    for kind, config_name, _, _ in MODELS:
        t_start = time.perf_counter()
        try:
            bundles[kind] = train_and_export(kind, config_name, datasets[kind], out, opts.epochs, steps)
        except Exception as exc:  # a failed training is reported; the demo goes on without the model
            steps.skip(f"training {kind}", f"{type(exc).__name__}: {exc} (after {time.perf_counter() - t_start:.0f} s)")
    t_start = time.perf_counter()
    try:
        bundles["grasp-network"] = train_grasp_network(root, split_path, out, opts.epochs, steps, opts.fold)
    except Exception as exc:  # reported, and the demo goes on
        steps.skip("training grasp-network", f"{type(exc).__name__}: {exc} (after {time.perf_counter() - t_start:.0f} s)")
    specs = []
    if "grasp-network" in bundles:
        # conf=0: the top-1 peak is scored however low its quality after a few CPU epochs
        specs.append(RunSpec("sbconvnet", f"model:{bundles['grasp-network'] / 'model.onnx'}", extra=("conf=0",),
                             folds=(opts.fold,)))
    if "edges" in bundles:
        specs.append(RunSpec("features", f"model:{bundles['edges'] / 'model.onnx'}", folds=(opts.fold,)))
    if "grasps" in bundles:
        extra = (f"detector={bundles['objects'] / 'model.onnx'}",) if "objects" in bundles else ()
        specs.append(RunSpec("sbconvnet", f"model:{bundles['grasps'] / 'model.onnx'}", extra=extra, folds=(opts.fold,)))
    return specs
