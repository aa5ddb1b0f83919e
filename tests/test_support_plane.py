"""Support-plane detection on scenes with more beyond the table (toolkit.pointcloud.segment_cloud),
per-object reasons and determinism of the point-cloud planners (issue 16)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from toolkit import pointcloud as pc
from toolkit.planners import common3d as c3
from toolkit.planners.cutting_plane import CuttingPlanePlanner
from toolkit.planners.primitives import PrimitivesPlanner

pytest.importorskip("open3d")

TABLE_UP_CAM = None  # filled by the fixture: the table normal in the camera frame


def _view(meshes, elevation_deg=40.0, distance_m=0.9, seed=1, noise_m=0.001):
    target = (0.0, 0.0, 0.05)
    T = c3.look_at(c3.camera_eye(distance_m, elevation_deg, -90.0, target), target)
    org = c3.render_view(meshes, c3.cornell_K(), T, 640, 480, noise_m=noise_m, seed=seed)
    return org.reshape(-1, 3), T


@pytest.fixture(scope="module")
def far_scene():
    """A 0.8 x 0.6 m table top with a box and a can, the floor 0.75 m below it and a wall 1.2 m
    behind it: both seen beyond the table's edges. Returns ``(points (N, 3), world_to_cam)``."""
    meshes = [c3.primitive_mesh("table", (0.8, 0.6, 0.03)),
              c3.primitive_mesh("box", (0.06, 0.10, 0.15), center=(-0.12, 0.0, 0.0), yaw_deg=20),
              c3.primitive_mesh("cylinder", (0.035, 0.12), center=(0.12, 0.02, 0.0)),
              c3.primitive_mesh("box", (6.0, 6.0, 0.02), center=(0.0, 0.0, -0.77)),  # floor
              c3.primitive_mesh("box", (6.0, 0.05, 3.0), center=(0.0, 1.2, -0.77))]  # wall
    return _view(meshes)


def _table_normal_cam(T):
    return T[:3, :3] @ np.array([0.0, 0.0, 1.0])


def _check_table_and_objects(seg, T, points):
    assert seg.plane is not None, seg.info
    assert abs(float(seg.plane[:3] @ _table_normal_cam(T))) > 0.999  # the table, not the wall
    # the table top (z = 0 in the world) is the plane: the camera is 0.9 m from the target
    eye_height = float(-(T[:3, :3].T @ T[:3, 3])[2])
    assert seg.plane[3] == pytest.approx(eye_height, abs=0.005)
    assert len(seg.clusters) == 2
    heights = sorted(float(pc.plane_distances(points[c], seg.plane).max()) for c in seg.clusters)
    assert heights == pytest.approx([0.12, 0.15], abs=0.01)  # the can and the box


def test_table_found_with_floor_and_wall_beyond_its_edges(far_scene):
    points, T = far_scene
    seg = pc.segment_cloud(points)
    _check_table_and_objects(seg, T, points)
    assert seg.info["support"] == "plane" and not seg.warnings
    # the crop follows the paper (1 m) and adapts: the nearest table edge is at ~0.7 m
    assert seg.info["max_z_m"] == pytest.approx(np.nanpercentile(points[:, 2], 1.0) + 0.6, abs=1e-3)


def test_sparse_far_noise_does_not_move_the_table(far_scene):
    points, T = far_scene
    rng = np.random.default_rng(0)
    noise = rng.uniform([-1.5, -1.0, 1.0], [1.5, 1.0, 2.5], (800, 3))
    noise = np.vstack([noise, rng.uniform([-0.4, -0.4, 0.72], [0.4, 0.4, 1.2], (60, 3))])
    seg = pc.segment_cloud(np.vstack([points, noise]))
    _check_table_and_objects(seg, T, np.vstack([points, noise]))


def test_footprint_counts_occupied_cells_not_the_hull():
    g = np.linspace(0.0, 0.2, 41)
    xx, yy = np.meshgrid(g, g)
    patch = np.column_stack([xx.ravel(), yy.ravel(), np.zeros(xx.size)])
    far = np.array([[3.0, 3.0, 0.0], [-3.0, 3.0, 0.0], [3.0, -3.0, 0.0]])  # a huge hull
    fp = pc.plane_footprint(np.vstack([patch, far]), [0.0, 0.0, 1.0, 0.0], 0.02)
    assert fp.area_m2 == pytest.approx(0.2 * 0.2, rel=0.3)  # lone points occupy no cell
    inside = fp.contains(np.array([[0.1, 0.1, -0.3], [1.0, 1.0, -0.3]]))
    assert inside.tolist() == [True, False]


