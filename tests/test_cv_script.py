"""scripts/cv_planners.py: the object masks it scores the planners on, as segmented and a pixel off."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def cvp():
    spec = importlib.util.spec_from_file_location("cv_planners", REPO / "scripts" / "cv_planners.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_object_masks_take_the_segment_settings_and_restore_the_original(cvp, synth_root):
    from toolkit.cornell import CornellDataset
    from toolkit.planners import common
    from toolkit.segment import SegmentConfig, segment_image_mask

    scene = CornellDataset(synth_root).scene("pcd0100")
    orig = common.planner_object_mask
    settings = {"merge_dist_px": 3, "background_thresh": 40.0}
    with cvp.object_masks(settings):
        got = common.planner_object_mask(scene)[0]
    assert common.planner_object_mask is orig
    assert np.array_equal(got, segment_image_mask(scene, SegmentConfig(**settings)).mask)
    with cvp.object_masks(settings, "dilate"):
        grown = common.planner_object_mask(scene)[0]
    assert grown.sum() > got.sum() and np.all(grown[got])


def test_scores_over_the_mask_changes_are_the_mean_of_each(cvp, synth_root):
    by_op = cvp._correct_by_op("features", {}, synth_root, cvp.MASK_OPS)
    assert set(by_op) == set(cvp.MASK_OPS)
    assert all(v in (0.0, 1.0) for c in by_op.values() for v in c.values())
    mean = cvp._correct("features", {}, synth_root, cvp.MASK_OPS)
    assert mean == {i: pytest.approx(np.mean([by_op[op][i] for op in cvp.MASK_OPS])) for i in by_op["id"]}
    assert cvp._correct("features", {}, synth_root) == by_op["id"]
