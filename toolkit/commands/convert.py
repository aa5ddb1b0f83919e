"""``grasptk convert edges|objects|grasps|export-cvat|import-cvat``: Cornell scenes -> label datasets.

    grasptk convert edges --cornell ROOT --out DIR [--split S --fold k] [--part all]
        [--workers N] [--executor local|ray [--address auto|HOST:PORT]]
        [--overwrite] [--strict] [--overlays] [--format yolo|dota]
        [--config configs/convert/edges.yaml] [--set edges.min_edge_len_px=20]
    grasptk convert export-cvat --dataset DIR --out annotations.xml
    grasptk convert import-cvat --dataset DIR --xml annotations.xml

Bad scenes are skipped and listed in ``manifest.json`` (exit 0, warning count printed);
``--strict`` exits 2 at the first one. See :mod:`toolkit.labels.dataset` for the layout.
"""

from __future__ import annotations

import argparse
import sys

from toolkit.config import add_config_args, resolve
from toolkit.data import DATA_HELP
from toolkit.executor import add_executor_args, executor_from_args

HELP = "convert Cornell scenes into label datasets (edges, objects, grasps) and review formats"


def _add_convert_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--data", "--cornell", dest="cornell", required=True, metavar="ROOT", help=DATA_HELP)
    p.add_argument("--out", required=True, metavar="DIR", help="output dataset folder")
    p.add_argument("--split", default=None, metavar="FILE", help="split file (grasptk split); default: seeded image-wise 80/10/10")
    p.add_argument("--fold", type=int, default=0, help="fold of the split file (default 0)")
    p.add_argument("--part", default="split", choices=["split", "train", "val", "test", "all"],
                   help="which part(s) to convert; 'all' puts every scene into train (default: split)")
    p.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    p.add_argument("--overwrite", action="store_true", help="redo scenes finished by an earlier run")
    p.add_argument("--strict", action="store_true", help="stop with exit 2 at the first bad scene")
    p.add_argument("--overlays", action="store_true", help="draw labels into DIR/overlays/ plus a contact sheet")
    p.add_argument("--format", dest="fmt", default="yolo", choices=["yolo", "dota"],
                   help="dota also writes DOTA labels into DIR/labelTxt/")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_executor_args(p)
    add_config_args(p)


def configure(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="convert_kind", metavar="KIND", required=True)
    for kind, text in (("edges", "edge/corner OBB labels of the object outline (feature planner classes)"),
                       ("objects", "axis-aligned household-object boxes (YOLO detect)"),
                       ("grasps", "cpos rectangles as OBB labels (classes grasp / grasp_short)")):
        _add_convert_args(sub.add_parser(kind, help=text, description=text))
    p = sub.add_parser("export-cvat", help="write a dataset's labels as CVAT for images 1.1 XML")
    p.add_argument("--dataset", required=True, metavar="DIR")
    p.add_argument("--out", required=True, metavar="XML")
    p = sub.add_parser("import-cvat", help="rewrite a dataset's labels from corrected CVAT 1.1 XML")
    p.add_argument("--dataset", required=True, metavar="DIR")
    p.add_argument("--xml", required=True, metavar="XML")


def _config(args: argparse.Namespace):
    from toolkit.labels.dataset import ConvertConfig

    return resolve(ConvertConfig, args, default=f"convert/{args.convert_kind}")


def run(args: argparse.Namespace) -> int:
    kind = args.convert_kind
    if kind == "export-cvat":
        from toolkit.labels.review import export_cvat

        res = export_cvat(args.dataset, args.out)
        print(f"wrote {res['path']}: {res['images']} images, {res['boxes']} boxes")
        return 0
    if kind == "import-cvat":
        from toolkit.labels.review import import_cvat

        res = import_cvat(args.dataset, args.xml)
        print(f"rewrote labels of {res['images']} images ({res['boxes']} boxes) in {args.dataset}")
        return 0
    from toolkit.executor import ExecutorStats
    from toolkit.labels.dataset import run_conversion

    stats = ExecutorStats()
    manifest = run_conversion(kind, args.cornell, args.out, _config(args), split=args.split,
                              fold=args.fold, part=args.part, workers=args.workers,
                              overwrite=args.overwrite, strict=args.strict, overlays=args.overlays,
                              fmt=args.fmt, progress=not args.no_progress and sys.stderr.isatty(),
                              executor=executor_from_args(args), stats=stats)
    counts = ", ".join(f"{k} {v}" for k, v in manifest["counts"].items() if v)
    print(f"{kind}: {manifest['n_scenes']} scenes ({manifest['n_resumed']} already done) -> {args.out}"
          f"{'; ' + counts if counts else ''}")
    if args.executor != "local" or stats.n_worker_deaths:
        print(f"executor: {stats.summary()}")
    n_warn = len(manifest["skipped"]) + len(manifest["warnings"])
    for w in manifest["warnings"]:
        print(f"warning: {w}", file=sys.stderr)
    for s in manifest["skipped"][:20]:
        print(f"warning: skipped {s['scene']}: {s['reason']}", file=sys.stderr)
    if n_warn:
        print(f"{n_warn} warning(s); {len(manifest['skipped'])} scene(s) skipped (see manifest.json)",
              file=sys.stderr)
    return 0
