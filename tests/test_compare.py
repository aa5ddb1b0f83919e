"""`grasptk compare`: wins/losses and McNemar's exact test with hand-computed p-values."""

from __future__ import annotations

import json

import pytest

from toolkit.cli import main
from toolkit.compare import compare_verdicts, mcnemar_exact


def test_mcnemar_hand_computed():
    # 6 wins vs 0 losses: p = 2 * 0.5**6 = 0.03125
    assert mcnemar_exact(6, 0) == pytest.approx(0.03125)
    assert mcnemar_exact(3, 3) == pytest.approx(1.0)
    assert mcnemar_exact(0, 0) == 1.0


def test_compare_counts():
    a = {f"i{k}": True for k in range(10)}
    b = {f"i{k}": k >= 6 for k in range(10)}
    b["extra"] = True
    res = compare_verdicts(a, b)
    assert len(res["a_wins"]) == 6 and not res["b_wins"]
    assert res["both_correct"] == 4 and res["both_wrong"] == 0 and res["only_in_b"] == 1
    assert res["significant"] and res["p_value"] == pytest.approx(0.03125)


def test_compare_cli(tmp_path, capsys):
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "metrics.json").write_text(json.dumps({"per_image": {"x": True, "y": False}}))
    (tmp_path / "b.json").write_text(json.dumps({"per_image": {"x": False, "y": False}}))
    assert main(["compare", str(tmp_path / "a"), str(tmp_path / "b.json")]) == 0
    out = capsys.readouterr().out
    assert "A right, B wrong: 1" in out and "not significant" in out
    assert main(["compare", str(tmp_path / "a"), str(tmp_path / "missing.json")]) == 2
