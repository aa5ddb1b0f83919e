"""Tests of the generative residual grasp network: maps, decoding, targets, windows, a tiny
training run with resume, ONNX export parity and the torch-free ONNX predictor."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from toolkit.errors import UserError
from toolkit.geometry import Grasp2D, angle_diff, rect_to_corners
from toolkit.metrics import MetricConfig, crop_origin
from toolkit.models.grasp_network import (
    GraspNetworkConfig,
    InputWindow,
    crop_window,
    export_bundle,
    full_window,
    load_bundle,
    make_targets,
    resolve_config,
    train_run,
)
from toolkit.models.grasp_network.data import build_photometric, make_sample
from toolkit.models.grasp_network.decoding import DecodeConfig, decode_maps, find_peaks
from toolkit.models.grasp_network.network import NetConfig, build_model
from toolkit.models.grasp_network.window import base_window, warp_window

REPO = Path(__file__).resolve().parents[1]


# --------------------------------------------------------------------------------------------
# model


@pytest.mark.parametrize("kind, channels", [("rgb", 3), ("depth", 1), ("rgbd", 4)])
def test_output_maps_have_the_input_size(kind, channels):
    torch = pytest.importorskip("torch")
    cfg = NetConfig(input=kind, channels=4, residual_blocks=1)
    assert cfg.in_channels == channels
    model = build_model(cfg).eval()
    with torch.no_grad():
        out = model(torch.zeros(2, channels, 32, 48))
    assert tuple(out.shape) == (2, 4, 32, 48)


def test_net_config_rejects_unknown_input():
    with pytest.raises(ValueError, match="input must be one of"):
        NetConfig(input="thermal")


# --------------------------------------------------------------------------------------------
# decoding


def _hand_made_maps(size: int, peaks, angle_rad: float, width_norm: float) -> np.ndarray:
    maps = np.zeros((4, size, size))
    for (row, col), q in peaks:
        maps[0, row, col] = q
    maps[1] = math.cos(2 * angle_rad)
    maps[2] = math.sin(2 * angle_rad)
    maps[3] = width_norm
    return maps


@pytest.mark.parametrize("angle_deg, expected_deg", [(30.0, 30.0), (-60.0, -60.0), (0.0, 0.0),
                                                     (90.0, -90.0), (-90.0, -90.0), (89.0, 89.0)])
def test_decode_hand_made_map(angle_deg, expected_deg):
    maps = _hand_made_maps(64, [((20, 30), 1.0)], math.radians(angle_deg), 0.2)
    (g,) = decode_maps(maps, DecodeConfig(width_scale_px=150.0), conf=None, top_k=5)
    # peak pixel (row 20, col 30) -> centre (30.5, 20.5); width 0.2 * 150 = 30; jaw = half of it
    assert (g.x, g.y) == (30.5, 20.5)
    assert g.angle_rad == pytest.approx(math.radians(expected_deg), abs=1e-9)
    assert g.width == pytest.approx(30.0)
    assert g.height == pytest.approx(15.0)


def test_decode_ranks_peaks_and_applies_conf():
    maps = _hand_made_maps(64, [((10, 10), 0.5), ((40, 50), 1.0), ((12, 13), 0.4), ((10, 30), 0.3)], 0.0, 0.1)
    raw = DecodeConfig(min_distance_px=5, quality_sigma_px=0.0, width_sigma_px=0.0)
    grasps = decode_maps(maps, raw, conf=None, top_k=5)
    # (12, 13) lies within 5 px of the stronger (10, 10) peak: suppressed
    assert [(g.x, g.y, g.score) for g in grasps] == [(50.5, 40.5, 1.0), (10.5, 10.5, 0.5), (30.5, 10.5, 0.3)]
    assert [(g.x, g.y) for g in decode_maps(maps, raw, conf=0.3, top_k=5)] == [(50.5, 40.5), (10.5, 10.5)]
    assert len(decode_maps(maps, raw, conf=None, top_k=1)) == 1
    smoothed = decode_maps(maps, DecodeConfig(min_distance_px=5), conf=None, top_k=5)
    assert (smoothed[0].x, smoothed[0].y) == (50.5, 40.5)
    assert smoothed[0].score > smoothed[1].score


def test_find_peaks_resolves_plateaus():
    q = np.zeros((20, 20))
    q[5:8, 5:8] = 1.0  # a flat 3x3 plateau is one peak
    peaks = find_peaks(q, min_distance_px=3, threshold=0.5, top_k=10)
    assert peaks.tolist() == [[5, 5]]
    assert find_peaks(q, 3, threshold=1.0, top_k=10).shape == (0, 2)


# --------------------------------------------------------------------------------------------
# targets


def test_targets_fill_the_central_third():
    g = Grasp2D(32.0, 32.0, 0.0, 30.0, 10.0)
    maps = make_targets(g.corners()[None], 64, 150.0)
    q = maps[0]
    # along x (closing direction) the filled part is |dx| <= 5 around the centre x = 32
    # (pixel centres 27.5 .. 36.5 -> cols 27..36), across it |dy| <= 5 (rows 27..36)
    assert q[27:37, 27:37].min() == 1.0
    assert q.sum() == 100.0
    assert q[32, 26] == 0.0 and q[32, 37] == 0.0
    assert maps[1, 32, 32] == pytest.approx(1.0) and maps[2, 32, 32] == pytest.approx(0.0)
    assert maps[3, 32, 32] == pytest.approx(30.0 / 150.0)
    assert make_targets(Grasp2D(10, 10, 0, 400, 10).corners()[None], 64, 150.0)[3].max() == 1.0


@pytest.mark.parametrize("x, y, angle_deg, w, h", [(40.3, 30.7, 23.0, 36.0, 14.0), (25.0, 37.0, -71.0, 42.0, 18.0),
                                                   (32.0, 32.0, 89.0, 30.0, 12.0)])
def test_targets_decode_back_to_the_rectangle(x, y, angle_deg, w, h):
    corners = rect_to_corners(x, y, math.radians(angle_deg), w, h)[None]
    maps = make_targets(corners, 64, 150.0)
    g = decode_maps(maps, DecodeConfig(width_scale_px=150.0), conf=None, top_k=1)[0]
    assert math.hypot(g.x - x, g.y - y) <= 2.0
    assert math.degrees(angle_diff(g.angle_rad, math.radians(angle_deg))) <= 3.0
    assert g.width == pytest.approx(w, abs=1.0)
    assert g.height == pytest.approx(w / 2, abs=0.5)


# --------------------------------------------------------------------------------------------
# windows and augmentation


def test_crop_window_matches_the_metric_crop():
    corners = rect_to_corners(600.0, 50.0, 0.3, 40.0, 20.0)[None]
    win = crop_window(corners.reshape(-1, 2).mean(axis=0), (480, 640), 224, 224)
    origin = crop_origin(corners, MetricConfig(protocol="crop"), (640, 480))
    assert origin.tolist() == [416.0, 0.0]  # clamped: 640 - 224, and 0
    np.testing.assert_allclose(win.to_input(origin), [0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(win.to_original([224.0, 224.0]), origin + 224.0, atol=1e-9)


def test_warp_follows_the_window_map():
    img = np.zeros((480, 640), dtype=np.uint8)
    img[200, 100] = 255  # pixel centre (100.5, 200.5)
    for win in (InputWindow(120.0, 210.0, 1.0, 96),
                InputWindow(120.0, 210.0, 1.0, 96, rotation_rad=math.pi / 2, flip_x=True, shift_x=4.0)):
        warped, inside = warp_window(img, win, nearest=True)
        col, row = np.floor(win.to_input([100.5, 200.5])).astype(int)
        assert warped[row, col] == 255 and warped.sum() == 255
        assert inside.all()
    lb = full_window((480, 640), 64)
    np.testing.assert_allclose(lb.to_input([[0, 0], [640, 480]]), [[0, 8], [64, 56]])
    _, inside = warp_window(img, lb)
    assert not inside[0].any() and inside[32].all()


def test_augmented_targets_stay_on_the_object():
    """The same affine map moves the image and the rectangles: the warped object mask covers
    the warped rectangle's target pixels."""
    import cv2

    from toolkit.models.grasp_network import SceneData

    rect = Grasp2D(330.0, 250.0, math.radians(20), 60.0, 30.0)
    mask = np.zeros((480, 640, 3), dtype=np.uint8)
    cv2.fillPoly(mask, [np.round(rect.corners() - 0.5).astype(np.int32)], (255, 255, 255))
    scene = SceneData("pcd0100", mask, None, rect.corners()[None])
    cfg = resolve_config({"input": "rgb", "imgsz": 96, "crop_size": 192,
                          "augment": {"degrees": 180, "scale": 0.3, "translate": 0.1, "fliplr": 0.5}})
    for seed in range(4):
        x, y = make_sample(scene, cfg, np.random.default_rng(seed))
        target = y[0] > 0
        assert target.sum() > 20
        bright = x[0] > x[0].mean()
        assert bright[target].mean() > 0.95
    x0, _ = make_sample(scene, cfg, None)
    x1, _ = make_sample(scene, cfg, None)
    np.testing.assert_array_equal(x0, x1)  # no randomness without an rng (validation)


