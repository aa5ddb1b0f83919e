"""The Cornell rectangle metric: the one implementation every reported number comes from.

A predicted grasp is **correct** when some ground-truth rectangle of its image has an angle
difference (modulo pi) of at most ``angle_threshold_deg`` (default 30; exactly 30 passes) *and*
an IoU strictly greater than ``iou_threshold`` (default 0.25; exactly 0.25 fails). An image is a
success when its top-1 grasp is correct; ``top_k`` > 1 also reports "any of the top k".

* ``iou_mode="exact"`` (default): polygon IoU (:func:`toolkit.geometry.iou_exact`).
* ``iou_mode="raster"``: the reference implementation (GG-CNN/GR-ConvNet ``grasp.py``) end to
  end, for comparability with their tables: pixel-filled IoU with the predicted corners kept as
  floats and the ground truth rounded half to even (:func:`toolkit.geometry.iou_raster`,
  scikit-image's pixel-centre rule), and angles taken from the first edge of the predicted float
  corners and of the rounded ground truth, rejected only when their difference exceeds the
  threshold.
* ``protocol="full"`` (default): predictions and ground truth in full-image pixels.
* ``protocol="crop"``: the reference evaluation's window of ``crop_size_px`` (224) centred on the
  mean of the image's ground-truth corners rounded half to even, truncated to integers
  (:func:`reference_crop_centre`), clamped inside the image (as GG-CNN/GR-ConvNet crop their
  input). Both sets move into crop coordinates; predictions whose centre falls outside the
  window are discarded (a crop-based network can never output them); raster IoU then drops pixels
  left of or above the window, as the reference does for negative coordinates.

Images with no prediction count as failures and are listed in ``missing_predictions``. Images with
no (valid) ground-truth rectangle cannot be scored: they are excluded and listed in
``no_ground_truth``.

The per-image best IoU is the largest IoU of the scored grasp over ground truths that pass the
angle test (0 when none passes); its angle difference is that of the best-IoU ground truth, or the
smallest angle difference over all ground truths when none passes.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

from toolkit.geometry import Grasp2D, GraspArray, angle_diff, corners_to_rect, iou_exact, iou_raster

IOU_MODES = ("exact", "raster")
PROTOCOLS = ("full", "crop")


@dataclass(frozen=True)
class MetricConfig:
    """Thresholds and mode of the Cornell metric (defaults are the literature's)."""

    iou_threshold: float = 0.25
    angle_threshold_deg: float = 30.0
    iou_mode: str = "exact"
    top_k: int = 1
    protocol: str = "full"
    crop_size_px: int = 224
    #: image size for the crop protocol's clamping when :func:`evaluate` gets no per-image sizes
    image_width_px: int | None = None
    image_height_px: int | None = None

    def __post_init__(self) -> None:
        if self.iou_mode not in IOU_MODES:
            raise ValueError(f"iou_mode must be one of {IOU_MODES}, got {self.iou_mode!r}")
        if self.protocol not in PROTOCOLS:
            raise ValueError(f"protocol must be one of {PROTOCOLS}, got {self.protocol!r}")
        if self.top_k < 1:
            raise ValueError(f"top_k must be >= 1, got {self.top_k}")
        if not 0.0 <= self.iou_threshold < 1.0:
            raise ValueError(f"iou_threshold must be in [0, 1), got {self.iou_threshold}")
        if not 0.0 <= self.angle_threshold_deg <= 90.0:
            raise ValueError(f"angle_threshold_deg must be in [0, 90], got {self.angle_threshold_deg}")
        if self.crop_size_px < 1:
            raise ValueError(f"crop_size_px must be >= 1, got {self.crop_size_px}")
        for name in ("image_width_px", "image_height_px"):
            v = getattr(self, name)
            if v is not None and v < 1:
                raise ValueError(f"{name} must be >= 1, got {v}")


@dataclass(frozen=True)
class ImageVerdict:
    """The metric's verdict on one image (top-1 grasp unless stated)."""

    success: bool
    success_top_k: bool
    best_iou: float
    angle_diff_deg: float | None
    matched_gt: int | None
    n_predictions: int
    n_ground_truth: int
    reason: str | None = None


@dataclass(frozen=True)
class MetricsResult:
    """Scores over a set of images; :meth:`to_json` is the ``metrics.json`` core."""

    config: MetricConfig
    verdicts: dict[str, ImageVerdict]
    missing_predictions: list[str] = field(default_factory=list)
    no_ground_truth: list[str] = field(default_factory=list)
    #: with ``evaluate(..., keep_pairs=True)``: the top-1 prediction's pairs with every ground
    #: truth of its image, ``{"image": (P,) index into verdicts' order, "iou": (P,), "angle_diff_rad": (P,)}``
    pairs: dict | None = field(default=None, repr=False, compare=False)

    @property
    def n_images(self) -> int:
        return len(self.verdicts)

    @property
    def n_success(self) -> int:
        return sum(v.success for v in self.verdicts.values())

    @property
    def accuracy(self) -> float:
        return self.n_success / self.n_images if self.n_images else 0.0

    @property
    def accuracy_top_k(self) -> float:
        n = self.n_images
        return sum(v.success_top_k for v in self.verdicts.values()) / n if n else 0.0

    def to_json(self) -> dict:
        """``{"accuracy", "n_images", "per_image", "iou_mode", ...}`` (DESIGN.md keys first)."""
        return {
            "accuracy": self.accuracy,
            "n_images": self.n_images,
            "n_success": self.n_success,
            "per_image": {k: v.success for k, v in self.verdicts.items()},
            "iou_mode": self.config.iou_mode,
            "protocol": self.config.protocol,
            "top_k": self.config.top_k,
            f"accuracy_top{self.config.top_k}": self.accuracy_top_k,
            "iou_threshold": self.config.iou_threshold,
            "angle_threshold_deg": self.config.angle_threshold_deg,
            "missing_predictions": list(self.missing_predictions),
            "no_ground_truth": list(self.no_ground_truth),
            "per_image_detail": {k: asdict(v) for k, v in self.verdicts.items()},
        }


def _as_grasp_array(preds) -> GraspArray:
    if isinstance(preds, GraspArray):
        return preds
    return GraspArray.from_grasps(list(preds))


def reference_crop_centre(gt_corners: np.ndarray) -> np.ndarray:
    """The reference crop centre ``(2,)`` ``(x, y)`` of one image's ``(N, 4, 2)`` ground truth:
    the mean of all corners rounded half to even (the reference parser), truncated to integers."""
    c = np.rint(np.asarray(gt_corners, dtype=np.float64).reshape(-1, 2))
    return np.floor(c.mean(axis=0))


def crop_origins(centres_xy: np.ndarray, config: MetricConfig, sizes_wh: np.ndarray | None = None) -> np.ndarray:
    """Top-left ``(x, y)`` of reference crop windows centred on ``(N, 2)`` points (truncated to
    integers), clamped inside the image: ``left = clamp(floor(x) - S/2, 0, W - S)``, same for
    the top (GG-CNN/GR-ConvNet crop convention).

    Args:
        centres_xy: ``(N, 2)`` window centres.
        config: the crop size, and the image size when ``sizes_wh`` is None.
        sizes_wh: ``(N, 2)`` or ``(2,)`` image ``(width, height)`` per window.

    Returns:
        ``(N, 2)`` origins.

    Raises:
        ValueError: no image size given (neither ``sizes_wh`` nor the config's).
    """
    c = np.floor(np.asarray(centres_xy, dtype=np.float64).reshape(-1, 2))
    if sizes_wh is None:
        if config.image_width_px is None or config.image_height_px is None:
            raise ValueError("the crop protocol needs the image size (per image, or in the MetricConfig)")
        sizes_wh = (config.image_width_px, config.image_height_px)
    wh = np.broadcast_to(np.asarray(sizes_wh, dtype=np.float64).reshape(-1, 2), c.shape)
    half = config.crop_size_px // 2
    x0 = np.clip(c[:, 0] - half, 0, np.maximum(wh[:, 0] - config.crop_size_px, 0))
    y0 = np.clip(c[:, 1] - half, 0, np.maximum(wh[:, 1] - config.crop_size_px, 0))
    return np.column_stack([x0, y0])


def crop_origin(gt_corners: np.ndarray, config: MetricConfig, size_wh: tuple[int, int] | None = None) -> np.ndarray:
    """Crop window origin ``(2,)`` for one image's ``(N, 4, 2)`` ground truth
    (:func:`reference_crop_centre`) in an image of ``size_wh``."""
    return crop_origins(reference_crop_centre(gt_corners), config, size_wh)[0]


def _first_edge_angle(corners: np.ndarray) -> np.ndarray:
    """The reference's rectangle angle ``(N,)``: its first edge p0 -> p1 in (row, col) terms,
    ``((atan2(-dy, dx) + pi/2) mod pi) - pi/2`` (minus the toolkit's pixel angle; differences
    modulo pi are the same)."""
    c = np.asarray(corners, dtype=np.float64).reshape(-1, 4, 2)
    dx, dy = c[:, 1, 0] - c[:, 0, 0], c[:, 1, 1] - c[:, 0, 1]
    return np.mod(np.arctan2(-dy, dx) + math.pi / 2, math.pi) - math.pi / 2


def _ragged_arange(counts: np.ndarray) -> np.ndarray:
    """``[0..c0-1, 0..c1-1, ...]`` for ``counts`` ``(N,)`` (vectorised)."""
    total = int(counts.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64)
    starts = np.cumsum(counts) - counts
    return np.arange(total) - np.repeat(starts, counts)


def evaluate(
    predictions: Mapping[str, GraspArray | Sequence[Grasp2D]],
    ground_truth: Mapping[str, np.ndarray],
    config: MetricConfig | None = None,
    image_ids: Sequence[str] | None = None,
    image_sizes_wh: Mapping[str, tuple[int, int]] | None = None,
    keep_pairs: bool = False,
) -> MetricsResult:
    """Score predictions against ground truth with the Cornell metric.

    All images are scored in one vectorised pass: every (ranked prediction, ground truth) pair of
    every image is flattened, pairs failing the angle test skip the IoU computation.

    Args:
        predictions: image id -> grasps (ranked by ``score``, highest first; ties keep order).
        ground_truth: image id -> ``(N, 4, 2)`` positive rectangle corners (Cornell order).
        config: thresholds and modes.
        image_ids: the images to score (default: every image in ``ground_truth``). Predictions
            for other images are ignored.
        image_sizes_wh: image id -> ``(width, height)`` px; the crop protocol clamps each window
            inside its own image (without it, the config's image size; neither: ValueError).
        keep_pairs: also compute the IoU of every top-1 pair within the curves' largest angle
            threshold and keep the pairs in ``result.pairs`` (for :func:`threshold_curves`).

    Returns:
        MetricsResult with a verdict per scored image.
    """
    config = config or MetricConfig()
    ids = list(ground_truth) if image_ids is None else list(image_ids)

    scored, missing, no_gt = [], [], []
    gt_list, pred_list = [], []
    for image in ids:
        gt = ground_truth.get(image)
        g = np.asarray(gt, dtype=np.float64).reshape(-1, 4, 2) if gt is not None else np.zeros((0, 4, 2))
        if len(g) == 0:
            no_gt.append(image)
            continue
        raw = predictions.get(image)
        preds = _as_grasp_array(raw if raw is not None else [])
        if len(preds) == 0:
            missing.append(image)
        scored.append(image)
        gt_list.append(g)
        pred_list.append(preds.data)

    n_img = len(scored)
    n_gt = np.array([len(g) for g in gt_list], dtype=np.int64)
    n_pred = np.array([len(p) for p in pred_list], dtype=np.int64)
    G = np.concatenate(gt_list) if n_img else np.zeros((0, 4, 2))
    P = np.concatenate(pred_list) if n_img else np.zeros((0, 6))
    g_img = np.repeat(np.arange(n_img), n_gt)
    p_img = np.repeat(np.arange(n_img), n_pred)
    g_start = np.cumsum(n_gt) - n_gt
    g_angle = corners_to_rect(G)[:, 2] if len(G) else np.zeros(0)

    # rank predictions per image by score (stable), in the protocol's frame
    order = np.lexsort((-P[:, 5], p_img)) if len(P) else np.zeros(0, dtype=np.int64)
    P, p_img = P[order], p_img[order]
    P_corners = GraspArray(P).corners() if len(P) else np.zeros((0, 4, 2))
    if config.protocol == "crop" and n_img:
        sums = np.add.reduceat(np.rint(G).reshape(-1, 8), g_start, axis=0).reshape(-1, 4, 2).sum(axis=1)
        sizes = None if image_sizes_wh is None else np.array([image_sizes_wh[i] for i in scored], dtype=np.float64)
        origin = crop_origins(sums / (4 * n_gt[:, None]), config, sizes)  # reference_crop_centre per image
        G = G - origin[g_img][:, None]
        P_corners = P_corners - origin[p_img][:, None]
        centres = P_corners.mean(axis=1)
        inside = np.all((centres >= 0) & (centres < config.crop_size_px), axis=1)
        P, p_img, P_corners = P[inside], p_img[inside], P_corners[inside]
    rank = _ragged_arange(np.bincount(p_img, minlength=n_img)) if len(P) else np.zeros(0, dtype=np.int64)
    keep = rank < config.top_k
    P, p_img, P_corners, rank = P[keep], p_img[keep], P_corners[keep], rank[keep]

    # every kept prediction against every ground truth of its image
    reps = n_gt[p_img]
    pair_pred = np.repeat(np.arange(len(P)), reps)
    pair_gt = np.repeat(g_start[p_img], reps) + _ragged_arange(reps)
    pair_img = p_img[pair_pred]
    pair_rank = rank[pair_pred]
    if config.iou_mode == "raster":
        # the reference end to end: angles of the first edges of the predicted float corners and
        # of the rounded ground truth, compared as it does (rejected only above the threshold)
        p_ang, g_ang = _first_edge_angle(P_corners), _first_edge_angle(np.rint(G))
        diff = np.abs(np.mod(p_ang[pair_pred] - g_ang[pair_gt] + math.pi / 2, math.pi) - math.pi / 2)
    else:
        diff = np.atleast_1d(angle_diff(P[pair_pred, 2], g_angle[pair_gt])) if len(pair_pred) else np.zeros(0)
    angle_ok = angle_within(diff, config.angle_threshold_deg, config.iou_mode)
    top1 = pair_rank == 0
    curve_max_rad = math.radians(max(max(CURVE_ANGLE_THRESHOLDS_DEG), config.angle_threshold_deg)) + 1e-9
    need = angle_ok | (top1 & (diff <= curve_max_rad)) if keep_pairs else angle_ok
    iou = np.zeros(len(pair_pred))
    if np.any(need):
        fn = iou_exact if config.iou_mode == "exact" else iou_raster
        iou[need] = fn(P_corners[pair_pred[need]], G[pair_gt[need]])
    correct = angle_ok & (iou > config.iou_threshold)

    # per-image reductions over the top-1 pairs and over all kept pairs
    has_pairs = np.bincount(pair_img, minlength=n_img) > 0
    success = np.zeros(n_img, bool)
    np.logical_or.at(success, pair_img[top1 & correct], True)
    success_k = np.zeros(n_img, bool)
    np.logical_or.at(success_k, pair_img[correct], True)
    verdicts: dict[str, ImageVerdict] = {}
    sel = np.flatnonzero(top1)
    # best IoU among angle-passing pairs; else smallest angle difference
    key_iou = np.where(angle_ok[sel], iou[sel], -1.0)
    o = np.lexsort((-key_iou, pair_img[sel]))
    first = np.ones(len(o), bool)
    first[1:] = pair_img[sel][o][1:] != pair_img[sel][o][:-1]
    best_pair = dict(zip(pair_img[sel][o][first].tolist(), sel[o][first].tolist()))
    o2 = np.lexsort((diff[sel], pair_img[sel]))
    first2 = np.ones(len(o2), bool)
    first2[1:] = pair_img[sel][o2][1:] != pair_img[sel][o2][:-1]
    min_diff_pair = dict(zip(pair_img[sel][o2][first2].tolist(), sel[o2][first2].tolist()))
    for i, image in enumerate(scored):
        if not has_pairs[i]:
            reason = "no prediction" if n_pred[i] == 0 else "no prediction inside the crop window"
            verdicts[image] = ImageVerdict(False, False, 0.0, None, None, int(n_pred[i]), int(n_gt[i]), reason)
            continue
        j = best_pair[i]
        if angle_ok[j]:
            best_iou, best_diff, matched = float(iou[j]), float(diff[j]), int(pair_gt[j] - g_start[i])
        else:
            j = min_diff_pair[i]
            best_iou, best_diff, matched = 0.0, float(diff[j]), None
        verdicts[image] = ImageVerdict(bool(success[i]), bool(success_k[i]), best_iou, math.degrees(best_diff),
                                       matched, int(n_pred[i]), int(n_gt[i]), None)
    pairs = None
    if keep_pairs:
        pairs = {"image": pair_img[top1], "iou": iou[top1], "angle_diff_rad": diff[top1], "n_images": n_img,
                 "max_angle_rad": curve_max_rad}
    return MetricsResult(config, verdicts, missing, no_gt, pairs)


def angle_within(diff_rad: np.ndarray, threshold_deg: float, iou_mode: str) -> np.ndarray:
    """Which angle differences pass the angle test, the one rule of verdicts and curves.

    Args:
        diff_rad: ``(N,)`` absolute angle differences modulo pi, radians.
        threshold_deg: the angle threshold; exactly the threshold passes.
        iou_mode: ``"raster"`` compares as the reference does (``not diff > pi / (180 / t)``, so
            a NaN passes); ``"exact"`` allows 1e-9 rad of slack so that "exactly 30 degrees"
            survives the float rounding of corners.

    Returns:
        ``(N,)`` bool.
    """
    if iou_mode == "raster":
        thr = math.pi / (180.0 / threshold_deg) if threshold_deg else 0.0  # 30 -> pi/6
        return ~(diff_rad > thr)
    return diff_rad <= math.radians(threshold_deg) + 1e-9


#: thresholds of the report's curves
CURVE_IOU_THRESHOLDS = (0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.6, 0.7)
CURVE_ANGLE_THRESHOLDS_DEG = (5, 10, 15, 20, 25, 30, 35, 40, 45, 60)


def threshold_curves(result: MetricsResult, iou_thresholds: Sequence[float] = CURVE_IOU_THRESHOLDS,
                     angle_thresholds_deg: Sequence[float] = CURVE_ANGLE_THRESHOLDS_DEG) -> dict[str, list]:
    """Top-1 accuracy against the IoU threshold (angle threshold fixed) and against the angle
    threshold (IoU threshold fixed), from one scoring pass: each pair's IoU and angle difference
    were computed once (``evaluate(..., keep_pairs=True)``) and are thresholded here.

    Returns:
        ``{"iou": [(threshold, accuracy), ...], "angle_deg": [(threshold, accuracy), ...]}``.

    Raises:
        ValueError: ``result`` was computed without ``keep_pairs``.
    """
    if result.pairs is None:
        raise ValueError("threshold_curves needs evaluate(..., keep_pairs=True)")
    cfg, p = result.config, result.pairs
    if max(angle_thresholds_deg, default=0.0) > math.degrees(p["max_angle_rad"]):
        raise ValueError(f"angle thresholds above {math.degrees(p['max_angle_rad']):.0f} deg need a wider keep_pairs")
    n = p["n_images"]
    img, iou, diff = p["image"], p["iou"], p["angle_diff_rad"]

    def accuracy(ok: np.ndarray) -> float:
        hit = np.zeros(n, bool)
        hit[img[ok]] = True
        return float(hit.sum() / n) if n else 0.0

    angle_ok = angle_within(diff, cfg.angle_threshold_deg, cfg.iou_mode)
    iou_ok = iou > cfg.iou_threshold
    return {"iou": [(float(t), accuracy(angle_ok & (iou > t))) for t in iou_thresholds],
            "angle_deg": [(float(a), accuracy(iou_ok & angle_within(diff, a, cfg.iou_mode)))
                          for a in angle_thresholds_deg]}
