"""Geometry conventions, each with hand-computed answers, plus property tests."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from toolkit.geometry import (
    Grasp2D,
    Grasp3D,
    GraspArray,
    OrientedBox,
    angle_diff,
    corners_to_rect,
    format_obb_line,
    iou_exact,
    iou_exact_matrix,
    iou_raster,
    parse_obb_line,
    raster_fill_count,
    rect_to_corners,
    wrap_angle,
)

PI = math.pi


def square(x0, y0, side):
    return np.array([[x0, y0], [x0 + side, y0], [x0 + side, y0 + side], [x0, y0 + side]], float)


# ------------------------------------------------------------------ angles


@pytest.mark.parametrize(
    "angle, expected",
    [
        (0.0, 0.0),
        (PI / 2, -PI / 2),  # +pi/2 wraps to -pi/2 (half-open interval)
        (-PI / 2, -PI / 2),
        (PI, 0.0),
        (3 * PI / 4, -PI / 4),
        (-3 * PI / 4, PI / 4),
        (PI / 2 - 1e-9, PI / 2 - 1e-9),
        (5 * PI, 0.0),
    ],
)
def test_wrap_angle_table(angle, expected):
    assert wrap_angle(angle) == pytest.approx(expected, abs=1e-12)
    assert -PI / 2 <= wrap_angle(angle) < PI / 2


@pytest.mark.parametrize(
    "a, b, expected_deg",
    [
        (0, 0, 0),
        (math.radians(10), math.radians(-10), 20),
        (math.radians(89), math.radians(-89), 2),  # across the wrap
        (0, PI, 0),  # pi ambiguity
        (0, PI / 2, 90),
        (math.radians(30), 0, 30),
        (math.radians(170), math.radians(10), 20),
    ],
)
def test_angle_diff_table(a, b, expected_deg):
    assert math.degrees(angle_diff(a, b)) == pytest.approx(expected_deg, abs=1e-9)


def test_angle_diff_vectorised_and_symmetric():
    rng = np.random.default_rng(0)
    a, b = rng.uniform(-10, 10, 100), rng.uniform(-10, 10, 100)
    d = angle_diff(a, b)
    assert d.shape == (100,)
    assert np.all((d >= 0) & (d <= PI / 2 + 1e-12))
    np.testing.assert_allclose(d, angle_diff(b, a))


# ------------------------------------------------------------------ corners


def test_corner_order_hand_computed():
    # closing direction along +x, opening 40 px, jaw 20 px, centre (100, 50)
    c = rect_to_corners(100, 50, 0.0, 40, 20)
    np.testing.assert_allclose(c, [[80, 40], [120, 40], [120, 60], [80, 60]])
    # closing direction along +y (pixel y down): p0->p1 points down
    c = rect_to_corners(0, 0, PI / 2 - 1e-12, 10, 4)
    np.testing.assert_allclose(c, [[2, -5], [2, 5], [-2, 5], [-2, -5]], atol=1e-9)


def test_grasp2d_wraps_and_validates():
    g = Grasp2D(1, 2, PI, 10, 5)
    assert g.angle_rad == pytest.approx(0.0)
    with pytest.raises(ValueError):
        Grasp2D(float("nan"), 0, 0, 1, 1)
    with pytest.raises(ValueError):
        Grasp2D(0, 0, 0, -1, 1)
    with pytest.raises(dataclasses.FrozenInstanceError):
        g.x = 3  # frozen


def test_contacts_and_from_contacts():
    g = Grasp2D(10, 10, 0.0, 20, 8)
    np.testing.assert_allclose(g.contacts(), [[0, 10], [20, 10]])
    h = Grasp2D.from_contacts([0, 10], [20, 10], height=8, margin_px=4)
    assert (h.x, h.y, h.width, h.height) == pytest.approx((10, 10, 24, 8))


def test_cornell_rectangle_parses_to_expected_params():
    # first rectangle of Cornell pcd0100cpos.txt
    c = np.array([[253, 319.7], [309, 324], [307, 350], [251, 345.7]])
    x, y, a, w, h = corners_to_rect(c)
    assert (x, y) == pytest.approx((280.0, 334.85))
    assert math.degrees(a) == pytest.approx(math.degrees(math.atan2(4.3 + 4.3, 56 + 56)), abs=1e-9)
    assert w == pytest.approx(math.hypot(56, 4.3))
    assert h == pytest.approx((math.hypot(2, 26) + math.hypot(2, 26)) / 2)


finite = st.floats(-1e3, 1e3, allow_nan=False)
size = st.floats(0.5, 300, allow_nan=False)
angle = st.floats(-10, 10, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(finite, finite, angle, size, size)
def test_corners_round_trip(x, y, a, w, h):
    g = Grasp2D(x, y, a, w, h)
    back = Grasp2D.from_corners(g.corners())
    assert (back.x, back.y, back.width, back.height) == pytest.approx((x, y, w, h), rel=1e-9, abs=1e-7)
    assert angle_diff(back.angle_rad, g.angle_rad) < 1e-7


def test_grasp_array_batch_matches_single():
    rng = np.random.default_rng(1)
    data = np.column_stack([rng.uniform(0, 640, 20), rng.uniform(0, 480, 20), rng.uniform(-3, 3, 20),
                            rng.uniform(1, 80, 20), rng.uniform(1, 40, 20), rng.uniform(0, 1, 20)])
    arr = GraspArray(data)
    assert np.all((arr.angle_rad >= -PI / 2) & (arr.angle_rad < PI / 2))
    corners = arr.corners()
    assert corners.shape == (20, 4, 2)
    for i, g in enumerate(arr):
        np.testing.assert_allclose(corners[i], g.corners())
    back = GraspArray.from_corners(corners, scores=data[:, 5])
    np.testing.assert_allclose(back.data[:, [0, 1, 3, 4, 5]], arr.data[:, [0, 1, 3, 4, 5]], atol=1e-9)
    with pytest.raises(ValueError):
        arr.data[0, 0] = 1.0  # read-only


def test_oriented_box_and_grasp3d():
    b = OrientedBox(50, 60, 30, 10, PI / 2, class_id=1, class_name="corner")
    assert b.angle_rad == pytest.approx(-PI / 2)
    back = OrientedBox.from_corners(b.corners(), class_id=1)
    assert (back.cx, back.cy, back.w, back.h) == pytest.approx((50, 60, 30, 10))
    K = np.array([[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]])
    pose = np.eye(4)
    pose[:3, 3] = [0.0, 0.0, 1.0]
    g = Grasp3D(pose, width=0.1).to_grasp2d(K, jaw_size_m=0.02)
    assert (g.x, g.y, g.width, g.height) == pytest.approx((320, 240, 50, 10))
    assert g.angle_rad == pytest.approx(0.0)


# ------------------------------------------------------------------ OBB lines


def test_obb_line_round_trip_and_errors():
    c = np.array([[64, 48], [320, 48], [320, 240], [64, 240]], float)
    line = format_obb_line(2, c, 640, 480)
    assert line == "2 0.100000 0.100000 0.500000 0.100000 0.500000 0.500000 0.100000 0.500000"
    cls, back = parse_obb_line(line, 640, 480)
    assert cls == 2
    np.testing.assert_allclose(back, c)
    for bad in ["1 0.1 0.2", "x 0 0 0 0 0 0 0 0", "0 nan 0 0 0 0 0 0 0", "-1 0 0 0 0 0 0 0 0"]:
        with pytest.raises(ValueError):
            parse_obb_line(bad, 640, 480)
    clipped = format_obb_line(0, c - 100, 640, 480)
    assert clipped.split()[1] == "0.000000"


# ------------------------------------------------------------------ IoU


@pytest.mark.parametrize(
    "b, expected",
    [
        (square(0, 0, 10), 1.0),
        (square(5, 0, 10), 50 / 150),  # half overlap
        (square(10, 0, 10), 0.0),  # touching
        (square(20, 20, 10), 0.0),
        (square(2.5, 2.5, 5), 25 / 100),  # contained: exactly 0.25
        (square(0, 0, 20), 100 / 400),
    ],
)
def test_iou_exact_table(b, expected):
    a = square(0, 0, 10)
    assert iou_exact(a, b)[0] == pytest.approx(expected, abs=1e-12)


def test_iou_exact_rotated_square_hand_computed():
    # a square rotated by 45 deg about the same centre: intersection is a regular octagon
    a = rect_to_corners(0, 0, 0.0, 2, 2)
    b = rect_to_corners(0, 0, PI / 4, 2, 2)
    octagon = 8 * (math.sqrt(2) - 1)  # area of the regular octagon inside a 2x2 square
    assert iou_exact(a, b)[0] == pytest.approx(octagon / (8 - octagon), abs=1e-12)


def test_iou_exact_invariant_to_vertex_order_and_symmetric():
    rng = np.random.default_rng(2)
    g = GraspArray(np.column_stack([rng.uniform(0, 100, 50), rng.uniform(0, 100, 50), rng.uniform(-2, 2, 50),
                                    rng.uniform(5, 50, 50), rng.uniform(5, 30, 50), np.zeros(50)]))
    h = GraspArray(g.data + rng.normal(0, 5, g.data.shape) * [1, 1, 0.2, 1, 1, 0])
    a, b = g.corners(), h.corners()
    base = iou_exact(a, b)
    np.testing.assert_allclose(base, iou_exact(b, a), atol=1e-12)
    for perm in ([1, 2, 3, 0], [3, 2, 1, 0], [0, 2, 1, 3]):  # rotate, reverse, crossed
        np.testing.assert_allclose(iou_exact(a[:, perm], b), base, atol=1e-9)


def test_iou_exact_matches_shapely_on_random_pairs():
    import shapely

    rng = np.random.default_rng(3)
    n = 500
    g = GraspArray(np.column_stack([rng.uniform(0, 100, n), rng.uniform(0, 100, n), rng.uniform(-2, 2, n),
                                    rng.uniform(1, 60, n), rng.uniform(1, 30, n), np.zeros(n)]))
    h = GraspArray(g.data + rng.normal(0, 10, g.data.shape) * [1, 1, 0.3, 1, 1, 0])
    a, b = g.corners(), h.corners()
    pa = shapely.polygons(np.concatenate([a, a[:, :1]], 1))
    pb = shapely.polygons(np.concatenate([b, b[:, :1]], 1))
    inter = shapely.area(shapely.intersection(pa, pb))
    ref = inter / (shapely.area(pa) + shapely.area(pb) - inter)
    np.testing.assert_allclose(iou_exact(a, b), ref, atol=1e-9)


def test_iou_exact_matrix_shape():
    m = iou_exact_matrix(np.stack([square(0, 0, 10), square(5, 0, 10)]), np.stack([square(0, 0, 10)] * 3))
    assert m.shape == (2, 3)
    np.testing.assert_allclose(m[:, 0], [1.0, 1 / 3])


def brute_force_fill(corners):
    """Pixels whose integer centre is inside or on the closed convex polygon (rounded corners)."""
    q = np.round(np.asarray(corners, float))
    xs = np.arange(0, int(q[:, 0].max()) + 2)
    ys = np.arange(0, int(q[:, 1].max()) + 2)
    X, Y = np.meshgrid(xs, ys)
    inside_pos = np.ones(X.shape, bool)
    inside_neg = np.ones(X.shape, bool)
    for i in range(4):
        p, r = q[i], q[(i + 1) % 4]
        cross = (r[0] - p[0]) * (Y - p[1]) - (r[1] - p[1]) * (X - p[0])
        inside_pos &= cross >= 0
        inside_neg &= cross <= 0
    return {(int(x), int(y)) for x, y in zip(X[inside_pos | inside_neg], Y[inside_pos | inside_neg])}


def test_raster_iou_equals_brute_force_pixel_count():
    rng = np.random.default_rng(4)
    for _ in range(150):
        g = Grasp2D(rng.uniform(0, 60), rng.uniform(0, 60), rng.uniform(-2, 2), rng.uniform(3, 40), rng.uniform(3, 20))
        h = Grasp2D(g.x + rng.normal(0, 6), g.y + rng.normal(0, 6), g.angle_rad + rng.normal(0, 0.3),
                    g.width * rng.uniform(0.7, 1.3), g.height * rng.uniform(0.7, 1.3))
        pa, pb = brute_force_fill(g.corners()), brute_force_fill(h.corners())
        assert raster_fill_count(g.corners())[0] == len(pa)
        expected = len(pa & pb) / len(pa | pb)
        # integer corners on both sides (the prediction rounded by the caller)
        assert iou_raster(np.rint(g.corners()), h.corners())[0] == pytest.approx(expected, abs=1e-12)


def _reference_raster_iou(pred, gt, polygon):
    """The reference ``GraspRectangle.iou`` pixel part, verbatim in behaviour: float predicted
    corners, ground truth parsed with Python's ``round``, both through ``skimage.draw.polygon``
    on a canvas, 0 when either is empty."""
    gt_int = np.array([[round(v) for v in corner] for corner in np.asarray(gt).tolist()], float)
    rr1, cc1 = polygon(pred[:, 1], pred[:, 0])
    rr2, cc2 = polygon(gt_int[:, 1], gt_int[:, 0])
    if not len(rr1) or not len(rr2):
        return 0.0
    canvas = np.zeros((max(rr1.max(), rr2.max()) + 1, max(cc1.max(), cc2.max()) + 1))
    canvas[rr1, cc1] += 1
    canvas[rr2, cc2] += 1
    union = np.sum(canvas > 0)
    return 0.0 if union == 0 else np.sum(canvas == 2) / union


def _random_quad_pairs(rng, n):
    """Prediction/ground-truth pairs of four kinds: float grasp rectangles vs perturbed labels,
    arbitrary (non-convex, self-intersecting) quads, half-integer corners (vertices and edges on
    pixel centres, ties of the rounding), axis-aligned and degenerate boxes on the pixel grid;
    some reach negative coordinates."""
    pred, gt = [], []
    for i in range(n):
        kind = i % 4
        if kind == 0:
            g = Grasp2D(rng.uniform(-10, 90), rng.uniform(-10, 90), rng.uniform(-2, 2), rng.uniform(1, 60),
                        rng.uniform(1, 30))
            h = Grasp2D(g.x + rng.normal(0, 4), g.y + rng.normal(0, 4), g.angle_rad + rng.normal(0, 0.3),
                        g.width * rng.uniform(0.7, 1.3), g.height * rng.uniform(0.7, 1.3))
            pred.append(g.corners())
            gt.append(h.corners() + rng.normal(0, 1.5, (4, 2)))
        elif kind == 1:
            pred.append(rng.uniform(-5, 40, (4, 2)))
            gt.append(rng.uniform(-5, 40, (4, 2)))
        elif kind == 2:
            pred.append(rng.integers(-3, 30, (4, 2)) / 2.0)
            gt.append(rng.integers(-3, 30, (4, 2)) / 2.0)
        else:
            x0, y0 = rng.integers(-2, 30, 2)
            w, h = rng.integers(0, 15, 2)
            box = np.array([[x0, y0], [x0 + w, y0], [x0 + w, y0 + h], [x0, y0 + h]], float)
            pred.append(box)
            gt.append(box + rng.integers(-3, 4, (1, 2)))
    return np.array(pred, float), np.array(gt, float)


def test_raster_iou_equals_scikit_image_reference_on_random_quads():
    """Item 6: the raster IoU is the reference's, pixel for pixel, on 4,000 random pairs."""
    draw = pytest.importorskip("skimage.draw")
    pred, gt = _random_quad_pairs(np.random.default_rng(15), 4000)
    ours = iou_raster(pred, gt)
    ref = np.array([_reference_raster_iou(p, g, draw.polygon) for p, g in zip(pred, gt)])
    assert np.array_equal(ours, ref), np.flatnonzero(ours != ref)[:10]
    assert 0.1 < np.mean(ref > 0) < 0.9  # the pairs do overlap and do miss


