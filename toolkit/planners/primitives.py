"""Shape-primitive grasp planner (Jain & Argall, ICRA 2016, Section IV).

Per object cluster:

1. **Primitive selection** (IV-A). Surface variation ``sigma = l0 / (l0 + l1 + l2)`` of each
   point's neighbourhood; the points in the upper quartile of ``sigma`` (edges) are left out and
   ``Delta = M* / M`` is the share of the rest with ``sigma <= delta`` (``delta = 0.01``).
   Table I: sphere ``Delta <= 0.10``, cylinder ``<= 0.40``, box above.
   The neighbourhood is a sphere of radius ``neighbourhood_scale x 2 x`` (the cluster's middle
   principal standard deviation), clipped to ``[radius_min_m, radius_max_m]``, on a voxel grid of
   a sixth of it: the paper's fixed ``N`` neighbours assume one sensor at one distance, and a
   size-relative neighbourhood keeps ``Delta`` comparable across object sizes and densities.
   The voxelised points are smoothed first (first-order moving least squares, ``smooth_k``
   neighbours), the paper's MLS preprocessing: without it sensor noise makes flat faces look
   curved. Two documented additions, both settled by the RANSAC fits of step 2:

   * Table I says sphere, but the cylinder fit explains clearly more points than the sphere fit
     (``sphere_vs_cylinder_margin``) or the view is elongated (ratio of the two largest
     principal standard deviations above ``sphere_max_elongation``; a sphere's view is round):
     cylinder. A lying or side-on cylinder shows no flat cap, so its ``Delta`` is a sphere's.
   * Table I says box with ``Delta <= box_recheck_max_delta``, and a cylinder no wider than the
     object explains at least ``cylinder_min_share`` of the points: cylinder. An upright
     cylinder seen from above shows a large flat cap, which pushes ``Delta`` just past 0.40.

   ``primitive_table1`` in the result keeps Table I's own answer.
2. **Model fit** (IV-B): RANSAC hypotheses refined by linear least squares (planes) and
   Levenberg-Marquardt (``scipy.optimize.least_squares(method="lm")``; cylinders and spheres).
   Boxes are decomposed into RANSAC planes until fewer than 10 % of the points remain.
3. **Grasps** (Tables II-IV) in semantic groups, one grasp per group. The paper's base frame is
   built from the scene: ``z`` = up (the table normal; without a table the object's principal
   axis nearest the camera's ``-y``, see :func:`toolkit.pointcloud.object_up`), ``y`` = the
   horizontal direction towards the camera (the front, the side the cloud shows), ``x = y x z``.
   A grasp's pose has x = closing direction, z = approach direction and its translation between
   the jaws (the paper's ``g'_p``); ``approach_point`` is the paper's ``g_p``. The jaw contacts
   are measured on the cloud (the extreme points along the closing line), the opening is their
   separation plus the gripper's clearance, and grasps outside the gripper's limits are dropped.

   * sphere: Side (``g_p = s_c + s_r y``, closing x) and Top (``g_p = s_c + s_r z``, closing x).
   * cylinder upright, no protrusion: Side (``c_c + c_r y``, closing x) and Top
     (``c_c + c_h/2 z``, closing x); lying: Top only (``c_c + c_r z``, closing ``c_perp``, the
     horizontal normal of the axis); upright with a protrusion (handle; clusters of points off
     the fitted surface): Side on the opposite side (``c_c + c_r c_pr``, closing ``c_perp_pr``)
     and a Top grasp closing along ``c_perp_pr`` (clear of the handle); radius above half the
     gripper opening ``Omega``: Pinch (``c_c + c_r y + c_h/2 z``, closing y) instead.
   * box: plane components with normals along z give Top grasps, those with horizontal normals
     (along the major horizontal eigenvector or its perpendicular) Side grasps; ``g_p = p_c``,
     closing along the box's narrow horizontal axis ``v0`` (Table IV), approach ``-n_p``.

Scores (the paper picks among candidates by the user's teleoperation, so it has no score):
``view_score`` (1 when the gripper approaches along the camera's line of sight) times the
share of the gripper's range left unused, so visible, comfortable grasps rank first.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from toolkit import pointcloud as pc
from toolkit.config import num
from toolkit.planners.common3d import (
    CloudPlannerBase,
    GripperLimits,
    ObjectGrasp,
    ObjectPlan,
    cornell_scene_segment,
    grasp_from_contacts,
    perpendicular,
    unit,
    view_score,
)

__all__ = ["PrimitivesPlanner", "PrimitivesConfig", "classify_primitive", "surface_variation_share",
           "fit_sphere", "fit_cylinder", "decompose_planes", "find_protrusions"]


# --------------------------------------------------------------------------------------------
# configuration


@dataclass(frozen=True)
class ClassifyConfig:
    """Primitive selection (Sec. IV-A, Table I)."""

    flat_threshold: float = num(0.01, 0.0, 1.0)  # delta
    sphere_max: float = num(0.10, 0.0, 10.0)
    cylinder_max: float = num(0.40, 0.0, 10.0)
    exclude_upper_quartile: bool = True
    neighbourhood_scale: float = num(0.7, 0.01, 10.0)
    radius_min_m: float = num(0.01, 0.0, 10.0)
    radius_max_m: float = num(0.05, 0.0, 10.0)
    max_neighbours: int = num(150, 1, 100_000)
    smooth_k: int = num(10, 1, 10000)
    sphere_vs_cylinder_margin: float = num(0.10, 0.0, 10.0)
    sphere_max_elongation: float = num(1.6, 1.0, 100.0)
    box_recheck_max_delta: float = num(0.60, 0.0, 10.0)
    cylinder_min_share: float = num(0.55, 0.0, 1.0)
    # a lying cylinder stands 2 r tall: a lying fit whose radius exceeds this times the object's
    # height is the curved face of a flat object (a remote, a shoe), taken as a box; 0.5 would
    # be exact, 1.0 leaves a partial view's slack (geometry, not tuned)
    lying_max_radius_to_height: float = num(1.0, 0.1, 10.0)


@dataclass(frozen=True)
class FitConfig:
    """RANSAC + refinement."""

    iterations: int = num(200, 1, 100_000)
    inlier_m: float = num(0.004, 0.0001, 1.0)
    max_refine_points: int = num(1500, 3, 10_000_000)
    normal_k: int = num(20, 3, 1000)
    seed: int = num(0, 0, None)


@dataclass(frozen=True)
class BoxConfig:
    """Box decomposition into planes (Sec. IV-B3)."""

    remaining_fraction: float = num(0.10, 0.0, 1.0)  # rho
    plane_threshold_m: float = num(0.005, 0.0001, 1.0)
    max_planes: int = num(6, 1, 100)
    min_plane_fraction: float = num(0.03, 0.0, 1.0)
    axis_tolerance_deg: float = num(30.0, 0.0, 90.0)


@dataclass(frozen=True)
class ProtrusionConfig:
    """Clusters of points off a cylinder's surface (handles)."""

    min_offset_m: float = num(0.006, 0.0, 1.0)
    cluster_tolerance_m: float = num(0.012, 0.0001, 1.0)
    min_points: int = num(15, 1, 10_000_000)
    min_fraction: float = num(0.01, 0.0, 1.0)
    axial_margin_m: float = num(0.01, 0.0, 1.0)


