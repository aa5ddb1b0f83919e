"""``grasptk bench NAME [--out FILE]``: run a benchmark, print a table, write JSON."""

from __future__ import annotations

import argparse
import importlib
import os
import platform
import time

from toolkit.benchmarks import BENCHMARKS
from toolkit.errors import UserError
from toolkit.io import atomic_write_json

HELP = "time the toolkit's hot paths (metric, synth, labels, predict, planners, planners3d)"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("name", help=f"one of: {', '.join(BENCHMARKS)}")
    parser.add_argument("--out", default=None, help="JSON file (default eval/bench/<name>.json)")
    parser.add_argument("--repeat", type=int, default=None, help="repetitions where the benchmark repeats")
    parser.add_argument("--quick", action="store_true", help="smaller sizes (smoke test, not the figure)")


def format_table(rows: list[dict]) -> str:
    """Rows -> aligned plain-text table (union of keys, in first-seen order)."""
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]

    def fmt(v):
        if isinstance(v, float):
            return f"{v:.4g}"
        return str(v)

    cells = [[fmt(r.get(k, "")) for k in keys] for r in rows]
    widths = [max(len(k), *(len(c[i]) for c in cells)) for i, k in enumerate(keys)]
    line = "  ".join(k.ljust(w) for k, w in zip(keys, widths))
    out = [line, "  ".join("-" * w for w in widths)]
    out += ["  ".join(c.ljust(w) for c, w in zip(row, widths)) for row in cells]
    return "\n".join(out)


def machine_facts() -> dict:
    return {"python": platform.python_version(), "machine": platform.machine(),
            "cpus": os.cpu_count(), "platform": platform.platform(),
            "date": time.strftime("%Y-%m-%d %H:%M:%S")}


def run(args: argparse.Namespace) -> int:
    if args.name not in BENCHMARKS:
        raise UserError(f"unknown benchmark {args.name!r}; valid: {', '.join(BENCHMARKS)}")
    spec = importlib.util.find_spec(f"toolkit.benchmarks.{BENCHMARKS[args.name]}")
    if spec is None:
        raise UserError(f"benchmark {args.name!r} is not implemented yet")
    module = importlib.import_module(f"toolkit.benchmarks.{BENCHMARKS[args.name]}")
    rows = module.run(args)
    print(format_table(rows))
    out = args.out or os.path.join("eval", "bench", f"{args.name}.json")
    atomic_write_json(out, {"benchmark": args.name, "machine": machine_facts(), "rows": rows})
    print(f"\nwrote {out}")
    return 0 if all(r.get("ok", True) is not False for r in rows) or args.quick else 0
