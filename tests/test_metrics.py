"""The Cornell metric: boundary cases exactly at the thresholds, modes, protocols, listing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from toolkit.geometry import Grasp2D, GraspArray, rect_to_corners
from toolkit.metrics import MetricConfig, crop_origin, evaluate

GT = {"a": rect_to_corners(100, 100, 0.0, 20, 20)[None]}  # one 20x20 square, closing along +x


def score(pred: Grasp2D, **cfg):
    return evaluate({"a": [pred]}, GT, MetricConfig(**cfg)).verdicts["a"]


def test_iou_exactly_quarter_fails_and_just_above_passes():
    v = score(Grasp2D(100, 100, 0.0, 10, 10))  # contained 10x10 in 20x20: IoU = 0.25 exactly
    assert v.best_iou == pytest.approx(0.25)
    assert not v.success
    assert score(Grasp2D(100, 100, 0.0, 10.1, 10)).success


def test_angle_exactly_thirty_passes_and_beyond_fails():
    gt = {"a": rect_to_corners(100, 100, 0.0, 60, 20)[None]}
    ok = evaluate({"a": [Grasp2D(100, 100, math.radians(30), 60, 20)]}, gt).verdicts["a"]
    assert ok.angle_diff_deg == pytest.approx(30)
    assert ok.best_iou > 0.25 and ok.success
    bad = evaluate({"a": [Grasp2D(100, 100, math.radians(30.01), 60, 20)]}, gt).verdicts["a"]
    assert not bad.success and bad.best_iou == 0.0


def test_pi_ambiguity_and_angle_wrap():
    gt = {"a": rect_to_corners(100, 100, math.radians(89), 60, 20)[None]}
    assert evaluate({"a": [Grasp2D(100, 100, math.radians(-89), 60, 20)]}, gt).verdicts["a"].success
    assert evaluate({"a": [Grasp2D(100, 100, math.radians(89 + 180), 60, 20)]}, gt).verdicts["a"].success


def test_verdict_invariant_to_gt_vertex_order():
    g = Grasp2D(100, 100, 0.3, 50, 20)
    corners = rect_to_corners(105, 98, 0.25, 48, 22)
    pred = {"a": [g]}
    base = evaluate(pred, {"a": corners[None]}).verdicts["a"]
    # the same rectangle listed from p2 (half turn: first edge still along the closing direction)
    rolled = evaluate(pred, {"a": corners[[2, 3, 0, 1]][None]}).verdicts["a"]
    assert base.success == rolled.success and base.best_iou == pytest.approx(rolled.best_iou)


def test_any_ground_truth_counts_and_best_is_reported():
    gt = {"a": np.stack([rect_to_corners(300, 300, 0, 40, 20), rect_to_corners(100, 100, 0, 40, 20)])}
    v = evaluate({"a": [Grasp2D(102, 100, 0.05, 40, 20)]}, gt).verdicts["a"]
    assert v.success and v.matched_gt == 1 and v.best_iou > 0.8


def test_top1_is_highest_score_and_top_k_any():
    good = Grasp2D(100, 100, 0.0, 20, 20, score=0.2)
    bad = Grasp2D(300, 300, 0.0, 20, 20, score=0.9)
    res = evaluate({"a": [good, bad]}, GT, MetricConfig(top_k=2))
    v = res.verdicts["a"]
    assert not v.success  # the top-scored grasp is the bad one
    assert v.success_top_k
    assert res.accuracy == 0.0 and res.accuracy_top_k == 1.0
    assert res.to_json()["accuracy_top2"] == 1.0


def test_missing_predictions_fail_and_are_listed_no_gt_excluded():
    gt = {"a": GT["a"], "b": GT["a"], "c": np.zeros((0, 4, 2))}
    res = evaluate({"a": [Grasp2D(100, 100, 0, 20, 20)], "b": []}, gt)
    assert res.n_images == 2 and res.accuracy == 0.5
    assert res.missing_predictions == ["b"]
    assert res.no_ground_truth == ["c"]
    assert res.verdicts["b"].reason == "no prediction"
    j = res.to_json()
    assert j["per_image"] == {"a": True, "b": False}
    assert j["iou_mode"] == "exact" and j["n_images"] == 2


def test_raster_mode_and_exact_mode_can_differ_on_a_boundary_case():
    # 10x10 inside 20x20: exact IoU 0.25 (fails); raster: 11x11 / 21x21 = 0.274 (passes)
    pred = Grasp2D(100, 100, 0.0, 10, 10)
    assert not score(pred).success
    v = score(pred, iou_mode="raster")
    assert v.best_iou == pytest.approx(121 / 441) and v.success


def test_crop_protocol_window_and_discarding():
    cfg = MetricConfig(protocol="crop")
    vga = (640, 480)
    np.testing.assert_allclose(crop_origin(GT["a"], cfg, vga), [0, 0])  # clamped at the image corner
    gt = {"a": rect_to_corners(320, 240, 0, 40, 20)[None]}
    np.testing.assert_allclose(crop_origin(gt["a"], cfg, vga), [208, 128])
    far = Grasp2D(600, 20, 0, 40, 20, score=1.0)  # outside the window: discarded
    near = Grasp2D(320, 240, 0, 40, 20, score=0.5)
    sizes = {"a": vga}
    assert evaluate({"a": [far, near]}, gt, cfg, image_sizes_wh=sizes).verdicts["a"].success
    assert not evaluate({"a": [far, near]}, gt).verdicts["a"].success  # full image: far is top-1
    only_far = evaluate({"a": [far]}, gt, cfg, image_sizes_wh=sizes).verdicts["a"]
    assert only_far.reason == "no prediction inside the crop window"
    with pytest.raises(ValueError, match="image size"):
        evaluate({"a": [near]}, gt, cfg)  # the crop protocol never guesses the image size


def test_crop_window_is_clamped_inside_each_image_by_its_own_size():
    """A ground truth near the right edge of a 1280 x 960 image: the window's left edge is
    1280 - 224 there, but 640 - 224 had the size been assumed to be Cornell's."""
    cfg = MetricConfig(protocol="crop")
    gt = {"big": rect_to_corners(1250, 900, 0, 40, 20)[None], "vga": rect_to_corners(630, 470, 0, 40, 20)[None]}
    np.testing.assert_allclose(crop_origin(gt["big"], cfg, (1280, 960)), [1056, 736])
    np.testing.assert_allclose(crop_origin(gt["vga"], cfg, (640, 480)), [416, 256])
    # a prediction 80 px left of the truth is inside the big image's window only with its own size
    pred = {"big": [Grasp2D(1250, 900, 0, 40, 20)]}
    sizes = {"big": (1280, 960), "vga": (640, 480)}
    res = evaluate({**pred, "vga": [Grasp2D(630, 470, 0, 40, 20)]}, gt, cfg, image_sizes_wh=sizes)
    assert res.verdicts["big"].success and res.verdicts["vga"].success
    wrong = evaluate(pred, {"big": gt["big"]}, cfg, image_sizes_wh={"big": (640, 480)})
    assert not wrong.verdicts["big"].success  # with the wrong size the window misses the grasp


