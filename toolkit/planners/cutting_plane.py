"""Cutting-plane grasp planner (Zapata-Impata, Mateo, Gil, Pomares, 2017, Section 3).

Per object cluster ``C_k`` (already plane-segmented, clustered and outlier-filtered):

1. Centroid and main axis ``v`` (PCA, largest eigenvector); the cutting plane ``Pi`` through the
   centroid with normal ``v``; ``gamma`` = the points within ``plane_band_m`` (1 cm) of it.
2. When ``v`` lies parallel to the table (within ``parallel_tolerance_deg``), the candidate
   extremes are the points of ``gamma`` with minimum and maximum camera **Z**; otherwise with
   minimum and maximum camera **X** (camera Y is avoided: it runs into the table). The camera
   axis is projected onto the cutting plane first (:func:`extreme_direction`), which changes
   nothing when it lies in the plane and keeps the extremes defined when it does not. The
   camera's axes are levelled on the support first (``extremes_frame: support``,
   :func:`extreme_axes`): the same for the paper's camera, which looks across the table, and
   the paper's intent (horizontal extremes) for a camera looking down at it, as Cornell's does.
3. Candidate spheres ``S_min``, ``S_max`` around them of radius ``r = 2 x tip_width``; when the
   object is thin (``w_obj = |p_max - p_min| <= 2 r``) ``r = 0.9 w_obj / 2``.
   ``C_min = S_min ∩ C_k``, ``C_max = S_max ∩ C_k``.
4. Both areas are voxelised with a leaf of ``0.5 x tip_width``; each voxel is represented by its
   cloud point nearest the voxel's centroid (so contacts stay on the cloud).
5. Every pair ``(p1 in C_min, p2 in C_max)`` is ranked (eq. 4)::

       rank = w1 r1 + w2 r2
       r1 = (1 - d(Pi, p1)^2) + (1 - d(Pi, p2)^2) + (1 - |cos beta|)
       r2 = (1 - lambda_p1) + (1 - lambda_p2) + |cos alpha_1| |cos alpha_2|

   ``d`` is the distance to ``Pi`` divided by the candidate-sphere radius (the paper's terms are
   each in ``[0, 1]``; a distance in metres would make the term constant), ``beta`` the angle
   between ``Pi``'s normal and the connecting line ``w``, ``lambda`` the surface variation and
   ``alpha_i`` the angle between contact ``i``'s normal and ``w`` (normals and curvature over a
   3 cm radius). With ``w1 = w2 = 1`` the rank lies in ``[0, 6]``.
6. ``f_robot``: the contacts' distance lies in ``[tip_width, max_aperture]`` (the Barrett hand:
   25 mm and 335 mm by default); pairs outside are dropped. ``f_env``: a grasp is infeasible
   when a contact lies under the object (closer than ``min_contact_height_m`` to the table, or to
   the object's lowest point without a table: the gripper would be pushed under it) or when both
   contacts lie on one surface (both normals perpendicular to ``w`` and parallel to each other).
   Environment-feasible grasps are returned, best rank first; when there are none, the best
   infeasible ones are returned flagged ``f_env: false``.

The grasp pose closes along ``w`` and approaches from the camera side (the line of sight made
perpendicular to ``w``); ``score`` is the rank.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from toolkit import pointcloud as pc
from toolkit.config import num
from toolkit.errors import UserError
from toolkit.planners.common3d import (
    CloudPlannerBase,
    GripperLimits,
    ObjectGrasp,
    ObjectPlan,
    cornell_scene_segment,
    grasp_from_contacts,
    unit,
)

__all__ = ["CuttingPlanePlanner", "CuttingPlaneConfig", "rank_terms", "candidate_areas"]


def _barrett() -> GripperLimits:
    # the paper's hand (Sec. 2.1): Barrett BH, fingers F1 and F3 as a gripper
    return GripperLimits(min_width_m=0.025, max_width_m=0.335, clearance_m=0.0, jaw_size_m=0.025)


@dataclass(frozen=True)
class CuttingPlaneConfig:
    """Settings of the ``cutting_plane`` planner (metres, degrees).

    Attributes:
        segment, scene_segment, scene_source, scene_camera, scene_opening_scale, scene_jaw,
            scene_max_objects, scene_objects, scene_mask_noise_k, scene_mask_min_height_m,
            max_grasps: as
            for every point-cloud planner (``--cloud`` files / Cornell scenes; see
            :class:`~toolkit.planners.primitives.PrimitivesConfig`).
        gripper: ``min_width_m`` = tip width, ``max_width_m`` = maximum aperture.
        plane_band_m: half-thickness of ``gamma`` around the cutting plane (1 cm).
        parallel_tolerance_deg: the main axis counts as parallel to the table within this angle.
        extremes_frame: ``support`` or ``camera``: the axes step 2 takes extremes on
            (:func:`extreme_axes`).
        sphere_factor: candidate sphere radius in tip widths (2).
        thin_factor: ``r = thin_factor * w_obj / 2`` for thin objects (0.9).
        voxel_factor: voxel leaf in tip widths (0.5).
        normal_radius_m: radius of the normal/curvature neighbourhoods (3 cm).
        max_normal_neighbours: neighbours used per candidate (nearest first).
        w1, w2: weights of ``r1`` and ``r2``.
        min_contact_height_m: ``f_env``: contacts lower than this above the table are under the
            object.
        same_surface_cos: ``f_env``: ``|cos alpha|`` below this for both contacts and normals
            this parallel (``|n1 . n2|`` above ``1 - same_surface_cos``) = one surface.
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
    scene_opening_scale: float = num(2.0, 0.1, 10.0)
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
    gripper: GripperLimits = field(default_factory=_barrett)
    max_grasps: int = num(5, 1, 1000)
    plane_band_m: float = num(0.01, 0.0001, 1.0)
    parallel_tolerance_deg: float = num(30.0, 0.0, 90.0)
    # the axes of step 2's extremes: "support" (the camera's levelled on the table, extreme_axes)
    # or "camera" (the paper's literal camera X / Z); the same for the paper's camera
    extremes_frame: str = "support"
    sphere_factor: float = num(2.0, 0.0, 100.0)
    thin_factor: float = num(0.9, 0.0, 10.0)
    voxel_factor: float = num(0.5, 0.01, 10.0)
    normal_radius_m: float = num(0.03, 0.0001, 1.0)
    max_normal_neighbours: int = num(200, 3, 10000)
    w1: float = num(1.0, 0.0, 1000.0)
    w2: float = num(1.0, 0.0, 1000.0)
    min_contact_height_m: float = num(0.01, 0.0, 1.0)
    same_surface_cos: float = num(0.25, -1.0, 1.0)


