"""What the two point-cloud planners share.

* :class:`GripperLimits`, grasp poses (:func:`pose_from_axes`) and grasps on measured contacts
  (:func:`grasp_from_contacts`): every grasp's contacts are points *of the cloud*, its opening
  the contacts' separation plus a clearance, checked against the gripper's limits.
* :class:`CloudPlannerBase`: ``plan_cloud`` / ``plan_cloud_file`` (the ``--cloud`` JSON) and
  ``plan_scene`` (Cornell-layout scenes -> ranked :class:`~toolkit.geometry.Grasp2D`), around one
  per-object method ``plan_object`` that each planner implements.
* Scene clouds for Cornell scenes: the ``.txt`` cloud (mm, each point's pixel ``index``), else the
  depth image back-projected with ``synth.json``'s intrinsics or the Cornell camera
  (:mod:`toolkit.cornell.camera`: the root's ``cornell_camera.json`` calibration, else the
  documented approximation of ``datasets/CAMERA.md``).
* The object of a Cornell scene (``scene_objects: mask``, :func:`mask_object`): the points
  inside the scene's image mask standing off a table plane fitted around it (flat objects are
  found); else the clusters of the scene segmentation.
* Per object: its size in the support frame and, when the gripper cannot hold it in any
  direction, a reason instead of grasps (:func:`object_sizes_m`, :func:`size_reason`).
* A small ray-cast renderer of primitives on a table (:func:`render_view`), used by the tests and
  ``grasptk bench planners3d`` for partial, camera-facing views with known answers.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from toolkit import pointcloud as pc
from toolkit.config import num
from toolkit.errors import InputFileError, UserError
from toolkit.geometry import Grasp2D, Grasp3D
from toolkit.planners.base import PlanResult

IMAGE_W, IMAGE_H = 640, 480  # Cornell's image size: rendering defaults, the .txt clouds' pixel index


def cornell_K() -> np.ndarray:
    """``(3, 3)`` intrinsics of Cornell's nominal camera (:data:`toolkit.cornell.camera.NOMINAL`,
    the documented approximation of datasets/CAMERA.md)."""
    from toolkit.cornell.camera import NOMINAL

    return NOMINAL.K


# --------------------------------------------------------------------------------------------
# gripper and grasp geometry


@dataclass(frozen=True)
class GripperLimits:
    """A parallel gripper's opening range and jaw geometry (metres).

    Attributes:
        min_width_m: narrowest opening a grasp may need (the cutting-plane paper uses the tip
            width: closer fingers collide).
        max_width_m: widest opening.
        clearance_m: added to the contacts' separation to give the commanded opening.
        jaw_size_m: jaw size across the closing direction (the 2D rectangle's height).
        slab_m: half-thickness of the slab, around the closing line, searched for contacts.
    """

    min_width_m: float = num(0.0, 0.0, 2.0)
    max_width_m: float = num(0.11, 0.001, 2.0)
    clearance_m: float = num(0.005, 0.0, 1.0)
    jaw_size_m: float = num(0.02, 0.0001, 1.0)
    slab_m: float = num(0.006, 0.0001, 1.0)

    def allows(self, width_m: float) -> bool:
        return self.min_width_m <= width_m <= self.max_width_m


def unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    n = float(np.linalg.norm(v))
    return v / n if n > 1e-12 else v


def pose_from_axes(center_m, closing, approach) -> np.ndarray:
    """``(4, 4)`` grasp pose: x = closing direction, z = approach (made orthogonal to x),
    y = z cross x, translation = ``center_m`` (the point between the jaws)."""
    x = unit(closing)
    z = np.asarray(approach, dtype=np.float64)
    z = unit(z - (z @ x) * x)
    if np.linalg.norm(z) < 1e-9:
        z = unit(np.cross(x, [0.0, 0.0, 1.0] if abs(x[2]) < 0.9 else [1.0, 0.0, 0.0]))
    y = np.cross(z, x)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = x, y, z, center_m
    return pose


def perpendicular(a, b) -> np.ndarray:
    """Unit vector perpendicular to both ``a`` and ``b`` (any perpendicular of ``a`` if parallel)."""
    c = np.cross(a, b)
    if np.linalg.norm(c) < 1e-9:
        c = np.cross(a, [1.0, 0.0, 0.0] if abs(unit(a)[0]) < 0.9 else [0.0, 1.0, 0.0])
    return unit(c)


@dataclass(frozen=True)
class ObjectGrasp:
    """One 3D grasp with its measured contacts and planner-specific fields."""

    grasp: Grasp3D
    contacts_m: np.ndarray  # (2, 3)
    contact_idx: tuple[int, int]  # rows of the object's points
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class ObjectPlan:
    """A planner's answer for one object cluster."""

    grasps: list[ObjectGrasp]
    info: dict[str, Any] = field(default_factory=dict)
    timing_ms: dict[str, float] = field(default_factory=dict)


def grasp_from_contacts(points_m: np.ndarray, i0: int, i1: int, approach, limits: GripperLimits,
                        score: float, kind: str, extra: dict | None = None,
                        closing=None) -> ObjectGrasp | None:
    """A grasp closing on cloud points ``i0`` and ``i1``.

    The pose is centred at the contacts' midpoint; its x axis is ``closing`` (a strategy's
    direction) or, when None, the contact line itself. The opening is the contacts' separation
    along x plus the clearance. None when the opening is outside the gripper's limits.
    """
    p0, p1 = points_m[i0], points_m[i1]
    x = unit(p1 - p0 if closing is None else closing)
    sep = abs(float((p1 - p0) @ x))
    width = sep + limits.clearance_m
    if sep <= 0 or not limits.allows(width):
        return None
    if (p1 - p0) @ x < 0:
        x = -x
    pose = pose_from_axes((p0 + p1) / 2.0, x, approach)
    g = Grasp3D(pose, width, float(score), kind)
    return ObjectGrasp(g, np.stack([p0, p1]), (int(i0), int(i1)), dict(extra or {}))


def view_score(center_m, approach, viewpoint_m) -> float:
    """``[0, 1]``: 1 when the gripper approaches along the camera's line of sight (from the
    camera side, the side the cloud shows), 0 when it comes from behind the object."""
    los = unit(np.asarray(center_m) - np.asarray(viewpoint_m))
    return 0.5 * (1.0 + float(unit(approach) @ los))


# --------------------------------------------------------------------------------------------
# scene clouds (Cornell layout)


def _find_synth_json(scene) -> Path | None:
    return find_root_file(scene, "synth.json")


def find_root_file(scene, name: str) -> Path | None:
    """A file ``name`` in the scene's root: the dataset root when the scene knows it, else the
    folder of its files or the folder above (``ROOT/01/pcd0100d.tiff`` -> ``ROOT/name``)."""
    root = getattr(scene, "root", None)
    cands = [Path(root)] if root else []
    files = getattr(scene, "files", None)
    for attr in ("rgb", "depth", "cloud", "cpos"):
        p = getattr(files, attr, None) if files is not None else None
        if p is not None:
            cands += [Path(p).parent, Path(p).parent.parent]
            break
    for c in cands:
        if (c / name).is_file():
            return c / name
    return None


def _k_from_obj(obj) -> np.ndarray | None:
    if isinstance(obj, dict):
        for key in ("K", "intrinsics", "camera_K"):
            if key in obj:
                got = _k_from_obj(obj[key])
                if got is not None:
                    return got
        if all(k in obj for k in ("fx", "fy", "cx", "cy")):
            return pc.intrinsics_matrix(obj["fx"], obj["fy"], obj["cx"], obj["cy"])
        if "camera" in obj:
            return _k_from_obj(obj["camera"])
        return None
    a = np.asarray(obj, dtype=np.float64) if isinstance(obj, list) else None
    if a is not None and a.size == 9:
        return a.reshape(3, 3)
    return None


def scene_intrinsics(scene) -> tuple[np.ndarray, str]:
    """``(K (3, 3), source)``: the scene's own camera (:attr:`toolkit.data.Scene.camera`: a
    synthetic set's or an own-data root's), else ``synth.json`` in the scene's root (per-scene
    ``K`` if listed, else the root's), else ``(K, "cornell-approximation")`` with Cornell's
    nominal camera at the scene's image size (:func:`toolkit.data.assumed_camera`; the caller
    then picks the Cornell camera: :func:`toolkit.cornell.camera.camera_for`)."""
    camera = getattr(scene, "camera", None)
    if camera is not None:
        return camera.K, f"{getattr(scene, 'id', 'scene')} camera"
    path = _find_synth_json(scene)
    if path is not None:
        try:
            meta = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise InputFileError(path, f"not valid JSON ({exc})") from None
        sid = getattr(scene, "id", None)
        per = meta.get("scenes") if isinstance(meta, dict) else None
        if isinstance(per, dict) and sid in per:
            k = _k_from_obj(per[sid])
            if k is not None:
                return k, f"{path.name}:{sid}"
        if isinstance(per, list):
            for item in per:
                if isinstance(item, dict) and item.get("id") == sid:
                    k = _k_from_obj(item)
                    if k is not None:
                        return k, f"{path.name}:{sid}"
        k = _k_from_obj(meta)
        if k is not None:
            return k, path.name
    from toolkit.data import assumed_camera

    size = getattr(scene, "image_size_wh", (IMAGE_W, IMAGE_H))
    return assumed_camera(size).K, "cornell-approximation"


@dataclass(frozen=True)
class SceneCloud:
    """A scene's points in metres with each point's pixel.

    Attributes:
        points_m: ``(N, 3)`` finite points.
        pixel_index: ``(N,)`` ``row * width + col``.
        K: intrinsics when the points are in a camera frame with known K (depth images, synthetic
            clouds), else None (real Cornell ``.txt`` clouds are in the robot frame).
        source: ``"cloud"`` or ``"depth"``.
        width: image width for the pixel index.
    """

    points_m: np.ndarray
    pixel_index: np.ndarray
    K: np.ndarray | None
    source: str
    width: int = IMAGE_W
    k_source: str = ""


def scene_cloud(scene, prefer: str = "cloud", camera: str = "auto") -> SceneCloud | None:
    """The scene's cloud: the ``.txt`` cloud (``prefer="cloud"``, when present), else depth.

    Depth is back-projected with ``synth.json``'s intrinsics when the root has them, else with
    the Cornell camera ``camera`` names (:func:`toolkit.cornell.camera.camera_for`: ``auto`` =
    the root's ``cornell_camera.json`` calibration when present, else the nominal model).

    Returns None when the scene has neither.
    """
    K, k_src = scene_intrinsics(scene)
    synthetic = k_src != "cornell-approximation"
    cloud = scene.cloud() if prefer == "cloud" and getattr(scene.files, "cloud", None) else None
    if cloud is not None and len(cloud):
        pts, idx = pc.cornell_cloud_to_m(cloud)
        return SceneCloud(pts, idx, K if synthetic else None, "cloud", IMAGE_W, k_src)
    depth = scene.depth_or_derived() if hasattr(scene, "depth_or_derived") else scene.depth()
    if depth is None:
        return None
    h, w = depth.shape
    if synthetic:  # the scene's own camera: back-project by its depth kind
        kind = getattr(scene, "depth_kind", "range")
        org = pc.depth_to_cloud(depth, K, depth_is_range=kind != "z").reshape(-1, 3)
    else:
        from toolkit.cornell.camera import CALIBRATION_FILE, camera_for, range_to_cloud

        calib = find_root_file(scene, CALIBRATION_FILE)
        cam = camera_for(None if calib is None else calib.parent, camera)
        if cam.source == "nominal" and (w, h) != (IMAGE_W, IMAGE_H):  # the same field of view
            cam = replace(cam, fx=float(K[0, 0]), fy=float(K[1, 1]), cx=float(K[0, 2]), cy=float(K[1, 2]))
        org = range_to_cloud(depth, cam).reshape(-1, 3)
        K = cam.K
        k_src = "cornell-approximation" if cam.source == "nominal" else f"calibration:{cam.source}"
    ok = np.flatnonzero(np.all(np.isfinite(org), axis=1))
    return SceneCloud(org[ok], ok.astype(np.int64), K, "depth", w, k_src)


def _pixel_scale(sc: SceneCloud, i0: int, i1: int, uv: np.ndarray) -> float:
    """Pixels per metre around a grasp, from its two contacts' image and 3D distances."""
    d3 = float(np.linalg.norm(sc.points_m[i0] - sc.points_m[i1]))
    d2 = float(np.linalg.norm(uv[1] - uv[0]))
    return d2 / d3 if d3 > 1e-9 else 0.0


def project_grasp(sc: SceneCloud, og: ObjectGrasp, rows: np.ndarray, limits: GripperLimits,
                  opening_scale: float = 1.0, jaw: str = "gripper") -> tuple[Grasp2D, list[list[float]]]:
    """Project an object grasp to a Grasp2D through its contacts' pixels.

    The contacts are cloud points, so their pixels are exact (``pixel_index``, pixel centres);
    the opening and jaw size in pixels scale the metric ones by the contacts' pixels per metre.

    Args:
        sc: the scene cloud.
        og: the grasp (contact indices refer to the object's points).
        rows: ``(M,)`` rows of ``sc.points_m`` that form the object's points.
        limits: for the jaw size.
        opening_scale: the rectangle's opening is the contacts' separation times this plus the
            clearance (the gripper opens wider than the object before closing; Cornell's
            rectangles are drawn at that pre-grasp opening).
        jaw: ``"gripper"`` (the jaw size ``limits.jaw_size_m``) or ``"half_opening"`` (half the
            rectangle's opening, the reference metric's convention for predicted rectangles).

    Returns:
        ``(grasp2d, contacts_px [[x, y], [x, y]])``.
    """
    if jaw not in ("gripper", "half_opening"):
        raise UserError(f"scene_jaw must be 'gripper' or 'half_opening', got {jaw!r}")
    i0, i1 = int(rows[og.contact_idx[0]]), int(rows[og.contact_idx[1]])
    r, c = np.divmod(sc.pixel_index[[i0, i1]], sc.width)
    uv = np.column_stack([c + 0.5, r + 0.5]).astype(np.float64)
    scale = _pixel_scale(sc, i0, i1, uv)
    sep_m = float(np.linalg.norm(sc.points_m[i1] - sc.points_m[i0]))
    sep_px = float(np.linalg.norm(uv[1] - uv[0]))
    margin_px = max(og.grasp.width - sep_m, 0.0) * scale + (opening_scale - 1.0) * sep_px
    opening_px = sep_px + margin_px
    height = opening_px / 2.0 if jaw == "half_opening" else limits.jaw_size_m * scale
    g2 = Grasp2D.from_contacts(uv[0], uv[1], height=max(height, 1.0),
                               margin_px=margin_px, score=og.grasp.score)
    return g2, uv.tolist()


def _image_height(sc: SceneCloud) -> int:
    """The height (px) of the image a scene cloud's ``pixel_index`` refers to."""
    return IMAGE_H if sc.width == IMAGE_W else int(sc.pixel_index.max() // sc.width + 1)


def pick_clusters(clusters: list[np.ndarray], sc: SceneCloud, how: str) -> list[np.ndarray]:
    """Order a scene's clusters: ``"largest"`` first, or ``"central"`` (mean pixel nearest the
    image centre first; Cornell objects sit in the middle of the view)."""
    if how == "largest":
        return list(clusters)
    if how != "central":
        raise UserError(f"scene_pick must be 'central' or 'largest', got {how!r}")
    centre = np.array([sc.width / 2.0, _image_height(sc) / 2.0])

    def dist(rows):
        r, c = np.divmod(sc.pixel_index[rows], sc.width)
        return float(np.hypot(c.mean() + 0.5 - centre[0], r.mean() + 0.5 - centre[1]))

    return sorted(clusters, key=dist)


@dataclass(frozen=True)
class MaskObject:
    """The object of a scene picked by its image mask (:func:`mask_object`).

    Attributes:
        rows: ``(M,)`` rows of the scene cloud that are the object's points.
        plane: ``(4,)`` the table plane around the object, normal up (towards the camera).
        info: how it was found (the mask's cue, the table noise, the height cut).
    """

    rows: np.ndarray
    plane: np.ndarray
    info: dict


def _ring(mask: np.ndarray, inner_px: int, outer_px: int) -> np.ndarray:
    """``(H, W)`` bool: the pixels between ``inner_px`` and ``outer_px`` outside ``mask``."""
    import cv2

    def grow(r):
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
        return cv2.dilate(mask.astype(np.uint8), k) > 0

    return grow(outer_px) & ~grow(inner_px)


def mask_object(scene, sc: SceneCloud, noise_k: float, min_height_m: float, seed: int = 0,
                ring_px: tuple[int, int] = (10, 40)) -> tuple[MaskObject | None, str]:
    """The scene's object as the cloud points inside its image mask that stand off the table.

    The object mask comes from the scene's registered images
    (:func:`toolkit.segment.segment_image_mask`: background difference, depth, colour); it picks
    the object *laterally*, so flat objects (pens, sunglasses a few millimetres high) that no
    height threshold separates from the table are still found. The table is a plane fitted
    (RANSAC, then least squares on its inliers) to the cloud points on a ring of pixels around
    the mask, so the object's heights are measured from the table where it lies (a table that
    the camera model bends a little elsewhere does not matter). The object's points are those in
    the mask higher above that plane than ``max(noise_k * sigma, min_height_m)``, ``sigma`` the
    table's noise on the ring (1.4826 x the median absolute height: robust).

    Args:
        scene: the Cornell-layout scene (its ``rgb()``, ``depth()``, ...).
        sc: its cloud (:func:`scene_cloud`); ``sc.pixel_index`` maps points to pixels.
        noise_k: the height cut in table-noise sigmas.
        min_height_m: the height cut's floor.
        seed: the plane RANSAC's seed.
        ring_px: the ring's inner and outer distances from the mask (px).

    Returns:
        ``(MaskObject, "")``, or ``(None, why)`` when the scene has no usable mask or table.
    """
    from toolkit.segment import segment_image_mask

    height = _image_height(sc)
    try:
        seg = segment_image_mask(scene)
    except (UserError, ValueError, OSError) as exc:
        return None, f"no image mask ({exc})"
    mask = np.asarray(seg.mask, bool)
    if mask.shape != (height, sc.width) or not mask.any():
        return None, f"no image mask (source {seg.source})"
    flat = mask.reshape(-1)
    in_mask = flat[sc.pixel_index]
    on_ring = _ring(mask, *ring_px).reshape(-1)[sc.pixel_index]
    if np.count_nonzero(on_ring) < 50 or np.count_nonzero(in_mask) < 10:
        return None, "too few points in or around the image mask"
    ring_pts = sc.points_m[on_ring]
    fit = pc.fit_plane_ransac(ring_pts, 0.005, 200, seed=seed)
    if fit is None:
        return None, "no table plane around the image mask"
    plane = pc.refine_plane_lsq(ring_pts[fit[1]])
    plane = pc.orient_plane_towards(plane, np.zeros(3))
    ring_h = pc.plane_distances(ring_pts[fit[1]], plane)
    sigma_m = 1.4826 * float(np.median(np.abs(ring_h)))
    cut_m = max(noise_k * sigma_m, min_height_m)
    rows = np.flatnonzero(in_mask)
    h = pc.plane_distances(sc.points_m[rows], plane)
    rows = rows[h > cut_m]
    info = {"source": "mask", "cue": seg.info.get("cue", seg.source),
            "mask_px": int(mask.sum()), "table_sigma_m": round(sigma_m, 5),
            "height_cut_m": round(cut_m, 5)}
    if len(rows) < 10:
        return None, f"fewer than 10 points of the image mask stand {1000 * cut_m:.1f} mm off the table"
    return MaskObject(rows, plane, info), ""


def planner_seeds(config) -> dict[str, int]:
    """Every ``seed`` field of a planner config, by dotted path (``{"cloud_segment.seed": 0, ...}``):
    the seeds of every random step, recorded with the output."""
    out: dict[str, int] = {}

    def walk(obj, prefix):
        for f in dataclasses.fields(obj):
            v = getattr(obj, f.name)
            if dataclasses.is_dataclass(v):
                walk(v, f"{prefix}{f.name}.")
            elif f.name == "seed":
                out[f"{prefix}{f.name}"] = int(v)

    if dataclasses.is_dataclass(config):
        walk(config, "")
    return out


def object_sizes_m(points_m: np.ndarray, up) -> dict[str, float]:
    """An object's size in the support frame: ``{"narrow", "wide", "height"}`` (m).

    ``narrow`` and ``wide`` are the sides of the minimum-area rectangle of the points projected
    along ``up``, measured as the 1-99 % range along its axes (a few flying pixels do not widen
    it); ``height`` the 1-99 % range along ``up``.
    """
    import cv2

    p = np.asarray(points_m, dtype=np.float64)
    if len(p) < 3:
        return {"narrow": 0.0, "wide": 0.0, "height": 0.0}
    a, b = pc.plane_basis(unit(up))
    uv = np.column_stack([p @ a, p @ b])
    (_, _), (_, _), ang = cv2.minAreaRect(uv.astype(np.float32))
    t = math.radians(ang)
    axes = np.array([[math.cos(t), math.sin(t)], [-math.sin(t), math.cos(t)]])
    lo, hi = np.percentile(uv @ axes.T, [1.0, 99.0], axis=0)
    side = np.sort(hi - lo)
    h = p @ unit(up)
    return {"narrow": float(side[0]), "wide": float(side[1]),
            "height": float(np.percentile(h, 99.0) - np.percentile(h, 1.0))}


def size_reason(sizes: dict[str, float], limits: GripperLimits) -> str | None:
    """Why the gripper cannot hold an object of these sizes in any direction, else None.

    Narrower than the finger tip: every size below ``min_width_m``. Wider than the aperture:
    the narrow side and the height both above ``max_width_m`` (a grasp closes across the
    object horizontally or, from the side, vertically).
    """
    if max(sizes.values()) < limits.min_width_m:
        return (f"narrower than the finger tip: {1000 * max(sizes.values()):.0f} mm across at most, "
                f"tip width {1000 * limits.min_width_m:.0f} mm")
    widest_needed = min(sizes["narrow"], sizes["height"])
    if widest_needed > limits.max_width_m:
        return (f"wider than the gripper's aperture: {1000 * sizes['narrow']:.0f} mm across and "
                f"{1000 * sizes['height']:.0f} mm high, aperture {1000 * limits.max_width_m:.0f} mm")
    return None


# --------------------------------------------------------------------------------------------
# the planner base


def _ms(t0: float) -> float:
    return round((time.perf_counter() - t0) * 1000.0, 3)


def cornell_scene_segment() -> pc.CloudSegmentConfig:
    """The cloud segmentation both point-cloud planners use on Cornell-layout scenes
    (``scene_segment``) when ``scene_objects`` is ``"cloud"`` or the image mask fails (by
    default the image mask picks the object: :func:`mask_object`).

    A table is required; its derived depth bends the table a little (the ranges are measured from
    the robot frame, not the camera; :mod:`toolkit.cornell.camera` removes most of it), hence the
    quadric table; walls behind the table are larger than an object and dropped; a Cornell scene
    shows one object, so touching objects are not split. ``min_height_m`` is the image
    segmentation's object height (``toolkit.segment.SegmentConfig.min_height_m``, 5 mm, chosen by
    object-wise CV over the Cornell sample and synthetic seed 0), so that this fallback keeps
    the flat objects the mask path keeps.
    """
    from toolkit.segment import SegmentConfig

    return pc.CloudSegmentConfig(table="require", table_model="quadric", plane_threshold_m=0.012,
                                 min_height_m=SegmentConfig().min_height_m, ground_cell_m=0.02,
                                 max_cluster_points=60000, split_tolerance_factor=0.0)


class CloudPlannerBase:
    """Shared driver of the point-cloud planners; subclasses implement :meth:`plan_object`.

    A subclass's ``Config`` dataclass must have ``segment`` and ``scene_segment``
    (SegmentConfig), ``gripper`` (GripperLimits), ``max_grasps``, ``scene_source``,
    ``scene_pick`` and ``scene_max_objects``.
    """

    name = "cloud"

    def plan_object(self, points_m: np.ndarray, up: np.ndarray, viewpoint_m: np.ndarray,
                    config, table_plane: np.ndarray | None = None) -> ObjectPlan:  # pragma: no cover
        """Grasps for one object's ``(N, 3)`` points; ``up`` the unit up direction, ``table_plane``
        the support plane ``(4,)`` (normal up) when known."""
        raise NotImplementedError

    def _plan_objects(self, points_m, seg: pc.Segmentation, viewpoint_m, config, smooth=False):
        """Plan each cluster: ``[(k, rows, points, ObjectPlan, ms)]``; ``smooth`` applies the
        optional MLS-like smoothing to each cluster first (contacts are then smoothed points).
        An object the gripper cannot hold in any direction (:func:`size_reason`) is not planned
        and gets the reason."""
        objects = []
        for k, rows in enumerate(seg.clusters):
            obj = pc.smooth_points(points_m[rows]) if smooth else points_m[rows]
            t0 = time.perf_counter()
            sizes = object_sizes_m(obj, seg.up)
            why = size_reason(sizes, config.gripper)
            try:
                plan = ObjectPlan([], {"reason": why}) if why else \
                    self.plan_object(obj, seg.up, viewpoint_m, config, table_plane=seg.plane)
            except (ValueError, np.linalg.LinAlgError) as exc:
                plan = ObjectPlan([], {"reason": f"planning failed: {exc}"})
            plan = ObjectPlan(plan.grasps, {"size_m": {k2: round(v, 4) for k2, v in sizes.items()},
                                            **plan.info}, plan.timing_ms)
            ranked = sorted(plan.grasps, key=lambda g: -g.grasp.score)[: config.max_grasps]
            objects.append((k, rows, obj, ObjectPlan(ranked, plan.info, plan.timing_ms), _ms(t0)))
        return objects

    def plan_cloud(self, points_m: np.ndarray, config=None, viewpoint_m=(0.0, 0.0, 0.0)) -> dict:
        """Plan on a cloud: ``{"objects": [...], "timing_ms": {...}}`` (metres; see module doc)."""
        config = config or self.Config()
        viewpoint = np.asarray(viewpoint_m, dtype=np.float64)
        t0 = time.perf_counter()
        pts = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
        seg = pc.segment_cloud(pts, config.cloud_segment, viewpoint)
        timing = {"segmentation": _ms(t0)}
        t1 = time.perf_counter()
        objects = []
        for k, _rows, obj, plan, dt in self._plan_objects(pts, seg, viewpoint, config,
                                                          config.cloud_segment.smooth):
            rec = {"id": k, "n_points": int(len(obj)),
                   "centroid": [round(float(v), 6) for v in obj.mean(axis=0)],
                   **plan.info, "timing_ms": {**plan.timing_ms, "total": dt},
                   "grasps": [grasp_record(g) for g in plan.grasps]}
            objects.append(rec)
        timing["planning"] = _ms(t1)
        out: dict[str, Any] = {"planner": self.name, "objects": objects, "timing_ms": timing,
                               "table_plane": None if seg.plane is None else
                               [round(float(v), 6) for v in seg.plane],
                               "seeds": planner_seeds(config), "segmentation": seg.info}
        if seg.reason:
            out["reason"] = seg.reason
        if seg.warnings:
            out["warnings"] = list(seg.warnings)
        return out

    def plan_cloud_file(self, path, config=None) -> dict:
        """Read a ``.pcd``/``.ply`` file and plan on it (see :meth:`plan_cloud`).

        Raises:
            InputFileError: the file cannot be read or holds no finite point.
        """
        t0 = time.perf_counter()
        cloud = pc.read_cloud(path)
        t_read = _ms(t0)
        out = self.plan_cloud(cloud.points_m, config)
        out["cloud"] = {"path": str(path), "n_points": len(cloud)}
        out["timing_ms"] = {"read": t_read, **out["timing_ms"]}
        return out

    def plan_scene(self, scene, config=None) -> PlanResult:
        """Plan on a Cornell-layout scene and project the grasps to ranked Grasp2D."""
        config = config or self.Config()
        t0 = time.perf_counter()
        try:
            sc = scene_cloud(scene, config.scene_source, getattr(config, "scene_camera", "auto"))
        except UserError as exc:
            return PlanResult([], reason=str(exc))
        if sc is None or len(sc.points_m) == 0:
            return PlanResult([], reason="scene has no point cloud and no depth image")
        t_cloud = _ms(t0)
        # camera frame: the camera is the origin; real Cornell .txt clouds are in the robot
        # frame, whose origin is also where the derived ranges are measured from.
        viewpoint = np.zeros(3)
        t1 = time.perf_counter()
        if config.scene_objects not in ("mask", "cloud"):
            raise UserError(f"scene_objects must be 'mask' or 'cloud', got {config.scene_objects!r}")
        obj, why = (mask_object(scene, sc, config.scene_mask_noise_k, config.scene_mask_min_height_m,
                                config.scene_segment.seed)
                    if config.scene_objects == "mask" else (None, "scene_objects: cloud"))
        info = {"cloud_source": sc.source, "intrinsics": sc.k_source, "n_points": len(sc.points_m),
                "seeds": planner_seeds(config)}
        cloud_file = getattr(scene.files, "cloud", None)
        if cloud_file is not None and config.scene_source == "cloud" and sc.source == "depth":  # it held no point
            info["cloud_note"] = f"{cloud_file}: no valid point; the depth image stood in"
        if obj is not None:  # the image mask's object, on the table around it
            plane = obj.plane
            seg = pc.Segmentation([obj.rows], plane, plane[:3].copy(), None, len(sc.points_m),
                                  info=obj.info)
            info["objects_from"] = obj.info
        else:  # the cloud's clusters above the support plane
            seg = pc.segment_cloud(sc.points_m, config.scene_segment, viewpoint)
            info["objects_from"] = {"source": "cloud", **({"mask": why} if config.scene_objects == "mask" else {})}
        t_seg = _ms(t1)
        info["n_objects"] = len(seg.clusters)
        if seg.warnings:
            info["warnings"] = list(seg.warnings)
        if not seg.clusters:
            return PlanResult([], reason=seg.reason, timing_ms={"cloud": t_cloud, "segmentation": t_seg},
                              info=info)
        t2 = time.perf_counter()
        cands = []
        # Cornell scenes show one object near the image centre: plan on the chosen clusters.
        picked = pick_clusters(seg.clusters, sc, config.scene_pick)[: config.scene_max_objects]
        seg = dataclasses.replace(seg, clusters=picked)
        objects = self._plan_objects(sc.points_m, seg, viewpoint, config, config.scene_segment.smooth)
        for k, rows, _obj, plan, _dt in objects:
            for og in plan.grasps:
                g2, uv = project_grasp(sc, og, rows, config.gripper, config.scene_opening_scale,
                                       config.scene_jaw)
                extra = {"object": k, "width_m": round(og.grasp.width, 5), "contacts_px": uv,
                         "contacts_m": np.round(og.contacts_m, 5).tolist(), **og.extra}
                if og.grasp.kind:
                    extra["kind"] = og.grasp.kind
                for key in ("primitive",):
                    if key in plan.info:
                        extra[key] = plan.info[key]
                cands.append((g2, extra))
        cands.sort(key=lambda ge: -ge[0].score)
        info["objects"] = [{"id": k, "n_points": int(len(rows)), **plan.info}
                           for k, rows, _o, plan, _d in objects]
        reason = None if cands else "no feasible grasp"
        return PlanResult([g for g, _ in cands], [e for _, e in cands], reason,
                          {"cloud": t_cloud, "segmentation": t_seg, "planning": _ms(t2)}, info)


def grasp_record(og: ObjectGrasp) -> dict:
    """The ``--cloud`` JSON form of one grasp (metres)."""
    g = og.grasp
    rec = {"pose": np.round(g.pose, 6).tolist(), "width": round(float(g.width), 6),
           "score": round(float(g.score), 6),
           "contacts": np.round(og.contacts_m, 6).tolist()}
    if g.kind:
        rec["kind"] = g.kind
    rec.update(og.extra)
    return rec


# --------------------------------------------------------------------------------------------
# ray-cast views of primitives (tests and benchmarks)


def look_at(eye_m, target_m, world_up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """``(4, 4)`` world -> camera transform for a camera at ``eye_m`` looking at ``target_m``
    (camera x right, y down, z forward)."""
    eye = np.asarray(eye_m, dtype=np.float64)
    z = unit(np.asarray(target_m, dtype=np.float64) - eye)
    x = unit(np.cross(z, world_up))
    y = np.cross(z, x)
    R = np.stack([x, y, z])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = -R @ eye
    return T


def camera_eye(distance_m: float, elevation_deg: float, azimuth_deg: float = -90.0,
               target_m=(0.0, 0.0, 0.0)) -> np.ndarray:
    """A camera position ``distance_m`` from ``target_m`` at the given elevation/azimuth."""
    el, az = math.radians(elevation_deg), math.radians(azimuth_deg)
    d = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    return np.asarray(target_m, dtype=np.float64) + distance_m * d


def primitive_mesh(kind: str, size, center=(0.0, 0.0, 0.0), yaw_deg: float = 0.0,
                   lying: bool = False):
    """A legacy Open3D mesh: ``box`` (size = (dx, dy, dz)), ``cylinder`` (radius, height),
    ``sphere`` (radius,), ``mug`` (radius, height; a cylinder with a torus handle at +x) or
    ``table`` (dx, dy, thickness; top face at z = 0). Placed with its base on z = 0 (unless
    ``center`` says otherwise), turned by ``yaw_deg`` about z; ``lying`` lays a cylinder along x.
    """
    import open3d as o3d

    G = o3d.geometry.TriangleMesh
    if kind == "box":
        dx, dy, dz = size
        m = G.create_box(dx, dy, dz)
        m.translate((-dx / 2, -dy / 2, 0.0))
    elif kind in ("cylinder", "mug"):
        r, h = size[0], size[1]
        m = G.create_cylinder(radius=r, height=h, resolution=96, split=4)  # axis z, centred
        if kind == "mug":
            handle = G.create_torus(torus_radius=0.3 * h, tube_radius=0.006, radial_resolution=40,
                                    tubular_resolution=16)
            handle.rotate(handle.get_rotation_matrix_from_xyz((math.pi / 2, 0.0, 0.0)), center=(0, 0, 0))
            handle.translate((r + 0.1 * h, 0.0, 0.0))
            m += handle
        if lying:
            m.rotate(m.get_rotation_matrix_from_xyz((0.0, math.pi / 2, 0.0)), center=(0, 0, 0))
            m.translate((0.0, 0.0, r))
        else:
            m.translate((0.0, 0.0, h / 2))
    elif kind == "sphere":
        r = size[0]
        m = G.create_sphere(radius=r, resolution=48)
        m.translate((0.0, 0.0, r))
    elif kind == "table":
        dx, dy, t = size
        m = G.create_box(dx, dy, t)
        m.translate((-dx / 2, -dy / 2, -t))
    else:
        raise UserError(f"unknown primitive mesh {kind!r}")
    if yaw_deg:
        m.rotate(m.get_rotation_matrix_from_xyz((0.0, 0.0, math.radians(yaw_deg))), center=(0, 0, 0))
    m.translate(center)
    m.compute_vertex_normals()
    return m


def render_view(meshes, K, world_to_cam: np.ndarray, width: int = IMAGE_W, height: int = IMAGE_H,
                noise_m: float = 0.0, seed: int = 0) -> np.ndarray:
    """Ray-cast legacy meshes with a pinhole camera (Open3D ``RaycastingScene``).

    Rays leave through pixel centres ``(col + 0.5, row + 0.5)``. Depth noise (Gaussian, std
    ``noise_m``) is added along each ray.

    Returns:
        ``(height, width, 3)`` float64 organized cloud in the camera frame, NaN where no hit.
    """
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    for m in meshes:
        scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(m))
    K = np.asarray(K, dtype=np.float64)
    u = np.arange(width) + 0.5
    v = np.arange(height) + 0.5
    uu, vv = np.meshgrid(u, v)
    d_cam = np.stack([(uu - K[0, 2]) / K[0, 0], (vv - K[1, 2]) / K[1, 1], np.ones_like(uu)], -1)
    R, t = world_to_cam[:3, :3], world_to_cam[:3, 3]
    eye = -R.T @ t
    d_world = d_cam.reshape(-1, 3) @ R  # R^T d for each row
    rays = np.concatenate([np.broadcast_to(eye, d_world.shape), d_world], axis=1).astype(np.float32)
    hit = scene.cast_rays(o3d.core.Tensor(rays))
    t_hit = hit["t_hit"].numpy().astype(np.float64).reshape(height, width)
    t_hit = np.where(np.isfinite(t_hit), t_hit, np.nan)
    if noise_m > 0:
        rng = np.random.default_rng(seed)
        t_hit = t_hit + rng.normal(0.0, noise_m, t_hit.shape) / np.linalg.norm(d_cam, axis=-1)
    return d_cam * t_hit[..., None]


def render_object(kind: str, size, *, distance_m: float = 0.7, elevation_deg: float = 45.0,
                  azimuth_deg: float = -90.0, yaw_deg: float = 0.0, lying: bool = False,
                  noise_m: float = 0.001, table: bool = True, seed: int = 0, K=None,
                  width: int = IMAGE_W, height: int = IMAGE_H) -> np.ndarray:
    """A camera-facing partial view of one primitive standing on a table (``(H, W, 3)``)."""
    K = cornell_K() if K is None else K
    meshes = [primitive_mesh(kind, size, yaw_deg=yaw_deg, lying=lying)]
    if table:
        meshes.append(primitive_mesh("table", (1.2, 1.2, 0.02)))
    target = (0.0, 0.0, 0.03)
    T = look_at(camera_eye(distance_m, elevation_deg, azimuth_deg, target), target)
    return render_view(meshes, K, T, width, height, noise_m, seed)
