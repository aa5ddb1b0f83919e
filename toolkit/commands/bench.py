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

HELP = "time the toolkit's hot paths (metric, synth, labels, predict, planners, planners3d, grconvnet, executor)"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("name", help=f"one of: {', '.join(BENCHMARKS)}")
    parser.add_argument("--out", default=None, help="JSON file (default eval/bench/<name>.json)")
    parser.add_argument("--repeat", type=int, default=None, help="repetitions where the benchmark repeats")
    parser.add_argument("--quick", action="store_true", help="smaller sizes (smoke test, not the figure)")
    parser.add_argument("options", nargs=argparse.REMAINDER,
                        help="options of the benchmark itself (grasptk bench NAME --help lists them)")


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
    own = argparse.ArgumentParser(prog=f"grasptk bench {args.name}", description=module.HELP)
    own.add_argument("--out", default=args.out)
    own.add_argument("--repeat", type=int, default=args.repeat)
    own.add_argument("--quick", action="store_true", default=args.quick)
    if hasattr(module, "configure"):
        module.configure(own)
    try:
        parsed = own.parse_args(args.options)
    except SystemExit as exc:
        if exc.code == 0:
            return 0
        raise UserError(f"bad options for benchmark {args.name!r}") from None
    for k, v in vars(parsed).items():
        setattr(args, k, v)
    rows = module.run(args)
    print(format_table(rows))
    out = args.out or os.path.join("eval", "bench", f"{args.name}.json")
    atomic_write_json(out, {"benchmark": args.name, "machine": machine_facts(), "rows": rows})
    print(f"\nwrote {out}")
    return 0
