"""toolkit.models without a trained model: NMS (hand-computed cases and parity with Ultralytics'
own NMS), letterbox/unletterbox parity, output decoding, loading errors, the grasp rule hookup."""

from __future__ import annotations

import math

import numpy as np
import pytest

from toolkit.errors import UserError
from toolkit.geometry import OrientedBox
from toolkit.models import boxes_to_grasps, infer_task, load
from toolkit.models.nms import box_iou_matrix, nms, polygon_iou_matrix, probiou_matrix, suppress
from toolkit.models.onnx_predictor import decode_output, letterbox, unletterbox


def _sq(x, y=0.0, side=10.0, angle=0.0):
    return [x, y, side, side, angle]


# --------------------------------------------------------------------------------------------
# overlaps


def test_polygon_and_box_iou_hand_computed():
    # two 10x10 squares shifted by 5 px: intersection 50, union 150
    a, b = np.array([_sq(0)]), np.array([_sq(5)])
    assert polygon_iou_matrix(a, b)[0, 0] == pytest.approx(1 / 3)
    xyxy_a, xyxy_b = np.array([[-5, -5, 5, 5]]), np.array([[0, -5, 10, 5]])
    assert box_iou_matrix(xyxy_a, xyxy_b)[0, 0] == pytest.approx(1 / 3)
    # a square rotated by 90 degrees is the same square
    assert polygon_iou_matrix(a, np.array([_sq(0, angle=math.pi / 2)]))[0, 0] == pytest.approx(1.0)


def test_probiou_identity_far_and_symmetry():
    rng = np.random.default_rng(0)
    boxes = np.column_stack([rng.uniform(0, 100, (6, 2)), rng.uniform(5, 30, (6, 2)), rng.uniform(-1.5, 1.5, 6)])
    m = probiou_matrix(boxes, boxes)
    assert np.allclose(np.diag(m), 1.0, atol=1e-3)
    assert np.allclose(m, m.T, atol=1e-9)
    assert probiou_matrix(np.array([_sq(0)]), np.array([_sq(1000)]))[0, 0] < 1e-6


def test_probiou_matches_ultralytics():
    pytest.importorskip("torch")
    from toolkit.models.ultralytics_adapter import import_ultralytics

    import_ultralytics()
    import torch
    from ultralytics.utils.metrics import batch_probiou

    rng = np.random.default_rng(1)
    a = np.column_stack([rng.uniform(0, 60, (7, 2)), rng.uniform(4, 40, (7, 2)), rng.uniform(-0.7, 2.3, 7)])
    b = np.column_stack([rng.uniform(0, 60, (5, 2)), rng.uniform(4, 40, (5, 2)), rng.uniform(-0.7, 2.3, 5)])
    ref = batch_probiou(torch.tensor(a), torch.tensor(b)).numpy()
    assert np.allclose(probiou_matrix(a, b), ref, atol=1e-6)


# --------------------------------------------------------------------------------------------
# suppression rules


# A(1.0) at x=0, B(0.9) at x=6, C(0.8) at x=12 (10x10 squares): IoU(A,B) = IoU(B,C) = 40/160 = 0.25,
# IoU(A,C) = 0. With threshold 0.2 greedy NMS keeps A and C; Fast-NMS also drops C (B, though
# suppressed, still suppresses C).
CHAIN = np.array([_sq(0), _sq(6), _sq(12)])
CHAIN_SCORES = np.array([1.0, 0.9, 0.8])


@pytest.mark.parametrize("kind", ["polygon", "box"])
@pytest.mark.parametrize("method,expected", [("greedy", [0, 2]), ("fast", [0])])
def test_fast_vs_greedy_chain(kind, method, expected):
    assert suppress(CHAIN, CHAIN_SCORES, 0.2, kind, method).tolist() == expected


@pytest.mark.parametrize("threshold,expected", [(0.24, [0]), (0.25, [0, 1]), (0.3, [0, 1])])
def test_threshold_is_strict(threshold, expected):
    # IoU exactly 0.25: suppressed only when strictly above the threshold
    assert suppress(CHAIN[:2], CHAIN_SCORES[:2], threshold, "polygon", "greedy").tolist() == expected


