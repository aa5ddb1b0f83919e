"""toolkit.pointcloud: files, depth -> cloud, segmentation, normals and curvature."""

from __future__ import annotations

import math

import numpy as np
import pytest

from toolkit import pointcloud as pc
from toolkit.errors import InputFileError, UserError
from toolkit.geometry import project_points
from toolkit.planners import common3d as c3

o3d = pytest.importorskip("open3d")

K_SMALL = pc.intrinsics_matrix(262.5, 262.5, 160.0, 120.0)


def _write(path, points, **kw):
    pcd = o3d.geometry.PointCloud()
    pcd.points = o3d.utility.Vector3dVector(points)
    assert o3d.io.write_point_cloud(str(path), pcd, **kw)
    return path


@pytest.fixture(scope="module")
def box_scene():
    """A 6 x 10 x 15 cm box on a table, seen from 0.5 m at 45 degrees (320 x 240)."""
    return c3.render_object("box", (0.06, 0.10, 0.15), distance_m=0.5, K=K_SMALL, width=320,
                            height=240, noise_m=0.001, seed=3)


# ---------------------------------------------------------------------------------- files


@pytest.mark.parametrize("kind", ["ascii", "binary", "binary_compressed"])
def test_read_pcd_encodings(tmp_path, kind):
    pts = np.random.default_rng(0).uniform(-0.5, 1.0, (200, 3))
    kw = {"write_ascii": kind == "ascii", "compressed": kind == "binary_compressed"}
    path = _write(tmp_path / f"c_{kind}.pcd", pts, **kw)
    assert pc.read_pcd_info(path).data == kind
    cloud = pc.read_cloud(path)
    assert cloud.points_m.shape == (200, 3)
    np.testing.assert_allclose(cloud.points_m, pts, atol=1e-5)
    assert cloud.shape is None and cloud.colors is None


def test_read_organized_pcd_with_nans(tmp_path):
    rows = ["1 2 3", "nan nan nan", "0.5 0.25 1", "nan nan nan", "0 0 2", "1 1 1"]
    text = ("VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 3\nHEIGHT 2\n"
            "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS 6\nDATA ascii\n" + "\n".join(rows) + "\n")
    path = tmp_path / "org.pcd"
    path.write_text(text)
    cloud = pc.read_cloud(path)
    assert cloud.shape == (2, 3)
    assert cloud.index.tolist() == [0, 2, 4, 5]  # row * width + col of the finite points
    np.testing.assert_allclose(cloud.points_m[1], [0.5, 0.25, 1.0])


def test_read_ply_and_mm_units(tmp_path):
    pts = np.array([[100.0, 200.0, 900.0], [0.0, 0.0, 1000.0], [50.0, -50.0, 950.0]])
    cloud = pc.read_cloud(_write(tmp_path / "mm.ply", pts))
    np.testing.assert_allclose(cloud.points_m, pts / 1000.0, atol=1e-6)
    metres = pc.read_cloud(_write(tmp_path / "m.ply", pts / 1000.0))
    np.testing.assert_allclose(metres.points_m, pts / 1000.0, atol=1e-6)
    assert len(pc.read_cloud(tmp_path / "mm.ply", units="m")) == 3


def _pcd_header(n, data="ascii"):
    return ("VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
            f"WIDTH {n}\nHEIGHT 1\nPOINTS {n}\nDATA {data}\n")


def test_bad_files(tmp_path):
    empty = tmp_path / "empty.pcd"
    empty.write_text("")
    nan = tmp_path / "nan.pcd"
    nan.write_text(_pcd_header(2) + "nan nan nan\nnan nan nan\n")
    cut_ascii = tmp_path / "cut.pcd"
    cut_ascii.write_text(_pcd_header(5) + "0 0 1\n0 1 1\n")
    no_data = tmp_path / "nodata.pcd"
    no_data.write_text("VERSION 0.7\nFIELDS x y z\nWIDTH 3\n")
    bin_path = _write(tmp_path / "b.pcd", np.ones((50, 3)), write_ascii=False)
    cut_bin = tmp_path / "cut_bin.pcd"
    cut_bin.write_bytes(bin_path.read_bytes()[:-100])
    comp = _write(tmp_path / "c.pcd", np.random.default_rng(1).random((500, 3)), compressed=True)
    cut_comp = tmp_path / "cut_comp.pcd"
    cut_comp.write_bytes(comp.read_bytes()[:-40])
    expect = {empty: "empty", nan: "NaN", cut_ascii: "truncated", no_data: "DATA",
              cut_bin: "truncated", cut_comp: "truncated", tmp_path / "missing.pcd": "not found"}
    for path, word in expect.items():
        with pytest.raises(InputFileError, match=word) as info:
            pc.read_cloud(path)
        assert str(path) in str(info.value)
    (tmp_path / "x.xyz").write_text("1 2 3\n")
    with pytest.raises(InputFileError, match="unsupported"):
        pc.read_cloud(tmp_path / "x.xyz")