def test_threshold_curves_from_one_pass_equal_rescoring_at_each_threshold():
    from dataclasses import replace

    from toolkit.metrics import threshold_curves

    rng = np.random.default_rng(3)
    gt, preds = {}, {}
    for k in range(60):
        c = rng.uniform(100, 500, 2)
        gt[f"i{k}"] = rect_to_corners(c[0], c[1], rng.uniform(-1.5, 1.5), 50, 20)[None]
        preds[f"i{k}"] = [Grasp2D(c[0] + rng.normal(0, 12), c[1] + rng.normal(0, 12), rng.uniform(-1.5, 1.5),
                                  rng.uniform(30, 70), 20)]
    for mode in ("exact", "raster"):
        cfg = MetricConfig(iou_mode=mode)
        curves = threshold_curves(evaluate(preds, gt, cfg, keep_pairs=True))
        for t, acc in curves["iou"]:
            assert acc == evaluate(preds, gt, replace(cfg, iou_threshold=t)).accuracy
        for a, acc in curves["angle_deg"]:
            assert acc == evaluate(preds, gt, replace(cfg, angle_threshold_deg=a)).accuracy
    with pytest.raises(ValueError, match="keep_pairs"):
        threshold_curves(evaluate(preds, gt))


def test_one_angle_rule_for_verdicts_and_curves_at_the_boundary():
    """Exactly the threshold passes in both modes; raster compares as the reference (no slack, a
    NaN passes), exact allows 1e-9 rad for the rounding of corners."""
    from toolkit.metrics import angle_within

    at = math.pi / 6
    above = np.nextafter(at, 1.0)
    assert list(angle_within(np.array([at, above, math.nan]), 30.0, "raster")) == [True, False, True]
    assert list(angle_within(np.array([math.radians(30) + 5e-10, math.radians(30) + 2e-9, math.nan]), 30.0,
                             "exact")) == [True, False, False]


def test_accepts_grasp_array_and_thresholds_configurable():
    arr = GraspArray.from_grasps([Grasp2D(100, 100, 0.0, 10, 10)])
    assert not evaluate({"a": arr}, GT).verdicts["a"].success
    assert evaluate({"a": arr}, GT, MetricConfig(iou_threshold=0.2)).verdicts["a"].success


@pytest.mark.parametrize("kw", [{"iou_mode": "pixel"}, {"protocol": "x"}, {"top_k": 0}, {"iou_threshold": 1.5}])
def test_bad_config_rejected(kw):
    with pytest.raises(ValueError):
        MetricConfig(**kw)
