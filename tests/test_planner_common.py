"""The planners' shared mask geometry against slow, obvious references: the fast forms
(OpenCV's exact distance transform, one gather per lookup, the runs read off a padded row, the
boundary found once per shape, the thickness bound) give the same values."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from scipy import ndimage

from toolkit.geometry import OrientedBox, boxes_corners
from toolkit.planners import common


def _blobs(seed: int, n: int = 12) -> list[np.ndarray]:
    """Masks ``(120, 160)``: unions of random discs and bars, some touching the image border,
    some with holes and several components."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        m = np.zeros((120, 160), np.uint8)
        for _ in range(int(rng.integers(1, 5))):
            cx, cy = (int(v) for v in rng.integers([-10, -10], [170, 130]))
            if rng.random() < 0.5:
                cv2.circle(m, (cx, cy), int(rng.integers(3, 40)), 1, -1)
            else:
                pts = cv2.boxPoints(((cx, cy), tuple(float(v) for v in rng.integers([5, 2], [120, 30])),
                                     float(rng.uniform(0, 180))))
                cv2.fillPoly(m, [np.round(pts).astype(np.int32)], 1)
        ys, xs = np.nonzero(m)
        for _ in range(int(rng.integers(0, 3)) if len(xs) else 0):  # holes punched in the object
            i = int(rng.integers(0, len(xs)))
            cv2.circle(m, (int(xs[i]), int(ys[i])), int(rng.integers(1, 6)), 0, -1)
        out.append(m.astype(bool))
    return out


MASKS = _blobs(0) + _blobs(1)


def _largest_8(mask: np.ndarray) -> np.ndarray:
    lab, n = ndimage.label(mask, structure=np.ones((3, 3)))
    if n == 0:
        return np.zeros_like(mask)
    sizes = ndimage.sum(mask, lab, range(1, n + 1))
    return lab == 1 + int(np.argmax(sizes))


@pytest.mark.parametrize("k", range(len(MASKS)))
def test_the_largest_component_and_the_shape_taken_on_its_own_box(k):
    mask = MASKS[k]
    ref = _largest_8(mask)
    assert np.array_equal(common.largest_component(mask), ref)
    shape = common.mask_shape(mask, 1.0)
    if not ref.any():
        assert shape is None
        return
    assert np.array_equal(shape.mask, ref)
    ys, xs = np.nonzero(ref)
    assert shape.area_px == len(xs)
    assert shape.centroid == pytest.approx([xs.mean() + 0.5, ys.mean() + 0.5], abs=1e-9)
    assert shape.bbox_xyxy.tolist() == [xs.min(), ys.min(), xs.max(), ys.max()]
    assert np.array_equal(shape.contour, common.outer_contour(ref))


@pytest.mark.parametrize("k", range(len(MASKS)))
def test_the_thickness_is_the_exact_distance_transforms_and_the_bound_holds(k):
    shape = common.mask_shape(MASKS[k], 1.0)
    if shape is None:
        pytest.skip("empty draw")
    padded = np.pad(shape.mask, 2)  # the image's border is background, as for the crop
    ref = float(ndimage.distance_transform_edt(padded).max())
    assert shape.max_inscribed_radius_px == ref  # exactly, not approximately
    assert common.thickness_bound_px(shape) >= common.thickness_px(shape)
    for frac in (0.1, 0.25, 0.5, 1.0):
        for width in (1.0, 5.0, 12.5, 30.0, 80.0):
            assert common.at_least_thickness_share(shape, width, frac) == (width >= frac * 2.0 * ref)


def test_past_float32s_exact_radii_scipys_transform_gives_the_thickness(monkeypatch):
    disc = np.zeros((200, 200), np.uint8)
    cv2.circle(disc, (100, 100), 60, 1, -1)
    want = float(ndimage.distance_transform_edt(np.pad(disc, 2)).max())
    monkeypatch.setattr(common, "_EXACT_DT_MAX_PX", 10.0)  # as if the radius were past 2,000 px
    calls = []
    edt = ndimage.distance_transform_edt
    monkeypatch.setattr(ndimage, "distance_transform_edt", lambda *a, **k: calls.append(1) or edt(*a, **k))
    assert common.mask_shape(disc.astype(bool), 1.0).max_inscribed_radius_px == want
    assert calls == [1]


