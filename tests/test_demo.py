"""Smoke test of `grasptk demo --quick` (what `make demo` runs, without training)."""

from __future__ import annotations

import json

import pytest

from toolkit.cli import main


@pytest.mark.slow
def test_demo_quick_end_to_end(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--quick", "--out", str(out), "--scenes", "24", "--workers", "2"]) == 0
    printed = capsys.readouterr().out
    m = json.loads((out / "report" / "metrics.json").read_text())
    planners = {r["planner"] for r in m["runs"]}
    assert planners == {"features", "sbconvnet", "primitives", "cutting_plane"}
    assert m["n_images"] == 24 and 0.0 <= m["accuracy"] <= 1.0
    for run in m["runs"]:
        assert len(run["modes"]["full/exact"]["folds"]) == 3
    html = (out / "report" / "report.html").read_text()
    assert html.count("data:image/jpeg;base64") >= 8 and "data:image/png;base64" in html
    assert (out / "report" / "summary.md").read_text().count("| full | exact |") == 4
    for kind in ("edges", "objects", "grasps"):
        assert (out / "datasets" / kind / "data.yaml").is_file()
    assert "report:" in printed and "training" in printed
    # the per-image verdicts of every fold agree with re-scoring its saved predictions file
    from toolkit.evaluation import rescore_predictions_file
    from toolkit.metrics import MetricConfig

    for run in m["runs"]:
        for fold in run["modes"]["full/exact"]["folds"].values():
            ids = sorted(fold["per_image"])
            assert rescore_predictions_file(fold["predictions_file"], out / "scenes", ids, MetricConfig()) == fold["per_image"]


def test_demo_takes_a_split_file_and_checks_it(synth_root, tmp_path, capsys):
    from toolkit.cli import main
    from toolkit.cornell.splits import make_image_split, save_split
    from toolkit.data import open_dataset

    split = make_image_split(open_dataset(synth_root), folds=3, seed=4)
    path = tmp_path / "mine.json"
    save_split(split, path)
    assert main(["demo", "--data", str(synth_root), "--split", str(path), "--fold", "3", "--no-train",
                 "--out", str(tmp_path / "d")]) == 2
    assert "folds 0..2" in capsys.readouterr().err
    other = make_image_split(["pcd0100", "pcd9999", "pcd0101"], folds=3, seed=0)
    save_split(other, tmp_path / "other.json")
    assert main(["demo", "--data", str(synth_root), "--split", str(tmp_path / "other.json"), "--no-train",
                 "--out", str(tmp_path / "d2")]) == 2
    assert "pcd9999" in capsys.readouterr().err