def _default_gripper() -> GripperLimits:
    # Omega: the paper's MICO gripper opening is not stated (Sec. V names the robot only), so
    # the default is the aperture both point-cloud planners share, the cutting-plane paper's
    # Barrett hand (0.335 m), the envelope real objects are checked in: a 16 x 24 x 8 cm box on
    # a floor (pointclouds/pcl/floor_laptop_box.pcd) has no grasp narrower than 16 cm. For the
    # paper's Table III pinch rule with a MICO-sized hand set --set gripper.max_width_m=0.15
    # (bowls about 17 cm across then get pinch grasps).
    return GripperLimits(min_width_m=0.0, max_width_m=0.335)


@dataclass(frozen=True)
class PrimitivesConfig:
    """Settings of the ``primitives`` planner (metres, degrees).

    Attributes:
        cloud_segment: segmentation of ``--cloud`` files (table ``auto``: segmented object clouds work).
        scene_segment: segmentation of Cornell-layout scenes (a table is required).
        scene_source: ``cloud`` (the ``.txt`` cloud when present, else depth) or ``depth``.
        scene_camera: the Cornell camera behind ``d.tiff`` (:mod:`toolkit.cornell.camera`):
            ``auto`` (the root's ``cornell_camera.json`` from ``grasptk calibrate``, else the
            nominal approximation), ``nominal``, or a calibration file.
        scene_opening_scale, scene_jaw: how a grasp is drawn as a Cornell rectangle
            (:func:`toolkit.planners.common3d.project_grasp`): the opening is the contacts'
            separation times ``scene_opening_scale`` plus the clearance; the jaw is the
            gripper's (``gripper``) or half the opening (``half_opening``, the reference
            metric's convention).
        scene_max_objects: clusters planned per Cornell scene (largest first).
        scene_objects: which points of a Cornell scene are the object: ``mask`` (the scene's
            image mask on a table plane fitted around it, :func:`~toolkit.planners.common3d.mask_object`;
            the cloud's clusters when the scene has no usable mask) or ``cloud`` (the clusters
            of ``scene_segment``).
        scene_mask_noise_k, scene_mask_min_height_m: with ``mask``, a point counts when higher
            above the table than ``max(k * sigma, floor)``, ``sigma`` the table's noise.
        gripper: opening limits; ``max_width_m`` is the paper's Omega.
        max_grasps: grasps kept per object.
        upright_max_angle_deg: a cylinder is upright when its axis is this close to up.
        finger_depth_m: how far below a rim or top face the jaws close.
        pinch_window_m: radius around the pinch point searched for the wall's two sides.
    """

    cloud_segment: pc.CloudSegmentConfig = field(default_factory=pc.CloudSegmentConfig)
    scene_segment: pc.CloudSegmentConfig = field(default_factory=cornell_scene_segment)
    scene_source: str = "cloud"
    scene_camera: str = "auto"
    # how grasps are drawn as Cornell rectangles (scales 1.0-2.5 x both jaws): chosen by
    # object-wise nested CV on the 30-scene Cornell sample (calibrated camera, mask objects)
    # jointly with synthetic sets (grasptk synth seeds 2027 and 2028: 30 scenes of the default
    # classes and 20 of configs/synth-hard.yaml each), each candidate judged by the mean of its
    # accuracy on the sample's training folds and on each synthetic set
    # (scripts/tune_cornell_drawing.py --synth; the same choice with seed 2027 alone)
    scene_opening_scale: float = num(1.6, 0.1, 10.0)
    scene_jaw: str = "half_opening"
    scene_pick: str = "central"
    scene_max_objects: int = num(1, 1, 1000)
    # which points of a Cornell scene are the object: "mask" (the registered images' object
    # mask, toolkit.segment.segment_image_mask, on a table plane fitted around it: flat objects
    # are found) or "cloud" (the clusters of scene_segment); common3d.mask_object
    scene_objects: str = "mask"
    # the mask's points count when higher above that table than max(k * its noise, floor):
    # 3 sigma (the table noise measured on a ring around the mask), not tuned
    scene_mask_noise_k: float = num(3.0, 0.0, 20.0)
    scene_mask_min_height_m: float = num(0.001, 0.0, 0.05)
    gripper: GripperLimits = field(default_factory=_default_gripper)
    max_grasps: int = num(8, 1, 1000)
    classify: ClassifyConfig = field(default_factory=ClassifyConfig)
    fit: FitConfig = field(default_factory=FitConfig)
    box: BoxConfig = field(default_factory=BoxConfig)
    protrusion: ProtrusionConfig = field(default_factory=ProtrusionConfig)
    upright_max_angle_deg: float = num(45.0, 0.0, 90.0)
    finger_depth_m: float = num(0.02, 0.0, 1.0)
    pinch_window_m: float = num(0.015, 0.0001, 1.0)


