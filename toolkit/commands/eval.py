"""``grasptk eval``: the Cornell metric, on a predictions file or on planners run in one go.

Scoring a predictions file::

    grasptk eval --predictions P.jsonl --cornell ROOT [--split S --fold k --part test]
                 [--iou exact|raster] [--top-k K] [--protocol full|crop]
                 [--iou-threshold 0.25] [--angle-threshold 30] --out DIR

writes ``DIR/metrics.json`` (DESIGN.md keys: accuracy, n_images, per_image, iou_mode, ... plus
per-image detail, the resolved options and the inputs) and ``DIR/report.html``. A predictions file
naming an image the dataset lacks, a line that is not JSON, or a grasp missing a field or holding a
non-finite number exits 2 naming the file and line.

Planning and scoring over cross-validation folds::

    grasptk eval --planner features,sbconvnet [--source features=labeller ...] --cornell ROOT
                 [--split S] [--folds all|K] [--protocol full|crop|both] [--iou exact|raster|both]
                 [--iou-threshold 0.25] [--angle-threshold 30] [--set key=value ...] --out eval/NAME/

plans each fold's test scenes with every planner/source, saves the predictions, scores every
protocol x IoU mode, and writes ``metrics.json`` (per fold, mean and std over folds, per object,
per branch, latency per stage), ``summary.md`` and ``report.html``. Without ``--split`` an
object-wise 5-fold split (seed 0) of the root is made and saved as ``DIR/split.json``.
Here ``--set`` goes to the planners' configs; the metric's thresholds are set by
``--iou-threshold`` (a grasp succeeds when its IoU is above it) and ``--angle-threshold``
(degrees, at most) in both modes, and metrics.json states them.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

from toolkit.config import add_config_args, num, resolve, to_dict
from toolkit.data import DATA_HELP
from toolkit.errors import UserError
from toolkit.executor import add_executor_args, executor_from_args, session
from toolkit.metrics import MetricConfig

HELP = "score predictions (JSON Lines) against Cornell ground truth; writes metrics.json and report.html"


@dataclass(frozen=True)
class EvalOptions:
    """Options of the predictions-file mode (``configs/eval.yaml`` lists them); the metric's
    defaults are :class:`toolkit.metrics.MetricConfig`'s, the one home of the literature's values."""

    predictions: str = ""
    cornell: str = ""
    out: str = ""
    split: str = ""
    fold: int = num(0, 0, 1000)
    part: str = "test"
    iou: str = MetricConfig.iou_mode
    top_k: int = num(MetricConfig.top_k, 1, 1000)
    protocol: str = MetricConfig.protocol
    iou_threshold: float = num(MetricConfig.iou_threshold, 0.0, 0.999)
    angle_threshold_deg: float = num(MetricConfig.angle_threshold_deg, 0.0, 90.0)
    crop_size_px: int = num(MetricConfig.crop_size_px, 1, 100_000)


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--predictions", help="predictions file (JSON Lines, one image per line)")
    parser.add_argument("--data", "--cornell", dest="cornell", metavar="ROOT",
                        help="dataset root with the ground truth (" + DATA_HELP + ")")
    parser.add_argument("--split", help="split file (grasptk split); default: every image of the root (with --planner: an "
                             "object-wise 5-fold split of the root, saved as OUT/split.json)")
    parser.add_argument("--fold", type=int, help="fold of the split (default 0)")
    parser.add_argument("--part", choices=["train", "val", "test", "all"], help="part of the fold (default test)")
    parser.add_argument("--iou", choices=["exact", "raster", "both"], help="IoU mode (default exact; both: with --planner)")
    parser.add_argument("--top-k", type=int, dest="top_k", help="also report any-of-top-k (default 1)")
    parser.add_argument("--protocol", choices=["full", "crop", "both"],
                        help="full image (default) or the reference 224 px crop (both: with --planner)")
    parser.add_argument("--iou-threshold", type=float, dest="iou_threshold",
                        help=f"IoU a grasp must exceed (default {MetricConfig.iou_threshold:g}, the literature's)")
    parser.add_argument("--angle-threshold", type=float, dest="angle_threshold_deg", metavar="DEG",
                        help=f"largest angle difference, degrees (default {MetricConfig.angle_threshold_deg:g}, "
                             "the literature's)")
    parser.add_argument("--out", help="output folder (metrics.json, report.html)")
    g = parser.add_argument_group("planning and scoring in one go")
    g.add_argument("--planner", help="comma-separated planners to run (features, sbconvnet, primitives, cutting_plane)")
    g.add_argument("--source", action="append", default=[], metavar="PLANNER=SOURCE",
                   help="a source for one planner (repeatable; several give several runs), e.g. features=model:m.onnx")
    g.add_argument("--folds", default="all", help="'all' or one fold index (default all)")
    g.add_argument("--workers", type=int, default=1, help="processes for planning (default 1)")
    g.add_argument("--no-progress", dest="progress", action="store_false", help="no progress bars")
    add_executor_args(parser)
    add_config_args(parser)


def options_from_args(args: argparse.Namespace) -> EvalOptions:
    keys = ("predictions", "cornell", "out", "split", "fold", "part", "iou", "top_k", "protocol", "iou_threshold",
            "angle_threshold_deg")
    opts = resolve(EvalOptions, args, {k: getattr(args, k, None) for k in keys})
    for key in ("predictions", "cornell", "out"):
        if not getattr(opts, key):
            raise UserError(f"--{key} is required")
    return opts


def _modes(value: str | None, allowed: tuple[str, ...], default: str) -> list[str]:
    v = value or default
    return list(allowed) if v == "both" else [v]


def report_unscored(no_ground_truth: list[str], unreadable: dict[str, str]) -> None:
    """Print the images left out of the scores: each unreadable ground-truth file's error, and
    how many had no positive rectangle."""
    for image_id, error in unreadable.items():
        print(f"not scored {image_id}: {error}", file=sys.stderr)
    empty = [i for i in no_ground_truth if i not in unreadable]
    if empty:
        print(f"{len(empty)} image(s) had no positive rectangle and were not scored: {', '.join(empty[:10])}"
              + (" ..." if len(empty) > 10 else ""), file=sys.stderr)


def metric_config(**fields):
    """:class:`toolkit.metrics.MetricConfig` from ``fields``; a value out of range is a UserError."""
    try:
        return MetricConfig(**fields)
    except ValueError as exc:
        raise UserError(str(exc)) from None


def metric_thresholds(args: argparse.Namespace) -> dict:
    """The metric thresholds given on the command line (``--iou-threshold``,
    ``--angle-threshold``) as MetricConfig fields, checked (:func:`metric_config`)."""
    given = {k: v for k in ("iou_threshold", "angle_threshold_deg") if (v := getattr(args, k, None)) is not None}
    metric_config(**given)
    return given


def run_planners(args: argparse.Namespace) -> int:
    """``--planner`` mode: plan and score over folds (see the module docstring)."""
    from toolkit.cornell.splits import check_split_ids, load_split, make_object_split, save_split
    from toolkit.data import open_dataset
    from toolkit.evaluation import evaluate_planners, parse_run_specs, resolve_run_configs

    if not args.cornell or not args.out:
        raise UserError("--cornell and --out are required")
    thresholds = metric_thresholds(args)
    specs = parse_run_specs(args.planner, args.source)
    configs = resolve_run_configs(specs, args.config, args.overrides)
    out = Path(args.out)
    ds = open_dataset(args.cornell)
    if args.split:
        split = load_split(args.split)
    else:
        split = make_object_split(ds, folds=5, seed=0)
        save_split(split, out / "split.json")
    n_folds = len(split.folds)
    if args.folds == "all":
        folds = list(range(n_folds))
    else:
        try:
            folds = [int(args.folds)]
        except ValueError:
            raise UserError(f"--folds must be 'all' or a fold index, got {args.folds!r}") from None
        if not 0 <= folds[0] < n_folds:
            raise UserError(f"--folds {folds[0]}: the split has folds 0..{n_folds - 1}")
    check_split_ids(split, ds, folds, args.part or "test", args.split)  # before anything is planned
    protocols = _modes(args.protocol, ("full", "crop"), "full")
    ious = _modes(args.iou, ("exact", "raster"), "exact")
    executor = executor_from_args(args)
    with session(executor):  # one Ray start for every planner and fold
        metrics = evaluate_planners(args.cornell, specs, split, folds, out, protocols=protocols, iou_modes=ious,
                                    overrides=args.overrides, workers=args.workers, progress=args.progress,
                                    part=args.part or "test", top_k=args.top_k or 1,
                                    metric_overrides=thresholds, configs=configs, executor=executor)
    from toolkit.commands.bench import format_table

    print(format_table(metrics["summary"]) if metrics["summary"] else "no run could be made")
    for s in metrics["skipped"]:
        print(f"skipped {s['run']}: {s['reason']}")
    report_unscored([], metrics.get("unreadable_ground_truth", {}))
    for r in metrics["runs"]:
        if r.get("unplanned"):
            print(f"{r['run']}: {sum(r['unplanned'].values())} scene(s) without a grasp (failures; see summary.md)")
    print(f"wrote {out / 'metrics.json'}, {out / 'summary.md'} and {out / 'report.html'}")
    return 0


def run(args: argparse.Namespace) -> int:
    if args.planner:
        if args.predictions:
            raise UserError("give either --predictions (score a file) or --planner (plan and score), not both")
        return run_planners(args)
    from toolkit.evaluation import score_predictions_file

    opts = options_from_args(args)
    if "both" in (opts.iou, opts.protocol):
        raise UserError("'both' is for --planner runs; score a predictions file once per mode")
    cfg = metric_config(iou_threshold=opts.iou_threshold, angle_threshold_deg=opts.angle_threshold_deg,
                        iou_mode=opts.iou, top_k=opts.top_k, protocol=opts.protocol, crop_size_px=opts.crop_size_px)
    result, unreadable = score_predictions_file(opts.predictions, opts.cornell, opts.out, cfg,
                                                split=opts.split or None, fold=opts.fold, part=opts.part,
                                                options=to_dict(opts))
    print(f"accuracy {result.accuracy:.4f} ({result.n_success}/{result.n_images}, top-1, {cfg.iou_mode} IoU, "
          f"{cfg.protocol} protocol); top-{cfg.top_k}: {result.accuracy_top_k:.4f}")
    if result.missing_predictions:
        print(f"{len(result.missing_predictions)} image(s) had no prediction and count as failures")
    report_unscored(result.no_ground_truth, unreadable)
    out = Path(opts.out)
    print(f"wrote {out / 'metrics.json'} and {out / 'report.html'}")
    return 0
