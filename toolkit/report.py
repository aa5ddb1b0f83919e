"""Evaluation reports: ``metrics.json`` (machine-readable), ``report.html`` (self-contained, opens
from disk with no network: plots and overlays are embedded as base64 PNG/JPEG) and overlays.

Drawing convention for overlays: ground-truth positives in green, the scored (top-1) prediction in
red when it fails and blue when it succeeds; the first edge (p0->p1, the closing direction) of each
rectangle is drawn thicker, so the jaw sides are the thin ones.
"""

from __future__ import annotations

import base64
import html
import io
from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from toolkit.geometry import GraspArray
from toolkit.io import atomic_write_text
from toolkit.metrics import MetricConfig, MetricsResult, evaluate

GREEN = (40, 200, 40)
RED = (230, 40, 40)
BLUE = (40, 110, 255)


def draw_rectangles(rgb: np.ndarray, corners: np.ndarray, colour, thickness: int = 1) -> np.ndarray:
    """A copy of ``rgb`` (H, W, 3) uint8 with ``(N, 4, 2)`` rectangles drawn; edge p0->p1 thicker."""
    import cv2

    out = np.ascontiguousarray(rgb.copy())
    for c in np.asarray(corners, dtype=np.float64).reshape(-1, 4, 2):
        pts = np.round(c).astype(np.int32)
        cv2.polylines(out, [pts.reshape(-1, 1, 2)], True, colour, thickness, cv2.LINE_AA)
        cv2.line(out, tuple(int(v) for v in pts[0]), tuple(int(v) for v in pts[1]), colour, thickness + 2, cv2.LINE_AA)
    return out


def overlay(rgb: np.ndarray, gt_corners: np.ndarray, pred_corners: np.ndarray | None, success: bool) -> np.ndarray:
    """Ground truth (green) plus the scored prediction (blue ok / red failed)."""
    img = draw_rectangles(rgb, gt_corners, GREEN, 1)
    if pred_corners is not None and len(pred_corners):
        img = draw_rectangles(img, pred_corners[:1], BLUE if success else RED, 2)
    return img


def crop_to_content(rgb: np.ndarray, corners: np.ndarray, margin_px: int = 50, min_side_px: int = 200) -> np.ndarray:
    """The part of ``rgb`` around ``(N, 4, 2)`` rectangles (plus a margin), so thumbnails show the grasp."""
    h, w = rgb.shape[:2]
    pts = np.asarray(corners, dtype=np.float64).reshape(-1, 2)
    if not len(pts):
        return rgb
    lo = np.floor(pts.min(axis=0)) - margin_px
    hi = np.ceil(pts.max(axis=0)) + margin_px
    centre, half = (lo + hi) / 2, np.maximum((hi - lo) / 2, min_side_px / 2)
    x0, y0 = (int(np.clip(v, 0, m)) for v, m in zip(centre - half, (w - 1, h - 1)))
    x1, y1 = (int(np.clip(v, 1, m)) for v, m in zip(centre + half, (w, h)))
    return rgb[y0:max(y1, y0 + 1), x0:max(x1, x0 + 1)]


def _png_b64(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _jpeg_b64(rgb: np.ndarray, max_side: int = 320) -> str:
    import cv2

    h, w = rgb.shape[:2]
    s = max_side / max(h, w)
    small = cv2.resize(rgb, (int(w * s), int(h * s)), interpolation=cv2.INTER_AREA) if s < 1 else rgb
    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(small, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 85])
    return base64.b64encode(buf.tobytes()).decode("ascii") if ok else ""


def threshold_curves(predictions, ground_truth, config: MetricConfig, image_ids: Sequence[str]):
    """Accuracy against the IoU threshold and against the angle threshold (other one fixed).

    Returns:
        ``{"iou": [(thr, acc), ...], "angle_deg": [(thr, acc), ...]}``.
    """
    ious = [0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.6, 0.7]
    angles = [5, 10, 15, 20, 25, 30, 35, 40, 45, 60]
    iou_curve = [(t, evaluate(predictions, ground_truth, replace(config, iou_threshold=t), image_ids).accuracy) for t in ious]
    ang_curve = [(a, evaluate(predictions, ground_truth, replace(config, angle_threshold_deg=float(a)), image_ids).accuracy)
                 for a in angles]
    return {"iou": iou_curve, "angle_deg": ang_curve}


