"""Object-wise cross-validation of the 2D planners' tunable rules (issue 14's tuning discipline).

For each planner (and for the scene segmentation both use: ``segment``, scored by the mean of
both planners) the shipped defaults and one-at-a-time variations of each tuned value
(``VARIATIONS``) are scored per scene (top-1, full image, exact IoU) on the Cornell sample and
on seeded synthetic sets: the default classes, the hard classes
(``configs/synth-hard.yaml``: tall boxes, low-contrast, straps, handles and clips) and the
mugs and cups alone (``ALONE_CLASSES``). Then, for
each of the 5 object-wise folds of the sample, the setting with the best mean of (sample
training-fold accuracy, synthetic tuning accuracy) is chosen and scored on the held-out fold;
the held-out accuracies give mean +- std. The synthetic tuning seed (0) is never a reported
figure: the synthetic figures use seed 1234, per hard class.

With ``--mask-jitter`` every scene is scored over its object mask as segmented, dilated and
eroded by one pixel (``MASK_OPS``; the mean of the three), for the choice as for the figures:
a rule is then chosen because it holds under the segmentation's own uncertainty, not because of
the one mask the sample's light gave. The held-out figures are given both on the mask as
segmented (``cv_mean``) and over the three (``cv_mean_ops``); with ``--defaults-only``, the
default rows are scored over the three. It takes 3x the time.

Usage::

    PYTHONPATH=. python scripts/cv_planners.py [--cornell ROOT] [--out eval/cv_planners.json]
        [--planner features|sbconvnet|segment|both|all] [--per-class 8] [--synth-dir DIR]
        [--mask-jitter] [--defaults-only]
"""

from __future__ import annotations

import argparse
import contextlib
import statistics
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

# one-at-a-time variations around the shipped defaults (each setting changes one value; the
# default is always a candidate and wins ties). ``segment.KEY`` values go to the scene
# segmentation (toolkit.segment.SegmentConfig), which both planners use; the ``segment`` entry
# scores a setting by the mean of both planners' correctness per scene.
VARIATIONS = {
    "features": {"square_max_deg": [0.0, 15.0, 30.0, 45.0], "jaw_m": [0.020, 0.024, 0.028],
                 "margin_m": [0.008, 0.012, 0.016], "tall_min_m": [0.05, 0.07],
                 "hole_min_px": [150.0, 1e9], "flat_parts": [True, False], "open_tops": [True, False],
                 "face_obstacles": [True, False], "appendage_obstacles": [True, False],
                 "jaws_on_object_max": [0.0, 0.1, 0.25, 1.0],
                 "opening_fits_gripper": [True, False], "min_width_frac": [0.0, 0.15, 0.25, 0.35]},
    "sbconvnet": {"base": ["local_width", "minor_axis"], "width_weight": [1.0, 2.0, 4.0],
                  "jaw_m": [0.020, 0.024, 0.028], "margin_m": [0.008, 0.012, 0.016],
                  "min_width_frac": [0.15, 0.25, 0.35], "flat_parts": [True, False], "open_tops": [True, False],
                  "appendages": [True, False]},
    "segment": {"segment.table_hole_min_px": [0, 150, 600, 1500],
                "segment.table_hole_rim_max_m": [0.01, 0.02, 0.04],
                "segment.low_height_m": [0.002, 0.0025, 0.004],
                "segment.min_height_m": [0.005, 0.006, 0.008],
                "segment.sure_height_m": [0.008, 0.010, 0.014],
                "segment.rgb_thresh": [18.0, 22.0, 26.0],
                "segment.table_hole_rim_px": [4, 8, 12],
                "segment.max_hole_px": [-1, 400],
                "segment.background_thresh": [14.0, 18.0, 24.0],
                "segment.border_penalty": [0.05, 0.2],
                "segment.centre_sigma_frac": [0.25, 0.35, 0.5],
                "segment.merge_dist_px": [3, 6, 12],
                "segment.fragment_close_px": [0, 12, 20]},
}
TUNE_SEED, REPORT_SEED = 0, 1234


def _settings(planner: str) -> list[dict]:
    """The default (``{}``) first, then each single-value variation that differs from it."""
    default = _settings_default(planner)
    out: list[dict] = [{}]
    for key, values in VARIATIONS[planner].items():
        out += [{key: v} for v in values if v != default[key]]
    return out


