"""Training runs (``grasptk train`` with ``task: grasp-network``)."""

from __future__ import annotations

import math
import os
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from toolkit.errors import UserError
from toolkit.models.grasp_network.bundle import (
    TorchGraspNetPredictor,
    _save_checkpoint,
    evaluate_predictor,
    read_checkpoint,
)
from toolkit.models.grasp_network.config import (
    TASK,
    GraspNetworkConfig,
    resolve_config,
)
from toolkit.models.grasp_network.data import (
    GraspMapDataset,
    load_scenes,
)
from toolkit.models.grasp_network.network import MAP_NAMES

# --------------------------------------------------------------------------------------------
# training


def select_device(device: str) -> str:
    """``auto`` -> ``cuda`` if available else ``cpu``; ``"0"`` -> ``cuda:0``; others as given."""
    import torch

    d = str(device).strip().lower()
    if d in ("", "auto"):
        return "cuda" if torch.cuda.is_available() else "cpu"
    if d.isdigit():
        d = f"cuda:{d}"
    if d.startswith("cuda") and not torch.cuda.is_available():
        raise UserError(f"device {device!r} requested but CUDA is not available")
    return d


def resolve_split(cfg: GraspNetworkConfig, ids: Sequence[str]) -> tuple[dict[str, list[str]], dict]:
    """``({"train", "val", "test"} ids, split description)`` from the split file or the fallback.

    Raises:
        UserError: ids missing from the dataset, an empty train or val part.
    """
    from toolkit.cornell.splits import load_split, make_image_split

    if cfg.split:
        split = load_split(cfg.split)
        info = {"file": str(cfg.split), "kind": split.kind, "seed": split.seed, "fold": cfg.fold}
    else:
        split = make_image_split(list(ids), folds=cfg.folds, seed=cfg.seed, val_fraction=cfg.val_fraction)
        info = {"file": None, "kind": "image", "seed": cfg.seed, "folds": cfg.folds,
                "val_fraction": cfg.val_fraction, "fold": cfg.fold,
                "note": "no split file: seeded image-wise k-fold made at training time"}
    parts = {p: split.part(cfg.fold, p) for p in ("train", "val", "test")}
    known = set(ids)
    missing = sorted({i for p in parts.values() for i in p} - known)
    if missing:
        raise UserError(f"{cfg.split}: {len(missing)} split image(s) not in {cfg.data} "
                        f"(first: {', '.join(missing[:3])})")
    for p in ("train", "val"):
        if not parts[p]:
            raise UserError(f"fold {cfg.fold} has an empty {p} part: model selection needs a validation part")
    info.update({f"n_{p}": len(v) for p, v in parts.items()})
    return parts, info


def _loss(pred, target):
    """Sum of smooth-L1 losses over the four maps (the reference loss); also per map."""
    import torch.nn.functional as F

    per_map = [F.smooth_l1_loss(pred[:, k], target[:, k]) for k in range(len(MAP_NAMES))]
    return sum(per_map), [float(v.detach()) for v in per_map]


def _epoch_pass(model, loader, device, optimizer=None) -> float:
    import torch

    model.train(optimizer is not None)
    total, n = 0.0, 0
    with torch.set_grad_enabled(optimizer is not None):
        for x, y in loader:
            x, y = x.to(device), y.to(device)
            loss, _ = _loss(model(x), y)
            if optimizer is not None:
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()
            total += float(loss.detach()) * len(x)
            n += len(x)
    return total / max(n, 1)


def _write_curves(path: Path, epochs: list[dict]) -> None:
    """``results.png``: train/val loss and the validation Cornell accuracy per epoch."""
    from toolkit.io import atomic_write_bytes
    from toolkit.viz.plots import Panel, line_panels_png

    e = [r["epoch"] for r in epochs]
    loss = Panel({"train": (e, [r["train_loss"] for r in epochs]), "val": (e, [r["val_loss"] for r in epochs])},
                 "loss", "epoch", "loss (sum of smooth L1)")
    acc = Panel({"val": (e, [r["val_accuracy"] for r in epochs])}, "validation Cornell accuracy", "epoch",
                "accuracy", (0.0, 1.0), legend=False)
    atomic_write_bytes(path, line_panels_png([loss, acc]))


