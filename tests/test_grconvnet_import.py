"""The published GR-ConvNet through the toolkit: restricted import, the grconvnet3 layers, the
reference preprocessing and decoding, the grconvnet planner (crop and full), the ONNX bundle and
the reference's per-scene verdicts on the real sample."""

from __future__ import annotations

import json
import math
import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from toolkit.errors import InputFileError
from toolkit.models.grasp_network.decoding import (
    REFERENCE_DECODE,
    decode_reference,
    reference_peaks,
    reference_smooth,
)

REPO = Path(__file__).resolve().parents[1]
WEIGHTS = "weights/grconvnet3-cornell-rgbd-ch16"
NPZ_IDS = ("pcd0100", "pcd0111", "pcd0123")


def cli(*args, cwd=None):
    env = dict(os.environ, PYTHONPATH=str(REPO))
    return subprocess.run([sys.executable, "-m", "toolkit", *map(str, args)], capture_output=True, text=True,
                          env=env, cwd=cwd, timeout=900)


@pytest.fixture(scope="module")
def weights_dir(shared_data):
    d = shared_data / WEIGHTS
    if not (d / "epoch_30_iou_0.97").is_file():
        pytest.skip(f"GR-ConvNet checkpoints not found in {d}")
    return d


@pytest.fixture(scope="module")
def reference(weights_dir):
    return np.load(weights_dir / "reference_outputs.npz"), json.loads(
        (weights_dir / "reference_verdicts_sample.json").read_text())


@pytest.fixture(scope="module")
def run30(weights_dir, tmp_path_factory):
    pytest.importorskip("torch")
    from toolkit.models.grasp_network.importer import import_grconvnet

    out = tmp_path_factory.mktemp("gr") / "grconvnet-epoch30"
    import_grconvnet(weights_dir / "epoch_30_iou_0.97", out)
    return out


@pytest.fixture(scope="module")
def predictor30(run30):
    import torch

    torch.set_num_threads(1)
    from toolkit.models import load

    return load(run30)


# --------------------------------------------------------------------------------------------
# import


def test_import_writes_a_run_with_provenance(run30, weights_dir):
    meta = json.loads((run30 / "model.json").read_text())
    assert meta["task"] == "grasp-network" and meta["kind"] == "imported"
    src = meta["source"]
    assert src["sha256"] == "ea6a5d2acc274a2ffe4feba0a03ac6401edd7eb6209c41cdd95826aef1b38c93"
    assert src["published"] and src["n_tensors"] == 115 and src["n_parameters"] == 479_156
    assert meta["licence"].startswith("BSD-3-Clause") and (run30 / "LICENSE").is_file()
    assert meta["training"]["train_width_scale_px"] == 112 and meta["training"]["epoch"] == 30
    assert meta["decode"]["width_scale_px"] == 150 and meta["decode"]["profile"] == "reference"
    assert meta["preprocess"] == "reference" and (run30 / "weights" / "best.pt").is_file()


def test_imported_maps_equal_the_reference_outputs(predictor30, reference):
    npz, _ = reference
    for image_id in NPZ_IDS:
        raw = predictor30._run(npz[f"{image_id}_input"][None])[0]
        assert raw.shape == (4, 224, 224)
        assert np.abs(raw - npz[f"{image_id}_raw"]).max() <= 1e-4


def test_loader_builds_the_reference_inputs_from_scene_files(predictor30, reference, cornell_sample):
    from toolkit.models.grasp_network import load_scenes
    from toolkit.models.grasp_network.window import gt_center

    npz, verdicts = reference
    scenes, skipped = load_scenes(cornell_sample, [f"pcd0{i}" for i in range(100, 130)], "rgbd")
    assert not skipped and len(scenes) == 30
    for s in scenes:
        win = predictor30.window(s.hw, gt_center(s.corners))
        top_left = (win.center_y - 112, win.center_x - 112)
        assert top_left == (verdicts[s.image_id]["crop_top"], verdicts[s.image_id]["crop_left"]), s.image_id
        if s.image_id in NPZ_IDS:
            assert tuple(npz[f"{s.image_id}_crop_top_left"]) == top_left
            x = predictor30.prepare(s.rgb, s.depth, win)
            assert np.abs(x - npz[f"{s.image_id}_input"]).max() <= 1e-5