def test_order_by_score_and_class_awareness():
    boxes = np.array([_sq(0), _sq(1)])
    scores = np.array([0.3, 0.9])
    assert suppress(boxes, scores, 0.5, "polygon").tolist() == [1]
    assert nms(boxes, scores, [0, 1], 0.5, "polygon").tolist() == [1, 0]  # different classes: both kept
    assert nms(boxes, scores, [0, 1], 0.5, "polygon", agnostic=True).tolist() == [1]
    assert nms(boxes, scores, [0, 0], 0.99, "polygon", max_det=1).tolist() == [1]
    assert nms(np.zeros((0, 5)), np.zeros(0), np.zeros(0), 0.5).tolist() == []


def _raw_obb(rng, n_anchors=400, nc=2, size=128):
    """A raw OBB head output (4 + nc + 1, anchors) with clusters of overlapping boxes."""
    centres = rng.uniform(20, size - 20, (8, 2))
    pick = rng.integers(0, 8, n_anchors)
    xy = centres[pick] + rng.normal(0, 3, (n_anchors, 2))
    wh = rng.uniform(10, 40, (n_anchors, 2))
    ang = rng.uniform(-math.pi / 4, 3 * math.pi / 4, n_anchors)
    scores = rng.uniform(0, 1, (n_anchors, nc)) ** 3  # distinct, mostly low
    return np.concatenate([xy.T, wh.T, scores.T, ang[None]], axis=0).astype(np.float32)


def test_decode_and_nms_match_ultralytics_rotated():
    torch = pytest.importorskip("torch")
    from toolkit.models.ultralytics_adapter import import_ultralytics

    import_ultralytics()
    from ultralytics.utils.nms import non_max_suppression

    rng = np.random.default_rng(2)
    for _ in range(3):
        raw = _raw_obb(rng)
        ref = non_max_suppression(torch.from_numpy(raw[None]), 0.25, 0.7, nc=2, rotated=True)[0].numpy()
        xywhr, scores, cls = decode_output(raw, 2, True, 0.25)
        keep = nms(xywhr, scores, cls, 0.7, "probiou", "fast")
        mine = np.column_stack([xywhr[keep][:, :4], scores[keep], cls[keep], xywhr[keep][:, 4]])
        assert len(mine) == len(ref) > 3
        order = np.lexsort((mine[:, 0], -mine[:, 4]))
        ref_order = np.lexsort((ref[:, 0], -ref[:, 4]))
        assert np.allclose(mine[order], ref[ref_order], atol=1e-4)


def test_decode_and_nms_match_ultralytics_detect():
    torch = pytest.importorskip("torch")
    from toolkit.models.ultralytics_adapter import import_ultralytics

    import_ultralytics()
    from ultralytics.utils.nms import non_max_suppression

    raw = _raw_obb(np.random.default_rng(3), nc=3)[:-1]  # drop the angle row: (4 + 3, anchors)
    ref = non_max_suppression(torch.from_numpy(raw[None]), 0.25, 0.7)[0].numpy()  # xyxy, conf, cls
    xywhr, scores, cls = decode_output(raw, 3, False, 0.25)
    keep = nms(xywhr, scores, cls, 0.7, "box", "greedy")
    b = xywhr[keep]
    mine = np.column_stack([b[:, 0] - b[:, 2] / 2, b[:, 1] - b[:, 3] / 2, b[:, 0] + b[:, 2] / 2,
                            b[:, 1] + b[:, 3] / 2, scores[keep], cls[keep]])
    assert len(mine) == len(ref) > 3
    assert np.allclose(np.sort(mine, axis=0), np.sort(ref, axis=0), atol=1e-3)


def test_decode_rejects_wrong_channel_count():
    with pytest.raises(ValueError, match="channels"):
        decode_output(np.zeros((7, 10)), nc=3, has_angle=True, conf=0.1)


# --------------------------------------------------------------------------------------------
# letterbox


@pytest.mark.parametrize("hw", [(480, 640), (96, 80), (50, 123)])
def test_letterbox_matches_ultralytics(hw):
    pytest.importorskip("torch")
    from toolkit.models.ultralytics_adapter import import_ultralytics

    import_ultralytics()
    import torch
    from ultralytics.data.augment import LetterBox
    from ultralytics.utils.ops import scale_boxes

    img = np.random.default_rng(4).integers(0, 255, (*hw, 3), dtype=np.uint8)
    mine, params = letterbox(img, 64)
    ref = LetterBox((64, 64), auto=False, stride=32)(image=img)
    assert np.array_equal(mine, ref)
    boxes = np.array([[30.0, 20.0, 10.0, 6.0, 0.3]])
    ref_xywh = scale_boxes((64, 64), torch.tensor(boxes[:, :4]), hw, xywh=True).numpy()
    assert np.allclose(unletterbox(boxes, params, hw, clip=False)[:, :4], ref_xywh, atol=1e-9)


