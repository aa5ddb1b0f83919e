"""The features planner (feature-detection-grasping paper) on synthetic shapes with known answers.

Masks are drawn with cv2; edge/corner features are built by hand (centre = edge midpoint, ``w`` =
edge length along ``angle_rad``), so each test isolates one branch of Alg. 1-3.
"""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np
import pytest

from toolkit.geometry import OrientedBox, angle_diff
from toolkit.planners import common, get_planner
from toolkit.planners.features import (
    FeaturesConfig,
    FeaturesPlanner,
    abstract_shape,
    d_max_px,
    detect_features,
    gripper_px,
    plan_features,
    pose_cm,
)

H, W = 480, 640
# the default gripper in pixels at Cornell's assumed camera (580 px at 640 wide) and 0.7 m
MARGIN_PX = gripper_px(FeaturesConfig(), 580.0, 0.70)["margin_px"]
# hand-made detections planned as given, by the paper's branches (by default a model's poor
# detections, or fewer than 3, hand over to the labeller's features of the mask)
AS_DETECTED = {"unrepresentative": "edges"}


def edge(p, q, thickness=4.0):
    """An edge feature from segment p -> q."""
    p, q = np.asarray(p, float), np.asarray(q, float)
    d = q - p
    c = (p + q) / 2
    return OrientedBox(c[0], c[1], float(np.hypot(*d)), thickness, math.atan2(d[1], d[0]), 0, 1.0, "edge")


def corner(p, size=16.0):
    return OrientedBox(p[0], p[1], size, size, 0.0, 1, 1.0, "corner")


def poly_mask(points) -> np.ndarray:
    m = np.zeros((H, W), np.uint8)
    cv2.fillPoly(m, [np.round(np.asarray(points, float) - 0.5).astype(np.int32)], 1)
    return m.astype(bool)


def polygon_features(points, with_corners=True):
    pts = np.asarray(points, float)
    feats = [edge(pts[i], pts[(i + 1) % len(pts)]) for i in range(len(pts))]
    if with_corners:
        feats += [corner(p) for p in pts]
    return feats


def box_points(cx, cy, w, h, angle_deg=0.0):
    return cv2.boxPoints(((cx, cy), (w, h), angle_deg))


def closing_axis(g) -> np.ndarray:
    return np.array([math.cos(g.angle_rad), math.sin(g.angle_rad)])


# --------------------------------------------------------------------------------------------
# formulas


def test_d_max_is_m_f_over_d():
    cfg = FeaturesConfig(gripper_max_opening_m=0.1, focal_px=600.0, camera_distance_m=0.5)
    assert d_max_px(cfg) == pytest.approx(120.0)


def test_pose_cm_eqs_12_to_15():
    # contacts 40 px apart vertically, midpoint 40 px above the image centre; d/f = 60 cm / 600 px
    pose = pose_cm((300, 180), (340, 220), (640, 480), focal_px=600.0, distance_m=0.6)
    assert pose["x_obj_px"] == pytest.approx(320.0) and pose["y_obj_px"] == pytest.approx(200.0)
    assert pose["x_gripper_px"] == pytest.approx(0.0) and pose["y_gripper_px"] == pytest.approx(40.0)
    assert pose["y_cm"] == pytest.approx(4.0) and pose["x_cm"] == pytest.approx(0.0)
    assert pose["theta_obj_deg"] == pytest.approx(45.0)  # arctan(dx / dy) = arctan(1)
    assert pose["opening_cm"] == pytest.approx(math.hypot(40, 40) * 0.1)
    horizontal = pose_cm((300, 240), (340, 240), (640, 480), 600.0, 0.6)
    assert horizontal["theta_obj_deg"] == pytest.approx(90.0)


def test_abstract_shape_of_a_square_of_centres():
    feats = [corner((100, 100)), corner((200, 100)), corner((200, 200)), corner((100, 200))]
    a = abstract_shape(feats, ratio=1.0)
    assert a.area_px == pytest.approx(10000.0)
    np.testing.assert_allclose(a.centroid, [150, 150])
    assert abstract_shape(feats[:2]) is None  # fewer than 3 features: step bypassed


# --------------------------------------------------------------------------------------------
# parallel edges


def test_long_box_is_grasped_across_its_narrow_width_not_its_length():
    pts = box_points(320, 240, 200, 60)  # 200 wide (x), 60 tall (y); d_max ~ 83.6 px
    r = plan_features(poly_mask(pts), polygon_features(pts), FeaturesConfig())
    assert r.extras[0]["branch"] == "parallel_edges"
    g = r.grasps[0]
    assert angle_diff(g.angle_rad, math.pi / 2) < 1e-6  # closing along y, across the 60 px side
    assert g.width == pytest.approx(60 + MARGIN_PX, abs=1e-6)
    assert (g.x, g.y) == pytest.approx((320, 240), abs=1e-6)
    # the 200 px pair is beyond reach, so no ranked grasp closes along x
    assert all(angle_diff(x.angle_rad, 0.0) > math.radians(45) for x in r.grasps)


def test_box_wider_than_reach_in_both_directions_gets_the_shortest_chord_flagged():
    pts = box_points(320, 240, 150, 150)
    r = plan_features(poly_mask(pts), polygon_features(pts), FeaturesConfig())
    assert len(r.grasps) == 1 and r.info["exceeds_reach"] is True
    assert r.extras[0]["exceeds_reach"] is True and r.extras[0]["branch"] == "rotational_search"
    g = r.grasps[0]
    assert g.width == pytest.approx(150 + MARGIN_PX, abs=1.5)  # a side, not a diagonal
    assert g.score < 0.05  # ranked below any feasible grasp (score 1 / (1 + rank) >= 0.2)


