"""The edge/corner feature planner (feature-detection-grasping.txt, Sections 2.1-2.9, Alg. 1-3).

Inputs per scene: the object mask (segmentation: perimeter P_g, area A_g and the area centroid,
the object's centre of gravity; the paper's mean of the perimeter points is recorded as
``info["perimeter_centroid"]``) and oriented
feature boxes, class ``edge`` (``w`` = edge length along ``angle_rad``, centre = edge midpoint)
or ``corner``, from a source: ``labeller`` (:func:`toolkit.labels.edges.extract_features` on
the mask, no training) or ``model:PATH`` (a trained edge/corner OBB model via
:func:`toolkit.models.load`).

Algorithm (:func:`plan_features`), in the paper's order:

1. **Abstract shape** (eq. 3, Alg. 1): the concave hull of all feature centres (needs >= 3
   features) gives P_e, A_e and (x_ce, y_ce); it is compared with the segmented shape (area ratio,
   centroid offset, recorded in ``info["shape"]``). When segmentation failed, the hull (filled)
   stands in for the object and its centroid for the centroid. A model's detections that poorly
   represent the segmented object are replaced by the labeller's features of the mask (the
   paper leaves this open; ``unrepresentative``).
2. **Parallel edges** (eqs. 6-9, Alg. 2): edges sorted by distance from the centroid; pairs
   ``(i, j > i)`` tried in that order under a moving angle threshold (``angle_start_deg`` by
   ``angle_step_deg`` up to ``angle_max_deg``): angle difference <= threshold, alignment check
   (the line joining the two edge centres makes an acute angle >= ``align_min_deg`` with edge
   ``i``, i.e. the edges face each other rather than being offset along their length), and the
   reach check: centre distance <= ``d_max = m * f / d`` px (``align_on: contacts`` measures
   both on the optimised contact line instead; with ``opening_fits_gripper`` the contacts must
   be within reach as well). The chosen pair is **optimised**: the shorter
   edge's centre is projected perpendicularly onto the longer edge's line (point K, kept within
   the longer edge); contacts = (shorter centre, K).
3. **Single edge** (Alg. 3 line 1): one edge and a small area (``small_area_px``, a stick): grasp
   at the edge, closing across it; the contacts are where the line through the edge centre,
   perpendicular to it, enters and leaves the mask.
4. **Longest-edge projection** (eq. 10, Alg. 2 lines 24-31): edges by length, descending; the
   edge midpoint is projected at 90 degrees into the object to the first perimeter crossing K;
   the first edge with ``|K - centre| <= d_max`` wins.
5. **Rotational search** (eq. 11, Alg. 3): lines through the centroid every
   ``rotation_step_deg``; each line's chord A'B' spans the mask (outer extent); chords crossing a
   corner box are discarded where any chord does not; chords longer than ``d_max`` are discarded;
   the shortest wins. Used when there are no edges (and, with ``rotational_fallback``, when
   every edge branch failed).

Each candidate's contacts are then turned square to the sides they meet (by at most
``square_max_deg``: a parallel jaw closing obliquely slides until it lies square), and a mask
with holes (a strap loop the segmentation kept open) is grasped on one piece (no pair across
a hole). The gripper is in metres (``gripper_max_opening_m``, ``jaw_m``, ``margin_m``) and in
pixels at the object's distance d (the camera-to-table distance less the object's height from
the depth) with the scene camera's f, as eq. 9 scales ``m``. With ``opening_fits_gripper``
every reach test above uses ``d_max`` less the margin, and the edge pairs' and the single
edge's contacts must lie within it too, so that the grasp's opening, contacts plus margin,
fits the gripper's (only Alg. 3's shortest chord, flagged ``exceeds_reach``, may exceed it).

Each grasp: ``Grasp2D`` from the two contacts (opening = contact distance + the margin, jaw
height the jaw, both in pixels at d) with extras ``contacts``, ``branch`` and ``pose_cm`` (eqs. 12-15: the midpoint and
``theta_obj = arctan((x2 - x1) / (y2 - y1))`` moved to the gripper frame at the image centre,
y up, then scaled by ``d / f`` to centimetres). Candidates are ranked: the paper's choice first,
then the next suitable ones of the same branch in search order.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from toolkit.config import num
from toolkit.errors import UserError
from toolkit.geometry import Grasp2D, OrientedBox, angle_diff, boxes_corners
from toolkit.planners import common
from toolkit.planners.base import PlanResult

__all__ = ["FeaturesConfig", "FeaturesPlanner", "plan_features", "abstract_shape", "d_max_px", "gripper_px",
           "pose_cm"]

BRANCHES = ("parallel_edges", "longest_edge_projection", "single_edge", "rotational_search")
#: what the planner does when a model's features poorly represent the segmented object
UNREPRESENTATIVE = ("rotational", "labeller", "edges")


@dataclass(frozen=True)
class FeaturesConfig:
    """Options of the features planner (``configs/plan/features.yaml``).

    Attributes:
        source: ``labeller`` or ``model:PATH`` (edge/corner OBB model or bundle).
        conf: confidence threshold for model detections; None (the default): the model's own
            validated one, where its validation F1 peaked (:func:`common.model_conf`).
        edge_class / corner_class: class names of the two feature kinds.
        gripper_max_opening_m: m, the gripper's physical maximum opening (eq. 9).
        focal_px: f, camera focal length in pixels (eqs. 9, 15).
        camera_distance_m: d, camera distance from the workspace (eqs. 9, 15).
        angle_start_deg / angle_step_deg / angle_max_deg: the moving parallel threshold.
        align_min_deg: theta_diff_min of eq. 8.
        align_on: the line eqs. 8-9 are measured on: ``centres`` (the line joining the two edge
            centres, as the paper writes them) or ``contacts`` (the optimised contact line from
            the shorter edge's centre to its projection K: partial edges whose centres are offset
            along an object's side still face each other; a pair that does not overlap gets an
            oblique line because K is kept on the longer edge).
        small_area_px: A below this counts as "small" for the single-edge stick case.
        rotation_step_deg: angular step of the rotational search.
        rotational_fallback: run the rotational search when every edge branch failed.
        concave_ratio: shapely ``concave_hull`` ratio (0 = most concave, 1 = convex hull).
        jaw_m / margin_m: the gripper's jaw (finger) width, the grasp rectangle's height, and
            the clearance added to the contact distance to give the opening, in metres; in
            pixels at the object's distance like ``d_max`` (:func:`gripper_px`).
        margin_px / jaw_px: the same in pixels, overriding the metres when set (null).
        opening_fits_gripper: a grasp's opening (its contacts' distance plus the margin, the
            rectangle's width) must fit the gripper's maximum opening: every branch's reach test
            uses ``d_max`` less the margin (``info["contact_max_px"]``), on the contacts as well
            as the edge centres, and the single edge's grasp of a stick is tested too (the
            longest-edge projection follows when it fails). False: the paper's test, contacts at most ``d_max``
            apart, which let the planner draw rectangles wider than the gripper opens (a goggles'
            bridge grasped lengthwise, a strap camera's body end to end). Not tuned: the opening
            is the rectangle's. On synthetic seed 1234 it turned goggles 38 -> 75 % and a strap
            camera 88 -> 100 %; no scene of the Cornell sample or of synthetic seeds 0 and 4242
            changed (per scene).
        distance_from_depth: d of eqs. 9 and 15 is the camera's distance to the object's top
            (``camera_distance_m`` less the object's height from the depth,
            :func:`toolkit.planners.common.object_distance_m`); without depth, or when False,
            ``camera_distance_m``.
        square_max_deg: an edge branch's contacts are turned, by up to this angle, to the
            shortest chord through their midpoint (:func:`toolkit.planners.common.square_to_sides`):
            a parallel jaw closing obliquely on two sides slides until it lies square to them,
            so the grasp closes along the part's local width. 0 keeps the paper's contacts.
        square_rotational: apply the same to the rotational search's chords.
        hole_min_px: a mask with holes of at least this many pixels in all (the table seen
            through a strap loop, kept by the segmentation: ``segment.table_hole_min_px``) is
            grasped on one piece: edge pairs whose contact line crosses a hole are dropped, and
            the rotational search turns about the middle of the piece nearest the centroid
            (:func:`toolkit.planners.common.piece_middle`) with chords along that piece.
        min_width_frac: an edge branch's pair whose contacts are closer than this share of the
            object's thickest part (twice its largest inscribed radius) closes on a strap or a
            cord beside a body (a goggles' strap, one lever of a clip): it is no candidate, and
            the branch that has no other gives way to the next (the rotational search last;
            ``info["thin_pairs"]`` counts them); 0 turns it off. The concept and value of the
            sbconvnet base's ``min_width_frac`` (chosen there by object-wise CV); here
            (2026-12-17) it turned goggles 88 -> 100 % (seed 0) and 75 -> 88 % (seed 4242) and
            clips 88 -> 100 % (seed 0), no scene of the sample or any other set changed; the
            object-wise CV keeps it (synthetic seed 0 99.4 %, 97.1 % at 0, 98.3 % at 0.15;
            0.35 ties).
        max_grasps: ranked candidates kept per scene.
        min_mask_area_px: a smaller mask counts as a failed segmentation.
        area_ratio_ok: [lo, hi] range of A_e / A_g for "features represent the object".
        centroid_offset_ok: largest offset of the abstract shape's centroid from the segmented
            one, as a share of sqrt(A_g), for "features represent the object".
        unrepresentative: what the paper's comparison (Alg. 1 line 7) does when a detector's
            features are a poor representation of the segmented object: ``rotational`` (the
            segmentation is trusted over the detections: the rotational search about the
            segmented centroid gives the first grasp, the edge branches' grasps follow it),
            ``labeller`` (the default: the segmentation is trusted and the labeller's features,
            extracted from the mask, replace the detections, so a weak model falls back to the
            training-free source; its grasps are flagged ``fallback: labeller`` and the
            detections' test is kept in ``info["model_features"]``; fewer than 3 detections,
            no abstract shape to test, count as poor here) or ``edges`` (recorded only, the
            edge branches as usual). It applies to ``model:PATH`` detections; the ``labeller``
            extracts its features from the mask itself, so there the test is recorded only
            (object-wise CV over the Cornell sample and synthetic seed 0 preferred that for the
            labeller: see README).
        exceeds_reach_score: when no chord of any branch fits the gripper, Alg. 3's shortest
            chord is returned flagged ``exceeds_reach``, its score multiplied by this (ranked
            below every feasible grasp).
        top_face / tall_min_m / top_band_frac: where the depth says the object is at least
            ``tall_min_m`` high, plan on its top face (the mask where the height is within
            ``top_band_frac`` of the top, :func:`toolkit.planners.common.top_face_mask`): a
            tall box seen in perspective shows its sides, but a top-down gripper closes across
            its top. ``open_tops``: an open cup's or glass's rim is its top face
            (:func:`toolkit.planners.common.top_face_mask`).
        face_obstacles: when the top face replaced the mask, the edges and corners the labeller
            finds on the whole object's outline off that face (a mug's handle: its sides and
            where it meets the body) are obstacles of the rotational search: a chord whose jaws
            (``jaw_m`` plates across it, half of ``margin_m`` beyond each contact, where the
            opening puts them) touch one is discarded, as the paper's search discards chords
            through the corners it detects on a mug's handle (its Sec. 4, Fig. 19); the cut face
            has no handle left to avoid.
            Edges as well as corners: chosen on synthetic seed 0's default mix, 93.3 vs 86.7 %
            with corners only (its mugs; the same with the plates half or a whole margin out),
            every other set and the Cornell sample equal.
        appendage_obstacles: ... and the object's appendages off that face, found in the mask
            itself (:func:`toolkit.planners.common.appendages_mask`: what lies beyond the body
            the face sweeps out in perspective, a mug's handle; sbconvnet's ``appendages``):
            a chord with more than 0.1 of a jaw plate on them (the pixel grid's tolerance, as
            sbconvnet's: :data:`toolkit.planners.common.APPENDAGE_PLATE_MAX`) is discarded
            after the face obstacles' test, while some chord is left. The labeller finds a
            handle's curved sides and where it meets the body only on some outlines: with the
            object mask dilated or eroded by a pixel, 5 mugs of synthetic seeds 0 / 1234 /
            4242 lost their face obstacles in 6 runs (one mug both ways) and were grasped
            across the handle; with this rule all 6 are right, no scene of any set is lost
            (mean over the mask as segmented, dilated and eroded: 352 sample and synthetic
            scenes 92.9 -> 93.5 %, the sample 83.3 % both; as segmented 95.7 % both).
        jaws_on_object_max: when every chord through the centroid would set a jaw plate down on
            the object itself (more than this share of a plate on the mask,
            :func:`toolkit.planners.common.jaw_plates_on_mask`: the centroid lies on a bridge
            between two parts, a goggles' lenses, a pair of glasses), the rotational search
            takes chords through each half's centroid instead (the centroid of the half's thick
            core, the lens without its strap, since 2026-12-17: synthetic seed 1234's goggles
            75 -> 100 %, no other scene changed; the run of the mask through it, jaws clear,
            shortest first; ``info["rotational"]["through_halves"]``); 1 turns it
            off. 0.1: two pixels of a 20 px plate, the pixel grid's tolerance (at 0 the 5 degree
            search makes a plate clip a corner of 2 in 154 random convex polygons, and the rule
            fired on them; at 0.1 on none with the paper's reach test, tested; with
            ``opening_fits_gripper`` on 1, a long flat triangle whose one clear chord is out of
            reach, where the rule's grasp keeps its plates clear). On synthetic seed 0's goggles 88 vs 25 %
            (0 and 0.05 the same, 0.25 75 %); every other set of seeds 0 and 1234 and the Cornell
            sample unchanged scene by scene (seed 1234's goggles, not tuned on: 38 vs 25 %).
        flat_parts: drop the flat appendages first (a strap or a cord lying on the table beside
            a raised body, :func:`toolkit.planners.common.without_flat_parts`). Off: object-wise
            CV kept off on 5 of 5 folds (same sample accuracy, synthetic seed 0 87.7 vs 84.6 %:
            the edge pairs miss a goggles' lenses either way); sbconvnet has it on.

    Tuning (object-wise 5-fold CV, ``scripts/cv_planners.py``, sample training folds and
    synthetic seed 0 together): for poor model features, ``labeller`` over ``rotational``: the
    two training-free answers compared on the mask alone (the labeller's features against none,
    i.e. the rotational search), the labeller chosen on 5 of 5 folds (sample 90.0 vs 83.3 %,
    synthetic seed 0 87.7 vs 79.7 %, the mean over its sets: the labeller wins the hairbrushes,
    100 vs 0 %, and loses the default mix, 76.7 vs 100 %);
    for the labeller, acting on the representativeness test
    (``rotational``) lost to recording it (chosen on 4 of 5 folds: sample 80.0 vs 76.7 %,
    synthetic 67.5 vs 76.5 %), so the labeller records it; ``tall_min_m`` 0.05 over 0.07 (5 of 5
    folds). Issue 14 (same protocol, one value varied at a time, two rounds): ``margin_m`` 8 mm
    (chosen on 4 of 5 folds over 12 / 16 mm in the first round, kept in the second over 12 /
    16 mm), ``jaw_m`` 24 mm kept (over 20 / 28 mm; 20 px at 0.7 m and 580 px, the value the
    planner had in pixels), ``square_max_deg`` 30 kept (over 0 / 15 / 45; 0, the paper's
    contacts, lost 3 sample scenes), ``hole_min_px`` 150 kept (over off). Neither paper gives
    the jaw or the margin: they are the gripper's, in metres, scaled like eq. 9.
    ``centroid_offset_ok`` keeps the value the planner had.
    """

    source: str = "labeller"
    conf: float | None = num(None, 0.0, 1.0)
    edge_class: str = "edge"
    corner_class: str = "corner"
    gripper_max_opening_m: float = num(0.10, 0.001, 2.0)
    focal_px: float | None = num(None, 1.0, 1e5)
    camera_distance_m: float = num(0.70, 0.05, 20.0)
    angle_start_deg: float = num(10.0, 0.0, 90.0)
    angle_step_deg: float = num(5.0, 0.1, 90.0)
    angle_max_deg: float = num(45.0, 0.0, 90.0)
    align_min_deg: float = num(60.0, 0.0, 180.0)
    align_on: str = "centres"
    small_area_px: float = num(3000.0, 0.0, 1e10)
    rotation_step_deg: float = num(5.0, 0.1, 180.0)
    rotational_fallback: bool = True
    concave_ratio: float = num(0.3, 0.0, 1.0)
    margin_px: float | None = num(None, 0.0, 1e5)
    jaw_px: float | None = num(None, 1.0, 1e5)
    max_grasps: int = num(5, 1, 1000)
    min_mask_area_px: float = num(50.0, 0.0, 1e10)
    area_ratio_ok: tuple[float, float] = num((0.4, 1.2), 0.0, 100.0, pair=True)
    centroid_offset_ok: float = num(0.25, 0.0, 10.0)
    unrepresentative: str = "labeller"
    exceeds_reach_score: float = num(0.01, 0.0, 1.0)
    flat_parts: bool = False
    top_face: bool = True
    tall_min_m: float = num(0.05, 0.0, 5.0)
    top_band_frac: float = num(0.1, 0.0, 1.0)
    open_tops: bool = True
    face_obstacles: bool = True
    appendage_obstacles: bool = True
    jaws_on_object_max: float = num(0.1, 0.0, 1.0)
    square_max_deg: float = num(30.0, 0.0, 90.0)
    square_rotational: bool = False
    jaw_m: float = num(0.024, 0.001, 0.2)
    margin_m: float = num(0.008, 0.0, 0.2)
    opening_fits_gripper: bool = True
    distance_from_depth: bool = True
    hole_min_px: float = num(150.0, 1.0, None)
    min_width_frac: float = num(0.25, 0.0, 1.0)

    def __post_init__(self) -> None:
        if not (self.source == "labeller" or self.source.startswith("model:")):
            raise ValueError(f"source must be 'labeller' or 'model:PATH', got {self.source!r}")
        if self.angle_step_deg <= 0 or self.angle_max_deg < self.angle_start_deg:
            raise ValueError("need angle_step_deg > 0 and angle_max_deg >= angle_start_deg")
        if min(self.focal_px or 1.0, self.camera_distance_m, self.gripper_max_opening_m) <= 0:
            raise ValueError("focal_px, camera_distance_m and gripper_max_opening_m must be > 0")
        if self.opening_fits_gripper and self.margin_px is None and self.margin_m >= self.gripper_max_opening_m:
            raise ValueError(f"margin_m ({self.margin_m}) must be below gripper_max_opening_m "
                             f"({self.gripper_max_opening_m}): the opening is the contacts plus the margin")
        if self.align_on not in ("centres", "contacts"):
            raise ValueError(f"align_on must be centres or contacts, got {self.align_on!r}")
        if not 0 < self.rotation_step_deg <= 90:
            raise ValueError("rotation_step_deg must be in (0, 90]")
        if self.unrepresentative not in UNREPRESENTATIVE:
            raise ValueError(f"unrepresentative must be one of {', '.join(UNREPRESENTATIVE)}, "
                             f"got {self.unrepresentative!r}")


# --------------------------------------------------------------------------------------------
# helpers


def focal_length_px(config: FeaturesConfig, image_wh: tuple[int, int]) -> float:
    """``f`` of eqs. 9 and 15: ``config.focal_px`` when set, else the assumed camera's at this
    image size (:func:`toolkit.data.assumed_camera`)."""
    from toolkit.data import assumed_camera

    return config.focal_px if config.focal_px is not None else assumed_camera(image_wh).fx


def d_max_px(config: FeaturesConfig, focal_px: float | None = None, distance_m: float | None = None) -> float:
    """Eq. 9: the gripper's maximum opening in pixels, ``m * f / d`` (``f`` from
    :func:`focal_length_px` at 640 x 480 unless given, ``d`` the camera's distance to the object,
    ``config.camera_distance_m`` unless given)."""
    f = focal_px if focal_px is not None else focal_length_px(config, (640, 480))
    d = config.camera_distance_m if distance_m is None else distance_m
    return common.metres_to_px(config.gripper_max_opening_m, f, d)


def gripper_px(config: FeaturesConfig, focal_px: float, distance_m: float) -> dict[str, float]:
    """The gripper in pixels at the object's distance: ``d_max_px`` (eq. 9), ``jaw_px`` and
    ``margin_px`` (``jaw_m`` / ``margin_m`` scaled the same way, unless set in pixels), and
    ``contact_max_px``, the longest contact chord a grasp may have: ``d_max_px`` less the margin
    with ``opening_fits_gripper`` (the grasp's opening, contacts plus margin, then fits the
    gripper's), else ``d_max_px`` (the paper's test)."""
    d_max = d_max_px(config, focal_px, distance_m)
    margin = common.length_px(config.margin_px, config.margin_m, focal_px, distance_m)
    return {"d_max_px": d_max,
            "jaw_px": common.length_px(config.jaw_px, config.jaw_m, focal_px, distance_m),
            "margin_px": margin,
            "contact_max_px": max(d_max - margin, 0.0) if config.opening_fits_gripper else d_max}


def pose_cm(p1, p2, image_wh: tuple[int, int], focal_px: float, distance_m: float) -> dict:
    """Eqs. 12-15: the grasp pose in the gripper frame (image centre, y up), centimetres.

    Args:
        p1, p2: ``(2,)`` contact points (x, y) in pixels.
        image_wh: image width and height in pixels.
        focal_px: f in pixels.
        distance_m: d, camera-to-object distance in metres.

    Returns:
        ``x_obj_px, y_obj_px`` (eq. 12), ``theta_obj_deg`` (eq. 13, arctan(dx / dy) in
        (-90, 90]), ``x_gripper_px, y_gripper_px`` (eq. 14), ``x_cm, y_cm`` (eq. 15),
        ``opening_cm`` (contact distance scaled the same way) and ``depth_cm``.
    """
    x1, y1 = float(p1[0]), float(p1[1])
    x2, y2 = float(p2[0]), float(p2[1])
    x_obj, y_obj = (x1 + x2) / 2.0, (y1 + y2) / 2.0
    dx, dy = x2 - x1, y2 - y1
    theta = math.pi / 2.0 if dy == 0 else math.atan(dx / dy)
    w, h = image_wh
    xg, yg = x_obj - 0.5 * w, 0.5 * h - y_obj
    d_cm = distance_m * 100.0
    scale = d_cm / focal_px
    return {"x_obj_px": x_obj, "y_obj_px": y_obj, "theta_obj_deg": math.degrees(theta),
            "x_gripper_px": xg, "y_gripper_px": yg, "x_cm": xg * scale, "y_cm": yg * scale,
            "opening_cm": math.hypot(dx, dy) * scale, "depth_cm": d_cm}


@dataclass(frozen=True)
class AbstractShape:
    """The concave hull of the feature centres (P_e, A_e, centroid) as a polygon ``(K, 2)``."""

    polygon: np.ndarray
    area_px: float
    centroid: np.ndarray
    perimeter_px: float


def abstract_shape(features: list[OrientedBox], ratio: float = 0.3) -> AbstractShape | None:
    """Eq. 3: the concave hull of all feature centres; None with < 3 features or no area."""
    import shapely

    if len(features) < 3:
        return None
    pts = np.array([[f.cx, f.cy] for f in features], dtype=np.float64)
    hull = shapely.concave_hull(shapely.multipoints(pts), ratio=ratio)
    if hull.geom_type != "Polygon" or hull.area <= 0:
        return None
    c = hull.centroid
    poly = np.asarray(hull.exterior.coords, dtype=np.float64)[:-1]
    return AbstractShape(poly, float(hull.area), np.array([c.x, c.y]), float(hull.length))


def _split_features(features, config: FeaturesConfig):
    edges, corners = [], []
    for f in features:
        name = (f.class_name or "").lower()
        if name == config.edge_class or (not name and f.class_id == 0):
            edges.append(f)
        elif name == config.corner_class or (not name and f.class_id == 1):
            corners.append(f)
    return edges, corners


def _unit(a: float) -> np.ndarray:
    return common.unit(a)


def _perp(a: float) -> np.ndarray:
    return common.unit(a + math.pi / 2.0)


# --------------------------------------------------------------------------------------------
# the branches: each returns a list of (p1, p2) contact pairs, best first


def _parallel_pairs(edges, centroid, config: FeaturesConfig, d_max: float) -> list[tuple]:
    """Alg. 2 lines 2-22 with the optimisation of Fig. 9.

    Returns:
        ``(p1, p2, threshold_deg)`` in search order: contacts and the moving threshold at which
        the pair qualified.
    """
    n = len(edges)
    if n < 2:
        return []
    centres = np.array([[e.cx, e.cy] for e in edges])
    order = np.argsort(np.linalg.norm(centres - centroid, axis=1), kind="stable")
    c = centres[order]
    ang = np.array([edges[k].angle_rad for k in order])
    length = np.array([edges[k].w for k in order])
    ii, jj = np.triu_indices(n, k=1)
    dtheta = np.degrees(angle_diff(ang[ii], ang[jj]))
    p1, p2 = optimise_contacts(c[ii], ang[ii], length[ii], c[jj], ang[jj], length[jj])
    if config.align_on == "centres":  # eqs. 8-9 on the line joining the two centres
        diff = c[jj] - c[ii]
    else:  # on the optimised contact line (shorter centre -> its projection K)
        diff = p2 - p1
    dist = np.linalg.norm(diff, axis=1)
    line = np.arctan2(diff[:, 1], diff[:, 0])
    align = np.degrees(angle_diff(line, ang[ii]))
    ok = (dtheta <= config.angle_max_deg + 1e-9) & (align >= config.align_min_deg) & (dist <= d_max)
    if config.opening_fits_gripper:  # the optimised contacts too (edges not quite parallel)
        ok &= np.linalg.norm(p2 - p1, axis=1) <= d_max
    # the threshold level at which each pair first qualifies (moving threshold)
    level = np.ceil(np.maximum(dtheta - config.angle_start_deg, 0.0) / config.angle_step_deg - 1e-9)
    idx = np.nonzero(ok)[0]
    idx = idx[np.lexsort((jj[idx], ii[idx], level[idx]))]
    thresholds = config.angle_start_deg + level[idx] * config.angle_step_deg
    return [(p1[k], p2[k], float(t)) for k, t in zip(idx, thresholds)]


def optimise_contacts(c_i, ang_i, len_i, c_j, ang_j, len_j):
    """Fig. 9 for arrays of edge pairs: project the shorter edge's centre onto the longer edge.

    The line through the shorter edge's centre, perpendicular to it, meets the line of the
    longer edge at K (kept within the longer edge's length); the contacts are the shorter
    edge's centre and K.

    Args:
        c_i, c_j: ``(P, 2)`` edge centres; ``ang_i, ang_j``: ``(P,)`` edge angles (rad);
        ``len_i, len_j``: ``(P,)`` edge lengths.

    Returns:
        ``(p1, p2)``, each ``(P, 2)``: shorter edge's centre and K.
    """
    swap = len_i > len_j
    a = np.where(swap[:, None], c_j, c_i)
    b = np.where(swap[:, None], c_i, c_j)
    ang_a = np.where(swap, ang_j, ang_i)
    ang_b = np.where(swap, ang_i, ang_j)
    len_b = np.where(swap, len_i, len_j)
    na = np.column_stack([-np.sin(ang_a), np.cos(ang_a)])
    ub = np.column_stack([np.cos(ang_b), np.sin(ang_b)])
    # solve a + s na = b + r ub for r (Cramer's rule); parallel lines keep K = b
    d = b - a
    det = na[:, 0] * -ub[:, 1] - (-ub[:, 0]) * na[:, 1]
    r = (na[:, 0] * d[:, 1] - na[:, 1] * d[:, 0]) / np.where(np.abs(det) < 1e-9, 1.0, det)
    r = np.where(np.abs(det) < 1e-9, 0.0, r)
    r = np.clip(r, -len_b / 2.0, len_b / 2.0)
    return a, b + r[:, None] * ub


def _inward_normal(shape: common.MaskShape, edge: OrientedBox, centroid) -> np.ndarray:
    """The edge normal pointing into the object (mask test beside the centre, else centroid side)."""
    c = np.array([edge.cx, edge.cy])
    n = _perp(edge.angle_rad)
    probe = max(2.0, edge.h / 2.0 + 1.0)
    ins = common.inside(shape.mask, np.stack([c + probe * n, c - probe * n]))
    if ins[0] != ins[1]:
        return n if ins[0] else -n
    return n if np.dot(n, np.asarray(centroid) - c) >= 0 else -n


def _longest_edge_projection(edges, shape, centroid, d_max: float) -> list[tuple]:
    """Alg. 2 lines 24-31 / eq. 10: edge midpoint projected across to the far perimeter."""
    out = []
    for e in sorted(edges, key=lambda x: -x.w):
        c = np.array([e.cx, e.cy])
        n = _inward_normal(shape, e, centroid)
        k = common.ray_first_exit(shape, c - 2.0 * n, n)
        if k is None:
            continue
        if np.linalg.norm(k - c) <= d_max:
            out.append((c, k))
    return out


def _single_edge(edge: OrientedBox, shape) -> tuple[np.ndarray, np.ndarray]:
    """Alg. 3 line 2: grasp at the edge's position, closing across its orientation."""
    c = np.array([edge.cx, edge.cy])
    n = _perp(edge.angle_rad)
    if shape is not None:
        ext = common.line_extents(shape, c, n[None])[0]
        if np.all(np.isfinite(ext)):
            return c + ext[0] * n, c + ext[1] * n
    half = max(edge.h, 1.0) / 2.0
    return c - half * n, c + half * n


def _fits(pair, d_max: float, config: FeaturesConfig) -> bool:
    """The pair's contacts within ``d_max`` (always, without ``opening_fits_gripper``: the
    paper's single-edge grasp of a stick has no reach test)."""
    return not config.opening_fits_gripper or float(np.linalg.norm(pair[1] - pair[0])) <= d_max


def _wide_enough(shape, config: FeaturesConfig, info: dict) -> Callable[[tuple], bool]:
    """``test(pair) -> bool``: the pair's contacts are at least ``config.min_width_frac`` of the
    object's thickest part apart (:func:`toolkit.planners.common.thickness_px`), not a strap or
    a cord beside a body. Counts the pairs it refuses in ``info["thin_pairs"]``."""
    def test(pair) -> bool:
        if config.min_width_frac <= 0:
            return True
        opening = float(np.linalg.norm(np.asarray(pair[1], float) - np.asarray(pair[0], float)))
        ok = common.at_least_thickness_share(shape, opening, config.min_width_frac)
        if not ok:
            info["thin_pairs"] = info.get("thin_pairs", 0) + 1
        return ok
    return test


def _rotational_search(shape, centroid, tests: dict, config: FeaturesConfig, d_max: float,
                       holed: bool | None = None, margin_px: float = 0.0, jaw_px: float = 0.0):
    """Alg. 3 lines 3-10 / eq. 11: shortest chord through the centroid avoiding corner boxes.

    ``tests`` (:func:`_chord_tests`) are what the chords must keep clear of, in order, each
    while some chord is left: the corner boxes, then the obstacles (feature boxes off the
    planning mask, a handle left out by the top face), then the appendages' mask (the handle
    found in the mask), which the jaws' plates (``jaw_px`` long, across the chord, half of
    ``margin_px`` beyond each end, where the grasp's opening puts them) must avoid.

    Returns:
        ``(pairs best first, info)``; info says whether corners had to be ignored.
    """
    step = math.radians(config.rotation_step_deg)
    theta = np.arange(0.0, math.pi - 1e-9, step)
    u = np.column_stack([np.cos(theta), np.sin(theta)])
    if holed is None:
        holed = common.hole_area_px(shape) >= config.hole_min_px
    if holed:  # the jaws close on one piece of a holed object: runs through its middle
        centroid = common.piece_middle(shape, centroid)
    ext = common.line_extents(shape, centroid, u, run=holed)
    valid = np.all(np.isfinite(ext), axis=1)
    a = centroid[None] + ext[:, :1] * u
    b = centroid[None] + ext[:, 1:] * u
    length = ext[:, 1] - ext[:, 0]
    info: dict[str, Any] = {"n_lines": int(len(theta)), "holed": bool(holed)}
    # the corners first, then the parts off the face (features, then the appendages), each while some chord is left
    for key, test in tests.items():
        hit = test(a, b, u)
        if np.any(valid & ~hit):
            info[f"discarded_by_{key}"] = int(np.sum(valid & hit))
            valid &= ~hit
        else:
            info[f"{key}_unavoidable"] = True
    reach = valid & (length <= d_max)
    if reach.any() and config.jaws_on_object_max < 1.0 and jaw_px > 0:
        on = common.jaw_plates_on_mask(a[reach], b[reach], u[reach], shape.mask, jaw_px, margin_px)
        if np.all(on > config.jaws_on_object_max):
            # every chord through the centroid sets a jaw down on the object (the centroid lies on
            # a bridge between two parts, a goggles' lenses): chords through each half's centroid
            halves = _through_halves(shape, centroid, u, tests, d_max, jaw_px, margin_px,
                                     config.jaws_on_object_max)
            info["jaws_on_object"] = int(reach.sum())
            if halves:
                info["through_halves"] = len(halves)
                return halves, info
    if not reach.any():
        info["shortest_chord_px"] = float(np.nanmin(np.where(valid, length, np.nan))) if valid.any() else None
        if valid.any():  # Alg. 3 line 9 keeps the shortest chord; the caller flags it
            k = int(np.nanargmin(np.where(valid, length, np.nan)))
            info["shortest_chord"] = (a[k], b[k])
        return [], info
    idx = np.nonzero(reach)[0]
    idx = idx[np.argsort(length[idx], kind="stable")]
    return [(a[k], b[k]) for k in idx], info


def _through_halves(shape, centroid, u, tests: dict, d_max: float, jaw_px: float, margin_px: float,
                    on_max: float) -> list[tuple]:
    """Chords through the centroids of the mask's two halves (cut across its major axis at
    ``centroid``, the search's point), each the centroid of the half's thick core
    (:func:`toolkit.planners.common.thick_core`: a goggles' lens without the strap and bridge
    beside it, whose pixels pulled the half's centroid off the lens and made its shortest chord
    oblique; the half's mask where its core has under 20 pixels, a smaller lens) and moved onto
    the mask when it falls in a hole; each chord the run of the mask
    through that point (one part, not across a gap),
    within ``d_max``, clear of the search's ``tests`` and with at most ``on_max`` of a jaw
    plate on the mask; shortest first over both halves."""
    major, _ = common.principal_axes(shape)

    def halves(mask: np.ndarray) -> list[np.ndarray]:
        ys, xs = np.nonzero(mask)
        pts = np.column_stack([xs + 0.5, ys + 0.5])
        side = (pts - centroid) @ major
        return [pts[side < 0], pts[side > 0]]

    out = []
    # each half's thick core (a lens without its strap), or its mask where it has none
    for core, whole in zip(halves(common.thick_core(shape)), halves(shape.mask)):
        pts = core if len(core) >= 20 else whole
        if len(pts) < 20:
            continue
        c = common.nearest_inside(shape, pts.mean(axis=0))  # a lens's hole: onto its frame
        ext = common.line_extents(shape, c, u, run=True)
        ok = np.all(np.isfinite(ext), axis=1) & (ext[:, 1] - ext[:, 0] <= d_max)
        if not ok.any():
            continue
        a = c[None] + ext[:, :1] * u
        b = c[None] + ext[:, 1:] * u
        for test in tests.values():
            ok &= ~test(a, b, u)
        ok &= common.jaw_plates_on_mask(a, b, u, shape.mask, jaw_px, margin_px) <= on_max
        out += [(float(ext[k, 1] - ext[k, 0]), a[k], b[k]) for k in np.nonzero(ok)[0]]
    out.sort(key=lambda t: t[0])
    return [(p0, p1) for _, p0, p1 in out]


def _chord_tests(corner_boxes: np.ndarray | None, obstacle_boxes: np.ndarray | None, jaw_px: float,
                 margin_px: float, appendages: np.ndarray | None = None,
                 on_max: float = common.APPENDAGE_PLATE_MAX) -> dict[str, Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]]:
    """What the rotational search keeps its chords clear of, by name (``corners``: the chord
    crosses a corner box; ``obstacles``: a jaw plate meets an obstacle box,
    :func:`common.jaw_plates_hit`; ``appendages``: more than ``on_max`` of a jaw plate lies on
    the ``(H, W)`` bool appendage mask, :func:`common.jaw_plates_on_mask`), each
    ``test(a (N, 2), b (N, 2), u (N, 2)) -> (N,) bool``; the ones with nothing to test are
    left out."""
    tests = {}
    if corner_boxes is not None and len(corner_boxes):
        tests["corners"] = lambda a, b, u: common.segments_hit_boxes(a, b, corner_boxes).any(axis=1)
    if obstacle_boxes is not None and len(obstacle_boxes):
        tests["obstacles"] = lambda a, b, u: common.jaw_plates_hit(a, b, u, obstacle_boxes, jaw_px, margin_px)
    if appendages is not None and appendages.any():
        tests["appendages"] = lambda a, b, u: common.jaw_plates_on_mask(a, b, u, appendages, jaw_px, margin_px) > on_max
    return tests


def _square(shape, pair, branch: str, cfg: FeaturesConfig, d_max: float, jaw_px: float,
            holed: bool = False, tests: dict | None = None) -> tuple:
    """The pair turned square to the sides it meets (:func:`common.square_to_sides`), kept as it
    was when the turned chord exceeds ``d_max``. The rotational search's chords are turned with
    ``square_rotational`` or on a holed object (a piece's chord, not Alg. 3's outer one), and kept
    as found when the turned chord fails one of the search's ``tests`` (:func:`_chord_tests`: a
    corner box crossed, an obstacle met) that the found chord passed."""
    if cfg.square_max_deg <= 0 or (branch == "rotational_search" and not (cfg.square_rotational or holed)):
        return pair
    # chords over d_max are not kept, so the runs need reach only d_max / 2 each way (+ slack);
    # (the outline fit then refines the 3-degree search)
    q0, q1, _ = common.square_to_sides(shape, pair[0], pair[1], math.radians(cfg.square_max_deg),
                                       jaw_px, step_rad=math.radians(3.0), reach_px=0.5 * d_max + 2.0)
    if float(np.linalg.norm(q1 - q0)) > d_max + 1e-9:
        return pair
    if branch == "rotational_search" and tests:
        a = np.array([np.asarray(pair[0], float), q0])
        b = np.array([np.asarray(pair[1], float), q1])
        u = (b - a) / np.maximum(np.linalg.norm(b - a, axis=1, keepdims=True), 1e-9)
        for test in tests.values():
            found, turned = test(a, b, u)
            if turned and not found:
                return pair
    return q0, q1


# --------------------------------------------------------------------------------------------
# the core


def plan_features(mask: np.ndarray | None, features: list[OrientedBox],
                  config: FeaturesConfig | None = None,
                  image_wh: tuple[int, int] | None = None, focal_px: float | None = None,
                  features_from_mask: bool = False, distance_m: float | None = None,
                  obstacles: Sequence[OrientedBox] = (), appendages: np.ndarray | None = None) -> PlanResult:
    """Plan grasps from an object mask and edge/corner features (the paper's Alg. 1-3).

    Args:
        mask: ``(H, W)`` bool object mask, or None / empty when segmentation failed.
        features: oriented ``edge`` / ``corner`` boxes in pixels.
        config: planner options (defaults if None).
        image_wh: image (width, height) for eq. 14; defaults to the mask's, else 640 x 480.
        focal_px: the camera's focal length (eqs. 9, 15); default :func:`focal_length_px`.
        features_from_mask: the features were extracted from ``mask`` itself (the ``labeller``
            source), so the representativeness test cannot find poor detections: it is recorded
            and not acted on (a low area ratio only says the outline has few straight edges).
        distance_m: d of eqs. 9 and 15, the camera's distance to the object in metres (default
            ``config.camera_distance_m``).
        obstacles: edge / corner boxes of the object off ``mask`` (``face_obstacles``): the
            rotational search's jaws avoid them as well as ``features``' corners.
        appendages: ``(H, W)`` bool, the object's appendages off its top face
            (``appendage_obstacles``, :func:`toolkit.planners.common.appendages_mask`): the
            rotational search's chords whose jaw plates land on them (more than
            :data:`toolkit.planners.common.APPENDAGE_PLATE_MAX` of a plate) are discarded after the obstacles', while
            some chord is left.

    Returns:
        A :class:`PlanResult` with ranked grasps and per-grasp extras ``contacts``, ``branch``,
        ``pose_cm``; empty grasps with ``reason`` when nothing is graspable.
    """
    cfg = config or FeaturesConfig()
    if image_wh is None:
        image_wh = (int(mask.shape[1]), int(mask.shape[0])) if mask is not None else (640, 480)
    edges, corners = _split_features(features, cfg)
    focal = focal_px if focal_px is not None else focal_length_px(cfg, image_wh)
    dist = cfg.camera_distance_m if distance_m is None else float(distance_m)
    gpx = gripper_px(cfg, focal, dist)
    dmax = gpx["contact_max_px"]  # every branch's reach test (eq. 9's d_max, less the margin)
    info: dict[str, Any] = {"n_edges": len(edges), "n_corners": len(corners), "distance_m": dist, **gpx}

    # Alg. 1: abstract shape vs segmented shape
    shape = common.mask_shape(mask, cfg.min_mask_area_px) if mask is not None else None
    abstract = abstract_shape(edges + corners, cfg.concave_ratio)
    if abstract is not None:
        info["abstract_area_px"] = abstract.area_px
        info["abstract_centroid"] = abstract.centroid.tolist()
    representative = True
    if shape is not None:
        centroid = shape.centroid
        info["centroid_source"] = "segmentation"
        if abstract is not None:
            ratio = abstract.area_px / shape.area_px
            off = float(np.linalg.norm(abstract.centroid - shape.centroid))
            representative = bool(cfg.area_ratio_ok[0] <= ratio <= cfg.area_ratio_ok[1]
                                  and off <= cfg.centroid_offset_ok * math.sqrt(shape.area_px))
            info["shape"] = {"area_ratio": ratio, "centroid_offset_px": off,
                             "features_representative": representative}
        if cfg.unrepresentative == "labeller" and not features_from_mask and (abstract is None or not representative):
            # the detections do not outline the segmented object (or are too few to test): the
            # labeller's features of the mask stand in for them
            result = plan_features(mask, detect_features("labeller", mask, None), cfg, image_wh, focal,
                                   features_from_mask=True, distance_m=dist, obstacles=obstacles, appendages=appendages)
            model_info = {k: info[k] for k in ("n_edges", "n_corners", "shape") if k in info}
            result.info.update(model_features=model_info, fallback="labeller")
            for extra in result.extras:
                extra["fallback"] = "labeller"
            return result
    elif abstract is not None:
        import cv2

        w, h = image_wh
        raster = np.zeros((h, w), np.uint8)
        cv2.fillPoly(raster, [np.round(abstract.polygon - 0.5).astype(np.int32)], 1)
        shape = common.mask_shape(raster.astype(bool), 1.0)
        centroid = abstract.centroid
        info["centroid_source"] = "abstract_shape"
    else:
        return PlanResult([], [], reason="segmentation failed and fewer than 3 features for an "
                          "abstract shape", info=info)
    if shape is None:
        return PlanResult([], [], reason="no object area", info=info)
    info["area_px"] = shape.area_px
    holed = common.hole_area_px(shape) >= cfg.hole_min_px
    info["centroid"] = [float(centroid[0]), float(centroid[1])]
    info["perimeter_centroid"] = [float(v) for v in shape.perimeter_centroid]
    if len(obstacles):
        info["face_obstacles"] = len(obstacles)
    # what the rotational search's chords keep clear of, and its squared chords too
    # (built when first needed: most scenes never search)
    tests = functools.cache(lambda: _chord_tests(boxes_corners(corners), boxes_corners(obstacles),
                                                 gpx["jaw_px"], gpx["margin_px"], appendages))
    if appendages is not None:
        info["appendages_px"] = int(np.count_nonzero(appendages))

    def rotational_search():
        return _rotational_search(shape, centroid, tests(), cfg, dmax, holed, gpx["margin_px"], gpx["jaw_px"])

    # (branch, contacts) candidates, best first
    ranked: list[tuple[str, tuple]] = []
    rotational_first = (not representative and cfg.unrepresentative == "rotational"
                        and not features_from_mask)
    rinfo: dict[str, Any] | None = None
    if rotational_first:
        pairs, rinfo = rotational_search()
        ranked += [("rotational_search", p) for p in pairs]
        info["rotational"] = rinfo
    branch, pairs = None, []
    wide = _wide_enough(shape, cfg, info)
    parallel = [t for t in _parallel_pairs(edges, centroid, cfg, dmax) if wide(t)]
    if parallel:
        branch = "parallel_edges"
        pairs = [(p1, p2) for p1, p2, _ in parallel]
        info["parallel_threshold_deg"] = parallel[0][2]
    elif (len(edges) == 1 and shape.area_px <= cfg.small_area_px
          and _fits(single := _single_edge(edges[0], shape), dmax, cfg) and wide(single)):
        branch, pairs = "single_edge", [single]
    elif edges:
        pairs = [p for p in _longest_edge_projection(edges, shape, centroid, dmax) if wide(p)]
        branch = "longest_edge_projection" if pairs else None
    # rotational first: its best chord leads, the edge branches' grasps follow, then its others
    ranked[1:1] = [(branch, p) for p in pairs]
    if not ranked and (not edges or cfg.rotational_fallback):
        pairs, rinfo = rotational_search()
        info["rotational"] = rinfo
        ranked += [("rotational_search", p) for p in pairs]
    if not ranked and rinfo is None:
        rinfo = rotational_search()[1]
    exceeds = not ranked
    if exceeds:
        chord = (rinfo or {}).pop("shortest_chord", None)
        if chord is None:
            return PlanResult([], [], reason=f"no grasp within the gripper's reach (contacts at "
                              f"most {dmax:.1f} px apart) and no chord through the centroid", info=info)
        ranked = [("rotational_search", chord)]
        info["exceeds_reach"] = True
    elif rinfo is not None:
        rinfo.pop("shortest_chord", None)

    if ranked and holed:
        # a holed object (a strap loop): the jaws close on one piece, not across the hole
        one_piece = [(br, p) for br, p in ranked if not common.crosses_hole(shape, p[0], p[1])]
        info["pairs_across_hole"] = len(ranked) - len(one_piece)
        ranked = one_piece
        if not ranked:
            pairs, rinfo = rotational_search()
            info["rotational"] = rinfo
            ranked = [("rotational_search", p) for p in pairs]
            if not ranked:
                chord = rinfo.pop("shortest_chord", None)
                if chord is None:
                    return PlanResult([], [], reason="no one-piece grasp on the holed object", info=info)
                ranked, exceeds = [("rotational_search", chord)], True
                info["exceeds_reach"] = True
    ranked = [(br, _square(shape, pair, br, cfg, dmax, gpx["jaw_px"], holed,
                           tests() if br == "rotational_search" else None))
              for br, pair in ranked[: cfg.max_grasps]]
    grasps, extras = [], []
    for rank, (br, (p1, p2)) in enumerate(ranked[: cfg.max_grasps]):
        score = 1.0 / (1.0 + rank) * (cfg.exceeds_reach_score if exceeds else 1.0)
        g = Grasp2D.from_contacts(p1, p2, height=gpx["jaw_px"], margin_px=gpx["margin_px"], score=score)
        grasps.append(g)
        extras.append({"contacts": [[float(p1[0]), float(p1[1])], [float(p2[0]), float(p2[1])]],
                       "branch": br, "exceeds_reach": exceeds,
                       "pose_cm": pose_cm(p1, p2, image_wh, focal, dist)})
    info["branch"] = ranked[0][0]
    return PlanResult(grasps, extras, info=info)


# --------------------------------------------------------------------------------------------
# feature sources and the per-scene pipeline


def detect_features(source: str, mask: np.ndarray | None, rgb: np.ndarray | None,
                    conf: float | None = None) -> list[OrientedBox]:
    """Edge/corner boxes from ``labeller`` (geometric, from the mask) or ``model:PATH`` (at
    confidence ``conf``; None: the model's validated threshold, :func:`common.model_conf`)."""
    path = common.parse_model_source(source, ("model",))
    if path is not None:
        if rgb is None:
            raise UserError("model source needs the scene's RGB image")
        predictor = common.load_predictor(path)
        return list(predictor.predict(rgb, conf=common.model_conf(predictor, conf)))
    if source != "labeller":
        raise UserError(f"unknown feature source {source!r}; valid: labeller, model:PATH")
    if mask is None or not np.any(mask):
        return []
    import importlib

    edges_mod = importlib.import_module("toolkit.labels.edges")
    return list(edges_mod.extract_features(np.asarray(mask, dtype=bool)))


class FeaturesPlanner:
    """Registry entry ``features``: segmentation + feature source + :func:`plan_features`."""

    name: ClassVar[str] = "features"
    Config = FeaturesConfig

    def plan_scene(self, scene, config: FeaturesConfig | None = None) -> PlanResult:
        """Plan one Cornell-layout scene; timing per stage (segmentation, detection, planning)."""
        cfg = config or FeaturesConfig()
        timing: dict[str, float] = {}
        t0 = time.perf_counter()
        rgb = common.scene_rgb(scene)
        mask, seg_source, seg_info = common.planner_object_mask(scene)
        from toolkit.data import scene_camera

        camera, cam_source = scene_camera(scene, (rgb.shape[1], rgb.shape[0]))
        focal = cfg.focal_px if cfg.focal_px is not None else camera.fx
        mask_info, height_m, obstacles, appendages = {}, None, [], None
        if (cfg.top_face or cfg.flat_parts or cfg.distance_from_depth) and mask is not None and mask.any():
            depth_fn = getattr(scene, "depth_or_derived", None) or getattr(scene, "depth", None)
            depth = depth_fn() if callable(depth_fn) else None
            whole = mask
            mask, height_m, mask_info, appendages = common.planning_parts(
                depth, mask, cfg, focal / cfg.camera_distance_m, appendages=cfg.appendage_obstacles)
            if cfg.face_obstacles and mask_info.get("top_face", {}).get("cut"):
                obstacles = common.off_mask_features(whole, mask)
        t1 = time.perf_counter()
        timing["segmentation"] = (t1 - t0) * 1e3
        features = detect_features(cfg.source, mask, rgb, cfg.conf)
        t2 = time.perf_counter()
        timing["detection"] = (t2 - t1) * 1e3
        distance = (common.object_distance_m(cfg.camera_distance_m, height_m) if cfg.distance_from_depth
                    else cfg.camera_distance_m)
        result = plan_features(mask, features, cfg, image_wh=(rgb.shape[1], rgb.shape[0]), focal_px=focal,
                               features_from_mask=cfg.source == "labeller", distance_m=distance,
                               obstacles=obstacles, appendages=appendages)
        timing["planning"] = (time.perf_counter() - t2) * 1e3
        info = dict(result.info, segmentation=seg_source, source=cfg.source,
                    focal_px=focal, focal_source="config" if cfg.focal_px is not None else cam_source)
        info.update(mask_info)
        if seg_info.get("error"):
            info["segmentation_error"] = seg_info["error"]
        return PlanResult(result.grasps, result.extras, result.reason, timing, info)
