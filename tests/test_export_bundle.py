"""Export bundles: model.json contents, .pt vs ONNX parity, predict without ultralytics/torch."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from helpers_yolo import TINY_IMGSZ, draw_scene, run_cli_without_torch, tiny_run

from toolkit.errors import UserError


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    return tiny_run(tmp_path_factory)


def _images(n=4, seed=5):
    rng = np.random.default_rng(seed)
    return [draw_scene(rng, (96, 80), 2)[0][..., ::-1].copy() for _ in range(n)]


def _corner_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Max corner distance between two (4, 2) rectangles, whichever corner each starts at."""
    return min(float(np.abs(np.roll(a, k, axis=0) - b).max()) for k in range(4))


def test_bundle_files_and_metadata(run_dir):
    bundle = run_dir / "export"
    assert (bundle / "model.onnx").stat().st_size > 100_000
    meta = json.loads((bundle / "model.json").read_text())
    assert meta["task"] == "obb" and meta["names"] == ["a", "b"]
    assert meta["input"]["shape"] == [1, 3, TINY_IMGSZ, TINY_IMGSZ] and meta["input"]["color"] == "RGB"
    # OBB head: 4 box values + 2 class scores + 1 angle per anchor; 64 px -> 8x8 + 4x4 + 2x2 anchors
    assert meta["output"]["shape"] == [1, 7, 84] and meta["output"]["has_angle"] is True
    assert meta["nms"]["iou_kind"] == "probiou" and meta["nms"]["iou_threshold"] == 0.7
    assert meta["training_config"]["imgsz"] == TINY_IMGSZ
    assert meta["metrics"]["names"] == ["a", "b"]
    run_metrics = json.loads((run_dir / "metrics.json").read_text())
    assert "conf_f1" in meta["metrics"] and meta["metrics"]["conf_f1"] == run_metrics["conf_f1"]
    assert meta["versions"]["ultralytics"] == "8.4.190" and meta["versions"]["toolkit"]
    assert "angle_rad" in meta["angle_convention"]
    assert not (run_dir / "weights" / "best.onnx").exists()  # the export lives in export/ only


def test_pt_and_onnx_give_the_same_detections(run_dir):
    from toolkit.models import load

    pt = load(run_dir / "weights" / "best.pt")
    ox = load(run_dir / "export")
    assert (pt.task, pt.names, pt.imgsz) == (ox.task, ox.names, ox.imgsz)
    # both read the run's validated threshold (the run's metrics.json, the bundle's copy of it)
    from toolkit.models import checked_conf

    expected = checked_conf(json.loads((run_dir / "metrics.json").read_text())["conf_f1"])
    assert pt.validated_conf == ox.validated_conf == expected
    total = 0
    for img in _images():
        a, b = pt.predict(img, conf=0.001), ox.predict(img, conf=0.001)
        assert len(a) == len(b)
        total += len(a)
        for x, y in zip(a, b):
            assert x.class_id == y.class_id
            assert abs(x.score - y.score) < 1e-3
            assert _corner_distance(x.corners(), y.corners()) < 1.0
    assert total > 0, "the tiny model made no detection at all: the parity check checked nothing"


def test_onnx_raw_output_matches_torch(run_dir):
    """The network itself: ONNX Runtime and PyTorch give the same raw head output."""
    import torch

    from toolkit.models import load
    from toolkit.models.onnx_predictor import letterbox, to_input_tensor

    pt = load(run_dir / "weights" / "best.pt")
    ox = load(run_dir / "export")
    net = pt.model.model.float().eval()
    for img in _images(2):
        x = to_input_tensor(letterbox(img, ox.imgsz)[0])
        with torch.no_grad():
            ref = net(torch.from_numpy(x))
        ref = (ref[0] if isinstance(ref, (list, tuple)) else ref).numpy()[0]
        raw, _ = ox.raw(img)
        assert raw.shape == ref.shape == (7, 84)
        assert np.abs(raw[:4] - ref[:4]).max() < 0.05  # box values in input pixels
        assert np.abs(raw[4:] - ref[4:]).max() < 1e-4  # class scores and angle


