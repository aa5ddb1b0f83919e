"""scripts/cv_planners.py: the object masks it scores the planners on, as segmented and a pixel off."""

from __future__ import annotations

import numpy as np
import pytest
from helpers_scripts import load_script


@pytest.fixture(scope="module")
def cvp():
    return load_script("cv_planners")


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


def test_scores_over_the_mask_changes_are_the_mean_of_each(cvp, synth_root, monkeypatch):
    by_op = cvp._correct_by_op("features", {}, synth_root, cvp.MASK_OPS)
    assert set(by_op) == set(cvp.MASK_OPS)
    assert all(v in (0.0, 1.0) for c in by_op.values() for v in c.values())
    assert cvp._correct("features", {}, synth_root) == by_op["id"]
    # known answers: the first scene wrong as segmented, the second wrong dilated
    ids = sorted(by_op["id"])
    fake = {op: {i: 1.0 for i in ids} for op in cvp.MASK_OPS}
    fake["id"][ids[0]] = fake["dilate"][ids[1]] = 0.0
    monkeypatch.setattr(cvp, "_correct_by_op", lambda *a, **k: fake)
    mean = cvp._correct("features", {}, synth_root, cvp.MASK_OPS)
    assert mean[ids[0]] == mean[ids[1]] == pytest.approx(2 / 3) and mean[ids[2]] == 1.0
    res = cvp.defaults_figures("features", synth_root, {}, cvp.MASK_OPS)
    assert res["mask_ops"] == list(cvp.MASK_OPS) and res["wrong"] == ids[:2]
    assert res["sample_accuracy"] == pytest.approx(1 - 2 / (3 * len(ids)))
    assert sum(res["fold_accuracies"]) < len(res["fold_accuracies"])


def test_over_the_mask_changes_the_cv_chooses_what_holds_on_all_three(cvp, synth_root, monkeypatch):
    # known answers: the default and a wider jaw tie on the masks as segmented; dilated or eroded,
    # only the wider jaw is right; every other variation is always wrong
    from toolkit.cornell import CornellDataset

    ids = CornellDataset(synth_root).ids
    values = {"{}": {"id": 1.0, "dilate": 0.0, "erode": 0.0}, "{'jaw_m': 0.028}": {"id": 1.0, "dilate": 1.0, "erode": 1.0}}

    def fake(planner, settings, root, ops=("id",)):
        v = values.get(str(settings), {"id": 0.0, "dilate": 0.0, "erode": 0.0})
        return {op: dict.fromkeys(ids, v[op]) for op in ops}

    monkeypatch.setattr(cvp, "_correct_by_op", fake)
    sets = {"s": synth_root}
    as_segmented = cvp.run_cv("features", synth_root, sets, sets)
    assert all(f["chosen"] == {} for f in as_segmented["folds"])  # a tie keeps the default
    assert as_segmented["cv_mean"] == 1.0 and "cv_mean_ops" not in as_segmented
    over = cvp.run_cv("features", synth_root, sets, sets, cvp.MASK_OPS)
    assert all(f["chosen"] == {"jaw_m": 0.028} for f in over["folds"])
    assert over["cv_mean"] == over["cv_mean_ops"] == 1.0
    assert over["default_fold_mean_ops"] == pytest.approx(1 / 3) and over["default_fold_mean"] == 1.0
    assert over["synthetic_report"] == {"s": 1.0} and over["synthetic_report_ops"] == {"s": pytest.approx(1 / 3)}
