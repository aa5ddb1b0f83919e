"""Planner evaluation over folds (`grasptk eval --planner`), with an oracle planner of known accuracy."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import pytest

from toolkit.cli import main
from toolkit.geometry import Grasp2D
from toolkit.planners import PLANNERS
from toolkit.planners.base import PlanResult


@dataclass(frozen=True)
class OracleConfig:
    shift_px: float = 150.0
    rotate_deg: float = 0.0
    source: str = "oracle"


class OraclePlanner:
    """Returns the first ground-truth rectangle for odd image numbers, a shifted one for even."""

    name = "oracle"
    Config = OracleConfig

    def plan_scene(self, scene, config):
        g = scene.positives()[0]
        if int(scene.id[3:]) % 2 == 0:
            g = Grasp2D(g.x + config.shift_px, g.y, g.angle_rad + math.radians(config.rotate_deg), g.width, g.height)
            extra = {"branch": "shifted"}
        else:
            extra = {"branch": "exact"}
        if scene.id == "pcd0105":
            raise RuntimeError("boom")  # one failing scene must not stop the run
        return PlanResult([g], [extra], timing_ms={"planning": 1.0})


@pytest.fixture
def oracle(monkeypatch):
    monkeypatch.setitem(PLANNERS, "oracle", f"{__name__}:OraclePlanner")


def expected_success(image_id: str) -> bool:
    return int(image_id[3:]) % 2 == 1 and image_id != "pcd0105"


def test_eval_planner_over_all_folds(cornell_sample, tmp_path, oracle, capsys):
    split = tmp_path / "split.json"
    assert main(["split", str(cornell_sample), "--kind", "image", "--folds", "5", "--seed", "1", "--out", str(split)]) == 0
    out = tmp_path / "ev"
    code = main(["eval", "--planner", "oracle", "--source", "oracle=model:/nonexistent/model.onnx",
                 "--source", "oracle=oracle", "--cornell", str(cornell_sample), "--split", str(split),
                 "--folds", "all", "--iou", "both", "--out", str(out), "--no-progress"])
    assert code == 0
    m = json.loads((out / "metrics.json").read_text())
    # the model-backed run is skipped with its reason, not dropped
    assert m["skipped"] and "model not found" in m["skipped"][0]["reason"]
    run = m["runs"][0]
    assert run["run"] == "oracle/oracle"
    ids = sorted(m["per_image"])
    assert len(ids) == 30
    assert m["accuracy"] == pytest.approx(sum(expected_success(i) for i in ids) / 30)
    for i in ids:
        assert m["per_image"][i] == expected_success(i)
    exact = run["modes"]["full/exact"]
    assert set(exact["folds"]) == {"0", "1", "2", "3", "4"}
    accs = [f["accuracy"] for f in exact["folds"].values()]
    assert exact["accuracy_mean"] == pytest.approx(sum(accs) / 5)
    assert exact["accuracy_std"] > 0
    assert "full/raster" in run["modes"]
    assert exact["per_branch"]["exact"]["accuracy"] == 1.0
    assert exact["per_branch"]["shifted"]["accuracy"] == 0.0
    assert run["latency"]["planning"]["median_ms"] == pytest.approx(1.0)
    assert any("boom" in r for r in run["unplanned"])
    # per-image verdicts agree with re-scoring the saved predictions
    from toolkit.evaluation import rescore_predictions_file
    from toolkit.metrics import MetricConfig

    for f in exact["folds"].values():
        ids_k = sorted(f["per_image"])
        assert rescore_predictions_file(f["predictions_file"], cornell_sample, ids_k, MetricConfig()) == f["per_image"]
    assert (out / "summary.md").read_text().count("| oracle |") == 2
    row = next(r for r in m["summary"] if r["protocol"] == "full" and r["iou"] == "exact")
    assert row["pooled"] == pytest.approx(sum(expected_success(i) for i in ids) / 30)  # all images together
    assert row["accuracy"] == pytest.approx(exact["accuracy_mean"])
    html = (out / "report.html").read_text()
    assert "Skipped runs" in html and "data:image/png;base64" in html
    printed = capsys.readouterr().out
    assert "skipped oracle/model:" in printed


def test_eval_planner_errors(cornell_sample, tmp_path, oracle, capsys):
    assert main(["eval", "--planner", "nosuch", "--cornell", str(cornell_sample), "--out", str(tmp_path / "o")]) == 2
    assert "unknown planner" in capsys.readouterr().err
    assert main(["eval", "--planner", "oracle", "--source", "x=y", "--cornell", str(cornell_sample),
                 "--out", str(tmp_path / "o")]) == 2
    assert main(["eval", "--planner", "oracle", "--folds", "9", "--cornell", str(cornell_sample),
                 "--out", str(tmp_path / "o")]) == 2


def test_branch_rates_count_fallback_grasps_apart():
    from types import SimpleNamespace

    from toolkit.evaluation import branch_rates

    g = Grasp2D(10, 10, 20, 10, 0.0, score=1.0)
    plans = {"a": PlanResult([g], [{"branch": "parallel_edges"}]),
             "b": PlanResult([g], [{"branch": "parallel_edges", "fallback": "labeller"}]),
             "c": PlanResult([g], [{"branch": "parallel_edges", "fallback": "labeller"}]),
             "d": PlanResult([], [], reason="nothing")}
    verdicts = {k: SimpleNamespace(success=k != "c") for k in plans}
    assert branch_rates(plans, verdicts) == {
        "parallel_edges": {"images": 1, "accuracy": 1.0},
        "parallel_edges (fallback: labeller)": {"images": 2, "accuracy": 0.5}}


def test_eval_planner_metric_thresholds_from_the_command_line(cornell_sample, tmp_path, oracle):
    """A 3 px shift keeps IoU well above 0.25 but below 0.95: --iou-threshold decides, and
    metrics.json / summary.md state the thresholds used."""
    split = tmp_path / "split.json"
    assert main(["split", str(cornell_sample), "--kind", "image", "--folds", "2", "--seed", "1", "--out", str(split)]) == 0

    def run(name, *extra, oracle=("shift_px=3",)):
        out = tmp_path / name
        sets = [a for o in oracle for a in ("--set", o)]
        assert main(["eval", "--planner", "oracle", "--cornell", str(cornell_sample), "--split", str(split),
                     "--folds", "0", *sets, "--out", str(out), "--no-progress", *extra]) == 0
        return json.loads((out / "metrics.json").read_text()), (out / "summary.md").read_text()

    loose, _ = run("loose")
    strict, summary = run("strict", "--iou-threshold", "0.95", "--angle-threshold", "10")
    ids = sorted(loose["per_image"])
    assert all(loose["per_image"][i] == (i != "pcd0105") for i in ids)
    assert all(strict["per_image"][i] == expected_success(i) for i in ids)
    assert (loose["iou_threshold"], loose["angle_threshold_deg"]) == (0.25, 30.0)
    assert (strict["iou_threshold"], strict["angle_threshold_deg"]) == (0.95, 10.0)
    assert strict["runs"][0]["modes"]["full/exact"]["iou_threshold"] == 0.95
    assert "IoU > 0.95, angle <= 10 deg" in summary
    # a 15 degree turn (no shift) passes at 30 degrees and fails at 10
    turned = {deg: run(f"turned{deg}", "--angle-threshold", str(deg), oracle=("shift_px=0", "rotate_deg=15"))[0]
              for deg in (30, 10)}
    even = [i for i in ids if int(i[3:]) % 2 == 0]
    assert all(turned[30]["per_image"][i] == (i != "pcd0105") for i in ids)
    assert all(turned[10]["per_image"][i] for i in ids if expected_success(i))
    # (an even scene may hold another labelled rectangle within 10 degrees of the turned one)
    assert sum(turned[10]["per_image"][i] for i in even) <= len(even) // 4


def test_eval_metric_threshold_out_of_range_exits_2_before_planning(cornell_sample, tmp_path, oracle, capsys):
    assert main(["eval", "--planner", "oracle", "--cornell", str(cornell_sample), "--iou-threshold", "1.5",
                 "--out", str(tmp_path / "o")]) == 2
    assert "iou_threshold" in capsys.readouterr().err
    assert not (tmp_path / "o" / "metrics.json").exists()