def test_real_clouds_load_in_metres(pointclouds_dir):
    milk = pc.read_cloud(pointclouds_dir / "pcl" / "milk.pcd")  # binary_compressed
    assert len(milk) == 13704
    assert 0.7 < np.median(milk.points_m[:, 2]) < 0.9
    mug = pc.read_cloud(pointclouds_dir / "gpd" / "table_mug.pcd")  # ascii
    assert len(mug) == 104444 and np.abs(mug.points_m).max() < 2.0
    krylon = pc.read_cloud(pointclouds_dir / "gpd" / "krylon.pcd")
    assert krylon.colors is not None and krylon.colors.shape == (4467, 3)


# ---------------------------------------------------------------------------------- depth


def test_depth_to_cloud_range_vs_z():
    K = pc.intrinsics_matrix(500.0, 500.0, 2.0, 1.5)
    depth = np.full((3, 4), 2.0)
    depth[0, 0] = np.nan
    depth[2, 3] = 0.0
    z_cloud = pc.depth_to_cloud(depth, K, depth_is_range=False)
    r_cloud = pc.depth_to_cloud(depth, K, depth_is_range=True)
    assert np.isnan(z_cloud[0, 0]).all() and np.isnan(r_cloud[2, 3]).all()
    # pixel (col 1, row 0): centre (1.5, 0.5) -> ray (-0.5/500, -1/500, 1)
    ray = np.array([-0.5 / 500, -1.0 / 500, 1.0])
    np.testing.assert_allclose(z_cloud[0, 1], 2.0 * ray)
    np.testing.assert_allclose(r_cloud[0, 1], 2.0 * ray / np.linalg.norm(ray))
    np.testing.assert_allclose(np.linalg.norm(r_cloud[1, 2]), 2.0)
    uv = project_points(r_cloud[1:, :3].reshape(-1, 3), K)
    cols, rows = np.meshgrid(np.arange(3), np.arange(1, 3))
    np.testing.assert_allclose(uv[:, 0], cols.ravel() + 0.5, atol=1e-9)
    np.testing.assert_allclose(uv[:, 1], rows.ravel() + 0.5, atol=1e-9)
    with pytest.raises(UserError):
        pc.depth_to_cloud(np.ones(5), K)


def test_cornell_cloud_to_m():
    class Fake:
        points_mm = np.array([[1000.0, 0, 500], [np.nan, 0, 0], [0, 2000, 0]], np.float32)
        index = np.array([5, 6, 7])

    pts, idx = pc.cornell_cloud_to_m(Fake())
    np.testing.assert_allclose(pts, [[1.0, 0, 0.5], [0, 2.0, 0]])
    assert idx.tolist() == [5, 7]


# ---------------------------------------------------------------------------------- segmentation


def test_segment_box_on_table(box_scene):
    seg = pc.segment_cloud(box_scene.reshape(-1, 3))
    assert seg.plane is not None and seg.reason is None
    # the table normal points up, towards the camera (camera pitched 45 degrees down)
    np.testing.assert_allclose(seg.plane[:3], [0, -math.sqrt(0.5), -math.sqrt(0.5)], atol=0.02)
    assert len(seg.clusters) == 1
    obj = box_scene.reshape(-1, 3)[seg.clusters[0]]
    height = pc.plane_distances(obj, seg.plane)
    assert height.min() > 0.005 and 0.14 < height.max() < 0.16