def test_export_cli(run_dir, tmp_path):
    from toolkit.cli import main

    before = json.loads((run_dir / "export" / "model.json").read_text())
    cfg = tmp_path / "export.yaml"
    cfg.write_text(f"run_dir: {run_dir}\nformat: onnx\n")
    assert main(["export", "--config", str(cfg), "--set", f"imgsz={TINY_IMGSZ}"]) == 0
    after = json.loads((run_dir / "export" / "model.json").read_text())
    assert after["input"] == before["input"] and after["names"] == before["names"]
    assert main(["export", str(tmp_path / "nope")]) == 2
    assert main(["export"]) == 2


def test_export_errors(tmp_path):
    from toolkit.export import export_run

    with pytest.raises(UserError, match="run folder not found"):
        export_run(tmp_path / "missing")
    with pytest.raises(UserError, match="no weights"):
        export_run(tmp_path)
    with pytest.raises(UserError, match="format"):
        export_run(tmp_path, fmt="tflite")


def test_predict_bundle_without_ultralytics_or_torch(run_dir, tmp_path):
    images = tmp_path / "imgs"
    images.mkdir()
    for i, img in enumerate(_images(2)):
        cv2.imwrite(str(images / f"im{i}.png"), img[..., ::-1])
    (images / "broken.png").write_bytes(b"not a png")
    out = tmp_path / "preds.json"
    proc = run_cli_without_torch(["predict", str(run_dir / "export"), "--images", str(images),
                                  "--out", str(out), "--conf", "0.001"], cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    preds = json.loads(out.read_text())
    assert preds["task"] == "obb" and preds["names"] == ["a", "b"]
    assert [r["image"] for r in preds["images"]] == ["im0", "im1"]
    assert [Path(s["path"]).name for s in preds["skipped"]] == ["broken.png"]
    # the same detections as the in-process bundle predictor
    from toolkit.models import load

    ox = load(run_dir / "export")
    for rec, img in zip(preds["images"], _images(2)):
        ref = ox.predict(img, conf=0.001)
        assert len(rec["boxes"]) == len(ref)
        for d, r in zip(rec["boxes"], ref):
            assert set(d) >= {"cx", "cy", "w", "h", "angle_rad", "class_id", "class_name", "score", "corners"}
            assert np.allclose([d["cx"], d["cy"], d["w"], d["h"]], [r.cx, r.cy, r.w, r.h], atol=1e-6)


def test_predict_cli_with_pt_and_bad_input(run_dir, tmp_path):
    from toolkit.cli import main

    img = tmp_path / "one.png"
    cv2.imwrite(str(img), _images(1)[0][..., ::-1])
    out = tmp_path / "p.json"
    assert main(["predict", str(run_dir / "weights" / "best.pt"), "--images", str(img), "--out", str(out),
                 "--conf", "0.001"]) == 0
    assert json.loads(out.read_text())["images"][0]["width"] == 96
    # a folder with a truncated image: the good one is predicted, the bad one skipped and named
    folder = tmp_path / "folder"
    folder.mkdir()
    (folder / "good.png").write_bytes(img.read_bytes())
    (folder / "bad.png").write_bytes(img.read_bytes()[:40])
    assert main(["predict", str(run_dir / "export"), "--images", str(folder), "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    assert len(res["images"]) == 1 and [Path(k["path"]).name for k in res["skipped"]] == ["bad.png"]
    assert "decode" in res["skipped"][0]["reason"]
    (folder / "good.png").unlink()  # nothing readable left: exit 2
    assert main(["predict", str(run_dir / "export"), "--images", str(folder), "--out", str(out)]) == 2
    assert main(["predict", str(run_dir / "export"), "--images", str(tmp_path / "none"), "--out", str(out)]) == 2
    assert main(["predict", str(tmp_path / "no.pt"), "--images", str(img), "--out", str(out)]) == 2


def test_bench_predict_quick():
    from argparse import Namespace

    from toolkit.benchmarks.predict import run

    rows = run(Namespace(quick=True, repeat=2, out=None))
    assert [r["name"] for r in rows] == ["predict_pt", "predict_onnx"]
    for r in rows:
        assert r["image"] == "640x480" and r["n"] == 2
        assert 0 < r["median_ms"] <= r["p95_ms"] and "target" in r and isinstance(r["ok"], bool)
