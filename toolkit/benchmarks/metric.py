"""``grasptk bench metric``: scoring 10,000 images x 5 ground-truth rectangles, top-1.

Ground truth is Cornell-like (5 rectangles per image, 20-90 px openings, jaw 10-45 px, around one
object centre, angles spread as Cornell annotators spread them); predictions are one grasp per
image, jittered from a ground truth (about half near misses). Targets on 2 cores: exact <= 1 s,
raster <= 5 s.
"""

from __future__ import annotations

import time

import numpy as np

from toolkit.geometry import GraspArray, rect_to_corners
from toolkit.metrics import MetricConfig, evaluate

HELP = "time the Cornell metric (exact and raster IoU) on 10,000 images x 5 rectangles"
TARGETS_S = {"exact": 1.0, "raster": 5.0}


def make_problem(n_images: int, n_gt: int = 5, seed: int = 0):
    """Synthetic predictions and ground truth: ``({id: GraspArray}, {id: (n_gt, 4, 2)})``."""
    rng = np.random.default_rng(seed)
    cx = rng.uniform(150, 490, n_images)[:, None] + rng.normal(0, 15, (n_images, n_gt))
    cy = rng.uniform(120, 360, n_images)[:, None] + rng.normal(0, 15, (n_images, n_gt))
    ang = rng.uniform(-np.pi / 2, np.pi / 2, n_images)[:, None] + rng.normal(0, 0.4, (n_images, n_gt))
    w = rng.uniform(20, 90, (n_images, n_gt))
    h = w * rng.uniform(0.3, 0.6, (n_images, n_gt))
    gt_corners = rect_to_corners(cx.ravel(), cy.ravel(), ang.ravel(), w.ravel(), h.ravel()).reshape(n_images, n_gt, 4, 2)
    pick = rng.integers(0, n_gt, n_images)
    r = np.arange(n_images)
    pred = np.column_stack([
        cx[r, pick] + rng.normal(0, 10, n_images), cy[r, pick] + rng.normal(0, 10, n_images),
        ang[r, pick] + rng.normal(0, 0.4, n_images), w[r, pick] * rng.uniform(0.7, 1.3, n_images),
        h[r, pick] * rng.uniform(0.7, 1.3, n_images), rng.uniform(0, 1, n_images)])
    ids = [f"pcd{i:05d}" for i in range(n_images)]
    preds = {k: GraspArray(pred[i:i + 1]) for i, k in enumerate(ids)}
    gts = {k: gt_corners[i] for i, k in enumerate(ids)}
    return preds, gts


def run(args) -> list[dict]:
    n = 1000 if getattr(args, "quick", False) else 10_000
    repeat = getattr(args, "repeat", None) or 3
    preds, gts = make_problem(n)
    rows = []
    for mode in ("exact", "raster"):
        cfg = MetricConfig(iou_mode=mode)
        times = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            res = evaluate(preds, gts, cfg)
            times.append(time.perf_counter() - t0)
        best = float(min(times))
        rows.append({"name": f"metric_{mode}", "images": n, "gt_per_image": 5, "top_k": 1,
                     "median_s": float(np.median(times)), "best_s": best, "accuracy": res.accuracy,
                     "target_s": TARGETS_S[mode], "ok": bool(np.median(times) <= TARGETS_S[mode])})
    return rows