def test_disc_wider_than_reach_gets_its_diameter_flagged_exceeds_reach():
    import cv2

    m = np.zeros((480, 640), np.uint8)
    cv2.circle(m, (320, 240), 60, 1, -1)  # diameter 121 px > d_max 83.6 px
    r = plan_features(m.astype(bool), [], FeaturesConfig(**AS_DETECTED))
    assert len(r.grasps) == 1 and r.extras[0]["exceeds_reach"]
    g = r.grasps[0]
    assert (g.x, g.y) == pytest.approx((320.5, 240.5), abs=1.0)
    assert g.width - MARGIN_PX == pytest.approx(121, abs=2.0)
    small = np.zeros((480, 640), np.uint8)
    cv2.circle(small, (320, 240), 30, 1, -1)  # fits: an ordinary grasp, not flagged
    r2 = plan_features(small.astype(bool), [], FeaturesConfig(**AS_DETECTED))
    assert not any(e["exceeds_reach"] for e in r2.extras) and "exceeds_reach" not in r2.info


def test_unrepresentative_features_put_the_rotational_search_first():
    # a long bar with one short edge pair at its far end: the abstract shape (hull of the
    # feature centres) is far smaller than the segmented bar, so the segmentation decides
    pts = box_points(320, 240, 60, 40)
    mask = poly_mask(pts)
    far = [OrientedBox(300, 220, 8, 4, 0.0, class_name="edge"), OrientedBox(300, 260, 8, 4, 0.0, class_name="edge"),
           OrientedBox(292, 240, 4, 4, 0.0, class_name="corner")]
    cfg = FeaturesConfig(unrepresentative="rotational")
    r = plan_features(mask, far, cfg)
    assert r.info["shape"]["features_representative"] is False
    assert r.extras[0]["branch"] == "rotational_search"
    assert any(e["branch"] == "parallel_edges" for e in r.extras[1:])
    r_edges = plan_features(mask, far, FeaturesConfig(unrepresentative="edges"))
    assert r_edges.extras[0]["branch"] == "parallel_edges"


def test_rotated_box_closing_direction_follows_the_box():
    pts = box_points(300, 250, 180, 50, 30.0)  # long side at 30 degrees
    r = plan_features(poly_mask(pts), polygon_features(pts), FeaturesConfig())
    g = r.grasps[0]
    assert r.extras[0]["branch"] == "parallel_edges"
    assert math.degrees(angle_diff(g.angle_rad, math.radians(120))) < 1.0
    assert g.width == pytest.approx(50 + MARGIN_PX, abs=1.0)


def test_shape_without_parallel_edges_is_grasped_after_the_threshold_loosens():
    # narrow isosceles triangle: its two long sides differ by ~19.85 degrees
    pts = [(320, 100), (355, 300), (285, 300)]
    feats = polygon_features(pts)
    r = plan_features(poly_mask(pts), feats, FeaturesConfig())
    assert r.extras[0]["branch"] == "parallel_edges"
    assert r.info["parallel_threshold_deg"] == pytest.approx(20.0)  # 10 -> 15 -> 20
    strict = plan_features(poly_mask(pts), feats, FeaturesConfig(angle_max_deg=15.0))
    assert strict.extras[0]["branch"] != "parallel_edges"


def test_misaligned_parallel_pair_is_rejected():
    # two horizontal edges offset along their length (Fig. 8c): centre line at ~17 degrees
    mask = poly_mask(box_points(350, 215, 200, 30))
    feats = [edge((250, 200), (350, 200)), edge((350, 230), (450, 230))]
    r = plan_features(mask, feats, FeaturesConfig(rotational_fallback=False, **AS_DETECTED))
    assert r.grasps and r.extras[0]["branch"] == "longest_edge_projection"


def test_optimisation_projects_the_shorter_centre_onto_the_longer_edge():
    mask = poly_mask(box_points(320, 220, 120, 40))
    feats = [edge((290, 200), (310, 200)), edge((270, 240), (370, 240))]  # short above, long below
    r = plan_features(mask, feats, FeaturesConfig(**AS_DETECTED))
    c = np.array(r.extras[0]["contacts"])
    np.testing.assert_allclose(c, [[300, 200], [300, 240]], atol=1e-9)  # K straight below
    assert angle_diff(r.grasps[0].angle_rad, math.pi / 2) < 1e-9


# --------------------------------------------------------------------------------------------
# longest-edge projection and single edge


def test_longest_edge_projection_then_the_next_longest_when_out_of_reach():
    # right triangle: legs 60 (x) and 80 (y), hypotenuse 100
    o = np.array([200.0, 150.0])
    pts = [o, o + (60, 0), o + (0, 80)]
    feats = polygon_features(pts, with_corners=False)
    # edges only: the hull of the three edge midpoints is a quarter of the triangle, a poor
    # representation; "edges" keeps the edge branches first regardless
    # the paper's contacts (square_max_deg 0: not turned square to the leg)
    # and the paper's reach test (contacts at most d_max apart, opening_fits_gripper off)
    cfg = FeaturesConfig(angle_max_deg=30.0, gripper_max_opening_m=0.1, focal_px=500.0,
                         camera_distance_m=1.0, unrepresentative="edges", square_max_deg=0.0,
                         opening_fits_gripper=False)  # d_max 50 px
    r = plan_features(poly_mask(pts), feats, cfg)
    assert r.extras[0]["branch"] == "longest_edge_projection"
    c = np.array(r.extras[0]["contacts"])
    # hypotenuse midpoint (230, 190) projected along its inward normal to the leg x = 200
    np.testing.assert_allclose(c[0], o + (30, 40), atol=1e-9)
    assert np.linalg.norm(c[1] - c[0]) == pytest.approx(37.5, abs=1.5)
    # the default test (the opening fits the gripper: 37.5 px plus the 4 px margin within 50) agrees
    fits = plan_features(poly_mask(pts), feats, dataclasses.replace(cfg, opening_fits_gripper=True))
    assert fits.extras[0]["branch"] == "longest_edge_projection" and fits.info["contact_max_px"] < 50.0
    np.testing.assert_allclose(fits.extras[0]["contacts"], r.extras[0]["contacts"], atol=1e-9)
    tight = FeaturesConfig(angle_max_deg=30.0, gripper_max_opening_m=0.1, focal_px=330.0,
                           camera_distance_m=1.0, square_max_deg=0.0, opening_fits_gripper=False,
                           **AS_DETECTED)  # d_max 33: hypotenuse fails, 80 px leg next
    r2 = plan_features(poly_mask(pts), feats, tight)
    c2 = np.array(r2.extras[0]["contacts"])
    np.testing.assert_allclose(c2[0], o + (0, 40), atol=1e-9)
    assert np.linalg.norm(c2[1] - c2[0]) == pytest.approx(30.0, abs=1.5)


