"""Scene sampling, per-scene rendering and file writing, and :func:`generate_dataset`.

Randomness: every random choice comes from ``numpy.random.default_rng([seed, stream, k])`` with a
fixed stream per purpose (objects, sessions, scenes, backgrounds), so scene ``k`` is the same
whichever worker renders it and in whatever order: ``workers > 1`` gives the same bytes.
"""

from __future__ import annotations

import colorsys
import io
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from toolkit.cornell.pcd_text import format_pcd_ascii_bytes
from toolkit.io import (
    atomic_write_bytes,
    atomic_write_image,
    atomic_write_json,
    atomic_write_text,
    json_digest,
)
from toolkit.synth import meshes as M
from toolkit.synth import render as R
from toolkit.synth.config import COLOUR_KEYS, SEE_THROUGH_BLOCK_PX, SENSOR_KEYS, SynthConfig
from toolkit.synth.formats import format_rects
from toolkit.synth.shapes import SHAPES, ObjectModel
from toolkit.synth.truth import (
    grasp_truth,
    outline_features,
    polygon_mask,
    silhouette,
    top_face_truth,
)

STREAM_OBJECT, STREAM_SESSION, STREAM_SCENE, STREAM_BACKGROUND, STREAM_SEE_THROUGH = 11, 22, 33, 44, 55
FORMAT_VERSION = 3  # 2: goggles truth on the raised parts, jaws at least grasps.jaw_min_m; 3: a clear glass's depth sees through


def _rng(seed: int, stream: int, k: int) -> np.random.Generator:
    return np.random.default_rng([int(seed), stream, int(k)])


def _u(rng: np.random.Generator, lo_hi) -> float:
    lo, hi = lo_hi
    return float(rng.uniform(lo, hi))


# --------------------------------------------------------------------------------------------
# sampling (cheap, done in the parent process)


@dataclass(frozen=True)
class ObjectSpec:
    """One physical object of the library (it appears in several scenes)."""

    object_id: int
    category: str
    shape: str
    params: dict
    rgb: tuple[float, float, float]
    shape_seed: int
    pattern: str = "plain"
    rgb2: tuple[float, float, float] = (1.0, 1.0, 1.0)
    pattern_size_m: tuple[float, float] = (0.02, 0.02)
    depth_through: float = 0.0  # share of its pixels the depth sensor sees through (clear glass)

    def material(self, world_to_object: np.ndarray) -> R.Material:
        return R.Material(self.rgb, self.rgb2, self.pattern, self.pattern_size_m, world_to_object)


def sample_object(seed: int, k: int, cfg: SynthConfig) -> ObjectSpec:
    """Object ``k`` of the library: category by weight, sizes from its ranges, a colour."""
    rng = _rng(seed, STREAM_OBJECT, k)
    cats = cfg.category_table()
    names = sorted(cfg.objects.category_weights)
    w = np.array([float(cfg.objects.category_weights[n]) for n in names])
    name = names[int(rng.choice(len(names), p=w / w.sum()))]
    spec = cats[name]
    scale = _u(rng, cfg.objects.size_scale)
    params = {key: _u(rng, lo_hi) * scale for key, lo_hi in sorted(spec.items())
              if key != "shape" and key not in COLOUR_KEYS + SENSOR_KEYS}
    h = float(rng.random())
    s = _u(rng, cfg.objects.saturation)
    v = _u(rng, cfg.objects.value)
    rgb = tuple(float(c) for c in colorsys.hsv_to_rgb(h, s, v))
    shape_seed = int(rng.integers(2**31))
    pats = sorted(cfg.objects.pattern_weights)
    pw = np.array([float(cfg.objects.pattern_weights[p]) for p in pats])
    pattern = pats[int(rng.choice(len(pats), p=pw / pw.sum()))]
    # second colour: a lighter or darker, differently hued paint
    rgb2 = tuple(float(c) for c in colorsys.hsv_to_rgb((h + rng.uniform(0.15, 0.85)) % 1.0,
                                                       _u(rng, cfg.objects.saturation), 1.0 - 0.8 * v))
    extent = max(params.get("length_m", 0.0), 2 * params.get("radius_m", 0.0), 0.03)
    size = {"label": (0.2 * extent, 0.12 * extent), "stripes": (0.12 * extent, 0.0),
            "two_tone": (0.22 * extent, 0.0)}.get(pattern, (0.0, 0.0))
    if any(key in spec for key in COLOUR_KEYS):  # a low-contrast class: pale, clear, white
        # drawn after everything else, so the classes without an override keep their stream
        s = _u(rng, spec.get("colour_saturation", cfg.objects.saturation))
        v = _u(rng, spec.get("colour_value", cfg.objects.value))
        rgb = tuple(float(c) for c in colorsys.hsv_to_rgb(h, s, v))
        rgb2 = tuple(float(c) for c in colorsys.hsv_to_rgb(h, s, max(0.0, v - 0.08)))
    through = _u(rng, spec["depth_through"]) if "depth_through" in spec else 0.0  # last, as above
    return ObjectSpec(k, name, spec["shape"], params, rgb, shape_seed, pattern, rgb2, size, through)