def test_a_cluster_filling_the_cloud_is_reported_not_planned():
    meshes = [c3.primitive_mesh("table", (1.2, 1.2, 0.02)),
              c3.primitive_mesh("box", (0.45, 0.35, 0.30), center=(0.0, 0.05, 0.0))]
    points, _ = _view(meshes, elevation_deg=50.0, distance_m=0.75)
    seg = pc.segment_cloud(points)
    assert seg.plane is not None
    assert seg.clusters == [] and seg.warnings
    assert "holds" in seg.warnings[0] and "not planned" in seg.warnings[0]
    out = CuttingPlanePlanner().plan_cloud(points)
    assert out["objects"] == [] and out["warnings"] and "not planned" in out["reason"]


def test_no_plane_large_cloud_is_reported_and_a_segmented_object_plans():
    crate, _ = _view([c3.primitive_mesh("box", (0.7, 0.7, 0.5), yaw_deg=45)], elevation_deg=35,
                     distance_m=1.6)  # a crate (no table): three faces, 1 m across
    seg = pc.segment_cloud(crate)
    assert seg.plane is None and seg.clusters == [] and "not one object" in seg.reason
    assert seg.warnings
    # a lone box, no table: one segmented object, planned by both planners
    org = c3.render_object("box", (0.06, 0.09, 0.14), table=False, noise_m=0.001, seed=2)
    pts = org.reshape(-1, 3)
    for planner in (PrimitivesPlanner(), CuttingPlanePlanner()):
        out = planner.plan_cloud(pts)
        assert out["table_plane"] is None and len(out["objects"]) == 1
        assert out["objects"][0]["grasps"], out["objects"][0]
        assert "warnings" not in out


def test_objects_too_narrow_or_too_wide_get_a_reason():
    lim = c3.GripperLimits(min_width_m=0.025, max_width_m=0.335)
    assert "narrower than the finger tip" in c3.size_reason(
        {"narrow": 0.01, "wide": 0.02, "height": 0.015}, lim)
    assert "wider than the gripper" in c3.size_reason(
        {"narrow": 0.4, "wide": 0.5, "height": 0.36}, lim)
    # wide but low: closes vertically from the side, not refused
    assert c3.size_reason({"narrow": 0.4, "wide": 0.5, "height": 0.05}, lim) is None
    rng = np.random.default_rng(0)
    bar = rng.uniform([-0.1, -0.01, 0.0], [0.1, 0.01, 0.03], (3000, 3))  # 20 x 2 x 3 cm
    sizes = c3.object_sizes_m(bar, [0.0, 0.0, 1.0])
    assert sizes["narrow"] == pytest.approx(0.02, abs=0.002)
    assert sizes["wide"] == pytest.approx(0.2, abs=0.01)
    assert sizes["height"] == pytest.approx(0.03, abs=0.002)


def _strip_timing(obj):
    if isinstance(obj, dict):
        return {k: _strip_timing(v) for k, v in obj.items() if k != "timing_ms"}
    if isinstance(obj, list):
        return [_strip_timing(v) for v in obj]
    return obj


@pytest.mark.parametrize("planner", [PrimitivesPlanner(), CuttingPlanePlanner()], ids=lambda p: p.name)
def test_two_runs_are_identical_and_record_their_seeds(far_scene, planner):
    points, _ = far_scene
    a = planner.plan_cloud(points)
    b = planner.plan_cloud(points)
    assert json.dumps(_strip_timing(a), sort_keys=True) == json.dumps(_strip_timing(b), sort_keys=True)
    assert a["seeds"]["cloud_segment.seed"] == 0 and a["segmentation"]["seed"] == 0
    assert all(o["grasps"] for o in a["objects"])


def test_ransac_is_seeded():
    rng = np.random.default_rng(3)
    pts = np.vstack([np.column_stack([rng.uniform(-1, 1, (3000, 2)), rng.normal(0, 0.002, 3000)]),
                     rng.uniform(-1, 1, (2000, 3))])
    a = pc.fit_plane_ransac(pts, 0.008, 100, seed=5)
    b = pc.fit_plane_ransac(pts, 0.008, 100, seed=5)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert abs(a[0][2]) > 0.999


# ---------------------------------------------------------------------------------- real scene


