"""The sbconvnet planner (SB-ConvNet post-processing) on synthetic shapes with known answers."""

from __future__ import annotations

import math
import sys
import types
from dataclasses import replace

import cv2
import numpy as np
import pytest

from toolkit.geometry import Grasp2D, angle_diff
from toolkit.planners import common, get_planner
from toolkit.planners.sbconvnet import (
    SBConvNetConfig,
    SBConvNetPlanner,
    fingertip_offset_px,
    geometric_base,
    grabcut_mask,
    hand_fingers,
    in_pixels,
    plan_sbconvnet,
    reach_px,
)

H, W = 480, 640
MARGIN_M = SBConvNetConfig().margin_m
MARGIN_PX = MARGIN_M * 580.0 / SBConvNetConfig().camera_distance_m  # Cornell's assumed camera


def rect_mask(x0, y0, x1, y1) -> np.ndarray:
    """Pixels x0..x1-1, y0..y1-1 (so the object spans [x0, x1) x [y0, y1) in coordinates)."""
    m = np.zeros((H, W), bool)
    m[y0:y1, x0:x1] = True
    return m


def disc_mask(cx, cy, r) -> np.ndarray:
    m = np.zeros((H, W), np.uint8)
    cv2.circle(m, (cx, cy), r, 1, -1)
    return m.astype(bool)


def test_eq1_fingertip_offset():
    cfg = SBConvNetConfig(k0_px=20.0, z0_m=0.60)
    assert fingertip_offset_px(cfg, 0.60) == pytest.approx(20.0)
    assert fingertip_offset_px(cfg, 1.20) == pytest.approx(19.0)


def test_zc_is_the_table_distance_less_the_object_height_not_a_range_value():
    # a 40 mm box on a table whose range values are about 1.3 m (a range from the cloud's
    # origin, not the camera distance): Z_c = 0.70 - 0.04 m
    mask = rect_mask(300, 200, 340, 260)
    yy, xx = np.mgrid[0:H, 0:W]
    depth = 1.3 + 0.0002 * (yy - 240) - np.where(mask, 0.04, 0.0)
    r = plan_sbconvnet(None, mask, Grasp2D(320, 230, 0.0, 50, 20), depth, SBConvNetConfig())
    assert r.info["camera_distance_m"] == pytest.approx(0.66, abs=0.003)
    assert common.object_distance_m(0.70, None) == pytest.approx(0.70)


def test_hand_layouts():
    pos, dirs, _ = hand_fingers("parallel", 100.0, 20.0, 0.0)
    np.testing.assert_allclose(pos, [[50, 0], [-50, 0]])
    np.testing.assert_allclose(dirs, [[-1, 0], [1, 0]], atol=1e-12)
    pos, dirs, ang = hand_fingers("three_finger", 100.0, 20.0, math.radians(90))
    np.testing.assert_allclose(pos, [[50, 0], [-50, 20], [-50, -20]])
    # at 90 degrees fingers 2 and 3 close towards each other across the axis
    np.testing.assert_allclose(dirs, [[-1, 0], [0, -1], [0, 1]], atol=1e-12)


def test_centre_is_balanced_between_the_extreme_points():
    mask = rect_mask(300, 180, 340, 300)  # 40 wide, 120 tall; x-centre 320
    base = Grasp2D(330.0, 240.0, 0.0, 50.0, 20.0, 0.9)  # off-centre along its closing axis
    r = plan_sbconvnet(None, mask, base, None, SBConvNetConfig())
    g = r.grasps[0]
    assert g.x == pytest.approx(320.0, abs=0.6) and g.y == pytest.approx(240.0, abs=0.6)
    assert angle_diff(g.angle_rad, 0.0) < 1e-9
    assert g.width == pytest.approx(40 + MARGIN_PX, abs=1.5)  # contacts on both sides + margin
    assert g.score == pytest.approx(0.9)
    c = [p for p in r.extras[0]["contacts"] if p is not None]
    assert min(p[0] for p in c) == pytest.approx(300.0, abs=1.0)
    assert max(p[0] for p in c) == pytest.approx(340.0, abs=1.0)


def test_centre_moves_away_from_a_close_edge_for_finger_room():
    mask = rect_mask(300, 180, 340, 300)
    cfg = SBConvNetConfig(finger_room_px=20.0)
    r = plan_sbconvnet(None, mask, Grasp2D(320.0, 295.0, 0.0, 50.0, 20.0), None, cfg)
    assert r.grasps[0].y == pytest.approx(280.0, abs=1.0)  # 5 px from the edge -> 20 px
    assert r.info["y_shift_px"] == pytest.approx(-15.0, abs=1.0)


def test_small_object_is_centred_between_up_and_down_points():
    mask = rect_mask(310, 230, 330, 250)  # 20 x 20, less than 2 x finger room
    r = plan_sbconvnet(None, mask, Grasp2D(322.0, 234.0, 0.0, 30.0, 20.0), None, SBConvNetConfig())
    g = r.grasps[0]
    assert (g.x, g.y) == pytest.approx((320.0, 240.0), abs=0.6)


def test_shift_is_capped_to_keep_the_network_choice():
    mask = rect_mask(300, 100, 340, 400)
    cfg = SBConvNetConfig(finger_room_px=100.0, max_shift_px=10.0)
    r = plan_sbconvnet(None, mask, Grasp2D(320.0, 390.0, 0.0, 50.0, 20.0), None, cfg)
    assert r.grasps[0].y == pytest.approx(380.0, abs=1.0)


def test_pivot_angle_follows_the_outline_normals():
    cfg = SBConvNetConfig(hand="three_finger", finger_room_px=0.0)
    base = Grasp2D(320.0, 240.0, 0.0, 60.0, 20.0)
    flat = plan_sbconvnet(None, rect_mask(290, 150, 350, 330), base, None, cfg)
    assert flat.extras[0]["pivot_deg"] == 0.0  # flat faces: normals parallel to the axis
    k = fingertip_offset_px(cfg)  # fingers 2/3 sit k px off the axis
    pivots = {}
    for r_px in (30, 60, 120):
        res = plan_sbconvnet(None, disc_mask(320, 240, r_px), base, None, cfg)
        pivots[r_px] = res.extras[0]["pivot_deg"]
        # fingertips start k px outside the disc and k px off the axis; the closing line through
        # the centre meets the outline along its normal: theta = atan(k / (r + k))
        expected = math.degrees(math.atan(k / (r_px + k)))
        assert abs(pivots[r_px] - expected) <= 10.0 + 1e-9
    assert pivots[30] > pivots[60] >= pivots[120]  # tighter curvature -> larger pivot


def test_parallel_hand_has_two_contacts_and_no_pivot():
    r = plan_sbconvnet(None, rect_mask(300, 180, 340, 300), Grasp2D(320.0, 240.0, 0.0, 50.0, 20.0),
                       None, SBConvNetConfig(hand="parallel"))
    e = r.extras[0]
    assert e["hand"] == "parallel" and e["pivot_deg"] == 0.0 and len(e["contacts"]) == 2
    assert e["initial_opening_px"] == pytest.approx(40 + 2 * fingertip_offset_px(SBConvNetConfig()),
                                                    abs=1.5)