def _curves_png(curves_by_label: Mapping[str, dict], config: MetricConfig) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
    for label, curves in curves_by_label.items():
        x, y = zip(*curves["iou"])
        axes[0].plot(x, y, marker="o", label=label)
        x, y = zip(*curves["angle_deg"])
        axes[1].plot(x, y, marker="o", label=label)
    axes[0].axvline(config.iou_threshold, color="grey", ls="--", lw=0.8)
    axes[1].axvline(config.angle_threshold_deg, color="grey", ls="--", lw=0.8)
    axes[0].set(xlabel=f"IoU threshold (angle <= {config.angle_threshold_deg:g} deg)", ylabel="accuracy", ylim=(0, 1.02))
    axes[1].set(xlabel=f"angle threshold, deg (IoU > {config.iou_threshold:g})", ylabel="accuracy", ylim=(0, 1.02))
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[1].legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    out = _png_b64(fig)
    plt.close(fig)
    return out


CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:24px;color:#222;max-width:1200px}
h1{font-size:1.5em}h2{font-size:1.2em;margin-top:1.6em;border-bottom:1px solid #ddd}
table{border-collapse:collapse;font-size:0.9em}td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}
th{background:#f3f3f3}td.l,th.l{text-align:left}.ok{color:#1a7f1a}.bad{color:#b00020}
.gallery{display:flex;flex-wrap:wrap;gap:10px}.card{font-size:0.8em;text-align:center}
.card img{display:block;border:1px solid #ccc}.muted{color:#777;font-size:0.85em}
"""


def _table(header: Sequence[str], rows: Sequence[Sequence], left: int = 1) -> str:
    th = "".join(f'<th class="l">{html.escape(str(h))}</th>' if i < left else f"<th>{html.escape(str(h))}</th>"
                 for i, h in enumerate(header))
    body = []
    for r in rows:
        tds = []
        for i, v in enumerate(r):
            cls = ' class="l"' if i < left else ""
            text = f"{v:.3f}" if isinstance(v, float) else str(v)
            tds.append(f"<td{cls}>{text if str(text).startswith('<span') else html.escape(text)}</td>")
        body.append("<tr>" + "".join(tds) + "</tr>")
    return f"<table><tr>{th}</tr>{''.join(body)}</table>"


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
            except Exception as exc:  # a report must not die on one unreadable image
                cards.append(f'<div class="card">{html.escape(image)}: image unreadable ({html.escape(str(exc))})</div>')
                continue
            preds = predictions.get(image)
            pc = None
            if preds is not None and len(preds):
                order = np.argsort(-preds.data[:, 5], kind="stable")
                pc = preds.corners()[order]
            gtc = load_gt(image)
            img = overlay(rgb, gtc, pc, v.success)
            shown = np.concatenate([np.asarray(gtc).reshape(-1, 4, 2), pc[:1]]) if pc is not None else gtc
            img = crop_to_content(img, shown)
            ang = "-" if v.angle_diff_deg is None else f"{v.angle_diff_deg:.0f}&deg;"
            status = '<span class="ok">ok</span>' if v.success else f'<span class="bad">{html.escape(v.reason or "fail")}</span>'
            cards.append(f'<div class="card"><img src="data:image/jpeg;base64,{_jpeg_b64(img, 280)}" height="220">'
                         f"{html.escape(image)} ({title}) IoU {v.best_iou:.2f}, &Delta;angle {ang}, {status}</div>")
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


def render_html(title: str, summary_rows: list[list], summary_header: list[str], sections: list[tuple[str, str]],
                facts: Mapping[str, str]) -> str:
    """A self-contained HTML page: title, facts list, summary table, then named HTML sections."""
    fact_html = "".join(f"<li><b>{html.escape(k)}</b>: {html.escape(str(v))}</li>" for k, v in facts.items())
    body = "".join(f"<h2>{html.escape(name)}</h2>{content}" for name, content in sections)
    return (f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
            f"<style>{CSS}</style></head><body><h1>{html.escape(title)}</h1><ul>{fact_html}</ul>"
            f"<h2>Summary</h2>{_table(summary_header, summary_rows, left=1)}{body}</body></html>")


def write_scoring_report(out_dir: Path, result: MetricsResult, predictions: Mapping[str, GraspArray],
                         ground_truth: Mapping[str, np.ndarray], load_rgb, facts: Mapping[str, str],
                         label: str = "predictions", plan_reasons: Mapping[str, str] | None = None) -> Path:
    """``report.html`` for one scored predictions set (summary, curves, gallery, failures, per image)."""
    ids = list(result.verdicts)
    curves = threshold_curves(predictions, ground_truth, result.config, ids)
    cfg = result.config
    summary = [[label, cfg.protocol, cfg.iou_mode, result.n_images, result.n_success, result.accuracy]]
    header = ["run", "protocol", "IoU mode", "images", "successes", "accuracy (top-1)"]
    if cfg.top_k > 1:
        summary[0].append(result.accuracy_top_k)
        header.append(f"accuracy (any of top-{cfg.top_k})")
    sections = [("Accuracy against the thresholds",
                 f'<img src="data:image/png;base64,{_curves_png({label: curves}, cfg)}">')]
    cards = gallery_cards(result, predictions, load_rgb, lambda i: ground_truth[i])
    sections.append(("Worst and best scenes",
                     '<p class="muted">green: ground truth; blue: top-1 prediction (correct); red: top-1 '
                     'prediction (wrong); thick edge: closing direction.</p>'
                     f'<div class="gallery">{"".join(cards)}</div>'))
    groups = failure_reasons(result, plan_reasons)
    rows = [[why, len(imgs), ", ".join(imgs[:15]) + (" ..." if len(imgs) > 15 else "")] for why, imgs in groups.items()]
    sections.append(("Failures by reason", _table(["reason", "images", "examples"], rows, left=1) if rows else "<p>none</p>"))
    per = [[k, '<span class="ok">yes</span>' if v.success else '<span class="bad">no</span>', v.best_iou,
            "-" if v.angle_diff_deg is None else f"{v.angle_diff_deg:.1f}", v.n_predictions, v.n_ground_truth]
           for k, v in result.verdicts.items()]
    sections.append(("Per image", _table(["image", "success", "best IoU", "angle diff (deg)", "predictions", "ground truth"], per)))
    if result.missing_predictions:
        sections.append(("Images without a prediction (counted as failures)",
                         "<p>" + html.escape(", ".join(result.missing_predictions)) + "</p>"))
    page = render_html(f"grasptk evaluation: {label}", summary, header, sections, facts)
    return atomic_write_text(Path(out_dir) / "report.html", page)


def write_evaluation_report(out_dir: Path, metrics: dict, run_results, gt, load_rgb, n_cards: int = 6) -> Path:
    """``report.html`` for planner evaluation runs (see :mod:`toolkit.evaluation`).

    Args:
        out_dir: folder to write into.
        metrics: the metrics dict of :func:`toolkit.evaluation.evaluate_planners`.
        run_results: the RunResult objects (plans per fold) behind ``metrics["runs"]``.
        gt: image id -> ``(N, 4, 2)`` ground truth.
        load_rgb: image id -> RGB image.
    """
    from toolkit.evaluation import predictions_of

    header = ["planner", "source", "protocol", "IoU", "accuracy", "std", "folds", "images", "median ms/scene"]
    rows = [[r["planner"], r["source"], r["protocol"], r["iou"], f"{100 * r['accuracy']:.1f} %",
             f"{100 * r['std']:.1f}", r["folds"], r["images"], "-" if r["median_ms"] is None else f"{r['median_ms']:.1f}"]
            for r in metrics["summary"]]
    sections: list[tuple[str, str]] = []
    if metrics.get("skipped"):
        sections.append(("Skipped runs", _table(["run", "reason"], [[s["run"], s["reason"]] for s in metrics["skipped"]])))
    curves, first_cfg = {}, None
    for rr, run in zip(run_results, metrics["runs"]):
        key, mode = next(iter(run["modes"].items()))
        cfg = MetricConfig(protocol=mode["protocol"], iou_mode=mode["iou_mode"])
        first_cfg = first_cfg or cfg
        plans = {i: r for f in rr.folds.values() for i, r in f["plans"].items()}
        ids = list(plans)
        curves[run["run"]] = threshold_curves(predictions_of(plans), {i: gt(i) for i in ids}, cfg, ids)
    if curves:
        sections.append(("Accuracy against the thresholds (first protocol/IoU mode, folds pooled)",
                         f'<img src="data:image/png;base64,{_curves_png(curves, first_cfg)}">'))
    fold_rows = []
    for run in metrics["runs"]:
        for key, mode in run["modes"].items():
            for k, f in mode["folds"].items():
                fold_rows.append([run["run"], key, k, f["n_images"], f"{100 * f['accuracy']:.1f} %"])
    sections.append(("Per fold", _table(["run", "protocol/IoU", "fold", "images", "accuracy"], fold_rows, left=2)))
    lat_rows = []
    for run in metrics["runs"]:
        for stage, v in run["latency"].items():
            lat_rows.append([run["run"], stage, "-" if v["median_ms"] is None else f"{v['median_ms']:.1f}",
                             "-" if v["p95_ms"] is None else f"{v['p95_ms']:.1f}", v["n"]])
    sections.append(("Latency per stage (ms per scene)", _table(["run", "stage", "median", "p95", "scenes"], lat_rows, left=2)))
    branch_rows, object_rows = [], []
    for run in metrics["runs"]:
        key, mode = next(iter(run["modes"].items()))
        for b, v in mode["per_branch"].items():
            branch_rows.append([run["run"], b, v["images"], f"{100 * v['accuracy']:.1f} %"])
        for o, v in mode["per_object"].items():
            object_rows.append([run["run"], o, v["category"], v["images"], f"{100 * v['accuracy']:.1f} %"])
    if branch_rows:
        sections.append(("Success per planner branch / grasp kind", _table(["run", "branch", "images", "accuracy"], branch_rows, left=2)))
    for rr, run in zip(run_results, metrics["runs"]):
        key, mode = next(iter(run["modes"].items()))
        cfg = MetricConfig(protocol=mode["protocol"], iou_mode=mode["iou_mode"])
        plans = {i: r for f in rr.folds.values() for i, r in f["plans"].items()}
        preds = predictions_of(plans)
        res = evaluate(preds, {i: gt(i) for i in plans}, cfg, image_ids=list(plans))
        cards = gallery_cards(res, preds, load_rgb, gt, n_best=n_cards // 2, n_worst=n_cards)
        groups = failure_reasons(res, {i: r.reason for i, r in plans.items() if r.reason})
        frows = [[why, len(v), ", ".join(v[:10]) + (" ..." if len(v) > 10 else "")] for why, v in groups.items()]
        sections.append((f"{run['run']}: worst and best scenes ({key})",
                         '<p class="muted">green: ground truth; blue: top-1 correct; red: top-1 wrong; thick edge: '
                         'closing direction.</p>' f'<div class="gallery">{"".join(cards)}</div>'
                         + (_table(["failure reason", "images", "examples"], frows) if frows else "")))
    if object_rows:
        sections.append(("Per object", _table(["run", "object", "category", "images", "accuracy"], object_rows, left=3)))
    facts = {"dataset": metrics["cornell"], "split": f"{metrics.get('split_kind')} folds {metrics['folds']} part {metrics['part']}",
             "metric": "Cornell: top-1, IoU > 0.25 strict, angle <= 30 deg", "toolkit": metrics["toolkit_version"]}
    page = render_html("grasptk planner evaluation", rows, header, sections, facts)
    return atomic_write_text(Path(out_dir) / "report.html", page)
