"""The shape-primitive planner (Jain & Argall 2016): selection, fits, Tables II-IV strategies."""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pytest

from toolkit import pointcloud as pc
from toolkit.planners import common3d as c3
from toolkit.planners import get_planner
from toolkit.planners import primitives as pr

pytest.importorskip("open3d")

K_SMALL = pc.intrinsics_matrix(262.5, 262.5, 160.0, 120.0)
ORIGIN = np.zeros(3)


def render(kind, size, seed=0, **view):
    """Largest cluster of a 320x240 view from 0.5 m: ``(points, up, table_plane)``."""
    view.setdefault("distance_m", 0.5)
    org = c3.render_object(kind, size, K=K_SMALL, width=320, height=240, noise_m=0.001,
                           seed=seed, **view)
    seg = pc.segment_cloud(org.reshape(-1, 3))
    assert seg.clusters, seg.reason
    return org.reshape(-1, 3)[seg.clusters[0]], seg.up, seg.plane


def world_to_camera_dir(d, elevation_deg=45.0, azimuth_deg=-90.0):
    target = (0.0, 0.0, 0.03)
    T = c3.look_at(c3.camera_eye(0.5, elevation_deg, azimuth_deg, target), target)
    return T[:3, :3] @ np.asarray(d, dtype=float)


@pytest.fixture(scope="module")
def planner():
    return pr.PrimitivesPlanner()


def check_grasps(points, grasps, limits):
    for g in grasps:
        assert limits.min_width_m <= g.grasp.width <= limits.max_width_m
        assert pc.nearest_distances(g.contacts_m, points).max() < 1e-9  # contacts are cloud points
        pose = g.grasp.pose
        np.testing.assert_allclose(pose[:3, :3].T @ pose[:3, :3], np.eye(3), atol=1e-9)
        np.testing.assert_allclose(pose[:3, 3], g.contacts_m.mean(axis=0), atol=1e-9)
        sep = (g.contacts_m[1] - g.contacts_m[0]) @ pose[:3, 0]
        assert sep + limits.clearance_m == pytest.approx(g.grasp.width)


# ---------------------------------------------------------------------------------- Table I


def test_flat_share_excludes_upper_quartile():
    curv = np.array([0.0, 0.005, 0.01, 0.02, 0.03, 0.04, 0.2, 0.3])
    # upper quartile (> 0.0625 quantile at 75 %) removed: 6 left, 3 of them <= 0.01
    assert pr.flat_share(curv, 0.01, True) == pytest.approx(3 / 6)
    assert pr.flat_share(curv, 0.01, False) == pytest.approx(3 / 8)
    assert pr.flat_share(np.zeros(0), 0.01, True) == 0.0


@pytest.mark.parametrize("delta, expected", [
    (0.0, "sphere"), (0.10, "sphere"), (0.1001, "cylinder"), (0.40, "cylinder"),
    (0.4001, "box"), (1.0, "box")])
def test_table1_thresholds(delta, expected):
    assert pr.classify_primitive(delta, pr.ClassifyConfig()) == expected


# ---------------------------------------------------------------------------------- fits


def test_sphere_fit_partial_view():
    pts, _, _ = render("sphere", (0.04,))
    m = pr.fit_sphere(pts, pr.FitConfig())
    assert m.radius_m == pytest.approx(0.04, abs=0.002)
    centre = world_to_camera_dir(np.array([0, 0, 0.04]) - [0, 0, 0.03])
    T = c3.look_at(c3.camera_eye(0.5, 45, -90, (0, 0, 0.03)), (0, 0, 0.03))
    centre = T[:3, :3] @ np.array([0, 0, 0.04]) + T[:3, 3]
    np.testing.assert_allclose(m.center_m, centre, atol=0.003)
    assert len(m.inliers) > 0.9 * len(pts)


def test_cylinder_fit_partial_view():
    pts, up, _ = render("cylinder", (0.03, 0.12))
    n, _ = pc.normals_and_curvature(pts, k=20, viewpoint_m=ORIGIN)
    m = pr.fit_cylinder(pts, n, pr.FitConfig())
    assert m.radius_m == pytest.approx(0.03, abs=0.002)
    assert abs(m.axis @ up) > math.cos(math.radians(3))  # upright: axis along the table normal
    assert m.height_m == pytest.approx(0.12, abs=0.015)