# --------------------------------------------------------------------------------------------
# primitive selection


@dataclass(frozen=True)
class SurfaceStats:
    """Per-object surface analysis on the voxelised cloud.

    Attributes:
        points_m: ``(V, 3)`` voxel centroids the analysis ran on.
        curvature: ``(V,)`` surface variation.
        normals: ``(V, 3)`` unit normals (towards the viewpoint).
        delta: the flat-point share ``M* / M``.
        radius_m: neighbourhood radius used.
    """

    points_m: np.ndarray
    curvature: np.ndarray
    normals: np.ndarray
    delta: float
    radius_m: float


def flat_share(curvature: np.ndarray, flat_threshold: float, exclude_upper_quartile: bool) -> float:
    """``Delta = M* / M``: share of points with ``sigma <= flat_threshold``, the upper quartile of
    ``sigma`` (edges) left out when asked."""
    c = np.asarray(curvature, dtype=np.float64)
    if len(c) == 0:
        return 0.0
    if exclude_upper_quartile:
        c = c[c <= np.quantile(c, 0.75)]
    return float(np.mean(c <= flat_threshold))


def surface_variation_share(points_m: np.ndarray, cfg: ClassifyConfig,
                            viewpoint_m=None) -> SurfaceStats:
    """Voxelise an object, compute per-point surface variation and the flat share ``Delta``."""
    _, ev, _ = pc.pca(points_m)
    radius = float(np.clip(cfg.neighbourhood_scale * 2.0 * math.sqrt(ev[1]), cfg.radius_min_m,
                           cfg.radius_max_m))
    _, q = pc.voxel_grid(points_m, radius / 6.0)
    if cfg.smooth_k > 0:  # the paper's MLS smoothing of the cluster (first order)
        q = pc.smooth_points(q, k=cfg.smooth_k)
    normals, curv = pc.normals_and_curvature(q, k=cfg.max_neighbours, radius_m=radius,
                                             viewpoint_m=viewpoint_m)
    return SurfaceStats(q, curv, normals, flat_share(curv, cfg.flat_threshold,
                                                     cfg.exclude_upper_quartile), radius)


def classify_primitive(delta: float, cfg: ClassifyConfig) -> str:
    """Table I: ``sphere`` (``0 <= Delta <= 0.10``), ``cylinder`` (``<= 0.40``), else ``box``."""
    if delta <= cfg.sphere_max:
        return "sphere"
    if delta <= cfg.cylinder_max:
        return "cylinder"
    return "box"


# --------------------------------------------------------------------------------------------
# model fits


def _subsample(points: np.ndarray, n: int, seed: int) -> np.ndarray:
    if len(points) <= n:
        return np.arange(len(points))
    return np.sort(np.random.default_rng(seed).choice(len(points), n, replace=False))


@dataclass(frozen=True)
class SphereModel:
    center_m: np.ndarray
    radius_m: float
    inliers: np.ndarray  # rows of the fitted points
    rms_m: float


@dataclass(frozen=True)
class CylinderModel:
    axis: np.ndarray  # unit
    point_m: np.ndarray  # on the axis
    radius_m: float
    inliers: np.ndarray
    rms_m: float
    center_m: np.ndarray  # c_c: mean of inliers projected on the axis
    height_m: float  # c_h: extent of the projected inliers