def test_reference_decoding_gives_the_reference_grasps(reference):
    npz, verdicts = reference
    for image_id in NPZ_IDS:
        (g,) = decode_reference(npz[f"{image_id}_raw"], REFERENCE_DECODE, top_k=1)
        ref = verdicts[image_id]["grasp"]
        assert (g.y, g.x) == (ref["row"], ref["col"])  # peak index, no half-pixel shift
        assert g.angle_rad == pytest.approx(-ref["angle"], abs=1e-6)  # (row, col) convention
        assert g.width == pytest.approx(ref["length"], rel=1e-6)
        assert g.height == pytest.approx(ref["width"], rel=1e-6)  # jaw = half the length


def _write_legacy(path: Path, payload, keys=()) -> None:
    from toolkit.models.grasp_network.legacy import LEGACY_MAGIC, LEGACY_PROTOCOL

    with open(path, "wb") as f:
        for obj in (LEGACY_MAGIC, LEGACY_PROTOCOL, {"protocol_version": 1001, "little_endian": True}):
            pickle.dump(obj, f, protocol=2)
        pickle.dump(payload, f, protocol=2)
        pickle.dump(list(keys), f, protocol=2)


class _Evil:
    def __init__(self, sentinel):
        self.sentinel = sentinel

    def __reduce__(self):
        return (os.system, (f"touch {self.sentinel}",))


def test_a_pickle_that_runs_code_is_refused(tmp_path):
    sentinel = tmp_path / "pwned"
    bad = tmp_path / "evil_ckpt"
    _write_legacy(bad, _Evil(sentinel))
    r = cli("import", "grconvnet", bad, "--out", tmp_path / "run")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "refused global" in r.stderr and str(bad) in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not sentinel.exists() and not (tmp_path / "run").exists()


def test_truncated_foreign_and_tampered_files_get_one_line_errors(weights_dir, tmp_path, cornell_sample):
    data = (weights_dir / "epoch_30_iou_0.97").read_bytes()
    cases = {
        "truncated_pickle": data[:10_000],
        "truncated_storage": data[:100_000],
        "tampered_global": data.replace(b"ctorch._utils\n_rebuild_tensor_v2\n", b"cbuiltins\neval\n", 1),
        "trailing_bytes": data + b"\0" * 8,
        "foreign_png": (cornell_sample / "01" / "pcd0100r.png").read_bytes(),
        "empty": b"",
    }
    errors = {}
    for name, blob in cases.items():
        p = tmp_path / name
        p.write_bytes(blob)
        r = cli("import", "grconvnet", p, "--out", tmp_path / f"run_{name}")
        assert r.returncode == 2, (name, r.stderr)
        assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1, (name, r.stderr)
        assert str(p) in r.stderr and not (tmp_path / f"run_{name}").exists(), name
        errors[name] = r.stderr
    assert "refused global builtins.eval" in errors["tampered_global"]
    assert "truncated" in errors["truncated_storage"] and "not a legacy torch checkpoint" in errors["foreign_png"]


def test_a_layer_that_is_not_grconvnet3_is_named(weights_dir):
    from toolkit.models.grasp_network.importer import grconvnet3_config
    from toolkit.models.grasp_network.legacy import read_legacy_module

    path = weights_dir / "epoch_17_iou_0.96"
    modules = read_legacy_module(path).modules
    cfg = grconvnet3_config(path, modules, "x")
    assert (cfg.arch, cfg.channels, cfg.residual_blocks, cfg.dropout, cfg.input) == ("grconvnet3", 16, 5, 0.1, "rgbd")
    modules["conv5"] = dict(modules["conv5"], padding=[1, 1])
    with pytest.raises(InputFileError, match=r"conv5\.padding"):
        grconvnet3_config(path, modules, "x")


# --------------------------------------------------------------------------------------------
# reference decoding vs scikit-image (dev dependency)


def test_reference_peaks_and_smoothing_equal_scikit_image():
    feature = pytest.importorskip("skimage.feature")
    filters = pytest.importorskip("skimage.filters")
    from scipy.ndimage import gaussian_filter

    rng = np.random.default_rng(3)
    for trial in range(40):
        q = gaussian_filter(rng.normal(0, 1, (96, 112)), 3).astype(np.float32)
        q = q / q.max() * rng.uniform(0.1, 1.0)
        if trial % 5 == 0:
            q[30:40, 30:40] = q.max()  # a plateau
        for k in (1, 3):
            ours = reference_peaks(q, 20, 0.2, k)
            ref = feature.peak_local_max(q, min_distance=20, threshold_abs=0.2, num_peaks=k)
            assert ours.tolist() == ref.tolist(), trial
    maps = rng.normal(0, 1, (4, 64, 64)).astype(np.float32)
    q, ang, width = reference_smooth(maps, REFERENCE_DECODE)
    np.testing.assert_array_equal(q, filters.gaussian(maps[0], 2.0, preserve_range=True))
    np.testing.assert_array_equal(ang, filters.gaussian(np.arctan2(maps[2], maps[1]) / 2.0, 2.0,
                                                        preserve_range=True))
    np.testing.assert_array_equal(width, filters.gaussian(maps[3] * 150.0, 1.0, preserve_range=True))


