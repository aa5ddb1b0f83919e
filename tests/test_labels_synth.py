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