def _sphere_hypotheses(p: np.ndarray, n_hyp: int, rng) -> tuple[np.ndarray, np.ndarray]:
    """Spheres through random 4-point samples: ``(centres (H, 3), radii (H,))``."""
    idx = rng.integers(0, len(p), size=(n_hyp, 4))
    s = p[idx]  # (H, 4, 3)
    A = np.concatenate([s, np.ones((n_hyp, 4, 1))], axis=2)
    b = -np.sum(s * s, axis=2)
    ok = np.abs(np.linalg.det(A)) > 1e-12
    sol = np.linalg.solve(A[ok], b[ok][..., None])[..., 0]  # x^2+y^2+z^2 + Dx+Ey+Fz+G = 0
    c = -sol[:, :3] / 2.0
    r2 = np.sum(c * c, axis=1) - sol[:, 3]
    good = r2 > 0
    return c[good], np.sqrt(r2[good])


def fit_sphere(points_m: np.ndarray, cfg: FitConfig, max_radius_m: float = 0.5) -> SphereModel | None:
    """RANSAC sphere (4-point hypotheses) refined by Levenberg-Marquardt on its inliers."""
    from scipy.optimize import least_squares

    p = np.asarray(points_m, dtype=np.float64)
    if len(p) < 8:
        return None
    rng = np.random.default_rng(cfg.seed)
    c, r = _sphere_hypotheses(p, cfg.iterations, rng)
    keep = r < max_radius_m
    c, r = c[keep], r[keep]
    if len(c) == 0:
        return None
    sub = p[_subsample(p, 800, cfg.seed)]
    res = np.abs(np.linalg.norm(sub[None, :, :] - c[:, None, :], axis=2) - r[:, None])
    best = int(np.argmax(np.sum(res <= cfg.inlier_m, axis=1)))
    c0, r0 = c[best], r[best]
    inl = np.flatnonzero(np.abs(np.linalg.norm(p - c0, axis=1) - r0) <= cfg.inlier_m)
    if len(inl) < 4:
        return None
    q = p[inl[_subsample(inl, cfg.max_refine_points, cfg.seed)]]

    def resid(x):
        return np.linalg.norm(q - x[:3], axis=1) - x[3]

    sol = least_squares(resid, np.r_[c0, r0], method="lm")
    c1, r1 = sol.x[:3], abs(float(sol.x[3]))
    d = np.abs(np.linalg.norm(p - c1, axis=1) - r1)
    inl = np.flatnonzero(d <= cfg.inlier_m)
    return SphereModel(c1, r1, inl, float(np.sqrt(np.mean(d[inl] ** 2))) if len(inl) else math.inf)


def _axis_from_angles(theta: float, phi: float) -> np.ndarray:
    return np.array([math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi), math.cos(theta)])


def _line_distances(p: np.ndarray, point: np.ndarray, axis: np.ndarray) -> np.ndarray:
    q = p - point
    return np.linalg.norm(q - np.outer(q @ axis, axis), axis=1)


def _cylinder_hypotheses(p, n, n_hyp, rng):
    """Cylinders from 2 points with normals (PCL's SACMODEL_CYLINDER construction)."""
    i = rng.integers(0, len(p), size=(n_hyp, 2))
    p1, p2, n1, n2 = p[i[:, 0]], p[i[:, 1]], n[i[:, 0]], n[i[:, 1]]
    a = np.cross(n1, n2)
    na = np.linalg.norm(a, axis=1)
    ok = na > 0.05
    a = a[ok] / na[ok, None]
    p1, p2, n1, n2 = p1[ok], p2[ok], n1[ok], n2[ok]
    # closest points of the two normal lines p1 + s n1, p2 + t n2: the axis passes through them
    w0 = p1 - p2
    b = np.einsum("ij,ij->i", n1, n2)
    d = np.einsum("ij,ij->i", n1, w0)
    e = np.einsum("ij,ij->i", n2, w0)
    den = 1.0 - b * b
    s = (b * e - d) / den
    t = (e - b * d) / den
    c = 0.5 * ((p1 + s[:, None] * n1) + (p2 + t[:, None] * n2))
    q = p1 - c
    r = np.linalg.norm(q - np.einsum("ij,ij->i", q, a)[:, None] * a, axis=1)
    return c, a, r