def _generate(root: Path, seed: int, weights: dict | None, n: int) -> Path:
    from toolkit.synth import generate_dataset
    from toolkit.synth.config import SynthConfig

    if (root / "synth.json").is_file():  # cached (--synth-dir)
        return root
    cfg = SynthConfig()
    cfg.output.write_clouds = False
    if weights is not None:
        cfg.objects.category_weights = weights
    generate_dataset(root, n_scenes=n, seed=seed, config=cfg, workers=1)
    return root


# default classes that rules are made for (a mug's handle, an open top), scored alone like the
# hard classes: the default mix holds only a few scenes of each
ALONE_CLASSES = ("mug", "cup")


def _synthetic_sets(tmp: Path, seed: int, per_class: int) -> dict[str, Path]:
    from toolkit.synth.config import HARD_CATEGORIES

    sets = {"default": _generate(tmp / f"default-{seed}", seed, None, 30)}
    for name in (*HARD_CATEGORIES, *ALONE_CLASSES):
        sets[name] = _generate(tmp / f"{name.replace(' ', '_')}-{seed}", seed, {name: 1.0}, per_class)
    return sets


# the segmented object mask as taken and changed by one pixel (a 3 x 3 square): ``--mask-jitter``
# scores every scene over all three, so that a rule is chosen that holds under the
# segmentation's own uncertainty rather than on the one mask it happened to give
MASK_OPS = ("id", "dilate", "erode")


