"""``grasptk compare A B``: per-image wins and losses of two evaluation runs, and whether the
difference is significant.

A and B are ``metrics.json`` files (or the folders holding them) written by ``grasptk eval``;
their top-level ``per_image`` verdicts are compared on the images both scored. The test is
McNemar's exact test on the discordant pairs (images one run gets right and the other wrong): a
two-sided binomial test of the wins against p = 0.5. ``--run LABEL`` picks a run of a planner
evaluation (``metrics["runs"]``) instead of the top-level one, for each side (``--run-a``/``--run-b``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from toolkit.errors import InputFileError, UserError

HELP = "compare two evaluation runs image by image (wins, losses, McNemar's exact test)"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("a", help="metrics.json of run A (or its folder)")
    parser.add_argument("b", help="metrics.json of run B (or its folder)")
    parser.add_argument("--run-a", help="run label inside A's planner evaluation (default: top level)")
    parser.add_argument("--run-b", help="run label inside B's planner evaluation (default: top level)")
    parser.add_argument("--mode", default=None, help="protocol/IoU key of a planner run, e.g. full/exact")
    parser.add_argument("--alpha", type=float, default=0.05, help="significance level (default 0.05)")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")


def load_verdicts(path: str, run: str | None = None, mode: str | None = None) -> dict[str, bool]:
    """Per-image verdicts of a metrics.json (top level, or one run of a planner evaluation)."""
    p = Path(path)
    if p.is_dir():
        p = p / "metrics.json"
    try:
        m = json.loads(p.read_text())
    except FileNotFoundError:
        raise InputFileError(p, "metrics file not found") from None
    except json.JSONDecodeError as exc:
        raise InputFileError(p, f"not JSON ({exc.msg})", line=exc.lineno) from None
    if run is None:
        if not isinstance(m.get("per_image"), dict):
            raise InputFileError(p, 'no "per_image" verdicts')
        return {k: bool(v) for k, v in m["per_image"].items()}
    runs = {r["run"]: r for r in m.get("runs", [])}
    if run not in runs:
        raise InputFileError(p, f"no run {run!r}; runs: {', '.join(runs) or 'none'}")
    modes = runs[run]["modes"]
    key = mode or next(iter(modes))
    if key not in modes:
        raise InputFileError(p, f"run {run!r} has no mode {key!r}; modes: {', '.join(modes)}")
    out: dict[str, bool] = {}
    for fold in modes[key]["folds"].values():
        out.update({k: bool(v) for k, v in fold["per_image"].items()})
    return out


def mcnemar_exact(wins: int, losses: int) -> float:
    """Two-sided exact McNemar p-value for ``wins`` vs ``losses`` discordant pairs."""
    from scipy.stats import binomtest

    n = wins + losses
    return 1.0 if n == 0 else float(binomtest(wins, n, 0.5, alternative="two-sided").pvalue)


def compare_verdicts(a: dict[str, bool], b: dict[str, bool], alpha: float = 0.05) -> dict:
    common = sorted(set(a) & set(b))
    if not common:
        raise UserError("the two runs share no scored image")
    wins = [i for i in common if a[i] and not b[i]]
    losses = [i for i in common if b[i] and not a[i]]
    both = sum(a[i] and b[i] for i in common)
    neither = len(common) - both - len(wins) - len(losses)
    p = mcnemar_exact(len(wins), len(losses))
    return {"images": len(common), "only_in_a": len(set(a) - set(b)), "only_in_b": len(set(b) - set(a)),
            "accuracy_a": sum(a[i] for i in common) / len(common), "accuracy_b": sum(b[i] for i in common) / len(common),
            "a_wins": wins, "b_wins": losses, "both_correct": both, "both_wrong": neither,
            "test": "McNemar exact (two-sided binomial on discordant pairs)", "p_value": p,
            "alpha": alpha, "significant": p < alpha}


def run(args: argparse.Namespace) -> int:
    res = compare_verdicts(load_verdicts(args.a, args.run_a, args.mode), load_verdicts(args.b, args.run_b, args.mode),
                           args.alpha)
    if args.json:
        print(json.dumps(res, indent=2))
        return 0
    print(f"images scored by both: {res['images']}  (only A: {res['only_in_a']}, only B: {res['only_in_b']})")
    print(f"accuracy A {100 * res['accuracy_a']:.1f} %  B {100 * res['accuracy_b']:.1f} %")
    print(f"A right, B wrong: {len(res['a_wins'])}  {' '.join(res['a_wins'][:20])}")
    print(f"B right, A wrong: {len(res['b_wins'])}  {' '.join(res['b_wins'][:20])}")
    print(f"both right: {res['both_correct']}  both wrong: {res['both_wrong']}")
    verdict = "significant" if res["significant"] else "not significant"
    print(f"{res['test']}: p = {res['p_value']:.4g} -> {verdict} at alpha = {args.alpha}")
    return 0