def fit_cylinder(points_m: np.ndarray, normals: np.ndarray, cfg: FitConfig,
                 max_radius_m: float = 0.3) -> CylinderModel | None:
    """RANSAC cylinder (2 points + normals) refined by Levenberg-Marquardt on its inliers.

    The refinement has 5 parameters: the axis direction (2 angles), the axis point in the plane
    through the inliers' centroid normal to the axis (2), and the radius.
    """
    from scipy.optimize import least_squares

    p = np.asarray(points_m, dtype=np.float64)
    if len(p) < 10:
        return None
    rng = np.random.default_rng(cfg.seed)
    c, a, r = _cylinder_hypotheses(p, normals, cfg.iterations, rng)
    keep = (r < max_radius_m) & (r > 1e-3)
    c, a, r = c[keep], a[keep], r[keep]
    if len(c) == 0:
        return None
    sub = p[_subsample(p, 800, cfg.seed)]
    q = sub[None, :, :] - c[:, None, :]
    along = np.einsum("hnj,hj->hn", q, a)
    dist = np.linalg.norm(q - along[..., None] * a[:, None, :], axis=2)
    best = int(np.argmax(np.sum(np.abs(dist - r[:, None]) <= cfg.inlier_m, axis=1)))
    c0, a0, r0 = c[best], a[best], r[best]
    inl = np.flatnonzero(np.abs(_line_distances(p, c0, a0) - r0) <= cfg.inlier_m)
    if len(inl) < 6:
        return None
    pts = p[inl[_subsample(inl, cfg.max_refine_points, cfg.seed)]]
    centroid = pts.mean(axis=0)
    base = c0 + ((centroid - c0) @ a0) * a0  # axis point nearest the centroid
    theta0, phi0 = math.acos(float(np.clip(a0[2], -1, 1))), math.atan2(a0[1], a0[0])

    def frame(theta, phi):
        ax = _axis_from_angles(theta, phi)
        u = perpendicular(ax, [0.3, 0.5, 0.8])
        return ax, u, np.cross(ax, u)

    ax0, u0, v0 = frame(theta0, phi0)
    x0 = np.array([theta0, phi0, (base - centroid) @ u0, (base - centroid) @ v0, r0])

    def resid(x):
        ax, u, v = frame(x[0], x[1])
        return _line_distances(pts, centroid + x[2] * u + x[3] * v, ax) - x[4]

    sol = least_squares(resid, x0, method="lm")
    ax, u, v = frame(sol.x[0], sol.x[1])
    point = centroid + sol.x[2] * u + sol.x[3] * v
    radius = abs(float(sol.x[4]))
    d = np.abs(_line_distances(p, point, ax) - radius)
    inl = np.flatnonzero(d <= cfg.inlier_m)
    if len(inl) < 6:
        return None
    t = (p[inl] - point) @ ax
    center = point + float(t.mean()) * ax
    height = float(t.max() - t.min())
    return CylinderModel(ax, point, radius, inl, float(np.sqrt(np.mean(d[inl] ** 2))), center, height)


@dataclass(frozen=True)
class PlaneComponent:
    plane: np.ndarray  # (4,), normal towards the viewpoint
    centroid_m: np.ndarray
    inliers: np.ndarray  # rows of the decomposed points


def decompose_planes(points_m: np.ndarray, cfg: BoxConfig, viewpoint_m, seed: int = 0) -> list[PlaneComponent]:
    """RANSAC planes extracted one after another until fewer than ``remaining_fraction`` of the
    points remain (or ``max_planes``, or a plane below ``min_plane_fraction``); each plane refined
    by least squares."""
    p = np.asarray(points_m, dtype=np.float64)
    remaining = np.arange(len(p))
    out: list[PlaneComponent] = []
    while len(remaining) >= max(cfg.remaining_fraction * len(p), 3) and len(out) < cfg.max_planes:
        fit = pc.fit_plane_ransac(p[remaining], cfg.plane_threshold_m, 200, seed + len(out))
        if fit is None or len(fit[1]) < max(cfg.min_plane_fraction * len(p), 3):
            break
        plane, inl = fit
        rows = remaining[inl]
        plane = pc.orient_plane_towards(plane, viewpoint_m)
        out.append(PlaneComponent(plane, p[rows].mean(axis=0), rows))
        remaining = np.setdiff1d(remaining, rows, assume_unique=True)
    return out


def find_protrusions(points_m: np.ndarray, cyl: CylinderModel, cfg: ProtrusionConfig) -> list[dict]:
    """Clusters of points outside the cylinder's surface within its axial extent (handles).

    Returns:
        ``[{"n_points", "centroid", "direction"}]`` largest first; ``direction`` is the unit
        vector from the axis towards the protrusion, perpendicular to the axis.
    """
    p = np.asarray(points_m, dtype=np.float64)
    q = p - cyl.center_m
    t = q @ cyl.axis
    radial = q - np.outer(t, cyl.axis)
    dist = np.linalg.norm(radial, axis=1)
    half = cyl.height_m / 2.0 + cfg.axial_margin_m
    off = np.flatnonzero((dist > cyl.radius_m + cfg.min_offset_m) & (np.abs(t) <= half))
    min_pts = max(cfg.min_points, int(cfg.min_fraction * len(p)))
    if len(off) < min_pts:
        return []
    out = []
    for cl in pc.cluster_points(p[off], cfg.cluster_tolerance_m, min_pts):
        rows = off[cl]
        cen = p[rows].mean(axis=0)
        r = cen - cyl.center_m
        r = r - (r @ cyl.axis) * cyl.axis
        out.append({"n_points": int(len(rows)), "centroid": [round(float(v), 5) for v in cen],
                    "direction": [round(float(v), 5) for v in unit(r)], "rows": rows})
    return out


# --------------------------------------------------------------------------------------------
# grasp strategies (Tables II-IV)


