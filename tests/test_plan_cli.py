"""``grasptk plan`` in-process, on a tiny Cornell-layout folder and on the real sample."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from toolkit.cli import main
from toolkit.commands.plan import draw_overlay


@pytest.fixture()
def tiny_root(tmp_path: Path) -> Path:
    """Two scenes: a dark 40 x 120 bar on a light table (with a cpos) and a bare table."""
    root = tmp_path / "cornell" / "01"
    root.mkdir(parents=True)
    rng = np.random.default_rng(0)
    for image_id, with_object in (("pcd0100", True), ("pcd0101", False)):
        rgb = np.clip(rng.normal(215, 4, (480, 640, 3)), 0, 255).astype(np.uint8)
        if with_object:
            rgb[180:300, 300:340] = (50, 40, 160)
        cv2.imwrite(str(root / f"{image_id}r.png"), rgb[:, :, ::-1])
        # ground truth: closing along x across the bar at its centre (Cornell corner order)
        (root / f"{image_id}cpos.txt").write_text(
            "295 230\r\n345 230 \r\n345 250\r\n295 250\r\n" if with_object else "")
    return tmp_path / "cornell"


def _records(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


@pytest.mark.parametrize("planner", ["features", "sbconvnet"])
def test_plan_writes_predictions_config_and_overlays(tiny_root, tmp_path, planner):
    out = tmp_path / "run" / "predictions.jsonl"
    rc = main(["plan", "--planner", planner, "--cornell", str(tiny_root), "--out", str(out),
               "--overlays", str(tmp_path / "ov"), "--top-k", "2", "--set", "margin_px=6"])
    assert rc == 0
    recs = _records(out)
    assert [r["image"] for r in recs] == ["pcd0100", "pcd0101"]
    bar = recs[0]
    assert bar["grasps"] and len(bar["grasps"]) <= 2
    g = bar["grasps"][0]
    assert {"x", "y", "angle_rad", "width", "height", "score", "contacts"} <= set(g)
    assert abs(g["x"] - 320) < 4 and abs(np.cos(g["angle_rad"])) > 0.95  # across the bar
    if planner == "features":
        assert g["branch"] in ("parallel_edges", "longest_edge_projection", "single_edge",
                               "rotational_search") and "pose_cm" in g
    else:
        assert {"pivot_deg", "grasp_type", "hand", "initial_opening_px"} <= set(g)
    empty = recs[1]
    assert empty["grasps"] == [] and empty["reason"]
    cfg = json.loads((out.parent / "predictions.config.json").read_text())
    assert cfg["planner"] == planner and cfg["config"]["margin_px"] == 6.0
    assert (tmp_path / "ov" / "pcd0100.png").is_file()


def test_plan_scores_with_the_cornell_metric(tiny_root, tmp_path):
    import toolkit.metrics as metrics
    from toolkit.cornell import CornellDataset
    from toolkit.predictions import read_predictions

    out = tmp_path / "p.jsonl"
    assert main(["plan", "--planner", "sbconvnet", "--cornell", str(tiny_root), "--out", str(out)]) == 0
    ds = CornellDataset(tiny_root)
    res = metrics.evaluate(read_predictions(out), {"pcd0100": ds.scene("pcd0100").positive_corners()})
    assert res.accuracy == 1.0


def test_bad_usage_exits_2(tiny_root, tmp_path, capsys):
    out = str(tmp_path / "p.jsonl")
    assert main(["plan", "--planner", "nope", "--cornell", str(tiny_root), "--out", out]) == 2
    assert main(["plan", "--planner", "features", "--cornell", str(tiny_root), "--out", out,
                 "--source", "bogus"]) == 2
    assert main(["plan", "--planner", "features", "--cornell", str(tiny_root), "--out", out,
                 "--detector", "x.onnx"]) == 2  # the features planner has no detector option
    assert main(["plan", "--planner", "features", "--cornell", str(tiny_root), "--out", out,
                 "--set", "no_such_key=1"]) == 2
    assert main(["plan", "--planner", "features", "--cornell", str(tmp_path / "missing"),
                 "--out", out]) == 2
    cloud = tmp_path / "c.pcd"
    cloud.write_text("")
    assert main(["plan", "--planner", "features", "--cloud", str(cloud), "--out", out]) == 2
    err = capsys.readouterr().err
    assert "unknown planner" in err and "point clouds" in err


def test_config_file_and_split_selection(tiny_root, tmp_path):
    cfg = tmp_path / "features.yaml"
    cfg.write_text("jaw_px: 12.0\nmargin_px: 4.0\n")
    split = tmp_path / "split.json"
    split.write_text(json.dumps({"kind": "image", "seed": 0, "folds": [
        {"train": ["pcd0101"], "val": [], "test": ["pcd0100"]}]}))
    out = tmp_path / "p.jsonl"
    rc = main(["plan", "--planner", "features", "--cornell", str(tiny_root), "--config", str(cfg),
               "--split", str(split), "--fold", "0", "--part", "test", "--out", str(out)])
    assert rc == 0
    recs = _records(out)
    assert [r["image"] for r in recs] == ["pcd0100"] and recs[0]["grasps"][0]["height"] == 12.0


def test_a_crashing_scene_becomes_an_empty_record(tiny_root, tmp_path, monkeypatch):
    from toolkit.planners.features import FeaturesPlanner

    def boom(self, scene, config=None):
        raise RuntimeError("broken image")

    monkeypatch.setattr(FeaturesPlanner, "plan_scene", boom)
    out = tmp_path / "p.jsonl"
    assert main(["plan", "--planner", "features", "--cornell", str(tiny_root), "--out", str(out)]) == 0
    recs = _records(out)
    assert len(recs) == 2 and all(r["grasps"] == [] and "broken image" in r["reason"] for r in recs)


@pytest.mark.parametrize("planner", ["features", "sbconvnet"])
def test_a_scene_without_its_colour_image_gets_that_reason(planner, tiny_root, tmp_path):
    (tiny_root / "01" / "pcd0100r.png").unlink()
    out = tmp_path / "p.jsonl"
    assert main(["plan", "--planner", planner, "--cornell", str(tiny_root), "--out", str(out)]) == 0
    rec = _records(out)[0]
    assert rec["image"] == "pcd0100" and rec["grasps"] == []
    assert "pcd0100: no colour image (r.png)" in rec["reason"]


def test_overlay_draws_on_a_copy():
    rgb = np.zeros((100, 100, 3), np.uint8)
    rec = {"image": "x", "grasps": [{"x": 50, "y": 50, "angle_rad": 0.0, "width": 30, "height": 10,
                                     "score": 1.0, "contacts": [[35, 50], [65, 50]]}]}
    img = draw_overlay(rgb, rec)
    assert img.shape == (100, 100, 3) and img.any() and not rgb.any()


@pytest.mark.parametrize("planner", ["features", "sbconvnet"])
def test_plan_on_the_real_cornell_sample(cornell_sample, tmp_path, planner):
    out = tmp_path / "p.jsonl"
    rc = main(["plan", "--planner", planner, "--cornell", str(cornell_sample), "--out", str(out),
               "--limit", "2"])
    assert rc == 0
    recs = _records(out)
    assert [r["image"] for r in recs] == ["pcd0100", "pcd0101"]
    assert all(r["grasps"] for r in recs)
    assert all(set(r["timing_ms"]) >= {"segmentation", "detection", "planning"} for r in recs)


def test_workers_and_split_kind(tiny_root, tmp_path):
    out = tmp_path / "p.jsonl"
    rc = main(["plan", "--planner", "features", "--cornell", str(tiny_root), "--out", str(out),
               "--workers", "2"])
    assert rc == 0 and [r["image"] for r in _records(out)] == ["pcd0100", "pcd0101"]
    rc = main(["plan", "--planner", "features", "--cornell", str(tiny_root), "--out", str(out),
               "--split", "legacy", "--part", "all"])
    assert rc == 0 and {r["image"] for r in _records(out)} <= {"pcd0100", "pcd0101"}


def test_bench_timing_rows_on_drawn_masks():
    from toolkit.benchmarks import planners as bench

    rows = bench._timing_rows(bench._inputs(None, 3), repeat=1)
    names = [r["name"] for r in rows]
    assert names == ["features planning", "sbconvnet planning"]
    assert all(r["median_ms"] > 0 and isinstance(r["ok"], bool) for r in rows)


def test_bench_says_when_its_timing_scenes_are_drawn_masks(tmp_path, monkeypatch):
    import argparse

    from toolkit.benchmarks import planners as bench

    monkeypatch.setattr(bench, "_synthetic_rows", lambda n: [])
    rows = bench.run(argparse.Namespace(quick=True, repeat=1, cornell=str(tmp_path / "none"), synth_scenes=1))
    assert [r["name"] for r in rows] == ["features planning", "sbconvnet planning"]
    assert all("masks drawn with OpenCV: no Cornell root at" in r["note"] for r in rows)


def test_cloud_mode_writes_the_planner_dict(tmp_path, monkeypatch):
    import dataclasses

    import toolkit.planners as planners_mod

    @dataclasses.dataclass(frozen=True)
    class CloudConfig:
        voxel_m: float = 0.005

    class FakeCloudPlanner:
        name = "fakecloud"
        Config = CloudConfig

        def plan_cloud_file(self, path, config):
            return {"cloud": str(path), "voxel_m": config.voxel_m,
                    "grasps": [{"pose": np.eye(4), "width_m": np.float64(0.04)}]}

    real = planners_mod.get_planner
    monkeypatch.setattr(planners_mod, "get_planner",
                        lambda name: FakeCloudPlanner if name == "fakecloud" else real(name))
    cloud = tmp_path / "obj.pcd"
    cloud.write_text("# fake\n")
    out = tmp_path / "grasps.json"
    rc = main(["plan", "--planner", "fakecloud", "--cloud", str(cloud), "--out", str(out),
               "--set", "voxel_m=0.01"])
    assert rc == 0
    data = json.loads(out.read_text())
    assert data["voxel_m"] == 0.01 and data["grasps"][0]["pose"][3] == [0.0, 0.0, 0.0, 1.0]
    assert json.loads((tmp_path / "grasps.config.json").read_text())["planner"] == "fakecloud"
    assert main(["plan", "--planner", "fakecloud", "--cloud", str(cloud), "--out", str(out),
                 "--source", "labeller"]) == 2  # no such option on this planner


def test_a_scene_without_a_grasp_names_the_input_error_behind_its_failed_segmentation():
    from toolkit.evaluation import summary_markdown
    from toolkit.planners.base import PlanResult
    from toolkit.planners.run import unplanned_reason

    err = "01/pcd0101d.tiff: not a decodable TIFF"
    failed = PlanResult([], [], reason="segmentation failed and fewer than 3 features", info={"segmentation_error": err})
    assert unplanned_reason(failed) == f"segmentation failed and fewer than 3 features (segmentation: {err})"
    assert unplanned_reason(PlanResult([], [], reason="no object area")) == "no object area"
    md = summary_markdown({"summary": [], "runs": [{"run": "features/labeller", "unplanned": {"no object area": 2}}]})
    assert "features/labeller: 2 scene(s) without a grasp (failures, where they have ground truth): 2 x no object area" in md


def test_a_corrupt_model_file_stops_plan_before_any_scene_and_skips_its_eval_run(synth_root, tmp_path, capsys):
    root = synth_root
    bad = tmp_path / "fake.pt"
    bad.write_bytes(b"garbage\n")
    out = tmp_path / "p.jsonl"
    assert main(["plan", "--planner", "features", "--source", f"model:{bad}", "--data", str(root),
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "fake.pt: not a readable grasp-network or Ultralytics checkpoint" in err and "Traceback" not in err
    from toolkit.commands.plan import journal_path

    assert not out.exists() and not journal_path(out).exists()  # stopped before anything was written
    ev = tmp_path / "ev"
    split = tmp_path / "split.json"
    assert main(["split", str(root), "--kind", "image", "--folds", "2", "--out", str(split)]) == 0
    assert main(["eval", "--planner", "features", "--source", f"features=model:{bad}", "--source",
                 "features=labeller", "--cornell", str(root), "--split", str(split), "--out", str(ev),
                 "--no-progress"]) == 0
    m = json.loads((ev / "metrics.json").read_text())
    assert [s["source"] for s in m["skipped"]] == [f"model:{bad}"] and "fake.pt" in m["skipped"][0]["reason"]
    assert [r["source"] for r in m["runs"]] == ["labeller"]


def test_plan_refuses_a_folder_as_out_and_names_the_split_of_an_empty_selection(synth_root, tmp_path, capsys):
    assert main(["plan", "--planner", "features", "--data", str(synth_root), "--out", str(tmp_path)]) == 2
    assert "a folder" in capsys.readouterr().err
    split = tmp_path / "split.json"
    assert main(["split", str(synth_root), "--kind", "image", "--folds", "2", "--val-fraction", "0",
                 "--out", str(split)]) == 0
    assert json.loads(split.read_text())["folds"][0]["val"] == []
    assert main(["plan", "--planner", "features", "--data", str(synth_root), "--split", str(split), "--fold", "0",
                 "--part", "val", "--out", str(tmp_path / "p.jsonl")]) == 2
    assert f"no scenes selected by {split} fold 0 part val" in capsys.readouterr().err


def test_the_plan_key_changes_with_the_model_file_behind_the_same_path(tmp_path):
    import os

    from toolkit.commands.plan import plan_key
    from toolkit.planners.run import planner_config

    model = tmp_path / "m.onnx"
    model.write_bytes(b"one")
    cfg = planner_config("features", overrides=[f"source=model:{model}"])
    before = plan_key("features", cfg, str(tmp_path), None)
    assert plan_key("features", cfg, str(tmp_path), None) == before
    model.write_bytes(b"two, retrained")
    os.utime(model, ns=(1, 1))
    assert plan_key("features", cfg, str(tmp_path), None) != before  # its journal is not reused
