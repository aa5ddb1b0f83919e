"""``grasptk bench planners``: speed and Cornell accuracy of the 2D planners.

Rows:

* ``<planner> planning``: median per-scene time of the planning core alone, given the mask and
  the features (``features``: :func:`plan_features`) or the mask and the base rectangle
  (``sbconvnet``: :func:`plan_sbconvnet`); targets <= 5 ms and <= 20 ms.
* ``<planner> pipeline``: median per-scene time of ``plan_scene`` (segmentation, feature source /
  base rectangle and GrabCut, planning).
* ``<planner> accuracy <set>``: Cornell metric (full image, exact IoU, top-1) with the
  training-free sources (``labeller`` / ``geometric``) on the real Cornell sample
  (``<shared data>/cornell-sample``) and, when the generator exists, on seeded synthetic scenes;
  target >= 0.75.

Scenes: the Cornell sample when present, else masks drawn with OpenCV (timing rows only; their
``note`` says which).
"""

from __future__ import annotations

import argparse
import importlib
import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from toolkit.benchmarks import median_ms

HELP = "2D planners: planning-alone and per-scene time, Cornell accuracy (training-free sources)"

TARGET_PLAN_MS = {"features": 5.0, "sbconvnet": 20.0}
TARGET_ACCURACY = 0.75


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--cornell", default=None, help="Cornell root (default: the shared sample)")
    parser.add_argument("--synth-scenes", type=int, default=30, help="synthetic scenes scored")


def _default_cornell() -> Path:
    repo = Path(__file__).resolve().parents[2]
    shared = Path(os.environ.get("GRASPTK_SHARED_DATA", repo.parent / "shared" / "data"))
    return shared / "cornell-sample"


def _drawn_masks(n: int) -> list[np.ndarray]:
    """Fallback inputs: boxes, discs and bars drawn with OpenCV."""
    import cv2

    rng = np.random.default_rng(0)
    masks = []
    for i in range(n):
        m = np.zeros((480, 640), np.uint8)
        cx, cy = (int(v) for v in rng.integers([200, 150], [440, 330]))
        if i % 3 == 0:
            cv2.circle(m, (cx, cy), int(rng.integers(20, 45)), 1, -1)
        else:
            w, h = (float(v) for v in rng.integers([30, 15], [160, 70]))
            pts = cv2.boxPoints(((cx, cy), (w, h), float(rng.uniform(0, 180))))
            cv2.fillPoly(m, [np.round(pts).astype(np.int32)], 1)
        masks.append(m.astype(bool))
    return masks


def _inputs(root: Path | None, n: int):
    """``(scene or None, rgb or None, depth or None, mask)`` per scene."""
    from toolkit.planners import common

    if root is None or not root.is_dir():
        return [(None, None, None, m) for m in _drawn_masks(n)]
    from toolkit.data import open_dataset

    ds = open_dataset(root)
    out = []
    for i in ds.ids[:n]:
        scene = ds.scene(i)
        mask, _, _ = common.planner_object_mask(scene)
        if mask is not None and mask.any():
            out.append((scene, scene.rgb(), scene.depth(), mask))
    return out