def test_stick_with_one_edge_uses_single_edge():
    pts = box_points(320, 240, 120, 10, -20.0)
    stick_dir = math.radians(-20.0)
    u = np.array([math.cos(stick_dir), math.sin(stick_dir)])
    top = np.array([320, 240]) - 5 * np.array([-u[1], u[0]])
    r = plan_features(poly_mask(pts), [edge(top - 55 * u, top + 55 * u)], FeaturesConfig(**AS_DETECTED))
    assert r.extras[0]["branch"] == "single_edge"
    g = r.grasps[0]
    assert math.degrees(angle_diff(g.angle_rad, stick_dir + math.pi / 2)) < 1e-6
    assert np.linalg.norm(np.array([g.x, g.y]) - (320, 240)) < 1.5  # centred on the stick
    assert g.width == pytest.approx(10 + MARGIN_PX, abs=2.0)


# --------------------------------------------------------------------------------------------
# rotational search


def test_disc_is_grasped_through_its_centre():
    m = np.zeros((H, W), np.uint8)
    cv2.circle(m, (300, 200), 35, 1, -1)
    r = plan_features(m.astype(bool), [], FeaturesConfig(**AS_DETECTED))
    assert r.extras[0]["branch"] == "rotational_search"
    g = r.grasps[0]
    assert np.linalg.norm(np.array([g.x, g.y]) - (300.5, 200.5)) < 1.0  # pixel centres
    assert g.width == pytest.approx(71 + MARGIN_PX, abs=3.0)  # diameter 71 px, +-1 px per end on the grid


def _mug():
    """Vertical elliptic body (semi-axes 40 x 90) with a short handle tab on its right."""
    m = np.zeros((H, W), np.uint8)
    cv2.ellipse(m, (320, 240), (40, 90), 0, 0, 360, 1, -1)
    cv2.rectangle(m, (355, 215), (367, 265), 1, -1)  # handle: x 355..367, y 215..265
    return m.astype(bool)


def test_mug_handle_corner_is_avoided():
    mask = _mug()
    handle_box = OrientedBox(362, 240, 16, 56, 0.0, 1, 1.0, "corner")
    cfg = FeaturesConfig(rotation_step_deg=2.0, gripper_max_opening_m=0.15, **AS_DETECTED)
    free = plan_features(mask, [], cfg)
    boxes = handle_box.corners()[None]
    chord = np.array(free.extras[0]["contacts"])
    # without the corner the shortest chord runs through the handle ...
    assert common.segments_hit_boxes(chord[:1], chord[1:], boxes)[0, 0]
    avoided = plan_features(mask, [handle_box], cfg)
    assert avoided.extras[0]["branch"] == "rotational_search"
    for e in avoided.extras:  # ... with it, no ranked chord touches the handle box
        c = np.array(e["contacts"])
        assert not common.segments_hit_boxes(c[:1], c[1:], boxes)[0, 0]
    assert avoided.info["rotational"]["discarded_by_corners"] > 0


def test_goggles_grasped_across_a_lens_when_every_chord_through_the_bridge_sets_a_jaw_on_a_lens():
    # two lenses (26 x 18 px semi-axes) at x 290 and 350 joined by an 8 px bridge: the centroid
    # lies on the bridge, and every chord through it puts a jaw plate onto a lens
    m = np.zeros((H, W), np.uint8)
    for cx in (290, 350):
        cv2.ellipse(m, (cx, 240), (26, 18), 0, 0, 360, 1, -1)
    m[236:244, 300:340] = 1
    mask = m.astype(bool)
    paper = plan_features(mask, [], FeaturesConfig(jaws_on_object_max=1.0, **AS_DETECTED))
    assert (paper.grasps[0].x, paper.grasps[0].y) == pytest.approx((320.0, 240.0), abs=3.0)  # on the bridge
    r = plan_features(mask, [], FeaturesConfig(**AS_DETECTED))
    assert r.info["rotational"]["jaws_on_object"] > 0 and r.info["rotational"]["through_halves"] > 0
    g = r.grasps[0]
    assert min(abs(g.x - 290.0), abs(g.x - 350.0)) <= 4.0 and abs(g.y - 240.0) <= 3.0  # a lens's middle
    assert angle_diff(g.angle_rad, math.pi / 2) <= math.radians(15.0)  # across its short axis
    c = np.array(r.extras[0]["contacts"])
    u = (c[1] - c[0]) / np.linalg.norm(c[1] - c[0])
    jaw = gripper_px(FeaturesConfig(), 580.0, 0.70)["jaw_px"]
    assert common.jaw_plates_on_mask(c[:1], c[1:], u[None], mask, jaw, MARGIN_PX)[0] == 0.0
    # a convex object is left as the paper plans it: some chord through its centroid is clear
    # (within the pixel grid's tolerance), for a bar and, with the paper's reach test, for
    # random convex polygons
    bar = poly_mask(box_points(320, 240, 120, 40))
    assert "jaws_on_object" not in plan_features(bar, [], FeaturesConfig(**AS_DETECTED)).info["rotational"]
    # (at tolerance 0 the 5 degree search lets a plate clip a corner of a few of them; the
    # default tenth of a plate is the pixel grid's tolerance), with the paper's reach test
    rng = np.random.default_rng(0)
    tol = FeaturesConfig().jaws_on_object_max
    fired, fired_default = {0.0: 0, tol: 0}, []
    for _ in range(200):
        ang = np.sort(rng.uniform(0, 2 * math.pi, int(rng.integers(3, 6))))
        r = rng.uniform(25, 60, len(ang))
        pts = np.column_stack([320 + r * np.cos(ang), 240 + r * np.sin(ang)])
        m = np.zeros((H, W), np.uint8)
        cv2.fillPoly(m, [np.round(cv2.convexHull(pts.astype(np.float32)).reshape(-1, 2)).astype(np.int32)], 1)
        if m.sum() >= 800:
            for t in fired:
                res = plan_features(m.astype(bool), [], FeaturesConfig(jaws_on_object_max=t, opening_fits_gripper=False,
                                                                       **AS_DETECTED))
                fired[t] += "jaws_on_object" in res.info["rotational"]
            res = plan_features(m.astype(bool), [], FeaturesConfig(**AS_DETECTED))
            if "jaws_on_object" in res.info["rotational"]:
                fired_default.append((m.astype(bool), res))
    assert fired[0.0] > 0 and fired[tol] == 0
    # with the default reach test (the opening fits the gripper) a long flat triangle, whose one
    # clear chord through the centroid is now out of reach, sets a plate on itself with every
    # chord left: the rule fires there, and its grasp sets no plate on the object
    assert len(fired_default) <= 2  # (1 of them with seed 0)
    for m, res in fired_default:
        c = np.array(res.extras[0]["contacts"])
        u = (c[1] - c[0]) / np.linalg.norm(c[1] - c[0])
        assert common.jaw_plates_on_mask(c[:1], c[1:], u[None], m, jaw, MARGIN_PX)[0] <= tol


