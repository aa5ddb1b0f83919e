"""``grasptk bench labels``: label quality against synthetic truth, Cornell mask coverage, speed.

Rows:

* ``synth_mask_iou``: median IoU of :func:`toolkit.segment.segment_image_mask` masks against the
  synthetic ``pcdXXXXmask.png`` truth (target >= 0.9).
* ``synth_edges_*`` / ``synth_corners_*``: precision and recall of
  :func:`toolkit.labels.edges.extract_features` on the segmented masks against ``synth.json``'s
  edges (centre = segment midpoint, angle = segment direction) and corners (position; the truth
  has no corner angle, so corners match on position only; truth corners closer than 3 px are
  one corner). A match is one-to-one (greedy by
  distance), centre within 5 px and, for edges, angle within 10 degrees (target >= 0.9 each).
  Edge precision leaves out, like PASCAL VOC's *difficult* objects, unmatched predictions lying
  on a stretch that is straight to within 0.5 px without being exactly straight
  (:func:`toolkit.synth.truth.nearly_straight`: a mug handle's side); the note gives the
  figure counting them. 120 scenes of seed ``SYNTH_SEED``, which no threshold was set on.
  The same figures on the *true* masks (``*_truemask``) separate extraction from segmentation.
* ``hard_<class>_labels``: the same on the hard classes of issue 14 (``HARD_CATEGORIES``: tall
  boxes, pale / clear / thin objects, straps, handles and clips; 8 scenes a class, 2 with ``--quick``,
  of seed ``SYNTH_SEED``): the value is the segmented masks' median IoU, the note gives the
  edges' and corners' counts on them (matched, found, true; edges found on nearly straight
  stretches left out, as above). Reported without a target (``ok`` is None):
  they say where the labels are weak (a goggles' concave corners, a clear glass's edges), they
  are not a gate.
* ``cornell_grasp_centres_in_mask``: share of the real sample's cpos centres inside the mask
  (``../shared/data/cornell-sample``; target >= 0.95).
* ``convert_edges_scenes_per_s``: the whole ``convert edges`` (read, segment, extract, write) on the
  Cornell sample with 2 workers (target >= 20).
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import time
from pathlib import Path

import numpy as np

HELP = "label quality (mask IoU, edge/corner P/R on synthetic truth), Cornell mask coverage, speed"

MATCH_PX = 5.0
MATCH_DEG = 10.0
SYNTH_SEED = 2027  # held out: the extraction thresholds were set on seeds 0 and 1


def _greedy_match(pred_xy: np.ndarray, true_xy: np.ndarray, ok: np.ndarray) -> set[int]:
    """Indices of the predictions matched one-to-one (closest pairs first) among allowed pairs.

    Args:
        pred_xy: ``(P, 2)``; true_xy: ``(T, 2)``; ok: ``(P, T)`` bool allowed pairs.
    """
    if len(pred_xy) == 0 or len(true_xy) == 0:
        return set()
    d = np.linalg.norm(pred_xy[:, None] - true_xy[None], axis=2)
    d = np.where(ok & (d <= MATCH_PX), d, np.inf)
    used_p, used_t = set(), set()
    for flat in np.argsort(d, axis=None):
        p, t = np.unravel_index(flat, d.shape)
        if not np.isfinite(d[p, t]):
            break
        if p in used_p or t in used_t:
            continue
        used_p.add(int(p))
        used_t.add(int(t))
    return used_p


def _on_segments(xy: np.ndarray, angle_rad: np.ndarray, seg: np.ndarray, tol_px: float) -> np.ndarray:
    """``(P,)`` bool: point ``xy[i]`` lies within ``tol_px`` of one of the ``(K, 2, 2)`` segments
    running within ``MATCH_DEG`` of ``angle_rad[i]``."""
    from toolkit.geometry import angle_diff

    if len(xy) == 0 or len(seg) == 0:
        return np.zeros(len(xy), bool)
    a, b = seg[:, 0], seg[:, 1]
    ab = b - a
    t = np.clip(np.einsum("pkd,kd->pk", xy[:, None] - a[None], ab) / np.maximum(np.sum(ab * ab, 1), 1e-12), 0, 1)
    dist = np.linalg.norm(xy[:, None] - (a[None] + t[..., None] * ab[None]), axis=2)
    seg_angle = np.arctan2(ab[:, 1], ab[:, 0])
    along = angle_diff(angle_rad[:, None], seg_angle[None]) <= math.radians(MATCH_DEG)
    return np.any((dist <= tol_px) & along, axis=1)


def dedupe_points(xy: np.ndarray, tol_px: float = 3.0) -> np.ndarray:
    """Merge points closer than ``tol_px`` (the truth polygon sometimes splits one corner into two
    vertices a pixel apart, each turning part of the way): ``(N, 2)`` -> ``(M, 2)``."""
    kept: list[np.ndarray] = []
    for p in xy:
        if all(np.hypot(*(p - q)) >= tol_px for q in kept):
            kept.append(p)
    return np.asarray(kept).reshape(-1, 2)


def feature_matches(boxes, truth_edges: list[dict], truth_corners: list[dict],
                    difficult_edges: np.ndarray | None = None) -> dict[str, int]:
    """Counts ``tp/pred/true`` for edges and corners of one scene (module docstring rule).

    ``difficult_edges``: ``(K, 2, 2)`` nearly straight stretches
    (:func:`toolkit.synth.truth.nearly_straight`). An unmatched predicted edge whose centre lies
    on one of them (within 2 px, same direction) but on no exact edge is *difficult*: counted in
    ``edge_difficult``, not in ``edge_pred``; ``edge_pred_all`` counts every prediction.
    """
    from toolkit.geometry import angle_diff

    e = [b for b in boxes if b.class_name == "edge"]
    c = [b for b in boxes if b.class_name == "corner"]
    pe = np.array([[b.cx, b.cy] for b in e]).reshape(-1, 2)
    pa = np.array([b.angle_rad for b in e])
    te = np.array([[(d["p0"][0] + d["p1"][0]) / 2, (d["p0"][1] + d["p1"][1]) / 2] for d in truth_edges]).reshape(-1, 2)
    ta = np.array([math.atan2(d["p1"][1] - d["p0"][1], d["p1"][0] - d["p0"][0]) for d in truth_edges])
    ok_e = (angle_diff(pa[:, None], ta[None]) <= math.radians(MATCH_DEG)) if len(pa) and len(ta) else \
        np.zeros((len(pa), len(ta)), bool)
    hit = _greedy_match(pe, te, np.asarray(ok_e, bool).reshape(len(pe), len(te)))
    missed = np.array([i not in hit for i in range(len(pe))], bool)
    n_difficult = 0
    if difficult_edges is not None and missed.any():
        exact = np.array([[d["p0"], d["p1"]] for d in truth_edges], float).reshape(-1, 2, 2)
        difficult = _on_segments(pe, pa, np.asarray(difficult_edges, float).reshape(-1, 2, 2), 2.0) & \
            ~_on_segments(pe, pa, exact, 2.0)
        n_difficult = int(np.sum(missed & difficult))
    pc = np.array([[b.cx, b.cy] for b in c]).reshape(-1, 2)
    tc = dedupe_points(np.array([[d["x"], d["y"]] for d in truth_corners]).reshape(-1, 2))
    return {"edge_tp": len(hit), "edge_pred": len(pe) - n_difficult, "edge_true": len(te),
            "edge_difficult": n_difficult, "edge_pred_all": len(pe),
            "corner_tp": len(_greedy_match(pc, tc, np.ones((len(pc), len(tc)), bool))),
            "corner_pred": len(pc), "corner_true": len(tc)}


def _pr(tot: dict, kind: str) -> tuple[float, float]:
    p = tot[f"{kind}_tp"] / tot[f"{kind}_pred"] if tot[f"{kind}_pred"] else 1.0
    r = tot[f"{kind}_tp"] / tot[f"{kind}_true"] if tot[f"{kind}_true"] else 1.0
    return p, r


def synth_quality(root: Path) -> dict:
    """Mask IoU and feature P/R over a generated synthetic set (``synth.json`` beside the scenes)."""
    import cv2

    from toolkit.data import open_dataset
    from toolkit.labels.edges import extract_features
    from toolkit.segment import segment_image_mask
    from toolkit.synth.truth import nearly_straight

    meta = json.loads((root / "synth.json").read_text(encoding="utf-8"))
    ds = open_dataset(root)
    ious, sources = [], {}
    tot = {k: 0 for k in ("edge_tp", "edge_pred", "edge_true", "edge_difficult", "edge_pred_all",
                          "corner_tp", "corner_pred", "corner_true")}
    min_edge_px = float(meta.get("config", {}).get("truth", {}).get("min_edge_px", 16.0))
    tot_true = dict(tot)
    per_category: dict[str, list[float]] = {}
    per_cat: dict[str, dict[str, int]] = {}
    for image_id, rec in meta["scenes"].items():
        truth = cv2.imread(str(root / rec["mask"]), cv2.IMREAD_GRAYSCALE) > 127
        seg = segment_image_mask(ds.scene(image_id))
        sources[seg.source] = sources.get(seg.source, 0) + 1
        iou = float((seg.mask & truth).sum() / max((seg.mask | truth).sum(), 1))
        ious.append(iou)
        per_category.setdefault(rec.get("category", "?"), []).append(iou)
        cat = per_cat.setdefault(rec.get("category", "?"), {k: 0 for k in tot})
        difficult = nearly_straight(rec["silhouette"], min_edge_px)
        for boxes, accs in ((extract_features(seg.mask), (tot, cat)), (extract_features(truth), (tot_true,))):
            for k, v in feature_matches(boxes, rec["edges"], rec["corners"], difficult).items():
                for acc in accs:
                    acc[k] += v
    return {"n": len(ious), "iou_median": float(np.median(ious)), "iou_mean": float(np.mean(ious)),
            "sources": sources, "seg": tot, "true": tot_true, "per_category": per_cat,
            "worst_categories": sorted(((float(np.median(v)), k) for k, v in per_category.items()))[:3]}


def cornell_coverage(sample: Path) -> dict:
    """Share of positive-rectangle centres inside the segmented mask, and mask sources."""
    from toolkit.data import open_dataset
    from toolkit.segment import segment_image_mask

    ds = open_dataset(sample)
    inside = total = 0
    sources: dict[str, int] = {}
    for image_id in ds.ids:
        scene = ds.scene(image_id)
        seg = segment_image_mask(scene)
        sources[seg.source] = sources.get(seg.source, 0) + 1
        g = scene.positives().data
        h, w = seg.mask.shape
        cols = np.clip(np.floor(g[:, 0]).astype(int), 0, w - 1)
        rows = np.clip(np.floor(g[:, 1]).astype(int), 0, h - 1)
        inside += int(seg.mask[rows, cols].sum())
        total += len(g)
    return {"share": inside / max(total, 1), "n_grasps": total, "n_scenes": len(ds.ids), "sources": sources}


def convert_speed(sample: Path, workers: int = 2) -> dict:
    """``convert edges`` throughput (read, segment, extract, write; no overlays).

    Returns wall-clock scenes/s with ``workers`` processes (pool start included) and the CPU
    time per scene of an in-process run, with the 1-minute load average: on a shared machine
    the wall figure drops with the load, the CPU figure much less (``2000 / cpu_ms`` is what
    two free cores would give).
    """
    from toolkit.labels.dataset import run_conversion

    with tempfile.TemporaryDirectory() as tmp:
        run_conversion("edges", sample, Path(tmp) / "warm", part="all")  # imports, page cache
        c0 = time.process_time()
        m = run_conversion("edges", sample, Path(tmp) / "cpu", part="all")
        cpu_ms = (time.process_time() - c0) / max(m["n_scenes"], 1) * 1000
        t0 = time.perf_counter()
        m = run_conversion("edges", sample, Path(tmp) / "ds", workers=workers, overwrite=True, part="all")
        dt = time.perf_counter() - t0
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return {"scenes_per_s": m["n_scenes"] / dt, "n": m["n_scenes"], "seconds": dt, "cpu_ms": cpu_ms,
            "load": load}


def hard_class_rows(n_per_class: int) -> list[dict]:
    """One info row per hard class (module docstring): mask IoU, edge and corner P/R, each class
    a set of its own (``n_per_class`` scenes)."""
    from toolkit.synth import generate_dataset
    from toolkit.synth.config import HARD_CATEGORIES, SynthConfig

    rows = []
    for name in HARD_CATEGORIES:
        cfg = SynthConfig()
        cfg.output.write_clouds = False
        cfg.objects.category_weights = {name: 1.0}
        with tempfile.TemporaryDirectory() as tmp:
            root = generate_dataset(Path(tmp) / "hard", n_scenes=n_per_class, seed=SYNTH_SEED, config=cfg, workers=1)
            q = synth_quality(root)
        t = q["seg"]
        rows.append({"name": f"hard_{name.replace(' ', '_')}_labels", "value": q["iou_median"],
                     "n_scenes": q["n"], "target": "info", "ok": None,
                     "note": "mask IoU median (segmented); "
                             + ", ".join(f"{kind}s matched {t[kind + '_tp']} of {t[kind + '_pred']} found, "
                                         f"of {t[kind + '_true']} true" for kind in ("edge", "corner"))})
    return rows


def _shared_data() -> Path:
    return Path(os.environ.get("GRASPTK_SHARED_DATA", Path(__file__).resolve().parents[3] / "shared" / "data"))


def run(args) -> list[dict]:
    rows: list[dict] = []
    quick = bool(getattr(args, "quick", False))
    try:
        from toolkit.synth import generate_dataset
    except ImportError:
        generate_dataset = None
    if generate_dataset is not None:
        n = 12 if quick else 120
        with tempfile.TemporaryDirectory() as tmp:
            root = generate_dataset(Path(tmp) / "synth", n_scenes=n, seed=SYNTH_SEED, workers=1)
            q = synth_quality(root)
        rows.append({"name": "synth_mask_iou_median", "value": q["iou_median"], "n_scenes": q["n"],
                     "target": ">= 0.9", "ok": q["iou_median"] >= 0.9,
                     "note": f"sources {q['sources']}; worst {q['worst_categories']}"})
        for which, label in (("seg", ""), ("true", "_truemask")):
            for kind in ("edge", "corner"):
                p, r = _pr(q[which], kind)
                t = q[which]
                note = f"tp {t[kind + '_tp']} / pred {t[kind + '_pred']}"
                if kind == "edge":
                    strict = t["edge_tp"] / max(t["edge_pred_all"], 1)
                    note += (f" ({t['edge_difficult']} on nearly straight stretches not counted; "
                             f"counting them: {strict:.3f})")
                rows.append({"name": f"synth_{kind}s_precision{label}", "value": p, "n_scenes": q["n"],
                             "target": ">= 0.9", "ok": p >= 0.9, "note": note})
                worst = sorted((c[f"{kind}_tp"] / c[f"{kind}_true"], name, c[f"{kind}_tp"], c[f"{kind}_true"])
                               for name, c in q["per_category"].items() if c[f"{kind}_true"])[:2]
                worst_txt = ", ".join(f"{n} {tp}/{tr}" for _, n, tp, tr in worst)
                rows.append({"name": f"synth_{kind}s_recall{label}", "value": r, "n_scenes": q["n"],
                             "target": ">= 0.9", "ok": r >= 0.9,
                             "note": f"tp {t[kind + '_tp']} / true {t[kind + '_true']}"
                                     + (f"; lowest (segmented masks): {worst_txt}" if which == "seg" else "")})
        rows += hard_class_rows(2 if quick else 8)
    else:
        rows.append({"name": "synth_quality", "value": None, "target": "", "ok": None,
                     "note": "toolkit.synth not available"})
    sample = _shared_data() / "cornell-sample"
    if sample.is_dir():
        c = cornell_coverage(sample)
        rows.append({"name": "cornell_grasp_centres_in_mask", "value": c["share"], "n_scenes": c["n_scenes"],
                     "target": ">= 0.95", "ok": c["share"] >= 0.95,
                     "note": f"{c['n_grasps']} grasps; sources {c['sources']}"})
        s = convert_speed(sample, workers=2)
        rows.append({"name": "convert_edges_scenes_per_s", "value": s["scenes_per_s"], "n_scenes": s["n"],
                     "target": ">= 20", "ok": s["scenes_per_s"] >= 20,
                     "note": f"wall clock, 2 workers, {s['seconds']:.2f} s incl. pool start; "
                             f"load average {s['load']:.1f} on {os.cpu_count()} CPUs"})
        rows.append({"name": "convert_edges_cpu_ms_per_scene", "value": s["cpu_ms"], "n_scenes": s["n"],
                     "target": "<= 100 (20 scenes/s on 2 cores)", "ok": s["cpu_ms"] <= 100,
                     "note": f"in-process CPU time; 2 free cores -> {2000 / s['cpu_ms']:.0f} scenes/s"})
    else:
        rows.append({"name": "cornell", "value": None, "target": "", "ok": None,
                     "note": f"no Cornell sample at {sample}"})
    return rows
