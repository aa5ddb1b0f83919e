"""``grasptk bench synth``: generate 100 synthetic scenes with 2 worker processes (target <= 20 s).

Besides the wall time the row reports the CPU seconds the run used (this process and its
workers, from ``getrusage``) and ``cpu_s / workers``, the wall time the run would take with two
otherwise idle cores: on a shared machine the wall time mostly measures the other load.
"""

from __future__ import annotations

import resource
import shutil
import tempfile
import time
from pathlib import Path

HELP = "synthetic scene generation: 100 scenes, 2 workers, wall time (target <= 20 s on 2 cores)"

TARGET_S = 20.0


def _cpu_s() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def run(args) -> list[dict]:
    from toolkit.synth import generate_dataset

    n = 10 if getattr(args, "quick", False) else 100
    workers = 2
    repeat = max(1, int(getattr(args, "repeat", None) or 1))
    rows = []
    for k in range(repeat):
        tmp = Path(tempfile.mkdtemp(prefix="grasptk-bench-synth-"))
        try:
            c0, t0 = _cpu_s(), time.perf_counter()
            generate_dataset(tmp / "cornell", n_scenes=n, seed=k, workers=workers)
            wall, cpu = time.perf_counter() - t0, _cpu_s() - c0
            size_mb = sum(p.stat().st_size for p in (tmp / "cornell").rglob("*") if p.is_file()) / 1e6
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        row = {"name": f"synth_{n}_scenes", "run": k, "workers": workers, "wall_s": wall,
               "cpu_s": cpu, "cpu_per_worker_s": cpu / workers, "per_scene_cpu_ms": 1000 * cpu / n,
               "output_mb": size_mb}
        if n == 100:
            row.update(target=f"<= {TARGET_S:g} s", ok=wall <= TARGET_S)
        else:  # --quick: a smoke test, worker start-up dominates
            row.update(target="none (quick)")
        rows.append(row)
    return rows