def test_segments_hit_boxes_table():
    box = OrientedBox(10, 10, 4, 4, 0.0).corners()[None]
    a = np.array([[0, 10], [0, 0], [0, 13], [11, 11]], float)
    b = np.array([[20, 10], [20, 0], [20, 9], [11.5, 11.5]], float)
    assert common.segments_hit_boxes(a, b, box)[:, 0].tolist() == [True, False, True, True]


# --------------------------------------------------------------------------------------------
# failures and fallbacks


def test_empty_mask_without_features_gives_a_reason():
    r = plan_features(np.zeros((H, W), bool), [], FeaturesConfig())
    assert r.grasps == [] and r.reason
    r2 = plan_features(None, [], FeaturesConfig())
    assert r2.grasps == [] and "segmentation" in r2.reason


def test_failed_segmentation_falls_back_to_the_abstract_shape():
    pts = box_points(320, 240, 160, 50)
    r = plan_features(None, polygon_features(pts), FeaturesConfig())
    assert r.info["centroid_source"] == "abstract_shape"
    assert r.grasps and r.extras[0]["branch"] == "parallel_edges"
    assert angle_diff(r.grasps[0].angle_rad, math.pi / 2) < 1e-6


def test_shape_comparison_is_recorded():
    pts = box_points(320, 240, 160, 50)
    r = plan_features(poly_mask(pts), polygon_features(pts), FeaturesConfig(concave_ratio=1.0))
    assert 0.9 < r.info["shape"]["area_ratio"] <= 1.05  # corner centres span the whole box
    assert r.info["shape"]["features_representative"]


def test_config_rejects_bad_values():
    with pytest.raises(ValueError):
        FeaturesConfig(source="nope")
    with pytest.raises(ValueError):
        FeaturesConfig(angle_step_deg=0.0)


# --------------------------------------------------------------------------------------------
# sources and the per-scene pipeline


class _FakeScene:
    def __init__(self, rgb):
        self._rgb = rgb

    def rgb(self):
        return self._rgb

    def depth(self):
        return None


def test_model_source_uses_the_loaded_predictor(monkeypatch):
    import types

    pts = box_points(320, 240, 160, 50)
    calls = []

    class FakePredictor:
        validated_conf = 0.07  # where its validation F1 peaked

        def predict(self, image_rgb, conf=0.25):
            calls.append(conf)
            return polygon_features(pts)

    fake_models = types.SimpleNamespace(load=lambda path: FakePredictor())
    monkeypatch.setitem(__import__("sys").modules, "toolkit.models", fake_models)
    common.clear_predictor_cache()
    rgb = np.full((H, W, 3), 255, np.uint8)
    feats = detect_features("model:/x/edges.onnx", None, rgb, conf=0.4)
    assert len(feats) == 8 and calls == [0.4]
    detect_features("model:/x/edges.onnx", None, rgb)  # no threshold given: the model's validated one
    assert calls == [0.4, 0.07]

    mask = poly_mask(pts)
    seg = types.SimpleNamespace(segment_image_mask=lambda scene, config=None: types.SimpleNamespace(
        mask=mask, source="fake", info={}))
    monkeypatch.setitem(__import__("sys").modules, "toolkit.segment", seg)
    r = FeaturesPlanner().plan_scene(_FakeScene(rgb), FeaturesConfig(source="model:/x/edges.onnx"))
    assert r.grasps and r.extras[0]["branch"] == "parallel_edges"
    assert set(r.timing_ms) == {"segmentation", "detection", "planning"}
    common.clear_predictor_cache()


def _plan_with_model_features(monkeypatch, mask, model_features, **cfg):
    import sys
    import types

    class FakePredictor:
        def predict(self, image_rgb, conf=0.25):
            return list(model_features)

    monkeypatch.setitem(sys.modules, "toolkit.models", types.SimpleNamespace(load=lambda path: FakePredictor()))
    monkeypatch.setitem(sys.modules, "toolkit.segment", types.SimpleNamespace(
        segment_image_mask=lambda scene, config=None: types.SimpleNamespace(mask=mask, source="fake", info={})))
    common.clear_predictor_cache()
    try:
        return FeaturesPlanner().plan_scene(_FakeScene(np.full((H, W, 3), 255, np.uint8)),
                                            FeaturesConfig(source="model:m.onnx", **cfg))
    finally:
        common.clear_predictor_cache()