def test_segment_bad_inputs(box_scene):
    empty = pc.segment_cloud(np.zeros((0, 3)))
    assert empty.clusters == [] and "no finite" in empty.reason
    nan = pc.segment_cloud(np.full((100, 3), np.nan))
    assert nan.clusters == [] and nan.reason
    # no plane holds 10 % of a sparse cloud: "require" refuses it
    rng = np.random.default_rng(0)
    sparse = rng.uniform(-0.5, 0.5, (800, 3)) + [0, 0, 1.0]
    req = pc.segment_cloud(sparse, pc.CloudSegmentConfig(table="require"))
    assert req.clusters == [] and "plane" in req.reason
    # a lone ball, no table: "auto" keeps it as one object
    ball = rng.normal(size=(800, 3))
    ball = 0.03 * ball / np.linalg.norm(ball, axis=1, keepdims=True) + [0, 0, 0.7]
    auto = pc.segment_cloud(ball)
    assert auto.plane is None and len(auto.clusters) == 1
    # table with a tiny cluster on it: dropped, empty result with a reason
    table = box_scene.reshape(-1, 3)
    seg = pc.segment_cloud(table)
    keep = np.ones(len(table), bool)
    keep[seg.clusters[0][20:]] = False
    tiny = pc.segment_cloud(table[keep])
    assert tiny.clusters == [] and "points" in tiny.reason
    with pytest.raises(UserError):
        pc.segment_cloud(table, pc.CloudSegmentConfig(table="maybe"))


def test_box_face_is_not_a_table(pointclouds_dir):
    milk = pc.read_cloud(pointclouds_dir / "pcl" / "milk.pcd")
    seg = pc.segment_cloud(milk.points_m)
    assert seg.plane is None and len(seg.clusters) == 1 and len(seg.clusters[0]) > 13000
    mug = pc.read_cloud(pointclouds_dir / "gpd" / "table_mug.pcd")
    seg = pc.segment_cloud(mug.points_m)
    assert seg.plane is not None and len(seg.clusters) == 1


def test_cluster_and_outliers():
    rng = np.random.default_rng(0)
    a = rng.uniform(0, 0.05, (300, 3))
    b = rng.uniform(0, 0.05, (200, 3)) + [0.2, 0, 0]
    lone = np.array([[0.5, 0.5, 0.5]])
    pts = np.vstack([a, b, lone])
    clusters = pc.cluster_points(pts, 0.02, 10)
    assert [len(c) for c in clusters] == [300, 200]
    keep = pc.remove_radius_outliers(pts, 0.02, 3)
    assert 500 not in keep and len(keep) == 500


def test_normals_and_curvature():
    g = np.linspace(-0.05, 0.05, 30)
    xx, yy = np.meshgrid(g, g)
    plane = np.column_stack([xx.ravel(), yy.ravel(), np.full(xx.size, 0.8)])
    n, curv = pc.normals_and_curvature(plane, k=20, viewpoint_m=[0, 0, 0])
    assert curv.max() < 1e-9
    np.testing.assert_allclose(n, np.tile([0, 0, -1.0], (len(n), 1)), atol=1e-9)  # to camera
    rng = np.random.default_rng(2)
    s = rng.normal(size=(3000, 3))
    s = 0.03 * s / np.linalg.norm(s, axis=1, keepdims=True)
    n, curv = pc.normals_and_curvature(s, k=60)
    radial = s / np.linalg.norm(s, axis=1, keepdims=True)
    assert np.all(np.einsum("ij,ij->i", n, radial) > 0.95)  # outwards without a viewpoint
    # k of N uniform points on a sphere cover a cap of radius rho, rho^2 = 4 R^2 k / N; its
    # surface variation is rho^2 / (24 R^2) = k / (6 N)
    assert np.median(curv) == pytest.approx(60 / (6 * 3000), rel=0.2)
    assert pc.normals_and_curvature(np.zeros((0, 3)))[1].shape == (0,)


def test_smoothing_reduces_noise():
    rng = np.random.default_rng(0)
    xy = rng.uniform(-0.05, 0.05, (2000, 2))
    pts = np.column_stack([xy, 0.8 + rng.normal(0, 0.002, 2000)])
    sm = pc.smooth_points(pts, k=30)
    assert np.std(sm[:, 2]) < 0.5 * np.std(pts[:, 2])
