"""Evaluation reports: ``report.html`` (self-contained, opens from disk with no network: plots
and overlays are embedded as base64 PNG/JPEG). ``metrics.json`` is written by the callers
(:mod:`toolkit.commands.eval`, :mod:`toolkit.evaluation`); this module only renders what they
scored, and imports neither.

Drawing convention for overlays: ground-truth positives in green, the scored (top-1) prediction in
red when it fails and blue when it succeeds; the first edge (p0->p1, the closing direction) of each
rectangle is drawn thicker, so the jaw sides are the thin ones.
"""

from __future__ import annotations

import html
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from toolkit.geometry import GraspArray
from toolkit.io import atomic_write_text
from toolkit.metrics import MetricConfig, MetricsResult, threshold_curves
from toolkit.viz import html as H
from toolkit.viz.draw import draw_rectangles
from toolkit.viz.plots import Panel, line_panels_png
from toolkit.viz.sheet import crop_around, encode_jpeg_b64, points_box

GREEN = (40, 200, 40)
RED = (230, 40, 40)
BLUE = (40, 110, 255)

LEGEND = ('<p class="muted">green: ground truth; blue: top-1 prediction (correct); red: top-1 '
          'prediction (wrong); thick edge: closing direction.</p>')


def overlay(rgb: np.ndarray, gt_corners: np.ndarray, pred_corners: np.ndarray | None, success: bool) -> np.ndarray:
    """A copy of ``rgb`` with the ground truth (green) and the scored prediction (blue ok / red failed)."""
    img = draw_rectangles(np.ascontiguousarray(rgb).copy(), gt_corners, GREEN, 1, first_edge_extra_px=2)
    if pred_corners is not None and len(pred_corners):
        draw_rectangles(img, pred_corners[:1], BLUE if success else RED, 2, first_edge_extra_px=2)
    return img


def curves_png(curves_by_label: Mapping[str, dict], config: MetricConfig) -> bytes:
    """PNG of accuracy against the IoU threshold and against the angle threshold, one line per run."""
    iou = {label: tuple(zip(*c["iou"])) for label, c in curves_by_label.items()}
    ang = {label: tuple(zip(*c["angle_deg"])) for label, c in curves_by_label.items()}
    return line_panels_png([
        Panel(iou, "accuracy against the IoU threshold", f"IoU threshold (angle <= {config.angle_threshold_deg:g} deg)",
              "accuracy", (0.0, 1.02), config.iou_threshold),
        Panel(ang, "accuracy against the angle threshold", f"angle threshold, deg (IoU > {config.iou_threshold:g})",
              "accuracy", (0.0, 1.02), config.angle_threshold_deg)])


@dataclass(frozen=True)
class ScoredRun:
    """What a report shows of one scored run: its verdicts (scored with ``keep_pairs``), the
    predictions behind them, and why the planner gave nothing where it did."""

    label: str
    result: MetricsResult
    predictions: Mapping[str, GraspArray]
    plan_reasons: Mapping[str, str] | None = None


def gallery_cards(result: MetricsResult, predictions: Mapping[str, GraspArray], load_rgb, load_gt,
                  n_best: int = 6, n_worst: int = 12) -> list[str]:
    """HTML cards for the best and worst scenes (by top-1 best IoU), overlays embedded."""
    items = sorted(result.verdicts.items(), key=lambda kv: (kv[1].success, kv[1].best_iou))
    worst = items[:n_worst]
    best = [kv for kv in reversed(items) if kv[1].success][:n_best]
    cards = []
    for title, group in (("worst", worst), ("best", best)):
        for image, v in group:
            try:
                rgb = load_rgb(image)
                if rgb is None:
                    raise ValueError("no image file")
            except Exception as exc:  # a report must not die on one unreadable image
                cards.append(f'<div class="card">{html.escape(image)}: image unreadable ({html.escape(str(exc))})</div>')
                continue
            preds = predictions.get(image)
            pc = None
            if preds is not None and len(preds):
                order = np.argsort(-preds.data[:, 5], kind="stable")
                pc = preds.corners()[order]
            gtc = np.asarray(load_gt(image)).reshape(-1, 4, 2)
            img = overlay(rgb, gtc, pc, v.success)
            box = points_box(np.concatenate([gtc, pc[:1]]) if pc is not None else gtc)
            if box is not None:
                img = crop_around(img, (box[0] - 50, box[1] - 50, box[2] + 50, box[3] + 50), aspect_wh=None,
                                  grow=1.0, min_side_frac=0.0, min_side_px=200)
            ang = "-" if v.angle_diff_deg is None else f"{v.angle_diff_deg:.0f}&deg;"
            state = '<span class="ok">ok</span>' if v.success else f'<span class="bad">{html.escape(v.reason or "fail")}</span>'
            cards.append(f'<div class="card">{H.img_tag(encode_jpeg_b64(img, 280), "image/jpeg", height=220)}'
                         f"{html.escape(image)} ({title}) IoU {v.best_iou:.2f}, &Delta;angle {ang}, {state}</div>")
    return cards