def test_photometric_transforms_from_config():
    comp = build_photometric([{"name": "RandomBrightnessContrast", "p": 1.0}])
    assert comp is not None and build_photometric([]) is None
    with pytest.raises(UserError, match="unknown transform"):
        build_photometric([{"name": "NoSuchTransform"}])


def test_config_rejects_unknown_keys_and_task():
    with pytest.raises(UserError, match="unknown key"):
        resolve_config({"epochz": 3})
    with pytest.raises(UserError, match="task must be"):
        resolve_config({"task": "obb"})
    assert isinstance(resolve_config({}), GraspNetworkConfig)


def test_base_window_defaults_to_the_image_centre():
    win = base_window("crop", (480, 640), 224, 112)
    np.testing.assert_allclose(win.to_input([320.0, 240.0]), [56.0, 56.0])


# --------------------------------------------------------------------------------------------
# a tiny Cornell-layout set and a training run


def _write_tiny_cornell(root: Path, n: int = 8, seed: int = 0) -> Path:
    """``n`` scenes in ``root/01``: a coloured box on a grey table, depth 0.7 m table / 0.65 m
    box, two positive rectangles closing across the box's short side."""
    import cv2
    import tifffile

    rng = np.random.default_rng(seed)
    folder = root / "01"
    folder.mkdir(parents=True)
    for i in range(n):
        image_id = f"pcd{100 + i:04d}"
        cx, cy = rng.uniform(260, 380), rng.uniform(190, 290)
        a = rng.uniform(-math.pi / 2, math.pi / 2)
        long_px, short_px = rng.uniform(70, 110), rng.uniform(25, 40)
        rgb = np.full((480, 640, 3), 150, np.uint8) + rng.integers(0, 10, (480, 640, 3), dtype=np.uint8)
        body = Grasp2D(cx, cy, a, long_px, short_px).corners()
        cv2.fillPoly(rgb, [np.round(body - 0.5).astype(np.int32)], (200, 40, 40))
        depth = np.full((480, 640), 0.70, np.float32)
        mask = np.zeros((480, 640), np.uint8)
        cv2.fillPoly(mask, [np.round(body - 0.5).astype(np.int32)], 1)
        depth[mask > 0] = 0.65
        cv2.imwrite(str(folder / f"{image_id}r.png"), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        tifffile.imwrite(folder / f"{image_id}d.tiff", depth)
        lines = []
        for t in (-0.2, 0.2):  # closing across the long axis, at two places along it
            gx, gy = cx + t * long_px * math.cos(a), cy + t * long_px * math.sin(a)
            g = Grasp2D(gx, gy, a + math.pi / 2, short_px + 20, 20.0)
            lines += [f"{px:.2f} {py:.2f}" for px, py in g.corners()]
        (folder / f"{image_id}cpos.txt").write_text("\r\n".join(lines) + "\r\n")
    return root


TINY = {"task": "grasp-network", "input": "rgbd", "protocol": "crop", "imgsz": 32, "crop_size": 224,
        "channels": 4, "residual_blocks": 1, "epochs": 1, "batch": 4, "seed": 3, "folds": 4,
        "device": "cpu", "augment": {"albumentations": [{"name": "RandomBrightnessContrast", "p": 0.5}]}}


@pytest.fixture(scope="module")
def tiny_root(tmp_path_factory) -> Path:
    return _write_tiny_cornell(tmp_path_factory.mktemp("gn") / "cornell")


@pytest.fixture(scope="module")
def tiny_run(tiny_root, tmp_path_factory) -> Path:
    pytest.importorskip("torch")
    run = tmp_path_factory.mktemp("gn_run") / "run"
    train_run(dict(TINY, data=str(tiny_root)), run)
    return run


def test_training_run_folder(tiny_run, tiny_root):
    import yaml

    for name in ("weights/best.pt", "weights/last.pt", "config.yaml", "metrics.json", "results.png"):
        assert (tiny_run / name).is_file(), name
    saved = yaml.safe_load((tiny_run / "config.yaml").read_text())
    assert saved["task"] == "grasp-network" and saved["data"] == str(tiny_root) and saved["imgsz"] == 32
    assert resolve_config(saved).augment.albumentations[0]["name"] == "RandomBrightnessContrast"
    m = json.loads((tiny_run / "metrics.json").read_text())
    assert m["status"] == "done" and m["protocol"] == "crop" and m["best_epoch"] == 1
    assert [r["epoch"] for r in m["epochs"]] == [1]
    assert 0.0 <= m["epochs"][0]["val_accuracy"] <= 1.0 and m["epochs"][0]["train_loss"] > 0
    sp = m["split"]
    assert sp["kind"] == "image" and sp["n_train"] + sp["n_val"] + sp["n_test"] == 8 and sp["n_val"] >= 1
    assert m["test"]["n_images"] == sp["n_test"] and "raster" in m["test"]["by_iou_mode"]


def test_resume_continues_and_matches_a_straight_run(tiny_run, tiny_root, tmp_path):
    import shutil

    resumed = tmp_path / "resumed"
    shutil.copytree(tiny_run, resumed)
    train_run(dict(TINY, data=str(tiny_root), epochs=2), resumed, resume=True)
    m = json.loads((resumed / "metrics.json").read_text())
    assert [r["epoch"] for r in m["epochs"]] == [1, 2]
    first = json.loads((tiny_run / "metrics.json").read_text())["epochs"][0]
    assert m["epochs"][0] == first
    straight = tmp_path / "straight"
    train_run(dict(TINY, data=str(tiny_root), epochs=2), straight)
    s = json.loads((straight / "metrics.json").read_text())
    assert s["epochs"][1]["train_loss"] == pytest.approx(m["epochs"][1]["train_loss"], rel=1e-5)
    with pytest.raises(UserError, match="nothing to resume"):
        train_run(dict(TINY, data=str(tiny_root)), tmp_path / "empty", resume=True)


def test_init_from_another_run_is_checked_loaded_and_recorded(tiny_run, tiny_root, tmp_path):
    import hashlib

    import torch
    import yaml

    best = tiny_run / "weights" / "best.pt"
    run = tmp_path / "ft"
    # lr0 = 0: the fine-tuned parameters must be exactly the donor's (proves they were loaded)
    train_run(dict(TINY, data=str(tiny_root), init=str(tiny_run), lr0=0.0, seed=7), run)
    saved = yaml.safe_load((run / "config.yaml").read_text())
    assert saved["init"] == str(best.resolve())
    assert saved["init_sha256"] == hashlib.sha256(best.read_bytes()).hexdigest()
    donor = torch.load(best, weights_only=True)["model_state"]
    got = torch.load(run / "weights" / "best.pt", weights_only=True)
    assert got["init_sha256"] == saved["init_sha256"]
    learned = [k for k in donor if not k.endswith(("running_mean", "running_var", "num_batches_tracked"))]
    assert learned and all(torch.equal(donor[k], got["model_state"][k]) for k in learned)  # BN statistics move
    pytest.importorskip("onnxruntime")
    meta = json.loads((export_bundle(run) / "model.json").read_text())
    assert meta["init"] == {"weights": str(best.resolve()), "sha256": saved["init_sha256"]}
    with pytest.raises(UserError, match="channels 4 .init. vs 8"):
        train_run(dict(TINY, data=str(tiny_root), init=str(best), channels=8), tmp_path / "other")
    with pytest.raises(UserError, match="not a training run folder"):
        train_run(dict(TINY, data=str(tiny_root), init=str(tmp_path)), tmp_path / "none")
    with pytest.raises(UserError, match="not both"):
        train_run(dict(TINY, data=str(tiny_root), init=str(best), model=str(best)), tmp_path / "both")


def test_training_needs_data_and_a_validation_part(tiny_root, tmp_path):
    with pytest.raises(UserError, match="'data'"):
        train_run(dict(TINY), tmp_path / "r")
    with pytest.raises(UserError, match="does not exist"):
        train_run(dict(TINY, data=str(tmp_path / "missing")), tmp_path / "r")


# --------------------------------------------------------------------------------------------
# export and predictors


@pytest.fixture(scope="module")
def bundle(tiny_run) -> Path:
    pytest.importorskip("onnxruntime")
    return export_bundle(tiny_run)


def _scene_arrays(root: Path, image_id: str = "pcd0100"):
    from toolkit.cornell import CornellDataset

    scene = CornellDataset(root).scene(image_id)
    return scene.rgb(), scene.depth_or_derived(), scene.positive_corners()


def test_onnx_parity_with_pytorch(bundle, tiny_run, tiny_root):
    meta = json.loads((bundle / "model.json").read_text())
    assert meta["task"] == "grasp-network" and meta["output_layout"]["channels"] == ["quality", "cos2t", "sin2t", "width"]
    assert meta["channels"] == ["depth", "r", "g", "b"] and "half" in meta["jaw_size_rule"]
    assert meta["train_config"]["imgsz"] == 32 and meta["toolkit_version"]
    onnx_p = load_bundle(bundle)
    torch_p = load_bundle(tiny_run / "weights" / "best.pt")
    assert onnx_p.task == torch_p.task == "grasp" and onnx_p.names == ["grasp"]
    rgb, depth, corners = _scene_arrays(tiny_root)
    center = corners.reshape(-1, 2).mean(axis=0)
    m_onnx, win = onnx_p.predict_maps(rgb, depth, center)
    m_torch, _ = torch_p.predict_maps(rgb, depth, center)
    assert m_onnx.shape == (4, 32, 32)
    np.testing.assert_allclose(m_onnx, m_torch, atol=1e-4)
    g_onnx = onnx_p.predict_grasps(rgb, depth, conf=None, top_k=3, center_xy=center)
    g_torch = torch_p.predict_grasps(rgb, depth, conf=None, top_k=3, center_xy=center)
    assert g_onnx and (g_onnx[0].x, g_onnx[0].y) == pytest.approx((g_torch[0].x, g_torch[0].y), abs=1e-6)
    assert g_onnx[0].angle_rad == pytest.approx(g_torch[0].angle_rad, abs=1e-3)
    # grasps come back in original pixels, inside the crop window (scale 224 / 32 = 7)
    x0, y0 = win.to_original([0.0, 0.0])
    assert all(x0 <= g.x <= x0 + 224 and y0 <= g.y <= y0 + 224 for g in g_onnx)
    with pytest.raises(UserError, match="needs a depth image"):
        onnx_p.predict_grasps(rgb, None)


def test_onnx_predictor_runs_without_torch(bundle, tiny_root):
    code = f"""
import sys, json
sys.modules['torch'] = None
import numpy as np
from toolkit.cornell import CornellDataset
from toolkit.models.grasp_network import load_bundle
p = load_bundle({str(bundle)!r})
s = CornellDataset({str(tiny_root)!r}).scene('pcd0101')
gs = p.predict_grasps(s.rgb(), s.depth_or_derived(), conf=None, top_k=2)
print(json.dumps({{'task': p.task, 'n': min(len(gs), 1), 'torch': sys.modules['torch'] is None}}))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=60)
    assert out.returncode == 0, out.stderr[-2000:]
    assert json.loads(out.stdout.strip().splitlines()[-1]) == {"task": "grasp", "n": 1, "torch": True}


def test_load_bundle_errors(tmp_path):
    with pytest.raises(UserError, match="not found"):
        load_bundle(tmp_path / "nope")
    (tmp_path / "b").mkdir()
    with pytest.raises(UserError, match="model.json"):
        load_bundle(tmp_path / "b")
    (tmp_path / "b" / "model.json").write_text(json.dumps({"task": "obb"}))
    with pytest.raises(UserError, match="not a grasp-network bundle"):
        load_bundle(tmp_path / "b")


# --------------------------------------------------------------------------------------------
# the whole window -> maps -> decoding -> original pixels -> metric chain, with perfect maps


class _OracleMaps:
    """A predictor whose 'network' returns the training targets of the scene it is shown, so
    every loss of accuracy comes from windows, decoding and mapping back."""

    def __new__(cls, cfg, scenes):
        from toolkit.models.grasp_network.bundle import (
            _bundle_preprocessing,
            _GraspNetPredictorBase,
        )

        class Oracle(_GraspNetPredictorBase):
            def predict_maps(self, image_rgb, depth=None, center_xy=None):
                (corners,) = [s.corners for s in scenes if s.rgb is image_rgb]
                win = self.window(image_rgb.shape[:2], center_xy)
                return make_targets(win.to_input(corners), self.imgsz, self.decode.width_scale_px), win

        return Oracle(_bundle_preprocessing(cfg))


@pytest.mark.parametrize("protocol, imgsz", [("crop", 160), ("full", 320)])
def test_perfect_maps_score_full_accuracy(protocol, imgsz, tiny_root):
    from toolkit.models.grasp_network import evaluate_predictor, load_scenes

    scenes, skipped = load_scenes(tiny_root, [f"pcd{100 + i:04d}" for i in range(8)], "rgb")
    assert len(scenes) == 8 and not skipped
    cfg = resolve_config({"protocol": protocol, "imgsz": imgsz, "input": "rgb"})
    result, preds = evaluate_predictor(_OracleMaps(cfg, scenes), scenes)
    assert result.config.protocol == protocol
    assert result.accuracy == 1.0, {k: v.reason for k, v in result.verdicts.items() if not v.success}


@pytest.mark.parametrize("protocol, imgsz", [("crop", 160), ("full", 320)])
def test_perfect_maps_on_the_real_cornell_sample(protocol, imgsz, cornell_sample):
    """Measured ceiling of the decoding chain on 30 real scenes: 30/30 in both protocols."""
    from toolkit.cornell import CornellDataset
    from toolkit.models.grasp_network import evaluate_predictor, load_scenes

    ds = CornellDataset(cornell_sample)
    scenes, _ = load_scenes(ds, ds.ids, "rgb")
    cfg = resolve_config({"protocol": protocol, "imgsz": imgsz, "input": "rgb"})
    result, _ = evaluate_predictor(_OracleMaps(cfg, scenes), scenes)
    assert result.n_images == 30 and result.accuracy >= 29 / 30


def test_stop_rules():
    from toolkit.models.grasp_network.training import _stop_reason

    hist = [{"epoch": e, "time_s": 100.0} for e in (1, 2, 3)]
    best = {"epoch": 1}
    assert _stop_reason(resolve_config({}), hist, best) is None
    assert "time" in _stop_reason(resolve_config({"time": 300 / 3600}), hist, best)
    assert _stop_reason(resolve_config({"time": 301 / 3600}), hist, best) is None
    assert "patience" in _stop_reason(resolve_config({"patience": 2}), hist, best)
    assert _stop_reason(resolve_config({"patience": 3}), hist, best) is None


def test_bundle_and_checkpoint_sniffing(bundle, tiny_run, tmp_path):
    from toolkit.models.grasp_network import is_grasp_network_bundle, is_grasp_network_checkpoint

    assert is_grasp_network_bundle(bundle) and is_grasp_network_bundle(bundle / "model.onnx")
    assert is_grasp_network_checkpoint(tiny_run / "weights" / "last.pt")
    (tmp_path / "x.pt").write_bytes(b"not a checkpoint")
    assert not is_grasp_network_checkpoint(tmp_path / "x.pt")
    assert not is_grasp_network_bundle(tmp_path)


def test_peaks_stay_inside_the_mask():
    maps = _hand_made_maps(32, [((2, 5), 1.0), ((20, 20), 0.5)], 0.0, 0.1)
    mask = np.ones((32, 32), bool)
    mask[:8] = False  # e.g. letterbox padding rows
    grasps = decode_maps(maps, DecodeConfig(), conf=None, top_k=5, mask=mask)
    assert [(g.x, g.y) for g in grasps] == [(20.5, 20.5)]
    flat = np.zeros((4, 32, 32))
    (g,) = decode_maps(flat, DecodeConfig(), conf=None, top_k=5, mask=mask)  # constant map: first allowed pixel
    assert (g.x, g.y) == (0.5, 8.5)
    assert decode_maps(flat, DecodeConfig(), conf=0.0, top_k=5) == []


# --------------------------------------------------------------------------------------------
# the CLI and planner wiring: train -> export -> toolkit.models.load -> sbconvnet model source


def test_cli_train_export_load_and_sbconvnet_source(tiny_root, tmp_path, capsys):
    import yaml

    from toolkit.cli import main
    from toolkit.cornell import CornellDataset
    from toolkit.models import load
    from toolkit.planners.run import plan_scenes, planner_config

    cfg = tmp_path / "gn.yaml"
    cfg.write_text(yaml.safe_dump(dict(TINY, data=str(tiny_root), project=str(tmp_path / "training"), name="gn")))
    assert main(["train", str(cfg)]) == 0
    assert "Cornell accuracy (val" in capsys.readouterr().out
    run = tmp_path / "training" / "gn"
    assert (run / "weights" / "best.pt").is_file()
    assert main(["export", str(run)]) == 0
    bundle = run / "export"
    predictor = load(bundle)
    assert predictor.task == "grasp" and predictor.input_kind == "rgbd"
    assert load(run / "weights" / "best.pt").task == "grasp"
    scene = CornellDataset(tiny_root).scene("pcd0100")
    assert len(predictor.predict_grasps(scene.rgb(), depth=scene.depth(), conf=None)) > 0
    config = planner_config("sbconvnet", values={"source": f"model:{bundle / 'model.onnx'}", "conf": 0.0})
    results = plan_scenes("sbconvnet", tiny_root, ["pcd0100", "pcd0101"], config, progress=False)
    for r in results.values():  # the model gave base rectangles (a 1-epoch model may miss the object,
        # after which GrabCut seeded from its rectangle can come back empty: a reason, not a crash)
        assert r.reason is None or ("error" not in r.reason.lower() and "no base grasp" not in r.reason), r.reason
        assert r.timing_ms.get("detection", 0) > 0


def test_trained_run_folder_serves_the_grconvnet_planner(tiny_run, tiny_root):
    from toolkit.cornell import CornellDataset
    from toolkit.models import load
    from toolkit.planners import common
    from toolkit.planners.grconvnet import GRConvNetConfig, GRConvNetPlanner

    assert type(load(tiny_run)).__name__ == "TorchGraspNetPredictor"  # a run folder is a model
    common.clear_predictor_cache()
    ds = CornellDataset(tiny_root)
    scene = ds.scene(ds.ids[0])
    for protocol, n_windows in (("crop", None), ("full", 9)):
        r = GRConvNetPlanner().plan_scene(scene, GRConvNetConfig(source=f"model:{tiny_run}", protocol=protocol))
        assert r.info["protocol"] == protocol and r.info["decoding"] == "toolkit"
        if n_windows:
            assert len(r.info["tiles"]) == n_windows  # 480x640 by 224 px windows: 3 x 3
        assert all(0 <= g.x <= 640 and 0 <= g.y <= 480 for g in r.grasps)
    common.clear_predictor_cache()
