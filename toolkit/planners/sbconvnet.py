"""SB-ConvNet: search-based post-processing of a grasp rectangle for multi-finger hands
(sb-convnet-multifinger.txt, Sections III-IV).

Per scene (:class:`SBConvNetPlanner`): a **base rectangle** from a source, ``model:PATH`` (the
paper's route, primary whenever a model is given: a grasp model via :func:`toolkit.models.load`,
``predict_grasps``) or ``geometric`` (training free, not the paper's: ``base: local_width``
closes across the narrowest graspable part near the centre of the segmented object, see
:func:`toolkit.planners.common.local_width_grasp`; ``base: minor_axis`` along the minor axis
through the centroid); an object mask: a **GrabCut** seeded by a household-detector box
(``detector``) or else by the base rectangle, expanded (the paper), or the scene segmentation
(``segmentation: scene``; ``auto``, the default, is GrabCut for a model or a detector and the
scene segmentation, already cross-checked between depth and colour, for the geometric base).
Where the depth says the object is tall, the mask is cut to the face the hand meets from above
(:func:`toolkit.planners.common.top_face_mask`). A model's calibrated rectangles are checked
against the scene segmentation (``model_check``, :func:`feasible_on_object`: on the object,
within reach); when none passes, the geometric base stands in (``fallback: geometric``).
Then :func:`plan_sbconvnet`:

1. **Centre tuning** (Sec. IV-A, Fig. 6), in the rectangle's frame (u = closing direction,
   v = across it): x - the centre moves to the middle of the object's extreme points on the line
   through it along u (balanced contact pressure; ``extent: outer`` takes the first and last
   object pixel on the line, ``run`` the stretch of object the centre lies on, for rings and
   other non-convex shapes); y - the distances to the object's extreme
   points along v ("up"/"down") must both be at least ``finger_room_px`` (room for every finger):
   the centre shifts away from a too-close edge, or to the middle of the two when the object is
   too small for both; shifts are capped by ``max_shift_px`` so the network's choice is kept.
   The x balance is repeated on the final line.
2. **Fingertip projection** (Sec. IV-B, eq. 1): fingertips sit ``k_u`` pixels outside the object's
   extreme points along u and fingers 2/3 ``k_v`` pixels either side of the axis, with
   ``k_u = k_v = k0 - (Z_c / Z_0 - 1)`` (Z_c: the camera's distance to the object's top, the
   configured camera-to-table distance less the object's height above the table measured in the
   depth, never a raw range value); the initial opening is the extent plus ``2 k_u``.
   Hands: ``parallel`` (two opposing jaws) and ``three_finger`` (the paper's SDH: finger 1 fixed,
   closing along -u; fingers 2 and 3 on the other side, turned by -/+ theta_p).
3. **Contacts and normals**: each finger closes along its direction until it meets the mask; the
   outline normal there comes from the contour's local tangent.
4. **Pivot search** (eqs. 2-3): theta_p = 0, 10, ..., 90 degrees; cost = sum over fingers of the
   angle between the finger direction and the inward surface normal (a finger that misses the
   object costs pi); the argmin wins (the smaller angle on ties).
5. **Calibrated rectangle and grasp type** (Sec. IV-C, Table I): the rectangle spans the contact
   points along u (plus ``margin_px``), jaw ``jaw_px``; type = ``lateral`` if its width <
   ``lateral_threshold_px``, else ``power`` if the object's height > ``power_height_m`` (depth:
   table plane vs object top) and ``tripod`` otherwise. **Without depth** the documented rule is
   a size proxy: ``power`` when the object's extent across the grasp axis exceeds
   ``power_threshold_px`` (the paper's 100 px), else ``tripod``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Any, ClassVar

import numpy as np

from toolkit.config import num
from toolkit.geometry import Grasp2D
from toolkit.planners import common
from toolkit.planners.base import PlanResult

__all__ = ["SBConvNetConfig", "SBConvNetPlanner", "plan_sbconvnet", "hand_fingers", "grabcut_mask",
           "geometric_base", "feasible_on_object", "alignment_score", "rank_by_alignment",
           "fingertip_offset_px", "in_pixels", "reach_px"]

HANDS = ("parallel", "three_finger")


@dataclass(frozen=True)
class SBConvNetConfig:
    """Options of the sbconvnet planner (``configs/plan/sbconvnet.yaml``).

    Attributes:
        source: ``geometric`` or ``model:PATH`` (grasp model) for the base rectangle.
        base: the geometric base: ``local_width`` (narrowest graspable part near the centre) or
            ``minor_axis`` (minor axis through the centroid).
        max_opening_m: the hand's largest opening in metres; the local-width base's reach is
            that in pixels at the object's distance (the scene camera's focal length, the
            camera-to-table distance less the object's height from the depth:
            :func:`reach_px`).
        max_opening_px: the reach in pixels, overriding ``max_opening_m`` when set (null).
        min_width_px / min_width_frac / width_weight / parallel_tol: the local-width base's
            narrowest part (in pixels, and as a share of the object's thickest part: straps and
            cords are no grasp), the weight of narrowness against nearness to the centre, and
            the width change allowed over the jaw
            (:func:`toolkit.planners.common.local_width_grasp`).
        flat_parts: drop the flat appendages first (a strap or a cord lying on the table beside
            a raised body, :func:`toolkit.planners.common.without_flat_parts`; depth needed).
        top_face: plan on the top face of tall objects (depth needed).
        tall_min_m / top_band_frac: an object is tall above this height; its top face is the
            mask where the height is within ``top_band_frac`` of the top.
        open_tops: an open cup's rim is its top face
            (:func:`toolkit.planners.common.top_face_mask`). On since 2026-12-17, with
            ``appendages``: on the rim alone the local-width base had no handle to turn from and
            closed onto it (8 synthetic mugs of seed 0: 88 % off, 38 % on), so it was off, and
            on the whole mug the base closed along the handle's axis (mugs alone at seeds 0 /
            1234 / 4242: 88 / 62 / 88 %; with both on 100 / 100 / 88 %).
        appendages: on a tall object's top face, the base's jaws must clear the object's
            appendages (a mug's handle beyond the body under the face,
            :func:`toolkit.planners.common.appendages_mask`): a base whose plate lands on one is
            turned about its centre, among chords at most ``1 + parallel_tol`` times its own and
            at least its least width, to the middle of the widest run of clear directions
            (:func:`toolkit.planners.common.clear_of_appendages`; ``info["appendages"]``).
            Not tuned (the plate share is
            :data:`toolkit.planners.common.APPENDAGE_PLATE_MAX`, the pixel grid's tolerance); with ``open_tops`` it turned the mugs above and one of
            synthetic seed 0's default mix, lost one mug of seed 4242 (a base 30 degrees off the
            handle's axis, clear of it, where the truth has none), and changed no Cornell
            sample scene nor any other synthetic set (per scene). The object-wise CV keeps both
            (synthetic seed 0 98.6 %, 92.6 % without appendages, 97.1 % without open tops;
            the sample ties).
        detector: household detector (``PATH`` or ``detector:PATH``) seeding GrabCut, or None.
        conf: confidence threshold for model outputs (the base model and the detector); None (the
            default): each model's own validated one, where its validation F1 peaked
            (:func:`common.model_conf`); ``0`` keeps every output.
        base_top_k: base rectangles calibrated per scene (model source).
        model_check: a model's calibrated rectangles must be feasible (:func:`feasible_on_object`):
            the base's centre on the scene's segmented object (within half a jaw) and the
            opening it needs (the contact span plus the margin) within the hand's reach, as
            for the geometric base; those that are not are dropped, and when
            none is left the geometric base on the scene segmentation stands in (its grasps
            flagged ``fallback: geometric``), so a weak model falls back to the training-free
            source. False: the network's rectangles as they come (the paper).
        geometric_candidate: with a model source, the geometric base is calibrated beside the
            model's rectangles (flagged ``fallback: geometric``) and every calibrated rectangle
            is ranked by its alignment cost, the pivot search's own criterion (eqs. 2-3):
            score ``1 / (1 + cost)`` (:func:`alignment_score`), the model's confidence kept as
            ``base_score``. Each cost is taken on its candidate's own mask (a model rectangle's
            GrabCut, the base's scene segmentation; calibrating the model's rectangles on the
            scene segmentation too scored lower, 90 vs 94 % with the synthetic-only models).
            Without a scene segmentation the model's rectangles are ranked by confidence.
            False: the model's rectangles ranked by its confidence (the paper). With either
            check on, the scene segmentation is at hand, and each model rectangle's GrabCut
            seed box spans the segmented object's box too (as for the geometric base with
            ``segmentation: grabcut``). Chosen on 4 of 5 object-wise folds of the Cornell sample, each fold choosing on the
            other folds' scenes (20 or 25) with the synthetic-only models, which never saw a
            real scene (2026-12-16; correct top-1 per fold 19 / 24 / 23 / 23 / 23), over the
            model's confidence ranking (15-20), the cost among the model's rectangles alone
            (14-19), the base replacing only the model's top rectangle when squarer (19-23),
            the summed cost and centroid distance over the object's size (20-22), and a model
            rectangle kept only when both squarer and nearer the centroid than the base
            (20 / 23 / 23 / 23 / 23: fold 0 chose it, ties going to the earlier entry).
        model_margin_rad: in that ranking a model rectangle's cost counts this much more
            (:func:`rank_by_alignment`): it must be squarer than the geometric base by more
            than this to out-rank it (the cost is summed over the hand's fingers, so the margin
            is too; equal scores rank the base first). 1.0 rad, chosen by nested object-wise CV
            on the Cornell sample with the synthetic-then-real (fine-tuned) models, the recipe's
            route (2026-12-17): each fold chose among 0 / 0.05 / 0.1 / 0.2 / 0.3 / 0.5 / 1.0 /
            never on the other folds' scenes (ties to the smaller), 1.0 on 4 folds and 0.1 on
            one; held-out top-1 92.0 % against 86.0 % with 0, the geometric source's 96.0 %
            (means over the folds). With the synthetic-only models the same nesting chose 0 on
            4 folds (by one scene in 20-25). With CPU-trained models the base then wins on every
            sample scene; set 0 for models that do better than it (a GPU run).
        segmentation: ``grabcut`` (the paper), ``scene`` (the scene segmentation mask) or
            ``auto`` (grabcut with a model source or a detector, else scene).
        extent: the object's extreme points along a line: ``run`` (the unbroken stretch of
            object the centre lies on; a centre off the object first moves to the nearest object
            pixel) or ``outer`` (first and last object pixel on the whole line).
        grabcut_iters: GrabCut iterations.
        grabcut_expand: the base rectangle's seed box is a square of ``expand * max(w, h)``.
        grabcut_margin_px: crop margin around the seed box (GrabCut runs on the crop).
        hand: ``parallel`` or ``three_finger``.
        k0_px / z0_m / camera_distance_m: eq. 1 (k0, Z_0 and the camera-to-table distance; Z_c
            is that less the object's height when depth gives it).
        finger_room_px: room needed on each side of the axis (y tuning); None = k_v.
        max_shift_px: largest y shift of the centre.
        pivot_step_deg / pivot_max_deg: pivot search grid (0..90 by 10).
        normal_half_window: contour points either side used for a normal.
        margin_m / jaw_m: the calibrated rectangle's opening margin and jaw size (its height) in
            metres, in pixels at the object's distance like ``max_opening_m``
            (:func:`in_pixels`).
        margin_px / jaw_px: the same in pixels, overriding the metres when set (null).
        lateral_threshold_px / power_threshold_px / power_height_m: Table I thresholds.
        min_mask_area_px: a smaller mask counts as a failed segmentation.

    Tuning (object-wise 5-fold CV, ``scripts/cv_planners.py``: per fold the setting with the
    best mean of the sample's training folds and synthetic seed 0, default and hard classes):
    ``width_weight`` 1.0 (issue 14, once the reach follows the camera: chosen on 5 of 5 folds
    over 2 / 4, kept in a second round; before, 2.0 on 5 of 5 over 0.5 / 1 / 2), ``base`` ``local_width`` over
    ``minor_axis``, ``min_width_frac`` 0.25 over 0.15 / 0.35 (once the jaw and margin were in metres,
    0.35 was chosen on 4 of 5 folds, at the same sample accuracy; it was not taken: it refuses a
    brush handle a third as wide as its head, real hairbrushes' proportion, the known-answer
    test), ``segmentation`` ``auto`` over
    ``grabcut`` for the geometric base. ``min_width_px``, ``parallel_tol``, ``tall_min_m`` and
    ``top_band_frac`` were not varied (set from the object sizes they separate); ``flat_parts``
    on (never chosen off; synthetic seed 0 98.8 vs 91.4 % off, the sample unchanged: goggles
    25 -> 88 % at seed 1234, on the truth across the lenses);
    ``max_opening_m`` is the features paper's 10 cm gripper. ``jaw_m`` / ``margin_m`` come from
    neither paper: they were 20 px / 10 px, set on the Cornell sample when the planner was
    written, and are now in metres (issue 14): 24 mm and 12 mm are those pixels at the sample's
    0.69 m and 580 px, kept by the same CV over 20 / 24 / 28 mm (24 chosen on 4 of 5 folds) and
    8 / 12 / 16 mm (12 on 5 of 5), the features planner's grid. Once the synthetic truth drew
    Cornell-sized jaws (at least 18 mm) and the goggles' grasps across the lenses, the CV chose
    ``margin_m`` 16 mm on 5 of 5 folds (the sample equal, synthetic seed 0 99.2 vs 98.8 %, one
    scene) and kept the jaw. Table I and eq. 1 values are the paper's.
    """

    source: str = "geometric"
    base: str = "local_width"
    max_opening_px: float | None = num(None, 1.0, 1e5)
    min_width_px: float = num(6.0, 0.0, 1e5)
    min_width_frac: float = num(0.25, 0.0, 1.0)
    width_weight: float = num(1.0, 0.0, 100.0)
    parallel_tol: float = num(0.25, 0.0, 1.0)
    flat_parts: bool = True
    top_face: bool = True
    tall_min_m: float = num(0.05, 0.0, 5.0)
    top_band_frac: float = num(0.1, 0.0, 1.0)
    open_tops: bool = True
    appendages: bool = True
    detector: str | None = None
    conf: float | None = num(None, 0.0, 1.0)
    base_top_k: int = num(5, 1, 1000)
    model_check: bool = True
    geometric_candidate: bool = True
    model_margin_rad: float = num(1.0, 0.0, 10.0)
    segmentation: str = "auto"
    extent: str = "outer"
    grabcut_iters: int = num(3, 1, 50)
    grabcut_expand: float = num(2.0, 1.0, 20.0)
    grabcut_margin_px: int = num(20, 0, 10000)
    hand: str = "three_finger"
    k0_px: float = num(20.0, 0.0, 1e5)
    z0_m: float = num(0.60, 0.01, 20.0)
    camera_distance_m: float = num(0.70, 0.05, 20.0)
    finger_room_px: float | None = num(None, 0.0, 1e5)
    max_shift_px: float = num(30.0, 0.0, 1e5)
    pivot_step_deg: float = num(10.0, 0.1, 180.0)
    pivot_max_deg: float = num(90.0, 0.0, 180.0)
    normal_half_window: int = num(4, 1, 1000)
    margin_m: float = num(0.016, 0.0, 0.2)
    jaw_m: float = num(0.024, 0.001, 0.2)
    margin_px: float | None = num(None, 0.0, 1e5)
    jaw_px: float | None = num(None, 1.0, 1e5)
    lateral_threshold_px: float = num(50.0, 0.0, 1e5)
    power_threshold_px: float = num(100.0, 0.0, 1e5)
    power_height_m: float = num(0.10, 0.0, 5.0)
    min_mask_area_px: float = num(50.0, 0.0, 1e10)
    max_opening_m: float = num(0.10, 0.005, 1.0)

    def __post_init__(self) -> None:
        if not (self.source == "geometric" or self.source.startswith("model:")):
            raise ValueError(f"source must be 'geometric' or 'model:PATH', got {self.source!r}")
        if self.hand not in HANDS:
            raise ValueError(f"hand must be one of {', '.join(HANDS)}, got {self.hand!r}")
        if self.segmentation not in ("grabcut", "scene", "auto"):
            raise ValueError(f"segmentation must be grabcut, scene or auto, got {self.segmentation!r}")
        if self.base not in ("local_width", "minor_axis"):
            raise ValueError(f"base must be local_width or minor_axis, got {self.base!r}")
        if self.extent not in ("run", "outer"):
            raise ValueError(f"extent must be run or outer, got {self.extent!r}")
        if self.pivot_step_deg <= 0 or not 0 <= self.pivot_max_deg <= 180:
            raise ValueError("need pivot_step_deg > 0 and 0 <= pivot_max_deg <= 180")


# --------------------------------------------------------------------------------------------
# hand model


def fingertip_offset_px(config: SBConvNetConfig, camera_distance_m: float | None = None) -> float:
    """Eq. 1: ``k_u = k_v = k0 - (Z_c / Z_0 - 1)`` in pixels (at least 1); Z_c in metres."""
    zc = config.camera_distance_m if camera_distance_m is None else camera_distance_m
    return max(1.0, config.k0_px - (zc / config.z0_m - 1.0))


def hand_fingers(hand: str, opening_px: float, k_v: float, pivot_rad: float):
    """Fingertip positions and closing directions in the grasp frame (u along closing, v across).

    Args:
        hand: ``parallel`` or ``three_finger``.
        opening_px: initial opening (distance between the opposing fingertip lines).
        k_v: half the spacing of fingers 2 and 3 across the axis.
        pivot_rad: pivot joint angle theta_p (three-finger hand only).

    Returns:
        ``(positions (F, 2), directions (F, 2), finger_angles_rad (F,))`` in (u, v) coordinates;
        finger 1 first. Finger angles are f_{p,j} of the paper relative to the closing axis.
    """
    half = opening_px / 2.0
    if hand == "parallel":
        pos = np.array([[half, 0.0], [-half, 0.0]])
        ang = np.array([math.pi, 0.0])
    else:
        pos = np.array([[half, 0.0], [-half, k_v], [-half, -k_v]])
        # finger 2 (at +v) turns towards -v, finger 3 (at -v) towards +v: f2 = +theta, f3 = -theta
        ang = np.array([math.pi, -pivot_rad, pivot_rad])
    dirs = np.column_stack([np.cos(ang), np.sin(ang)])
    return pos, dirs, ang


def _to_image(centre, u, v, local):
    local = np.asarray(local, dtype=np.float64).reshape(-1, 2)
    return centre[None] + local[:, :1] * u[None] + local[:, 1:] * v[None]


def _contacts(shape: common.MaskShape, starts, dirs, max_len_px: float):
    """First mask hit along each finger's closing ray; ``(F, 2)`` with NaN rows for misses."""
    t = np.arange(0.0, max_len_px + 1.0, 1.0)
    pts = starts[:, None, :] + t[None, :, None] * dirs[:, None, :]
    hit = common.inside(shape.mask, pts)
    first = np.argmax(hit, axis=1)
    out = pts[np.arange(len(starts)), first]
    out[~hit.any(axis=1)] = np.nan
    return out


def _normals_at(shape: common.MaskShape, normals: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Outward outline normals ``(F, 2)`` at the contour points nearest to ``pts`` (NaN stays)."""
    out = np.full_like(pts, np.nan)
    ok = np.all(np.isfinite(pts), axis=1)
    if ok.any() and len(shape.contour):
        d = np.linalg.norm(shape.contour[None] - pts[ok][:, None], axis=2)
        out[ok] = normals[np.argmin(d, axis=1)]
    return out


# --------------------------------------------------------------------------------------------
# centre tuning


def _extent(shape, point, direction, run: bool = False):
    return common.line_extents(shape, point, np.asarray(direction)[None], run)[0]


def _tune_centre(shape: common.MaskShape, centre, u, v, room_px: float, max_shift_px: float,
                 run: bool = False):
    """Sec. IV-A: balance along u, room across v, balance again. Returns (centre, info)."""
    info: dict[str, Any] = {}
    c = np.asarray(centre, dtype=np.float64)
    if run:
        c2 = common.nearest_inside(shape, c)
        if np.any(c2 != c):
            info["snapped_inside_px"] = float(np.linalg.norm(c2 - c))
        c = c2
    ext = _extent(shape, c, u, run)
    if not np.all(np.isfinite(ext)):
        c = shape.centroid.copy()
        info["snapped_to_centroid"] = True
        ext = _extent(shape, c, u)
        if not np.all(np.isfinite(ext)):
            return c, info
    c = c + u * (ext[0] + ext[1]) / 2.0  # g_c.new
    info["x_shift_px"] = float((ext[0] + ext[1]) / 2.0)
    ev = _extent(shape, c, v, run)
    shift = 0.0
    if np.all(np.isfinite(ev)):
        d_up, d_down = -ev[0], ev[1]
        if d_up < room_px and d_down < room_px or d_up + d_down < 2 * room_px:
            shift = (ev[0] + ev[1]) / 2.0  # small object: midpoint of up/down points
        elif d_up < room_px:
            shift = room_px - d_up
        elif d_down < room_px:
            shift = -(room_px - d_down)
        shift = float(np.clip(shift, -max_shift_px, max_shift_px))
        info.update(up_px=float(d_up), down_px=float(d_down))
    info["y_shift_px"] = shift
    c = c + v * shift  # g_c.cal
    ext2 = _extent(shape, c, u, run)
    if np.all(np.isfinite(ext2)):
        c = c + u * (ext2[0] + ext2[1]) / 2.0
    return c, info


# --------------------------------------------------------------------------------------------
# the core




def _grasp_type(width_px: float, height_m: float | None, across_px: float,
                cfg: SBConvNetConfig) -> tuple[str, str]:
    """Table I. Returns (grasp type, rule used)."""
    if width_px < cfg.lateral_threshold_px:
        return "lateral", "width"
    if height_m is not None:
        return ("power" if height_m > cfg.power_height_m else "tripod"), "depth_height"
    return ("power" if across_px > cfg.power_threshold_px else "tripod"), "extent_proxy"


def plan_sbconvnet(rgb: np.ndarray | None, mask: np.ndarray | None, base: Grasp2D,
                   depth: np.ndarray | None = None, config: SBConvNetConfig | None = None,
                   camera_distance_m: float | None = None) -> PlanResult:
    """Calibrate one base grasp rectangle on an object mask (the paper's post-processing).

    Args:
        rgb: ``(H, W, 3)`` uint8 image (unused by the geometry; kept for the planner signature).
        mask: ``(H, W)`` bool object mask (GrabCut or scene segmentation).
        base: the base rectangle (its angle is the closing direction).
        depth: ``(H, W)`` float metres, for the object height (grasp type), or None.
        config: options (defaults if None).
        camera_distance_m: Z_c for eq. 1 (default: :func:`toolkit.planners.common.object_distance_m` of
            ``config.camera_distance_m`` and the object's height from ``depth``).

    Returns:
        One calibrated grasp with extras ``contacts``, ``pivot_deg``, ``grasp_type``, ``hand``,
        ``initial_opening_px``; or empty grasps with ``reason``.
    """
    del rgb
    cfg = config or SBConvNetConfig()
    shape = common.mask_shape(mask, cfg.min_mask_area_px) if mask is not None else None
    if shape is None:
        return PlanResult([], [], reason="empty object mask")
    cfg = _assumed_scale(cfg, mask.shape)
    u = common.unit(base.angle_rad)
    v = np.array([-u[1], u[0]])
    height_m = common.object_height_m(depth, shape.mask) if depth is not None else None
    if camera_distance_m is None:
        camera_distance_m = common.object_distance_m(cfg.camera_distance_m, height_m)
    k = fingertip_offset_px(cfg, camera_distance_m)
    room = k if cfg.finger_room_px is None else cfg.finger_room_px
    run = cfg.extent == "run"
    centre, info = _tune_centre(shape, np.array([base.x, base.y]), u, v, room, cfg.max_shift_px,
                                run)
    ext = _extent(shape, centre, u, run)
    if not np.all(np.isfinite(ext)):
        ext = _extent(shape, centre, u)
    if not np.all(np.isfinite(ext)):
        return PlanResult([], [], reason="grasp axis misses the object", info=info)
    extent_px = float(ext[1] - ext[0])
    opening0 = extent_px + 2.0 * k
    normals = common.contour_normals(shape.contour, cfg.normal_half_window)

    if cfg.hand == "parallel":
        pivots = np.array([0.0])
    else:
        pivots = np.radians(np.arange(0.0, cfg.pivot_max_deg + 1e-9, cfg.pivot_step_deg))
    best = None
    costs = []
    for theta in pivots:
        pos, dirs, _ = hand_fingers(cfg.hand, opening0, k, float(theta))
        starts = _to_image(centre, u, v, pos)
        dirs_img = dirs[:, :1] * u[None] + dirs[:, 1:] * v[None]
        cps = _contacts(shape, starts, dirs_img, opening0 + 2 * k)
        n_out = _normals_at(shape, normals, cps)
        miss = ~np.all(np.isfinite(cps), axis=1)
        cosang = np.sum(dirs_img * -np.nan_to_num(n_out), axis=1)
        dev = np.where(miss, math.pi, np.arccos(np.clip(cosang, -1.0, 1.0)))
        cost = float(dev.sum())
        costs.append(cost)
        if best is None or cost < best[0] - 1e-9:
            best = (cost, float(theta), cps, miss)
    cost, theta, cps, miss = best
    hit = cps[~miss]
    if len(hit) >= 2:
        proj = (hit - centre[None]) @ u
        lo, hi = float(proj.min()), float(proj.max())
    else:
        lo, hi = float(ext[0]), float(ext[1])
    if hi - lo < 1.0:
        lo, hi = float(ext[0]), float(ext[1])
    rect_centre = centre + u * (lo + hi) / 2.0
    width = (hi - lo) + cfg.margin_px
    grasp = Grasp2D(rect_centre[0], rect_centre[1], base.angle_rad, width, cfg.jaw_px, base.score)
    across = _extent(shape, rect_centre, v)
    across_px = float(across[1] - across[0]) if np.all(np.isfinite(across)) else 0.0
    gtype, rule = _grasp_type(hi - lo, height_m, across_px, cfg)
    extras = {"contacts": [None if m else [float(p[0]), float(p[1])] for p, m in zip(cps, miss)],
              "pivot_deg": 0.0 if cfg.hand == "parallel" else math.degrees(theta),
              "grasp_type": gtype, "hand": cfg.hand, "initial_opening_px": opening0,
              "alignment_cost_rad": cost}
    info.update(grasp_type_rule=rule, object_height_m=height_m, extent_px=extent_px,
                pivot_costs_rad=costs, k_px=k, camera_distance_m=camera_distance_m)
    return PlanResult([grasp], [extras], info=info)


# --------------------------------------------------------------------------------------------
# base rectangles and segmentation


def reach_px(config: SBConvNetConfig, focal_px: float, distance_m: float | None = None) -> float:
    """The hand's largest opening in pixels: ``max_opening_px`` when set, else ``max_opening_m``
    at ``distance_m`` (default ``config.camera_distance_m``) with focal length ``focal_px``."""
    d = config.camera_distance_m if distance_m is None else distance_m
    return common.length_px(config.max_opening_px, config.max_opening_m, focal_px, d)


def in_pixels(config: SBConvNetConfig, focal_px: float, distance_m: float | None = None) -> SBConvNetConfig:
    """``config`` with the hand's reach, jaw and margin in pixels at ``distance_m`` (default
    ``config.camera_distance_m``) for focal length ``focal_px``: ``max_opening_px``, ``jaw_px``
    and ``margin_px`` set (those already set in pixels are kept)."""
    d = config.camera_distance_m if distance_m is None else distance_m
    return replace(config, max_opening_px=reach_px(config, focal_px, d),
                   jaw_px=common.length_px(config.jaw_px, config.jaw_m, focal_px, d),
                   margin_px=common.length_px(config.margin_px, config.margin_m, focal_px, d))


def _assumed_scale(config: SBConvNetConfig, mask_hw: tuple[int, ...]) -> SBConvNetConfig:
    """``config`` in pixels at Cornell's assumed camera (for the image size) and
    ``camera_distance_m``, when a caller did not convert it for its scene (:func:`in_pixels`)."""
    if None not in (config.max_opening_px, config.jaw_px, config.margin_px):
        return config
    from toolkit.data import assumed_camera

    return in_pixels(config, assumed_camera((int(mask_hw[1]), int(mask_hw[0]))).fx)


def geometric_base(mask: np.ndarray | None, config: SBConvNetConfig,
                   reach_px_: float | None = None, appendages: np.ndarray | None = None,
                   info: dict | None = None) -> Grasp2D | None:
    """Training-free base: across the narrowest graspable part near the centre
    (``base: local_width``, within ``reach_px_``, default the config's reach) or along the minor
    axis through the centroid (``minor_axis``); with ``appendages`` (``(H, W)`` bool,
    :func:`toolkit.planners.common.appendages_mask`) turned so that its jaws clear them
    (:func:`toolkit.planners.common.clear_of_appendages`, what it did in
    ``info["appendages"]``). Lengths the config leaves in metres are taken at Cornell's assumed
    camera and ``camera_distance_m`` (a planner converts them for its scene first:
    :func:`in_pixels`)."""
    shape = common.mask_shape(mask, config.min_mask_area_px) if mask is not None else None
    if shape is None:
        return None
    config = _assumed_scale(config, mask.shape)
    if reach_px_ is None:
        reach_px_ = config.max_opening_px
    if config.base == "local_width":
        g, _, _ = common.local_width_grasp(shape, reach_px_, config.jaw_px,
                                           config.margin_px, config.min_width_px,
                                           config.width_weight, config.parallel_tol,
                                           min_width_frac=config.min_width_frac)
    else:
        g, _ = common.minor_axis_grasp(shape, config.jaw_px, config.margin_px,
                                       run=config.extent == "run")
    if appendages is not None:
        least = max(config.min_width_px, config.min_width_frac * common.thickness_px(shape))
        g, what = common.clear_of_appendages(shape, g, appendages, config.jaw_px, config.margin_px,
                                             reach_px_, config.parallel_tol, min_length_px=least)
        if info is not None:
            info["appendages"] = what
    return g


def alignment_score(cost_rad: float) -> float:
    """A calibrated rectangle's score when candidates are ranked by alignment
    (``geometric_candidate``): ``1 / (1 + cost)``, cost the pivot search's summed angle between
    the fingers and the outline's inward normals (eqs. 2-3), in radians; 1 for a perfectly square
    grasp."""
    return 1.0 / (1.0 + max(float(cost_rad), 0.0))


def rank_by_alignment(grasps: list[Grasp2D], extras: list[dict],
                      model_margin_rad: float = 0.0) -> tuple[list[Grasp2D], list[dict]]:
    """Scores for ``geometric_candidate``: every calibrated rectangle scored by its alignment
    cost (:func:`alignment_score`), a model rectangle's (not ``extras[i]["fallback"] ==
    "geometric"``) plus ``model_margin_rad``, so it out-ranks the geometric base only when its
    fingers meet the outline squarer by more than that. The model's confidence is kept as
    ``base_score``. Returns new lists, in the given order."""
    out_g, out_e = [], []
    for g, e in zip(grasps, extras):
        cost = float(e["alignment_cost_rad"]) + (0.0 if e.get("fallback") == "geometric" else model_margin_rad)
        out_g.append(replace(g, score=alignment_score(cost)))
        out_e.append(dict(e, base_score=g.score))
    return out_g, out_e


def feasible_on_object(base: Grasp2D, calibrated: Grasp2D | None, object_mask: np.ndarray | None,
                       config: SBConvNetConfig) -> str | None:
    """Why a model's rectangle is no grasp of the segmented object, or None when it is one.

    Args:
        base: the model's base rectangle.
        calibrated: :func:`plan_sbconvnet`'s rectangle from it (its width = contact span +
            ``config.margin_px``); None: the reach is not checked (before calibration).
        object_mask: ``(H, W)`` bool, the scene's segmented object (None or empty: not checked).
        config: in pixels (:func:`in_pixels`): ``jaw_px``, ``margin_px``, ``max_opening_px``.

    Returns:
        ``"off the object (N px)"`` when the base's centre lies more than half a jaw from the
        object, ``"wider than the reach (span S + margin M > R px)"`` when the opening the grasp
        needs (the contacts' span plus the margin: the calibrated width) is more than the hand
        opens, else None.
    """
    if object_mask is not None and object_mask.any():
        limit = 0.5 * config.jaw_px + 0.71  # half a jaw, plus a pixel centre's half-diagonal
        # the object's pixels within the limit lie in this window about the centre
        r = int(math.ceil(limit)) + 1
        x0, y0 = max(0, int(base.x) - r), max(0, int(base.y) - r)
        ys, xs = np.nonzero(object_mask[y0:int(base.y) + r + 1, x0:int(base.x) + r + 1])
        d = float(np.min(np.hypot(xs + x0 + 0.5 - base.x, ys + y0 + 0.5 - base.y))) if len(xs) else math.inf
        if d > limit:
            return "off the object" + (f" ({d:.0f} px)" if math.isfinite(d) else "")
    # the opening the hand needs: the contacts' span plus the margin (the calibrated width), the
    # same test as the training-free base's (common.local_width_grasp)
    if calibrated is not None and calibrated.width > config.max_opening_px:
        return (f"wider than the reach (span {calibrated.width - config.margin_px:.0f} + margin "
                f"{config.margin_px:.0f} > {config.max_opening_px:.0f} px)")
    return None


def _seed_box(base: Grasp2D, expand: float, image_wh, extra_xyxy=None) -> tuple[int, ...]:
    side = expand * max(base.width, base.height)
    x0, y0, x1, y1 = base.x - side / 2, base.y - side / 2, base.x + side / 2, base.y + side / 2
    if extra_xyxy is not None:
        x0, y0 = min(x0, extra_xyxy[0]), min(y0, extra_xyxy[1])
        x1, y1 = max(x1, extra_xyxy[2]), max(y1, extra_xyxy[3])
    w, h = image_wh
    x0, y0 = max(0, int(math.floor(x0))), max(0, int(math.floor(y0)))
    x1, y1 = min(w - 1, int(math.ceil(x1))), min(h - 1, int(math.ceil(y1)))
    return x0, y0, x1, y1


def grabcut_mask(rgb: np.ndarray, box_xyxy, iters: int = 3, margin_px: int = 20) -> np.ndarray | None:
    """GrabCut object mask ``(H, W)`` bool from a seed box, run on a crop around it.

    Args:
        rgb: ``(H, W, 3)`` uint8 RGB.
        box_xyxy: integer ``x0, y0, x1, y1`` (inclusive) of the probable-foreground box.
        iters: GrabCut iterations.
        margin_px: background margin kept around the box in the crop.

    Returns:
        The largest foreground component, or None when GrabCut finds nothing.
    """
    import cv2

    h, w = rgb.shape[:2]
    x0, y0, x1, y1 = (int(v) for v in box_xyxy)
    if x1 - x0 < 2 or y1 - y0 < 2:
        return None
    cx0, cy0 = max(0, x0 - margin_px), max(0, y0 - margin_px)
    cx1, cy1 = min(w, x1 + 1 + margin_px), min(h, y1 + 1 + margin_px)
    crop = np.ascontiguousarray(rgb[cy0:cy1, cx0:cx1, ::-1])
    gc = np.zeros(crop.shape[:2], np.uint8)
    rect = (x0 - cx0, y0 - cy0, x1 - x0 + 1, y1 - y0 + 1)
    bgd, fgd = np.zeros((1, 65), np.float64), np.zeros((1, 65), np.float64)
    cv2.setRNGSeed(0)  # GrabCut's k-means draws from OpenCV's global generator
    try:
        cv2.grabCut(crop, gc, rect, bgd, fgd, int(iters), cv2.GC_INIT_WITH_RECT)
    except cv2.error:
        return None
    fg = (gc == cv2.GC_FGD) | (gc == cv2.GC_PR_FGD)
    if not fg.any():
        return None
    out = np.zeros((h, w), bool)
    out[cy0:cy1, cx0:cx1] = common.largest_component(fg)
    return out


def _detector_box(path: str, rgb: np.ndarray, conf: float | None):
    predictor = common.load_predictor(path)
    dets = list(predictor.predict(rgb, conf=common.model_conf(predictor, conf)))
    if not dets:
        return None
    d = max(dets, key=lambda b: b.score)
    c = d.corners()
    return (float(c[:, 0].min()), float(c[:, 1].min()), float(c[:, 0].max()), float(c[:, 1].max()))



def model_base_grasps(predictor, scene, rgb: np.ndarray, conf: float | None,
                      scene_mask: np.ndarray | None = None) -> list[Grasp2D]:
    """Base rectangles from a grasp model: an OBB grasp model sees the RGB image; the grasp
    network also gets the scene's depth when it was trained on depth, and a crop-protocol network
    gets its window centred on the segmented object (never on the ground truth). ``conf <= 0``
    keeps every output (the top-1 is scored, so low-quality peaks still count). ``scene_mask``
    is the scene's segmentation when the caller already has it (else it is computed here, only
    for a crop-protocol network)."""
    depth = scene.depth_or_derived() if getattr(predictor, "input_kind", "rgb") != "rgb" else None
    centre = None
    if getattr(predictor, "protocol", "full") == "crop":
        mask = scene_mask if scene_mask is not None else common.planner_object_mask(scene)[0]
        if mask is not None and mask.any():
            ys, xs = np.nonzero(mask)
            centre = (float(xs.mean()), float(ys.mean()))
    conf = common.model_conf(predictor, conf)
    return list(predictor.predict_grasps(rgb, conf=conf if conf > 0 else None, depth=depth, center_xy=centre))


class SBConvNetPlanner:
    """Registry entry ``sbconvnet``: base rectangle + GrabCut + :func:`plan_sbconvnet`."""

    name: ClassVar[str] = "sbconvnet"
    Config = SBConvNetConfig

    def plan_scene(self, scene, config: SBConvNetConfig | None = None) -> PlanResult:
        """Plan one Cornell-layout scene; timing per stage (segmentation, detection, planning)."""
        cfg = config or SBConvNetConfig()
        timing: dict[str, float] = {"segmentation": 0.0}
        info: dict[str, Any] = {"source": cfg.source}
        rgb = common.scene_rgb(scene)
        image_wh = (rgb.shape[1], rgb.shape[0])
        depth_fn = getattr(scene, "depth_or_derived", None) or scene.depth
        depth = depth_fn()
        scene_mask = object_mask = None
        t0 = time.perf_counter()
        model_path = common.parse_model_source(cfg.source, ("model",))
        seg_mode = cfg.segmentation
        if seg_mode == "auto":
            seg_mode = "grabcut" if (model_path is not None or cfg.detector) else "scene"
        info["segmentation"] = seg_mode
        height_m = None
        appendages = None
        from toolkit.data import scene_camera

        focal = scene_camera(scene, image_wh)[0].fx
        px_per_m = focal / cfg.camera_distance_m
        with_base = model_path is not None and (cfg.model_check or cfg.geometric_candidate)
        segmented = model_path is None or seg_mode == "scene" or with_base
        if segmented:
            scene_mask, seg_source, seg_info = common.planner_object_mask(scene)
            object_mask = scene_mask  # the whole segmented object, before the planning cuts
            info["scene_segmentation"] = seg_source
            if seg_info.get("error"):
                info["segmentation_error"] = seg_info["error"]
            if scene_mask is not None and scene_mask.any():
                # the face planned on, and what lies beyond the body under it (a mug's handle)
                scene_mask, height_m, mask_info, appendages = common.planning_parts(
                    depth, scene_mask, cfg, px_per_m, appendages=cfg.appendages)
                info.update(mask_info)
        t1 = time.perf_counter()
        timing["segmentation"] += (t1 - t0) * 1e3
        # the hand in pixels at the object's distance (the scene camera; the height from the depth)
        cfg = in_pixels(cfg, focal, common.object_distance_m(cfg.camera_distance_m, height_m))
        info.update(reach_px=cfg.max_opening_px, jaw_px=cfg.jaw_px, margin_px=cfg.margin_px, focal_px=focal)
        # detection: base rectangles (and the detector box)
        if model_path is not None:
            bases = model_base_grasps(common.load_predictor(model_path), scene, rgb, cfg.conf, object_mask)
            bases = sorted(bases, key=lambda g: -g.score)[: cfg.base_top_k]
            info["model_bases"] = len(bases)
        else:
            g = geometric_base(scene_mask, cfg, appendages=appendages, info=info)
            bases = [] if g is None else [g]
        det_box = None
        if cfg.detector:
            det_path = common.parse_model_source(cfg.detector, ("detector",)) or cfg.detector
            det_box = _detector_box(det_path, rgb, cfg.conf)
            info["detector_box"] = None if det_box is None else list(det_box)
        t2 = time.perf_counter()
        timing["detection"] = (t2 - t1) * 1e3
        no_base = "no base grasp rectangle (empty segmentation or no model output)"
        if not bases and not with_base:
            timing["planning"] = 0.0
            return PlanResult([], [], reason=no_base, timing_ms=timing, info=info)
        # segmentation for the post-processing
        grasps, extras, calibrations = [], [], []
        reasons = [] if bases else [no_base]
        plan_ms = 0.0
        shape0 = common.mask_shape(scene_mask, cfg.min_mask_area_px) if scene_mask is not None else None
        check = model_path is not None and cfg.model_check

        def reject(why: str) -> None:
            reasons.append(f"model rectangle {why}")
            info["model_bases_rejected"] = info.get("model_bases_rejected", 0) + 1

        for base in bases:
            ts = time.perf_counter()
            why = feasible_on_object(base, None, object_mask, cfg) if check else None
            if why:  # off the object: no GrabCut for it
                reject(why)
                timing["segmentation"] += (time.perf_counter() - ts) * 1e3
                continue
            if seg_mode == "scene":
                mask = scene_mask
            else:
                if det_box is not None:
                    box = _seed_box(base, 0.0, image_wh, det_box)
                else:
                    extra = shape0.bbox_xyxy if shape0 is not None else None
                    box = _seed_box(base, cfg.grabcut_expand, image_wh, extra)
                mask = grabcut_mask(rgb, box, cfg.grabcut_iters, cfg.grabcut_margin_px)
                if mask is None or mask.sum() < cfg.min_mask_area_px:
                    # GrabCut found nothing in its box (a detector box off the object): the
                    # scene segmentation instead
                    if scene_mask is None and not segmented:
                        segmented = True
                        scene_mask = common.planner_object_mask(scene)[0]
                        if scene_mask is not None:
                            scene_mask = common.planning_mask(depth, scene_mask, cfg, px_per_m)[0]
                    mask = scene_mask
                    info["grabcut_fallbacks"] = info.get("grabcut_fallbacks", 0) + 1
                else:
                    mask = common.planning_mask(depth, mask, cfg, px_per_m)[0]
            tp = time.perf_counter()
            timing["segmentation"] += (tp - ts) * 1e3
            r = plan_sbconvnet(rgb, mask, base, depth, cfg)
            if r.grasps and check:
                why = feasible_on_object(base, r.grasps[0], None, cfg)
                if why:
                    reject(why)
                    r = PlanResult([], [])
            plan_ms += (time.perf_counter() - tp) * 1e3
            if r.grasps:
                grasps += r.grasps
                extras += r.extras
                calibrations += [r.info] * len(r.grasps)
            elif r.reason:
                reasons.append(r.reason)
        by_alignment = model_path is not None and cfg.geometric_candidate and scene_mask is not None
        if by_alignment or (not grasps and check and scene_mask is not None):
            # the training-free base on the scene segmentation: beside the model's rectangles, or
            # in place of them when none was feasible
            tp = time.perf_counter()
            g = geometric_base(scene_mask, cfg, appendages=appendages, info=info)
            r = plan_sbconvnet(rgb, scene_mask, g, depth, cfg) if g is not None else PlanResult([], [])
            plan_ms += (time.perf_counter() - tp) * 1e3
            if r.grasps:
                if not grasps:
                    info["fallback"] = "geometric"
                grasps += r.grasps
                extras += [dict(e, fallback="geometric") for e in r.extras]
                calibrations += [r.info] * len(r.grasps)
        timing["planning"] = plan_ms
        if not grasps:
            return PlanResult([], [], reason="; ".join(sorted(set(reasons))) or "no grasp",
                              timing_ms=timing, info=info)
        if by_alignment:
            grasps, extras = rank_by_alignment(grasps, extras, cfg.model_margin_rad)
        # equal scores: the geometric base first (a model rectangle must be squarer by more)
        order = sorted(range(len(grasps)), key=lambda i: (-grasps[i].score, extras[i].get("fallback") != "geometric"))
        info["calibration"] = calibrations[order[0]]  # the top-1's
        return PlanResult([grasps[i] for i in order], [extras[i] for i in order], None, timing, info)

