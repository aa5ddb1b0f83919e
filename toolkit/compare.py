"""Comparing two scored runs image by image: wins, losses and McNemar's exact test.

A run is a ``metrics.json`` (or the folder holding it) written by ``grasptk eval``; its top-level
``per_image`` verdicts, or one run of a planner evaluation (``metrics["runs"]``), are compared on
the images both scored. The test is McNemar's exact test on the discordant pairs (images one run
gets right and the other wrong): a two-sided binomial test of the wins against p = 0.5.
"""

from __future__ import annotations

import json
from pathlib import Path

from toolkit.errors import InputFileError, UserError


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
