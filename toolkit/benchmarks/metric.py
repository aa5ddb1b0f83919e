"""``grasptk bench metric``: scoring 10,000 images x 5 ground-truth rectangles, top-1; and a
whole ``eval`` (metric, threshold curves and ``report.html``) of 4,000 images against the
reference implementation's per-grasp loop.

Ground truth is Cornell-like (5 rectangles per image, 20-90 px openings, jaw 10-45 px, around one
object centre, angles spread as Cornell annotators spread them); predictions are one grasp per
image, jittered from a ground truth (about half near misses). Targets on 2 cores: exact <= 1 s,
raster <= 5 s; the 4,000-image evaluation with its report at least 10x faster than the reference
loop (GG-CNN / GR-ConvNet ``grasp.py``: per prediction, per ground truth, an angle test and then
two ``skimage.draw.polygon`` fills on a fresh canvas), which needs scikit-image.

The evaluation row scores in memory and renders the report with a blank image per gallery card
(reading 4,000 label files from disk is not the metric's cost).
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


def reference_loop_accuracy(preds: dict, gts: dict, angle_threshold_rad: float = np.pi / 6,
                            iou_threshold: float = 0.25) -> float:
    """Top-1 accuracy computed the way the reference code does, one grasp pair at a time.

    Ground-truth corners are rounded (half to even), the prediction's stay floats; both fill a
    canvas with ``skimage.draw.polygon`` (rows, cols); angles of the first edge as in the
    reference. Used only to time the reference's approach (it agrees with ``--iou raster``).
    """
    from skimage.draw import polygon

    def angle(c):
        dx, dy = c[1, 0] - c[0, 0], c[1, 1] - c[0, 1]
        return ((np.arctan2(-dy, dx) + np.pi / 2) % np.pi) - np.pi / 2

    hits = 0
    for image, gt in gts.items():
        order = np.argsort(-preds[image].data[:, 5], kind="stable")
        p = preds[image].corners()[order[0]]
        pa = angle(p)
        rr1, cc1 = polygon(p[:, 1], p[:, 0])
        best = 0.0
        for g in np.round(gt):
            if abs((pa - angle(g) + np.pi / 2) % np.pi - np.pi / 2) > angle_threshold_rad:
                continue
            rr2, cc2 = polygon(g[:, 1], g[:, 0])
            try:
                r_max, c_max = max(rr1.max(), rr2.max()) + 1, max(cc1.max(), cc2.max()) + 1
            except ValueError:
                continue
            canvas = np.zeros((r_max, c_max))
            canvas[rr1, cc1] += 1
            canvas[rr2, cc2] += 1
            union = np.sum(canvas > 0)
            best = max(best, np.sum(canvas == 2) / union if union else 0.0)
        hits += best > iou_threshold
    return hits / len(gts)


def eval_with_report(preds: dict, gts: dict, out_dir, iou_mode: str = "exact") -> float:
    """What ``grasptk eval`` does after reading its inputs: score (keeping the pairs for the
    curves), draw the curves and the gallery, write metrics.json and report.html. Returns the
    accuracy."""
    from pathlib import Path

    from toolkit.io import atomic_write_json
    from toolkit.report import ScoredRun, write_scoring_report

    blank = np.full((480, 640, 3), 128, np.uint8)
    result = evaluate(preds, gts, MetricConfig(iou_mode=iou_mode), keep_pairs=True)
    atomic_write_json(Path(out_dir) / "metrics.json", result.to_json())
    write_scoring_report(Path(out_dir), ScoredRun("bench", result, preds), gts, lambda i: blank, {"bench": "metric"})
    return result.accuracy


def _eval_rows(n: int, repeat: int) -> list[dict]:
    import importlib.util
    import tempfile

    preds, gts = make_problem(n, seed=1)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for mode in ("exact", "raster"):
            times, acc = [], 0.0
            for _ in range(repeat):
                t0 = time.perf_counter()
                acc = eval_with_report(preds, gts, tmp, mode)
                times.append(time.perf_counter() - t0)
            rows.append({"name": f"eval_{mode}_with_report", "images": n, "gt_per_image": 5, "top_k": 1,
                         "median_s": float(np.median(times)), "best_s": float(min(times)), "accuracy": acc})
    if importlib.util.find_spec("skimage") is None:
        rows[0]["note"] = "reference loop not timed: scikit-image is not installed"
        return rows
    t0 = time.perf_counter()
    ref_acc = reference_loop_accuracy(preds, gts)
    ref_s = time.perf_counter() - t0
    for r in rows:
        r.update({"speedup_vs_reference": ref_s / r["median_s"], "target_speedup": 10.0,
                  "ok": bool(ref_s / r["median_s"] >= 10.0)})
    rows.append({"name": "reference_per_grasp_loop", "images": n, "gt_per_image": 5, "top_k": 1,
                 "median_s": ref_s, "best_s": ref_s, "accuracy": ref_acc})
    return rows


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
    return rows + _eval_rows(400 if getattr(args, "quick", False) else 4000, repeat)