def failure_reasons(result: MetricsResult, plan_reasons: Mapping[str, str] | None = None) -> dict[str, list[str]]:
    """Failed images grouped by why they failed."""
    groups: dict[str, list[str]] = {}
    for image, v in result.verdicts.items():
        if v.success:
            continue
        if v.reason:
            why = v.reason
            if plan_reasons and plan_reasons.get(image):
                why = f"{why}: {plan_reasons[image]}"
        elif v.angle_diff_deg is not None and v.angle_diff_deg > result.config.angle_threshold_deg and v.best_iou == 0:
            why = "angle off every ground truth"
        elif v.best_iou == 0:
            why = "no overlap with an angle-matching ground truth"
        else:
            why = f"IoU too low (<= {result.config.iou_threshold})"
        groups.setdefault(why, []).append(image)
    return dict(sorted(groups.items(), key=lambda kv: -len(kv[1])))


def _failure_table(groups: Mapping[str, list[str]], n_examples: int = 15) -> str:
    rows = [[why, len(imgs), ", ".join(imgs[:n_examples]) + (" ..." if len(imgs) > n_examples else "")]
            for why, imgs in groups.items()]
    return H.table(["reason", "images", "examples"], rows) if rows else "<p>none</p>"


def write_scoring_report(out_dir: Path, run: ScoredRun, ground_truth: Callable[[str], np.ndarray] | Mapping,
                         load_rgb, facts: Mapping[str, str], unreadable: Mapping[str, str] | None = None) -> Path:
    """``report.html`` for one scored predictions set (summary, curves, gallery, failures, per
    image, and the images not scored: ``unreadable`` gives why a ground-truth file failed)."""
    result, cfg = run.result, run.result.config
    gt = ground_truth.__getitem__ if isinstance(ground_truth, Mapping) else ground_truth
    header = ["run", "protocol", "IoU mode", "images", "successes", "accuracy (top-1)"]
    summary = [run.label, cfg.protocol, cfg.iou_mode, result.n_images, result.n_success, result.accuracy]
    if cfg.top_k > 1:
        header.append(f"accuracy (any of top-{cfg.top_k})")
        summary.append(result.accuracy_top_k)
    sections = [("Summary", H.table(header, [summary])),
                ("Accuracy against the thresholds", H.img_tag(curves_png({run.label: threshold_curves(result)}, cfg))),
                ("Worst and best scenes", LEGEND + '<div class="gallery">'
                 + "".join(gallery_cards(result, run.predictions, load_rgb, gt)) + "</div>"),
                ("Failures by reason", _failure_table(failure_reasons(result, run.plan_reasons)))]
    per = [[k, H.Raw(H.OK if v.success else H.BAD), v.best_iou,
            "-" if v.angle_diff_deg is None else f"{v.angle_diff_deg:.1f}", v.n_predictions, v.n_ground_truth]
           for k, v in result.verdicts.items()]
    sections.append(("Per image", H.table(["image", "success", "best IoU", "angle diff (deg)", "predictions",
                                           "ground truth"], per)))
    if result.missing_predictions:
        sections.append(("Images without a prediction (counted as failures)",
                         "<p>" + html.escape(", ".join(result.missing_predictions)) + "</p>"))
    if result.no_ground_truth:
        why = unreadable or {}
        sections.append(("Images not scored (no ground-truth rectangle)", H.table(
            ["image", "why"], [[k, why.get(k, "no positive rectangle")] for k in result.no_ground_truth])))
    return atomic_write_text(Path(out_dir) / "report.html", H.page(f"grasptk evaluation: {run.label}", sections, facts))


