"""The executor seam, local side (no Ray needed): ordered streaming results, a raising task as that
item's error, a killed worker retried then reported, the per-worker cache, Ctrl-C on convert
leaving a resumable manifest, and the one-line install hint when Ray is missing."""

from __future__ import annotations

import json
import operator
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from toolkit.errors import UserError
from toolkit.executor import (
    DEFAULT_MAX_RETRIES,
    ExecutorSpec,
    ExecutorStats,
    describe_exception,
    map_ordered,
    worker_cache,
)

REPO = Path(__file__).resolve().parents[1]


def _reason(item, reason):
    return ("error", item, reason)


def _slow_square(delay_s: float, x: int) -> int:
    time.sleep(delay_s * (x % 3))  # finish out of order
    return x * x


def test_results_come_in_item_order_whatever_finishes_first():
    stats = ExecutorStats()
    got = list(map_ordered(_slow_square, range(9), shared=0.02, spec=ExecutorSpec("local", 2), stats=stats))
    assert got == [x * x for x in range(9)]
    assert stats.n_tasks == 9 and sum(stats.pids.values()) == 9 and len(stats.pids) == 2
    assert os.getpid() not in stats.pids  # ran in the pool


def test_results_stream_before_the_batch_ends():
    it = map_ordered(_slow_square, [0, 1, 2, 3], shared=0.0, spec=ExecutorSpec("local", 1))
    assert next(it) == 0  # the first result is there without running the rest
    assert list(it) == [1, 4, 9]


@pytest.mark.parametrize("workers", [1, 2])
def test_a_raising_task_is_that_items_error(workers):
    stats = ExecutorStats()
    got = list(map_ordered(operator.truediv, [2, 0, 4], shared=8, spec=ExecutorSpec("local", workers),
                           on_error=_reason, stats=stats))
    assert got[0] == 4.0 and got[2] == 2.0
    assert got[1][:2] == ("error", 0) and got[1][2].startswith("ZeroDivisionError: division by zero")
    assert stats.n_errors == 1


def test_without_on_error_a_failure_stops_the_batch():
    with pytest.raises(RuntimeError, match="ZeroDivisionError"):
        list(map_ordered(operator.truediv, [1, 0], shared=1, spec=ExecutorSpec("local", 1)))


def test_describe_exception_names_type_message_and_line():
    try:
        {}["k"]
    except KeyError as exc:
        text = describe_exception(exc)
    assert text.startswith("KeyError: 'k' (at test_executor.py:")


def _die_once(marker_dir: str, item: int) -> int:
    """Kill this worker process (SIGKILL) the first time item 3 runs; item 5 always."""
    marker = Path(marker_dir) / f"{item}.ran"
    if item == 5 or (item == 3 and not marker.exists()):
        marker.touch()
        os.kill(os.getpid(), signal.SIGKILL)
    return item


def test_a_killed_local_worker_is_retried_then_reported(tmp_path):
    stats = ExecutorStats()
    spec = ExecutorSpec("local", 2, max_retries=DEFAULT_MAX_RETRIES)
    got = list(map_ordered(_die_once, range(8), shared=str(tmp_path), spec=spec, on_error=_reason,
                           start_method="fork", stats=stats))
    assert [g for i, g in enumerate(got) if i != 5] == [0, 1, 2, 3, 4, 6, 7]  # item 3 retried: not lost
    assert got[5][:2] == ("error", 5) and got[5][2].startswith("worker died")
    assert f"tried {DEFAULT_MAX_RETRIES + 1} time(s)" in got[5][2]
    assert stats.n_errors == 1 and stats.n_worker_deaths >= DEFAULT_MAX_RETRIES + 2


def _cached_pid(key: str, item: int) -> int:
    worker_cache(key, lambda: object())
    return os.getpid()


def test_worker_cache_builds_once_per_worker_process():
    stats = ExecutorStats()
    pids = list(map_ordered(_cached_pid, range(12), shared="model", spec=ExecutorSpec("local", 2), stats=stats))
    assert stats.loads == {"'model'": len(set(pids))} and len(set(pids)) <= 2


def test_spec_errors_are_one_line():
    with pytest.raises(UserError, match="unknown executor 'dask'"):
        ExecutorSpec("dask")
    with pytest.raises(UserError, match="--address needs --executor ray"):
        ExecutorSpec("local", address="auto")
    with pytest.raises(UserError, match="--workers must be >= 1"):
        ExecutorSpec("local", 0)