@pytest.mark.parametrize(
    ("width", "object_m", "expected"),
    [(30, None, "lateral"), (80, 0.95, "tripod"), (80, 0.85, "power")],
)
def test_grasp_type_from_width_and_depth_height(width, object_m, expected):
    x0 = 320 - width // 2
    mask = rect_mask(x0, 200, x0 + width, 280)
    depth = None
    if object_m is not None:
        depth = np.full((H, W), 1.0, np.float32)  # table 1 m away
        depth[mask] = object_m  # object top 5 cm or 15 cm above it
    r = plan_sbconvnet(None, mask, Grasp2D(320.0, 240.0, 0.0, width + 10.0, 20.0), depth,
                       SBConvNetConfig(power_height_m=0.10))
    assert r.extras[0]["grasp_type"] == expected
    if object_m is not None:
        assert r.info["object_height_m"] == pytest.approx(1.0 - object_m, abs=1e-5)


def test_grasp_type_without_depth_uses_the_documented_extent_rule():
    base = Grasp2D(320.0, 240.0, 0.0, 90.0, 20.0)
    long = plan_sbconvnet(None, rect_mask(280, 100, 360, 380), base, None, SBConvNetConfig())
    short = plan_sbconvnet(None, rect_mask(280, 200, 360, 280), base, None, SBConvNetConfig())
    assert long.extras[0]["grasp_type"] == "power" and short.extras[0]["grasp_type"] == "tripod"
    assert long.info["grasp_type_rule"] == "extent_proxy"


def test_empty_mask_gives_a_reason():
    r = plan_sbconvnet(None, np.zeros((H, W), bool), Grasp2D(320, 240, 0, 40, 20), None, None)
    assert r.grasps == [] and r.reason


def test_geometric_base_closes_along_the_minor_axis():
    pts = cv2.boxPoints(((320, 240), (160, 40), 30.0))
    m = np.zeros((H, W), np.uint8)
    cv2.fillPoly(m, [np.round(pts).astype(np.int32)], 1)
    g = geometric_base(m.astype(bool), SBConvNetConfig())
    assert math.degrees(angle_diff(g.angle_rad, math.radians(120))) < 2.0
    assert g.width == pytest.approx(40 + MARGIN_PX, abs=3.0)


def test_grabcut_recovers_a_dark_box_on_a_light_table():
    rng = np.random.default_rng(0)
    rgb = np.clip(rng.normal(225, 6, (H, W, 3)), 0, 255).astype(np.uint8)
    truth = rect_mask(280, 200, 360, 260)
    rgb[truth] = (60, 40, 150)
    m = grabcut_mask(rgb, (250, 170, 390, 290), iters=3)
    iou = (m & truth).sum() / (m | truth).sum()
    assert iou > 0.9


class _FakeScene:
    def __init__(self, rgb, depth=None):
        self._rgb, self._depth = rgb, depth

    def rgb(self):
        return self._rgb

    def depth(self):
        return self._depth


def _scene_and_seg(monkeypatch, truth=None):
    """A dark object on a pale table (default the 40 x 120 px bar x 300-340, y 180-300), and the
    scene segmentation faked to return exactly its mask."""
    rgb = np.full((H, W, 3), 225, np.uint8)
    truth = rect_mask(300, 180, 340, 300) if truth is None else truth
    rgb[truth] = (40, 60, 160)
    seg = types.SimpleNamespace(segment_image_mask=lambda scene, config=None: types.SimpleNamespace(
        mask=truth, source="fake", info={}))
    monkeypatch.setitem(sys.modules, "toolkit.segment", seg)
    return _FakeScene(rgb), truth


@pytest.mark.parametrize("segmentation", ["grabcut", "scene"])
def test_plan_scene_geometric_source(monkeypatch, segmentation):
    scene, _ = _scene_and_seg(monkeypatch)
    r = SBConvNetPlanner().plan_scene(scene, SBConvNetConfig(segmentation=segmentation))
    g = r.grasps[0]
    assert angle_diff(g.angle_rad, 0.0) < math.radians(3)  # across the 40 px side
    assert (g.x, g.y) == pytest.approx((320.0, 240.0), abs=2.0)
    assert set(r.timing_ms) == {"segmentation", "detection", "planning"}
    assert r.extras[0]["grasp_type"] in ("lateral", "tripod", "power")


def test_plan_scene_model_source_and_detector(monkeypatch):
    scene, _ = _scene_and_seg(monkeypatch)
    from toolkit.geometry import OrientedBox

    calls = []

    class FakePredictor:
        validated_conf = 0.06  # where its validation F1 peaked: what the planner predicts with

        def predict_grasps(self, image_rgb, conf=0.25, depth=None, center_xy=None):
            calls.append(("grasps", conf))
            return [Grasp2D(326.0, 250.0, 0.05, 45.0, 20.0, 0.8), Grasp2D(320.0, 200.0, 0.0, 45.0, 20.0, 0.3)]

        def predict(self, image_rgb, conf=0.25):
            calls.append(("detector", conf))
            return [OrientedBox(320, 240, 60, 140, 0.0, 0, 0.9, "box")]

    monkeypatch.setitem(sys.modules, "toolkit.models",
                        types.SimpleNamespace(load=lambda path: FakePredictor()))
    common.clear_predictor_cache()
    cfg = SBConvNetConfig(source="model:/m/grasp.onnx", detector="detector:/m/household.onnx",
                          geometric_candidate=False)  # the paper's route: the network's rectangles by confidence
    r = SBConvNetPlanner().plan_scene(scene, cfg)
    common.clear_predictor_cache()
    assert len(r.grasps) == 2 and r.grasps[0].score == pytest.approx(0.8)
    assert r.grasps[0].x == pytest.approx(320.0, abs=1.5)  # recentred between the sides
    assert r.info["detector_box"] == pytest.approx([290, 170, 350, 310])
    assert calls == [("grasps", 0.06), ("detector", 0.06)]


def test_plan_scene_without_object_gives_a_reason(monkeypatch):
    seg = types.SimpleNamespace(segment_image_mask=lambda scene, config=None: types.SimpleNamespace(
        mask=np.zeros((H, W), bool), source="fake", info={}))
    monkeypatch.setitem(sys.modules, "toolkit.segment", seg)
    r = SBConvNetPlanner().plan_scene(_FakeScene(np.full((H, W, 3), 200, np.uint8)), None)
    assert r.grasps == [] and r.reason


def test_registry_and_config_validation():
    assert get_planner("sbconvnet") is SBConvNetPlanner
    with pytest.raises(ValueError):
        SBConvNetConfig(hand="five_finger")
    with pytest.raises(ValueError):
        SBConvNetConfig(source="labeller")