def sample_session(seed: int, j: int, cfg: SynthConfig) -> R.Session:
    """Session ``j``: camera, table and light shared by its scenes and its background."""
    rng = _rng(seed, STREAM_SESSION, j)
    cc, tc = cfg.camera, cfg.table
    f = _u(rng, cc.focal_px)
    jit = cc.principal_jitter_px
    K = np.array([[f, 0.0, cc.width_px / 2 + rng.uniform(-jit, jit)],
                  [0.0, f, cc.height_px / 2 + rng.uniform(-jit, jit)], [0.0, 0.0, 1.0]])
    cam = R.Camera.looking_at(K, (0.0, 0.0, 0.0), _u(rng, cc.distance_m), math.radians(_u(rng, cc.tilt_deg)),
                              float(rng.uniform(0, 2 * math.pi)), math.radians(_u(rng, cc.roll_deg)),
                              cc.width_px, cc.height_px)
    size = (_u(rng, tc.size_x_m), _u(rng, tc.size_y_m))
    centre = (float(rng.uniform(-1, 1) * tc.offset_m[0]), float(rng.uniform(-1, 1) * tc.offset_m[1]))
    white = _u(rng, tc.table_albedo)
    tint = rng.uniform(-tc.table_tint, tc.table_tint, 3) + np.array([0.0, 0.0, 0.02])  # Kinect white is bluish
    table_rgb = tuple(float(v) for v in np.clip(white + tint, 0.0, 1.0))
    fl = _u(rng, tc.floor_albedo)
    floor_rgb = (fl * 1.08, fl, fl * 0.9)
    el = math.radians(_u(rng, tc.light_elevation_deg))
    az = float(rng.uniform(0, 2 * math.pi))
    light = (math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el))
    texture_seed = int(rng.integers(2**31))
    # drawn last, so the draws above (and every earlier set) stay as they were
    light_rgb = _u(rng, tc.exposure) * (1.0 + rng.uniform(-tc.illuminant_tint, tc.illuminant_tint, 3))
    return R.Session(j + 1, cam, centre, size, tc.thickness_m, table_rgb, floor_rgb, light,
                     texture_seed, tuple(float(v) for v in light_rgb))


