"""``grasptk bench executor``: ``convert edges`` on 100 synthetic scenes, local pool vs Ray.

Protocol: 100 synthetic scenes (``grasptk synth``, seed 5, default settings; 10 with ``--quick``, a
smoke test whose figures mean nothing)
are converted with ``convert edges --part all`` (every scene, fresh output folder each run) on:

* ``local`` with 1 and 2 workers (the process pool, started inside the timed run);
* ``ray`` with 1 and 2 CPUs: a private local Ray started once per CPU count (``ray_start_s``,
  not in the run time), then a ``cold`` run (Ray starts its worker processes and they import the
  toolkit) and ``warm`` runs (workers reused, the steady state of a long job or a standing
  cluster).

Local and warm Ray runs alternate (``--repeat``, default 3), so both see the same background load;
``best_wall_s`` is the fastest of them, ``scenes_per_s`` = scenes / best wall time, ``vs_local`` =
best wall time over the local pool's best with the same worker count (target: warm Ray <= 1.3x). The per-task overhead is the marginal wall time of a
no-op task through :func:`toolkit.executor.map_ordered` (difference between 500 and 100 tasks,
divided by 400) for the local pool and Ray with 2 workers. The rows carry the 1-minute load
average before each run: on a shared machine the wall times also measure other people's work.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from pathlib import Path

HELP = "executor seam: convert edges on 100 synthetic scenes, local 1/2 workers vs Ray 1/2 CPUs, per-task overhead"

TARGET_RATIO = 1.3
SEED = 5


def _noop(shared, item):
    return item


def _per_task_ms(spec, sizes: tuple[int, int] = (100, 500)) -> float:
    """Marginal wall time (ms) of one no-op task on ``spec``'s executor (``sizes[1]`` vs ``sizes[0]`` tasks)."""
    from toolkit.executor import map_ordered

    walls = {}
    for n in sizes:
        t0 = time.perf_counter()
        for _ in map_ordered(_noop, range(n), spec=spec):
            pass
        walls[n] = time.perf_counter() - t0
    return 1000.0 * (walls[sizes[1]] - walls[sizes[0]]) / (sizes[1] - sizes[0])


def _convert(root: Path, out: Path, spec) -> tuple[float, int]:
    from toolkit.labels.dataset import run_conversion

    shutil.rmtree(out, ignore_errors=True)
    t0 = time.perf_counter()
    m = run_conversion("edges", root, out, part="all", executor=spec)
    return time.perf_counter() - t0, m["n_scenes"]


def _row(n: int, executor: str, workers: int, run: str, walls: list[float], done: int, **extra) -> dict:
    import statistics

    best = min(walls)
    return {"name": f"convert_edges_{n}", "executor": executor, "workers": workers, "run": run,
            "runs": len(walls), "best_wall_s": best, "median_wall_s": statistics.median(walls),
            "scenes_per_s": done / best, **extra}


def run(args) -> list[dict]:
    from toolkit.executor import ExecutorSpec, loopback_ray_env, require_ray
    from toolkit.synth import generate_dataset

    quick = bool(getattr(args, "quick", False))
    n = 10 if quick else 100
    sizes = (20, 60) if quick else (100, 500)
    repeat = max(1, int(getattr(args, "repeat", None) or (1 if n < 100 else 3)))
    ray = require_ray()
    for key, value in loopback_ray_env().items():
        os.environ.setdefault(key, value)
    rows: list[dict] = []
    tmp = Path(tempfile.mkdtemp(prefix="grasptk-bench-executor-"))
    try:
        root = generate_dataset(tmp / "cornell", n_scenes=n, seed=SEED, workers=2)
        _convert(root, tmp / "out", ExecutorSpec("local", 1))  # imports, page cache
        overhead = {}
        for workers in (1, 2):
            load = os.getloadavg()[0]
            t0 = time.perf_counter()
            ray.init(address="local", num_cpus=workers, include_dashboard=False, logging_level="WARNING",
                     log_to_driver=False)
            start = time.perf_counter() - t0
            try:
                local, remote = ExecutorSpec("local", workers), ExecutorSpec("ray", workers)
                cold, done = _convert(root, tmp / "out", remote)
                walls: dict[str, list[float]] = {"local": [], "ray": []}
                for _ in range(repeat):  # interleaved, so both see the same background load
                    for name, spec in (("local", local), ("ray", remote)):
                        wall, done = _convert(root, tmp / "out", spec)
                        walls[name].append(wall)
                best_local = min(walls["local"])
                rows.append(_row(n, "local", workers, "-", walls["local"], done, vs_local=1.0, load_1min=load))
                rows.append(_row(n, "ray", workers, "cold", [cold], done, vs_local=cold / best_local,
                                 ray_start_s=start, load_1min=load))
                ratio = min(walls["ray"]) / best_local
                row = _row(n, "ray", workers, "warm", walls["ray"], done, vs_local=ratio, ray_start_s=start,
                           load_1min=load)
                if n == 100:
                    row.update(target=f"<= {TARGET_RATIO:g}x local", ok=ratio <= TARGET_RATIO)
                rows.append(row)
                if workers == 2:
                    overhead = {"local": _per_task_ms(local, sizes), "ray": _per_task_ms(remote, sizes)}
            finally:
                ray.shutdown()
        for name, ms in overhead.items():
            rows.append({"name": "per_task_overhead", "executor": name, "workers": 2, "run": "warm",
                         "per_task_ms": ms, "load_1min": os.getloadavg()[0]})
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return rows