def _stop_reason(cfg: GraspNetworkConfig, history: list[dict], best: dict) -> str | None:
    """Why training stops early after the last epoch in ``history`` (``time``/``patience``), or None."""
    if cfg.time is not None and sum(r["time_s"] for r in history) >= cfg.time * 3600:
        return f"time budget ({cfg.time} h)"
    if cfg.patience and best["epoch"] is not None and history[-1]["epoch"] - best["epoch"] >= cfg.patience:
        return f"patience ({cfg.patience} epochs without a better validation accuracy)"
    return None


def _init_weights(cfg: GraspNetworkConfig) -> tuple[GraspNetworkConfig, dict | None, str | None]:
    """Resolve ``init`` (or its older name ``model``): ``(cfg with init resolved, state, sha256)``.

    The weights must come from a network with this config's layers (``input``, ``channels``,
    ``residual_blocks``, ``arch``); ``imgsz``, protocol, augmentation and the rest may differ.

    Raises:
        UserError: both keys given, nothing at the path, not a grasp-network checkpoint, or
            another architecture (naming the differing fields).
    """
    from toolkit.train import resolve_init

    if cfg.init and cfg.model:
        raise UserError("grasp-network config: give init or model (its older name), not both")
    source = cfg.init or cfg.model
    if not source:
        return cfg, None, None
    path, sha = resolve_init(source, "grasp-network config: init")
    donor = read_checkpoint(path)
    theirs = resolve_config(donor["config"]).net
    mine = cfg.net
    diff = [f"{k} {getattr(theirs, k)!r} (init) vs {getattr(mine, k)!r}"
            for k in ("input", "channels", "residual_blocks", "arch") if getattr(theirs, k) != getattr(mine, k)]
    if diff:
        raise UserError(f"grasp-network config: init {path} is another network: {'; '.join(diff)}")
    return replace(cfg, init=str(path), model=None), donor["model_state"], sha


