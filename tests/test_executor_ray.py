"""The Ray executor on a real two-node Ray cluster on 127.0.0.1 (``ray_cluster`` in conftest.py,
started once per session): the same labels and predictions as the local executor, a conversion
through ``--address`` from the CLI, a killed worker losing no scene, resume across executors,
planner models loaded once per worker, and ``grasptk tune`` writing its outputs."""

from __future__ import annotations

import csv
import json
import operator
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml

pytest.importorskip("ray", reason='Ray not installed (pip install "grasptk[ray]")')

from toolkit.executor import RAY_TASK_NAME, ExecutorSpec, ExecutorStats, map_ordered  # noqa: E402
from toolkit.labels.dataset import run_conversion  # noqa: E402


def _tree(out: Path) -> dict[str, bytes]:
    """Every label-dataset file by relative path (data.yaml without its absolute ``path``)."""
    files = {}
    for p in sorted(out.rglob("*")):
        if p.is_file():
            rel = str(p.relative_to(out))
            data = p.read_bytes()
            if rel == "data.yaml":
                d = yaml.safe_load(data)
                d.pop("path")
                data = yaml.safe_dump(d).encode()
            files[rel] = data
    return files


@pytest.fixture(scope="module")
def local_labels(synth_root, tmp_path_factory) -> dict[str, Path]:
    """Reference conversions on the local executor (in this process)."""
    base = tmp_path_factory.mktemp("local_labels")
    return {kind: (run_conversion(kind, synth_root, base / kind, part="split"), base / kind)[1]
            for kind in ("edges", "objects", "grasps")}


@pytest.mark.parametrize("kind", ["edges", "objects", "grasps"])
def test_convert_on_ray_gives_the_same_files(kind, ray_driver, synth_root, local_labels, tmp_path):
    stats = ExecutorStats()
    out = tmp_path / kind
    m = run_conversion(kind, synth_root, out, part="split", executor=ExecutorSpec("ray", address=ray_driver),
                       stats=stats)
    assert m["n_scenes"] > 0 and not m["skipped"]
    assert _tree(out) == _tree(local_labels[kind])  # labels, images, records, manifest: byte for byte
    assert stats.nodes == 2 and stats.n_tasks == m["n_scenes"] and stats.n_errors == 0
    if kind == "edges":
        assert len(stats.node_tasks) == 2, stats.node_tasks  # tasks ran on both nodes
    if kind == "grasps":  # resume works whichever executor wrote the dataset
        again = run_conversion(kind, synth_root, out, part="split")
        assert again["n_resumed"] == m["n_scenes"]
        assert {k: v for k, v in _tree(out).items() if k != "manifest.json"} == \
            {k: v for k, v in _tree(local_labels[kind]).items() if k != "manifest.json"}


def test_plan_on_ray_gives_the_same_predictions_and_loads_the_planner_once_per_worker(ray_driver, synth_root):
    from toolkit.commands.plan import plan_records
    from toolkit.planners.run import planner_config

    ids = sorted(p.name[:7] for p in Path(synth_root).rglob("pcd*r.png"))[:10]
    cfg = planner_config("features")

    def strip(records):
        return [json.dumps({k: v for k, v in r.items() if k != "timing_ms"}, sort_keys=True) for r in records]

    local = plan_records("features", str(synth_root), ids, cfg)
    stats = ExecutorStats()
    from toolkit.planners.run import plan_scenes

    plans = plan_scenes("features", synth_root, ids, cfg, progress=False, stats=stats,
                        executor=ExecutorSpec("ray", address=ray_driver))
    from toolkit.predictions import jsonable

    remote = [jsonable(plans[i].to_record(i, None)) for i in ids]
    assert strip(remote) == strip(local)
    assert all("total" in r["timing_ms"] for r in remote)
    built = stats.loads["('planner', 'features')"]
    assert 1 <= built <= len(stats.pids) < len(ids)  # once per worker process, not once per scene


def test_eval_planner_on_ray_writes_the_same_predictions_and_scores(ray_driver, synth_root, tmp_path):
    from toolkit.cli import main

    def run(out, *extra):
        assert main(["eval", "--planner", "features,sbconvnet", "--cornell", str(synth_root), "--folds", "0",
                     "--no-progress", "--out", str(out), *extra]) == 0
        preds = {p.relative_to(out): [json.dumps({k: v for k, v in json.loads(ln).items() if k != "timing_ms"})
                                      for ln in p.read_text().splitlines()]
                 for p in sorted((out / "predictions").rglob("*.jsonl"))}
        summary = [{k: v for k, v in r.items() if "ms" not in k} for r in json.loads((out / "metrics.json").read_text())["summary"]]
        return preds, summary

    local = run(tmp_path / "local")
    remote = run(tmp_path / "ray", "--executor", "ray", "--address", ray_driver)
    assert len(local[0]) == 2 and remote == local