def test_poor_model_features_fall_back_to_the_labeller(monkeypatch):
    # a 160 x 50 bar; the model saw only a few features at its far end (their hull is a sliver
    # of the bar): the labeller's edges of the mask decide (unrepresentative: labeller), so the
    # grasp closes across the bar at its middle, flagged as the fallback's
    pts = box_points(320, 240, 160, 50)
    mask = poly_mask(pts)
    far = [OrientedBox(396, 220, 6, 4, 0.0, class_name="edge"), OrientedBox(396, 260, 6, 4, 0.0, class_name="edge"),
           OrientedBox(400, 240, 4, 4, 0.0, class_name="corner")]
    r = _plan_with_model_features(monkeypatch, mask, far)
    assert r.info["fallback"] == "labeller" and r.info["model_features"]["shape"]["features_representative"] is False
    assert all(e["fallback"] == "labeller" for e in r.extras)
    g = r.grasps[0]
    assert r.extras[0]["branch"] == "parallel_edges"
    assert (g.x, g.y) == pytest.approx((320.5, 240.5), abs=3.0)
    assert angle_diff(g.angle_rad, math.pi / 2) < math.radians(3)
    # too few detections for an abstract shape count as poor too
    two = _plan_with_model_features(monkeypatch, mask, far[:2])
    assert two.info["fallback"] == "labeller" and two.extras[0]["branch"] == "parallel_edges"
    # features that outline the bar are the model's own, not flagged
    good = _plan_with_model_features(monkeypatch, mask, polygon_features(pts))
    assert "fallback" not in good.info and not any("fallback" in e for e in good.extras)
    # the default; the rotational search on the mask instead on request
    assert FeaturesConfig().unrepresentative == "labeller"
    direct = plan_features(mask, far, FeaturesConfig())
    assert direct.info["fallback"] == "labeller" and direct.grasps[0] == r.grasps[0]
    rot = _plan_with_model_features(monkeypatch, mask, far, unrepresentative="rotational")
    assert "fallback" not in rot.info and rot.extras[0]["branch"] == "rotational_search"


def test_labeller_source_on_a_drawn_box():
    mask = poly_mask(box_points(320, 240, 140, 40))
    feats = detect_features("labeller", mask, None)
    assert any(f.class_name == "edge" for f in feats)
    r = plan_features(mask, feats, FeaturesConfig())
    assert r.grasps and angle_diff(r.grasps[0].angle_rad, math.pi / 2) < math.radians(5)


def test_registry_resolves_the_planner():
    cls = get_planner("features")
    assert cls is FeaturesPlanner and cls.Config is FeaturesConfig and cls.name == "features"


def test_pipeline_falls_back_to_the_abstract_shape_when_segmentation_fails(monkeypatch):
    import sys
    import types

    pts = box_points(320, 240, 160, 50)

    class FakePredictor:
        def predict(self, image_rgb, conf=0.25):
            return polygon_features(pts)

    monkeypatch.setitem(sys.modules, "toolkit.models",
                        types.SimpleNamespace(load=lambda path: FakePredictor()))
    monkeypatch.setitem(sys.modules, "toolkit.segment", types.SimpleNamespace(
        segment_image_mask=lambda scene, config=None: types.SimpleNamespace(mask=None, source="none",
                                                                       info={})))
    common.clear_predictor_cache()
    rgb = np.full((H, W, 3), 255, np.uint8)
    r = FeaturesPlanner().plan_scene(_FakeScene(rgb), FeaturesConfig(source="model:m.onnx"))
    common.clear_predictor_cache()
    assert r.info["centroid_source"] == "abstract_shape" and r.grasps
    labeller = FeaturesPlanner().plan_scene(_FakeScene(rgb), FeaturesConfig())
    assert labeller.grasps == [] and labeller.reason  # no mask, so no labeller features either


def test_alignment_on_contacts_accepts_partial_edges_that_face_each_other():
    # a 30 px wide bar; the left side is detected only on its lower half, so the two centres are
    # offset by 25 px along the bar (centre line at ~50 degrees to the edges: fails eq. 8)
    mask = poly_mask(box_points(320, 240, 30, 120))
    feats = [edge((305, 240), (305, 300)), edge((335, 180), (335, 300))]
    centres = plan_features(mask, feats, FeaturesConfig(**AS_DETECTED))
    assert centres.extras[0]["branch"] != "parallel_edges"
    contacts = plan_features(mask, feats, FeaturesConfig(align_on="contacts", **AS_DETECTED))
    assert contacts.extras[0]["branch"] == "parallel_edges"
    np.testing.assert_allclose(contacts.extras[0]["contacts"], [[305, 270], [335, 270]], atol=1e-9)


def test_random_masks_and_features_never_crash():
    rng = np.random.default_rng(3)
    for _ in range(40):
        m = np.zeros((H, W), np.uint8)
        pts = rng.uniform([100, 100], [540, 380], size=(int(rng.integers(3, 8)), 2))
        cv2.fillPoly(m, [pts.astype(np.int32)], 1)
        feats = [OrientedBox(*rng.uniform([100, 100, 0, 0], [540, 380, 80, 10]),
                             float(rng.uniform(-3, 3)), int(rng.integers(0, 2)), 1.0,
                             str(rng.choice(["edge", "corner"]))) for _ in range(int(rng.integers(0, 9)))]
        mask = m.astype(bool) if rng.random() > 0.1 else None
        r = plan_features(mask, feats, FeaturesConfig())
        assert r.grasps or r.reason
        for e in r.extras[: len(r.grasps)]:
            assert np.all(np.isfinite(e["contacts"])) and e["branch"] in (
                "parallel_edges", "longest_edge_projection", "single_edge", "rotational_search")


def test_features_taken_from_the_mask_itself_keep_the_edge_branches():
    # the labeller's features come from the mask: a poor abstract shape says the outline has
    # few straight edges, not that detections are wrong, so it is recorded and not acted on
    pts = box_points(320, 240, 60, 40)
    far = [OrientedBox(300, 220, 8, 4, 0.0, class_name="edge"), OrientedBox(300, 260, 8, 4, 0.0, class_name="edge"),
           OrientedBox(292, 240, 4, 4, 0.0, class_name="corner")]
    r = plan_features(poly_mask(pts), far, FeaturesConfig(), features_from_mask=True)
    assert r.info["shape"]["features_representative"] is False
    assert r.extras[0]["branch"] == "parallel_edges"