def test_box_decomposes_into_planes():
    pts, up, _ = render("box", (0.06, 0.10, 0.15), yaw_deg=30)
    planes = pr.decompose_planes(pts, pr.BoxConfig(), ORIGIN)
    left = len(pts) - sum(len(p.inliers) for p in planes)
    assert 2 <= len(planes) <= 4 and left < 0.10 * len(pts)
    assert any(abs(p.plane[:3] @ up) > 0.98 for p in planes)  # the top face


# ---------------------------------------------------------------------------------- strategies


def plan(planner, pts, up, **over):
    cfg = planner.Config(**over) if over else planner.Config()
    return planner.plan_object(pts, up, ORIGIN, cfg)


def test_sphere_side_and_top(planner):
    pts, up, _ = render("sphere", (0.035,), yaw_deg=10)
    res = plan(planner, pts, up)
    assert res.info["primitive"] == "sphere"
    kinds = sorted(g.grasp.kind for g in res.grasps)
    assert kinds == ["side", "top"]
    r = res.info["sphere"]["radius_m"]
    for g in res.grasps:
        assert g.grasp.width == pytest.approx(2 * r + 0.005, abs=0.006)
    check_grasps(pts, res.grasps, planner.Config().gripper)
    top = next(g for g in res.grasps if g.grasp.kind == "top")
    np.testing.assert_allclose(top.grasp.pose[:3, 2], -up, atol=1e-6)  # approach from above
    # approach point g_p = s_c + s_r z (Table II)
    np.testing.assert_allclose(top.extra["approach_point"],
                               np.array(res.info["sphere"]["center"]) + r * up, atol=1e-4)


def test_upright_cylinder_side_and_top(planner):
    pts, up, _ = render("cylinder", (0.03, 0.12))
    res = plan(planner, pts, up)
    assert res.info["primitive"] == "cylinder" and res.info["cylinder"]["upright"]
    assert sorted(g.grasp.kind for g in res.grasps) == ["side", "top"]
    for g in res.grasps:
        assert g.grasp.width == pytest.approx(0.065, abs=0.006)
        assert abs(g.grasp.pose[:3, 0] @ up) < 0.05  # jaws close horizontally
    check_grasps(pts, res.grasps, planner.Config().gripper)


def test_lying_cylinder_top_only(planner):
    pts, up, _ = render("cylinder", (0.03, 0.16), lying=True, yaw_deg=20)
    res = plan(planner, pts, up)
    assert res.info["primitive"] == "cylinder" and not res.info["cylinder"]["upright"]
    assert [g.grasp.kind for g in res.grasps] == ["top"]
    g = res.grasps[0]
    axis = np.array(res.info["cylinder"]["axis"])
    assert abs(g.grasp.pose[:3, 0] @ axis) < 0.1  # closes across the axis (c_perp)
    # the far side's equator is hidden from the elevated camera: the far contact is the limb
    # point, so the measured opening lies between r (1 + cos 45) and the diameter
    assert 0.03 * (1 + math.cos(math.radians(45))) - 0.004 < g.grasp.width - 0.005 < 0.064


def test_mug_handle_is_a_protrusion_grasped_opposite(planner):
    pts, up, _ = render("mug", (0.04, 0.10), yaw_deg=-60)  # handle towards the right and back
    res = plan(planner, pts, up)
    assert res.info["primitive"] == "cylinder"
    prot = res.info["protrusions"]
    assert len(prot) == 1
    handle_dir = world_to_camera_dir([math.cos(math.radians(-60)), math.sin(math.radians(-60)), 0])
    assert np.dot(prot[0]["direction"], handle_dir) > 0.9
    side = next(g for g in res.grasps if g.grasp.kind == "side")
    assert side.extra["group"] == "side_opposite_protrusion"
    centre = np.array(res.info["cylinder"]["center"])
    gp = np.array(side.extra["approach_point"]) - centre
    assert np.dot(gp, handle_dir) < -0.035  # on the opposite side of the handle
    assert abs(side.grasp.pose[:3, 0] @ handle_dir) < 0.1  # jaws close clear of the handle
    check_grasps(pts, res.grasps, planner.Config().gripper)