@contextlib.contextmanager
def object_masks(segment: dict | None = None, op: str = "id"):
    """Within the block, the planners' segmented object mask (``common.planner_object_mask``)
    is taken with the ``SegmentConfig`` fields ``segment`` (None: the scene's own) and, for ``op``
    ``dilate`` or ``erode``, ``cv2.<op>``-ed with a 3 x 3 square before the planners take their
    planning mask (a tall object's top face) from it. The original is restored on leaving."""
    import cv2
    import numpy as np

    from toolkit.planners import common
    from toolkit.segment import SegmentConfig

    orig = common.planner_object_mask
    seg_config = SegmentConfig(**segment) if segment else None

    def changed(scene, config=None):
        mask, source, info = orig(scene, config if config is not None else seg_config)
        if mask is not None and op != "id":
            mask = getattr(cv2, op)(mask.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
        return mask, source, info

    common.planner_object_mask = changed
    try:
        yield
    finally:
        common.planner_object_mask = orig


def _correct_by_op(planner: str, settings: dict, root: Path, ops: tuple[str, ...] = ("id",)) -> dict:
    """``{op: {scene id: top-1 correctness}}`` for each mask change in ``ops`` (``MASK_OPS``):
    1.0 / 0.0 for one planner, for ``segment`` the mean over both planners."""
    from toolkit.cornell import CornellDataset
    from toolkit.metrics import MetricConfig, evaluate
    from toolkit.planners.features import FeaturesConfig, FeaturesPlanner
    from toolkit.planners.sbconvnet import SBConvNetConfig, SBConvNetPlanner

    seg = {k.split(".", 1)[1]: v for k, v in settings.items() if k.startswith("segment.")}
    own = {k: v for k, v in settings.items() if not k.startswith("segment.")}
    runs = [(FeaturesPlanner(), FeaturesConfig), (SBConvNetPlanner(), SBConvNetConfig)]
    if planner != "segment":
        runs = [runs[0]] if planner == "features" else [runs[1]]
    ds = CornellDataset(root)
    out = {}
    for op in ops:
        out[op] = {}
        with object_masks(seg or None, op):
            for i in ds.ids:
                sc = ds.scene(i)
                ok = [float(evaluate({i: r.grasps}, {i: sc.positive_corners()}, MetricConfig(top_k=1)).accuracy >= 1.0)
                      for r in (p.plan_scene(sc, C(**own)) for p, C in runs)]
                out[op][i] = sum(ok) / len(ok)
    return out


def _mean_over(by_op: dict) -> dict[str, float]:
    """Per scene, the mean of ``{op: {id: score}}`` over its ops."""
    return {i: statistics.mean(c[i] for c in by_op.values()) for i in next(iter(by_op.values()))}


def _correct(planner: str, settings: dict, root: Path, ops: tuple[str, ...] = ("id",)) -> dict[str, float]:
    """Top-1 correctness per scene id, the mean over the mask changes ``ops``."""
    return _mean_over(_correct_by_op(planner, settings, root, ops))


def _acc(correct: dict[str, bool], ids=None) -> float:
    ids = list(correct) if ids is None else list(ids)
    return sum(correct[i] for i in ids) / max(len(ids), 1)


def run_cv(planner: str, sample: Path, tune_sets: dict[str, Path], report_sets: dict[str, Path],
           ops: tuple[str, ...] = ("id",)) -> dict:
    """Object-wise 5-fold CV of ``planner``'s variations, each scene scored over the mask
    changes ``ops``; the held-out figures are given on the mask as taken (``test_accuracy``)
    and, with more than one op, over all of them (``test_accuracy_ops``)."""
    from toolkit.cornell import CornellDataset, splits

    split = splits.make_object_split(CornellDataset(sample), folds=5, seed=0, val_fraction=0.0)
    settings = _settings(planner)
    table = []
    for s in settings:
        sample_by_op = _correct_by_op(planner, s, sample, ops)
        synth_c = {k: _correct(planner, s, r, ops) for k, r in tune_sets.items()}
        synth_acc = statistics.mean(_acc(c) for c in synth_c.values())
        table.append({"settings": s, "sample": _mean_over(sample_by_op), "sample_id": sample_by_op.get("id"),
                      "synth_tune": synth_acc})
        print(f"{planner} {s}: sample {_acc(table[-1]['sample']):.3f} synthetic(seed {TUNE_SEED}) "
              f"{synth_acc:.3f} (over masks {','.join(ops)})", flush=True)
    folds = []
    ids = list(table[0]["sample"])
    for k, fold in enumerate(split.folds):
        test = list(fold.test)
        train = [i for i in ids if i not in set(test)]
        best = max(table, key=lambda t: (0.5 * _acc(t["sample"], train) + 0.5 * t["synth_tune"]))
        row = {"fold": k, "chosen": best["settings"], "test_ids": test}
        if best["sample_id"] is not None:
            row["test_accuracy"] = _acc(best["sample_id"], test)
        if len(ops) > 1:
            row["test_accuracy_ops"] = _acc(best["sample"], test)
        folds.append(row)
    default: dict = {}
    dflt = next((t for t in table if t["settings"] == default), None)
    # the report sets scored once over the ops (and the mask as segmented, for its own figure)
    rep_by_op = {k: _correct_by_op(planner, default, r, ops if "id" in ops else ("id", *ops))
                 for k, r in report_sets.items()}
    rep = {k: _acc(c["id"]) for k, c in rep_by_op.items()}
    rep_ops = {k: _acc(_mean_over({op: c[op] for op in ops})) for k, c in rep_by_op.items()}
    out = {"planner": planner, "protocol": "full image, exact IoU, top-1", "split": "object-wise 5-fold (seed 0)",
           "group_rule": getattr(split, "group_rule", None), "mask_ops": list(ops), "folds": folds,
           "default": default, "synthetic_report_seed": REPORT_SEED, "synthetic_report": rep,
           "grid": [{"settings": t["settings"], "sample": _acc(t["sample"]), "synth_tune": t["synth_tune"]}
                    for t in table]}
    if len(ops) > 1:
        out["synthetic_report_ops"] = rep_ops
    for key, suffix in (("test_accuracy", ""), ("test_accuracy_ops", "_ops")):
        accs = [f[key] for f in folds if key in f]
        if accs:
            out[f"cv_mean{suffix}"], out[f"cv_std{suffix}"] = statistics.mean(accs), statistics.pstdev(accs)
    if dflt:
        for col, suffix in (("sample_id", ""), ("sample", "_ops")):
            if dflt[col] is None or (suffix and len(ops) == 1):
                continue
            per_fold = [_acc(dflt[col], f.test) for f in split.folds]
            out[f"default_fold_mean{suffix}"] = statistics.mean(per_fold)
            out[f"default_fold_std{suffix}"] = statistics.pstdev(per_fold)
            out[f"default_sample_accuracy{suffix}"] = _acc(dflt[col])
    return out


def defaults_figures(planner: str, sample: Path, report_sets: dict[str, Path],
                     ops: tuple[str, ...] = ("id",)) -> dict:
    """The shipped defaults only: per-fold accuracy on the sample and the synthetic report, each
    scene scored over the mask changes ``ops`` (``mask_ops`` in the result)."""
    from toolkit.cornell import CornellDataset, splits

    split = splits.make_object_split(CornellDataset(sample), folds=5, seed=0, val_fraction=0.0)
    c = _correct(planner, {}, sample, ops)
    folds = [_acc(c, f.test) for f in split.folds]
    return {"planner": planner, "protocol": "full image, exact IoU, top-1", "mask_ops": list(ops),
            "split": "object-wise 5-fold (seed 0)", "group_rule": getattr(split, "group_rule", None),
            "fold_accuracies": folds, "fold_mean": statistics.mean(folds), "fold_std": statistics.pstdev(folds),
            "sample_accuracy": _acc(c), "wrong": [i for i, v in c.items() if v < 1.0],
            "synthetic_report_seed": REPORT_SEED,
            "synthetic_report": {k: _acc(_correct(planner, {}, r, ops)) for k, r in report_sets.items()}}


def _settings_default(planner: str) -> dict:
    from toolkit.planners.features import FeaturesConfig
    from toolkit.planners.sbconvnet import SBConvNetConfig
    from toolkit.segment import SegmentConfig

    out = {}
    for key in VARIATIONS[planner]:
        if key.startswith("segment."):
            out[key] = getattr(SegmentConfig(), key.split(".", 1)[1])
        else:
            out[key] = getattr(FeaturesConfig() if planner == "features" else SBConvNetConfig(), key)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cornell", default=str(REPO.parent / "shared" / "data" / "cornell-sample"))
    ap.add_argument("--planner", default="both", choices=["features", "sbconvnet", "segment", "both", "all"])
    ap.add_argument("--per-class", type=int, default=8, help="synthetic scenes per hard class")
    ap.add_argument("--out", default=str(REPO / "eval" / "cv_planners.json"))
    ap.add_argument("--synth-dir", default=None, help="keep the generated synthetic sets here (reused)")
    ap.add_argument("--mask-jitter", action="store_true",
                    help="score every scene over its object mask as segmented, dilated and eroded by 1 px "
                         "(3x the time): the rules chosen are those that hold under the segmentation's uncertainty")
    ap.add_argument("--defaults-only", action="store_true",
                    help="score the shipped defaults only (per-fold sample accuracy, synthetic report)")
    args = ap.parse_args()
    from toolkit.io import atomic_write_json

    planners = {"both": ["features", "sbconvnet"], "all": ["segment", "features", "sbconvnet"]}.get(
        args.planner, [args.planner])
    if args.defaults_only and "segment" in planners:
        planners.remove("segment")
    with tempfile.TemporaryDirectory(prefix="grasptk-cv-") as tmp:
        tmp = args.synth_dir or tmp
        report = _synthetic_sets(Path(tmp) / "report", REPORT_SEED, args.per_class)
        ops = MASK_OPS if args.mask_jitter else ("id",)
        if args.defaults_only:
            results = [defaults_figures(p, Path(args.cornell), report, ops) for p in planners]
            for r in results:
                print(f"{r['planner']} defaults (masks {','.join(ops)}): object-wise 5-fold {100 * r['fold_mean']:.1f} +- "
                      f"{100 * r['fold_std']:.1f} % (folds {[round(100 * a, 1) for a in r['fold_accuracies']]}), "
                      f"sample {100 * r['sample_accuracy']:.1f} %; synthetic seed {REPORT_SEED}: "
                      + ", ".join(f"{k} {100 * v:.0f} %" for k, v in r["synthetic_report"].items()))
            atomic_write_json(Path(args.out), results)
            print(f"wrote {args.out}")
            return 0
        tune = _synthetic_sets(Path(tmp) / "tune", TUNE_SEED, args.per_class)
        results = [run_cv(p, Path(args.cornell), tune, report, ops) for p in planners]
    for r in results:
        if "cv_mean_ops" in r:
            print(f"{r['planner']} over masks {r['mask_ops']}: CV {100 * r['cv_mean_ops']:.1f} +- "
                  f"{100 * r['cv_std_ops']:.1f} %, defaults {100 * r['default_fold_mean_ops']:.1f} +- "
                  f"{100 * r['default_fold_std_ops']:.1f} % per fold")
        print(f"{r['planner']}: object-wise 5-fold CV {100 * r['cv_mean']:.1f} +- {100 * r['cv_std']:.1f} % "
              f"(chosen per fold: {[f['chosen'] for f in r['folds']]}); defaults "
              f"{100 * r['default_fold_mean']:.1f} +- {100 * r['default_fold_std']:.1f} % per fold, "
              f"sample {100 * r['default_sample_accuracy']:.1f} %; synthetic seed {REPORT_SEED}: "
              + ", ".join(f"{k} {100 * v:.0f} %" for k, v in r["synthetic_report"].items()))
    atomic_write_json(Path(args.out), results)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