def _timing_rows(inputs, repeat: int) -> list[dict]:
    from toolkit.labels.edges import extract_features
    from toolkit.planners.features import FeaturesConfig, FeaturesPlanner, plan_features
    from toolkit.planners.sbconvnet import (
        SBConvNetConfig,
        SBConvNetPlanner,
        geometric_base,
        plan_sbconvnet,
    )

    fcfg, scfg = FeaturesConfig(), SBConvNetConfig()
    f_ms, s_ms = [], []
    for _, rgb, depth, mask in inputs:
        feats = extract_features(mask)
        f_ms.append(median_ms(lambda m=mask, f=feats: plan_features(m, f, fcfg, features_from_mask=True), repeat))
        base = geometric_base(mask, scfg)
        s_ms.append(median_ms(lambda r=rgb, m=mask, b=base, d=depth: plan_sbconvnet(r, m, b, d, scfg),
                               repeat))
    rows = []
    for name, ms in (("features", f_ms), ("sbconvnet", s_ms)):
        med = statistics.median(ms)
        rows.append({"name": f"{name} planning", "n_scenes": len(ms), "median_ms": med,
                     "p90_ms": float(np.percentile(ms, 90)),
                     "target": f"<= {TARGET_PLAN_MS[name]:g} ms", "ok": med <= TARGET_PLAN_MS[name]})
    scenes = [s for s, *_ in inputs if s is not None]
    for name, planner, cfg in (("features", FeaturesPlanner(), fcfg),
                               ("sbconvnet", SBConvNetPlanner(), scfg)):
        if not scenes:
            continue
        ms = []
        for s in scenes:
            t = time.perf_counter()
            planner.plan_scene(s, cfg)
            ms.append((time.perf_counter() - t) * 1e3)
        rows.append({"name": f"{name} pipeline", "n_scenes": len(ms),
                     "median_ms": statistics.median(ms), "p90_ms": float(np.percentile(ms, 90)),
                     "target": "info (segmentation + source + planning)", "ok": True})
    return rows


def accuracy_rows(root: Path, label: str, limit: int | None = None) -> list[dict]:
    """Cornell accuracy (full image, exact IoU, top-1) of both planners on a Cornell root."""
    from toolkit.data import open_dataset
    from toolkit.evaluation import SceneTruth
    from toolkit.metrics import MetricConfig
    from toolkit.planners.features import FeaturesConfig, FeaturesPlanner
    from toolkit.planners.sbconvnet import SBConvNetConfig, SBConvNetPlanner

    ds = open_dataset(root)
    ids = ds.ids[:limit] if limit else ds.ids
    truth = SceneTruth(ds)  # a scene with an unreadable cpos is left out, not fatal
    rows = []
    for name, planner, cfg in (("features", FeaturesPlanner(), FeaturesConfig()),
                               ("sbconvnet", SBConvNetPlanner(), SBConvNetConfig())):
        preds = {i: planner.plan_scene(ds.scene(i), cfg).grasps for i in ids}
        res = truth.score(preds, ids, MetricConfig(top_k=3))
        rows.append({"name": f"{name} accuracy {label}", "n_scenes": res.n_images,
                     "accuracy": res.accuracy, "accuracy_top3": res.accuracy_top_k,
                     "source": cfg.source, "protocol": "full image, exact IoU, top-1",
                     "target": f">= {TARGET_ACCURACY:g}", "ok": res.accuracy >= TARGET_ACCURACY})
    return rows


def _synthetic_rows(n: int) -> list[dict]:
    try:
        synth = importlib.import_module("toolkit.synth")
        generate = synth.generate_dataset
    except (ImportError, AttributeError):
        return [{"name": "accuracy synthetic", "target": "skipped: toolkit.synth unavailable",
                 "ok": True}]
    with tempfile.TemporaryDirectory(prefix="grasptk-bench-") as tmp:
        root = Path(tmp) / "cornell"
        generate(root, n_scenes=n, seed=1234)  # a seed the test fixtures do not use
        return accuracy_rows(root, f"synthetic (seed 1234, {n} scenes)")


def run(args: argparse.Namespace) -> list[dict]:
    quick = bool(getattr(args, "quick", False))
    repeat = getattr(args, "repeat", None) or (3 if quick else 15)
    root = Path(getattr(args, "cornell", None) or _default_cornell())
    n = 5 if quick else 30
    rows = _timing_rows(_inputs(root, n), repeat)
    note = (f"scenes of {root}" if root.is_dir()
            else f"masks drawn with OpenCV: no Cornell root at {root} (--cornell, GRASPTK_SHARED_DATA)")
    for row in rows:
        row["note"] = note
    if root.is_dir():
        rows += accuracy_rows(root, "cornell-sample" if root == _default_cornell() else str(root),
                              limit=n)
    n_synth = 5 if quick else int(getattr(args, "synth_scenes", 30) or 30)
    rows += _synthetic_rows(n_synth)
    return rows
