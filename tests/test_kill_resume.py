"""Nothing is lost when a batch command is killed outright: ``synth``, ``convert`` and ``plan`` with
``--workers 2`` are SIGKILLed at several points, started again, and end with the same bytes as one
uninterrupted run; the killed parent's workers exit with it, and no temporary file is left."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from toolkit.data import open_dataset

N_SCENES = 8
SEED = 11


def _tree(root: Path, skip: tuple[str, ...] = ()) -> dict[str, bytes]:
    """Every file under ``root`` (hidden ones too) -> its bytes."""
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file() and p.name not in skip}


def _children(pid: int) -> list[int]:
    """Direct child processes of ``pid`` (Linux /proc)."""
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(d.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _cli(args: list[str]) -> list[str]:
    return [sys.executable, "-m", "toolkit", *args]


def _kill_when(args: list[str], progress: Callable[[], int], at: int, timeout_s: float = 180.0) -> bool:
    """Start the command, SIGKILL it once ``progress() >= at``; check its workers die with it.

    Returns:
        True when it was killed, False when it finished first.
    """
    proc = subprocess.Popen(_cli(args), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + timeout_s
        workers: set[int] = set()
        while time.monotonic() < deadline and proc.poll() is None and progress() < at:
            workers.update(_children(proc.pid))
            time.sleep(0.01)
        if proc.poll() is not None:
            assert proc.returncode == 0, proc.stderr.read()
            return False
        workers.update(_children(proc.pid))
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stderr.close()
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and any(_alive(w) for w in workers):
        time.sleep(0.05)
    assert not [w for w in workers if _alive(w)], "workers outlived their killed parent"
    return True


def _finish(args: list[str]) -> subprocess.CompletedProcess:
    done = subprocess.run(_cli(args), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return done


def _no_temporaries(root: Path) -> None:
    assert not [p for p in root.rglob("*") if p.name.endswith(".tmp")]


def _count(folder: Path, pattern: str) -> Callable[[], int]:
    return lambda: len(list(folder.glob(pattern))) if folder.is_dir() else 0


@pytest.fixture(scope="module")
def reference_set(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("kill") / "reference"
    _finish(["synth", "--out", str(out), "--scenes", str(N_SCENES), "--seed", str(SEED), "--workers", "2"])
    return out


def test_synth_killed_three_times_resumes_byte_identical(reference_set, tmp_path):
    out = tmp_path / "killed"
    args = ["synth", "--out", str(out), "--scenes", str(N_SCENES), "--seed", str(SEED), "--workers", "2"]
    records = _count(out / ".synth-records", "*.json")
    assert _kill_when(args, records, 1), "the first kill came too late to test anything"
    assert 0 < records() < N_SCENES and not (out / "synth.json").exists()
    for at in (N_SCENES // 2, N_SCENES - 1):  # later kills may come after the last scene: a race
        _kill_when(args, records, at)
    done = _finish(args)
    assert "resuming" in done.stderr
    _no_temporaries(out)
    assert _tree(out) == _tree(reference_set)
    again = _finish(args)  # a finished set asked for again is reused, not rendered anew
    assert f"{N_SCENES} of {N_SCENES} scenes already written" in again.stderr
    assert _tree(out) == _tree(reference_set)


def test_convert_killed_three_times_resumes_byte_identical(reference_set, tmp_path):
    common = ["convert", "edges", "--data", str(reference_set), "--part", "all", "--overlays", "--workers", "2"]
    out = tmp_path / "labels"  # both runs write here (data.yaml holds the absolute path)
    _finish(common + ["--out", str(out)])
    out.rename(tmp_path / "reference")
    records = _count(out / ".records", "*.json")
    assert _kill_when(common + ["--out", str(out)], records, 1)
    for at in (N_SCENES // 2, N_SCENES - 1):
        _kill_when(common + ["--out", str(out)], records, at)
    _finish(common + ["--out", str(out)])
    _no_temporaries(out)
    assert _tree(out, skip=("manifest.json",)) == _tree(tmp_path / "reference", skip=("manifest.json",))
    got, want = (json.loads((d / "manifest.json").read_text()) for d in (out, tmp_path / "reference"))
    assert got.pop("n_resumed") > 0 and want.pop("n_resumed") == 0
    assert json.dumps(got) == json.dumps(want)  # the same manifest but for the count of resumed scenes


def test_plan_killed_three_times_resumes_byte_identical(reference_set, tmp_path):
    common = ["plan", "--planner", "features", "--data", str(reference_set), "--workers", "2", "--no-timing"]
    _finish(common + ["--out", str(tmp_path / "ref" / "p.jsonl")])
    out = tmp_path / "killed" / "p.jsonl"
    journal = out.with_name(".p.jsonl.partial.jsonl")

    def lines() -> int:
        try:
            return journal.read_text().count("\n") - 1
        except OSError:
            return 0

    assert _kill_when(common + ["--out", str(out)], lines, 1)
    assert not out.exists()  # nothing half-written: the predictions appear when every scene is done
    last_killed = [_kill_when(common + ["--out", str(out)], lines, at) for at in (N_SCENES // 2, N_SCENES - 1)][-1]
    # a kill that lands after the last scene (the predictions already renamed into place, the
    # process not yet gone) leaves nothing to resume
    finished_before_kill = out.exists() and not journal.exists()
    done = _finish(common + ["--out", str(out)])
    assert "resuming" in done.stderr or not last_killed or finished_before_kill
    assert out.read_bytes() == (tmp_path / "ref" / "p.jsonl").read_bytes()
    assert out.with_name("p.config.json").read_bytes() == (tmp_path / "ref" / "p.config.json").read_bytes()
    assert not journal.exists()
    _no_temporaries(out.parent)


def test_plan_resume_keeps_journaled_records_with_their_timings(reference_set, tmp_path):
    """With timings (the default) the records of scenes finished before the stop are kept byte for
    byte; a journal of another config, or --overwrite, is not used; a finished run is not reused."""
    from toolkit.commands.plan import journal_path, plan_key
    from toolkit.planners.run import planner_config

    out = tmp_path / "p.jsonl"
    common = ["plan", "--planner", "features", "--data", str(reference_set), "--out", str(out), "--limit", "4"]
    _finish(common)
    lines = out.read_text().splitlines()
    assert "already planned" not in _finish(common).stderr  # finished: planned again
    header = json.dumps({"plan_key": plan_key("features", planner_config("features"), str(reference_set), None)})
    ds = open_dataset(reference_set)

    def journaled(line: str) -> str:  # a journal line: the record with its inputs' digest
        rec = json.loads(line)
        return json.dumps({**rec, "_inputs": ds.scene(rec["image"]).inputs_digest()})

    journal_path(out).write_text(header + "\n" + journaled(lines[0]) + "\n" + journaled(lines[1]) + "\n"
                                 + lines[2][:40])  # torn last line
    resumed = _finish(common)
    assert "2 of 4 scene(s) already planned" in resumed.stderr
    assert out.read_text().splitlines()[:2] == lines[:2]  # kept byte for byte, timings included
    assert not journal_path(out).exists()
    journal_path(out).write_text(header + "\n" + journaled(lines[0]) + "\n")
    assert "already planned" not in _finish(common + ["--set", "max_grasps=2"]).stderr
    journal_path(out).write_text(header + "\n" + journaled(lines[0]) + "\n")
    assert "already planned" not in _finish(common + ["--overwrite"]).stderr
    journal_path(out).write_text(header + "\n" + lines[0] + "\n")  # a line without its inputs' digest
    assert "already planned" not in _finish(common).stderr


def test_plan_and_convert_do_again_a_scene_whose_input_files_changed(reference_set, tmp_path):
    """A stopped run resumes only the scenes whose files are as they were: an edited label file
    or another root's scene is planned (converted) again, not taken from the earlier run."""
    from toolkit.commands.plan import journal_path, plan_key
    from toolkit.planners.run import planner_config

    root = tmp_path / "root"
    shutil.copytree(reference_set, root)
    ds = open_dataset(root)
    ids = ds.ids[:3]
    out = tmp_path / "p.jsonl"
    common = ["plan", "--planner", "features", "--data", str(root), "--out", str(out), "--limit", "3"]
    _finish(common)
    lines = out.read_text().splitlines()
    header = json.dumps({"plan_key": plan_key("features", planner_config("features"), str(root), None)})
    journal = [json.dumps({**json.loads(ln), "_inputs": ds.scene(i).inputs_digest()}) for ln, i in zip(lines, ids)]
    cpos = ds.scene(ids[0]).files.cpos
    cpos.write_text("\n".join(cpos.read_text().splitlines()[:4]) + "\n")  # one rectangle left
    journal_path(out).write_text("\n".join([header, *journal[:2]]) + "\n")
    assert "1 of 3 scene(s) already planned" in _finish(common).stderr  # ids[0] is planned again

    conv = ["convert", "grasps", "--data", str(root), "--out", str(tmp_path / "g"), "--part", "all", "--no-progress"]
    _finish(conv)
    label = tmp_path / "g" / "labels" / "train" / f"{ids[1]}.txt"
    n_before = len(label.read_text().splitlines())
    cpos = ds.scene(ids[1]).files.cpos
    cpos.write_text("\n".join(cpos.read_text().splitlines()[:4]) + "\n")
    again = _finish(conv)
    assert len(label.read_text().splitlines()) == 1 < n_before  # converted again from the edit
    manifest = json.loads((tmp_path / "g" / "manifest.json").read_text())
    assert manifest["n_resumed"] == len(ds.ids) - 1, again.stdout
    # the same folder converted from another root (a copy): every scene is done again
    other = tmp_path / "other"
    shutil.copytree(root, other)
    _finish(["convert", "grasps", "--data", str(other), "--out", str(tmp_path / "g"), "--part", "all", "--no-progress"])
    assert json.loads((tmp_path / "g" / "manifest.json").read_text())["n_resumed"] == 0