def test_line_extent_outer_vs_run_on_a_ring():
    m = np.zeros((H, W), np.uint8)
    cv2.circle(m, (320, 240), 50, 1, 10)  # ring: radii ~45..55
    shape = common.mask_shape(m.astype(bool))
    u = np.array([[1.0, 0.0]])
    outer = common.line_extents(shape, (320.5, 240.5), u)[0]
    assert outer == pytest.approx([-55.5, 55.5], abs=1.0)
    assert np.all(np.isnan(common.line_extents(shape, (320.5, 240.5), u, run=True)[0]))
    on_ring = common.line_extents(shape, (370.5, 240.5), u, run=True)[0]  # right wall
    assert on_ring[1] - on_ring[0] == pytest.approx(11.0, abs=1.5)
    snapped = common.nearest_inside(shape, (360.0, 240.5))
    assert common.inside(shape.mask, snapped[None])[0]
    assert snapped == pytest.approx([365.5, 240.5], abs=1.0)  # the inner wall at radius 45


def test_run_extent_grasps_one_wall_of_a_ring():
    m = np.zeros((H, W), np.uint8)
    cv2.circle(m, (320, 240), 50, 1, 10)
    base = Grasp2D(365.0, 240.0, 0.0, 30.0, 20.0)
    run = plan_sbconvnet(None, m.astype(bool), base, None, SBConvNetConfig(extent="run"))
    outer = plan_sbconvnet(None, m.astype(bool), base, None, SBConvNetConfig(extent="outer"))
    assert run.grasps[0].width == pytest.approx(11 + MARGIN_PX, abs=2.5)  # the wall only
    assert outer.grasps[0].width > 100  # the whole ring


@pytest.mark.parametrize(("name", "cls"), [("features", "FeaturesConfig"),
                                           ("sbconvnet", "SBConvNetConfig")])
def test_shipped_configs_match_the_defaults(name, cls):
    import importlib
    from pathlib import Path

    from toolkit.config import from_dict, load_yaml

    path = Path(__file__).resolve().parents[1] / "configs" / "plan" / f"{name}.yaml"
    config_cls = getattr(importlib.import_module(f"toolkit.planners.{name}"), cls)
    assert from_dict(config_cls, load_yaml(path)) == config_cls()


def test_random_masks_and_bases_never_crash():
    rng = np.random.default_rng(5)
    for _ in range(30):
        m = np.zeros((H, W), np.uint8)
        pts = rng.uniform([100, 100], [540, 380], size=(int(rng.integers(3, 8)), 2))
        cv2.fillPoly(m, [pts.astype(np.int32)], 1)
        base = Grasp2D(*rng.uniform([0, 0, -2, 1, 1], [640, 480, 2, 120, 40]))
        hand = str(rng.choice(["parallel", "three_finger"]))
        r = plan_sbconvnet(None, m.astype(bool), base, None, SBConvNetConfig(hand=hand))
        assert r.grasps or r.reason
        for g in r.grasps:
            assert np.isfinite([g.x, g.y, g.width]).all() and g.width > 0


# --------------------------------------------------------------------------------------------
# issue 14: local width, top faces


def brush_mask():
    """A hairbrush: a 24 px handle (x 150..330) and a 70 px oval head (x 330..420)."""
    m = np.zeros((H, W), np.uint8)
    m[228:252, 150:340] = 1
    cv2.ellipse(m, (375, 240), (45, 35), 0, 0, 360, 1, -1)
    return m.astype(bool)


def test_local_width_base_grasps_a_brush_across_its_handle():
    mask = brush_mask()
    shape = common.mask_shape(mask)
    assert shape.centroid[0] > 290  # the centroid sits near the neck: the minor axis is off the handle
    g = geometric_base(mask, SBConvNetConfig())
    assert 150 < g.x < 330 and abs(g.y - 240) < 3  # on the handle
    assert angle_diff(g.angle_rad, math.pi / 2) < math.radians(3)  # closing across it
    assert g.width == pytest.approx(24 + MARGIN_PX, abs=2.0)


def test_local_width_base_avoids_a_thin_strap_loop():
    m = np.zeros((H, W), np.uint8)
    m[215:265, 280:360] = 1  # a 80 x 50 camera body
    cv2.ellipse(m, (320, 265), (35, 60), 0, 0, 180, 1, 4)  # a 4 px strap looping below it
    g = geometric_base(m.astype(bool), SBConvNetConfig())
    assert 280 <= g.x <= 360 and 215 <= g.y <= 265  # on the body
    assert g.width == pytest.approx(50 + MARGIN_PX, abs=3.0)  # across its narrow side


def goggles_scene(noise_m: float = 0.001):
    """Goggles lying on a table: two raised lenses (60 x 44 px ellipses, 25 mm tall) joined by a
    short bridge (16 px between the lenses, 12 px wide, 17 mm tall), and a 10 px strap lying flat (3 mm) looping below them from the lenses'
    outer ends. Returns ``(lenses (H, W) bool, body (H, W) bool, mask (H, W) bool, depth m)``;
    the depth has seeded noise of ``noise_m``."""
    lenses = np.zeros((H, W), np.uint8)
    for cx in (282, 358):
        cv2.ellipse(lenses, (cx, 240), (30, 22), 0, 0, 360, 1, -1)
    body = lenses.copy()
    body[234:246, 300:341] = 1
    strap = np.zeros((H, W), np.uint8)
    cv2.ellipse(strap, (320, 240), (71, 80), 0, 0, 180, 1, 10)
    lenses, body = lenses.astype(bool), body.astype(bool)
    mask = body | strap.astype(bool)
    height = np.where(lenses, 0.025, np.where(body, 0.017, np.where(mask, 0.003, 0.0)))
    yy = np.mgrid[0:H, 0:W][0].astype(np.float64)
    depth = 0.70 + 0.0001 * (yy - 240) - height + np.random.default_rng(0).normal(0, noise_m, (H, W))
    return lenses, body, mask, depth


def test_a_flat_strap_beside_a_raised_body_leaves_the_planning_mask():
    _, body, mask, depth = goggles_scene()
    out, info = common.without_flat_parts(depth, mask)
    assert info["cut"] and info["height_m"] == pytest.approx(0.025, abs=0.003)
    assert (out & body).sum() >= 0.99 * body.sum()  # the raised body stays whole
    assert (out & ~body).sum() <= 0.1 * (mask & ~body).sum()  # the strap goes (its foot may stay)
    far = cv2.dilate(body.astype(np.uint8), np.ones((21, 21), np.uint8)) == 0
    assert not (out & far).any()
    # without depth, or with the strap's depth missing (never taken as flat), nothing is cut
    assert np.array_equal(common.without_flat_parts(None, mask)[0], mask)
    holed = np.where(mask & ~body, np.nan, depth)
    assert not common.without_flat_parts(holed, mask)[1]["cut"]