def test_wide_cylinder_pinch(planner):
    """Table III with a MICO-sized hand (Omega 0.15 m): a bowl 17 cm across gets a pinch."""
    pts, up, _ = render("cylinder", (0.085, 0.14), distance_m=0.8, elevation_deg=30)
    mico = c3.GripperLimits(max_width_m=0.15)
    res = plan(planner, pts, up, gripper=mico)
    assert res.info["primitive"] == "cylinder"
    assert res.info["cylinder"]["radius_m"] > mico.max_width_m / 2
    assert [g.grasp.kind for g in res.grasps] == ["pinch"]
    g = res.grasps[0]
    np.testing.assert_allclose(g.grasp.pose[:3, 2], -up, atol=1e-6)
    assert g.grasp.width < 0.05


def test_box_top_and_side(planner):
    pts, up, _ = render("box", (0.06, 0.10, 0.15), yaw_deg=30)
    res = plan(planner, pts, up)
    assert res.info["primitive"] == "box"
    kinds = {g.grasp.kind for g in res.grasps}
    assert kinds == {"top", "side"}
    top = next(g for g in res.grasps if g.grasp.kind == "top")
    assert top.grasp.width == pytest.approx(0.065, abs=0.008)  # across the narrow side (v0)
    check_grasps(pts, res.grasps, planner.Config().gripper)


def test_too_wide_for_the_gripper_gives_no_grasp(planner):
    pts, up, _ = render("sphere", (0.04,))
    res = plan(planner, pts, up, gripper=c3.GripperLimits(max_width_m=0.05))
    assert res.grasps == [] and "limits" in res.info["reason"]


# ---------------------------------------------------------------------------------- accuracy

GENERATED = [
    ("sphere", (0.03,), {}), ("sphere", (0.045,), {"elevation_deg": 60}),
    ("sphere", (0.06,), {"distance_m": 0.7}),
    ("cylinder", (0.033, 0.12), {}), ("cylinder", (0.028, 0.20), {"distance_m": 0.7}),
    ("cylinder", (0.045, 0.10), {"elevation_deg": 35}),
    ("cylinder", (0.03, 0.15), {"lying": True, "yaw_deg": 30}),
    ("cylinder", (0.04, 0.14), {"lying": True, "yaw_deg": -70, "elevation_deg": 60}),
    ("mug", (0.04, 0.10), {"yaw_deg": 20}), ("mug", (0.045, 0.09), {"yaw_deg": 150}),
    ("box", (0.06, 0.10, 0.20), {"yaw_deg": 20, "distance_m": 0.7}),
    ("box", (0.10, 0.10, 0.10), {"yaw_deg": 40}), ("box", (0.08, 0.15, 0.05), {"yaw_deg": -15}),
    ("box", (0.05, 0.07, 0.12), {"yaw_deg": 60, "elevation_deg": 55}),
]


def test_classification_accuracy_on_generated_primitives(planner):
    correct = []
    for i, (kind, size, view) in enumerate(GENERATED):
        pts, up, _ = render(kind, size, seed=i, **view)
        got = plan(planner, pts, up).info["primitive"]
        correct.append(got == {"mug": "cylinder"}.get(kind, kind))
    assert np.mean(correct) >= 0.9, list(zip([g[0] for g in GENERATED], correct))


# ---------------------------------------------------------------------------------- real clouds


@pytest.fixture(scope="module")
def real_results(pointclouds_dir, planner):
    return {name: planner.plan_cloud_file(pointclouds_dir / name)
            for name in ("pcl/milk.pcd", "gpd/krylon.pcd", "gpd/table_mug.pcd")}


def test_real_clouds_primitives(real_results, pointclouds_dir):
    milk, krylon, mug = (real_results[k]["objects"] for k in ("pcl/milk.pcd", "gpd/krylon.pcd", "gpd/table_mug.pcd"))
    assert [o["primitive"] for o in milk] == ["box"]
    assert [o["primitive"] for o in krylon] == ["cylinder"]
    assert [o["primitive"] for o in mug] == ["cylinder"]
    assert len(mug[0]["protrusions"]) == 1 and mug[0]["cylinder"]["upright"]
    assert 0.03 < mug[0]["cylinder"]["radius_m"] < 0.05
    assert 0.024 < krylon[0]["cylinder"]["radius_m"] < 0.03
    lim = pr.PrimitivesConfig().gripper
    for name, res in real_results.items():
        cloud = pc.read_cloud(pointclouds_dir / name).points_m
        grasps = [g for o in res["objects"] for g in o["grasps"]]
        assert grasps, name
        for g in grasps:
            assert lim.min_width_m <= g["width"] <= lim.max_width_m
            assert pc.nearest_distances(np.array(g["contacts"]), cloud).max() < 1e-5
            assert g["kind"] in ("top", "side", "pinch")
            assert np.array(g["pose"]).shape == (4, 4)