# --------------------------------------------------------------------------------------------
# issue 14: contacts square to the sides; the gripper in metres at the object's distance


def test_square_to_sides_turns_an_oblique_pair_across_the_bar():
    # a bar 30 px across (y), 200 long (x); a pair 20 degrees off the bar's normal
    shape = common.mask_shape(poly_mask(box_points(320, 240, 200, 30)))
    t = math.radians(20.0)
    p0 = np.array([320.0, 240.0]) - 16.0 * np.array([math.sin(t), math.cos(t)])
    p1 = np.array([320.0, 240.0]) + 16.0 * np.array([math.sin(t), math.cos(t)])
    q0, q1, turn = common.square_to_sides(shape, p0, p1, math.radians(30.0))
    d = q1 - q0
    assert abs(turn) > math.radians(15.0)
    assert angle_diff(math.atan2(d[1], d[0]), math.pi / 2) <= math.radians(3.0)  # across the bar
    assert np.linalg.norm(d) == pytest.approx(30.0, abs=1.0)
    # a turn limit below the error: at most 9 degrees of turn, so still over 10 degrees off
    s0, s1, small = common.square_to_sides(shape, p0, p1, math.radians(9.0))
    e = s1 - s0
    assert abs(small) <= math.radians(9.0) + 1e-9
    assert angle_diff(math.atan2(e[1], e[0]), math.pi / 2) >= math.radians(10.0)
    # a square pair stays as it was
    s0, s1 = np.array([320.0, 225.0]), np.array([320.0, 255.0])
    r0, r1, none = common.square_to_sides(shape, s0, s1, math.radians(30.0))
    assert none == 0.0 and np.array_equal(r0, s0) and np.array_equal(r1, s1)


def test_a_rotational_chord_squared_onto_an_obstacle_keeps_its_found_contacts():
    from toolkit.planners.features import _chord_tests, _square

    # the bar 30 px across again and a chord 20 degrees off its normal; squared, the chord's
    # upper jaw plate (y = 220, x 310..330 with a 10 px margin and a 20 px jaw) meets the box at
    # x 326..332, y 218..222, which the oblique chord's plates (x at most 322 there) miss
    shape = common.mask_shape(poly_mask(box_points(320, 240, 200, 30)))
    t = math.radians(20.0)
    p0 = np.array([320.0, 240.0]) - 16.0 * np.array([math.sin(t), math.cos(t)])
    p1 = np.array([320.0, 240.0]) + 16.0 * np.array([math.sin(t), math.cos(t)])
    cfg = FeaturesConfig(square_rotational=True)
    box = np.array([[[326.0, 218.0], [332.0, 218.0], [332.0, 222.0], [326.0, 222.0]]])
    q0, q1 = _square(shape, (p0, p1), "rotational_search", cfg, 200.0, 20.0,
                     tests=_chord_tests(None, box, 20.0, 10.0))
    assert np.array_equal(q0, p0) and np.array_equal(q1, p1)  # kept as found
    # without the box in the way it is squared, as before
    free = _chord_tests(None, box + np.array([0.0, -30.0]), 20.0, 10.0)
    r0, r1 = _square(shape, (p0, p1), "rotational_search", cfg, 200.0, 20.0, tests=free)
    d = r1 - r0
    assert angle_diff(math.atan2(d[1], d[0]), math.pi / 2) <= math.radians(3.0)
    # a corner box the squared chord would cross (at x 318..322 on the bar's upper side, which the
    # oblique chord passes at x ~314.5) keeps it as found too
    corner = np.array([[[318.0, 224.0], [322.0, 224.0], [322.0, 227.0], [318.0, 227.0]]])
    k0, k1 = _square(shape, (p0, p1), "rotational_search", cfg, 200.0, 20.0, tests=_chord_tests(corner, None, 20.0, 10.0))
    assert np.array_equal(k0, p0) and np.array_equal(k1, p1)
    assert _chord_tests(None, None, 20.0, 10.0) == {}
    assert _chord_tests(None, None, 20.0, 10.0, np.zeros((H, W), bool)) == {}  # no appendage pixel


def test_appendage_obstacles_change_nothing_where_no_top_face_is_cut(monkeypatch):
    """A mug-like outline (a body with a handle tab) only 2 cm tall: no top face is cut, so no
    appendage is sought, and the plan is the same with the rule on or off."""
    mask = _mug()
    depth = np.where(mask, 0.9 - 0.02, 0.9)
    rgb = np.full((H, W, 3), 225, np.uint8)
    rgb[mask] = (40, 60, 160)

    class Scene(_FakeScene):
        def depth(self):
            return depth

    monkeypatch.setattr(common, "planner_object_mask", lambda scene, config=None: (mask, "fake", {}))
    on, off = (FeaturesPlanner().plan_scene(Scene(rgb), FeaturesConfig(appendage_obstacles=v)) for v in (True, False))
    assert not on.info["top_face"].get("cut") and "appendages_px" not in on.info
    assert [g.corners().tolist() for g in on.grasps] == [g.corners().tolist() for g in off.grasps]


def test_features_turns_a_pair_from_a_skewed_edge_square_to_the_bar():
    # a bar 40 px across; its lower side detected 15 degrees off (a noisy edge): the parallel
    # pair qualifies at 15 degrees, the paper's contacts close obliquely, the squared ones across
    mask = poly_mask(box_points(320, 240, 200, 40))
    t = math.radians(15.0)
    half = 40.0 * np.array([math.cos(t), math.sin(t)])
    feats = [edge((240, 220), (400, 220)), edge(np.array([320.0, 260.0]) - half, np.array([320.0, 260.0]) + half)]
    paper = plan_features(mask, feats, FeaturesConfig(square_max_deg=0.0, **AS_DETECTED))
    squared = plan_features(mask, feats, FeaturesConfig(**AS_DETECTED))
    assert paper.extras[0]["branch"] == squared.extras[0]["branch"] == "parallel_edges"
    assert angle_diff(paper.grasps[0].angle_rad, math.pi / 2) > math.radians(10.0)
    assert angle_diff(squared.grasps[0].angle_rad, math.pi / 2) <= math.radians(3.0)
    assert squared.grasps[0].width - MARGIN_PX == pytest.approx(40.0, abs=1.5)


