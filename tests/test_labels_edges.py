"""Edge/corner features on drawn shapes with known answers."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from toolkit.geometry import angle_diff
from toolkit.labels.edges import EdgeConfig, extract_features

H, W = 480, 640


def polygon_mask(pts: np.ndarray) -> np.ndarray:
    """Pixels whose centre lies in the polygon (toolkit convention: centre = index + 0.5)."""
    m = np.zeros((H, W), np.uint8)
    cv2.fillPoly(m, [np.round((np.asarray(pts) - 0.5) * 16).astype(np.int32)], 1, cv2.LINE_8, 4)
    return m.astype(bool)


def rounded_rect(cx, cy, w, h, r, angle_rad) -> np.ndarray:
    """Outline points of a rounded rectangle (corner radius r) rotated by angle_rad."""
    pts = []
    for sx, sy, a0 in ((1, 1, 0), (-1, 1, 90), (-1, -1, 180), (1, -1, 270)):
        ccx, ccy = sx * (w / 2 - r), sy * (h / 2 - r)
        for t in np.linspace(a0, a0 + 90, 24):
            pts.append((ccx + r * math.cos(math.radians(t)), ccy + r * math.sin(math.radians(t))))
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.asarray(pts) @ np.array([[c, s], [-s, c]]) + [cx, cy]


def split(boxes):
    return [b for b in boxes if b.class_name == "edge"], [b for b in boxes if b.class_name == "corner"]


def match(boxes, expected_xy, tol_px):
    """Every expected point has exactly one box within tol_px."""
    got = np.array([[b.cx, b.cy] for b in boxes])
    for p in expected_xy:
        d = np.hypot(*(got - p).T)
        assert np.sum(d < tol_px) == 1, (p, got)


def test_axis_square_known_places():
    m = np.zeros((H, W), bool)
    m[100:201, 200:301] = True  # pixels 200..300 x 100..200: outline x 200..301, y 100..201
    edges, corners = split(extract_features(m))
    assert len(edges) == 4 and len(corners) == 4
    match(edges, [(250.5, 100), (301, 150.5), (250.5, 201), (200, 150.5)], 0.6)
    match(corners, [(200, 100), (301, 100), (301, 201), (200, 201)], 0.6)
    for e in edges:
        assert e.w == pytest.approx(101, abs=1.5)
        assert e.h == EdgeConfig().edge_thickness_px
        assert min(angle_diff(e.angle_rad, 0), angle_diff(e.angle_rad, math.pi / 2)) < 1e-6
    for c in corners:  # bisector of a right angle: +-45 degrees
        assert angle_diff(abs(c.angle_rad), math.pi / 4) < 1e-6
    assert [b.class_id for b in edges] == [0] * 4 and [b.class_id for b in corners] == [1] * 4


@pytest.mark.parametrize("angle_deg", [17.0, 30.0, 45.0, 72.0])
def test_rotated_rectangle(angle_deg):
    a = math.radians(angle_deg)
    pts = rounded_rect(320, 240, 160, 90, 0.01, a)
    edges, corners = split(extract_features(polygon_mask(pts)))
    assert len(edges) == 4 and len(corners) == 4
    u, v = np.array([math.cos(a), math.sin(a)]), np.array([-math.sin(a), math.cos(a)])
    mids = [np.array([320, 240]) + s * 45 * v for s in (-1, 1)] + [np.array([320, 240]) + s * 80 * u for s in (-1, 1)]
    match(edges, mids, 3.0)
    verts = [np.array([320, 240]) + sx * 80 * u + sy * 45 * v for sx in (-1, 1) for sy in (-1, 1)]
    match(corners, verts, 3.0)
    for e in edges:
        assert min(angle_diff(e.angle_rad, a), angle_diff(e.angle_rad, a + math.pi / 2)) < math.radians(2)


@pytest.mark.parametrize("radius", [20, 35, 50, 70, 90])
def test_disc_has_no_features(radius):
    m = np.zeros((H, W), np.uint8)
    cv2.circle(m, (320, 240), radius, 1, -1)
    assert extract_features(m.astype(bool)) == []


@pytest.mark.parametrize("angle_deg", [0.0, 25.0])
def test_rounded_rectangle_has_four_curved_corners(angle_deg):
    a = math.radians(angle_deg)
    r = 15.0
    pts = rounded_rect(320, 240, 160, 90, r, a)
    edges, corners = split(extract_features(polygon_mask(pts)))
    assert len(edges) == 4 and len(corners) == 4
    u, v = np.array([math.cos(a), math.sin(a)]), np.array([-math.sin(a), math.cos(a)])
    # a curved corner sits on the arc, near its midpoint: centre of the arc + r along the diagonal
    arc_mid = [np.array([320, 240]) + sx * (80 - r) * u + sy * (45 - r) * v
               + r * (sx * u + sy * v) / math.sqrt(2) for sx in (-1, 1) for sy in (-1, 1)]
    match(corners, arc_mid, 3.0)
    for e in edges:  # straight part only: 160 - 2r or 90 - 2r long
        assert min(abs(e.w - 130), abs(e.w - 60)) < 16  # may run a few px into the arcs


def test_empty_and_tiny_masks():
    assert extract_features(np.zeros((H, W), bool)) == []
    m = np.zeros((H, W), bool)
    m[10:13, 10:13] = True
    assert extract_features(m) == []


def test_deterministic():
    pts = rounded_rect(300, 200, 140, 70, 10, 0.4)
    m = polygon_mask(pts)
    a = [b.to_dict() for b in extract_features(m)]
    b = [b.to_dict() for b in extract_features(m.copy())]
    assert a == b


def stadium(cx, cy, length, r, angle_rad, end_bulge=None) -> np.ndarray:
    """Outline of a bar ``length`` long and ``2 r`` wide whose ends are half-discs (a handle's
    round tip), or, with ``end_bulge``, shallow arcs bulging that far (a lying can's thin ends)."""
    pts = []
    for sx, a0 in ((1, -90), (-1, 90)):
        t = np.radians(np.linspace(a0, a0 + 180, 60))
        bulge = r if end_bulge is None else end_bulge
        pts += list(zip(sx * length / 2 + np.cos(t) * bulge, np.sin(t) * r))
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.asarray(pts) @ np.array([[c, s], [-s, c]]) + [cx, cy]


@pytest.mark.parametrize("r", [14.0, 20.0, 45.0])
@pytest.mark.parametrize("angle_deg", [0.0, 23.0, 52.0, 81.0])
def test_round_ends_are_no_corners(r, angle_deg):
    """Sides running tangentially into half-discs: two edges, no corner (the ends' digitised flat
    runs are no edges either)."""
    edges, corners = split(extract_features(polygon_mask(stadium(320, 240, 120, r, math.radians(angle_deg)))))
    assert len(edges) == 2 and corners == [], [(c.cx, c.cy) for c in corners]


@pytest.mark.parametrize("a", [0.0, 0.2, 0.7])
def test_thin_bulging_ends_have_kink_corners(a):
    """A lying can seen from above: sides meeting thin elliptic ends, whose curvature concentrates
    where they meet the sides -> 4 corners at the sides' ends."""
    edges, corners = split(extract_features(polygon_mask(stadium(320, 240, 140, 30, a, end_bulge=4))))
    assert len(edges) == 2 and len(corners) == 4
    u, v = np.array([math.cos(a), math.sin(a)]), np.array([-math.sin(a), math.cos(a)])
    match(corners, [np.array([320, 240]) + sx * 70 * u + sy * 30 * v for sx in (-1, 1) for sy in (-1, 1)], 3.0)


def test_narrow_square_end_has_two_corners():
    """A stick 8 px wide with square ends: both corners of each end (8 px apart) are found."""
    m = np.zeros((H, W), bool)
    m[200:208, 100:300] = True
    edges, corners = split(extract_features(m))
    assert len(edges) == 2
    match(corners, [(100, 200), (100, 208), (300, 200), (300, 208)], 2.0)


def test_bench_matching_counts_difficult_edges_apart():
    from toolkit.benchmarks.labels import feature_matches
    from toolkit.geometry import OrientedBox

    truth_edges = [{"p0": [100.0, 100.0], "p1": [160.0, 100.0], "length_px": 60.0}]
    difficult = np.array([[[100.0, 100.0], [160.0, 100.0]], [[200.0, 100.0], [230.0, 130.0]]])

    def edge(cx, cy, ang):
        return OrientedBox(cx, cy, 20.0, 8.0, ang, 0, 1.0, "edge")

    hit = edge(130.5, 100.2, 0.0)
    mislocated = edge(148.0, 100.0, 0.0)  # on the exact edge, 18 px off its middle: a false alarm
    on_bowed = edge(215.0, 115.0, math.pi / 4)  # on a nearly straight stretch only: difficult
    m = feature_matches([hit, mislocated, on_bowed], truth_edges, [], difficult)
    assert (m["edge_tp"], m["edge_pred"], m["edge_difficult"], m["edge_pred_all"]) == (1, 2, 1, 3)
    m = feature_matches([hit, mislocated, on_bowed], truth_edges, [])  # strict
    assert (m["edge_tp"], m["edge_pred"], m["edge_difficult"]) == (1, 3, 0)
    across = edge(215.0, 115.0, -math.pi / 4)  # on the stretch but across it: a false alarm
    assert feature_matches([across], truth_edges, [], difficult)["edge_pred"] == 1