def test_floor_laptop_box(pointclouds_dir):
    """A Kinect frame of a floor with a laptop and a box, a cabinet and furniture behind."""
    path = pointclouds_dir / "pcl" / "floor_laptop_box.pcd"
    cloud = pc.read_cloud(path).points_m
    seg = pc.segment_cloud(cloud)
    assert seg.plane is not None and seg.plane[1] < -0.5  # the floor, normal up (camera -y)
    centroids = {k: cloud[c].mean(axis=0) for k, c in enumerate(seg.clusters)}
    # the laptop (left, ~0.82 m) and the box (right of it, ~0.9 m) are separate objects
    laptop = [k for k, c in centroids.items() if abs(c[0] + 0.10) < 0.05 and abs(c[2] - 0.82) < 0.05]
    box = [k for k, c in centroids.items() if abs(c[0] - 0.19) < 0.05 and abs(c[2] - 0.90) < 0.05]
    assert len(laptop) == 1 and len(box) == 1
    box_pts = cloud[seg.clusters[box[0]]]
    assert 10000 < len(box_pts) < 20000
    out = CuttingPlanePlanner().plan_cloud_file(path)
    by_id = {o["id"]: o for o in out["objects"]}
    grasps = by_id[box[0]]["grasps"]
    assert grasps and all(0.025 <= g["width"] <= 0.335 for g in grasps)
    assert pc.nearest_distances(np.array(grasps[0]["contacts"]), cloud).max() < 1e-6


# ---------------------------------------------------------------------------------- Cornell camera


def _rendered_range_scene(fx, origin_m):
    """A table with a box seen by a pinhole camera of focal ``fx`` (640x480), its range image
    measured from ``origin_m`` (camera frame), as Cornell's d.tiff is from the robot's origin."""
    from toolkit.cornell import camera as cc

    meshes = [c3.primitive_mesh("table", (2.0, 2.0, 0.02)),
              c3.primitive_mesh("box", (0.08, 0.12, 0.06), center=(0.0, 0.0, 0.0), yaw_deg=30)]
    target = (0.0, 0.0, 0.0)
    T = c3.look_at(c3.camera_eye(1.0, 60.0, -90.0, target), target)
    K = pc.intrinsics_matrix(fx, fx, 320.0, 240.0)
    org = c3.render_view(meshes, K, T, 640, 480, noise_m=0.0, seed=0)
    return cc.ranges_from_points(org, origin_m)


@pytest.mark.parametrize("fx, origin", [(600.0, (0.05, 0.30, 0.10)),
                                         (637.0, (-0.24, 0.64, 0.19))])  # the second: Cornell's
def test_calibration_recovers_a_known_range_origin_and_focal_length(tmp_path, fx, origin):
    from toolkit.cornell import camera as cc

    ranges = [_rendered_range_scene(fx, origin)]
    cam = cc.estimate_calibration(ranges, cc.NOMINAL)
    # within 3 mm and 1 px (a plane-band re-selection of the table pixels stopped 2-3 px off)
    np.testing.assert_allclose(cam.range_origin_m, origin, atol=0.003)
    assert cam.fx == pytest.approx(fx, abs=1.0)
    assert cam.report["rms_before_m"] > 0.005 > 0.001 > cam.report["rms_after_m"]
    assert 1 <= cam.report["n_rounds"] <= 10
    # the camera back-projects the range image to the true points
    org = cc.range_to_cloud(ranges[0], cam)
    truth = cc.range_to_cloud(ranges[0], cc.CornellCamera(fx=fx, fy=fx, range_origin_m=origin))
    ok = np.isfinite(truth[..., 0])
    assert np.nanmax(np.linalg.norm(org[ok] - truth[ok], axis=-1)) < 0.01
    # save / load / the root's file
    path = cc.save_calibration(tmp_path / cc.CALIBRATION_FILE, cam)
    back = cc.load_calibration(path)
    assert back == dataclasses.replace(cam, source=str(path))
    assert cc.camera_for(tmp_path).source == str(path)
    assert cc.camera_for(tmp_path, "nominal") == cc.NOMINAL
    assert cc.camera_for(tmp_path / "elsewhere") == cc.NOMINAL


def test_bad_calibration_files(tmp_path):
    from toolkit.cornell import camera as cc
    from toolkit.errors import InputFileError

    bad = tmp_path / "c.json"
    for text in ("{", '{"format": "other"}', json.dumps({"format": cc.FORMAT, "fx": -1, "fy": 1,
                                                          "cx": 1, "cy": 1, "range_origin_m": [0, 0, 0]})):
        bad.write_text(text)
        with pytest.raises(InputFileError, match="c.json"):
            cc.load_calibration(bad)
    with pytest.raises(InputFileError):
        cc.load_calibration(tmp_path / "missing.json")