@pytest.mark.parametrize("executor", ["local", "ray"])
def test_ctrl_c_leaves_a_resumable_manifest(executor, synth_root, tmp_path, request):
    out = tmp_path / "edges"
    cmd = [sys.executable, "-m", "toolkit", "convert", "edges", "--cornell", str(synth_root), "--out", str(out),
           "--part", "all", "--overlays"]
    if executor == "ray":  # the session's two-node cluster on 127.0.0.1
        cmd += ["--executor", "ray", "--address", request.getfixturevalue("ray_cluster")]
    proc = subprocess.Popen(cmd + ["--workers", "2"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and len(list((out / ".records").glob("*.json"))) < 2:
            time.sleep(0.01)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, err
    manifest = json.loads((out / "manifest.json").read_text())
    n_total = len(list(Path(synth_root).rglob("pcd*r.png")))
    assert manifest["interrupted"] is True and manifest["n_scenes"] < n_total
    assert manifest["n_scenes"] + manifest["n_pending"] == n_total  # lists the scenes finished in order
    finished = len(list((out / ".records").glob("*.json")))  # and some out of order, on record
    assert finished >= max(2, manifest["n_scenes"])
    assert not list(out.rglob("*.tmp")), "a half-written file was left"
    again = subprocess.run(cmd[:cmd.index("--overlays")] + ["--overlays"], capture_output=True, text=True,
                           timeout=300)  # the local executor, in process, resumes whatever wrote it
    assert again.returncode == 0, again.stderr
    done = json.loads((out / "manifest.json").read_text())
    assert "interrupted" not in done and done["n_scenes"] == n_total
    assert done["n_resumed"] == finished  # nothing finished before Ctrl-C is done again


_NO_RAY = textwrap.dedent("""
    import sys

    class Block:
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] == "ray":
                raise ImportError(f"blocked: {name}")
            return None

    sys.meta_path.insert(0, Block())
    from toolkit.cli import main

    sys.exit(main(sys.argv[1:]))
""")


@pytest.mark.parametrize("command", ["convert", "tune"])
def test_without_ray_the_ray_executor_says_how_to_install(command, tmp_path):
    argv = (["convert", "grasps", "--cornell", str(tmp_path), "--out", str(tmp_path / "o"), "--executor", "ray"]
            if command == "convert" else ["tune", str(tmp_path / "c.yaml"), "--space", str(tmp_path / "s.yaml")])
    res = subprocess.run([sys.executable, "-c", _NO_RAY, *argv], capture_output=True, text=True, timeout=120,
                         env=dict(os.environ, PYTHONPATH=str(REPO)))
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and 'pip install "grasptk[ray]"' in lines[0], res.stderr


def test_tune_space_files_are_checked(tmp_path):
    from toolkit.tune import best_config, load_space

    shipped = load_space(REPO / "configs" / "tune" / "obb-space.yaml")
    assert shipped["lr0"] == {"loguniform": [1.0e-4, 2.0e-2]}
    bad = tmp_path / "space.yaml"
    for text, match in (("lr: {uniform: [0.1, 0.2]}\n", r"space.yaml: unknown key 'lr'; did you mean .*lr0"),
                        ("lr0: {gauss: [0.1, 0.2]}\n", "expected one of uniform"),
                        ("lr0: {uniform: [0.3, 0.2]}\n", "lo < hi"),
                        ("lr0: {loguniform: [0.0, 0.2]}\n", "0 < lo"),
                        ("lr0: {uniform: [0.1]}\n", "takes a list of 2")):
        bad.write_text(text)
        with pytest.raises(UserError, match=match):
            load_space(bad)
    # tuned augmentation keys go under augment: unless the base has them at the top level
    base = {"task": "obb", "data": "d.yaml", "degrees": 5.0, "augment": {"mosaic": 0.0}}
    out = best_config(base, {"degrees": 90.0, "scale": 0.3, "lr0": 0.01}, "run-tuned")
    assert out == {"task": "obb", "data": "d.yaml", "degrees": 90.0, "augment": {"mosaic": 0.0, "scale": 0.3},
                   "lr0": 0.01, "name": "run-tuned"}
    assert base["augment"] == {"mosaic": 0.0}  # not mutated


@pytest.mark.slow
def test_bench_executor_quick_run(tmp_path):
    pytest.importorskip("ray", reason='Ray not installed (pip install "grasptk[ray]")')
    from toolkit.executor import loopback_ray_env

    out = tmp_path / "executor.json"
    res = subprocess.run([sys.executable, "-m", "toolkit", "bench", "executor", "--quick", "--out", str(out)],
                         capture_output=True, text=True, timeout=600, env=dict(os.environ, **loopback_ray_env()))
    assert res.returncode == 0, res.stderr[-2000:]
    rows = json.loads(out.read_text())["rows"]
    runs = {(r["executor"], r["workers"], r["run"]) for r in rows if r["name"] == "convert_edges_10"}
    assert runs == {("local", 1, "-"), ("local", 2, "-"), ("ray", 1, "cold"), ("ray", 1, "warm"),
                    ("ray", 2, "cold"), ("ray", 2, "warm")}
    assert all(r["scenes_per_s"] > 0 for r in rows if r["name"] == "convert_edges_10")
    assert {r["executor"] for r in rows if r["name"] == "per_task_overhead"} == {"local", "ray"}