def test_gripper_in_pixels_follows_the_object_distance():
    cfg = FeaturesConfig(focal_px=580.0)
    near = gripper_px(cfg, 580.0, 0.5)
    assert near["d_max_px"] == pytest.approx(0.10 * 580 / 0.5)
    assert near["jaw_px"] == pytest.approx(cfg.jaw_m * 580 / 0.5)
    assert near["margin_px"] == pytest.approx(cfg.margin_m * 580 / 0.5)
    assert gripper_px(FeaturesConfig(jaw_px=12.0, margin_px=3.0), 580.0, 0.5) == pytest.approx(
        {"d_max_px": 116.0, "jaw_px": 12.0, "margin_px": 3.0, "contact_max_px": 113.0})
    assert gripper_px(FeaturesConfig(margin_px=3.0, opening_fits_gripper=False), 580.0, 0.5)["contact_max_px"] == 116.0
    r = plan_features(poly_mask(box_points(320, 240, 200, 60)), polygon_features(box_points(320, 240, 200, 60)),
                      cfg, distance_m=0.5)
    assert r.info["d_max_px"] == pytest.approx(116.0) and r.grasps[0].height == pytest.approx(near["jaw_px"])
    assert r.grasps[0].width == pytest.approx(60.0 + near["margin_px"], abs=1e-6)


def test_a_grasp_opening_wider_than_the_gripper_is_not_drawn():
    # a 110 x 70 px bar at 0.5 m (d_max 116 px, margin 9.3 px) whose only edges are its ends:
    # the paper's test takes the pair 110 px apart, an opening of 119 px that the gripper
    # cannot reach; with the opening fitting the gripper the search closes across the bar
    pts = box_points(320, 240, 110, 70)
    ends = [edge(pts[0], pts[1]), edge(pts[2], pts[3])]  # the left and right ends
    mask = poly_mask(pts)
    paper = plan_features(mask, ends, FeaturesConfig(opening_fits_gripper=False, **AS_DETECTED), distance_m=0.5)
    r = plan_features(mask, ends, FeaturesConfig(**AS_DETECTED), distance_m=0.5)
    assert paper.extras[0]["branch"] == "parallel_edges" and paper.grasps[0].width > paper.info["d_max_px"]
    assert angle_diff(paper.grasps[0].angle_rad, 0.0) <= math.radians(3.0)
    assert r.info["contact_max_px"] == pytest.approx(r.info["d_max_px"] - r.info["margin_px"])
    assert all(g.width <= r.info["d_max_px"] + 1e-6 for g in r.grasps)
    assert angle_diff(r.grasps[0].angle_rad, math.pi / 2) <= math.radians(5.0) + 1e-9  # one search step
    assert r.grasps[0].width - r.info["margin_px"] == pytest.approx(70.0, abs=1.5)


def test_an_edge_pair_whose_contacts_are_out_of_reach_is_not_drawn():
    # two edges 35 degrees apart: their centres 71.6 px apart (within the 76.2 px the opening
    # allows at 0.7 m), their optimised contacts 86 px: the pair is no grasp
    a, b = np.array([300.0, 300.0]), np.array([340.0, 300.0])
    ang, cj, length = math.radians(35), np.array([350.0, 235.0]), 160.0
    u = np.array([math.cos(ang), math.sin(ang)])
    p, q = cj - u * length / 2, cj + u * length / 2
    mask, feats = poly_mask(np.array([a, b, q, p])), [edge(a, b), edge(p, q)]
    paper = plan_features(mask, feats, FeaturesConfig(square_max_deg=0.0, opening_fits_gripper=False, **AS_DETECTED))
    assert paper.extras[0]["branch"] == "parallel_edges" and paper.grasps[0].width > paper.info["d_max_px"]
    r = plan_features(mask, feats, FeaturesConfig(square_max_deg=0.0, **AS_DETECTED))
    assert "parallel_edges" not in [e["branch"] for e in r.extras] and not r.info.get("exceeds_reach")
    assert all(g.width <= r.info["d_max_px"] + 1e-6 for g in r.grasps)


def test_plan_scene_measures_d_at_the_object_top_from_the_depth():
    # an 84 px box 0.1 m high: at the table (0.7 m) the reach is 82.9 px less the 6.6 px margin,
    # at its top (0.6 m) 96.7 px less 7.7, and the parallel sides 84 px apart are graspable
    pts = box_points(320, 240, 84, 84)
    mask = poly_mask(pts)
    depth = np.where(mask, 0.60, 0.70)
    rgb = np.full((H, W, 3), 225, np.uint8)

    class Scene:
        def rgb(self):
            return rgb

        def depth(self):
            return depth

    import toolkit.planners.common as cm

    orig = cm.planner_object_mask
    cm.planner_object_mask = lambda scene, config=None: (mask, "fake", {})
    try:
        r = FeaturesPlanner().plan_scene(Scene(), FeaturesConfig(top_face=False))
        flat = FeaturesPlanner().plan_scene(Scene(), FeaturesConfig(top_face=False, distance_from_depth=False))
    finally:
        cm.planner_object_mask = orig
    assert r.info["distance_m"] == pytest.approx(0.60, abs=0.005)
    assert r.info["d_max_px"] == pytest.approx(0.10 * 580 / 0.60, rel=0.01)
    assert not r.info.get("exceeds_reach") and r.grasps[0].width - r.info["margin_px"] == pytest.approx(84, abs=2)
    assert flat.info["distance_m"] == 0.70 and flat.info["d_max_px"] == pytest.approx(0.10 * 580 / 0.70)
    assert flat.info.get("exceeds_reach")