def test_letterbox_hand_computed():
    # 480x640 into 64: r = 0.1, resized 64x48, 8 px grey bands above and below
    img = np.full((480, 640, 3), 255, np.uint8)
    out, (gx, gy, px, py) = letterbox(img, 64)
    assert out.shape == (64, 64, 3)
    assert (gx, gy, px, py) == (0.1, 0.1, 0, 8)
    assert np.all(out[:8] == 114) and np.all(out[56:] == 114) and np.all(out[8:56] == 255)
    # a box centred in the letterboxed input maps to the image centre, sizes scale by 10
    back = unletterbox(np.array([[32.0, 32.0, 6.0, 4.0, 0.0]]), (gx, gy, px, py), (480, 640), clip=False)
    assert np.allclose(back[0], [320.0, 240.0, 60.0, 40.0, 0.0])
    # detect boxes are clipped to the image
    clipped = unletterbox(np.array([[2.0, 32.0, 8.0, 4.0, 0.0]]), (gx, gy, px, py), (480, 640), clip=True)
    assert np.allclose(clipped[0, :4], [30.0, 240.0, 60.0, 40.0])


# --------------------------------------------------------------------------------------------
# loading, tasks and the grasp rule


def test_load_errors(tmp_path):
    with pytest.raises(UserError, match="not found"):
        load(tmp_path / "nope.pt")
    for name, data in (("garbage.pt", b"garbage\n"), ("empty.pt", b"")):  # one line naming the file
        (tmp_path / name).write_bytes(data)
        with pytest.raises(UserError, match=f"{name}: not a readable grasp-network or Ultralytics checkpoint"):
            load(tmp_path / name)
    bad = tmp_path / "model.txt"
    bad.write_text("x")
    with pytest.raises(UserError, match="not a model"):
        load(bad)
    with pytest.raises(UserError, match="model.onnx"):
        load(tmp_path)  # a folder without a bundle


def test_infer_task():
    assert infer_task("obb", ["grasp", "grasp_short"]) == "grasp"
    assert infer_task("obb", ["edge", "corner"]) == "obb"
    assert infer_task("detect", ["grasp", "grasp_short"]) == "detect"
    with pytest.raises(UserError, match="unsupported"):
        infer_task("segment", ["a"])


def test_boxes_to_grasps_uses_the_label_rule():
    long_box = OrientedBox(50, 40, 30, 10, 0.0, class_id=0, score=0.9)   # closing along the long side
    short_box = OrientedBox(50, 40, 30, 10, 0.0, class_id=1, score=0.8)  # closing along the short side
    g0, g1 = boxes_to_grasps("grasp", [long_box, short_box])
    assert (g0.width, g0.height, g0.angle_rad, g0.score) == pytest.approx((30, 10, 0.0, 0.9))
    assert (g1.width, g1.height, g1.score) == pytest.approx((10, 30, 0.8))
    assert abs(abs(g1.angle_rad) - math.pi / 2) < 1e-9
    with pytest.raises(UserError, match="grasp model"):
        boxes_to_grasps("obb", [long_box])


def test_results_to_boxes_reads_xywhr():
    pytest.importorskip("torch")
    from toolkit.models.ultralytics_adapter import import_ultralytics, results_to_boxes

    import_ultralytics()
    import torch
    from ultralytics.engine.results import Results

    obb = torch.tensor([[40.0, 30.0, 20.0, 8.0, 0.5, 0.4, 1.0], [10.0, 12.0, 6.0, 4.0, 1.2, 0.9, 0.0]])
    res = Results(np.zeros((60, 80, 3), np.uint8), path="x.png", names={0: "edge", 1: "corner"}, obb=obb)
    boxes = results_to_boxes(res, ["edge", "corner"])
    assert [b.class_name for b in boxes] == ["edge", "corner"]  # best first
    assert (boxes[0].cx, boxes[0].cy, boxes[0].w, boxes[0].h) == pytest.approx((10, 12, 6, 4))
    assert boxes[0].angle_rad == pytest.approx(1.2)
    # the corners match Ultralytics' own xyxyxyxy (as a set of points)
    ref = res.obb.xyxyxyxy.numpy()[1]
    assert np.allclose(np.sort(boxes[0].corners(), axis=0), np.sort(ref, axis=0), atol=1e-4)
