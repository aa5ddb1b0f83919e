"""``grasptk eval``: score a predictions file against a Cornell-layout root with the Cornell metric.

    grasptk eval --predictions P.jsonl --cornell ROOT [--split S --fold k --part test]
                 [--iou exact|raster] [--top-k K] [--protocol full|crop] --out DIR

Writes ``DIR/metrics.json`` (DESIGN.md keys: accuracy, n_images, per_image, iou_mode, ... plus
per-image detail, the resolved options and the inputs) and ``DIR/report.html``. A predictions file
naming an image the dataset lacks, a line that is not JSON, or a grasp missing a field or holding a
non-finite number exits 2 naming the file and line.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

from toolkit import __version__
from toolkit.config import add_config_args, resolve, to_dict
from toolkit.errors import UserError
from toolkit.io import atomic_write_json

HELP = "score predictions (JSON Lines) against Cornell ground truth; writes metrics.json and report.html"


@dataclass(frozen=True)
class EvalOptions:
    predictions: str = ""
    cornell: str = ""
    out: str = ""
    split: str = ""
    fold: int = 0
    part: str = "test"
    iou: str = "exact"
    top_k: int = 1
    protocol: str = "full"
    iou_threshold: float = 0.25
    angle_threshold_deg: float = 30.0
    crop_size_px: int = 224


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--predictions", help="predictions file (JSON Lines, one image per line)")
    parser.add_argument("--cornell", help="Cornell-layout root with the ground truth")
    parser.add_argument("--split", help="split file (grasptk split); default: every image of the root")
    parser.add_argument("--fold", type=int, help="fold of the split (default 0)")
    parser.add_argument("--part", choices=["train", "val", "test", "all"], help="part of the fold (default test)")
    parser.add_argument("--iou", choices=["exact", "raster"], help="IoU mode (default exact)")
    parser.add_argument("--top-k", type=int, dest="top_k", help="also report any-of-top-k (default 1)")
    parser.add_argument("--protocol", choices=["full", "crop"], help="full image (default) or the reference 224 px crop")
    parser.add_argument("--out", help="output folder (metrics.json, report.html)")
    add_config_args(parser)


def options_from_args(args: argparse.Namespace) -> EvalOptions:
    keys = ("predictions", "cornell", "out", "split", "fold", "part", "iou", "top_k", "protocol")
    opts = resolve(EvalOptions, args, {k: getattr(args, k, None) for k in keys})
    for key in ("predictions", "cornell", "out"):
        if not getattr(opts, key):
            raise UserError(f"--{key} is required")
    return opts


def scored_ids(dataset, split_path: str, fold: int, part: str) -> list[str]:
    """Image ids to score: a split part, or every scene of the dataset."""
    if not split_path:
        return list(dataset.ids)
    from toolkit.cornell.splits import load_split

    ids = load_split(split_path).part(fold, part)
    unknown = [i for i in ids if i not in dataset]
    if unknown:
        raise UserError(f"{split_path}: {len(unknown)} image(s) of fold {fold} {part} are not in {dataset.root} "
                        f"(first: {unknown[0]})")
    if not ids:
        raise UserError(f"{split_path}: fold {fold} part {part!r} is empty")
    return ids


def run(args: argparse.Namespace) -> int:
    from toolkit.cornell import CornellDataset
    from toolkit.metrics import MetricConfig, evaluate
    from toolkit.predictions import read_predictions
    from toolkit.report import write_scoring_report

    opts = options_from_args(args)
    try:
        cfg = MetricConfig(iou_threshold=opts.iou_threshold, angle_threshold_deg=opts.angle_threshold_deg,
                           iou_mode=opts.iou, top_k=opts.top_k, protocol=opts.protocol, crop_size_px=opts.crop_size_px)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    dataset = CornellDataset(opts.cornell)
    predictions = read_predictions(opts.predictions, known_ids=dataset.ids)
    ids = scored_ids(dataset, opts.split, opts.fold, opts.part)
    ground_truth = {i: dataset.scene(i).positive_corners() for i in ids}
    result = evaluate(predictions, ground_truth, cfg, image_ids=ids)
    out = Path(opts.out)
    metrics = result.to_json()
    metrics.update({
        "predictions": str(Path(opts.predictions).resolve()),
        "cornell": str(Path(opts.cornell).resolve()),
        "split": opts.split or None, "fold": opts.fold if opts.split else None,
        "part": opts.part if opts.split else "all",
        "ignored_predictions": sorted(set(predictions) - set(ids)),
        "options": to_dict(opts), "toolkit_version": __version__,
    })
    atomic_write_json(out / "metrics.json", metrics)
    facts = {"predictions": opts.predictions, "dataset": opts.cornell,
             "images": f"{result.n_images} scored ({'split ' + opts.split + f' fold {opts.fold} {opts.part}' if opts.split else 'all scenes'})",
             "metric": f"IoU > {cfg.iou_threshold} ({cfg.iou_mode}), angle <= {cfg.angle_threshold_deg} deg, protocol {cfg.protocol}"}
    write_scoring_report(out, result, predictions, ground_truth, lambda i: dataset.scene(i).rgb(), facts,
                         label=Path(opts.predictions).stem)
    print(f"accuracy {result.accuracy:.4f} ({result.n_success}/{result.n_images}, top-1, {cfg.iou_mode} IoU, "
          f"{cfg.protocol} protocol); top-{cfg.top_k}: {result.accuracy_top_k:.4f}")
    if result.missing_predictions:
        print(f"{len(result.missing_predictions)} image(s) had no prediction and count as failures")
    print(f"wrote {out / 'metrics.json'} and {out / 'report.html'}")
    return 0