def test_line_runs_of_no_reach_are_the_point_itself():
    shape = common.mask_shape(MASKS[0], 1.0)
    ys, xs = np.nonzero(shape.mask)
    p = np.array([[xs[0] + 0.5, ys[0] + 0.5], [xs[0] + 0.5, ys[0] + 0.5], [-4.0, -4.0]])
    u = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 0.0]])
    for reach in (0.0, -3.0):
        got = common.line_runs(shape, p, u, reach)
        assert np.array_equal(got, [[-0.5, 0.5], [-0.5, 0.5], [np.nan, np.nan]], equal_nan=True)
        assert np.array_equal(common.line_runs(shape, p[:1], u[:1], reach), got[:1])


def test_the_thickness_bound_is_tight_on_a_square_and_a_disc():
    sq = np.zeros((60, 60), bool)
    sq[10:21, 10:21] = True  # 11 x 11: the centre pixel is 6 px from the background
    shape = common.mask_shape(sq, 1.0)
    assert common.thickness_px(shape) == 12.0
    assert common.thickness_bound_px(shape) == pytest.approx(12.0, abs=1e-6)  # min(w, h) + 1
    disc = np.zeros((200, 200), np.uint8)
    cv2.circle(disc, (100, 100), 60, 1, -1)
    shape = common.mask_shape(disc.astype(bool), 1.0)
    assert common.thickness_px(shape) <= common.thickness_bound_px(shape) <= common.thickness_px(shape) + 3.0


def test_inside_reads_any_mask_type_and_is_false_off_the_image_and_at_nan():
    rng = np.random.default_rng(3)
    mask = (rng.random((30, 40)) > 0.5).astype(np.uint8) * 255  # not bool, not 0/1
    pts = rng.uniform(-5, 45, (7, 11, 2))
    pts[0, 0] = np.nan
    with np.errstate(invalid="ignore"):
        got = common.inside(mask, pts)
    assert got.dtype == bool and got.shape == (7, 11)
    want = np.zeros((7, 11), bool)
    for i in range(7):
        for j in range(11):
            x, y = pts[i, j]
            if np.isfinite(x) and 0 <= x < 40 and 0 <= y < 30:
                want[i, j] = mask[int(math.floor(y)), int(math.floor(x))] != 0
    assert np.array_equal(got, want)
    view = mask[:, ::2]  # a strided view, 20 columns wide
    q = rng.uniform(-2, 22, (50, 2))
    want = [0 <= x < 20 and 0 <= y < 30 and view[int(y), int(x)] != 0 for x, y in q]
    assert common.inside(view, q).tolist() == want and any(want)
    assert common.inside(np.zeros((0, 0), bool), np.array([[0.5, 0.5]])).tolist() == [False]
    assert common.inside(mask, np.array([np.inf, 3.0])).shape == ()  # one point: a 0-d array
    assert common.inside(mask, np.array([[1e300, 3.0], [-np.inf, 3.0]])).tolist() == [False, False]


def _runs_by_walking(shape, p, u, reach_px):
    """line_runs for one point, one sample at a time, read off the mask pixel by pixel."""
    n = int(math.ceil(reach_px))
    h, w = shape.mask.shape

    def on(k):
        x, y = p[0] + k * u[0], p[1] + k * u[1]
        return 0 <= x < w and 0 <= y < h and bool(shape.mask[int(math.floor(y)), int(math.floor(x))])

    hits = [on(k) for k in range(-n, n + 1)]  # every sample of the line, index n the point's
    if not hits[n]:
        return [np.nan, np.nan]
    hi = next((k for k in range(1, n + 1) if not hits[n + k]), n + 1) - 1
    lo = next((k for k in range(1, n + 1) if not hits[n - k]), n + 1) - 1
    return [-lo - 0.5, hi + 0.5]


