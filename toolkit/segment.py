"""Object masks for table-top scenes: background difference, depth (table surface), RGB alone.

One object mask per scene, from the best source the scene has, in this order:

1. ``background``: the mapped empty-scene image exists. Pixels whose colour differs from it
   (Lab distance, lightness down-weighted so soft shadows stay background) seed GrabCut, which
   recovers object parts whose colour is close to the table's (pale stripes, a lit rim).
2. ``depth`` / ``cloud``: a depth image (``d.tiff``, a *range* image in metres) or a point cloud
   turned into one. The table is the dominant smooth surface: a quadratic surface ``r(u, v)``
   is fitted to the range image by iteratively trimmed least squares, starting from the image
   centre (a plane seen through a pinhole camera is a smooth function of the pixel, and a
   quadratic follows it, slight tilt and lens included, to about 2 mm on Cornell, with no
   intrinsics needed); the quadratic's low-frequency misfit (a few mm) is removed by the
   table's own residual smoothed over the table pixels (:func:`height_above_table`). Pixels at
   least ``min_height_m`` (or 3 sigma of the table's noise) above it are object; pixels only
   ``low_height_m`` above it are object where the colour also differs weakly from the table
   (pale, thin and clear objects need both cues). The depth object and the colour object are
   cross-checked (:func:`cross_check`): apart, the one the component choice prefers wins (a
   speck of depth noise beside a flat dark sheet hands over to colour); touching, a small depth
   part joins the colour object. Thin parts (glasses' arms, a pen lying flat) are below depth resolution
   and pale parts are hard in colour, so with ``fuse_rgb`` the depth mask is joined by the
   colour candidates (step 3) that touch it, and ``grabcut_fused`` snaps the union to the
   image's colour edges (the inpainted depth outline is blocky); depth seeds are *probable*
   foreground there unless clearly raised (``sure_height_m``). The source stays ``depth``. With
   a background image, the depth object that touches the background difference joins it.
3. ``rgb``: Cornell's light table top. The table's colour is modelled the same way (a quadratic
   surface per Lab channel fitted robustly to the bright pixels near the table's median colour,
   so a colour cast does not empty the seed), pixels far from it (the distance measured as on a
   table at least as light as the Cornell sample's, so a dim room does not shrink it) are
   candidates, and GrabCut, seeded from the chosen candidate component, refines the outline
   inside a small window around it.

Every source gives a candidate mask; :func:`largest_object_component` then keeps the object:
components larger than ``max_area_frac`` of the image, or touching the image border along a
large share of their outline (the table edge, the dark surround, the wall), are dropped; an
object reaching the border is kept with its score lowered (``border_penalty``); the best is
picked by area weighted by nearness to the image centre, pieces within ``merge_dist_px`` of it are kept with it (glasses,
a shoe's laces), and holes are filled (all of them by default, see ``max_hole_px``). A source
whose result fails the sanity checks (no component, too small) hands over to the next one;
``Segmentation.info["tried"]`` records what was tried and why a source was rejected,
``info["cue"]`` the cue the mask came from and ``info["confidence"]`` the agreement of two
independent cues (``grasptk info --segment`` lists them per scene).

All functions are pure, deterministic and picklable (numpy + OpenCV only); a 640x480 Cornell
scene takes about 60 ms of CPU.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from toolkit.config import num

__all__ = [
    "SegmentConfig",
    "Segmentation",
    "segment_image_mask",
    "segmentation_summary",
    "cross_check",
    "object_score",
    "height_above_table",
    "rgb_distance",
    "segment_background",
    "segment_depth",
    "segment_rgb",
    "largest_object_component",
    "depth_pieces_object",
    "depth_object_in_pieces",
    "fill_holes",
    "table_holes",
    "fit_smooth_surface",
]

SOURCES = ("background", "depth", "cloud", "rgb")
# a component touching the image border is an object (kept, its score lowered by
# ``border_penalty``) only while its contact with the border is at most this share of its
# bounding box's outline (a box reaching in from one side: up to about a quarter); the
# dark surround, the floor beyond the table's edge or a wall run along the border (about half).
BORDER_CONTACT_FRAC = 0.3
# the colour distances on a dim table are scaled up by at most this (``min_table_lightness``):
# a table below L* 20 is a black image, whose noise no scaling turns into contrast
MAX_DIM_SCALE = 4.0


@dataclass(frozen=True)
class SegmentConfig:
    """Segmentation thresholds (``configs/convert/edges.yaml`` section ``segment``).

    Attributes:
        sources: order in which sources are tried (those a scene lacks are skipped).
        min_height_m: a pixel is above the table on depth alone when this much nearer than the
            fitted surface (or ``noise_k`` times the fit's robust sigma, if larger).
        low_height_m: weak depth evidence: pixels at least this high (or ``noise_k`` sigma) are
            object where the colour also differs weakly from the table (``rgb_weak_thresh``): a
            pale, thin or clear object is kept from both cues together, neither being enough
            alone.
        noise_k: height thresholds are at least this many robust sigmas (1.4826 MAD) of the
            table fit, so a noisy sensor raises them instead of segmenting its noise.
        max_height_m: pixels nearer than this above the surface are ignored (sensor junk).
        fit_stride_px: the surface fit samples every n-th pixel.
        fit_iters: trimmed least-squares rounds.
        fit_inlier_m: inlier band around the fitted table surface (floor of the adaptive band).
        background_thresh: Lab distance to the background image that marks an object pixel.
        rgb_thresh: Lab distance to the fitted table colour that marks an object pixel.
        rgb_weak_thresh: weak colour evidence (see ``low_height_m``).
        cross_check_ratio: the depth object and the colour object are compared
            (:func:`cross_check`); a depth object this many times smaller than a colour object it
            touches is fused with it (a raised part of a mostly flat object).
        lightness_weight: weight of the L channel in Lab distances (< 1 keeps shadows background).
        min_table_lightness: colour distances are measured as on a table of at least this CIE
            lightness (L*): on a dimmer table (a dim room, a short exposure) every Lab distance
            shrinks about as the table's lightness does (0.65 for 0.62 on the Cornell sample
            darkened to 0.6 of its values), so they are scaled by this over the table's
            lightness (``info["table_lightness"]`` of :func:`rgb_distance`). 80 is just below the
            sample's dimmest table (L* 82.5-88.4; no sample or synthetic scene is scaled), not
            fitted. 0 measures every table as it is; the scale is at most 4 (``MAX_DIM_SCALE``).
        grabcut: refine RGB and background-difference masks with GrabCut.
        grabcut_iters: GrabCut iterations.
        grabcut_margin_px: window margin around the seed component for GrabCut.
        min_area_px: components smaller than this are ignored; a mask smaller fails the source.
        max_area_frac: components larger than this share of the image are not the object.
        border_margin_px: width of the image border band.
        border_penalty: the choice score of a component touching the border band is multiplied
            by this (an object reaching the border is kept when nothing better is there; the
            table edge and the surround lose to a central object). 0 drops them.
        centre_sigma_frac: width of the nearness-to-centre weight, as a share of min(H, W).
        merge_dist_px: components this close to the chosen one are kept with it.
        open_px: morphological opening radius applied to candidate masks (removes speckle).
        close_px: closing radius applied to the final mask (bridges small gaps).
        max_hole_px: -1 (default) fills every hole; N >= 0 fills only holes up to N px and
            keeps larger ones (a roll of tape's opening). Filling all is the better default on
            Cornell: glasses' clear lenses and pale parts inside dark outlines are object, and
            grasp centres fall there (on the Cornell sample N = 400 put 1.4 % fewer grasp
            centres inside the mask).
        grabcut_fused: snap a fused depth + colour mask to the image's colour edges with
            GrabCut (depth outlines are blocky after inpainting; colour candidates stay in).
        fuse_rgb: with a depth/cloud mask, also add the RGB candidates that touch it (thin
            parts such as glasses' arms or a pen lying flat are below depth resolution, and
            pale objects are hard in colour; the union of both is kept, source stays ``depth``).
        fragment_close_px / fragment_min_pieces: a depth object in pieces (at least this many,
            the largest under half of their raised pixels) is closed over its gaps with this
            radius (:func:`depth_pieces_object`): a clear glass whose depth the sensor sees
            through. 20 px, 2.4 cm at Cornell's 0.7 m: on synthetic seed 0's see-through
            glasses features / sbconvnet 88 / 100 % (0: 0 / 25, 12: 12 / 62, 16: 62 / 88,
            24: 88 / 75 %); no final mask of the Cornell sample changes (it fires on one
            scene's depth object, a pair of sunglasses, which the colour fusion then covers) and
            it fires on no synthetic scene of another class (seeds 0 and 1234). 0 turns it off.
        table_hole_min_px: a region inside the filled mask where both cues show the table (its
            colour within ``rgb_weak_thresh`` of the table's and, on valid depth, its height
            below the weak threshold), enclosed by the object and at least this large, is a
            hole again (a goggles' strap loop, a roll of tape's opening): :func:`table_holes`.
            0 keeps every hole filled. Only with depth: colour alone cannot tell a clear lens
            from the table seen through a loop; and not where the depth object was closed from
            pieces (:func:`depth_object_in_pieces`), inside that object (its holes filled): the
            sensor sees through it, so table depth inside it is no loop (a see-through glass's
            opening had been opened as a strap loop's in 4 of its 24 synthetic scenes at seeds
            0, 1234 and 4242, the rim reading the table in blocks; no strap loop's depth comes
            in pieces; ``info["table_holes_kept_filled_px"]``).
        table_hole_rim_max_m / table_hole_rim_px: ... and only where the object around it is
            low (the median height of a ``table_hole_rim_px`` rim at most this): a strap or a
            frame lying flat is grasped on one piece, while a glass's or a cup's opening, within
            a tall rigid rim, stays filled (the hand closes across the rim). The rim is 8 px
            wide, not 4: seen from above, a glass's inner wall rises from the table-coloured
            floor, and its first 4 px are low (median 19-50 mm over the synthetic clear glasses
            of seeds 0 and 1234, one opened as a false hole), the first 8 px no longer (51-83 mm;
            strap loops 3-4 mm at either width; no decision on the Cornell sample changes).
        sure_height_m: in that GrabCut, depth seeds are *probable* foreground, so table-coloured
            depth noise near the height threshold can still be removed by the colour model; only
            pixels at least this high above the table (clearly raised, far above the noise) are
            *sure* foreground. 0 makes every depth seed sure (the old behaviour).

    Tuning: ``low_height_m`` (2.5 mm) is about 3 sigma of the table's height noise after the
    local correction, measured on all 30 Cornell-sample scenes (0.73-0.80 mm), with ``noise_k``
    the usual 3; ``rgb_weak_thresh`` is half of ``rgb_thresh``. These and ``cross_check_ratio``,
    ``border_penalty``, ``sure_height_m`` were not fitted: they were checked on the Cornell sample
    (grasp centres inside the mask unchanged, 139 / 144 by nearest pixel before and after) and on
    the synthetic hard classes of seed 0 (``scripts/cv_planners.py``, which tunes the planners'
    rules by object-wise CV); ``sure_height_m`` was lowered from 12 to 10 mm on the synthetic
    toothbrushes (8-11 mm tall, table-coloured: 34 / 45 grasp centres inside the mask at 12 mm,
    43 / 45 at 8-10 mm; the Cornell sample is unchanged at all three).

    Object-wise CV (issue 14, ``scripts/cv_planners.py --planner segment``: per fold of the
    Cornell sample, the value with the best mean of the training folds' and synthetic seed 0's
    accuracy, default and hard classes, the score being the mean top-1 correctness of both 2D
    planners; one value varied at a time, two rounds): ``min_height_m`` 5 mm (chosen on 4 of 5
    folds over 6 / 8 mm), ``table_hole_min_px`` 600 (4 of 5 over 0 / 150 / 1500: the sample's
    largest table-coloured lens region is about 590 px, the synthetic strap loops 1570 px and
    more), and kept: ``table_hole_rim_max_m`` 2 cm (over 1 / 4 cm), ``low_height_m`` 2.5 mm
    (over 2 / 4 mm), ``sure_height_m`` 10 mm (over 8 / 14 mm), ``rgb_thresh`` 22 (over 18 / 26).
    A third round (2026-12-16, the synthetic truth's jaws at least 18 mm and the goggles' truth
    across the lenses) put the values that had been set on the Cornell sample alone through the
    same CV, and each default was kept on 5 of 5 folds: ``max_hole_px`` -1 (over 400: sample
    91.7 vs 90.0 %, synthetic seed 0 93.2 vs 86.2 %), ``background_thresh`` 18 (over 14 / 24:
    seed 0 93.2 vs 91.7 / 92.2 %, the sample equal); ``border_penalty`` 0.05 (over 0.2),
    ``centre_sigma_frac`` 0.35 (over 0.25 / 0.5), ``merge_dist_px`` 6 (over 3 / 12) and
    ``table_hole_rim_px`` 8 (over 4 / 12) scored alike on both sets (the CV cannot tell them
    apart; the rim width is set from the rim heights it separates, see its attribute). The
    earlier choices held in that round too.
    """

    sources: tuple[str, ...] = ("background", "depth", "cloud", "rgb")
    min_height_m: float = num(0.005, 0.0, 5.0)
    low_height_m: float = num(0.0025, 0.0, 5.0)
    noise_k: float = num(3.0, 0.0, 100.0)
    max_height_m: float = num(0.5, 0.0, 20.0)
    fit_stride_px: int = num(8, 1, 1000)
    fit_iters: int = num(8, 1, 100)
    fit_inlier_m: float = num(0.005, 0.0001, 1.0)
    background_thresh: float = num(18.0, 0.0, 442.0)
    rgb_thresh: float = num(22.0, 0.0, 442.0)
    rgb_weak_thresh: float = num(11.0, 0.0, 442.0)
    cross_check_ratio: float = num(4.0, 1.0, 1e6)
    lightness_weight: float = num(0.5, 0.0, 10.0)
    min_table_lightness: float = num(80.0, 0.0, 100.0)
    grabcut: bool = True
    grabcut_iters: int = num(3, 0, 50)
    grabcut_margin_px: int = num(20, 0, 10000)
    min_area_px: int = num(60, 1, None)
    max_area_frac: float = num(0.25, 0.0, 1.0)
    border_margin_px: int = num(2, 0, 1000)
    border_penalty: float = num(0.05, 0.0, 1.0)
    centre_sigma_frac: float = num(0.35, 0.01, 10.0)
    merge_dist_px: int = num(6, 0, 1000)
    open_px: int = num(1, 0, 100)
    close_px: int = num(2, 0, 100)
    fuse_rgb: bool = True
    grabcut_fused: bool = True
    sure_height_m: float = num(0.010, 0.0, 5.0)
    max_hole_px: int = num(-1, -1, None)
    table_hole_min_px: int = num(600, 0, None)
    table_hole_rim_max_m: float = num(0.02, 0.0, None)
    table_hole_rim_px: int = num(8, 1, 1000)
    fragment_close_px: int = num(20, 0, 1000)
    fragment_min_pieces: int = num(4, 2, 100000)

    def __post_init__(self) -> None:
        bad = [s for s in self.sources if s not in SOURCES]
        if bad:
            raise ValueError(f"unknown segmentation source(s) {bad}; valid: {list(SOURCES)}")
        object.__setattr__(self, "sources", tuple(self.sources))


@dataclass(frozen=True)
class Segmentation:
    """An object mask and where it came from.

    Attributes:
        mask: ``(H, W)`` bool, True on the object.
        source: ``"background"``, ``"depth"``, ``"cloud"`` or ``"rgb"`` (``"none"`` if all failed).
        info: diagnostics (``tried``: per source the outcome; ``area_px``; fit residuals).
    """

    mask: np.ndarray
    source: str
    info: dict = field(default_factory=dict)


# --------------------------------------------------------------------------------------------
# helpers


def _disk(radius_px: int) -> np.ndarray:
    r = max(int(radius_px), 0)
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))


def fill_holes(mask: np.ndarray, max_hole_px: int | None = None) -> np.ndarray:
    """Fill the holes of every component: ``(H, W)`` bool -> ``(H, W)`` bool.

    Args:
        mask: ``(H, W)`` bool.
        max_hole_px: only holes up to this area are filled (None: all). Larger ones are real
            openings (a roll of tape, a mug's handle) and stay background.
    """
    m = np.ascontiguousarray(mask, dtype=np.uint8)
    if max_hole_px is None:
        contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        out = np.zeros_like(m)
        if contours:
            cv2.drawContours(out, contours, -1, 1, thickness=cv2.FILLED)
        return out.astype(bool)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(1 - m, connectivity=4)
    h, w = m.shape
    x0, y0 = stats[:, cv2.CC_STAT_LEFT], stats[:, cv2.CC_STAT_TOP]
    x1, y1 = x0 + stats[:, cv2.CC_STAT_WIDTH], y0 + stats[:, cv2.CC_STAT_HEIGHT]
    border = (x0 == 0) | (y0 == 0) | (x1 == w) | (y1 == h)
    small = (~border) & (stats[:, cv2.CC_STAT_AREA] <= max_hole_px)
    small[0] = False  # label 0 is the object itself
    return mask.astype(bool) | (small[labels] & (m == 0))


def table_holes(mask: np.ndarray, colour_dist: np.ndarray, height_m: np.ndarray, valid: np.ndarray,
                weak_m: float, config: SegmentConfig | None = None) -> np.ndarray:
    """Regions inside an object mask that show the table on every cue: ``(H, W)`` bool.

    A pixel shows the table when its colour is within ``rgb_weak_thresh`` of the table's and
    its depth is valid and less than ``weak_m`` above the table. Such pixels inside ``mask``
    (after an opening of ``open_px``) form a hole when their 4-connected component has at least
    ``table_hole_min_px`` pixels, is enclosed by the object (its one-pixel ring lies on the
    mask) and its rim is low (median height of the object within ``table_hole_rim_px`` of it
    at most ``table_hole_rim_max_m``): the table seen through a strap loop, which the hole filling
    closed.

    Args:
        mask: ``(H, W)`` bool object mask (holes filled).
        colour_dist: ``(H, W)`` Lab distance to the table colour (:func:`rgb_distance`).
        height_m: ``(H, W)`` height above the table (:func:`height_above_table`).
        valid: ``(H, W)`` bool, where the depth has data.
        weak_m: the scene's weak height threshold (``info["weak_m"]``).

    Returns:
        ``(H, W)`` bool hole pixels (all False when ``table_hole_min_px`` is 0).
    """
    cfg = config or SegmentConfig()
    m = np.asarray(mask, dtype=bool)
    out = np.zeros_like(m)
    if cfg.table_hole_min_px <= 0 or not m.any():
        return out
    table = m & valid & (height_m < weak_m) & (colour_dist < cfg.rgb_weak_thresh)
    table = _clean(table, cfg.open_px)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(table.astype(np.uint8), connectivity=4)
    if n <= 1:
        return out
    ring_out = cv2.dilate((~m).astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    touching = np.unique(labels[ring_out & table])
    big = np.flatnonzero(stats[:, cv2.CC_STAT_AREA] >= cfg.table_hole_min_px)
    keep = [k for k in big if k != 0 and k not in set(touching.tolist())]
    rims = []
    for k in keep:  # a low rim (a strap); a tall one (a glass's, a cup's) is grasped across
        x, y, w, h = (int(v) for v in stats[k, :4])
        r = cfg.table_hole_rim_px
        sl = np.s_[max(y - r - 2, 0):y + h + r + 2, max(x - r - 2, 0):x + w + r + 2]
        hole = labels[sl] == k
        rim = cv2.dilate(hole.astype(np.uint8), _disk(r)).astype(bool) & ~hole & m[sl] & valid[sl]
        vals = height_m[sl][rim]
        if vals.size and float(np.median(vals)) <= cfg.table_hole_rim_max_m:
            rims.append(k)
    return np.isin(labels, rims) if rims else out


def _quadratic_terms(un: np.ndarray, vn: np.ndarray) -> list[np.ndarray]:
    """The six terms ``1, u, v, u^2, uv, v^2`` of the quadratic surface (broadcastable)."""
    return [np.ones_like(un * vn), un, vn, un * un, un * vn, vn * vn]


def fit_smooth_surface(values: np.ndarray, valid: np.ndarray, stride_px: int = 4, iters: int = 8,
                       inlier_floor: float = 0.005, centre_frac: float = 0.3) -> tuple[np.ndarray, dict]:
    """Robust quadratic surface through the dominant smooth layer of an image.

    Iteratively trimmed least squares on a subsampled grid: the first fit uses the central
    ``centre_frac`` of the image, later fits the samples within ``max(inlier_floor, 3 * MAD)``
    of the previous surface (MAD = median absolute residual of the current inliers). Solved by
    the 6x6 normal equations; the surface is evaluated separably, so a 640x480 fit costs a
    few milliseconds.

    Args:
        values: ``(H, W)`` or ``(H, W, C)`` float image (range in m, Lab colour, ...).
        valid: ``(H, W)`` bool, pixels that may be used.
        stride_px: sampling stride.
        iters: number of trimmed rounds.
        inlier_floor: minimum half-width of the inlier band, in the values' unit.
        centre_frac: half-size of the initial central window as a share of the image size.

    Returns:
        ``surface`` (float32, the shape of ``values``) and ``info`` (``inlier_frac``, ``mad``).
    """
    vals = values if values.ndim == 3 else values[..., None]
    h, w = vals.shape[:2]
    un_full = (np.arange(w, dtype=np.float64) - w / 2.0) / w
    vn_full = (np.arange(h, dtype=np.float64) - h / 2.0) / h
    un, vn = un_full[::stride_px][None, :], vn_full[::stride_px][:, None]
    shape = (len(vn), un.shape[1])
    a = np.stack([np.broadcast_to(t, shape).reshape(-1) for t in _quadratic_terms(un, vn)], axis=1)
    y = vals[::stride_px, ::stride_px].reshape(-1, vals.shape[2]).astype(np.float64)
    ok = valid[::stride_px, ::stride_px].reshape(-1)
    centre = ((np.abs(un) < centre_frac) & (np.abs(vn) < centre_frac)).reshape(-1)
    y = y[: len(centre)]
    use = ok & centre
    coef = np.zeros((6, vals.shape[2]))
    mad = 0.0
    for _ in range(max(int(iters), 1)):
        if use.sum() < 12:
            break
        au = a[use]
        try:
            coef = np.linalg.solve(au.T @ au, au.T @ y[use])
        except np.linalg.LinAlgError:
            break
        res = np.linalg.norm(y - a @ coef, axis=1)
        mad = float(np.median(res[use]))
        use = ok & (res < max(inlier_floor, 3.0 * mad))
    # evaluate on a 4x coarser grid (sample j at pixel 4j + 1.5, where cv2.resize's bilinear
    # upsampling puts it) and upsample: a quadratic is reproduced to float precision inside,
    # and this is several times cheaper than a full-resolution evaluation
    f = 4
    uc = ((np.arange(-(-w // f)) * f + (f - 1) / 2.0 - w / 2.0) / w)[None, :, None]
    vc = ((np.arange(-(-h // f)) * f + (f - 1) / 2.0 - h / 2.0) / h)[:, None, None]
    coarse = (coef[0] + coef[1] * uc + coef[3] * uc * uc) + (coef[2] + coef[5] * vc) * vc + (coef[4] * uc) * vc
    surface = cv2.resize(coarse.astype(np.float32), (w, h), interpolation=cv2.INTER_LINEAR)
    surface = surface.reshape(h, w, -1)
    surface = surface if values.ndim == 3 else surface[..., 0]
    return surface, {"inlier_frac": float(use.mean()), "mad": mad}


def _lab(rgb: np.ndarray) -> np.ndarray:
    """``(H, W, 3)`` uint8 RGB -> float32 Lab with L in [0, 100]."""
    return cv2.cvtColor(rgb.astype(np.float32) / 255.0, cv2.COLOR_RGB2Lab)


def _lab_distance(a: np.ndarray, b: np.ndarray, lightness_weight: float) -> np.ndarray:
    d = a - b
    return np.sqrt((lightness_weight * d[..., 0]) ** 2 + d[..., 1] ** 2 + d[..., 2] ** 2)


def _clean(mask: np.ndarray, open_px: int) -> np.ndarray:
    m = mask.astype(np.uint8)
    if open_px > 0:
        m = cv2.morphologyEx(m, cv2.MORPH_OPEN, _disk(open_px))
    return m.astype(bool)


# --------------------------------------------------------------------------------------------
# component choice


def _component_boxes(stats: np.ndarray) -> tuple[np.ndarray, ...]:
    """``x0, y0, x1, y1`` (inclusive) of each component of ``cv2.connectedComponentsWithStats``'
    ``stats``, the background row left out: four ``(N,)`` arrays."""
    x0, y0 = stats[1:, cv2.CC_STAT_LEFT], stats[1:, cv2.CC_STAT_TOP]
    return x0, y0, x0 + stats[1:, cv2.CC_STAT_WIDTH] - 1, y0 + stats[1:, cv2.CC_STAT_HEIGHT] - 1


def _touches_border(stats: np.ndarray, shape: tuple[int, int], margin_px: int) -> np.ndarray:
    """``(N,)`` bool: the component's box reaches the image border band ``margin_px`` wide."""
    h, w = shape
    x0, y0, x1, y1 = _component_boxes(stats)
    return (x0 < margin_px) | (y0 < margin_px) | (x1 >= w - margin_px) | (y1 >= h - margin_px)


def depth_pieces_object(cand: np.ndarray, config: SegmentConfig | None = None) -> np.ndarray:
    """The depth object from the raised pixels ``cand`` (``(H, W)`` bool): see
    :func:`depth_object_in_pieces`, which also says whether the pieces were closed.

    Returns:
        ``(H, W)`` bool; all False when no component qualifies.
    """
    return depth_object_in_pieces(cand, config)[0]


def depth_object_in_pieces(cand: np.ndarray, config: SegmentConfig | None = None) -> tuple[np.ndarray, bool]:
    """The depth object from the raised pixels ``cand`` (``(H, W)`` bool): their
    :func:`largest_object_component`, unless the object comes in pieces, then the pieces
    closed over the gaps between them (``fragment_close_px``). In pieces: the closing joins at
    least ``fragment_min_pieces`` of them into one object, at least a fifth of their raised
    pixels lie outside the object the component choice keeps, and that object is under half of
    their raised pixels or under half of the closed object (a broken rim it cannot fill): as
    when the sensor sees through a clear glass and only blocks of its rim read raised. A solid
    or concave object with specks of noise near it is left as it was; components touching the
    image border or too large (the surround, the wall) are no pieces.

    Returns:
        ``(object (H, W) bool, closed)``: the object (all False when no component qualifies)
        and whether it was closed from pieces (the sensor sees through it).
    """
    cfg = config or SegmentConfig()
    obj = largest_object_component(cand, cfg)
    r = cfg.fragment_close_px
    if r <= 0 or not obj.any():
        return obj, False
    m = np.ascontiguousarray(cand, dtype=np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
    if n - 1 < cfg.fragment_min_pieces:  # too few pieces anywhere: nothing to join
        return obj, False
    # the pieces within reach of the object (chains of bounding boxes 2 r apart), closed in a
    # window around them only (a large closing over the whole image costs tens of ms)
    x0, y0, w, h = cv2.boundingRect(obj.astype(np.uint8))
    box = np.array([x0, y0, x0 + w, y0 + h])
    px0, py0, px1, py1 = _component_boxes(stats)
    px1, py1 = px1 + 1, py1 + 1  # exclusive ends, as the box above
    H_, W_ = m.shape
    # the surround, the wall or the table's edge (touching the border, or too large) is no piece
    piece = ~(_touches_border(stats, m.shape, max(cfg.border_margin_px, 1))
              | (stats[1:, cv2.CC_STAT_AREA] > cfg.max_area_frac * H_ * W_))
    piece |= (px1 >= box[0]) & (px0 <= box[2]) & (py1 >= box[1]) & (py0 <= box[3])  # the object's own
    for _ in range(8):
        near = piece & ((px1 >= box[0] - 2 * r) & (px0 <= box[2] + 2 * r) & (py1 >= box[1] - 2 * r)
                        & (py0 <= box[3] + 2 * r))
        grown = np.array([min(box[0], px0[near].min()), min(box[1], py0[near].min()),
                          max(box[2], px1[near].max()), max(box[3], py1[near].max())])
        if np.array_equal(grown, box):
            break
        box = grown
    if int(near.sum()) < cfg.fragment_min_pieces:  # too few pieces near it
        return obj, False
    wx0, wy0 = max(int(box[0]) - 2 * r, 0), max(int(box[1]) - 2 * r, 0)
    wx1, wy1 = min(int(box[2]) + 2 * r, W_), min(int(box[3]) + 2 * r, H_)
    win = np.isin(labels[wy0:wy1, wx0:wx1], np.flatnonzero(piece) + 1).astype(np.uint8)  # pieces only
    closed = np.zeros(m.shape, bool)
    closed[wy0:wy1, wx0:wx1] = cv2.morphologyEx(win, cv2.MORPH_CLOSE, _disk(r)).astype(bool)
    whole = largest_object_component(closed, cfg)
    raised = cand & whole
    if not whole.any():
        return obj, False
    n_pieces = cv2.connectedComponents(raised.astype(np.uint8), connectivity=8)[0] - 1
    n_obj, n_raised = int(obj.sum()), int(raised.sum())
    # a fifth of the raised pixels at least outside the kept object (a concave object with a few
    # specks of noise near it closes larger too, but its raised pixels are nearly all its own)
    scattered = int((raised & ~obj).sum()) >= 0.2 * n_raised
    if n_pieces >= cfg.fragment_min_pieces and scattered and (n_obj < 0.5 * n_raised or int(whole.sum()) > 2 * n_obj):
        return whole, True
    return obj, False


def largest_object_component(mask: np.ndarray, config: SegmentConfig | None = None) -> np.ndarray:
    """The object among the mask's components (see module docstring), holes filled.

    Args:
        mask: ``(H, W)`` bool candidate pixels.
        config: thresholds (``min_area_px``, ``max_area_frac``, ``border_margin_px``,
            ``centre_sigma_frac``, ``merge_dist_px``, ``close_px``).

    Returns:
        ``(H, W)`` bool; all False when no component qualifies.
    """
    cfg = config or SegmentConfig()
    m = np.ascontiguousarray(mask, dtype=np.uint8)
    h, w = m.shape
    n, labels, stats, cents = cv2.connectedComponentsWithStats(m, connectivity=8)
    if n <= 1:
        return np.zeros((h, w), bool)
    area = stats[1:, cv2.CC_STAT_AREA].astype(np.float64)
    b = cfg.border_margin_px
    touches = _touches_border(stats, (h, w), b)
    ok = (area >= cfg.min_area_px) & (area <= cfg.max_area_frac * h * w)
    if cfg.border_penalty <= 0:
        ok &= ~touches
    elif np.any(touches):
        # an object reaching the border meets it over a short stretch; the surround, the wall
        # and the table's edge run along it (contact over a large share of their outline)
        band = np.ones((h, w), bool)
        bb = max(b, 1)
        band[bb:h - bb, bb:w - bb] = False
        contact_px = np.bincount(labels[band], minlength=n)[1:] / float(bb)
        outline_px = 2.0 * (stats[1:, cv2.CC_STAT_WIDTH] + stats[1:, cv2.CC_STAT_HEIGHT])
        ok &= ~touches | (contact_px <= BORDER_CONTACT_FRAC * outline_px)
    if not np.any(ok):
        return np.zeros((h, w), bool)
    sigma = cfg.centre_sigma_frac * min(h, w)
    dist2 = (cents[1:, 0] - w / 2.0) ** 2 + (cents[1:, 1] - h / 2.0) ** 2
    weight = np.where(touches, cfg.border_penalty, 1.0)
    score = np.where(ok, weight * area * np.exp(-dist2 / (2.0 * sigma * sigma)), -1.0)
    best = int(np.argmax(score)) + 1
    chosen = labels == best
    if cfg.merge_dist_px > 0:
        near = cv2.dilate(chosen.astype(np.uint8), _disk(cfg.merge_dist_px)).astype(bool)
        keep = np.unique(labels[near & (labels > 0)])
        keep = [k for k in keep if ok[k - 1] or area[k - 1] >= 4]
        keep = [k for k in keep if not touches[k - 1]]
        chosen = np.isin(labels, keep) | chosen
    if cfg.close_px > 0:
        chosen = cv2.morphologyEx(chosen.astype(np.uint8), cv2.MORPH_CLOSE, _disk(cfg.close_px)).astype(bool)
    return fill_holes(chosen, cfg.max_hole_px if cfg.max_hole_px >= 0 else None)


# --------------------------------------------------------------------------------------------
# per-source candidate masks


def segment_background(rgb: np.ndarray, background_rgb: np.ndarray,
                       config: SegmentConfig | None = None) -> np.ndarray:
    """Object mask from the difference against the empty scene.

    Args:
        rgb: ``(H, W, 3)`` uint8 scene.
        background_rgb: ``(H, W, 3)`` uint8 empty scene, same camera.

    Returns:
        ``(H, W)`` bool object mask (chosen component, holes filled).
    """
    cfg = config or SegmentConfig()
    if rgb.shape != background_rgb.shape:
        raise ValueError(f"background shape {background_rgb.shape} != image shape {rgb.shape}")
    a = cv2.GaussianBlur(_lab(rgb), (5, 5), 0)
    b = cv2.GaussianBlur(_lab(background_rgb), (5, 5), 0)
    cand = _lab_distance(a, b, cfg.lightness_weight) > cfg.background_thresh
    mask = largest_object_component(_clean(cand, cfg.open_px), cfg)
    if cfg.grabcut and mask.any():
        # object parts close to the table's colour (pale stripes, a lit rim) are recovered from
        # the object's own colour model
        refined = largest_object_component(_grabcut_refine(rgb, mask, cfg), cfg)
        if refined.sum() >= cfg.min_area_px:
            mask = refined
    return mask


def height_above_table(depth_m: np.ndarray, config: SegmentConfig | None = None) -> tuple[np.ndarray, dict]:
    """Height of every pixel above the table surface fitted to the depth.

    Args:
        depth_m: ``(H, W)`` float range (or z) image in metres; 0, negative or NaN = no data.

    Returns:
        ``(H, W)`` float64 height in metres (0 where there is no data) and the fit info with
        ``sigma_m`` (robust sigma of the table fit, 1.4826 MAD), ``strong_m`` and ``weak_m``
        (the depth-alone and the joint-evidence thresholds this scene uses).
    """
    cfg = config or SegmentConfig()
    d = np.asarray(depth_m, dtype=np.float64)
    valid = np.isfinite(d) & (d > 0)
    d0 = np.where(valid, d, 0.0)
    surface, info = fit_smooth_surface(d0, valid, cfg.fit_stride_px, cfg.fit_iters, cfg.fit_inlier_m)
    height = np.where(valid, surface - d0, 0.0)
    # the quadratic leaves a low-frequency misfit of a few mm (a sagging board, the lens); the
    # table's own residual, smoothed over the table pixels only, removes it (on the Cornell
    # sample the table's robust sigma drops from about 2.7 mm to 0.75 mm). Two rounds: the
    # second excludes everything above 3 sigma of the first, so thin objects do not lift it.
    band = cfg.min_height_m
    offset = np.zeros_like(height)
    for _ in range(2):
        table = valid & (np.abs(height - offset) < band)
        offset = _local_table_offset(height, table)
        resid = np.abs(height - offset)[table]
        sigma = 1.4826 * float(np.median(resid)) if resid.size else 0.0
        band = max(cfg.noise_k * sigma, 1e-4)
    height = np.where(valid, height - offset, 0.0)
    weak = max(cfg.low_height_m, cfg.noise_k * sigma)
    info.update(sigma_m=sigma, weak_m=weak, strong_m=max(cfg.min_height_m, weak))
    return height, info


def _local_table_offset(height: np.ndarray, table: np.ndarray, sigma_px: float = 16.0) -> np.ndarray:
    """Normalized Gaussian smoothing of ``height`` over the ``table`` pixels (``(H, W)`` float).

    Computed on a 4x smaller grid (a few ms for 640x480); where no table pixel is near, the
    offset is 0 (the quadratic alone).
    """
    h, w = height.shape
    f = 4
    size = (max(w // f, 1), max(h // f, 1))
    t = table.astype(np.float32)
    num = cv2.resize((height * t).astype(np.float32), size, interpolation=cv2.INTER_AREA)
    den = cv2.resize(t, size, interpolation=cv2.INTER_AREA)
    num = cv2.GaussianBlur(num, (0, 0), sigma_px / f)
    den = cv2.GaussianBlur(den, (0, 0), sigma_px / f)
    small = np.where(den > 1e-3, num / np.maximum(den, 1e-3), 0.0).astype(np.float32)
    return cv2.resize(small, (w, h), interpolation=cv2.INTER_LINEAR).astype(np.float64)


def depth_candidates(depth_m: np.ndarray, config: SegmentConfig | None = None,
                     colour_dist: np.ndarray | None = None) -> tuple[np.ndarray, dict]:
    """Pixels above the fitted table surface, before the component choice.

    A pixel is a candidate when it is ``strong_m`` above the table, or ``weak_m`` above it and
    its colour differs at least ``rgb_weak_thresh`` from the table's (``colour_dist`` given).

    Args:
        depth_m: ``(H, W)`` float range (or z) image in metres; 0, negative or NaN = no data.
        colour_dist: ``(H, W)`` Lab distance to the table colour (:func:`rgb_distance`), or None.

    Returns:
        ``(H, W)`` bool candidates and fit info (:func:`height_above_table`).
    """
    cfg = config or SegmentConfig()
    height, info = height_above_table(depth_m, cfg)
    return depth_candidates_from_height(height, info, cfg, colour_dist), info


def depth_candidates_from_height(height_m: np.ndarray, info: dict, cfg: SegmentConfig,
                                 colour_dist: np.ndarray | None = None) -> np.ndarray:
    """:func:`depth_candidates` given :func:`height_above_table`'s output: ``(H, W)`` bool."""
    below_max = height_m < cfg.max_height_m
    cand = (height_m > info["strong_m"]) & below_max
    if colour_dist is not None and colour_dist.shape == height_m.shape:
        cand |= (height_m > info["weak_m"]) & below_max & (colour_dist > cfg.rgb_weak_thresh)
    return _clean(cand, cfg.open_px)


def segment_depth(depth_m: np.ndarray, config: SegmentConfig | None = None) -> np.ndarray:
    """Object mask from a depth/range image: points above the robustly fitted table surface.

    Args:
        depth_m: ``(H, W)`` float metres.

    Returns:
        ``(H, W)`` bool.
    """
    cand, _ = depth_candidates(depth_m, config)
    return depth_pieces_object(cand, config)


def rgb_distance(rgb: np.ndarray, config: SegmentConfig | None = None) -> tuple[np.ndarray, dict]:
    """Lab distance of every pixel to the fitted table-top colour.

    The table is seeded with the pixels of the image's brighter 60 % whose chroma lies within 20
    of that brighter part's median colour (the table fills most of the scene; under a coloured
    light its colour is not grey), and the distance is scaled up on a table darker than
    ``min_table_lightness`` (by at most ``MAX_DIM_SCALE``).

    Args:
        rgb: ``(H, W, 3)`` uint8.

    Returns:
        ``(H, W)`` float32 distance and fit info (``inlier_frac``, ``mad``, ``table_lightness``:
        the median L* of the image's brighter 60 %, the table's lightness).
    """
    cfg = config or SegmentConfig()
    lab = cv2.GaussianBlur(_lab(rgb), (5, 5), 0)
    light = lab[..., 0]
    # the table top: the brightest layer of the table's own hue; seed with the pixels in the
    # brighter 60 % whose chroma lies within 20 of their median colour (a colour cast moves
    # the table's chroma, so the median colour, not grey, is the reference)
    bright = light >= np.percentile(light[::4, ::4], 40)
    table_lab = np.median(lab[::4, ::4][bright[::4, ::4]], axis=0)
    valid = bright & (np.hypot(lab[..., 1] - table_lab[1], lab[..., 2] - table_lab[2]) < 20.0)
    surface, info = fit_smooth_surface(lab, valid, cfg.fit_stride_px, 6, inlier_floor=6.0)
    dist = _lab_distance(lab, surface, cfg.lightness_weight)
    # a dim exposure shrinks every Lab distance: measure them as on a table lit to the
    # least lightness the thresholds were set on
    info["table_lightness"] = float(table_lab[0])
    if 0.0 < table_lab[0] < cfg.min_table_lightness:
        dist = dist * np.float32(min(cfg.min_table_lightness / table_lab[0], MAX_DIM_SCALE))
    return dist, info


def rgb_candidates(rgb: np.ndarray, config: SegmentConfig | None = None) -> tuple[np.ndarray, dict]:
    """Pixels whose colour is far from the fitted table-top colour, before the component choice.

    Args:
        rgb: ``(H, W, 3)`` uint8.

    Returns:
        ``(H, W)`` bool candidates and fit info.
    """
    cfg = config or SegmentConfig()
    dist, info = rgb_distance(rgb, cfg)
    return dist > cfg.rgb_thresh, info


def _grabcut_refine(rgb: np.ndarray, seed: np.ndarray, cfg: SegmentConfig,
                    sure: np.ndarray | None = None) -> np.ndarray:
    """GrabCut in a window around ``seed`` (``(H, W)`` bool), seeded from it.

    ``sure``: ``(H, W)`` bool, the pixels that may be *sure* foreground (None: the whole seed, a
    colour seed); the eroded seed within it is sure, every other seed pixel *probable* (a depth
    seed near the height threshold, whose table-coloured noise GrabCut may then remove).
    """
    ys, xs = np.nonzero(seed)
    h, w = seed.shape
    m = cfg.grabcut_margin_px
    x0, x1 = max(xs.min() - m, 0), min(xs.max() + m + 1, w)
    y0, y1 = max(ys.min() - m, 0), min(ys.max() + m + 1, h)
    s = seed[y0:y1, x0:x1].astype(np.uint8)
    gc = np.full(s.shape, cv2.GC_BGD, np.uint8)
    grow = cv2.dilate(s, _disk(max(m // 2, 2)))
    gc[grow > 0] = cv2.GC_PR_BGD
    gc[s > 0] = cv2.GC_PR_FGD
    core = cv2.erode(s, _disk(2)) > 0
    if sure is not None:
        core &= sure[y0:y1, x0:x1]
    gc[core] = cv2.GC_FGD
    if not np.any(gc == cv2.GC_BGD) or not np.any((gc == cv2.GC_FGD) | (gc == cv2.GC_PR_FGD)):
        return seed
    bgd, fgd = np.zeros((1, 65), np.float64), np.zeros((1, 65), np.float64)
    img = np.ascontiguousarray(rgb[y0:y1, x0:x1, ::-1])
    cv2.setRNGSeed(0)
    try:
        cv2.grabCut(img, gc, None, bgd, fgd, cfg.grabcut_iters, cv2.GC_INIT_WITH_MASK)
    except cv2.error:
        return seed
    out = np.zeros_like(seed)
    out[y0:y1, x0:x1] = (gc == cv2.GC_FGD) | (gc == cv2.GC_PR_FGD)
    return out


def segment_rgb(rgb: np.ndarray, config: SegmentConfig | None = None,
                cand: np.ndarray | None = None) -> np.ndarray:
    """Object mask from RGB alone on a light, smooth table top (GrabCut refined).

    Args:
        rgb: ``(H, W, 3)`` uint8.
        cand: ``(H, W)`` bool colour candidates when the caller has them (:func:`rgb_candidates`).

    Returns:
        ``(H, W)`` bool.
    """
    cfg = config or SegmentConfig()
    if cand is None:
        cand, _ = rgb_candidates(rgb, cfg)
    seed = largest_object_component(cand, cfg)
    if cfg.grabcut and seed.any():
        # GrabCut may shave thin, strongly coloured parts (glasses' arms): keep the seed's
        # pixels that are candidates too
        refined = largest_object_component(_grabcut_refine(rgb, seed, cfg) | (seed & cand), cfg)
        if refined.sum() >= cfg.min_area_px:
            seed = refined
    return seed


# --------------------------------------------------------------------------------------------
# scene level


def _fuse_rgb(rgb: np.ndarray, mask: np.ndarray, cfg: SegmentConfig, cand: np.ndarray,
              sure: np.ndarray | None = None) -> np.ndarray:
    """Union of a depth mask with the colour candidates ``cand`` that touch it (``(H, W)`` bool).

    ``sure``: ``(H, W)`` bool pixels GrabCut may take as sure foreground (None: all)."""
    n, labels = cv2.connectedComponents(cand.astype(np.uint8), connectivity=8)
    near = cv2.dilate(mask.astype(np.uint8), _disk(cfg.merge_dist_px)).astype(bool)
    keep = np.unique(labels[near & (labels > 0)])
    fused = mask | (np.isin(labels, keep) & cand)
    out = largest_object_component(fused, cfg)
    if not out.any():
        return mask
    if cfg.grabcut and cfg.grabcut_fused:
        refined = largest_object_component(
            _grabcut_refine(rgb, out, cfg, sure=sure) | (out & cand), cfg)
        if refined.sum() >= cfg.min_area_px:
            out = refined
    return out


def _cloud_range(cloud, shape: tuple[int, int]) -> np.ndarray | None:
    """Range image in metres from a CornellCloud-like object (``points_mm``, ``index``)."""
    if callable(getattr(cloud, "range_image_m", None)):
        return np.asarray(cloud.range_image_m(*shape), dtype=np.float64)
    pts = getattr(cloud, "points_mm", None)
    idx = getattr(cloud, "index", None)
    if pts is None or idx is None or len(pts) == 0:
        return None
    h, w = shape
    out = np.zeros(h * w, np.float64)
    idx = np.asarray(idx, dtype=np.int64)
    keep = (idx >= 0) & (idx < h * w) & np.all(np.isfinite(pts), axis=1)
    out[idx[keep]] = np.linalg.norm(np.asarray(pts, np.float64)[keep], axis=1) / 1000.0
    return out.reshape(h, w)


def object_score(mask: np.ndarray, config: SegmentConfig | None = None) -> float:
    """The component choice's score of a whole mask: area x nearness to the image centre x
    ``border_penalty`` when it touches the border band (0 for an empty mask)."""
    cfg = config or SegmentConfig()
    m = np.asarray(mask, dtype=bool)
    area = float(m.sum())
    if area == 0:
        return 0.0
    h, w = m.shape
    ys, xs = np.nonzero(m)
    b = cfg.border_margin_px
    touches = xs.min() < b or ys.min() < b or xs.max() >= w - b or ys.max() >= h - b
    sigma = cfg.centre_sigma_frac * min(h, w)
    dist2 = (xs.mean() + 0.5 - w / 2.0) ** 2 + (ys.mean() + 0.5 - h / 2.0) ** 2
    return area * float(np.exp(-dist2 / (2.0 * sigma * sigma))) * (cfg.border_penalty if touches else 1.0)


def cross_check(depth_mask: np.ndarray, colour_mask: np.ndarray, config: SegmentConfig | None = None) -> tuple[str, float]:
    """Which cue a scene's object comes from when depth and colour both found one.

    Args:
        depth_mask / colour_mask: ``(H, W)`` bool objects chosen from each cue alone.
        config: ``cross_check_ratio``, ``merge_dist_px`` and the component-choice weights.

    Returns:
        ``(verdict, agreement)``. When the two objects lie apart (not within ``merge_dist_px``),
        the cues disagree on where the object is, and the one the component choice itself
        prefers wins (:func:`object_score`: a speck of depth noise beside a flat or pale object,
        or a foot at the border beside glasses too flat for the depth, lose to the colour
        object): ``"colour"`` or ``"depth"``. When they touch and the depth object is at least
        ``cross_check_ratio`` times smaller (a raised part of a mostly flat object): ``"fuse"``
        (both together). Otherwise ``"depth"`` (kept, and fused with the colour candidates that
        touch it). ``agreement`` is the IoU of the two objects (0 when one is empty).
    """
    cfg = config or SegmentConfig()
    a_d, a_c = int(depth_mask.sum()), int(colour_mask.sum())
    if a_d == 0 or a_c == 0:
        return ("depth" if a_d else "colour"), 0.0
    inter = int((depth_mask & colour_mask).sum())
    agreement = inter / float(a_d + a_c - inter)
    near = cv2.dilate(depth_mask.astype(np.uint8), _disk(max(cfg.merge_dist_px, 1))).astype(bool)
    if not np.any(near & colour_mask):
        return ("colour" if object_score(colour_mask, cfg) > object_score(depth_mask, cfg) else "depth"), agreement
    if a_c >= cfg.cross_check_ratio * a_d:
        return "fuse", agreement
    return "depth", agreement


def segment_image_mask(scene, config: SegmentConfig | None = None, rgb: np.ndarray | None = None) -> Segmentation:
    """Object mask of a scene from its best available source (module docstring).

    Besides the ``tried`` list, ``info`` records the ``cue`` the mask came from (``background``,
    ``depth``, ``depth+rgb``, ``rgb``, ``rgb (depth apart)``) and a ``confidence`` in [0, 1]: the
    IoU between the objects two independent cues found (depth or background vs colour alone),
    or 0.5 when only one cue decided (colour alone, or colour after the depth object, lying apart
    from it, was rejected).

    Args:
        scene: a :class:`toolkit.cornell.Scene` (or anything with ``rgb()``, and optionally
            ``background_rgb()``, ``depth()``, ``cloud()`` returning None when absent).
        config: thresholds.
        rgb: the scene's ``(H, W, 3)`` uint8 RGB when the caller has decoded it already.

    Returns:
        A :class:`Segmentation`; ``source == "none"`` and an empty mask when every source failed.
    """
    cfg = config or SegmentConfig()

    def call(name):
        fn = getattr(scene, name, None)
        return fn() if callable(fn) else None

    rgb = call("rgb") if rgb is None else rgb
    if rgb is None:
        raise ValueError("scene has no RGB image")
    shape = rgb.shape[:2]
    tried: dict[str, str] = {}
    colour: dict[str, np.ndarray] = {}

    def colour_cue() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(Lab distance, candidates, colour-alone object), computed once."""
        if not colour:
            dist, _ = rgb_distance(rgb, cfg)
            colour["dist"] = dist
            colour["cand"] = dist > cfg.rgb_thresh
            colour["object"] = largest_object_component(_clean(colour["cand"], cfg.open_px), cfg)
        return colour["dist"], colour["cand"], colour["object"]

    depth_cache: dict[str, object] = {}

    def depth_cue(source: str):
        """(depth (H, W) m or None, "depth" / "cloud", reason when unusable); loaded once."""
        if source not in depth_cache:
            depth = call("depth") if source == "depth" else None
            src = "depth"
            if depth is None and "cloud" in cfg.sources:
                cloud = call("cloud")
                depth = _cloud_range(cloud, shape) if cloud is not None else None
                src = "cloud"
            reason = None
            if depth is None:
                reason = "absent"
            else:
                depth = np.nan_to_num(np.asarray(depth, dtype=np.float64), nan=0.0)
                if depth.shape != shape:
                    reason, depth = f"shape {depth.shape} != image {shape}", None
            depth_cache[source] = (depth, src, reason)
        return depth_cache[source]

    def depth_object(depth):
        """(height (H, W) m, fit info, depth-alone object (H, W) bool, closed from pieces),
        computed once."""
        if "object" not in depth_cache:
            height_m, finfo = height_above_table(depth, cfg)
            dist = colour_cue()[0] if cfg.fuse_rgb else None
            cand = depth_candidates_from_height(height_m, finfo, cfg, dist)
            depth_cache["object"] = (height_m, finfo, *depth_object_in_pieces(cand, cfg))
        return depth_cache["object"]

    depth_done = False
    for source in cfg.sources:
        cue, confidence, extra = source, 0.5, {}
        if source == "background":
            bg = call("background_rgb")
            if bg is None:
                tried[source] = "absent"
                continue
            mask = segment_background(rgb, bg, cfg)
            confidence = cross_check(mask, colour_cue()[2], cfg)[1]
            depth = depth_cue("depth")[0] if ("depth" in cfg.sources or "cloud" in cfg.sources) else None
            if depth is not None and mask.any():
                # the background difference misses what looks like the table (clear, pale): the
                # depth object joins it where the two touch (a clear glass stands tall)
                # (only where it misses at least half of the depth object: an object the
                # background difference found whole keeps its exact outline)
                _, _, d_obj, _ = depth_object(depth)
                verdict, agreement = cross_check(d_obj, mask, cfg)
                missed = int((d_obj & ~mask).sum()) >= 0.5 * max(int(d_obj.sum()), 1)
                if d_obj.any() and verdict != "colour" and missed:
                    near = cv2.dilate(d_obj.astype(np.uint8), _disk(max(cfg.merge_dist_px, 1))).astype(bool)
                    if np.any(near & mask):
                        mask = largest_object_component(mask | d_obj, cfg)
                        cue, confidence = "background+depth", agreement
        elif source in ("depth", "cloud"):
            if depth_done:
                continue
            depth_done = True
            depth, src, reason = depth_cue(source)
            if depth is None:
                tried[src if reason != "absent" else source] = reason
                continue
            dist, cand_c, colour_obj = colour_cue()
            height_m, finfo, mask, _ = depth_object(depth)
            verdict, confidence = cross_check(mask, colour_obj, cfg)
            extra = {"height_sigma_m": finfo["sigma_m"], "height_thresholds_m": [finfo["weak_m"], finfo["strong_m"]],
                     "depth_area_px": int(mask.sum()), "colour_area_px": int(colour_obj.sum())}
            source, cue = src, src
            if mask.any() and verdict == "colour":
                tried[src] = (f"handed over to colour (depth object of {int(mask.sum())} px apart from a "
                              f"colour object of {int(colour_obj.sum())} px the scene prefers)")
                mask = segment_rgb(rgb, cfg, cand_c)
                source, cue, confidence = "rgb", "rgb (depth apart)", 0.5
            elif cfg.fuse_rgb and mask.any():
                if verdict == "fuse":
                    mask = mask | colour_obj
                sure = None if cfg.sure_height_m <= 0 else height_m >= cfg.sure_height_m
                mask = _fuse_rgb(rgb, mask, cfg, cand_c, sure)
                cue = f"{src}+rgb"
        else:
            mask = segment_rgb(rgb, cfg, colour_cue()[1])
        if cfg.table_hole_min_px > 0 and mask.any() and ("depth" in cfg.sources or "cloud" in cfg.sources):
            depth = depth_cue("depth")[0]
            if depth is not None:
                height_m, finfo, d_obj, in_pieces = depth_object(depth)
                holes = table_holes(mask, colour_cue()[0], height_m, depth > 0, finfo["weak_m"], cfg)
                if in_pieces and (holes & d_obj).any():
                    # the depth object came in pieces: the sensor sees through it (a clear
                    # glass), so the table's depth inside it (its holes filled) is no loop
                    extra["table_holes_kept_filled_px"] = int((holes & d_obj).sum())
                    holes &= ~d_obj
                if holes.any():
                    mask = mask & ~holes
                    extra["table_holes_px"] = int(holes.sum())
        area = int(mask.sum())
        if area >= cfg.min_area_px:
            tried[source] = "used"
            return Segmentation(mask, source, {"tried": tried, "area_px": area, "cue": cue,
                                               "confidence": float(confidence), **extra})
        tried[source] = f"rejected (area {area} px)"
    return Segmentation(np.zeros(shape, bool), "none", {"tried": tried, "area_px": 0, "cue": "none",
                                                        "confidence": 0.0})


def segmentation_summary(ds) -> dict:
    """Per-scene source, cue and confidence of the scene segmentation, and a summary.

    Args:
        ds: a dataset (:func:`toolkit.data.open_dataset`); ``grasptk info --segment`` prints it.

    Returns:
        ``{"scenes", "cues": {cue: count}, "median_confidence", "low_confidence": [...],
        "per_scene": [{"id", "source", "cue", "confidence", "area_px"}]}``; a scene whose files
        do not load is listed with cue ``error`` and the reason.
    """
    import statistics

    from toolkit.errors import UserError

    rows = []
    for image_id in ds.ids:
        try:
            seg = segment_image_mask(ds.scene(image_id))
            rows.append({"id": image_id, "source": seg.source, "cue": seg.info.get("cue", seg.source),
                         "confidence": round(float(seg.info.get("confidence", 0.0)), 3),
                         "area_px": int(seg.info.get("area_px", 0))})
        except (UserError, ValueError, OSError) as exc:
            rows.append({"id": image_id, "source": "none", "cue": "error", "confidence": 0.0,
                         "area_px": 0, "error": str(exc)})
    cues: dict[str, int] = {}
    for r in rows:
        cues[r["cue"]] = cues.get(r["cue"], 0) + 1
    low = sorted((r for r in rows if r["confidence"] < 0.5), key=lambda r: r["confidence"])
    return {"scenes": len(rows), "cues": cues,
            "median_confidence": statistics.median([r["confidence"] for r in rows]) if rows else 0.0,
            "low_confidence": low, "per_scene": rows}