def test_raster_fill_matches_scikit_image_polygon():
    draw = pytest.importorskip("skimage.draw")
    pred, gt = _random_quad_pairs(np.random.default_rng(5), 2000)
    for corners, rounded in ((pred, False), (gt, True)):
        counts = raster_fill_count(corners, round_corners=rounded)
        q = np.rint(corners) if rounded else corners
        expected = [len(draw.polygon(c[:, 1], c[:, 0])[0]) for c in q]
        assert counts.tolist() == expected


def test_raster_iou_keeps_prediction_floats():
    """A half-pixel shift of the prediction changes the raster IoU (rounding it would not)."""
    gt = square(0, 0, 10)
    shifted = square(0.4, 0, 10)  # rounds back onto gt
    assert iou_raster(np.rint(shifted), gt)[0] == 1.0
    assert iou_raster(shifted, gt)[0] == pytest.approx(110 / 121)  # column 0 centre left out


def test_raster_table_and_agreement_with_exact():
    a = square(0, 0, 10)
    # 11x11 closed pixel grid each; shifted by 5 -> overlap 6 columns x 11 rows
    assert iou_raster(a, square(5, 0, 10))[0] == pytest.approx(66 / (121 + 121 - 66))
    rng = np.random.default_rng(6)
    n = 4000
    g = GraspArray(np.column_stack([rng.uniform(50, 600, n), rng.uniform(50, 430, n), rng.uniform(-1.5, 1.5, n),
                                    rng.uniform(30, 90, n), rng.uniform(15, 45, n), np.zeros(n)]))
    # near misses: IoU spread around the 0.25 threshold
    h = GraspArray(g.data + rng.normal(0, 1, g.data.shape) * [14, 14, 0.25, 8, 5, 0])
    e = iou_exact(g.corners(), h.corners()) > 0.25
    r = iou_raster(g.corners(), h.corners()) > 0.25
    assert np.mean(e == r) >= 0.99
