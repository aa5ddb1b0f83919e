"""Object-wise nested CV of how the point-cloud planners' grasps are drawn as Cornell rectangles.

    python scripts/tune_cornell_drawing.py EVAL_DIR [EVAL_DIR ...] --cornell ROOT --split SPLIT

Each ``EVAL_DIR`` is a ``grasptk eval --planner primitives,cutting_plane`` output (its
``predictions/<planner>/fold*.jsonl``) made with ``scene_opening_scale: 1.0``; the directories
may differ in a planning setting (say ``scene_segment.min_height_m``), named by ``--labels``.
The top-1 grasp of every scene is redrawn (as :func:`toolkit.planners.common3d.project_grasp`
does) for each ``scene_opening_scale`` x ``scene_jaw`` x directory; for each test fold the
combination with the best accuracy on the other folds' scenes is chosen and scored on the test
fold (full image, exact IoU, top-1). Prints the nested-CV accuracy per planner, each fold's
choice and the choice on all scenes (what the defaults are set to).

With ``--synth EVAL_DIR=ROOT`` (repeatable; the same planners run with the same setting on a
``grasptk synth`` root, e.g. one of the default classes and one of ``configs/synth-hard.yaml``)
a combination is judged by the mean of its accuracy on the sample's training folds and its
accuracy on every synthetic set (the project's rule: never the sample alone); the synthetic
sets are tuning data only, the sample's test fold is never seen by the choice.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
from pathlib import Path

import numpy as np

from toolkit.cornell import CornellDataset
from toolkit.cornell.splits import load_split
from toolkit.geometry import Grasp2D
from toolkit.metrics import MetricConfig, evaluate

SCALES = (1.0, 1.3, 1.6, 2.0, 2.5)
JAWS = ("gripper", "half_opening")


def redraw(rec: dict, scale: float, jaw: str) -> list[Grasp2D]:
    """The record's top-1 grasp drawn with ``scale`` and ``jaw`` (from its contact pixels)."""
    if not rec["grasps"]:
        return []
    g = rec["grasps"][0]
    (x0, y0), (x1, y1) = g["contacts_px"]
    sep = math.hypot(x1 - x0, y1 - y0)
    margin = g["width"] - sep + (scale - 1.0) * sep
    opening = sep + margin
    height = opening / 2.0 if jaw == "half_opening" else g["height"]
    return [Grasp2D((x0 + x1) / 2.0, (y0 + y1) / 2.0, g["angle_rad"], opening, max(height, 1.0), g["score"])]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("dirs", nargs="+")
    ap.add_argument("--labels", nargs="*", default=None)
    ap.add_argument("--cornell", required=True)
    ap.add_argument("--split", required=True)
    ap.add_argument("--synth", action="append", default=[], metavar="EVAL_DIR=ROOT",
                    help="a synthetic set's eval output and its root (repeatable)")
    args = ap.parse_args()
    labels = args.labels or args.dirs
    ds = CornellDataset(args.cornell)
    gts = {s.id: s.positive_corners() for s in ds}
    split = load_split(args.split)
    folds = [list(f.test) for f in split.folds]
    synth = []
    for item in args.synth:
        d, _, root = item.partition("=")
        if len(args.dirs) != 1:
            raise SystemExit("--synth goes with one sample EVAL_DIR")
        synth.append((d, {s.id: s.positive_corners() for s in CornellDataset(root)}))

    def records(d, planner):
        return {json.loads(line)["image"]: json.loads(line)
                for f in sorted(Path(d, "predictions", planner).glob("fold*.jsonl")) for line in open(f)}

    for planner in ("primitives", "cutting_plane"):
        recs = {lab: records(d, planner) for d, lab in zip(args.dirs, labels)}
        syn_recs = [(records(d, planner), g) for d, g in synth]
        combos = list(itertools.product(labels, SCALES, JAWS))

        def acc(combo, ids, recs=recs, gts=gts):
            lab, scale, jaw = combo
            preds = {i: redraw(recs[lab][i], scale, jaw) for i in ids if i in recs[lab]}
            return evaluate(preds, {i: gts[i] for i in ids}, MetricConfig()).accuracy

        def syn_acc(combo, syn_recs=syn_recs):
            return [acc(combo, sorted(r), {combo[0]: r}, g) for r, g in syn_recs]

        def judged(combo, ids):
            return float(np.mean([acc(combo, ids), *syn_acc(combo)]))

        per_fold, choices = [], []
        for k, test in enumerate(folds):
            train = [i for j, f in enumerate(folds) if j != k for i in f]
            best = max(combos, key=lambda c: (judged(c, train), -combos.index(c)))
            choices.append(best)
            per_fold.append(acc(best, test))
        everything = [i for f in folds for i in f]
        overall = max(combos, key=lambda c: (judged(c, everything), -combos.index(c)))
        if synth:
            print(f"  synthetic accuracy of the overall choice: {[round(100 * a, 1) for a in syn_acc(overall)]}")
        print(f"{planner}: nested CV {100 * np.mean(per_fold):.1f} % +- {100 * np.std(per_fold, ddof=1):.1f} "
              f"(folds {[round(100 * a, 1) for a in per_fold]}), choices {choices}")
        print(f"  chosen on all scenes: {overall}, accuracy there {100 * acc(overall, everything):.1f} %")


if __name__ == "__main__":
    main()