def test_low_parts_along_the_body_stay_in_the_planning_mask():
    # a tall box's side face seen in perspective falls to the table along the body's edge
    _, mask, depth = tall_box_scene()
    out, info = common.without_flat_parts(depth, mask)
    assert not info["cut"] and np.array_equal(out, mask)
    # a shoe: a raised upper on a sole whose rim, 3 mm high, shows 8 px wide all round it
    upper = disc_mask(320, 240, 40)
    sole = disc_mask(320, 240, 48)
    d = 0.7 - np.where(upper, 0.06, np.where(sole, 0.003, 0.0))
    out, info = common.without_flat_parts(d, sole)
    assert not info["cut"] and np.array_equal(out, sole)
    # a flat object (a pen lying down, 3 mm everywhere) has no raised body to keep
    pen = rect_mask(200, 236, 440, 244)
    assert not common.without_flat_parts(0.7 - np.where(pen, 0.003, 0.0), pen)[1]["cut"]


@pytest.mark.parametrize("flat_parts", [True, False])
def test_sbconvnet_grasps_goggles_across_a_lens_not_across_the_strap_loop(monkeypatch, flat_parts):
    lenses, _, mask, depth = goggles_scene()
    rgb = np.full((H, W, 3), 225, np.uint8)
    rgb[mask] = (40, 60, 160)
    monkeypatch.setattr(common, "planner_object_mask", lambda scene, config=None: (mask, "fake", {}))
    r = SBConvNetPlanner().plan_scene(_FakeScene(rgb, depth),
                                      SBConvNetConfig(segmentation="scene", flat_parts=flat_parts))
    g = r.grasps[0]
    assert r.info.get("flat_parts", {}).get("cut", False) == flat_parts
    if flat_parts:  # without the rule the base took the strap (not asserted: not the rule's answer)
        assert lenses[int(g.y), int(g.x)] and angle_diff(g.angle_rad, math.pi / 2) < math.radians(15)
        assert g.width < 44 + 30


def test_local_width_base_on_a_disc_wider_than_the_reach_falls_back_to_the_minor_axis():
    _, _, info = common.local_width_grasp(common.mask_shape(disc_mask(320, 240, 60)), 85.0, 20.0, 10.0)
    assert info["rule"] == "minor_axis"


def tall_box_scene(h_m=0.12):
    """A tall box in perspective: top face 60 x 40 px at (300..360, 200..240) and its front side
    seen below it (rows 240..290) whose height falls from the top to the table."""
    top = rect_mask(300, 200, 360, 240)
    side = rect_mask(300, 240, 360, 290)
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float64)
    table = 0.9 + 0.0001 * (yy - 240)
    height = np.where(top, h_m, 0.0) + np.where(side, h_m * (290 - yy) / 50.0, 0.0)
    return top, top | side, table - height


def test_tall_box_top_face_is_what_both_planners_grasp():
    top, mask, depth = tall_box_scene()
    face, info = common.top_face_mask(depth, mask)
    assert info["tall"] and info["height_m"] == pytest.approx(0.12, abs=0.005)
    iou = (face & top).sum() / (face | top).sum()
    assert iou > 0.85
    low_face, low_info = common.top_face_mask(depth, mask, tall_min_m=0.2)
    assert not low_info["tall"] and np.array_equal(low_face, mask)
    # both planners, through plan_scene with this depth
    rgb = np.full((H, W, 3), 225, np.uint8)
    rgb[mask] = (40, 60, 160)

    class Scene(_FakeScene):
        pass

    from toolkit.planners.features import FeaturesConfig, FeaturesPlanner

    for planner, cfg in ((SBConvNetPlanner(), SBConvNetConfig(segmentation="scene")),
                         (FeaturesPlanner(), FeaturesConfig())):
        import toolkit.planners.common as cm

        orig = cm.planner_object_mask
        cm.planner_object_mask = lambda scene, config=None: (mask, "fake", {})
        try:
            r = planner.plan_scene(Scene(rgb, depth), cfg)
        finally:
            cm.planner_object_mask = orig
        g = r.grasps[0]
        assert 200 <= g.y <= 240 and 300 <= g.x <= 360, planner  # centre on the top face
        assert r.info["top_face"]["cut"]


def open_glass_scene(h_m=0.10):
    """An open glass 0.10 m tall seen in perspective: its rim, a circle of radius 30 px at (300, 240)
    3 px wide, at the top; inside it the inner wall falls to a floor 4 mm high; beside it, on the
    side facing the camera's centre, the outer wall (rows up to 40 px right of the rim) falls from
    the top to the table."""
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float64)
    r = np.hypot(xx - 300, yy - 240)
    opening = r <= 30
    rim = opening & (r > 27)
    inner = np.where(rim, h_m, 0.004 + (h_m - 0.004) * np.clip((r - 10) / 17, 0, 1) ** 2)
    # the outer wall: the rim circle swept 40 px to the right, its height falling with the sweep
    shift = np.clip(xx - 300 - np.sqrt(np.clip(900 - (yy - 240) ** 2, 0, None)), 0, 40)
    wall = (~opening) & (np.abs(yy - 240) <= 30) & (xx > 300) & (np.hypot(xx - 300 - shift, yy - 240) <= 30) \
        & (shift < 40)
    height = np.where(opening, inner, 0.0) + np.where(wall, h_m * (1 - shift / 40), 0.0)
    return opening, opening | wall, 0.9 - height


def test_an_open_glass_top_face_is_its_rim_filled():
    # the band near the top holds the rim and the inner and outer walls' top strips; twice the
    # band reaches further down both walls, but the inner wall lies within the filled rim: the top
    # is flat (the rim), and the face is the opening a hand closes across
    opening, mask, depth = open_glass_scene()
    face, info = common.top_face_mask(depth, mask)
    assert info["tall"] and info["flat_top"] and info.get("cut")
    iou = (face & opening).sum() / (face | opening).sum()
    assert iou > 0.85
    whole, closed_info = common.top_face_mask(depth, mask, open_tops=False)  # sbconvnet's setting
    assert not closed_info["flat_top"] and np.array_equal(whole, mask)