# --------------------------------------------------------------------------------------------
# planner, width scale, tiling, sbconvnet, ONNX


def test_tiling_covers_the_image_with_the_fewest_windows():
    from toolkit.geometry import Grasp2D
    from toolkit.planners.grconvnet import merge_tiles, tile_origins

    origins = tile_origins((480, 640), 224)
    assert sorted({t for _, t in origins}) == [0, 128, 256] and sorted({x for x, _ in origins}) == [0, 208, 416]
    assert tile_origins((224, 224), 224) == [(0, 0)]
    a, b, c = Grasp2D(100, 100, 0, 40, 20, 0.9), Grasp2D(105, 100, 0, 40, 20, 0.8), Grasp2D(300, 100, 0, 40, 20, 0.7)
    assert merge_tiles([[a], [b, c]], 20, 5) == [a, c]  # b duplicates a from another window
    assert merge_tiles([[a, b]], 20, 5) == [a, b]  # one window's own peaks are kept


def test_planner_crop_width_scale_and_full(run30, cornell_sample):
    from toolkit.cornell import CornellDataset
    from toolkit.planners.grconvnet import GRConvNetConfig, GRConvNetPlanner

    scene = CornellDataset(cornell_sample).scene("pcd0100")
    planner = GRConvNetPlanner()
    crop = planner.plan_scene(scene, GRConvNetConfig(source=f"model:{run30}", top_k=1))
    fixed = planner.plan_scene(scene, GRConvNetConfig(source=f"model:{run30}", top_k=1, width_scale_px=112))
    assert crop.info["crop_left_top"] == [173, 190]
    g, f = crop.grasps[0], fixed.grasps[0]
    assert (g.x, g.y) == (110 + 173, 99 + 190)  # the reference's grasp, in full-image pixels
    assert f.width == pytest.approx(g.width * 112 / 150, rel=1e-5) and (f.x, f.y) == (g.x, g.y)
    full = planner.plan_scene(scene, GRConvNetConfig(source=f"model:{run30}", protocol="full", top_k=3))
    assert len(full.info["tiles"]) == 9 and 1 <= len(full.grasps) <= 3
    assert all(0 <= gg.x < 640 and 0 <= gg.y < 480 for gg in full.grasps)
    assert [gg.score for gg in full.grasps] == sorted((gg.score for gg in full.grasps), reverse=True)


def test_sbconvnet_on_the_imported_network(run30, cornell_sample):
    from toolkit.cornell import CornellDataset
    from toolkit.planners.sbconvnet import SBConvNetConfig, SBConvNetPlanner

    scene = CornellDataset(cornell_sample).scene("pcd0100")
    r = SBConvNetPlanner().plan_scene(scene, SBConvNetConfig(source=f"model:{run30}", base_top_k=1, conf=0.0))
    assert r.grasps, r.reason
    assert r.extras[0]["grasp_type"] in ("lateral", "tripod", "power")


def test_onnx_bundle_of_the_imported_model_matches_torch(run30, predictor30, reference):
    pytest.importorskip("onnxruntime")
    npz, _ = reference
    r = cli("export", run30)
    assert r.returncode == 0, r.stderr
    from toolkit.models import load

    onnx = load(run30 / "export")
    assert type(onnx).__name__ == "OnnxGraspNetPredictor" and onnx.preprocess == "reference"
    meta = json.loads((run30 / "export" / "model.json").read_text())
    assert meta["source"]["sha256"].startswith("ea6a5d2a") and meta["decode"]["width_scale_px"] == 150
    for image_id in NPZ_IDS:
        x = npz[f"{image_id}_input"][None]
        assert np.abs(onnx._run(x) - predictor30._run(x)).max() <= 1e-4


