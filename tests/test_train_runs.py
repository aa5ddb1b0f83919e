"""Training: config resolution and its errors, dataset validation, the three shipped configs for
one epoch on tiny synthetic sets (run folder, metrics, resolved config, Albumentations applied),
and resuming an interrupted run."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
import yaml
from helpers_yolo import TINY_IMGSZ, make_yolo_dataset, run_cli_without_torch, tiny_config

from toolkit.errors import UserError
from toolkit.train import build_albumentations, resolve_config, validate_dataset

REPO = Path(__file__).resolve().parents[1]
CONFIGS = REPO / "configs" / "train"


@pytest.fixture(scope="module")
def obb_data(tmp_path_factory) -> Path:
    return make_yolo_dataset(tmp_path_factory.mktemp("obb") / "ds", "obb", n_train=4, n_val=2)


# --------------------------------------------------------------------------------------------
# config


def test_resolve_config_defaults_and_device(obb_data):
    cfg = resolve_config({"data": str(obb_data)}, default_name="edges")
    assert cfg["model"] == "yolo11n-obb.yaml" and cfg["name"] == "edges" and cfg["project"] == "training"
    assert cfg["device"] in ("cpu", "0") and cfg["amp"] is False and cfg["workers"] == 0
    det = resolve_config({"data": str(obb_data), "task": "detect", "device": "cpu"})
    assert det["model"] == "yolo11n.yaml" and det["device"] == "cpu"


@pytest.mark.parametrize("raw,match", [
    ({"epoch": 3}, "did you mean epochs"),
    ({"task": "segment"}, "task must be one of"),
    ({"augment": {"degree": 5}}, "did you mean degrees"),
    ({"augment": {"degrees": 5}, "degrees": 3}, "both at the top level and under augment"),
    ({"epochs": "many"}, "epochs must be an integer"),
    ({"resume": True}, "unknown key 'resume'"),
    ({"cornell": {"enabled": "maybe"}}, "cornell.enabled"),
])
def test_resolve_config_errors(obb_data, raw, match):
    with pytest.raises(UserError, match=match):
        resolve_config({"data": str(obb_data), **raw})


def test_resolve_config_needs_data():
    with pytest.raises(UserError, match="'data'"):
        resolve_config({"epochs": 1})


def test_build_albumentations():
    import albumentations as A

    ts = build_albumentations([{"name": "Blur", "p": 0.2, "blur_limit": [3, 5]},
                               {"name": "RandomBrightnessContrast", "p": 0.5}])
    assert isinstance(ts[0], A.Blur) and ts[0].p == 0.2 and tuple(ts[0].blur_limit) == (3, 5)
    assert isinstance(ts[1], A.RandomBrightnessContrast)
    with pytest.raises(UserError, match="unknown key 'Blurr'.*did you mean Blur"):
        build_albumentations([{"name": "Blurr"}])
    with pytest.raises(UserError, match="bad parameters"):
        build_albumentations([{"name": "Blur", "p": "often"}])
    with pytest.raises(UserError, match="'name'"):
        build_albumentations([{"p": 0.1}])


def test_missing_local_weights_is_refused(obb_data, tmp_path):
    from toolkit.train import train

    with pytest.raises(UserError, match="never downloaded"):
        train({"data": str(obb_data), "model": "yolo11n-obb.pt", "project": str(tmp_path)})


# --------------------------------------------------------------------------------------------
# dataset validation


def _copy_dataset(src_yaml: Path, dst: Path) -> Path:
    import shutil

    shutil.copytree(src_yaml.parent, dst)
    data = yaml.safe_load((dst / "data.yaml").read_text())
    data["path"] = str(dst)
    (dst / "data.yaml").write_text(yaml.safe_dump(data))
    return dst / "data.yaml"


def test_validate_dataset_ok(obb_data):
    info = validate_dataset(obb_data, "obb")
    assert info.names == ["a", "b"]
    assert {k: len(v) for k, v in info.images.items()} == {"train": 4, "val": 2}
    assert info.n_labels == {"train": 8, "val": 4} and info.n_background == {"train": 0, "val": 0}


@pytest.mark.parametrize("mutate,match", [
    (lambda d: (d / "labels/train/train_000.txt").write_text("0 0.1 0.1 0.2 0.1 0.2 0.2\n"),
     r"train_000.txt:1: expected 9 fields for obb labels, got 7"),
    (lambda d: (d / "labels/val/val_001.txt").write_text("5 0.1 0.1 0.2 0.1 0.2 0.2 0.1 0.2\n"),
     r"val_001.txt:1: class id 5 out of range 0..1"),
    (lambda d: (d / "labels/train/train_002.txt").write_text("0 0.1 0.1 1.2 0.1 0.2 0.2 0.1 0.2\n"),
     r"train_002.txt:1: coordinates must be normalised"),
    (lambda d: (d / "labels/train/train_003.txt").write_text("0 0.1 x 0.2 0.1 0.2 0.2 0.1 0.2\n"),
     r"train_003.txt:1: non-numeric"),
    (lambda d: (d / "images/val/val_000.png").write_bytes(b"\x89PNG broken"),
     r"val_000.png: image does not decode"),
    (lambda d: [p.unlink() for p in (d / "labels/val").glob("*.txt")],
     r"val: no label files"),
])
def test_validate_dataset_errors(obb_data, tmp_path, mutate, match):
    data = _copy_dataset(obb_data, tmp_path / "ds")
    mutate(data.parent)
    with pytest.raises(UserError, match=match):
        validate_dataset(data, "obb")


def test_validate_dataset_descriptor_errors(obb_data, tmp_path):
    with pytest.raises(UserError, match="dataset descriptor not found"):
        validate_dataset(tmp_path / "none.yaml", "obb")
    data = _copy_dataset(obb_data, tmp_path / "ds")
    raw = yaml.safe_load(data.read_text())
    data.write_text(yaml.safe_dump({k: v for k, v in raw.items() if k != "val"}))
    with pytest.raises(UserError, match="missing 'val'"):
        validate_dataset(data, "obb")
    data.write_text(yaml.safe_dump({**raw, "val": "images/nowhere"}))
    with pytest.raises(UserError, match="nowhere does not exist"):
        validate_dataset(data, "obb")
    # OBB labels read as detect labels: wrong field count, named
    data.write_text(yaml.safe_dump(raw))
    with pytest.raises(UserError, match="expected 5 fields for detect labels, got 9"):
        validate_dataset(data, "detect")


def test_bad_dataset_fails_before_training(obb_data, tmp_path):
    from toolkit.cli import main

    data = _copy_dataset(obb_data, tmp_path / "ds")
    (data.parent / "labels/train/train_000.txt").write_text("0 0.5 0.5\n")
    cfg = tmp_path / "c.yaml"
    cfg.write_text(yaml.safe_dump({"data": str(data), "project": str(tmp_path / "training")}))
    assert main(["train", str(cfg)]) == 2
    assert not (tmp_path / "training").exists()


# --------------------------------------------------------------------------------------------
# the three shipped configs, one epoch each


DATASETS = {  # config -> (task, class names) of its tiny stand-in dataset
    "edges-obb": ("obb", ["edge", "corner"]),
    "grasps-obb": ("obb", ["grasp", "grasp_short"]),
    "household-detect": ("detect", ["cup", "bottle", "box"]),
}


def _albumentations_in_loader(trainer) -> list[str]:
    from ultralytics.data.augment import Albumentations

    found = [t for t in trainer.train_loader.dataset.transforms.transforms if isinstance(t, Albumentations)]
    return [type(x).__name__ for t in found for x in t.transform.transforms] if found else []


@pytest.mark.parametrize("config_name", sorted(DATASETS))
def test_shipped_config_trains_one_epoch(config_name, tmp_path):
    from toolkit.commands.train import load_config
    from toolkit.train import train

    shipped = yaml.safe_load((CONFIGS / f"{config_name}.yaml").read_text())
    assert shipped["data"] == f"datasets/{ {'edges-obb': 'edges', 'grasps-obb': 'grasps', 'household-detect': 'objects'}[config_name]}/data.yaml"
    assert shipped["imgsz"] <= 416 and shipped["epochs"] <= 50 and shipped["device"] == "auto"

    task, names = DATASETS[config_name]
    data = make_yolo_dataset(tmp_path / "ds", task, names=names, n_train=4, n_val=2, seed=3)
    overrides = [f"data={data}", f"project={tmp_path / 'training'}", "epochs=1", f"imgsz={TINY_IMGSZ}",
                 "batch=4", "workers=0", "augment.mosaic=0.0"]
    config, where, default_name, _ = load_config(CONFIGS / f"{config_name}.yaml", overrides)
    seen = {}
    result = train(config, where, default_name,
                   callbacks={"on_train_start": lambda t: seen.setdefault("albu", _albumentations_in_loader(t))})

    run = result.run_dir
    assert run == tmp_path / "training" / shipped["name"]
    for rel in ("weights/best.pt", "weights/last.pt", "config.yaml", "data.yaml", "metrics.json",
                "results.csv", "curves.png"):
        assert (run / rel).is_file(), rel
    resolved = yaml.safe_load((run / "config.yaml").read_text())
    assert resolved["data"] == str(data) and resolved["epochs"] == 1 and resolved["imgsz"] == TINY_IMGSZ
    assert resolved["task"] == task and resolved["model"] == shipped["model"]
    assert resolved["augment"]["albumentations"] == shipped["augment"]["albumentations"]
    assert resolved["augment"]["degrees"] == shipped["augment"]["degrees"]
    assert resolved["dataset"]["images"] == {"train": 4, "val": 2}
    # the YAML's Albumentations pipeline is what the training loader applies
    assert seen["albu"] == [a["name"] for a in shipped["augment"]["albumentations"]]

    metrics = json.loads((run / "metrics.json").read_text())
    assert metrics["names"] == names and metrics["n_val_images"] == 2 and metrics["epochs_completed"] == 1
    assert set(metrics["per_class"]) == set(names)
    for value in (metrics["map50"], metrics["map50_95"]):
        assert 0.0 <= value <= 1.0
    with (run / "results.csv").open() as fh:
        assert len(list(csv.DictReader(fh))) == 1
    if config_name == "grasps-obb":
        cornell = metrics["cornell"]
        assert cornell["n_images"] == 2 and 0.0 <= cornell["accuracy"] <= 1.0
        assert cornell["iou_mode"] == "exact" and set(cornell["per_image"]) == {"val_000", "val_001"}
        _check_grasp_bundle(run, data.parent / "images" / "val", tmp_path)
    else:
        assert "cornell" not in metrics
    if task == "detect":
        _check_detect_bundle(run, data.parent / "images" / "val")


def _check_grasp_bundle(run: Path, val_images: Path, tmp_path: Path) -> None:
    """A grasp run's bundle predicts Grasp2D records without torch/ultralytics (obb_to_grasp)."""
    from toolkit.export import export_run

    meta = json.loads((export_run(run) / "model.json").read_text())
    assert meta["task"] == "grasp" and "grasp_axis_rule" in meta and meta["names"] == ["grasp", "grasp_short"]
    out = tmp_path / "grasps.json"
    proc = run_cli_without_torch(["predict", str(run / "export"), "--images", str(val_images),
                                  "--out", str(out), "--conf", "0.001"], cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    preds = json.loads(out.read_text())
    assert preds["task"] == "grasp" and len(preds["images"]) == 2
    for rec in preds["images"]:
        assert len(rec["grasps"]) == len(rec["boxes"])
        for g, b in zip(rec["grasps"], rec["boxes"]):
            assert set(g) == {"x", "y", "angle_rad", "width", "height", "score"}
            assert (g["x"], g["y"], g["score"]) == pytest.approx((b["cx"], b["cy"], b["score"]))
            # class 0: opening = long side; class 1: opening = short side
            long_side, short_side = max(b["w"], b["h"]), min(b["w"], b["h"])
            expected = long_side if b["class_id"] == 0 else short_side
            assert g["width"] == pytest.approx(expected)


def _check_detect_bundle(run: Path, val_images: Path) -> None:
    """A detect run exports to a bundle with a (1, 4 + nc, anchors) head and axis-aligned boxes."""
    import cv2

    from toolkit.export import export_run
    from toolkit.models import load

    meta = json.loads((export_run(run) / "model.json").read_text())
    assert meta["task"] == "detect" and meta["output"]["has_angle"] is False
    assert meta["output"]["shape"][:2] == [1, 4 + 3] and meta["nms"]["iou_kind"] == "box"
    pt, ox = load(run / "weights" / "best.pt"), load(run / "export")
    for path in sorted(val_images.glob("*.png")):
        rgb = cv2.imread(str(path))[..., ::-1].copy()
        a, b = pt.predict(rgb, conf=0.001), ox.predict(rgb, conf=0.001)
        assert len(a) == len(b)
        for x, y in zip(a, b):
            assert x.angle_rad == y.angle_rad == 0.0 and abs(x.score - y.score) < 1e-3
            assert abs(x.cx - y.cx) < 1 and abs(x.cy - y.cy) < 1 and abs(x.w - y.w) < 1 and abs(x.h - y.h) < 1


# --------------------------------------------------------------------------------------------
# resume


class _Interrupt(Exception):
    pass


def _interrupt_after_first_epoch(trainer):
    if trainer.epoch == 0:
        raise _Interrupt


def test_resume_continues_an_interrupted_run(obb_data, tmp_path):
    from toolkit.cli import main
    from toolkit.train import train

    cfg = tiny_config(obb_data, tmp_path / "training", "resumable", epochs=2)
    with pytest.raises(_Interrupt):
        train(cfg, callbacks={"on_fit_epoch_end": _interrupt_after_first_epoch})
    run = tmp_path / "training" / "resumable"
    assert (run / "weights" / "last.pt").is_file() and not (run / "metrics.json").exists()

    assert main(["train", str(run), "--resume"]) == 0
    with (run / "results.csv").open() as fh:
        assert [int(float(r["epoch"])) for r in csv.DictReader(fh)] == [1, 2]
    assert json.loads((run / "metrics.json").read_text())["run"] == "resumable"
    # a finished run has nothing left to resume; a config naming no run either
    assert main(["train", str(run), "--resume"]) == 2
    assert main(["train", str(tmp_path / "training"), "--resume"]) == 2


def test_new_run_never_overwrites(obb_data, tmp_path):
    from toolkit.train import _free_run_dir

    (tmp_path / "r").mkdir()
    (tmp_path / "r-2").mkdir()
    assert _free_run_dir(tmp_path, "r") == tmp_path / "r-3"
    assert _free_run_dir(tmp_path, "q") == tmp_path / "q"


NO_NETWORK_SCRIPT = """
import json, sys
events = []
sys.addaudithook(lambda ev, args: events.append([ev, repr(args)[:120]])
                 if ev.startswith("socket.") or ev == "urllib.Request" else None)
from toolkit.export import export_run
from toolkit.train import train
cfg = json.loads(sys.argv[1])
result = train(cfg)
export_run(result.run_dir)
print("NETWORK_EVENTS=" + json.dumps(events))
"""


def test_training_with_plots_and_export_attempt_no_network(obb_data, tmp_path):
    """Offline hygiene: a run with Ultralytics' plots on (fonts!) and its export touch no socket."""
    import os
    import subprocess
    import sys

    cfg = tiny_config(obb_data, tmp_path / "training", "offline", plots=True)
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.run([sys.executable, "-c", NO_NETWORK_SCRIPT, json.dumps(cfg)], capture_output=True,
                          text=True, timeout=300, cwd=tmp_path, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    line = [ln for ln in proc.stdout.splitlines() if ln.startswith("NETWORK_EVENTS=")][-1]
    assert json.loads(line.split("=", 1)[1]) == []
    assert (tmp_path / "training" / "offline" / "export" / "model.onnx").is_file()
    assert list((tmp_path / "training" / "offline").glob("*.png"))  # Ultralytics' own plots were drawn


def test_init_from_another_run_loads_its_weights_and_records_them(tmp_path):
    """Pre-train on one class list, fine-tune on another from that run (init=RUN_DIR): the
    backbone starts from the donor's weights, the head is rebuilt, and the run records where its
    weights came from."""
    import torch

    from toolkit.train import train

    donor_data = make_yolo_dataset(tmp_path / "syn", "detect", names=["a", "b", "c"], n_train=4, n_val=2, seed=1)
    common = {"task": "detect", "epochs": 1, "imgsz": TINY_IMGSZ, "batch": 4, "workers": 0,
              "project": str(tmp_path / "training"), "augment": {"mosaic": 0.0}}
    donor = train({**common, "data": str(donor_data), "name": "pre"}, "pre")
    real_data = make_yolo_dataset(tmp_path / "real", "detect", names=["object"], n_train=4, n_val=2, seed=2)
    seen = {}

    def grab(trainer):
        seen["start"] = {k: v.detach().clone() for k, v in trainer.model.state_dict().items()}

    tuned = train({**common, "data": str(real_data), "name": "fine", "init": str(donor.run_dir)}, "fine",
                  callbacks={"on_train_start": grab})
    donor_sd = torch.load(donor.run_dir / "weights" / "best.pt", weights_only=False)["model"].float().state_dict()
    backbone = [k for k in seen["start"] if k.startswith("model.0.") and k in donor_sd]
    assert backbone and all(torch.equal(seen["start"][k], donor_sd[k]) for k in backbone)
    saved = yaml.safe_load((tuned.run_dir / "config.yaml").read_text())
    assert saved["init"] == str((donor.run_dir / "weights" / "best.pt").resolve())
    assert len(saved["init_sha256"]) == 64
    with pytest.raises(UserError, match="not a training run folder"):
        train({**common, "data": str(real_data), "init": str(tmp_path)}, "bad")