def test_a_mugs_handle_left_out_of_its_top_face_still_blocks_the_jaws(monkeypatch):
    # an open mug (rim radius 30 px at (300, 240), 0.10 m tall) with a handle stub 12 px wide
    # at mid-height along +x; the top face cut leaves the disc, where every chord is as short, and
    # the rotational search's first line closes along x, onto the handle. The whole outline's
    # corners off the face (the handle's) block those jaws (the paper: chords avoid the corners
    # detected on a mug's handle)
    opening, mask, depth = open_glass_scene()
    mask = opening.copy()
    depth = np.where(opening, depth, 0.9)
    handle = rect_mask(329, 234, 356, 246) & ~opening
    mask |= handle
    depth = np.where(handle, 0.9 - 0.05, depth)
    rgb = np.full((H, W, 3), 225, np.uint8)
    rgb[mask] = (40, 60, 160)
    import toolkit.planners.common as cm
    from toolkit.planners.features import FeaturesConfig, FeaturesPlanner

    monkeypatch.setattr(cm, "planner_object_mask", lambda scene, config=None: (mask, "fake", {}))
    angles = {}
    # (face_obstacles, appendage_obstacles): the labeller's features off the face, the handle
    # found in the mask itself (what lies beyond the body under the face), both, neither
    for rules in ((True, True), (True, False), (False, True), (False, False)):
        cfg = FeaturesConfig(face_obstacles=rules[0], appendage_obstacles=rules[1])
        r = FeaturesPlanner().plan_scene(_FakeScene(rgb, depth), cfg)
        assert r.info["top_face"]["cut"] and r.info["branch"] == "rotational_search"
        g = r.grasps[0]
        assert math.hypot(g.x - 300, g.y - 240) < 6  # across the opening
        angles[rules] = angle_diff(g.angle_rad, 0.0)
        if rules[1]:
            assert r.info["appendages_px"] > 0.8 * handle.sum()
            if not rules[0]:
                assert r.info["rotational"]["discarded_by_appendages"] > 0
            c = np.array(r.extras[0]["contacts"])
            u = (c[1] - c[0]) / np.linalg.norm(c[1] - c[0])
            jaw, margin = r.info["jaw_px"], r.info["margin_px"]
            assert cm.jaw_plates_on_mask(c[:1], c[1:], u[None], handle, jaw, margin)[0] <= 0.1
    assert min(angles[(True, True)], angles[(True, False)]) >= math.radians(30)
    assert angles[(False, True)] >= math.radians(25)
    assert angles[(False, False)] < math.radians(10)  # without either rule: closing onto the handle
    # the bridge rule's switch (jaws_on_object_max 1: off) leaves the appendages' test on
    r = FeaturesPlanner().plan_scene(_FakeScene(rgb, depth), FeaturesConfig(
        face_obstacles=False, appendage_obstacles=True, jaws_on_object_max=1.0))
    assert r.info["rotational"]["discarded_by_appendages"] > 0


def test_a_rounded_top_is_not_cut_to_a_strip():
    # a can lying down, 70 mm across: its height rises smoothly to the ridge, no flat face
    mask = rect_mask(260, 205, 380, 275)
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float64)
    r_px, r_m = 35.0, 0.035
    x = np.clip((yy - 240.0) / r_px, -1, 1)
    height = np.where(mask, r_m + r_m * np.sqrt(1 - x * x), 0.0)
    face, info = common.top_face_mask(0.9 - height, mask)
    assert info["tall"] and not info["flat_top"] and np.array_equal(face, mask)


def test_reach_follows_the_scene_camera_at_the_object_distance(monkeypatch):
    # 0.10 m at f = 580 px: 82.9 px at the table (0.7 m), 96.7 px at the top of a 0.1 m object
    cfg = SBConvNetConfig()
    assert reach_px(cfg, 580.0) == pytest.approx(0.10 * 580 / 0.70)
    assert reach_px(cfg, 580.0, 0.60) == pytest.approx(0.10 * 580 / 0.60)
    assert reach_px(SBConvNetConfig(max_opening_px=85.0), 580.0, 0.60) == 85.0
    # a square 80 px across (90 px with the margin): beyond the reach at the table, within it
    # at its top; through plan_scene the depth gives the distance and the scene its camera
    disc = rect_mask(280, 200, 360, 280)
    assert common.local_width_grasp(common.mask_shape(disc), reach_px(cfg, 580.0), 20.0, 10.0)[2]["rule"] == "minor_axis"
    assert common.local_width_grasp(common.mask_shape(disc), reach_px(cfg, 580.0, 0.60), 20.0, 10.0)[2]["rule"] == "local_width"
    rgb = np.full((H, W, 3), 225, np.uint8)
    rgb[disc] = (40, 60, 160)
    seg = types.SimpleNamespace(segment_image_mask=lambda scene, config=None: types.SimpleNamespace(
        mask=disc, source="fake", info={}))
    monkeypatch.setitem(sys.modules, "toolkit.segment", seg)
    r = SBConvNetPlanner().plan_scene(_FakeScene(rgb, np.where(disc, 0.60, 0.70)), SBConvNetConfig(top_face=False))
    assert r.info["reach_px"] == pytest.approx(0.10 * 580 / 0.60, rel=0.01)
    wide = _FakeScene(rgb, np.where(disc, 0.60, 0.70))
    wide.camera = types.SimpleNamespace(fx=1160.0)  # twice the focal length: twice the pixels
    assert SBConvNetPlanner().plan_scene(wide, SBConvNetConfig(top_face=False)).info["reach_px"] == pytest.approx(
        0.10 * 1160 / 0.60, rel=0.01)
    assert SBConvNetPlanner().plan_scene(_FakeScene(rgb), SBConvNetConfig()).info["reach_px"] == pytest.approx(
        0.10 * 580 / 0.70)


def test_jaw_and_margin_follow_the_scene_camera_at_the_object_distance(monkeypatch):
    # 24 mm jaw and the margin at f = 580 px: 19.9 px jaw at the table, 23.2 px at the top of
    # a 0.1 m object, twice that with twice the focal length
    cfg = in_pixels(SBConvNetConfig(), 580.0, 0.60)
    assert (cfg.jaw_px, cfg.margin_px) == pytest.approx((0.024 * 580 / 0.60, MARGIN_M * 580 / 0.60))
    kept = in_pixels(SBConvNetConfig(jaw_px=20.0, margin_px=10.0), 1160.0, 0.60)
    assert (kept.jaw_px, kept.margin_px) == (20.0, 10.0)  # set in pixels: kept
    bar = rect_mask(300, 180, 340, 300)  # 40 px across: a grasp across it, 40 px + margin wide
    rgb = np.full((H, W, 3), 225, np.uint8)
    rgb[bar] = (40, 60, 160)
    seg = types.SimpleNamespace(segment_image_mask=lambda scene, config=None: types.SimpleNamespace(
        mask=bar, source="fake", info={}))
    monkeypatch.setitem(sys.modules, "toolkit.segment", seg)
    for fx in (580.0, 1160.0):
        scene = _FakeScene(rgb, np.where(bar, 0.60, 0.70))
        scene.camera = types.SimpleNamespace(fx=fx)
        r = SBConvNetPlanner().plan_scene(scene, SBConvNetConfig(top_face=False))
        g = r.grasps[0]
        assert g.height == pytest.approx(0.024 * fx / 0.60, rel=0.02)
        assert g.width == pytest.approx(40.0 + MARGIN_M * fx / 0.60, abs=2.0)
        assert r.info["jaw_px"] == pytest.approx(g.height)
    # called without a scene (a mask and a config): Cornell's assumed camera at camera_distance_m
    from toolkit.data import assumed_camera

    fx0 = assumed_camera((W, H)).fx
    r = plan_sbconvnet(None, bar, Grasp2D(320.0, 240.0, 0.0, 50.0, 20.0), None, SBConvNetConfig())
    assert r.grasps[0].height == pytest.approx(0.024 * fx0 / 0.70)



