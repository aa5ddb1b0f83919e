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

Usage::

    PYTHONPATH=. python scripts/cv_planners.py [--cornell ROOT] [--out eval/cv_planners.json]
        [--planner features|sbconvnet|segment|both|all] [--per-class 8] [--synth-dir DIR]
        [--defaults-only]
"""

from __future__ import annotations

import argparse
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


def _correct(planner: str, settings: dict, root: Path) -> dict[str, float]:
    """Top-1 correctness per scene id (1.0 / 0.0; for ``segment`` the mean over both planners)."""
    import functools

    from toolkit.cornell import CornellDataset
    from toolkit.metrics import MetricConfig, evaluate
    from toolkit.planners import common
    from toolkit.planners.features import FeaturesConfig, FeaturesPlanner
    from toolkit.planners.sbconvnet import SBConvNetConfig, SBConvNetPlanner
    from toolkit.segment import SegmentConfig

    seg = {k.split(".", 1)[1]: v for k, v in settings.items() if k.startswith("segment.")}
    own = {k: v for k, v in settings.items() if not k.startswith("segment.")}
    runs = [(FeaturesPlanner(), FeaturesConfig), (SBConvNetPlanner(), SBConvNetConfig)]
    if planner != "segment":
        runs = [runs[0]] if planner == "features" else [runs[1]]
    orig = common.planner_object_mask
    if seg:
        common.planner_object_mask = functools.partial(orig, config=SegmentConfig(**seg))
    try:
        ds = CornellDataset(root)
        out = {}
        for i in ds.ids:
            sc = ds.scene(i)
            ok = []
            for p, C in runs:
                r = p.plan_scene(sc, C(**own))
                ok.append(float(evaluate({i: r.grasps}, {i: sc.positive_corners()}, MetricConfig(top_k=1)).accuracy >= 1.0))
            out[i] = sum(ok) / len(ok)
    finally:
        common.planner_object_mask = orig
    return out


def _acc(correct: dict[str, bool], ids=None) -> float:
    ids = list(correct) if ids is None else list(ids)
    return sum(correct[i] for i in ids) / max(len(ids), 1)


def run_cv(planner: str, sample: Path, tune_sets: dict[str, Path], report_sets: dict[str, Path]) -> dict:
    from toolkit.cornell import CornellDataset, splits

    split = splits.make_object_split(CornellDataset(sample), folds=5, seed=0, val_fraction=0.0)
    settings = _settings(planner)
    table = []
    for s in settings:
        sample_c = _correct(planner, s, sample)
        synth_c = {k: _correct(planner, s, r) for k, r in tune_sets.items()}
        synth_acc = statistics.mean(_acc(c) for c in synth_c.values())
        table.append({"settings": s, "sample": sample_c, "synth_tune": synth_acc})
        print(f"{planner} {s}: sample {_acc(sample_c):.3f} synthetic(seed {TUNE_SEED}) {synth_acc:.3f}", flush=True)
    folds = []
    for k, fold in enumerate(split.folds):
        test = list(fold.test)
        train = [i for i in sample_c if i not in set(test)]
        best = max(table, key=lambda t: (0.5 * _acc(t["sample"], train) + 0.5 * t["synth_tune"]))
        folds.append({"fold": k, "chosen": best["settings"], "test_ids": test,
                      "test_accuracy": _acc(best["sample"], test)})
    default: dict = {}
    dflt = next((t for t in table if t["settings"] == default), None)
    dflt_folds = [_acc(dflt["sample"], f.test) for f in split.folds] if dflt else []
    rep = {k: _acc(_correct(planner, default, r)) for k, r in report_sets.items()}
    accs = [f["test_accuracy"] for f in folds]
    return {"planner": planner, "protocol": "full image, exact IoU, top-1", "split": "object-wise 5-fold (seed 0)",
            "group_rule": getattr(split, "group_rule", None),
            "cv_mean": statistics.mean(accs), "cv_std": statistics.pstdev(accs), "folds": folds,
            "default": default, "default_fold_mean": statistics.mean(dflt_folds) if dflt_folds else None,
            "default_fold_std": statistics.pstdev(dflt_folds) if dflt_folds else None,
            "default_sample_accuracy": _acc(dflt["sample"]) if dflt else None,
            "synthetic_report_seed": REPORT_SEED, "synthetic_report": rep,
            "grid": [{"settings": t["settings"], "sample": _acc(t["sample"]), "synth_tune": t["synth_tune"]}
                     for t in table]}


def defaults_figures(planner: str, sample: Path, report_sets: dict[str, Path]) -> dict:
    """The shipped defaults only: per-fold accuracy on the sample and the synthetic report."""
    from toolkit.cornell import CornellDataset, splits

    split = splits.make_object_split(CornellDataset(sample), folds=5, seed=0, val_fraction=0.0)
    c = _correct(planner, {}, sample)
    folds = [_acc(c, f.test) for f in split.folds]
    return {"planner": planner, "protocol": "full image, exact IoU, top-1",
            "split": "object-wise 5-fold (seed 0)", "group_rule": getattr(split, "group_rule", None),
            "fold_accuracies": folds, "fold_mean": statistics.mean(folds), "fold_std": statistics.pstdev(folds),
            "sample_accuracy": _acc(c), "wrong": [i for i, v in c.items() if not v],
            "synthetic_report_seed": REPORT_SEED,
            "synthetic_report": {k: _acc(_correct(planner, {}, r)) for k, r in report_sets.items()}}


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
        if args.defaults_only:
            results = [defaults_figures(p, Path(args.cornell), report) for p in planners]
            for r in results:
                print(f"{r['planner']} defaults: object-wise 5-fold {100 * r['fold_mean']:.1f} +- "
                      f"{100 * r['fold_std']:.1f} % (folds {[round(100 * a, 1) for a in r['fold_accuracies']]}), "
                      f"sample {100 * r['sample_accuracy']:.1f} %; synthetic seed {REPORT_SEED}: "
                      + ", ".join(f"{k} {100 * v:.0f} %" for k, v in r["synthetic_report"].items()))
            atomic_write_json(Path(args.out), results)
            print(f"wrote {args.out}")
            return 0
        tune = _synthetic_sets(Path(tmp) / "tune", TUNE_SEED, args.per_class)
        results = [run_cv(p, Path(args.cornell), tune, report) for p in planners]
    for r in results:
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