@dataclass(frozen=True)
class Frame:
    """The paper's base frame for one object: x (left-right), y (towards the viewer), z (up)."""

    x: np.ndarray
    y: np.ndarray
    z: np.ndarray


def object_frame(center_m, up, viewpoint_m) -> Frame:
    z = unit(up)
    towards = np.asarray(viewpoint_m, dtype=np.float64) - np.asarray(center_m)
    if np.linalg.norm(towards) < 1e-3:
        towards = np.array([0.0, 0.0, -1.0])
    y = towards - (towards @ z) * z
    y = unit(y) if np.linalg.norm(y) > 1e-6 else perpendicular(z, [1.0, 0.0, 0.0])
    return Frame(np.cross(y, z), y, z)


def line_contacts(points_m: np.ndarray, center_m, closing, approach, half_width_m: float,
                  half_depth_m: float) -> tuple[int, int] | None:
    """Extreme cloud points along the closing line within a box around it.

    The box: ``|q . (approach x closing)| <= half_width_m`` (the jaw) and ``|q . approach| <=
    half_depth_m``, ``q = p - center``; widened up to 4 times when a side is empty.
    """
    x = unit(closing)
    z = unit(approach - (approach @ x) * x)
    y = np.cross(z, x)
    q = points_m - np.asarray(center_m)
    qx, qy, qz = q @ x, np.abs(q @ y), np.abs(q @ z)
    for grow in (1.0, 2.0, 4.0):
        m = (qy <= half_width_m * grow) & (qz <= half_depth_m * grow)
        if np.any(m & (qx < 0)) and np.any(m & (qx > 0)):
            idx = np.flatnonzero(m)
            return int(idx[np.argmin(qx[idx])]), int(idx[np.argmax(qx[idx])])
    return None