def test_a_detector_box_off_the_object_falls_back_to_the_scene_segmentation(monkeypatch):
    scene, _ = _scene_and_seg(monkeypatch)
    from toolkit.geometry import OrientedBox

    class FakePredictor:
        def predict_grasps(self, image_rgb, conf=0.25, depth=None, center_xy=None):
            return [Grasp2D(326.0, 250.0, 0.05, 45.0, 20.0, 0.8)]

        def predict(self, image_rgb, conf=0.25):  # a box on the bare table, far from the object
            return [OrientedBox(60, 60, 50, 50, 0.0, 0, 0.9, "box")]

    monkeypatch.setitem(sys.modules, "toolkit.models", types.SimpleNamespace(load=lambda path: FakePredictor()))
    common.clear_predictor_cache()
    cfg = SBConvNetConfig(source="model:/m/grasp.onnx", detector="detector:/m/household.onnx")
    r = SBConvNetPlanner().plan_scene(scene, cfg)
    common.clear_predictor_cache()
    assert r.info["grabcut_fallbacks"] == 1
    assert r.grasps and r.grasps[0].x == pytest.approx(320.0, abs=1.5)  # calibrated on the object


def _plan_with_model_bases(monkeypatch, bases, truth=None, **cfg):
    scene, truth = _scene_and_seg(monkeypatch, truth)

    class FakePredictor:
        def predict_grasps(self, image_rgb, conf=0.25, depth=None, center_xy=None):
            return list(bases)

    monkeypatch.setitem(sys.modules, "toolkit.models", types.SimpleNamespace(load=lambda path: FakePredictor()))
    common.clear_predictor_cache()
    try:
        return SBConvNetPlanner().plan_scene(scene, SBConvNetConfig(source="model:/m/grasp.onnx", **cfg)), truth
    finally:
        common.clear_predictor_cache()


def _ranked_cost(extra: dict) -> float:
    """The cost a rectangle is scored by: a model rectangle's plus the default margin."""
    margin = 0.0 if extra.get("fallback") == "geometric" else SBConvNetConfig().model_margin_rad
    return extra["alignment_cost_rad"] + margin


def test_model_rectangles_off_the_object_or_beyond_reach_hand_over_to_the_geometric_base(monkeypatch):
    from toolkit.planners.sbconvnet import alignment_score

    # the object: a 40 x 120 px bar (x 300-340, y 180-300); the hand reaches 10 cm, 83 px at 0.7 m
    off = Grasp2D(100.0, 400.0, 0.0, 45.0, 20.0, 0.9)  # on the bare table
    along = Grasp2D(320.0, 240.0, math.pi / 2, 45.0, 20.0, 0.8)  # closing along the 120 px bar
    import toolkit.planners.sbconvnet as sb

    seeds = []
    real_grabcut = sb.grabcut_mask
    monkeypatch.setattr(sb, "grabcut_mask", lambda rgb, box, *a: seeds.append(box) or real_grabcut(rgb, box, *a))
    r, _ = _plan_with_model_bases(monkeypatch, [off, along], geometric_candidate=False)
    assert r.info["model_bases"] == 2 and r.info["model_bases_rejected"] == 2
    assert len(seeds) == 1  # the rectangle off the object was dropped before its GrabCut
    assert r.info["fallback"] == "geometric" and r.extras[0]["fallback"] == "geometric"
    g = r.grasps[0]
    assert angle_diff(g.angle_rad, 0.0) < math.radians(3)  # the geometric base: across the 40 px side
    assert (g.x, g.y) == pytest.approx((320.0, 240.0), abs=2.0)
    # no model output at all: the same fallback
    none, _ = _plan_with_model_bases(monkeypatch, [], geometric_candidate=False)
    assert none.info["fallback"] == "geometric" and none.grasps[0] == g
    # a feasible rectangle is the model's own, ahead of the rejected ones
    across = Grasp2D(318.0, 260.0, 0.1, 45.0, 20.0, 0.4)
    mixed, _ = _plan_with_model_bases(monkeypatch, [off, along, across], geometric_candidate=False)
    assert len(mixed.grasps) == 1 and "fallback" not in mixed.info and "fallback" not in mixed.extras[0]
    assert mixed.grasps[0].score == pytest.approx(0.4) and mixed.info["model_bases_rejected"] == 2
    # the paper's route takes the network's rectangles as they come
    raw, _ = _plan_with_model_bases(monkeypatch, [off, along], model_check=False, geometric_candidate=False)
    assert "fallback" not in raw.info and raw.grasps[0].score == pytest.approx(0.9)
    # unchecked, the rectangles still compete with the geometric base on alignment
    ranked, _ = _plan_with_model_bases(monkeypatch, [off, along], model_check=False)
    assert [e.get("fallback") for e in ranked.extras].count("geometric") == 1 and "model_bases_rejected" not in ranked.info
    assert all(g.score == pytest.approx(alignment_score(_ranked_cost(e))) for g, e in zip(ranked.grasps, ranked.extras))
    assert sorted(e["base_score"] for e in ranked.extras if "fallback" not in e) == pytest.approx([0.8, 0.9])
    # the defaults (both rules on), every model rectangle rejected: the base alone, as the fallback
    dflt, _ = _plan_with_model_bases(monkeypatch, [off, along])
    assert len(dflt.grasps) == 1 and dflt.info["fallback"] == "geometric"
    assert replace(dflt.grasps[0], score=g.score) == g  # the same rectangle, scored by its alignment
    assert dflt.grasps[0].score == pytest.approx(alignment_score(_ranked_cost(dflt.extras[0])))
    assert dflt.info["calibration"]["extent_px"] == pytest.approx(40.0, abs=2.0)


def test_feasible_on_object_names_what_is_wrong():
    from toolkit.planners.sbconvnet import feasible_on_object, in_pixels

    mask = rect_mask(300, 180, 340, 300)
    cfg = in_pixels(SBConvNetConfig(), 580.0, 0.70)  # jaw 19.9 px, reach 82.9 px, margin 13.3 px
    ok = Grasp2D(320.0, 240.0, 0.0, 40.0 + cfg.margin_px, cfg.jaw_px, 1.0)
    assert feasible_on_object(ok, ok, mask, cfg) is None
    near = Grasp2D(340.0 + 0.5 * cfg.jaw_px, 240.0, 0.0, 40.0, 20.0, 1.0)  # just beside the bar's side
    assert feasible_on_object(near, ok, mask, cfg) is None
    far = Grasp2D(340.0 + 0.5 * cfg.jaw_px + 3.0, 240.0, 0.0, 40.0, 20.0, 1.0)
    assert feasible_on_object(far, ok, mask, cfg).startswith("off the object")
    wide = Grasp2D(320.0, 240.0, math.pi / 2, 120.0 + cfg.margin_px, cfg.jaw_px, 1.0)
    assert feasible_on_object(ok, wide, mask, cfg) == "wider than the reach (span 120 + margin 13 > 83 px)"
    # contacts within the reach whose opening, with the margin, is not: the base's own test
    tight = Grasp2D(320.0, 240.0, math.pi / 2, 75.0 + cfg.margin_px, cfg.jaw_px, 1.0)
    assert feasible_on_object(ok, tight, mask, cfg) == "wider than the reach (span 75 + margin 13 > 83 px)"
    fits = Grasp2D(320.0, 240.0, math.pi / 2, 65.0 + cfg.margin_px, cfg.jaw_px, 1.0)
    assert feasible_on_object(ok, fits, mask, cfg) is None
    assert feasible_on_object(far, ok, None, cfg) is None  # nothing segmented: not checked