def train_run(config: dict[str, Any] | GraspNetworkConfig, run_dir: str | os.PathLike,
              resume: bool = False) -> dict:
    """Train (or resume) a grasp-network run into ``run_dir``.

    Args:
        config: the run's options (:class:`GraspNetworkConfig` keys).
        run_dir: the run folder (``training/<name>/`` by convention).
        resume: continue from ``run_dir/weights/last.pt`` (model, optimizer, history); the saved
            config is used, except that a larger ``epochs`` in ``config`` extends the run.

    Returns:
        The ``metrics.json`` content.

    Raises:
        UserError: bad config, data, split, or nothing to resume.
    """
    import torch
    import yaml

    from toolkit import __version__
    from toolkit.config import to_dict
    from toolkit.data import open_dataset
    from toolkit.io import atomic_write_json, atomic_write_text

    run_dir = Path(run_dir)
    cfg = resolve_config(config)
    ckpt = None
    init_sha = None
    if resume:
        last = run_dir / "weights" / "last.pt"
        if not last.is_file():
            raise UserError(f"{last}: nothing to resume (no last.pt)")
        ckpt = read_checkpoint(last)
        saved = resolve_config(ckpt["config"])
        cfg = replace(saved, epochs=max(saved.epochs, cfg.epochs))
        init_sha = ckpt.get("init_sha256")
    if not cfg.data:
        raise UserError("grasp-network config: 'data' (the Cornell root) is required")
    if cfg.preprocess != "toolkit":
        raise UserError("grasp-network config: preprocess: reference is the inference profile of imported "
                        "weights (no augmentation); train with preprocess: toolkit")

    torch.manual_seed(cfg.seed)
    np.random.seed(cfg.seed % 2**32)
    device = select_device(cfg.device)
    ds = open_dataset(cfg.data)
    parts, split_info = resolve_split(cfg, ds.ids)
    loaded = {p: load_scenes(ds, ids, cfg.input) for p, ids in parts.items()}
    scenes = {p: v[0] for p, v in loaded.items()}
    skipped = [dict(s, part=p) for p, v in loaded.items() for s in v[1]]
    if not scenes["train"] or not scenes["val"]:
        raise UserError(f"{cfg.data}: no usable train or validation scene (skipped: {len(skipped)})")

    from toolkit.models.grasp_network.network import build_model

    model = build_model(cfg.net).to(device)
    if ckpt is None:
        cfg, init_state, init_sha = _init_weights(cfg)
        if init_state is not None:
            model.load_state_dict(init_state)
    optimizer = torch.optim.Adam(model.parameters(), lr=cfg.lr0, weight_decay=cfg.weight_decay)
    history: list[dict] = []
    best = {"epoch": None, "val_accuracy": -1.0, "val_loss": math.inf}
    if ckpt is not None:
        model.load_state_dict(ckpt["model_state"])
        optimizer.load_state_dict(ckpt["optimizer_state"])
        history = list(ckpt["history"])
        best = dict(ckpt["best"])

    train_ds = GraspMapDataset(scenes["train"], cfg, train=True)
    val_ds = GraspMapDataset(scenes["val"], cfg, train=False)
    val_loader = torch.utils.data.DataLoader(val_ds, batch_size=cfg.batch, shuffle=False, num_workers=cfg.workers)
    weights = run_dir / "weights"
    resolved = to_dict(cfg)
    init_record = {"init_sha256": init_sha} if init_sha else {}
    atomic_write_text(run_dir / "config.yaml", yaml.safe_dump(dict(resolved, **init_record), sort_keys=False))
    predictor = TorchGraspNetPredictor(model=model, cfg=cfg, device=device)

    def metrics_doc(status: str) -> dict:
        return {"task": TASK, "status": status, "protocol": cfg.protocol, "iou_mode": "exact",
                "input": cfg.input, "imgsz": cfg.imgsz, "split": split_info, "device": device,
                "epochs": history, "best_epoch": best["epoch"], "best_val_accuracy": best["val_accuracy"],
                "selection": "highest validation Cornell accuracy (exact IoU, top-1); ties: lower val loss",
                "skipped": skipped, "toolkit_version": __version__}

    start_epoch = len(history)
    stopped = None
    for epoch in range(start_epoch, cfg.epochs):
        t0 = time.perf_counter()
        train_ds.epoch = epoch
        gen = torch.Generator().manual_seed(cfg.seed * 1000 + epoch)
        loader = torch.utils.data.DataLoader(train_ds, batch_size=cfg.batch, shuffle=True, generator=gen,
                                             num_workers=cfg.workers, drop_last=False)
        train_loss = _epoch_pass(model, loader, device, optimizer)
        val_loss = _epoch_pass(model, val_loader, device)
        result, _ = evaluate_predictor(predictor, scenes["val"])
        record = {"epoch": epoch + 1, "train_loss": train_loss, "val_loss": val_loss,
                  "val_accuracy": result.accuracy, "time_s": round(time.perf_counter() - t0, 3)}
        history.append(record)
        improved = (result.accuracy > best["val_accuracy"]
                    or (result.accuracy == best["val_accuracy"] and val_loss < best["val_loss"]))
        payload = {"task": TASK, "config": resolved, "epoch": epoch + 1, "history": history,
                   "model_state": model.state_dict(), "toolkit_version": __version__, **init_record}
        if improved:
            best = {"epoch": epoch + 1, "val_accuracy": result.accuracy, "val_loss": val_loss}
            _save_checkpoint(weights / "best.pt", dict(payload, best=best))
        _save_checkpoint(weights / "last.pt", dict(payload, best=best, optimizer_state=optimizer.state_dict()))
        atomic_write_json(run_dir / "metrics.json", metrics_doc("training"))
        _write_curves(run_dir / "results.png", history)
        stop = _stop_reason(cfg, history, best)
        if stop:
            stopped = stop
            break

    doc = metrics_doc("done")
    doc["stopped"] = stopped or f"epochs ({cfg.epochs})"
    if scenes["test"]:
        best_pred = TorchGraspNetPredictor(weights / "best.pt", device=device)
        test = {}
        for mode in ("exact", "raster"):
            res, _ = evaluate_predictor(best_pred, scenes["test"], iou_mode=mode)
            test[mode] = {"accuracy": res.accuracy, "n_images": res.n_images, "n_success": res.n_success}
        doc["test"] = {"weights": "best.pt", "protocol": cfg.protocol, "accuracy": test["exact"]["accuracy"],
                       "n_images": test["exact"]["n_images"], "by_iou_mode": test,
                       "note": "scored once after training; never used for model selection"}
    atomic_write_json(run_dir / "metrics.json", doc)
    return doc


