"""The cutting-plane planner (Zapata-Impata et al. 2017, Section 3)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from toolkit import pointcloud as pc
from toolkit.errors import UserError
from toolkit.planners import common3d as c3
from toolkit.planners import cutting_plane as cp

pytest.importorskip("open3d")

K_SMALL = pc.intrinsics_matrix(262.5, 262.5, 160.0, 120.0)
ORIGIN = np.zeros(3)
UP_45 = np.array([0.0, -math.sqrt(0.5), -math.sqrt(0.5)])  # table normal of the 45-degree views


def render(kind, size, seed=0, **view):
    view.setdefault("distance_m", 0.5)
    org = c3.render_object(kind, size, K=K_SMALL, width=320, height=240, noise_m=0.001,
                           seed=seed, **view)
    seg = pc.segment_cloud(org.reshape(-1, 3))
    return org.reshape(-1, 3)[seg.clusters[0]], seg.up, seg.plane


@pytest.fixture(scope="module")
def planner():
    return cp.CuttingPlanePlanner()


# ---------------------------------------------------------------------------------- ranking


PLANE_X = np.array([1.0, 0.0, 0.0, 0.0])  # cutting plane x = 0, normal x


@pytest.mark.parametrize("p1, p2, n1, n2, lam, r1, r2", [
    # ideal: on the plane, w perpendicular to the plane's normal, normals along w, flat
    ([0, -0.03, 0.5], [0, 0.03, 0.5], [0, 1, 0], [0, -1, 0], (0.0, 0.0), 3.0, 3.0),
    # half the sphere radius (0.02 of 0.04) off the plane on both sides: 1 - 0.25 each
    ([0.02, -0.03, 0.5], [0.02, 0.03, 0.5], [0, 1, 0], [0, 1, 0], (0.0, 0.0), 2.5, 3.0),
    # w at 60 degrees to the plane normal: 1 - cos 60 = 0.5; normals along the y axis:
    # cos(alpha) = sin 60 each
    ([0, 0, 0.5], [0.03, 0.03 * math.sqrt(3), 0.5], [0, 1, 0], [0, 1, 0], (0.0, 0.0),
     2.0 + 0.5 * (1 - (0.03 / 0.04) ** 2) + 0.5 + 0.5 * 0, None),
    # curvature 0.1 and 0.3; normals perpendicular to w
    ([0, -0.03, 0.5], [0, 0.03, 0.5], [0, 0, 1], [1, 0, 0], (0.1, 0.3), 3.0, 0.9 + 0.7 + 0.0),
])
def test_rank_terms(p1, p2, n1, n2, lam, r1, r2):
    t = cp.rank_terms(np.array(p1, float), np.array(p2, float), np.array(n1, float),
                      np.array(n2, float), lam[0], lam[1], PLANE_X, radius_m=0.04)
    if r2 is None:  # the 60-degree case: check each term by hand
        assert t["cos_beta"] == pytest.approx(0.5)
        assert t["d1"] == 0.0 and t["d2"] == pytest.approx(0.75)
        assert t["r1"] == pytest.approx(1.0 + (1 - 0.75 ** 2) + 0.5)
        assert t["cos_alpha1"] == pytest.approx(math.sin(math.radians(60)))
        assert t["r2"] == pytest.approx(2.0 + 0.75)
        return
    assert t["r1"] == pytest.approx(r1)
    assert t["r2"] == pytest.approx(r2)
    assert 0.0 <= t["r1"] + t["r2"] <= 6.0


def test_rank_range_and_weights():
    rng = np.random.default_rng(0)
    p1, p2 = rng.normal(size=(500, 3)) * 0.05, rng.normal(size=(500, 3)) * 0.05
    n1 = rng.normal(size=(500, 3))
    n1 /= np.linalg.norm(n1, axis=1, keepdims=True)
    lam = rng.uniform(0, 1 / 3, 500)
    t = cp.rank_terms(p1, p2, n1, -n1, lam, lam[::-1], PLANE_X, 0.05)
    for key in ("r1", "r2"):
        assert np.all((t[key] >= 0) & (t[key] <= 3))


# ---------------------------------------------------------------------------------- areas


def test_axis_parallel_rule():
    up = np.array([0.0, 0.0, 1.0])
    assert cp.axis_parallel_to_table([1, 0, 0], up, 30)
    assert cp.axis_parallel_to_table([1, 0, math.tan(math.radians(29))], up, 30)
    assert not cp.axis_parallel_to_table([1, 0, math.tan(math.radians(31))], up, 30)
    assert not cp.axis_parallel_to_table([0, 0, 1], up, 30)


def _bar(length, width, n=4000, seed=0):
    """Points of a flat bar along camera x at 0.6 m (axis parallel to a table below, up = -y)."""
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-length / 2, length / 2, n), rng.uniform(-0.005, 0.005, n),
                            0.6 + rng.uniform(-width / 2, width / 2, n)])


def test_candidate_areas_parallel_and_thin_object():
    cfg = cp.CuttingPlaneConfig()
    up = np.array([0.0, -1.0, 0.0])
    bar = _bar(0.30, 0.06)
    a = cp.candidate_areas(bar, up, cfg)
    assert a.along == "z"  # main axis along x, parallel to the table: extremes on camera Z
    assert abs(a.axis[0]) > 0.99
    assert np.all(np.abs(bar[a.gamma, 0] - a.centroid_m[0]) <= 0.01 + 1e-12)
    assert bar[a.p_min, 2] == pytest.approx(0.57, abs=0.002)
    assert bar[a.p_max, 2] == pytest.approx(0.63, abs=0.002)
    w_obj = np.linalg.norm(bar[a.p_max] - bar[a.p_min])
    assert w_obj <= 2 * 2 * 0.025  # thin: r = 0.9 w / 2 instead of 2 x tip width
    assert a.radius_m == pytest.approx(0.9 * w_obj / 2)
    assert np.all(np.linalg.norm(bar[a.c_min] - bar[a.p_min], axis=1) <= a.radius_m)
    wide = _bar(0.40, 0.16)
    assert cp.candidate_areas(wide, up, cfg).radius_m == pytest.approx(0.05)  # 2 x 25 mm
    upright = bar[:, [1, 0, 2]]  # the bar turned along y (vertical): extremes on camera X
    assert cp.candidate_areas(upright, up, cfg).along == "x"


def test_extremes_levelled_on_the_support():
    """Looking across the table (the paper's camera) the levelled axes are the camera's; looking
    down at it (Cornell's, 70 degrees) camera Z runs into the table and the levelled z stays
    horizontal: a flat 6 cm bar lying across the view gets its extremes on its two long edges."""
    for ax, e in zip(cp.extreme_axes([0.0, -1.0, 0.0]), np.eye(3)):
        np.testing.assert_allclose(ax, e, atol=1e-12)
    t = math.radians(70.0)  # the table normal in the camera frame of a camera pitched 70 deg down
    up = np.array([0.0, -math.cos(t), -math.sin(t)])
    x, y, z = cp.extreme_axes(up)
    np.testing.assert_allclose(y, -up)
    assert abs(z @ up) < 1e-12 and abs(x @ up) < 1e-12 and z[2] > 0 and x[0] > 0.99
    # the bar in table coordinates (long along x, 6 cm across, 1 cm high) seen by that camera
    rng = np.random.default_rng(0)
    u = np.column_stack([rng.uniform(-0.15, 0.15, 4000), rng.uniform(-0.03, 0.03, 4000),
                         rng.uniform(0.0, 0.01, 4000)])
    bar = u[:, [0]] * np.array([1.0, 0, 0]) + u[:, [1]] * z + u[:, [2]] * up + np.array([0, 0, 0.7])
    cfg = cp.CuttingPlaneConfig()
    a = cp.candidate_areas(bar, up, cfg)
    w = bar[a.p_max] - bar[a.p_min]
    assert a.along == "z" and w @ z > 0.057  # edge to edge across the 6 cm, horizontally
    lit = cp.candidate_areas(bar, up, dataclasses.replace(cfg, extremes_frame="camera"))
    w_lit = bar[lit.p_max] - bar[lit.p_min]
    assert abs(w_lit @ up) > 0.008 and w_lit @ z < w @ z  # the literal rule: top far to bottom near
    with pytest.raises(UserError, match="extremes_frame"):
        cp.extreme_axes(up, "world")


def test_voxel_representatives_are_nearest_points():
    pts = np.array([[0.001, 0.001, 0.001], [0.004, 0.004, 0.004], [0.011, 0.0, 0.0],
                    [0.019, 0.0, 0.0], [0.014, 0.0, 0.0]])
    reps = cp.voxel_representatives(pts, np.arange(5), 0.01)
    # voxel [0, 0.01): centroid 0.0025 -> point 0 (distance 0.0026) vs point 1 (0.0026): tie by
    # distance order; voxel [0.01, 0.02): centroid 0.01467 -> point 4
    assert sorted(reps.tolist())[-1] == 4 and len(reps) == 2


# ---------------------------------------------------------------------------------- planning


def check(points, grasps, cfg):
    lim = cfg.gripper
    for g in grasps:
        d = np.linalg.norm(g.contacts_m[1] - g.contacts_m[0])
        assert lim.min_width_m <= d <= lim.max_width_m
        assert pc.nearest_distances(g.contacts_m, points).max() < 1e-12
        assert 0.0 <= g.grasp.score <= 6.0
        assert g.extra["rank"] == pytest.approx(g.extra["r1"] + g.extra["r2"], abs=1e-4)


@pytest.mark.parametrize("kind, size, view, width", [
    ("cylinder", (0.03, 0.15), {}, (0.05, 0.065)),  # upright: across along camera X
    ("box", (0.06, 0.10, 0.18), {"yaw_deg": 30}, (0.05, 0.12)),
    ("sphere", (0.035,), {}, (0.045, 0.075)),
])
def test_plans_on_generated_objects(planner, kind, size, view, width):
    pts, up, plane = render(kind, size, **view)
    res = planner.plan_object(pts, up, ORIGIN, planner.Config(), table_plane=plane)
    assert res.grasps, res.info
    check(pts, res.grasps, planner.Config())
    best = res.grasps[0]
    assert width[0] <= np.linalg.norm(best.contacts_m[1] - best.contacts_m[0]) <= width[1]
    assert best.extra["f_env"] and best.grasp.score > 4.5
    ranks = [g.grasp.score for g in res.grasps]
    assert ranks == sorted(ranks, reverse=True)
    # the jaws close near the cutting plane through the centroid
    plane_pt = np.array(res.info["centroid"])
    axis = np.array(res.info["main_axis"])
    assert abs((best.grasp.pose[:3, 3] - plane_pt) @ axis) < 0.02


def test_lying_cylinder_uses_camera_z(planner):
    pts, up, plane = render("cylinder", (0.03, 0.16), lying=True, yaw_deg=0)
    res = planner.plan_object(pts, up, ORIGIN, planner.Config(), table_plane=plane)
    assert res.info["extremes_along"] == "z"
    assert res.grasps


def test_gripper_limits(planner):
    pts, up, plane = render("box", (0.06, 0.10, 0.18), yaw_deg=30)
    narrow = cp.CuttingPlaneConfig(gripper=c3.GripperLimits(min_width_m=0.03, max_width_m=0.045,
                                                            clearance_m=0.0))
    res = planner.plan_object(pts, up, ORIGIN, narrow, table_plane=plane)
    check(pts, res.grasps, narrow)
    assert res.info["n_feasible_robot"] < res.info["n_pairs"]
    # a tip width larger than the object: every pair is closer than the minimum distance
    fat = cp.CuttingPlaneConfig(gripper=c3.GripperLimits(min_width_m=0.2, max_width_m=0.335))
    res = planner.plan_object(pts, up, ORIGIN, fat, table_plane=plane)
    assert res.grasps == [] and "limits" in res.info["reason"]


def test_environment_check_flags_contacts_under_the_object(planner):
    pts, up, plane = render("box", (0.06, 0.10, 0.18), yaw_deg=30)
    # demand contacts 0.5 m above the table: none qualifies -> best robot-feasible ones, flagged
    cfg = cp.CuttingPlaneConfig(min_contact_height_m=0.5)
    res = planner.plan_object(pts, up, ORIGIN, cfg, table_plane=plane)
    assert res.grasps and not any(g.extra["f_env"] for g in res.grasps)
    assert res.info["reason"] == "no environment-feasible pair"


def test_same_surface_is_infeasible():
    # two contacts on one flat face: both normals perpendicular to w and parallel
    t = cp.rank_terms(np.array([0, -0.02, 0.5]), np.array([0, 0.02, 0.5]), np.array([0, 0, 1.0]),
                      np.array([0, 0, 1.0]), 0.0, 0.0, PLANE_X, 0.05)
    cfg = cp.CuttingPlaneConfig()
    assert t["cos_alpha1"] < cfg.same_surface_cos and t["cos_alpha2"] < cfg.same_surface_cos


def test_real_clouds(pointclouds_dir, planner):
    cfg = planner.Config()
    for name in ("pcl/milk.pcd", "gpd/krylon.pcd", "gpd/table_mug.pcd"):
        res = planner.plan_cloud_file(pointclouds_dir / name, cfg)
        cloud = pc.read_cloud(pointclouds_dir / name).points_m
        assert len(res["objects"]) == 1, name
        obj = res["objects"][0]
        assert obj["grasps"], name
        for g in obj["grasps"]:
            d = np.linalg.norm(np.subtract(*g["contacts"]))
            assert cfg.gripper.min_width_m <= d <= cfg.gripper.max_width_m
            assert pc.nearest_distances(np.array(g["contacts"]), cloud).max() < 1e-5
            assert 0 <= g["rank"] <= 6 and np.array(g["pose"]).shape == (4, 4)
        best = obj["grasps"][0]
        if name == "gpd/krylon.pcd":  # across the can: about its diameter
            assert 0.045 < best["width"] < 0.065


@pytest.mark.parametrize("name", ["cutting_plane", "primitives"])
def test_bad_clouds_give_empty_results_or_input_errors(tmp_path, name):
    from toolkit.errors import InputFileError
    from toolkit.planners import get_planner

    planner = get_planner(name)()
    for pts in (np.zeros((0, 3)), np.full((50, 3), np.nan), np.array([[0.0, 0.0, 1.0]] * 10)):
        out = planner.plan_cloud(pts)
        assert out["objects"] == [] and out["reason"]
    # a table with only a tiny cluster on it: no object
    org = c3.render_object("box", (0.01, 0.01, 0.01), K=K_SMALL, width=320, height=240,
                           distance_m=0.9)
    out = planner.plan_cloud(org.reshape(-1, 3))
    assert out["objects"] == [] and out["reason"]
    cut = tmp_path / "cut.pcd"
    cut.write_text("VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 9\n"
                   "HEIGHT 1\nPOINTS 9\nDATA ascii\n0 0 1\n")
    with pytest.raises(InputFileError, match="truncated"):
        planner.plan_cloud_file(cut)