def test_the_geometric_base_competes_with_model_rectangles_by_alignment_cost(monkeypatch):
    from toolkit.planners.sbconvnet import alignment_score

    # a model rectangle on the 40 x 120 px bar closing 20 degrees off its sides: the fingers meet
    # the outline obliquely, so the geometric base (square across the bar) ranks first
    skew = Grasp2D(320.0, 220.0, math.radians(20), 45.0, 20.0, 0.9)
    r, _ = _plan_with_model_bases(monkeypatch, [skew])
    assert [e.get("fallback") for e in r.extras] == ["geometric", None]
    assert r.grasps[0].score == pytest.approx(alignment_score(_ranked_cost(r.extras[0])))
    assert r.extras[0]["alignment_cost_rad"] < r.extras[1]["alignment_cost_rad"]
    assert r.extras[1]["base_score"] == pytest.approx(0.9) and r.grasps[0].score > r.grasps[1].score
    assert angle_diff(r.grasps[0].angle_rad, 0.0) < math.radians(3)
    assert "fallback" not in r.info  # a model rectangle was feasible: the base competed, it did not stand in
    # square across the bar but 20 px from its end: a pivoting finger meets the end's corner
    near_end = Grasp2D(320.0, 200.0, 0.0, 45.0, 20.0, 0.9)
    end, _ = _plan_with_model_bases(monkeypatch, [near_end])
    costs = {e.get("fallback", "model"): e["alignment_cost_rad"] for e in end.extras}
    assert costs["geometric"] < 0.05 < costs["model"] and end.extras[0]["fallback"] == "geometric"
    # square across the bar's straight part: as square as the base, and ranked with it
    square = Grasp2D(320.0, 255.0, 0.0, 45.0, 20.0, 0.9)
    both, _ = _plan_with_model_bases(monkeypatch, [square])
    costs = {e.get("fallback", "model"): e["alignment_cost_rad"] for e in both.extras}
    assert set(costs) == {"model", "geometric"} and max(costs.values()) < 0.05
    assert alignment_score(0.0) == 1.0 and alignment_score(math.pi) == pytest.approx(1 / (1 + math.pi))


def test_without_a_scene_segmentation_the_model_rectangles_keep_their_confidence_order(monkeypatch):
    scene, truth = _scene_and_seg(monkeypatch)
    monkeypatch.setitem(sys.modules, "toolkit.segment", types.SimpleNamespace(
        segment_image_mask=lambda scene, config=None: types.SimpleNamespace(mask=None, source="none", info={})))

    class FakePredictor:
        def predict_grasps(self, image_rgb, conf=0.25, depth=None, center_xy=None):
            return [Grasp2D(322.0, 230.0, 0.1, 45.0, 20.0, 0.7), Grasp2D(318.0, 260.0, 0.0, 45.0, 20.0, 0.6)]

    monkeypatch.setitem(sys.modules, "toolkit.models", types.SimpleNamespace(load=lambda path: FakePredictor()))
    common.clear_predictor_cache()
    try:
        r = SBConvNetPlanner().plan_scene(scene, SBConvNetConfig(source="model:/m/grasp.onnx"))
    finally:
        common.clear_predictor_cache()
    # nothing to check against or to plan the base on: GrabCut alone, scored by the model's
    # confidence (one seed box cuts the bar at its ends and its GrabCut comes back empty)
    assert r.grasps and {g.score for g in r.grasps} <= {0.7, 0.6} and r.info["model_bases"] == 2
    assert not any("fallback" in e or "base_score" in e for e in r.extras) and "model_bases_rejected" not in r.info
    assert r.grasps[0].x == pytest.approx(320.0, abs=2.0)  # calibrated on the GrabCut of the dark bar


def test_a_model_rectangle_squarer_than_the_base_by_less_than_the_margin_ranks_below_it(monkeypatch):
    import cv2

    # a bar tapering from 30 to 40 px over y 180-260 (within the local-width rule's parallel
    # tolerance, so the geometric base closes there, near the centroid, its fingers about 0.15 rad
    # off the tapered sides), then parallel-sided to y 300, where the model's rectangle closes
    # squarely (cost 0)
    m = np.zeros((H, W), np.uint8)
    cv2.fillPoly(m, [np.array([[305, 180], [335, 180], [340, 260], [340, 300], [300, 300], [300, 260]], np.int32)], 1)
    square = Grasp2D(320.0, 265.0, 0.0, 45.0, 20.0, 0.5)

    def top(**cfg):
        r, _ = _plan_with_model_bases(monkeypatch, [square], truth=m.astype(bool), **cfg)
        costs = {e.get("fallback", "model"): e["alignment_cost_rad"] for e in r.extras}
        return r.extras[0].get("fallback", "model"), costs

    first, costs = top(model_margin_rad=0.0)
    assert costs["model"] < 0.02 and 0.1 < costs["geometric"] < 0.3
    lead = costs["geometric"] - costs["model"]
    assert first == "model"
    assert top(model_margin_rad=0.5 * lead)[0] == "model"  # squarer by more than the margin
    assert top(model_margin_rad=1.5 * lead)[0] == "geometric"  # squarer, but by less
    assert top()[0] == "geometric"  # the default margin (1 rad)


def test_rank_by_alignment_the_base_needs_the_margin_to_lose():
    from toolkit.planners.sbconvnet import rank_by_alignment

    g = Grasp2D(100, 100, 0.0, 40, 20, score=0.9)
    base = Grasp2D(120, 100, 0.0, 40, 20, score=1.0)
    extras = [{"alignment_cost_rad": 0.3}, {"alignment_cost_rad": 0.8, "fallback": "geometric"}]

    def top(margin):
        ranked, ex = rank_by_alignment([g, base], extras, margin)
        k = max(range(2), key=lambda i: ranked[i].score)
        assert [e["base_score"] for e in ex] == [0.9, 1.0]  # the model's confidence kept
        return ex[k].get("fallback", "model")

    assert top(0.0) == "model"  # squarer by 0.5 rad
    assert top(0.4) == "model"
    assert top(0.6) == "geometric"  # the margin exceeds the model's lead
    assert top(1.0) == "geometric"
    # a tie (the model's cost plus the margin equal to the base's): equal scores, and the
    # planner's sort ranks the base first
    tied, _ = rank_by_alignment([g, base], extras, 0.5)
    assert tied[0].score == pytest.approx(tied[1].score)
    base_score = rank_by_alignment([g, base], extras, 1.0)[0][1].score
    assert base_score == pytest.approx(1.0 / 1.8)  # the base keeps its own alignment score