def write_evaluation_report(out_dir: Path, metrics: dict, runs: Sequence[ScoredRun], gt: Callable[[str], np.ndarray],
                            load_rgb, n_cards: int = 6, extra_sections: Sequence[tuple[str, str]] = ()) -> Path:
    """``report.html`` for planner evaluation runs (see :mod:`toolkit.evaluation`).

    Args:
        out_dir: folder to write into.
        metrics: the metrics dict of :func:`toolkit.evaluation.evaluate_planners`.
        runs: per entry of ``metrics["runs"]``, its first protocol/IoU mode scored over the
            pooled folds with ``keep_pairs`` (curves, galleries, failures).
        gt: image id -> ``(N, 4, 2)`` ground truth.
        load_rgb: image id -> RGB image.
        extra_sections: ``(title, HTML)`` sections placed after the summary (the demo's route table).
    """
    header = ["planner", "source", "protocol", "IoU", "accuracy (mean over folds)", "std", "pooled", "folds",
              "images", "median ms/scene"]
    rows = [[r["planner"], r["source"], r["protocol"], r["iou"], f"{100 * r['accuracy']:.1f} %",
             f"{100 * r['std']:.1f}", f"{100 * r['pooled']:.1f} %", r["folds"], r["images"],
             "-" if r["median_ms"] is None else f"{r['median_ms']:.1f}"]
            for r in metrics["summary"]]
    sections: list[tuple[str, str]] = [("Summary", H.table(header, rows)), *extra_sections]
    if metrics.get("skipped"):
        sections.append(("Skipped runs", H.table(["run", "reason"], [[s["run"], s["reason"]] for s in metrics["skipped"]])))
    if metrics.get("unreadable_ground_truth"):
        sections.append(("Images not scored (unreadable ground truth)", H.table(
            ["image", "why"], [[k, v] for k, v in metrics["unreadable_ground_truth"].items()])))
    if runs:
        curves = {r.label: threshold_curves(r.result) for r in runs}
        sections.append(("Accuracy against the thresholds (first protocol/IoU mode, folds pooled)",
                         H.img_tag(curves_png(curves, runs[0].result.config))))
    fold_rows = [[run["run"], key, k, f["n_images"], f"{100 * f['accuracy']:.1f} %"]
                 for run in metrics["runs"] for key, mode in run["modes"].items() for k, f in mode["folds"].items()]
    sections.append(("Per fold", H.table(["run", "protocol/IoU", "fold", "images", "accuracy"], fold_rows, left=2)))
    lat_rows = [[run["run"], stage, "-" if v["median_ms"] is None else f"{v['median_ms']:.1f}",
                 "-" if v["p95_ms"] is None else f"{v['p95_ms']:.1f}", v["n"]]
                for run in metrics["runs"] for stage, v in run["latency"].items()]
    sections.append(("Latency per stage (ms per scene)", H.table(["run", "stage", "median", "p95", "scenes"], lat_rows, left=2)))
    branch_rows, object_rows = [], []
    for run in metrics["runs"]:
        mode = next(iter(run["modes"].values()))
        branch_rows += [[run["run"], b, v["images"], f"{100 * v['accuracy']:.1f} %"] for b, v in mode["per_branch"].items()]
        object_rows += [[run["run"], o, v["category"], v["images"], f"{100 * v['accuracy']:.1f} %"]
                        for o, v in mode["per_object"].items()]
    if branch_rows:
        sections.append(("Success per planner branch / grasp kind", H.table(["run", "branch", "images", "accuracy"], branch_rows, left=2)))
    for r, run in zip(runs, metrics["runs"]):
        key = next(iter(run["modes"]))
        cards = gallery_cards(r.result, r.predictions, load_rgb, gt, n_best=n_cards // 2, n_worst=n_cards)
        groups = failure_reasons(r.result, r.plan_reasons)
        sections.append((f"{r.label}: worst and best scenes ({key})",
                         LEGEND + f'<div class="gallery">{"".join(cards)}</div>'
                         + (_failure_table(groups, 10) if groups else "")))
    if object_rows:
        sections.append(("Per object", H.table(["run", "object", "category", "images", "accuracy"], object_rows, left=3)))
    facts = {"dataset": metrics["cornell"], "split": f"{metrics.get('split_kind')} folds {metrics['folds']} part {metrics['part']}",
             "metric": "Cornell: top-1, IoU > 0.25 strict, angle <= 30 deg", "toolkit": metrics["toolkit_version"]}
    return atomic_write_text(Path(out_dir) / "report.html", H.page("grasptk planner evaluation", sections, facts))