def test_shipped_planner_config_matches_the_defaults():
    from toolkit.config import from_dict, load_yaml
    from toolkit.planners.grconvnet import GRConvNetConfig

    assert from_dict(GRConvNetConfig, load_yaml(REPO / "configs" / "plan" / "grconvnet.yaml")) == GRConvNetConfig()


@pytest.mark.slow
def test_cli_plan_and_eval_reproduce_the_reference_verdicts(run30, reference, cornell_sample, tmp_path):
    """Done-when: epoch_30, crop protocol, raster IoU: per-scene verdicts equal the reference's on
    >= 29 of 30 sample scenes (21 of 30 succeed)."""
    _, verdicts = reference
    preds = tmp_path / "p.jsonl"
    r = cli("plan", "--planner", "grconvnet", "--cornell", cornell_sample, "--set", f"source=model:{run30}",
            "--set", "protocol=crop", "--out", preds)
    assert r.returncode == 0, r.stderr
    for line in preds.read_text().splitlines():  # every scene's top grasp is the reference's
        rec = json.loads(line)
        g, ref = rec["grasps"][0], verdicts[rec["image"]]
        assert (g["x"], g["y"]) == (ref["grasp"]["col"] + ref["crop_left"], ref["grasp"]["row"] + ref["crop_top"])
        assert g["width"] == pytest.approx(ref["grasp"]["length"], abs=1e-4)
        assert math.cos(2 * (g["angle_rad"] + ref["grasp"]["angle"])) == pytest.approx(1.0, abs=1e-8)
    r = cli("eval", "--predictions", preds, "--cornell", cornell_sample, "--protocol", "crop", "--iou", "raster",
            "--out", tmp_path / "eval")
    assert r.returncode == 0, r.stderr
    per_image = json.loads((tmp_path / "eval" / "metrics.json").read_text())["per_image"]
    agree = sum(per_image[k] == v["success"] for k, v in verdicts.items())
    assert agree >= 29
    assert sum(per_image.values()) == sum(v["success"] for v in verdicts.values()) == 21


@pytest.mark.slow
def test_bench_grconvnet_quick_run(weights_dir, cornell_sample, tmp_path):
    out = tmp_path / "b.json"
    r = cli("bench", "grconvnet", "--quick", "--out", out, "--weights", weights_dir / "epoch_30_iou_0.97",
            "--cornell", cornell_sample)
    assert r.returncode == 0, r.stderr
    rows = json.loads(out.read_text())["rows"]
    assert {x["stage"] for x in rows} == {"forward 224", "forward 480x640", "scene crop", "scene full"}
    assert all(x["median_ms"] > 0 for x in rows)


def test_predict_runs_the_imported_run_with_the_cornell_depth(run30, cornell_sample, tmp_path):
    import shutil

    images = tmp_path / "images"
    images.mkdir()
    for suffix in ("r.png", "d.tiff"):
        shutil.copy(cornell_sample / "01" / f"pcd0100{suffix}", images / f"pcd0100{suffix}")
    shutil.copy(cornell_sample / "01" / "pcd0101r.png", images / "pcd0101r.png")  # no depth beside it
    r = cli("predict", run30, "--images", images, "--out", tmp_path / "p.json")
    assert r.returncode == 0, r.stderr
    doc = json.loads((tmp_path / "p.json").read_text())
    (rec,) = doc["images"]
    assert rec["image"] == "pcd0100r" and doc["task"] == "grasp" and rec["grasps"]
    assert any("needs depth" in s["reason"] for s in doc["skipped"])


def test_grconvnet3_layers_keep_the_input_size_and_parameter_count():
    torch = pytest.importorskip("torch")
    from toolkit.models.grasp_network.network import NetConfig, build_model

    net = build_model(NetConfig(input="rgbd", channels=16, residual_blocks=5, dropout=0.1, arch="grconvnet3")).eval()
    assert sum(p.numel() for p in net.parameters()) == 479_156
    assert "res5.bn2.running_var" in net.state_dict() and "width_output.weight" in net.state_dict()
    with torch.no_grad():
        for side in (224, 160):
            assert tuple(net(torch.zeros(1, 4, side, side)).shape) == (1, 4, side, side)


def test_training_refuses_the_reference_preprocessing(cornell_sample, tmp_path):
    from toolkit.errors import UserError
    from toolkit.models.grasp_network import train_run

    with pytest.raises(UserError, match="preprocess: reference"):
        train_run({"data": str(cornell_sample), "preprocess": "reference", "arch": "grconvnet3"}, tmp_path / "r")
