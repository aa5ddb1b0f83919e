"""Synthetic Cornell-layout generator: determinism, truth checks against the rendered mask, cloud /
depth / image agreement, reader compatibility, CLI. Uses the session fixture ``synth_root``
(24 scenes, seed 7) plus a few tiny extra sets."""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from toolkit.cornell.pcd_text import fixed_point_rows, format_pcd_ascii_bytes, pack_rgb_float
from toolkit.geometry import Grasp2D, project_points
from toolkit.synth import SynthConfig, generate_dataset, load_truth, read_mask
from toolkit.synth import dataset as D
from toolkit.synth import meshes as M
from toolkit.synth import shapes as S
from toolkit.synth.config import DEFAULT_CATEGORIES, ObjectConfig
from toolkit.synth.formats import format_rects
from toolkit.synth.truth import on_mask

SEED = 7  # tests/conftest.py SYNTH_SEED


def _meta(root: Path) -> dict:
    return load_truth(root)


def _mask(root: Path, rec: dict) -> np.ndarray:
    m = read_mask(root, rec)
    assert m.shape == (480, 640)
    return m


def _digests(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


# --------------------------------------------------------------------------------------------
# formats and small pure pieces


def test_fast_pcd_writer_matches_python_formatting_byte_for_byte():
    from toolkit.cornell.reader import format_pcd_ascii, parse_pcd_ascii

    rng = np.random.default_rng(3)
    n = 500
    p = rng.normal(0, 500, (n, 3)).astype(np.float32)
    p[:6] = [[-0.0001, 0.0, 0.0004], [-0.0006, 1e-7, -0.0], [123456.789, -99999.9995, 0.0005],
             [0.0, 5.0, -5.0], [1.0, 2.0, 3.0], [-1234.5678, 999.9996, -0.5]]
    rgb = rng.integers(0, 256, (n, 3), dtype=np.uint8)
    rgb[0], rgb[1], rgb[2] = (0, 0, 0), (1, 2, 3), (255, 255, 255)
    idx = rng.integers(0, 640 * 480, n)
    fast = format_pcd_ascii_bytes(p, rgb, idx)
    packed = pack_rgb_float(rgb)
    body = "".join("%.3f %.3f %.3f %.9g %d\n" % (float(a), float(b), float(c), float(q), int(i))  # noqa: UP031 (the oracle is %-formatting)
                   for (a, b, c), q, i in zip(p, packed, idx))
    assert fast.endswith(body.encode()) and fast.count(b"\n") == n + 11
    assert fast == format_pcd_ascii(p, rgb, idx).encode()
    back = parse_pcd_ascii(fast)
    np.testing.assert_array_equal(back.rgb, rgb)
    np.testing.assert_array_equal(back.index, idx)
    np.testing.assert_allclose(back.points_mm, p, atol=6e-4)


@pytest.mark.parametrize("value, decimals, text", [
    (0.0, 3, "0.000"), (-0.0001, 3, "-0.000"), (12.3456, 3, "12.346"), (-7.5, 1, "-7.5"),
    (1000.0, 3, "1000.000"), (307199, 0, "307199"), (0, 0, "0"), (-42, 0, "-42"),
])
def test_fixed_point_rows_hand_values(value, decimals, text):
    arr = np.array([value], dtype=np.float32 if isinstance(value, float) else np.int64)
    col = fixed_point_rows(arr, decimals)[:, 0]
    assert bytes(col[col != 0]).decode() == text


def test_format_rects_cornell_layout():
    corners = np.array([[[1, 2], [3.5, 2], [3.5, 4.25], [1, 4.25]]], float)
    assert format_rects(corners, 2, crlf=True) == "1.00 2.00\r\n3.50 2.00\r\n3.50 4.25\r\n1.00 4.25\r\n"
    assert format_rects(np.zeros((0, 4, 2))) == ""


def test_ear_clip_l_shape_area_and_count():
    xy = np.array([[0, 0], [4, 0], [4, 1], [1, 1], [1, 3], [0, 3]], float)  # area 4 + 2 = 6
    tri = M.ear_clip(xy)
    assert tri.shape == (4, 3)
    area = sum(abs(M.polygon_area(xy[t])) for t in tri)
    assert area == pytest.approx(6.0)


def test_rectangle_grasps_are_across_the_short_side():
    # 0.12 x 0.04 rectangle: across y (width 0.04) at the overlap middle and at 22 % / 78 % of it
    xy = np.array([[-0.06, -0.02], [0.06, -0.02], [0.06, 0.02], [-0.06, 0.02]])
    g = S.polygon_grasps(xy, z=0.01)
    assert g[0].kind == "parallel_faces"
    assert abs(g[0].dir[1]) == pytest.approx(1.0) and g[0].point_m == pytest.approx((0.0, 0.0, 0.01))
    across_y = [c for c in g if abs(c.dir[1]) > 0.99]
    assert sorted(round(c.point_m[0], 4) for c in across_y) == [-0.0336, 0.0, 0.0336]  # -0.06 + 0.22 * 0.12


def test_triangle_falls_back_to_vertex_face_grasps():
    xy = np.array([[0.0, 0.0], [0.06, 0.0], [0.02, 0.05]])
    g = S.polygon_grasps(xy, z=0.0)
    assert g and all(c.kind == "vertex_face" for c in g)


# --------------------------------------------------------------------------------------------
# determinism


def test_same_seed_same_bytes_any_workers(synth_root, tmp_path):
    a = generate_dataset(tmp_path / "a", n_scenes=2, seed=SEED, workers=2)
    b = generate_dataset(tmp_path / "b", n_scenes=2, seed=SEED, workers=1)
    da, db = _digests(a), _digests(b)
    assert da == db and len(da) == 2 * 6 + 4  # 6 files per scene + bg, z, mapping, synth.json
    # scenes depend only on (seed, scene, object, session): the first 2 of the 24-scene fixture match
    full = _digests(synth_root)
    for name, digest in da.items():
        if name.startswith("01/") or name.startswith("backgrounds/"):
            assert full[name] == digest, name
    assert _meta(a)["scenes"]["pcd0101"] == _meta(synth_root)["scenes"]["pcd0101"]


def test_different_seed_gives_different_scenes(synth_root, tmp_path):
    other = generate_dataset(tmp_path / "c", n_scenes=1, seed=SEED + 1)
    for suffix in ("r.png", "cpos.txt", ".txt", "d.tiff"):
        assert (other / "01" / f"pcd0100{suffix}").read_bytes() != (synth_root / "01" / f"pcd0100{suffix}").read_bytes()


# --------------------------------------------------------------------------------------------
# truth against the rendered mask


def test_layout_and_reader_have_no_problems(synth_root):
    from toolkit.cornell import CornellDataset

    ds = CornellDataset(synth_root)
    assert ds.ids == [f"pcd{100 + i:04d}" for i in range(24)]
    meta = _meta(synth_root)
    assert len(meta["scenes"]) == 24
    objects = ds.objects
    assert objects is not None and len(objects) == 24
    assert len({o.object_id for o in objects.values()}) == 6  # 4 scenes per object
    scene = ds.scene("pcd0100")
    assert scene.rgb().shape == (480, 640, 3) and scene.depth().dtype == np.float32
    assert scene.background_rgb() is not None and scene.object.category == meta["scenes"]["pcd0100"]["category"].replace(" ", "_")
    try:
        from toolkit.cornell.validate import inspect_dataset
    except ImportError:  # pragma: no cover - the validator lands separately
        return
    rep = inspect_dataset(ds)
    assert rep["problems"] == [] and rep["scenes"] == 24
    assert all(v == 0 for v in rep["missing"].values()), rep["missing"]
    n_pos = sum(len(r["positives"]) for r in meta["scenes"].values())
    n_neg = sum(len(r["negatives"]) for r in meta["scenes"].values())
    assert rep["positive"] == n_pos and rep["negative"] == n_neg
    lines = sum(len((synth_root / r["folder"] / f"{r['id']}cpos.txt").read_text().splitlines()) for r in meta["scenes"].values())
    assert lines == 4 * n_pos


def test_positive_centres_on_mask_jaw_ends_off(synth_root):
    from toolkit.cornell import CornellDataset

    ds = CornellDataset(synth_root)
    meta = _meta(synth_root)
    with_pos = 0
    for image_id, rec in meta["scenes"].items():
        mask = _mask(synth_root, rec)
        assert mask.sum() == rec["mask_area_px"] > 50
        pos = ds.scene(image_id).positives()
        assert len(pos) == len(rec["positives"])
        with_pos += len(pos) > 0
        for g in pos:
            assert on_mask(mask, [g.center])[0], (image_id, g)
            assert not on_mask(mask, g.contacts()).any(), (image_id, g)
            # jaw = 0.3-0.5 x opening, or the 18 mm floor for a thin object (at most ~24 px at
            # the nearest grasp depth of the camera's range)
            assert g.height / g.width >= 0.3 - 1e-6
            assert g.height / g.width <= 0.5 + 1e-3 or g.height <= 0.018 * 600 / 0.45, (image_id, g)
            assert g.height >= 0.018 * 570 / 0.9 - 1e-3, (image_id, g)  # the floor, farthest depth
    assert with_pos >= 22  # nearly every scene has positives


def test_negatives_are_bad_grasps(synth_root):
    meta = _meta(synth_root)
    kinds = set()
    for rec in meta["scenes"].values():
        mask = _mask(synth_root, rec)
        for r in rec["negatives"]:
            g = Grasp2D(r["x"], r["y"], r["angle_rad"], r["width"], r["height"])
            kinds.add(r["kind"])
            centre_off = not on_mask(mask, [g.center])[0]
            jaw_on = on_mask(mask, g.contacts()).any()
            assert centre_off or jaw_on or r["kind"] in ("too_wide", "handle"), (rec["id"], r)
            if r["kind"] == "off_object":
                assert centre_off
    assert {"off_object"} <= kinds and len(kinds) >= 3


def _boundary_distance(mask: np.ndarray) -> np.ndarray:
    """Distance (px) from each pixel centre to the nearest mask-boundary pixel centre."""
    m = mask.astype(np.uint8)
    boundary = (m > 0) & (cv2.erode(m, np.ones((3, 3), np.uint8), borderType=cv2.BORDER_CONSTANT, borderValue=0) == 0)
    return cv2.distanceTransform((~boundary).astype(np.uint8), cv2.DIST_L2, 5)


def _assert_features_on_boundary(mask: np.ndarray, rec: dict) -> int:
    """Every edge (12 samples along it) within 2 px of the mask boundary, every corner within 6 px
    (``truth.corner_merge_px``: a bevelled corner sits where the sides meet, off the cut);
    returns #edges."""
    dist = _boundary_distance(mask)
    for e in rec["edges"]:
        p0, p1 = np.array(e["p0"]), np.array(e["p1"])
        pts = p0 + np.linspace(0, 1, 12)[:, None] * (p1 - p0)
        col, row = np.floor(pts[:, 0]).astype(int), np.floor(pts[:, 1]).astype(int)
        assert dist[row, col].max() <= 2.0, (rec["id"], e)
    for c in rec["corners"]:
        assert dist[int(c["y"]), int(c["x"])] <= 6.0, (rec["id"], c)
    return len(rec["edges"])


def test_edges_and_corners_lie_on_the_mask_boundary(synth_root):
    meta = _meta(synth_root)
    n_edges = sum(_assert_features_on_boundary(_mask(synth_root, rec), rec) for rec in meta["scenes"].values())
    assert n_edges > 24


def test_cloud_index_pixel_depth_agree(synth_root):
    from toolkit.cornell import CornellDataset

    ds = CornellDataset(synth_root)
    meta = _meta(synth_root)
    for image_id in ("pcd0100", "pcd0105"):
        rec = meta["scenes"][image_id]
        scene = ds.scene(image_id)
        cloud = scene.cloud()
        K = np.array(rec["camera"]["K"])
        uv = project_points(cloud.points_mm / 1000.0, K)
        rows, cols = cloud.pixels_rc()
        assert np.abs(uv[:, 0] - (cols + 0.5)).max() <= 0.5 and np.abs(uv[:, 1] - (rows + 0.5)).max() <= 0.5
        depth = scene.depth()
        rng_m = np.linalg.norm(cloud.points_mm.astype(np.float64), axis=1) / 1000.0
        np.testing.assert_allclose(depth[rows, cols], rng_m, rtol=1e-6)
        assert len(cloud) == rec["n_points"] and np.all(np.isfinite(depth))
        # the point colour is the image pixel
        np.testing.assert_array_equal(cloud.rgb, scene.rgb()[rows, cols])
        # mask pixels are object points (most of them: border holes are allowed)
        mask = _mask(synth_root, rec)
        has_point = np.zeros((480, 640), bool)
        has_point[rows, cols] = True
        assert has_point[mask].mean() > 0.7


def test_depth_matches_the_noise_free_render():
    cfg = SynthConfig()
    spec = D.sample_object(SEED, 0, cfg)
    session = D.sample_session(SEED, 0, cfg)
    res = D.render_scene(0, SEED, spec, session, cfg)
    rows, cols = np.divmod(res.index, 640)
    clean = res.range_clean_m[rows, cols]
    got = np.linalg.norm(res.points_mm.astype(np.float64), axis=1) / 1000.0
    err = np.abs(got - clean)
    assert np.median(err) < 0.002 and err.max() < 0.02  # Kinect-like noise, ~1.5 mm sigma
    obj = res.mask[rows, cols]
    assert obj.any() and np.all(res.depth_m[rows, cols] == got.astype(np.float32))


def test_exposure_and_light_colour_scale_the_image_only():
    """``table.exposure`` and ``illuminant_tint`` scale each channel of the image by the session's
    ``light_rgb`` (recorded with the scene); the geometry, depth and truth are drawn as without
    them, and the defaults render the scene as lit."""
    from toolkit.synth.config import TableConfig

    cfg = SynthConfig()
    dim = SynthConfig(table=TableConfig(exposure=[0.6, 0.6], illuminant_tint=0.1))
    spec = D.sample_object(SEED, 0, cfg)
    plain, s_dim = D.sample_session(SEED, 0, cfg), D.sample_session(SEED, 0, dim)
    assert plain.light_rgb == (1.0, 1.0, 1.0)
    gains = np.asarray(s_dim.light_rgb)
    assert np.all(np.abs(gains / 0.6 - 1) <= 0.1 + 1e-9) and np.ptp(gains) > 0
    assert s_dim.camera.K.tolist() == plain.camera.K.tolist() and s_dim.table_rgb == plain.table_rgb
    a = D.render_scene(0, SEED, spec, plain, cfg)
    b = D.render_scene(0, SEED, spec, s_dim, dim)
    assert np.array_equal(a.depth_m, b.depth_m) and np.array_equal(a.mask, b.mask)
    assert a.record["positives"] == b.record["positives"] and np.allclose(b.record["light_rgb"], gains, atol=1e-4)
    table = ~a.mask & (a.rgb.min(axis=2) > 60) & (a.rgb.max(axis=2) < 250)
    ratio = np.median(b.rgb[table].astype(float) / a.rgb[table], axis=0)
    assert np.allclose(ratio, gains, atol=0.02)


@pytest.mark.parametrize("category", sorted(DEFAULT_CATEGORIES))
def test_every_category_renders_with_valid_positives(category):
    cfg = SynthConfig(objects=ObjectConfig(category_weights={category: 1.0}))
    spec = D.sample_object(11, 0, cfg)
    assert spec.category == category
    res = D.render_scene(0, 11, spec, D.sample_session(11, 0, cfg), cfg)
    pos = res.record["positives"]
    assert pos, f"{category}: no positive grasp"
    for r in pos:
        g = Grasp2D(r["x"], r["y"], r["angle_rad"], r["width"], r["height"])
        assert on_mask(res.mask, [g.center])[0] and not on_mask(res.mask, g.contacts()).any()
    assert res.mask.sum() == res.record["mask_area_px"]
    _assert_features_on_boundary(res.mask, res.record)
    if category in ("sponge",):
        assert any(c["curved"] for c in res.record["corners"])
    if category in ("remote", "phone", "book", "bracket"):
        assert len(res.record["edges"]) >= 4
        assert sum(not c["curved"] for c in res.record["corners"]) >= 4
    if category == "mug":
        assert any(r["kind"] == "handle" for r in res.record["negatives"])
        # the round body and the handle's round tip have no corner: only where the handle meets
        # the body (concave), however the torus is tessellated
        assert res.record["corners"] and all(not c["convex"] for c in res.record["corners"])


# --------------------------------------------------------------------------------------------
# CLI


def test_cli_writes_set_and_preview(tmp_path):
    from toolkit.cli import main

    out = tmp_path / "cli"
    rc = main(["synth", "--out", str(out), "--scenes", "2", "--seed", "3", "--preview",
               "--set", "output.crlf=false", "--set", "objects.category_weights={mug: 1.0}",
               "--set", "output.write_clouds=false"])
    assert rc == 0
    img = cv2.imread(str(out / "preview.png"))
    assert img is not None and img.shape[0] > 100
    assert b"\r" not in (out / "01" / "pcd0100cpos.txt").read_bytes()
    assert {r["category"] for r in _meta(out)["scenes"].values()} == {"mug"}
    assert not (out / "01" / "pcd0100.txt").exists() and (out / "01" / "pcd0100d.tiff").exists()


def test_cli_config_file_and_bad_key(tmp_path, capsys):
    from toolkit.cli import main

    cfg = Path(__file__).resolve().parents[1] / "configs" / "synth.yaml"
    assert main(["synth", "--out", str(tmp_path / "x"), "--scenes", "1", "--config", str(cfg)]) == 0
    assert main(["synth", "--out", str(tmp_path / "y"), "--set", "noise.bogus=1"]) == 2
    assert "bogus" in capsys.readouterr().err
    assert main(["synth", "--out", str(tmp_path / "z"), "--set", "objects.category_weights={rock: 1}"]) == 2
    assert main(["synth", "--out", str(tmp_path / "w"), "--set", "objects.categories={ball: {radius_m: 0.03}}"]) == 2


def test_config_yaml_lists_every_field():
    import yaml

    from toolkit.config import to_dict

    cfg = Path(__file__).resolve().parents[1] / "configs" / "synth.yaml"
    data = yaml.safe_load(cfg.read_text())
    defaults = to_dict(SynthConfig())
    for section, fields in defaults.items():
        assert set(fields) <= set(data[section]), section
    assert set(data["objects"]["categories"]) == set(DEFAULT_CATEGORIES)
    assert math.isclose(sum(data["objects"]["category_weights"].values()), len(DEFAULT_CATEGORIES))


def test_regenerating_a_smaller_set_leaves_no_stale_scenes(tmp_path):
    from toolkit.errors import UserError

    out = tmp_path / "re"
    generate_dataset(out, n_scenes=2, seed=1)
    generate_dataset(out, n_scenes=1, seed=1)
    assert sorted(p.name for p in (out / "01").iterdir()) == [
        f"pcd0100{s}" for s in (".txt", "cneg.txt", "cpos.txt", "d.tiff", "mask.png", "r.png")]
    other = tmp_path / "other"
    other.mkdir()
    (other / "keep.txt").write_text("user data")
    with pytest.raises(UserError, match="not empty"):
        generate_dataset(other, n_scenes=1)
    assert (other / "keep.txt").read_text() == "user data"


# --------------------------------------------------------------------------------------------
# truth features on exact polygons


def test_truth_bevel_is_one_corner_where_the_sides_meet():
    import shapely

    from toolkit.synth.config import TruthConfig
    from toolkit.synth.truth import outline_features

    # a 100 px square whose corner (200, 100) is cut by a 3 px bevel (a prism's short side)
    poly = shapely.Polygon([(100, 100), (197, 100), (200, 103), (200, 200), (100, 200)])
    edges, corners = outline_features(poly, TruthConfig())
    assert len(edges) == 4 and len(corners) == 4
    c = min(corners, key=lambda c: math.hypot(c["x"] - 200, c["y"] - 100))
    assert math.hypot(c["x"] - 200, c["y"] - 100) < 1e-6 and abs(c["turn_deg"]) == pytest.approx(90, abs=1e-6)
    # a side longer than corner_merge_px keeps two corners
    poly = shapely.Polygon([(100, 100), (190, 100), (200, 110), (200, 200), (100, 200)])
    assert len(outline_features(poly, TruthConfig())[1]) == 5


def test_nearly_straight_stretches():
    import shapely

    from toolkit.synth.config import TruthConfig
    from toolkit.synth.truth import nearly_straight, outline_features

    # the top side: an arc of radius 400 px, 30 px long, in 5 px steps (each turning 0.7 degrees):
    # bowing 0.28 px, it is not exactly straight but straight to within half a pixel; the other
    # three sides are exact edges
    t = np.linspace(-15, 15, 7)
    top = np.column_stack([115 + t, 100 - (np.sqrt(400**2 - t**2) - np.sqrt(400**2 - 15**2))])
    ring = np.vstack([top, [[130, 160], [100, 160]]])
    edges, _ = outline_features(shapely.Polygon(ring), TruthConfig())
    assert len(edges) == 3 and all(max(e["p0"][1], e["p1"][1]) > 101 for e in edges)
    segs = nearly_straight({"exterior": ring.tolist(), "holes": []}, 16.0)
    assert len(segs) == 4
    assert any(abs(s[0][1] - 100) < 0.01 and abs(s[1][1] - 100) < 0.01 and abs(s[1][0] - s[0][0]) == 30
               for s in segs)