class PrimitivesPlanner(CloudPlannerBase):
    """Shape-primitive grasps (Jain & Argall 2016); see the module docstring."""

    name = "primitives"
    Config = PrimitivesConfig

    # ---- one candidate
    def _grasp(self, points, center, closing, approach, kind, group, approach_point, cfg,
               viewpoint, window=None) -> ObjectGrasp | None:
        lim = cfg.gripper
        if window is None:
            ij = line_contacts(points, center, closing, approach, lim.slab_m, lim.slab_m * 2)
        else:
            ij = _window_contacts(points, center, closing, window)
        if ij is None:
            return None
        mid = (points[ij[0]] + points[ij[1]]) / 2.0
        free = 1.0 - float(np.linalg.norm(points[ij[1]] - points[ij[0]]) + lim.clearance_m) / lim.max_width_m
        score = view_score(mid, approach, viewpoint) * (0.5 + 0.5 * max(free, 0.0))
        extra = {"group": group, "approach_point": [round(float(v), 5) for v in approach_point]}
        return grasp_from_contacts(points, ij[0], ij[1], approach, lim, score, kind, extra,
                                   closing=closing)

    # ---- strategies
    def _sphere_grasps(self, points, sph: SphereModel, fr: Frame, cfg, viewpoint):
        sc, sr = sph.center_m, sph.radius_m
        out = [self._grasp(points, sc, fr.x, -fr.y, "side", "side", sc + sr * fr.y, cfg, viewpoint),
               self._grasp(points, sc, fr.x, -fr.z, "top", "top", sc + sr * fr.z, cfg, viewpoint)]
        return [g for g in out if g is not None]

    def _cylinder_grasps(self, points, cyl: CylinderModel, protrusions, fr: Frame, cfg, viewpoint):
        ca = cyl.axis if cyl.axis @ fr.z >= 0 else -cyl.axis
        cc, cr, ch = cyl.center_m, cyl.radius_m, cyl.height_m
        upright = math.degrees(math.acos(float(np.clip(ca @ fr.z, -1, 1)))) <= cfg.upright_max_angle_deg
        depth = min(cfg.finger_depth_m, ch / 4.0)
        out = []
        if cr > cfg.gripper.max_width_m / 2.0:  # Table III PinchGrasp
            gp = cc + cr * fr.y + ch / 2.0 * ca
            out.append(self._grasp(points, gp - depth * ca, fr.y, -fr.z, "pinch", "pinch", gp, cfg,
                                   viewpoint, window=cfg.pinch_window_m))
        elif not upright:  # lying: Top grasp across the axis
            c_perp = perpendicular(ca, fr.z)
            g = self._grasp(points, cc, c_perp, -fr.z, "top", "top", cc + cr * fr.z, cfg, viewpoint)
            if g is None:  # a partial view without points at the axis' height: close below the top
                h = points @ fr.z
                top = points[h >= h.max() - min(cfg.finger_depth_m, cr)]
                g = self._grasp(points, top.mean(axis=0), c_perp, -fr.z, "top", "top", cc + cr * fr.z,
                                cfg, viewpoint)
            out.append(g)
        elif protrusions:
            d = np.asarray(protrusions[0]["direction"])
            c_pr = -unit(d - (d @ ca) * ca)  # from the protrusion towards (and past) the axis
            c_perp_pr = perpendicular(c_pr, ca)
            out.append(self._grasp(points, cc, c_perp_pr, -c_pr, "side", "side_opposite_protrusion",
                                   cc + cr * c_pr, cfg, viewpoint))
            top = cc + (ch / 2.0 - depth) * ca
            out.append(self._grasp(points, top, c_perp_pr, -ca, "top", "top", cc + ch / 2 * ca, cfg, viewpoint))
        else:
            out.append(self._grasp(points, cc, fr.x, -fr.y, "side", "side", cc + cr * fr.y, cfg, viewpoint))
            top = cc + (ch / 2.0 - depth) * ca
            out.append(self._grasp(points, top, fr.x, -ca, "top", "top", cc + ch / 2 * ca, cfg, viewpoint))
        return [g for g in out if g is not None]

    def _box_grasps(self, points, faces: np.ndarray, planes: list[PlaneComponent], fr: Frame, cfg,
                    viewpoint):
        """Table IV: ``g_p = p_c``, closing along ``v0``; top faces (normal along z) give Top
        grasps, faces with horizontal normals Side grasps. ``faces`` are the points the planes
        were fitted on (their ``inliers`` index it)."""
        _, _, axes = pc.pca(points)
        tol = math.cos(math.radians(cfg.box.axis_tolerance_deg))
        side_tol = math.sin(math.radians(cfg.box.axis_tolerance_deg))
        horiz = [unit(a - (a @ fr.z) * fr.z) for a in axes.T if np.linalg.norm(a - (a @ fr.z) * fr.z) > 0.3]
        v_major = horiz[-1] if horiz else fr.x
        h_box = float(np.ptp(points @ fr.z))
        out = []
        for k, comp in enumerate(planes):
            n = comp.plane[:3]
            pcen = comp.centroid_m
            if abs(n @ fr.z) >= tol:  # top face: v0 = the face's narrow in-plane axis
                _, _, fa = pc.pca(faces[comp.inliers])
                center = pcen - min(cfg.finger_depth_m, h_box / 2.0) * fr.z
                for v0 in (fa[:, 1], fa[:, 2]):  # narrow first; the wide one if it does not fit
                    g = self._grasp(points, center, v0, -fr.z, "top", f"top_plane{k}", pcen, cfg, viewpoint)
                    if g is not None:
                        out.append(g)
                        break
            elif abs(n @ fr.z) <= side_tol:  # a side face (normal horizontal)
                closing = unit(np.cross(n, fr.z))
                along = "major" if abs(n @ v_major) >= tol else "minor"
                depth_box = float(np.ptp(points @ unit(n - (n @ fr.z) * fr.z)))
                center = pcen - min(cfg.finger_depth_m, depth_box / 2.0) * unit(n)
                g = self._grasp(points, center, closing, -n, "side", f"side_{along}_plane{k}", pcen,
                                cfg, viewpoint)
                if g is not None:
                    out.append(g)
        if not out:  # no face gave one: Table IV's Top grasp closing along v0 over the object's top
            out = self._box_top_fallback(points, horiz, fr, cfg, viewpoint)
        return out

    def _box_top_fallback(self, points, horiz: list[np.ndarray], fr: Frame, cfg, viewpoint):
        """A Top grasp at the object's top (its points within ``finger_depth_m`` of the highest,
        their centroid), closing along the narrow horizontal axis ``v0`` (else the major one):
        for a box none of whose faces gave a grasp, e.g. a thin slab seen edge-on (an open
        laptop's screen: its one visible face is tilted and wider than the aperture) or a small
        box whose top face the fits see tilted."""
        h = points @ fr.z
        top = points[h >= h.max() - cfg.finger_depth_m]
        center = top.mean(axis=0)
        for v in (horiz or [fr.x]):
            g = self._grasp(points, center, v, -fr.z, "top", "top_v0", center, cfg, viewpoint)
            if g is not None:
                return [g]
        return []

    # ---- the per-object pipeline
    def plan_object(self, points_m, up, viewpoint_m, config=None, table_plane=None) -> ObjectPlan:
        cfg = config or self.Config()
        timing = {}
        t0 = time.perf_counter()
        pts = np.asarray(points_m, dtype=np.float64)
        stats = surface_variation_share(pts, cfg.classify, viewpoint_m)
        table1 = classify_primitive(stats.delta, cfg.classify)
        timing["classify"] = _ms(t0)
        info = {"primitive": table1, "primitive_table1": table1, "delta": round(stats.delta, 4),
                "neighbourhood_radius_m": round(stats.radius_m, 4)}
        q = stats.points_m
        t1 = time.perf_counter()
        n_fit = pc.normals_and_curvature(q, k=cfg.fit.normal_k, viewpoint_m=viewpoint_m)[0]
        sph = cyl = None
        cc = cfg.classify
        recheck_box = table1 == "box" and stats.delta <= cc.box_recheck_max_delta
        if table1 in ("sphere", "cylinder") or recheck_box:
            # a cylinder no wider than the object (a huge radius would fit one flat face)
            max_r = 0.75 * float(np.ptp(q, axis=0).max())
            cyl = fit_cylinder(q, n_fit, cfg.fit, max_radius_m=max_r)
        share_c = 0.0 if cyl is None else len(cyl.inliers) / len(q)
        if table1 == "sphere":
            sph = fit_sphere(q, cfg.fit)
            share_s = 0.0 if sph is None else len(sph.inliers) / len(q)
            info["inlier_share"] = {"sphere": round(share_s, 3), "cylinder": round(share_c, 3)}
            _, ev, _ = pc.pca(q)
            info["elongation"] = round(math.sqrt(ev[2] / max(ev[1], 1e-12)), 3)
            if cyl is not None and (share_c > share_s + cc.sphere_vs_cylinder_margin
                                    or info["elongation"] > cc.sphere_max_elongation):
                info["primitive"] = "cylinder"
        elif recheck_box:
            info["inlier_share"] = {"cylinder": round(share_c, 3)}
            if share_c >= cc.cylinder_min_share:
                info["primitive"] = "cylinder"
        fr = object_frame(pts.mean(axis=0), up, viewpoint_m)
        if info["primitive"] == "cylinder" and cyl is not None and _too_flat_to_lie(
                cyl, pts, fr.z, cc.lying_max_radius_to_height, cfg.upright_max_angle_deg):
            info["primitive"] = "box"
            info["not_cylinder"] = (f"a lying cylinder of radius {1000 * cyl.radius_m:.0f} mm on an object "
                                    f"{1000 * _height_m(pts, fr.z):.0f} mm high: a flat object's face")
        timing["fit"] = _ms(t1)
        t2 = time.perf_counter()
        prim = info["primitive"]
        grasps: list[ObjectGrasp] = []
        if prim == "sphere" and sph is not None:
            info["sphere"] = {"center": _r(sph.center_m), "radius_m": round(sph.radius_m, 5),
                              "rms_m": round(sph.rms_m, 5)}
            grasps = self._sphere_grasps(pts, sph, fr, cfg, viewpoint_m)
        elif prim == "cylinder" and cyl is not None:
            prot = find_protrusions(q, cyl, cfg.protrusion)
            ca = cyl.axis if cyl.axis @ fr.z >= 0 else -cyl.axis
            angle = math.degrees(math.acos(float(np.clip(ca @ fr.z, -1, 1))))
            info["cylinder"] = {"axis": _r(ca), "center": _r(cyl.center_m),
                                "radius_m": round(cyl.radius_m, 5), "height_m": round(cyl.height_m, 5),
                                "rms_m": round(cyl.rms_m, 5),
                                "upright": angle <= cfg.upright_max_angle_deg,
                                "axis_to_up_deg": round(angle, 2)}
            info["protrusions"] = [{k: v for k, v in p.items() if k != "rows"} for p in prot]
            grasps = self._cylinder_grasps(pts, cyl, prot, fr, cfg, viewpoint_m)
        elif prim == "box":
            planes = decompose_planes(q, cfg.box, viewpoint_m, cfg.fit.seed)
            info["planes"] = [{"normal": _r(c.plane[:3]), "centroid": _r(c.centroid_m),
                               "n_points": int(len(c.inliers))} for c in planes]
            grasps = self._box_grasps(pts, q, planes, fr, cfg, viewpoint_m)
        else:
            info["reason"] = f"{prim} fit failed"
        timing["grasps"] = _ms(t2)
        if not grasps and "reason" not in info:
            info["reason"] = "no grasp within the gripper's limits"
        return ObjectPlan(grasps, info, timing)