def test_a_plane_seen_through_is_not_a_support():
    """An opaque support hides what lies behind it: points far behind a plane on lines of sight
    through its footprint mean it is a slice of something (here: a glass sheet), not a table."""
    rng = np.random.default_rng(0)
    sheet = np.column_stack([rng.uniform(-0.3, 0.3, (10000, 2)), np.full(10000, 1.0)])
    above = np.column_stack([rng.uniform(-0.05, 0.05, (3000, 2)), rng.uniform(0.85, 0.95, 3000)])
    behind = np.column_stack([rng.uniform(-0.3, 0.3, (1000, 2)) * 1.4, np.full(1000, 1.4)])
    cfg = pc.CloudSegmentConfig()
    plane = np.array([0.0, 0.0, -1.0, 1.0])  # z = 1, normal towards the camera at the origin
    inl = np.arange(10000)
    clear = pc.judge_support(np.vstack([sheet, above]), plane, inl, cfg)
    assert clear["ok"] and clear["n_seen_through"] == 0
    seen = pc.judge_support(np.vstack([sheet, above, behind]), plane, inl, cfg)
    assert not seen["ok"] and "seen through" in seen["reason"] and seen["n_seen_through"] > 900


def test_cli_calibrate_info_and_planners_use_the_file(tmp_path, capsys):
    """``grasptk calibrate ROOT`` writes ROOT/cornell_camera.json; ``info`` reports it; the
    point-cloud planners back-project d.tiff with it."""
    import cv2
    import tifffile

    from toolkit.cli import main
    from toolkit.cornell import CornellDataset
    from toolkit.cornell import camera as cc

    folder = tmp_path / "root" / "01"
    folder.mkdir(parents=True)
    origin = (0.05, 0.30, 0.10)
    rng = _rendered_range_scene(600.0, origin).astype(np.float32)
    for num in (100, 101):
        tifffile.imwrite(folder / f"pcd{num:04d}d.tiff", np.nan_to_num(rng, nan=0.0))
        cv2.imwrite(str(folder / f"pcd{num:04d}r.png"), np.full((480, 640, 3), 200, np.uint8))
        (folder / f"pcd{num:04d}cpos.txt").write_text("300 240\n340 240\n340 250\n300 250\n")
    root = tmp_path / "root"
    assert main(["calibrate", str(root)]) == 0
    out = capsys.readouterr().out
    assert "table RMS flatness" in out and (root / cc.CALIBRATION_FILE).is_file()
    cam = cc.load_calibration(root / cc.CALIBRATION_FILE)
    np.testing.assert_allclose(cam.range_origin_m, origin, atol=0.01)
    assert main(["info", str(root), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["camera"]["source"] == str(root / cc.CALIBRATION_FILE)
    assert info["camera"]["rms_after_m"] < 0.001
    res = CuttingPlanePlanner().plan_scene(CornellDataset(root).scene("pcd0100"))
    assert res.info["intrinsics"] == f"calibration:{root / cc.CALIBRATION_FILE}"
    assert res.info["n_objects"] == 1  # the box on the flat table


def test_touching_objects_are_split_where_the_cloud_allows():
    """Two boxes 1 cm apart (closer than the 15 mm clustering distance): two objects."""
    meshes = [c3.primitive_mesh("table", (1.2, 1.2, 0.02)),
              c3.primitive_mesh("box", (0.06, 0.08, 0.12), center=(-0.035, 0.0, 0.0)),
              c3.primitive_mesh("box", (0.06, 0.08, 0.09), center=(0.035, 0.0, 0.0))]
    points, _ = _view(meshes, distance_m=0.6)
    seg = pc.segment_cloud(points)
    assert len(seg.clusters) == 2
    heights = sorted(float(pc.plane_distances(points[c], seg.plane).max()) for c in seg.clusters)
    assert heights == pytest.approx([0.09, 0.12], abs=0.01)
    merged = pc.segment_cloud(points, pc.CloudSegmentConfig(split_tolerance_factor=0.0))
    assert len(merged.clusters) == 1  # what the 15 mm clustering alone gives


def test_cli_warns_on_stderr_when_the_scene_is_one_blob(tmp_path, capsys):
    import open3d as o3d

    from toolkit.cli import main

    meshes = [c3.primitive_mesh("table", (1.2, 1.2, 0.02)),
              c3.primitive_mesh("box", (0.45, 0.35, 0.30), center=(0.0, 0.05, 0.0))]
    points, _ = _view(meshes, elevation_deg=50.0, distance_m=0.75)
    pcd = o3d.geometry.PointCloud()
    pcd.points = o3d.utility.Vector3dVector(points[np.isfinite(points[:, 0])])
    path = tmp_path / "blob.pcd"
    assert o3d.io.write_point_cloud(str(path), pcd, compressed=True)
    out = tmp_path / "g.json"
    assert main(["plan", "--planner", "primitives", "--cloud", str(path), "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "warning:" in err and "blob.pcd" in err and "not planned" in err
    result = json.loads(out.read_text())
    assert result["objects"] == [] and result["warnings"] and result["seeds"]["cloud_segment.seed"] == 0
