"""Label quality on the seeded synthetic set (truth from synth.json): slow, uses ``synth_root``."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytestmark = pytest.mark.slow


def test_masks_and_features_against_synth_truth(synth_root):
    from toolkit.benchmarks.labels import _pr, synth_quality

    q = synth_quality(synth_root)
    assert q["n"] == len(json.loads((synth_root / "synth.json").read_text())["scenes"])
    assert q["iou_median"] >= 0.9
    # straight edges of the exact silhouettes, found on the segmented masks
    p, r = _pr(q["seg"], "edge")
    assert p >= 0.7 and r >= 0.7, (p, r)


def test_convert_edges_on_synth_uses_background_and_maps_categories(synth_root, tmp_path):
    from toolkit.labels.dataset import run_conversion

    m = run_conversion("objects", synth_root, tmp_path / "o", part="all")
    assert m["skipped"] == []
    assert {r["mask_source"] for r in m["scenes"].values()} == {"background"}
    classes = {r["class"] for r in m["scenes"].values()}
    assert "other" not in classes  # every synthetic category is in datasets/household.yaml
    assert np.all([sum(r["counts"].values()) == 1 for r in m["scenes"].values()])


def test_bench_labels_quick(cornell_sample, monkeypatch):
    """The bench's rows on a small held-out set and the real sample: every figure present, the
    quality figures are shares, the difficult edges are reported apart."""
    from argparse import Namespace

    from toolkit.benchmarks.labels import run

    monkeypatch.setenv("GRASPTK_SHARED_DATA", str(cornell_sample.parent))
    rows = {r["name"]: r for r in run(Namespace(quick=True))}
    assert {"synth_mask_iou_median", "synth_edges_precision", "synth_edges_recall", "synth_corners_precision",
            "synth_corners_recall", "cornell_grasp_centres_in_mask", "convert_edges_scenes_per_s"} <= set(rows)
    hard = {name for name in rows if name.startswith("hard_")}
    from toolkit.synth.config import HARD_CATEGORIES

    assert hard == {f"hard_{k.replace(' ', '_')}_labels" for k in HARD_CATEGORIES}
    assert all(rows[n]["n_scenes"] == 2 for n in hard)  # --quick: 2 scenes a class
    for name, r in rows.items():
        assert r["ok"] is None if name in hard else isinstance(r["ok"], bool), name
        if not name.startswith("convert"):
            assert 0.0 <= r["value"] <= 1.0, (name, r["value"])
    assert rows["synth_mask_iou_median"]["n_scenes"] == 12
    assert "nearly straight" in rows["synth_edges_precision"]["note"]
    assert rows["convert_edges_scenes_per_s"]["value"] > 0


def test_bench_labels_without_the_cornell_sample_still_writes_its_json(tmp_path, monkeypatch):
    """No sample beside the checkout: the row says so with no value (JSON has no NaN; a NaN
    value made the atomic writer refuse the file after every figure had been computed)."""
    import json

    from toolkit.cli import main

    monkeypatch.setenv("GRASPTK_SHARED_DATA", str(tmp_path / "absent"))
    out = tmp_path / "labels.json"
    assert main(["bench", "labels", "--quick", "--out", str(out)]) == 0
    rows = {r["name"]: r for r in json.loads(out.read_text())["rows"]}
    assert rows["cornell"]["value"] is None and "no Cornell sample" in rows["cornell"]["note"]
    assert rows["synth_mask_iou_median"]["value"] > 0.9