# --------------------------------------------------------------------------------------------
# geometry steps


@dataclass(frozen=True)
class CandidateAreas:
    """Steps 1-3 for one object.

    Attributes:
        centroid_m: ``(3,)``.
        axis: ``(3,)`` unit main axis (the cutting plane's normal).
        plane: ``(4,)`` the cutting plane ``(n, offset)``.
        gamma: ``(G,)`` rows within the band of the plane.
        along: ``"z"`` or ``"x"``: the camera axis the extremes are taken on.
        p_min, p_max: rows of the extreme points.
        radius_m: candidate sphere radius after the thin-object rule.
        c_min, c_max: rows of the points inside each sphere.
    """

    centroid_m: np.ndarray
    axis: np.ndarray
    plane: np.ndarray
    gamma: np.ndarray
    along: str
    p_min: int
    p_max: int
    radius_m: float
    c_min: np.ndarray
    c_max: np.ndarray


def axis_parallel_to_table(axis, up, tolerance_deg: float) -> bool:
    """Whether ``axis`` lies within ``tolerance_deg`` of the table plane (normal ``up``)."""
    elevation = math.degrees(math.asin(min(1.0, abs(float(unit(axis) @ unit(up))))))
    return elevation <= tolerance_deg


def extreme_axes(up, frame: str = "support") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The ``(x, y, z)`` axes the paper's "camera X / Y / Z" extremes are taken on.

    ``"camera"``: the camera's own axes, the paper's literal rule. ``"support"``: the camera's
    axes levelled on the support: ``z`` the line of sight made horizontal, ``x`` the camera's x
    made horizontal and perpendicular to it, ``y = -up``. For the paper's camera, looking
    across the table, the two are the same; for a camera looking down at the table (Cornell's),
    camera Z runs into the table as camera Y does in the paper, and the levelled axes keep the
    paper's intent, horizontal extremes on the object's sides.

    Args:
        up: ``(3,)`` the support's up direction in the camera frame.
        frame: ``"support"`` or ``"camera"``.
    """
    eye = np.eye(3)
    if frame == "camera":
        return eye[0], eye[1], eye[2]
    if frame != "support":
        raise UserError(f"cutting_plane extremes_frame must be 'support' or 'camera', got {frame!r}")
    u = unit(up)
    z = eye[2] - (eye[2] @ u) * u
    if np.linalg.norm(z) < 0.3:  # looking straight down: the image's up is "away"
        z = -eye[1] - (-eye[1] @ u) * u
    z = unit(z)
    x = unit(np.cross(-u, z))
    if x @ eye[0] < 0:
        x = -x
    return x, -u, z


def extreme_direction(axis, along: str, axes=None) -> np.ndarray:
    """The axis (``"z"`` or ``"x"`` of ``axes``, :func:`extreme_axes`; default the camera's) the
    extremes are taken on, within the cutting plane.

    The paper takes the raw camera component; its projection onto the cutting plane gives the
    same extremes whenever that axis lies in the plane (the paper's cases) and stays defined when
    it does not (an object pointing at the camera): below 0.3 of its length the other axis is
    used, then ``y``.
    """
    v = unit(axis)
    ex, ey, ez = axes if axes is not None else np.eye(3)
    first, other = (ez, ex) if along == "z" else (ex, ez)
    for e in (first, other):
        e_in = e - (e @ v) * v
        if np.linalg.norm(e_in) >= 0.3:
            return unit(e_in)
    return unit(ey - (ey @ v) * v)


def candidate_areas(points_m: np.ndarray, up, cfg: CuttingPlaneConfig) -> CandidateAreas | None:
    """Steps 1-3 (module docstring); None when the band around the plane is empty."""
    p = np.asarray(points_m, dtype=np.float64)
    c, _, axes = pc.pca(p)
    v = axes[:, 2]
    plane = np.array([v[0], v[1], v[2], -float(v @ c)])
    gamma = np.flatnonzero(np.abs(pc.plane_distances(p, plane)) <= cfg.plane_band_m)
    if len(gamma) < 2:
        return None
    along = "z" if axis_parallel_to_table(v, up, cfg.parallel_tolerance_deg) else "x"
    comp = p[gamma] @ extreme_direction(v, along, extreme_axes(up, cfg.extremes_frame))
    i_min, i_max = int(gamma[np.argmin(comp)]), int(gamma[np.argmax(comp)])
    r = cfg.sphere_factor * cfg.gripper.min_width_m
    w_obj = float(np.linalg.norm(p[i_max] - p[i_min]))
    if w_obj <= 2.0 * r:
        r = cfg.thin_factor * w_obj / 2.0
    c_min = np.flatnonzero(np.linalg.norm(p - p[i_min], axis=1) <= r)
    c_max = np.flatnonzero(np.linalg.norm(p - p[i_max], axis=1) <= r)
    return CandidateAreas(c, v, plane, gamma, along, i_min, i_max, r, c_min, c_max)


def voxel_representatives(points_m: np.ndarray, rows: np.ndarray, leaf_m: float) -> np.ndarray:
    """Rows (a subset of ``rows``) of the cloud point nearest each voxel's centroid."""
    if len(rows) == 0 or leaf_m <= 0:
        return rows
    q = points_m[rows]
    inverse, centroids = pc.voxel_grid(q, leaf_m)
    d = np.linalg.norm(q - centroids[inverse], axis=1)
    order = np.lexsort((d, inverse))  # by voxel, nearest first
    first = np.ones(len(order), bool)
    first[1:] = inverse[order][1:] != inverse[order][:-1]
    return rows[order[first]]


def local_normals_curvature(points_m: np.ndarray, rows: np.ndarray, radius_m: float,
                            max_neighbours: int, viewpoint_m) -> tuple[np.ndarray, np.ndarray]:
    """Normals ``(R, 3)`` and surface variation ``(R,)`` at the given rows only, over the
    neighbours within ``radius_m`` (at most ``max_neighbours`` nearest)."""
    from scipy.spatial import cKDTree

    tree = cKDTree(points_m)
    k = min(max_neighbours, len(points_m))
    d, nn = tree.query(points_m[rows], k=k, distance_upper_bound=radius_m)
    d = np.atleast_2d(d)
    nn = np.atleast_2d(nn)
    valid = np.isfinite(d)
    safe = np.where(valid, nn, 0)
    nb = points_m[safe]  # (R, k, 3)
    w = valid[..., None].astype(np.float64)
    cnt = np.maximum(w.sum(axis=1), 1.0)
    mean = (nb * w).sum(axis=1) / cnt
    qd = (nb - mean[:, None, :]) * w
    cov = np.einsum("rki,rkj->rij", qd, qd) / cnt[..., None]
    vals, vecs = np.linalg.eigh(cov)
    vals = np.maximum(vals, 0.0)
    tot = vals.sum(axis=1)
    curv = np.where(tot > 0, vals[:, 0] / np.where(tot > 0, tot, 1.0), 0.0)
    n = vecs[:, :, 0]
    towards = np.asarray(viewpoint_m)[None, :] - points_m[rows]
    n = np.where((np.einsum("ri,ri->r", n, towards) < 0)[:, None], -n, n)
    return n, curv


def rank_terms(p1, p2, n1, n2, lam1, lam2, plane, radius_m: float) -> dict[str, np.ndarray]:
    """Eq. (4)'s terms for pairs of contacts (broadcastable ``(..., 3)`` / ``(...)`` arrays).

    Returns:
        ``{"d1", "d2", "cos_beta", "cos_alpha1", "cos_alpha2", "r1", "r2"}``; ``d`` are the
        plane distances divided by ``radius_m`` (clipped to ``[0, 1]``), cosines are absolute.
    """
    p1, p2 = np.asarray(p1, dtype=np.float64), np.asarray(p2, dtype=np.float64)
    n_pl = np.asarray(plane[:3], dtype=np.float64)
    w = p2 - p1
    wl = np.linalg.norm(w, axis=-1, keepdims=True)
    wu = w / np.where(wl > 0, wl, 1.0)
    d1 = np.clip(np.abs(p1 @ n_pl + plane[3]) / radius_m, 0.0, 1.0)
    d2 = np.clip(np.abs(p2 @ n_pl + plane[3]) / radius_m, 0.0, 1.0)
    cos_beta = np.abs(wu @ n_pl)
    cos_a1 = np.abs(np.sum(np.asarray(n1) * wu, axis=-1))
    cos_a2 = np.abs(np.sum(np.asarray(n2) * wu, axis=-1))
    r1 = (1.0 - d1 ** 2) + (1.0 - d2 ** 2) + (1.0 - cos_beta)
    r2 = (1.0 - np.asarray(lam1)) + (1.0 - np.asarray(lam2)) + cos_a1 * cos_a2
    return {"d1": d1, "d2": d2, "cos_beta": cos_beta, "cos_alpha1": cos_a1, "cos_alpha2": cos_a2,
            "r1": r1, "r2": r2}


def approach_direction(center_m, closing, viewpoint_m) -> np.ndarray:
    """The camera's line of sight to ``center_m`` made perpendicular to ``closing``."""
    los = unit(np.asarray(center_m) - np.asarray(viewpoint_m))
    if np.linalg.norm(np.asarray(center_m) - np.asarray(viewpoint_m)) < 1e-3:
        los = np.array([0.0, 0.0, 1.0])
    x = unit(closing)
    a = los - (los @ x) * x
    if np.linalg.norm(a) < 1e-6:
        a = np.cross(x, [0.0, 1.0, 0.0])
    return unit(a)


class CuttingPlanePlanner(CloudPlannerBase):
    """Contacts near the cutting plane through the centroid (Zapata-Impata et al. 2017)."""

    name = "cutting_plane"
    Config = CuttingPlaneConfig

    def plan_object(self, points_m, up, viewpoint_m, config=None, table_plane=None) -> ObjectPlan:
        cfg = config or self.Config()
        lim = cfg.gripper
        t0 = time.perf_counter()
        p = np.asarray(points_m, dtype=np.float64)
        areas = candidate_areas(p, up, cfg)
        if areas is None or len(areas.c_min) == 0 or len(areas.c_max) == 0:
            return ObjectPlan([], {"reason": "no points near the cutting plane"})
        leaf = cfg.voxel_factor * lim.min_width_m
        a_rows = voxel_representatives(p, areas.c_min, leaf)
        b_rows = voxel_representatives(p, areas.c_max, leaf)
        t_areas = _ms(t0)
        t1 = time.perf_counter()
        both = np.concatenate([a_rows, b_rows])
        normals, curv = local_normals_curvature(p, both, cfg.normal_radius_m,
                                                cfg.max_normal_neighbours, viewpoint_m)
        na, nb = normals[: len(a_rows)], normals[len(a_rows):]
        la, lb = curv[: len(a_rows)], curv[len(a_rows):]
        t_normals = _ms(t1)
        t2 = time.perf_counter()
        P1, P2 = p[a_rows][:, None, :], p[b_rows][None, :, :]
        terms = rank_terms(P1, P2, na[:, None, :], nb[None, :, :], la[:, None], lb[None, :],
                           areas.plane, areas.radius_m)
        rank = cfg.w1 * terms["r1"] + cfg.w2 * terms["r2"]
        terms = {k: np.broadcast_to(v, rank.shape) for k, v in terms.items()}
        dist = np.linalg.norm(P2 - P1, axis=-1)
        f_robot = (dist >= lim.min_width_m) & (dist + lim.clearance_m <= lim.max_width_m)
        # environment: contacts under the object, or both on one surface
        up_u = unit(up)
        h = p @ up_u
        base = float(h.min())
        if table_plane is not None:
            hp = pc.plane_distances(p, table_plane)
            ha, hb = hp[a_rows], hp[b_rows]
        else:
            ha, hb = h[a_rows] - base, h[b_rows] - base
        low = (ha[:, None] < cfg.min_contact_height_m) | (hb[None, :] < cfg.min_contact_height_m)
        same = ((terms["cos_alpha1"] < cfg.same_surface_cos) & (terms["cos_alpha2"] < cfg.same_surface_cos)
                & (np.abs(na @ nb.T) > 1.0 - cfg.same_surface_cos))
        f_env = ~(low | same)
        t_rank = _ms(t2)
        info = {"centroid": _r(areas.centroid_m), "main_axis": _r(areas.axis), "extremes_along": areas.along,
                "gamma_points": int(len(areas.gamma)), "sphere_radius_m": round(areas.radius_m, 5),
                "candidates": [int(len(a_rows)), int(len(b_rows))],
                "w_obj_m": round(float(np.linalg.norm(p[areas.p_max] - p[areas.p_min])), 5),
                "n_pairs": int(dist.size), "n_feasible_robot": int(np.count_nonzero(f_robot)),
                "n_feasible_env": int(np.count_nonzero(f_robot & f_env))}
        timing = {"areas": t_areas, "normals": t_normals, "rank": t_rank}
        pool = f_robot & f_env
        if not pool.any():
            pool = f_robot
            info["reason"] = "no environment-feasible pair" if f_robot.any() else \
                "no pair within the gripper's limits"
        if not pool.any():
            return ObjectPlan([], info, timing)
        flat = np.flatnonzero(pool.ravel())
        best = flat[np.argsort(-rank.ravel()[flat], kind="stable")][: cfg.max_grasps]
        grasps: list[ObjectGrasp] = []
        for f in best:
            i, j = np.unravel_index(f, rank.shape)
            r1, r2 = float(terms["r1"][i, j]), float(terms["r2"][i, j])
            ri, rj = int(a_rows[i]), int(b_rows[j])
            closing = p[rj] - p[ri]
            approach = approach_direction((p[ri] + p[rj]) / 2.0, closing, viewpoint_m)
            extra = {"rank": round(float(rank[i, j]), 5), "r1": round(r1, 5), "r2": round(r2, 5),
                     "f_robot": True, "f_env": bool(f_env[i, j]),
                     "terms": {k: round(float(terms[k][i, j]), 5)
                               for k in ("d1", "d2", "cos_beta", "cos_alpha1", "cos_alpha2")}}
            g = grasp_from_contacts(p, ri, rj, approach, lim, float(rank[i, j]), "", extra)
            if g is not None:
                grasps.append(g)
        return ObjectPlan(grasps, info, timing)


def _r(v) -> list[float]:
    return [round(float(x), 5) for x in v]


def _ms(t0: float) -> float:
    return round((time.perf_counter() - t0) * 1000.0, 3)
