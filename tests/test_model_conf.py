"""A model's own confidence threshold: where its validation F1 peaks (recorded at training,
carried into the bundle) is what the planners predict with unless a threshold is given."""

from __future__ import annotations

import numpy as np
import pytest

from toolkit.models import checked_conf
from toolkit.planners import common
from toolkit.train import f1_optimal_conf


def test_f1_peak_is_found_on_the_smoothed_class_mean():
    px = np.linspace(0, 1, 1000)
    # two classes whose F1 peaks at 0.30 and 0.34: the class mean peaks at 0.32
    f1 = np.stack([0.8 * np.exp(-((px - 0.30) / 0.05) ** 2), 0.6 * np.exp(-((px - 0.34) / 0.05) ** 2)])
    out = f1_optimal_conf(px, f1)
    assert out["conf_f1"] == pytest.approx(0.32, abs=0.01)
    assert out["f1"] == pytest.approx(float(f1.mean(0)[int(round(out["conf_f1"] * 999))]), abs=1e-6)
    # an isolated spike is smoothed away: a broad plateau at 0.6 wins over a one-point spike at 0.1
    spiky = np.where(np.abs(px - 0.6) < 0.1, 0.5, 0.0)
    spiky[100] = 0.9
    assert f1_optimal_conf(px, spiky[None])["conf_f1"] == pytest.approx(0.6, abs=0.05)


def test_a_model_that_found_nothing_records_no_threshold():
    px = np.linspace(0, 1, 1000)
    assert f1_optimal_conf(px, np.zeros((2, 1000))) == {"conf_f1": None, "f1": 0.0}
    assert f1_optimal_conf(px, np.full((1, 1000), 0.005))["conf_f1"] is None
    assert f1_optimal_conf(None, None) == {"conf_f1": None, "f1": None}
    assert f1_optimal_conf(px, np.zeros((0, 1000)))["conf_f1"] is None  # no class in the val labels
    assert f1_optimal_conf(px, np.zeros((1, 10)))["conf_f1"] is None  # a curve of the wrong length


@pytest.mark.parametrize("value, expected", [(0.07, 0.07), (1.0, 1.0), (0.0, None), (-0.1, None), (1.5, None),
                                             (None, None), ("x", None), (float("nan"), None)])
def test_recorded_thresholds_are_checked(value, expected):
    assert checked_conf(value) == expected


def test_planners_take_the_given_then_the_validated_then_the_default_threshold():
    class Validated:
        validated_conf = 0.07

    class Unvalidated:
        validated_conf = None

    assert common.model_conf(Validated(), 0.4) == 0.4
    assert common.model_conf(Validated(), 0.0) == 0.0  # 0 keeps every output
    assert common.model_conf(Validated(), None) == 0.07
    assert common.model_conf(Unvalidated(), None) == common.DEFAULT_CONF == 0.25
    assert common.model_conf(object(), None) == 0.25  # a predictor without the attribute


def test_training_metrics_carry_the_threshold():
    from types import SimpleNamespace

    from toolkit.train import detection_metrics

    px = np.linspace(0, 1, 1000)
    box = SimpleNamespace(ap_class_index=np.array([0]), ap50=np.array([0.5]), ap=np.array([0.3]),
                          p=np.array([0.6]), r=np.array([0.4]), map50=0.5, map=0.3, mp=0.6, mr=0.4, px=px,
                          f1_curve=np.exp(-((px - 0.05) / 0.03) ** 2)[None] * 0.5)
    m = detection_metrics(SimpleNamespace(box=box), ["edge", "corner"])
    assert m["conf_f1"] == pytest.approx(0.05, abs=0.01) and m["f1"] == pytest.approx(0.5, abs=0.02)
    assert m["per_class"]["corner"]["present"] is False