def _height_m(points_m: np.ndarray, up) -> float:
    """The object's height along ``up``: the 1-99 % range (m)."""
    h = np.asarray(points_m) @ unit(up)
    return float(np.percentile(h, 99.0) - np.percentile(h, 1.0))


def _too_flat_to_lie(cyl: CylinderModel, points_m: np.ndarray, up, max_radius_to_height: float,
                     upright_max_angle_deg: float) -> bool:
    """A lying cylinder (axis more than ``upright_max_angle_deg`` from up) whose radius is more
    than ``max_radius_to_height`` times the object's height: no cylinder could lie there."""
    tilt_deg = math.degrees(math.acos(min(1.0, abs(float(unit(cyl.axis) @ unit(up))))))
    return tilt_deg > upright_max_angle_deg and cyl.radius_m > max_radius_to_height * _height_m(points_m, up)


def _window_contacts(points, center, closing, radius_m) -> tuple[int, int] | None:
    """Extreme points along ``closing`` among the points within ``radius_m`` of ``center``
    (the pinch grasp's wall)."""
    q = points - np.asarray(center)
    m = np.flatnonzero(np.linalg.norm(q, axis=1) <= radius_m)
    if len(m) < 2:
        d = np.linalg.norm(q, axis=1)
        m = np.argsort(d)[: min(10, len(points))]
    s = q[m] @ unit(closing)
    i, j = int(m[np.argmin(s)]), int(m[np.argmax(s)])
    return None if i == j else (i, j)


def _r(v) -> list[float]:
    return [round(float(x), 5) for x in v]


def _ms(t0: float) -> float:
    return round((time.perf_counter() - t0) * 1000.0, 3)