# ---------------------------------------------------------------------------------- Cornell scene


class FakeScene:
    """The parts of toolkit.cornell.Scene a point-cloud planner uses."""

    def __init__(self, depth):
        self.id = "pcd0100"
        self.files = SimpleNamespace(rgb=None, depth=None, cloud=None, cpos=None)
        self._depth = depth

    def cloud(self):
        return None

    def depth(self):
        return self._depth

    def depth_or_derived(self):
        return self._depth


@pytest.fixture(scope="module")
def box_depth_scene():
    """Cornell-like range image of a 5 x 8 x 4 cm box on a table, camera 0.6 m above at 70 deg."""
    K = c3.cornell_K()
    org = c3.render_object("box", (0.05, 0.08, 0.04), distance_m=0.6, elevation_deg=70,
                           K=K, noise_m=0.0005)
    rng = np.linalg.norm(org, axis=-1).astype(np.float32)
    ok = np.isfinite(org[..., 2])
    rows, cols = np.nonzero(ok & (org[..., 1] < 10))  # all hits
    box = org.reshape(-1, 3)
    return FakeScene(rng), K, box, (rows, cols)


@pytest.mark.parametrize("name", ["primitives", "cutting_plane"])
def test_plan_scene_on_depth_image(box_depth_scene, name):
    scene, K, _, _ = box_depth_scene
    cls = get_planner(name)
    res = cls().plan_scene(scene, cls.Config())
    assert res.grasps, res.reason
    assert res.info["cloud_source"] == "depth" and res.info["intrinsics"] == "cornell-approximation"
    best = res.grasps[0]
    # the box's image: project its top-face centre (world (0, 0, 0.04))
    target = (0.0, 0.0, 0.03)
    T = c3.look_at(c3.camera_eye(0.6, 70, -90, target), target)
    c_cam = T[:3, :3] @ np.array([0, 0, 0.02]) + T[:3, 3]
    uv = c_cam[:2] / c_cam[2] * K[0, 0] + K[:2, 2]
    assert np.hypot(best.x - uv[0], best.y - uv[1]) < 40
    assert 20 < best.width < 200
    assert len(res.extras) == len(res.grasps) and "contacts_px" in res.extras[0]
    scores = [g.score for g in res.grasps]
    assert scores == sorted(scores, reverse=True)
    rec = res.to_record("pcd0100")
    assert rec["grasps"][0]["width_m"] > 0


def test_plan_scene_without_data():
    scene = FakeScene(None)
    res = pr.PrimitivesPlanner().plan_scene(scene)
    assert res.grasps == [] and "no point cloud" in res.reason
    flat = FakeScene(np.full((480, 640), np.nan, np.float32))
    res = pr.PrimitivesPlanner().plan_scene(flat)
    assert res.grasps == [] and res.reason


# ---------------------------------------------------------------------------------- synthetic set

def expected_primitive(shape: str) -> str | None:
    """The primitive a synthetic shape class should get (None: no clear answer, skipped)."""
    for words, primitive in ((("cylinder", "bottle", "cup", "can", "mug", "marker"), "cylinder"),
                             (("rect", "box", "book", "brick"), "box"),
                             (("sphere", "ball"), "sphere")):
        if any(w in shape for w in words):
            return primitive
    return None


def test_classification_on_synthetic_scenes(synth_root, planner):
    """Every third scene of the seeded synthetic set (its clouds: camera frame, synth.json K)."""
    import json

    from toolkit.cornell import CornellDataset

    meta = json.loads((synth_root / "synth.json").read_text())["scenes"]
    ds = CornellDataset(synth_root)
    results = []
    for sid in ds.ids[::3]:
        expected = expected_primitive(meta[sid]["shape"])
        if expected is None:
            continue
        res = planner.plan_scene(ds.scene(sid), planner.Config())
        assert res.info["intrinsics"].startswith("synth.json")
        got = res.info["objects"][0]["primitive"] if res.info.get("objects") else None
        results.append((meta[sid]["shape"], got == expected))
    assert len(results) >= 4 and np.mean([ok for _, ok in results]) >= 0.9, results


