"""scripts/planning_speed_ab.py: two checkouts' workers answer for the same scenes."""

from __future__ import annotations

import re
import subprocess
import sys

from helpers_scripts import REPO


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(REPO / "scripts" / "planning_speed_ab.py"), *args],
                          cwd=REPO, capture_output=True, text=True, timeout=300,
                          env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"})


def test_a_checkout_against_itself_times_every_scene_of_both(synth_root):
    r = _run(str(REPO), "--rounds", "1", "--cornell", str(synth_root))
    assert r.returncode == 0, r.stderr
    times = [float(v) for v in re.findall(r": ([0-9.]+) ms", r.stdout)]
    assert len(times) == 2 and all(t > 0 for t in times)
    assert re.search(r"ratio: [0-9.]+", r.stdout)
    assert re.search(r"median over \d+ scenes", r.stdout)


def test_a_missing_scene_root_is_named(tmp_path):
    r = _run(str(REPO), "--cornell", str(tmp_path / "nowhere"))
    assert r.returncode != 0 and "nowhere" in r.stderr