@pytest.mark.parametrize("k", range(0, len(MASKS), 3))
def test_line_runs_match_a_walk_along_each_line(k):
    shape = common.mask_shape(MASKS[k], 1.0)
    if shape is None:
        pytest.skip("empty draw")
    rng = np.random.default_rng(k)
    ys, xs = np.nonzero(shape.mask)
    pick = rng.integers(0, len(xs), 15)
    pts = np.column_stack([xs[pick] + rng.random(15), ys[pick] + rng.random(15)])
    pts[0] = [-3.0, -3.0]  # off the mask: NaN
    ang = rng.uniform(0, 2 * np.pi, 15)
    u = np.column_stack([np.cos(ang), np.sin(ang)])
    for reach in (4.0, 25.0, 200.0):
        got = common.line_runs(shape, pts, u, reach)
        want = np.array([_runs_by_walking(shape, pts[i], u[i], reach) for i in range(15)])
        assert np.array_equal(got, want, equal_nan=True)


@pytest.mark.parametrize("k", range(len(MASKS)))
def test_the_boundary_is_every_mask_pixel_with_a_4_neighbour_off_it(k):
    shape = common.mask_shape(MASKS[k], 1.0)
    if shape is None:
        pytest.skip("empty draw")
    m = shape.mask
    inner = ndimage.binary_erosion(m, structure=ndimage.generate_binary_structure(2, 1), border_value=0)
    ys, xs = np.nonzero(m & ~inner)
    assert np.array_equal(shape.boundary_xy, np.column_stack([xs + 0.5, ys + 0.5]))


def test_the_corners_of_many_boxes_at_once_are_each_boxs():
    rng = np.random.default_rng(5)
    boxes = [OrientedBox(*rng.uniform([0, 0, 1, 1, -3], [600, 400, 90, 30, 3])) for _ in range(9)]
    got = boxes_corners(boxes)
    assert got.shape == (9, 4, 2)
    assert np.array_equal(got, np.stack([b.corners() for b in boxes]))
    assert boxes_corners([]).shape == (0, 4, 2)


@pytest.mark.parametrize("k", range(len(MASKS)))
def test_the_hole_area_is_the_filled_outline_less_the_mask(k):
    shape = common.mask_shape(MASKS[k], 1.0)
    if shape is None:
        pytest.skip("empty draw")
    filled = ndimage.binary_fill_holes(shape.mask)  # background 4-connected to the outside stays
    assert common.hole_area_px(shape) == float(filled.sum() - shape.mask.sum())


def test_some_drawn_masks_have_holes_and_several_components():
    shapes = [common.mask_shape(m, 1.0) for m in MASKS]
    assert sum(common.hole_area_px(s) > 0 for s in shapes if s is not None) >= 5
    assert sum(ndimage.label(m, structure=np.ones((3, 3)))[1] > 1 for m in MASKS) >= 5


def test_one_line_walked_gives_the_vectorised_run_exactly():
    rng = np.random.default_rng(11)
    for k in range(0, len(MASKS), 2):
        shape = common.mask_shape(MASKS[k], 1.0)
        if shape is None:
            continue
        ys, xs = np.nonzero(shape.mask)
        for _ in range(25):
            i = int(rng.integers(0, len(xs)))
            p = np.array([xs[i] + rng.random(), ys[i] + rng.random()])
            a = rng.uniform(0, 2 * np.pi)
            u = np.array([np.cos(a), np.sin(a)])
            for reach in (3.0, 30.0, 90.0):
                many = common.line_runs(shape, np.stack([p, p + 0.25]), np.stack([u, u]), reach)[0]
                one = common.line_runs(shape, p[None], u[None], reach)[0]
                assert np.array_equal(one, many)
    shape = common.mask_shape(MASKS[0], 1.0)
    with np.errstate(invalid="ignore"):
        assert np.isnan(common.line_runs(shape, np.array([[np.nan, 5.0]]), np.array([[1.0, 0.0]]), 10.0)).all()
        assert np.isnan(common.line_runs(shape, np.array([[-50.0, 5.0]]), np.array([[1.0, 0.0]]), 10.0)).all()