class RGBDScene(FakeScene):
    """A FakeScene with a registered RGB image (for the image mask of ``scene_objects: mask``)."""

    def __init__(self, depth, rgb):
        super().__init__(depth)
        self._rgb = rgb

    def rgb(self):
        return self._rgb

    def background_rgb(self):
        return None


@pytest.fixture(scope="module")
def flat_object_scene():
    """A dark 3 x 14 cm bar 3 mm high (a pen, a remote) on a white table, Cornell-like view."""
    K = c3.cornell_K()
    kw = dict(distance_m=0.65, elevation_deg=70, K=K, noise_m=0.0005, seed=1)
    org = c3.render_object("box", (0.03, 0.14, 0.003), yaw_deg=20, **kw)
    bare = c3.render_object("box", (0.03, 0.14, 0.003), table=True, **{**kw, "seed": 2})
    rng = np.linalg.norm(org, axis=-1).astype(np.float32)
    table_only = c3.render_view([c3.primitive_mesh("table", (1.2, 1.2, 0.02))], K,
                                c3.look_at(c3.camera_eye(0.65, 70, -90, (0, 0, 0.03)), (0, 0, 0.03)),
                                640, 480, 0.0, 0)
    obj_px = np.linalg.norm(table_only, axis=-1) - np.linalg.norm(bare, axis=-1) > 0.002
    rgb = np.full((480, 640, 3), 225, np.uint8)
    rgb[obj_px] = (40, 40, 50)
    return RGBDScene(rng, rgb), obj_px


@pytest.mark.parametrize("name", ["primitives", "cutting_plane"])
def test_flat_object_found_by_its_image_mask(flat_object_scene, name):
    """3 mm high: below the cloud segmentation's 5 mm cut, found by the image mask."""
    scene, obj_px = flat_object_scene
    cls = get_planner(name)
    cloud = cls().plan_scene(scene, dataclasses.replace(cls.Config(), scene_objects="cloud"))
    assert not cloud.grasps or not obj_px[int(cloud.grasps[0].y), int(cloud.grasps[0].x)]
    res = cls().plan_scene(scene, cls.Config())
    again = cls().plan_scene(scene, cls.Config())  # deterministic: the mask and the plane seeded
    strip = [{k: v for k, v in r.to_record("s").items() if k != "timing_ms"} for r in (res, again)]
    assert strip[0] == strip[1]
    src = res.info["objects_from"]
    assert src["source"] == "mask" and 0.0001 < src["table_sigma_m"] < 0.002, src
    assert src["height_cut_m"] == pytest.approx(max(3 * src["table_sigma_m"], 0.001), abs=1e-5)
    obj = res.info["objects"][0]
    assert 0.02 < obj["size_m"]["narrow"] < 0.04 and 0.12 < obj["size_m"]["wide"] < 0.16
    if name == "primitives":  # the Barrett hand's 25 mm tip refuses a 3 cm bar only across
        assert res.grasps, res.reason
        g = res.grasps[0]
        assert obj_px[int(g.y), int(g.x)]


def test_a_lying_cylinder_taller_than_its_object_is_a_flat_face():
    """A lying fit of radius above the object's height (a remote's slightly curved top) is no
    cylinder; a lying 1 cm cylinder on a 2 cm high object, or an upright one, is."""
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.uniform(-0.09, 0.09, 500), rng.uniform(-0.025, 0.025, 500),
                           rng.uniform(0.0, 0.02, 500)])  # 18 x 5 cm, 2 cm high, up = z
    up = np.array([0.0, 0.0, 1.0])

    def cyl(radius, axis):
        a = np.asarray(axis, float)
        return pr.CylinderModel(a / np.linalg.norm(a), np.zeros(3), radius, np.arange(10), 0.001,
                                np.zeros(3), 0.18)

    assert pr._too_flat_to_lie(cyl(0.25, (1, 0, 0)), pts, up, 1.0, 45.0)
    assert not pr._too_flat_to_lie(cyl(0.01, (1, 0, 0)), pts, up, 1.0, 45.0)
    assert not pr._too_flat_to_lie(cyl(0.25, (0, 0.2, 1)), pts, up, 1.0, 45.0)  # upright
    assert pr._too_flat_to_lie(cyl(0.015, (1, 0, 0)), pts, up, 0.5, 45.0)  # the exact 2 r bound


