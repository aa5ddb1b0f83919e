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

from toolkit.compare import compare_verdicts, load_verdicts

HELP = "compare two evaluation runs image by image (wins, losses, McNemar's exact test)"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("a", help="metrics.json of run A (or its folder)")
    parser.add_argument("b", help="metrics.json of run B (or its folder)")
    parser.add_argument("--run-a", help="run label inside A's planner evaluation (default: top level)")
    parser.add_argument("--run-b", help="run label inside B's planner evaluation (default: top level)")
    parser.add_argument("--mode", default=None, help="protocol/IoU key of a planner run, e.g. full/exact")
    parser.add_argument("--alpha", type=float, default=0.05, help="significance level (default 0.05)")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")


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