def scene_layout(n_scenes: int, cfg: SynthConfig) -> tuple[list[int], list[int], int, int]:
    """Object and session index of every scene (contiguous runs, like Cornell's sessions)."""
    n_objects = max(1, int(math.ceil(n_scenes / max(1, cfg.objects.scenes_per_object))))
    per_bg = max(1, cfg.table.scenes_per_background)
    objects = [i * n_objects // n_scenes for i in range(n_scenes)]
    sessions = [i // per_bg for i in range(n_scenes)]
    return objects, sessions, n_objects, (n_scenes + per_bg - 1) // per_bg


def scene_name(i: int, cfg: SynthConfig) -> tuple[str, str]:
    """``(folder, image_id)`` of scene ``i``: ``("01", "pcd0100")``."""
    number = cfg.output.first_number + i
    return f"{1 + i // cfg.output.scenes_per_folder:02d}", f"pcd{number:04d}"


# --------------------------------------------------------------------------------------------
# one scene


def build_object(spec: ObjectSpec, session: R.Session, cfg: SynthConfig) -> ObjectModel:
    """The object's mesh and grasp knowledge, tessellated for this session's image scale."""
    px_per_m = float(session.camera.K[0, 0]) / float(np.linalg.norm(session.camera.C))

    def res(radius_m: float) -> int:
        return M.segments_for(radius_m, px_per_m * 1.15, cfg.truth.chord_px)

    return SHAPES[spec.shape](spec.params, res, np.random.default_rng(spec.shape_seed))


def _pose(yaw: float, x: float, y: float) -> np.ndarray:
    T = np.eye(4)
    c, s = math.cos(yaw), math.sin(yaw)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:2, 3] = (x, y)
    return T


def place_object(model: ObjectModel, session: R.Session, rng: np.random.Generator, cfg: SynthConfig):
    """Random yaw and table position with the silhouette inside the image margins.

    Returns:
        ``(T_world_object (4, 4), parts_world, silhouette polygon)``.
    """
    margin = cfg.table.image_margin_px
    cam = session.camera
    jx, jy = cfg.table.placement_m
    for attempt in range(30):
        shrink = 1.0 - attempt / 30.0
        T = _pose(float(rng.uniform(0, 2 * math.pi)), float(rng.uniform(-jx, jx)) * shrink,
                  float(rng.uniform(-jy, jy)) * shrink)
        parts = [p.transformed(T) for p in model.parts]
        poly = silhouette(parts, cam)
        x0, y0, x1, y1 = poly.bounds
        if x0 >= margin and y0 >= margin and x1 <= cam.width - margin and y1 <= cam.height - margin:
            return T, parts, poly
    return T, parts, poly


@dataclass
class SceneResult:
    """Everything one scene produces (arrays for the files, the JSON record)."""

    rgb: np.ndarray  # (H, W, 3) uint8 RGB
    depth_m: np.ndarray  # (H, W) float32 inpainted range
    cloud_text: bytes  # empty when output.write_clouds is false
    mask: np.ndarray  # (H, W) bool
    positives: np.ndarray  # (P, 4, 2) corners as written
    negatives: np.ndarray  # (Q, 4, 2)
    record: dict
    z_clean_m: np.ndarray  # (H, W) float32 noise-free camera depth, inf on no hit
    ray_dirs: np.ndarray  # (H, W, 3) camera-frame ray directions (z = 1)
    points_mm: np.ndarray  # (N, 3) float32 as written
    index: np.ndarray  # (N,) int64

    @property
    def range_clean_m(self) -> np.ndarray:
        """``(H, W)`` float32 noise-free range (m) before holes and noise, inf on no hit."""
        return (self.z_clean_m * np.linalg.norm(self.ray_dirs, axis=2)).astype(np.float32)


def _round(x, nd: int = 4):
    if isinstance(x, dict):
        return {k: _round(v, nd) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_round(v, nd) for v in x]
    if isinstance(x, np.ndarray):
        return _round(x.tolist(), nd)
    if isinstance(x, (float, np.floating)):
        return round(float(x), nd) + 0.0  # + 0.0 turns -0.0 into 0.0
    if isinstance(x, np.integer):
        return int(x)
    return x


def _rect_corners(recs: list[dict], decimals: int) -> tuple[np.ndarray, list[dict]]:
    """Corners rounded as written, and the records recomputed from them (what a reader sees)."""
    from toolkit.geometry import corners_to_rect, rect_to_corners

    if not recs:
        return np.zeros((0, 4, 2)), []
    c = np.round(np.stack([rect_to_corners(r["x"], r["y"], r["angle_rad"], r["width"], r["height"]) for r in recs]),
                 decimals)
    params = corners_to_rect(c)
    out = [{"x": p[0], "y": p[1], "angle_rad": p[2], "width": p[3], "height": p[4], "kind": r["kind"],
            "corners": ci} for p, r, ci in zip(params, recs, c)]
    return c, out


def inpaint_depth(range_m: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Fill pixels without a point like the common Cornell script (``cv2.inpaint``, Navier-Stokes,
    radius 1); valid pixels keep their value exactly."""
    d = np.where(valid, range_m, 0.0).astype(np.float32)
    holes = (~valid).astype(np.uint8)
    if not holes.any():
        return d
    filled = cv2.inpaint(d, holes, 1, cv2.INPAINT_NS)
    return np.where(valid, d, filled).astype(np.float32)


def see_through(view: R.View, table_z_m: np.ndarray, share: float, rng: np.random.Generator) -> np.ndarray:
    """The depth the sensor measures on a transparent object: in blocks of
    ``SEE_THROUGH_BLOCK_PX`` covering about ``share`` of the object's pixels its light passes
    through and the table behind is measured (``table_z_m``: the empty table's depth, flat or
    ``(H, W)``).

    Returns:
        ``(H, W)`` z in metres: ``view.z_m`` with those pixels the table's (the pixels' kinds,
        and with them the sensor's edge holes, stay the object's).
    """
    h, w = view.kind.shape
    b = SEE_THROUGH_BLOCK_PX
    blocks = rng.random((h // b + 1, w // b + 1)) < share
    through = np.repeat(np.repeat(blocks, b, axis=0), b, axis=1)[:h, :w] & (view.kind == R.OBJECT)
    return np.where(through, np.asarray(table_z_m).reshape(h, w), view.z_m)


def sensor_cloud(view: R.View, camera: R.Camera, rng: np.random.Generator, cfg: SynthConfig,
                 z_m: np.ndarray | None = None):
    """The depth sensor's output for a view: noisy points with holes, as written (``z_m``: the
    depth it measures where that is not the view's, :func:`see_through`).

    Returns:
        ``(points_mm (N, 3) float32, index (N,) int64, range image (H, W) float32 with 0 where
        no point)``; points are camera-frame millimetres rounded to ``output.cloud_decimals``,
        taken from object and table pixels (and the floor when ``output.cloud_floor``).
    """
    d_cam = camera.ray_dirs_camera()
    z_noisy = R.noisy_depth(view.z_m if z_m is None else z_m, rng, cfg.noise)
    holes = R.depth_holes(view.kind, rng, cfg.noise)
    keep = (view.kind == R.OBJECT) | (view.kind == R.TABLE) | ((view.kind == R.FLOOR) & cfg.output.cloud_floor)
    valid = keep & ~holes & np.isfinite(z_noisy)
    index = np.flatnonzero(valid.ravel()).astype(np.int64)
    pts_m = d_cam.reshape(-1, 3)[index] * z_noisy.ravel()[index, None]
    points_mm = np.round((pts_m * 1000.0).astype(np.float32).astype(np.float64),
                         cfg.output.cloud_decimals).astype(np.float32)
    range_px = np.zeros(valid.size, np.float32)
    range_px[index] = (np.linalg.norm(points_mm.astype(np.float64), axis=1) / 1000.0).astype(np.float32)
    return points_mm, index, range_px.reshape(valid.shape)


def _scene_record(i: int, spec: ObjectSpec, session: R.Session, T: np.ndarray, poly, mask: np.ndarray,
                  truth: dict, n_points: int, cfg: SynthConfig) -> dict:
    """The ``synth.json`` entry of one scene (floats rounded to 4 decimals)."""
    cam = session.camera
    folder, image_id = scene_name(i, cfg)
    T_cw = cam.world_to_camera()
    ext = poly.geoms[0] if hasattr(poly, "geoms") else poly
    record = {
        "id": image_id,
        "folder": folder,
        "object_id": spec.object_id,
        "category": spec.category,
        "shape": spec.shape,
        "background": f"pcdb_{session.number:04d}.png",
        "session": session.number,
        "camera": {"K": cam.K, "world_to_camera": T_cw, "camera_to_world": cam.camera_to_world(),
                   "width": cam.width, "height": cam.height},
        "object_to_world": T,
        "object_to_camera": T_cw @ T,
        "object_rgb": list(spec.rgb),
        **({"depth_through": spec.depth_through} if spec.depth_through > 0 else {}),
        "object_pattern": {"kind": spec.pattern, "rgb2": list(spec.rgb2), "size_m": list(spec.pattern_size_m)},
        "light_dir_world": list(session.light_dir),
        "light_rgb": list(session.light_rgb),
        "mask": f"{folder}/{image_id}mask.png",
        "mask_area_px": int(mask.sum()),
        "bbox_xyxy": list(poly.bounds),
        "silhouette": {"exterior": np.asarray(ext.exterior.coords)[:-1],
                       "holes": [np.asarray(h.coords)[:-1] for h in ext.interiors]},
        **truth,
        "n_points": int(n_points),
    }
    return _round(record)


def render_scene(i: int, seed: int, spec: ObjectSpec, session: R.Session, cfg: SynthConfig) -> SceneResult:
    """Render scene ``i`` and derive its truth (pure: no files)."""
    rng = _rng(seed, STREAM_SCENE, i)
    model = build_object(spec, session, cfg)
    T, parts, poly = place_object(model, session, rng, cfg)
    view = R.render(session, M.merge(parts), spec.material(np.linalg.inv(T)), cfg.table)
    mask = view.kind == R.OBJECT
    rgb = R.to_uint8(view.shade, rng, cfg.noise.rgb_blur_px, cfg.noise.rgb_sigma)
    sensed_z = None
    if spec.depth_through > 0:  # clear: the depth sensor sees the table through the object
        sensed_z = see_through(view, R.table_view(session, cfg.table).z_m, spec.depth_through,
                               _rng(seed, STREAM_SEE_THROUGH, i))  # its own stream: the rest as without
    points_mm, index, range_img = sensor_cloud(view, session.camera, rng, cfg, sensed_z)
    cloud_text = (format_pcd_ascii_bytes(points_mm, rgb.reshape(-1, 3)[index], index, cfg.output.cloud_decimals)
                  if cfg.output.write_clouds else b"")
    depth = inpaint_depth(range_img, range_img > 0)
    # a tall object's grasps close across its top face: the truth's chords are taken on the
    # face's projection (the sides seen in perspective are no part of a top-down grasp)
    # a strap lying flat is no grasp, and a jaw may come down over it: the chords are taken on
    # the raised parts' silhouette
    top = model.info.get("top_face_outline")
    if top is not None:
        gpoly, gmask = top_face_truth(top, model.height_m, T, session.camera)
    elif model.flat_parts:
        gpoly = silhouette(parts[:-model.flat_parts], session.camera)
        gmask = mask & polygon_mask(gpoly, mask.shape)
    else:
        gpoly, gmask = poly, mask
    pos, neg = grasp_truth(model, T, session.camera, gpoly, gmask, cfg.grasps, rng)
    pos_c, pos_r = _rect_corners(pos, cfg.output.rect_decimals)
    neg_c, neg_r = _rect_corners(neg, cfg.output.rect_decimals)
    edges, corners = outline_features(poly, cfg.truth)
    truth = {"edges": edges, "corners": corners, "positives": pos_r, "negatives": neg_r}
    if top is not None:
        truth["top_face"] = np.asarray(gpoly.exterior.coords)[:-1]
    record = _scene_record(i, spec, session, T, poly, mask, truth, len(index), cfg)
    return SceneResult(rgb, depth, cloud_text, mask, pos_c, neg_c, record, view.z_m,
                       session.camera.ray_dirs_camera(), points_mm, index)


def render_background(j: int, seed: int, session: R.Session, cfg: SynthConfig) -> np.ndarray:
    """``(H, W, 3)`` uint8 RGB of the session's empty table."""
    rng = _rng(seed, STREAM_BACKGROUND, j)
    view = R.render(session, None, None, cfg.table)
    return R.to_uint8(view.shade, rng, cfg.noise.rgb_blur_px, cfg.noise.rgb_sigma)


def _tiff_bytes(depth: np.ndarray) -> bytes:
    import tifffile

    buf = io.BytesIO()
    tifffile.imwrite(buf, depth.astype(np.float32), photometric="minisblack")
    return buf.getvalue()


def write_scene(out: Path, res: SceneResult, cfg: SynthConfig) -> None:
    """Write one scene's Cornell files (and its mask PNG) into ``out/<folder>/``."""
    rec = res.record
    d = out / rec["folder"]
    stem = d / rec["id"]
    atomic_write_image(f"{stem}r.png", cv2.cvtColor(res.rgb, cv2.COLOR_RGB2BGR))
    atomic_write_bytes(f"{stem}d.tiff", _tiff_bytes(res.depth_m))
    if cfg.output.write_clouds:
        atomic_write_bytes(f"{stem}.txt", res.cloud_text)
    atomic_write_text(f"{stem}cpos.txt", format_rects(res.positives, cfg.output.rect_decimals, cfg.output.crlf))
    atomic_write_text(f"{stem}cneg.txt", format_rects(res.negatives, cfg.output.rect_decimals, cfg.output.crlf))
    atomic_write_image(f"{stem}mask.png", res.mask.astype(np.uint8) * 255)


# --------------------------------------------------------------------------------------------
# the whole set


@dataclass(frozen=True)
class _Plan:
    seed: int
    n_scenes: int
    cfg: SynthConfig
    out: str

    def objects_sessions(self):
        obj_of, ses_of, n_obj, n_ses = scene_layout(self.n_scenes, self.cfg)
        return obj_of, ses_of, n_obj, n_ses


def _init_worker() -> None:
    """Pool workers cast rays single-threaded: the pool already keeps every core busy."""
    R.CAST_THREADS = 1


def _task(plan: _Plan, args: tuple) -> dict | None:
    """Executor task: ``("scene", i)`` writes a scene and returns its record; ``("bg", j)`` a background."""
    kind, k = args
    cfg = plan.cfg
    out = Path(plan.out)
    obj_of, ses_of, _, _ = plan.objects_sessions()
    if kind == "bg":
        session = sample_session(plan.seed, k, cfg)
        rgb = render_background(k, plan.seed, session, cfg)
        atomic_write_image(_background_path(out, plan.seed, k, cfg, session), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        return None
    spec = sample_object(plan.seed, obj_of[k], cfg)
    session = sample_session(plan.seed, ses_of[k], cfg)
    res = render_scene(k, plan.seed, spec, session, cfg)
    write_scene(out, res, cfg)
    atomic_write_json(out / RECORDS_DIR / f"{res.record['id']}.json", res.record)  # last: the scene is done
    return res.record


def generate_dataset(out_dir, n_scenes: int = 100, seed: int = 0, config: SynthConfig | None = None,
                     workers: int = 1, progress: bool = False, executor=None, overwrite: bool = False) -> Path:
    """Write a synthetic Cornell-layout dataset (see :mod:`toolkit.synth` for the layout).

    Resumable: each scene writes its files, then its record (``.synth-records/<id>.json``); a run
    stopped in any way (Ctrl-C, SIGKILL, a failed task) and started again with the same seed,
    scene count and config renders only what is missing and writes the same bytes as one
    uninterrupted run. A finished set asked for again is reused as it is (``overwrite`` renders
    everything again); another seed, count or config replaces the earlier set's files.

    Args:
        out_dir: target folder (created; existing files of the same names are replaced).
        n_scenes: number of scenes (ids ``pcd0100`` upward).
        seed: master seed; the same seed and config give the same bytes in every file.
        config: settings (defaults when None).
        workers: processes (1 = in this process); the output does not depend on it. Workers are
            spawned (not forked), so a script calling this with ``workers > 1`` needs the usual
            ``if __name__ == "__main__":`` guard. Ignored when ``executor`` is given.
        progress: show a progress bar (tqdm, on stderr).
        executor: a :class:`toolkit.executor.ExecutorSpec` (local pool or Ray); the output does
            not depend on it.
        overwrite: render every scene again, even those a previous run of this plan finished.

    Raises:
        UserError: bad sizes, a folder that is not an earlier synth output, or a scene whose
            task failed (raised, or its worker died more often than the executor retries).

    Returns:
        ``out_dir`` as a Path.
    """
    from toolkit import __version__
    from toolkit.config import to_dict
    from toolkit.errors import UserError

    cfg = config or SynthConfig()
    if n_scenes < 1:
        raise UserError(f"synth: need at least 1 scene, got {n_scenes}")
    limit = min(99 * cfg.output.scenes_per_folder, 10000 - cfg.output.first_number)
    if n_scenes > limit:  # two-digit folders and four-digit ids, as Cornell readers expect
        raise UserError(f"synth: at most {limit} scenes with these output settings, got {n_scenes}")
    out = Path(out_dir)
    key = plan_key(int(seed), int(n_scenes), cfg)
    done = _prepare_folder(out, key, cfg, overwrite)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out / RUN_MARKER, {"plan_key": key, "seed": int(seed), "n_scenes": int(n_scenes)})
    plan = _Plan(int(seed), int(n_scenes), cfg, str(out))
    obj_of, ses_of, n_obj, n_ses = plan.objects_sessions()
    names = [scene_name(i, cfg)[1] for i in range(n_scenes)]
    tasks = [("scene", i) for i in range(n_scenes) if names[i] not in done] \
        + [("bg", j) for j in range(n_ses) if not _background_path(out, plan.seed, j, cfg).is_file()]
    if done and progress:
        print(f"synth: resuming, {len(done)} of {n_scenes} scenes already written in {out}", file=sys.stderr)
    from toolkit.executor import ExecutorSpec, map_ordered

    spec = executor or ExecutorSpec("local", max(1, int(workers)))
    failed: list[str] = []

    def on_error(task: tuple, reason: str) -> None:
        failed.append(f"{'scene' if task[0] == 'scene' else 'background'} {task[1]}: {reason}")

    # spawn, not fork: the parent may hold threads (Open3D, torch); workers cast rays single-threaded
    results = list(map_ordered(_task, tasks, shared=plan, spec=spec, on_error=on_error, progress=progress,
                               desc="synth", unit="task", start_method="spawn", initializer=_init_worker))
    if failed:
        raise UserError(f"synth: {len(failed)} task(s) failed, first {failed[0]}")
    fresh = {r["id"]: r for r in results if r is not None}
    records = [fresh[n] if n in fresh else done[n] for n in names]
    specs = [sample_object(seed, k, cfg) for k in range(n_obj)]

    z_lines = [f"{r['id'][3:]} {r['object_id']} {r['category'].replace(' ', '_')} {r['folder']}/{r['id']}r.png"
               for r in records]
    atomic_write_text(out / "z.txt", "\n".join(z_lines) + "\n")
    mapping = [f"{r['id']}r.png {r['background']}" for r in records]
    atomic_write_text(out / "backgroundMapping.txt", "\n".join(mapping) + "\n")
    meta = {
        "generator": "toolkit.synth",
        "format_version": FORMAT_VERSION,
        "toolkit_version": __version__,
        "seed": int(seed),
        "n_scenes": int(n_scenes),
        "conventions": CONVENTIONS,
        "config": to_dict(cfg),
        "objects": [_round({"object_id": s.object_id, "category": s.category, "shape": s.shape,
                            "params_m": s.params, "rgb": list(s.rgb), "pattern": s.pattern,
                            "rgb2": list(s.rgb2)}) for s in specs],
        "scenes": {r["id"]: r for r in records},
    }
    atomic_write_json(out / "synth.json", meta, indent=1)
    _remove_bookkeeping(out)
    return out


CONVENTIONS = {
    "pixels": "x right, y down, origin at the top-left corner of the top-left pixel; pixel (col, row) "
              "covers [col, col+1) x [row, row+1)",
    "cloud": "pcdXXXX.txt: PCD v0.7 ASCII, fields x y z rgb index; CAMERA frame (x right, y down, z "
             "forward), millimetres (Cornell ships a robot frame); rgb = PCL packed float "
             "(bits 0x00RRGGBB); index = row * 640 + col; only object and table pixels with a depth "
             "reading are points",
    "depth": "pcdXXXXd.tiff: float32 (480, 640) range in metres = |point_mm| / 1000 at pixels with a "
             "point, other pixels filled by cv2.inpaint (Navier-Stokes, radius 1) like the common script",
    "rects": "pcdXXXXcpos.txt / cneg.txt: 4 lines 'x y' per rectangle, CRLF line ends, 2 decimals; "
             "p0->p1 is the gripper's closing direction (opening width), p1->p2 the jaw",
    "mask": "pcdXXXXmask.png: uint8 255 where the pixel centre's ray hits the object, else 0",
    "edges": "straight pieces of the exact projected silhouette, image pixels",
    "corners": "silhouette vertices turning >= truth.sharp_corner_deg (curved=false; runs joined by sides "
               "shorter than truth.corner_merge_px are one corner), or smooth bends between two edges "
               "(curved=true)",
    "poses": "4x4 matrices; world frame: metres, z up, table top z = 0; object frame: z up, resting on z = 0",
    "z.txt": "image number, object id, category (spaces as _), scene image path",
}


SCENE_SUFFIXES = ("r.png", "d.tiff", ".txt", "cpos.txt", "cneg.txt", "mask.png")


#: a run in progress: ``{"plan_key", "seed", "n_scenes"}`` (removed when the set is complete)
RUN_MARKER = ".synth-run.json"
#: per-scene records of a run in progress, written after each scene's files
RECORDS_DIR = ".synth-records"


def plan_key(seed: int, n_scenes: int, cfg: SynthConfig) -> str:
    """Digest of what determines every byte of a set (a resumed run must match it)."""
    from toolkit.config import to_dict

    return json_digest({"seed": seed, "n_scenes": n_scenes, "config": to_dict(cfg), "format_version": FORMAT_VERSION})


def _background_path(out: Path, seed: int, j: int, cfg: SynthConfig, session: R.Session | None = None) -> Path:
    session = session or sample_session(seed, j, cfg)
    return out / "backgrounds" / f"pcdb_{session.number:04d}.png"


def _read_json(path: Path):
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def _finished_records(out: Path, key: str, cfg: SynthConfig) -> dict[str, dict]:
    """Records of the scenes already written for plan ``key`` (from a finished ``synth.json`` or a
    run in progress), by scene id; only scenes whose files are all there count."""
    records: dict[str, dict] = {}
    meta = _read_json(out / "synth.json")
    if isinstance(meta, dict) and isinstance(meta.get("scenes"), dict) and isinstance(meta.get("config"), dict):
        from toolkit.config import from_dict
        from toolkit.errors import UserError

        try:
            same = plan_key(int(meta["seed"]), int(meta["n_scenes"]), from_dict(SynthConfig, meta["config"]))
        except (KeyError, TypeError, ValueError, UserError):
            same = None
        if same == key and meta.get("format_version") == FORMAT_VERSION:  # an older format is redone
            records.update({str(k): v for k, v in meta["scenes"].items() if isinstance(v, dict)})
    marker = _read_json(out / RUN_MARKER)
    if isinstance(marker, dict) and marker.get("plan_key") == key and (out / RECORDS_DIR).is_dir():
        for p in sorted((out / RECORDS_DIR).glob("*.json")):
            rec = _read_json(p)
            if isinstance(rec, dict) and rec.get("id") == p.stem:
                records[p.stem] = rec
    return {k: r for k, r in records.items() if _scene_files_present(out, r, cfg)}


def _scene_files_present(out: Path, rec: dict, cfg: SynthConfig) -> bool:
    stem = out / str(rec.get("folder", "")) / str(rec.get("id", ""))
    return all(Path(f"{stem}{suffix}").is_file() for suffix in SCENE_SUFFIXES
               if suffix != ".txt" or cfg.output.write_clouds)


def _prepare_folder(out: Path, key: str, cfg: SynthConfig, overwrite: bool) -> dict[str, dict]:
    """Make ``out`` ready for plan ``key`` and return the scenes already finished for it.

    An earlier set or run of the same plan is resumed (its stray temporary files removed; nothing
    is resumed with ``overwrite``); one of another plan loses exactly the files it listed (so a
    smaller new set leaves no stale scenes); any other non-empty folder is refused.

    Raises:
        UserError: ``out`` is a file, or a non-empty folder that is not a synth output.
    """
    from toolkit.errors import UserError
    from toolkit.io import remove_stray_temporaries

    if out.exists() and not out.is_dir():
        raise UserError(f"{out}: exists and is not a folder")
    if not out.is_dir() or not any(out.iterdir()):
        return {}
    if not (out / "synth.json").is_file() and not (out / RUN_MARKER).is_file():
        raise UserError(f"{out}: folder is not empty and holds no synth.json; choose an empty or new folder")
    remove_stray_temporaries(out)
    done = {} if overwrite else _finished_records(out, key, cfg)
    if not done:
        _clear_previous(out)
    return done


def _clear_previous(out: Path) -> None:
    """Remove an earlier set's or run's files (those its ``synth.json`` or records list).

    Raises:
        UserError: a ``synth.json`` that grasptk did not write.
    """
    from toolkit.errors import UserError

    scenes: list[dict] = []
    meta_path = out / "synth.json"
    if meta_path.is_file():
        try:
            old = json.loads(meta_path.read_text(encoding="utf-8"))
            scenes = list(old["scenes"].values())
        except (ValueError, KeyError, TypeError, AttributeError):
            raise UserError(f"{meta_path}: not a synth.json written by grasptk synth; choose another folder") from None
    for p in sorted((out / RECORDS_DIR).glob("*.json")) if (out / RECORDS_DIR).is_dir() else []:
        rec = _read_json(p)
        if isinstance(rec, dict):
            scenes.append(rec)
    for rec in scenes:
        stem = out / str(rec.get("folder", "")) / str(rec.get("id", ""))
        for suffix in SCENE_SUFFIXES:
            Path(f"{stem}{suffix}").unlink(missing_ok=True)
        if rec.get("background"):
            (out / "backgrounds" / str(rec["background"])).unlink(missing_ok=True)
    for name in ("z.txt", "backgroundMapping.txt", "synth.json", "preview.png"):
        (out / name).unlink(missing_ok=True)
    _remove_bookkeeping(out)


def _remove_bookkeeping(out: Path) -> None:
    """Drop the run marker and per-scene records (the set is complete, or being replaced)."""
    import shutil

    shutil.rmtree(out / RECORDS_DIR, ignore_errors=True)
    (out / RUN_MARKER).unlink(missing_ok=True)


def load_truth(root) -> dict:
    """``synth.json`` of a generated set (see :data:`CONVENTIONS`).

    Raises:
        InputFileError: missing or not JSON.
    """
    from toolkit.errors import InputFileError

    path = Path(root) / "synth.json"
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputFileError(path, "not found (not a grasptk synth output?)") from None
    except ValueError as exc:
        raise InputFileError(path, f"not valid JSON: {exc}") from None


def read_mask(root, record: dict) -> np.ndarray:
    """``(480, 640)`` bool object mask of a scene record from :func:`load_truth`.

    Raises:
        InputFileError: the mask PNG is missing or unreadable.
    """
    from toolkit.errors import InputFileError

    path = Path(root) / record["mask"]
    m = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if m is None:
        raise InputFileError(path, "missing or not a PNG image")
    return m > 0