def test_a_raising_ray_task_is_that_items_error(ray_driver):
    got = list(map_ordered(operator.truediv, [2, 0, 4], shared=8, spec=ExecutorSpec("ray", address=ray_driver),
                           on_error=lambda item, reason: reason))
    assert got[0] == 4.0 and got[2] == 2.0 and got[1].startswith("ZeroDivisionError")


def test_cli_converts_through_address_on_two_nodes(ray_cluster, synth_root, local_labels, tmp_path):
    out = tmp_path / "grasps"
    res = subprocess.run([sys.executable, "-m", "toolkit", "convert", "grasps", "--cornell", str(synth_root),
                          "--out", str(out), "--executor", "ray", "--address", ray_cluster],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert f"executor: ray ({ray_cluster}): 2 node(s), 2 CPU(s)" in res.stdout
    assert _tree(out) == _tree(local_labels["grasps"])


def _busy_ray_workers() -> list[int]:
    """Pids of this machine's Ray worker processes running a grasptk task (titled ``ray::grasptk_task``)."""
    pids = []
    for proc in Path("/proc").iterdir():
        if proc.name.isdigit():
            try:
                if (proc / "cmdline").read_bytes().startswith(f"ray::{RAY_TASK_NAME}".encode()):
                    pids.append(int(proc.name))
            except OSError:
                continue
    return pids


def test_a_killed_ray_worker_loses_no_scene(ray_driver, synth_root, local_labels, tmp_path):
    out = tmp_path / "edges"
    killed: list[int] = []
    stop = threading.Event()

    def killer():  # SIGKILL one busy worker once the run is under way
        while not stop.is_set() and not killed:
            if list((out / ".records").glob("*.json")):
                for pid in _busy_ray_workers():
                    os.kill(pid, signal.SIGKILL)
                    killed.append(pid)
                    break
            time.sleep(0.002)

    stats = ExecutorStats()
    thread = threading.Thread(target=killer, daemon=True)
    thread.start()
    try:
        m = run_conversion("edges", synth_root, out, part="split", overlays=True, stats=stats,
                           executor=ExecutorSpec("ray", address=ray_driver))
    finally:
        stop.set()
        thread.join(timeout=10)
    assert killed, "no busy Ray worker was found to kill"
    assert stats.n_worker_deaths >= 1 and stats.n_errors == 0
    assert not m["skipped"] and m["n_scenes"] == json.loads((local_labels["edges"] / "manifest.json").read_text())["n_scenes"]
    labels = {k: v for k, v in _tree(out).items() if k.startswith(("labels/", ".records/"))}
    assert labels == {k: v for k, v in _tree(local_labels["edges"]).items() if k.startswith(("labels/", ".records/"))}
    assert not list(out.rglob("*.tmp"))


@pytest.mark.slow
def test_tune_runs_two_trials_and_writes_a_trainable_best_config(ray_cluster, tmp_path):
    from helpers_yolo import make_yolo_dataset, tiny_config

    from toolkit.train import resolve_config

    data = make_yolo_dataset(tmp_path / "ds", "obb", n_train=4, n_val=2)
    cfg_file = tmp_path / "tiny.yaml"
    cfg_file.write_text(yaml.safe_dump(tiny_config(data, tmp_path / "training", "tiny", epochs=1, batch=2)))
    space = tmp_path / "space.yaml"
    space.write_text("lr0: {loguniform: [1.0e-4, 1.0e-2]}\ndegrees: {choice: [0.0, 90.0]}\n")
    res = subprocess.run([sys.executable, "-m", "toolkit", "tune", str(cfg_file), "--space", str(space),
                          "--samples", "2", "--grace-period", "1", "--address", ray_cluster],
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    tune_dir = tmp_path / "training" / "tiny" / "tune"
    rows = list(csv.DictReader((tune_dir / "trials.csv").open()))
    assert len(rows) == 2 and all(r["status"] == "done" and r["epochs"] == "1" for r in rows)
    assert all((tune_dir / r["run"] / "weights" / "last.pt").is_file() for r in rows)
    summary = json.loads((tune_dir / "summary.json").read_text())
    assert summary["n_trials"] == 2 and summary["best_trial"] in {r["trial"] for r in rows}
    best = yaml.safe_load((tune_dir / "best.yaml").read_text())
    chosen = next(r for r in rows if r["trial"] == summary["best_trial"])
    assert best["lr0"] == pytest.approx(float(chosen["lr0"])) and best["augment"]["degrees"] == float(chosen["degrees"])
    resolved = resolve_config(best, "best.yaml")
    assert resolved["name"] == "tiny-tuned" and resolved["data"] == str(data.resolve())
    for f in ("config.yaml", "space.yaml", "data.yaml"):
        assert (tune_dir / f).is_file()
