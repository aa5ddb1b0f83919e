"""Planning speed of this checkout against another, paired scene by scene.

``grasptk bench planners`` times one checkout; comparing two of its runs mixes in the machine's
drift between them (on a shared 2-core machine, 30 % and more). This script starts one worker
process in each checkout and asks them in turn, scene by scene and alternating which goes
first, to time ``plan_features`` (the ``features planning`` row: the labeller's features of the
planner's object mask, the mask and the features made once, outside the timing) on the
Cornell scenes. Each scene's figure is the median of its rounds; the table gives the median over
scenes of each checkout and their ratio.

Usage (from the repository root)::

    git worktree add /tmp/base <rev>
    PYTHONPATH=. .venv/bin/python scripts/planning_speed_ab.py /tmp/base [--rounds 10] [--cornell ROOT]

The other checkout runs with this checkout's virtual environment (``sys.executable``), its own
code first on ``PYTHONPATH``. Checkouts from before the ``features_from_mask`` argument are timed
without it (they had no such switch).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
from pathlib import Path

WORKER = r"""
import inspect, statistics, sys, time
from pathlib import Path
from toolkit.benchmarks.planners import _inputs
from toolkit.labels.edges import extract_features
from toolkit.planners.features import FeaturesConfig, plan_features
inputs = _inputs(Path(sys.argv[1]), 10**6)
cfg = FeaturesConfig()
kw = {"features_from_mask": True} if "features_from_mask" in inspect.signature(plan_features).parameters else {}
data = [(m, extract_features(m)) for *_, m in inputs]
print(len(data), flush=True)
for line in sys.stdin:
    mask, feats = data[int(line)]
    ts = []
    for _ in range(7):
        t = time.perf_counter()
        plan_features(mask, feats, cfg, **kw)
        ts.append(time.perf_counter() - t)
    print(statistics.median(ts) * 1e3, flush=True)
"""


def _start(checkout: Path, cornell: Path) -> tuple[subprocess.Popen, int]:
    env = {**os.environ, "PYTHONPATH": str(checkout), "OMP_NUM_THREADS": "1"}
    p = subprocess.Popen([sys.executable, "-c", WORKER, str(cornell)], cwd=checkout, env=env,
                         stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    line = p.stdout.readline()
    if not line.strip().isdigit():
        p.kill()
        raise SystemExit(f"the worker in {checkout} did not start (see its error above)")
    return p, int(line)


def _ask(p: subprocess.Popen, i: int) -> float:
    p.stdin.write(f"{i}\n")
    p.stdin.flush()
    return float(p.stdout.readline())


def main() -> int:
    here = Path(__file__).resolve().parents[1]
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("other", type=Path, help="the other checkout (a git worktree of the baseline)")
    ap.add_argument("--rounds", type=int, default=10)
    ap.add_argument("--cornell", type=Path, default=here.parent / "shared" / "data" / "cornell-sample")
    args = ap.parse_args()
    if not args.cornell.is_dir():
        raise SystemExit(f"{args.cornell}: no Cornell scenes there (--cornell ROOT)")
    other, n_o = _start(args.other.resolve(), args.cornell)
    try:
        this, n_t = _start(here, args.cornell)
    except BaseException:
        other.kill()
        raise
    try:
        if n_o != n_t:
            raise SystemExit(f"the checkouts found {n_o} and {n_t} scenes with an object mask")
        times: dict[str, list[list[float]]] = {"other": [[] for _ in range(n_t)], "this": [[] for _ in range(n_t)]}
        for r in range(args.rounds):
            for i in range(n_t):
                order = (("other", other), ("this", this)) if (r + i) % 2 else (("this", this), ("other", other))
                for name, p in order:
                    times[name][i].append(_ask(p, i))
    finally:
        for p in (other, this):
            p.stdin.close()
            p.wait(timeout=30)
    med = {k: [statistics.median(v) for v in per] for k, per in times.items()}
    a, b = statistics.median(med["other"]), statistics.median(med["this"])
    print(f"features planning, median over {n_t} scenes of the median of {args.rounds} paired rounds")
    print(f"  {args.other}: {a:.3f} ms")
    print(f"  {here}: {b:.3f} ms")
    print(f"  ratio: {b / a:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