def test_jaw_plates_sit_half_the_margin_beyond_the_contacts():
    # contacts 40 px apart along x, margin 10 px, jaw 20 px: the plates are the segments x = 95
    # and x = 145, y 90..110 (where Grasp2D.from_contacts puts the rectangle's short sides)
    a, b, u = np.array([[100.0, 100.0]]), np.array([[140.0, 100.0]]), np.array([[1.0, 0.0]])

    def box(x0, x1, y0=95.0, y1=105.0):
        return np.array([[[x0, y0], [x1, y0], [x1, y1], [x0, y1]]])

    hit = lambda bx: bool(common.jaw_plates_hit(a, b, u, bx, 20.0, 10.0)[0])  # noqa: E731
    assert hit(box(93.0, 96.0)) and hit(box(144.0, 147.0))
    assert not hit(box(96.5, 99.0)) and not hit(box(89.0, 94.0)) and not hit(box(141.0, 144.5))
    assert not hit(box(93.0, 96.0, 111.0, 115.0))  # beyond the jaw's end
    g = Grasp2D.from_contacts(a[0], b[0], height=20.0, margin_px=10.0)
    assert g.width == pytest.approx(50.0)  # the plates are the rectangle's short sides


def _mug_in_perspective(sweep=(9.0, 5.0), handle_below=False):
    """A mug drawn in perspective: its rim a disc (radius 30 px at (300, 240)), the body under it
    the disc swept by ``sweep`` px (toward the point under the camera), a handle stub 12 px wide
    off the body along -x (``handle_below``: along +y). Returns ``(whole, face, handle)`` masks."""
    face = np.zeros((H, W), np.uint8)
    cv2.circle(face, (300, 240), 30, 1, -1)
    body = np.zeros((H, W), np.uint8)
    for t in np.linspace(0.0, 1.0, 12):
        cv2.circle(body, (int(round(300 + t * sweep[0])), int(round(240 + t * sweep[1]))), 30, 1, -1)
    handle = rect_mask(250, 236, 276, 248) & ~body.astype(bool)
    if handle_below:  # turned a quarter about the rim's centre: off the body along +y
        handle = rect_mask(294, 275, 306, 301) & ~body.astype(bool)
    return body.astype(bool) | handle, face.astype(bool), handle


def test_appendages_are_what_lies_beyond_the_body_under_the_top_face():
    whole, face, handle = _mug_in_perspective()
    app = common.appendages_mask(whole, face)
    assert (app & handle).sum() >= 0.8 * handle.sum()  # the handle
    body = whole & ~handle
    assert (app & body & ~cv2.dilate(handle.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)).sum() <= 40
    # lifted to the rim's height: swept back toward the face (here toward -x, -y) by the body's sweep
    ys, xs = np.nonzero(app)
    assert xs.min() < np.nonzero(handle)[1].min() - 4
    # a face that is the whole object (a box seen from straight above) has none, nor has a
    # body with a few pixels of ragged outline (a 5 x 6 px bump), as a review found it did
    assert not common.appendages_mask(face, face).any()
    plain, _, _ = _mug_in_perspective()
    plain &= ~handle
    bump = rect_mask(341, 237, 346, 243) & ~plain  # 30 px beyond the body (104 px swept back without the filter)
    assert bump.any() and not common.appendages_mask(plain | bump, face).any()


def test_a_base_closing_onto_a_mugs_handle_turns_square_to_it():
    whole, face, handle = _mug_in_perspective()
    shape = common.mask_shape(face)
    app = common.appendages_mask(whole, face)
    onto = Grasp2D.from_contacts((270.0, 240.0), (330.0, 240.0), height=20.0, margin_px=14.0)  # along x
    g, info = common.clear_of_appendages(shape, onto, app, 20.0, 14.0, 90.0)
    assert info["blocked"] and angle_diff(g.angle_rad, math.pi / 2) <= math.radians(10)
    assert math.hypot(g.x - 300, g.y - 240) < 3 and abs(g.width - 14.0 - 61.0) < 4
    square = Grasp2D.from_contacts((300.0, 210.0), (300.0, 270.0), height=20.0, margin_px=14.0)
    same, info = common.clear_of_appendages(shape, square, app, 20.0, 14.0, 90.0)
    assert same is square and "blocked" not in info
    # nothing beyond the body: nothing to clear
    assert common.clear_of_appendages(shape, onto, np.zeros((H, W), bool), 20.0, 14.0, 90.0)[0] is onto


@pytest.mark.parametrize("appendages", [True, False])
def test_sbconvnet_on_a_mug_closes_across_its_body_not_onto_its_handle(monkeypatch, appendages):
    # the local-width base on the round rim closes at about 85 degrees (the pixel grid picks
    # it): onto a handle below the mug
    whole, face, handle = _mug_in_perspective(handle_below=True)
    depth = np.full((H, W), 0.9)
    depth[whole] = 0.9 - 0.05  # the body's sides and the handle: below the rim
    depth[face] = 0.9 - 0.10
    rgb = np.full((H, W, 3), 225, np.uint8)
    rgb[whole] = (40, 60, 160)
    monkeypatch.setattr(common, "planner_object_mask", lambda scene, config=None: (whole, "fake", {}))
    r = SBConvNetPlanner().plan_scene(_FakeScene(rgb, depth), SBConvNetConfig(segmentation="scene",
                                                                               appendages=appendages))
    assert r.info["top_face"]["cut"]
    g = r.grasps[0]
    if appendages:
        assert r.info["appendages"]["blocked"]
        assert angle_diff(g.angle_rad, 0.0) <= math.radians(30)  # across the body
    else:
        assert "appendages" not in r.info
        assert angle_diff(g.angle_rad, math.pi / 2) <= math.radians(10)  # onto the handle


def test_a_shapes_thickness_is_its_widest_inscribed_disc_measured_once(monkeypatch):
    import cv2

    shape = common.mask_shape(rect_mask(300, 200, 340, 300), 1.0)  # a bar 40 px wide
    calls = []
    dt = cv2.distanceTransform
    monkeypatch.setattr(cv2, "distanceTransform", lambda *a, **k: calls.append(1) or dt(*a, **k))
    assert common.thickness_px(shape) == pytest.approx(40.0, abs=1.0)
    assert common.thickness_px(shape) == common.thickness_px(shape)
    common.thick_core(shape)
    assert len(calls) == 1