def test_a_holed_object_is_grasped_on_one_piece_not_across_its_loop():
    # a ring (wall 12 px, outer radius 60) around a table-coloured hole: the jaws close across
    # the wall, at the middle of the piece nearest the centroid, never across the hole
    ring = np.zeros((H, W), np.uint8)
    cv2.circle(ring, (320, 240), 54, 1, 12)
    mask = ring.astype(bool)
    r = plan_features(mask, [], FeaturesConfig(**AS_DETECTED))
    g = r.grasps[0]
    assert r.info["rotational"]["holed"] and r.info["branch"] == "rotational_search"
    assert g.width - MARGIN_PX == pytest.approx(13.0, abs=2.0)  # the wall (cv2: 13 px), not the diameter
    radius = math.hypot(g.x - 320, g.y - 240)
    assert radius == pytest.approx(54.0, abs=2.0)  # on the wall's middle
    radial = math.atan2(g.y - 240, g.x - 320)
    assert angle_diff(g.angle_rad, radial) <= math.radians(10.0)  # closing across the wall
    assert not common.crosses_hole(common.mask_shape(mask), *np.array(r.extras[0]["contacts"]))
    # filled (no hole), the paper's rotational search spans the disc
    solid = plan_features(poly_mask(cv2.ellipse2Poly((320, 240), (60, 60), 0, 0, 360, 5)), [], FeaturesConfig(
        gripper_max_opening_m=0.2, **AS_DETECTED))
    assert solid.grasps[0].width - MARGIN_PX > 100.0
    assert common.crosses_hole(common.mask_shape(mask), (266, 240), (374, 240))


def _strapped_goggles(tilt_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Goggles drawn with cv2: two lenses (26 x 19 px semi-axes) 62 px apart, a bridge, and an
    8 px strap looping below them (a U: the loop makes the mask holed), turned by ``tilt_deg``
    (counter-clockwise as seen). Returns the mask and the lenses' centres ``(2, 2)``."""
    m = np.zeros((H, W), np.uint8)
    c = (320, 220)
    for sx in (-1, 1):
        cv2.ellipse(m, (c[0] + sx * 31, c[1]), (26, 19), 0, 0, 360, 1, -1)
    cv2.rectangle(m, (c[0] - 10, c[1] - 4), (c[0] + 10, c[1] + 5), 1, -1)
    cv2.ellipse(m, c, (54, 62), 0, 0, 180, 1, 8)
    rot = cv2.getRotationMatrix2D((float(c[0]), float(c[1])), tilt_deg, 1.0)
    mask = cv2.warpAffine(m, rot, (W, H), flags=cv2.INTER_NEAREST).astype(bool)
    lenses = np.array([[c[0] - 31, c[1], 1.0], [c[0] + 31, c[1], 1.0]]) @ rot.T
    return mask, lenses


def test_thick_core_drops_a_strap_and_keeps_the_body():
    m = np.zeros((H, W), np.uint8)
    cv2.circle(m, (300, 240), 30, 1, -1)
    m[236:244, 330:420] = 1  # an 8 px strap off the disc
    shape = common.mask_shape(m.astype(bool))
    assert common.thickness_px(shape) == pytest.approx(61.0, abs=2.0)  # the disc's diameter
    core = common.thick_core(shape)
    assert not core[236:244, 345:420].any() and core[240, 300]
    ys, xs = np.nonzero(core)
    assert (xs.mean() + 0.5, ys.mean() + 0.5) == pytest.approx((300.5, 240.5), abs=1.0)
    assert abs(shape.centroid[0] - 300.5) > 5.0  # the whole mask's centroid is pulled off


@pytest.mark.parametrize("tilt", [0.0, 20.0, 50.0, 70.0, 110.0])
def test_strapped_goggles_grasped_across_a_lens_through_its_own_centre(tilt):
    """Through the halves, each half's point is its thick core's centroid (the lens's centre):
    with the half's whole centroid, the strap and bridge pulled it off the lens and the shortest
    chord through it turned 5-10 degrees off the short axis."""
    mask, lenses = _strapped_goggles(tilt)
    r = plan_features(mask, detect_features("labeller", mask, None), FeaturesConfig(), focal_px=580.0,
                      distance_m=0.68)
    assert r.info["branch"] == "rotational_search" and r.info["rotational"]["through_halves"] > 0
    g = r.grasps[0]
    assert np.min(np.linalg.norm(lenses - [g.x, g.y], axis=1)) <= 4.0  # a lens's centre
    short_axis = math.radians(90.0 - tilt)  # the image's y points down: the turn is -tilt
    assert angle_diff(g.angle_rad, short_axis) <= math.radians(5.0)


def test_a_strap_is_no_edge_pair_or_projection_grasp():
    """``min_width_frac``: turned 35 degrees, the labeller's one edge lies on the strap, and its
    projection closes across the strap's 8 px; a grasp that narrow beside 38 px lenses is on a
    strap, so the branch has no pair and the rotational search grasps a lens."""
    mask, lenses = _strapped_goggles(35.0)
    feats = detect_features("labeller", mask, None)
    kw = {"focal_px": 580.0, "distance_m": 0.68}
    paper = plan_features(mask, feats, FeaturesConfig(min_width_frac=0.0), **kw)
    assert paper.info["branch"] == "longest_edge_projection" and paper.grasps[0].width - 2 * MARGIN_PX < 12.0
    r = plan_features(mask, feats, FeaturesConfig(), **kw)
    assert r.info["thin_pairs"] >= 1 and r.info["branch"] == "rotational_search"
    g = r.grasps[0]
    assert np.min(np.linalg.norm(lenses - [g.x, g.y], axis=1)) <= 4.0
    assert angle_diff(g.angle_rad, math.radians(55.0)) <= math.radians(5.0)
    # a uniformly thin object (a pen) is its own thickest part: its edge pair stays
    pen = poly_mask(box_points(320, 240, 140, 10))
    res = plan_features(pen, detect_features("labeller", pen, None), FeaturesConfig(), **kw)
    assert res.info["branch"] == "parallel_edges" and "thin_pairs" not in res.info