def test_box_without_a_face_grasp_gets_table_iv_top_grasp_along_v0(planner):
    """A thin upright slab (a laptop's screen, 35 x 1.2 x 22 cm): its visible face is wider than
    the aperture across and no top face is fitted; Table IV's Top grasp closing along the narrow
    horizontal axis v0 over the object's top still holds it, across its thickness."""
    pts, up, _ = render("box", (0.35, 0.012, 0.22), distance_m=0.9, elevation_deg=15)
    cfg = planner.Config()
    fr = pr.object_frame(pts.mean(axis=0), up, ORIGIN)
    grasps = planner._box_grasps(pts, pts, [], fr, cfg, ORIGIN)  # no face component at all
    assert [g.extra["group"] for g in grasps] == ["top_v0"]
    g = grasps[0]
    # across the thickness: at most the slab's 12 mm plus the clearance (a partial view shows
    # less of the back), never along its 35 cm
    assert g.grasp.kind == "top" and 0.005 < g.grasp.width <= 0.012 + 0.005 + 0.003
    assert (g.contacts_m.mean(axis=0) - pts.mean(axis=0)) @ up > 0.08  # at the top edge
    check_grasps(pts, grasps, cfg.gripper)


def test_lying_cylinder_seen_from_above_only_closes_below_its_top(planner):
    """A partial view of a lying 6 cm radius cylinder that shows only its upper shell, more than
    the jaw search's 4.8 cm above the axis (a shoe's top seen from above): the Top grasp across
    the axis closes a finger depth below the top instead of finding no contacts."""
    rng = np.random.default_rng(0)
    ang = rng.uniform(math.radians(60), math.radians(120), 3000)  # the shell above 0.87 r
    x = rng.uniform(-0.08, 0.08, 3000)
    pts = np.column_stack([x, 0.06 * np.cos(ang), 0.06 * np.sin(ang) + 0.6])  # axis along x
    up = np.array([0.0, 0.0, 1.0])
    cyl = pr.CylinderModel(np.array([1.0, 0, 0]), np.array([0, 0, 0.6]), 0.06, np.arange(3000), 0.0005,
                           np.array([0, 0, 0.6]), 0.16)
    cfg = planner.Config()
    eye = np.array([0.0, -1.0, 0.6])
    fr = pr.object_frame(pts.mean(axis=0), up, eye)
    grasps = planner._cylinder_grasps(pts, cyl, [], fr, cfg, eye)
    assert [g.grasp.kind for g in grasps] == ["top"]
    g = grasps[0]
    assert abs(g.grasp.pose[:3, 0] @ [1.0, 0, 0]) < 0.05  # closes across the axis
    assert 0.04 < g.grasp.width < 0.075
    assert g.contacts_m[:, 2].min() > 0.6 + 0.05  # on the visible shell
    check_grasps(pts, grasps, cfg.gripper)


def test_a_cloud_without_a_valid_point_is_named_when_the_depth_stands_in(synth_root, tmp_path):
    import shutil

    from toolkit.data import open_dataset
    from toolkit.planners.primitives import PrimitivesPlanner

    root = tmp_path / "root"
    (root / "01").mkdir(parents=True)
    scene_id = open_dataset(synth_root).ids[0]
    for f in (synth_root / "01").glob(f"{scene_id}*"):
        shutil.copy2(f, root / "01" / f.name)
    shutil.copy2(synth_root / "synth.json", root / "synth.json")
    cloud = root / "01" / f"{scene_id}.txt"
    lines = cloud.read_text().splitlines()
    body = len([ln for ln in lines if ln[:1] in "-0123456789"])
    head = [ln for ln in lines if ln[:1] not in "-0123456789"]
    cloud.write_text("\n".join(head + [f"nan nan nan 0 {k}" for k in range(body)]) + "\n")
    r = PrimitivesPlanner().plan_scene(open_dataset(root).scene(scene_id))
    assert r.info["cloud_source"] == "depth"
    assert f"{scene_id}.txt: no valid point" in r.info["cloud_note"]
