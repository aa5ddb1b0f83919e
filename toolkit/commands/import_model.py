"""``grasptk import grconvnet FILE --out RUN_DIR``: import published GR-ConvNet weights as a run.

FILE is the authors' legacy whole-model pickle (e.g. ``epoch_30_iou_0.97``). It is read by a
restricted unpickler (tensors and module attributes only; any other global is refused: a pickle
is code), checked layer by layer against ``grconvnet3`` and written as RUN_DIR (``weights/best.pt``,
``config.yaml``, ``model.json`` with the file's sha256, licence and training facts) for
``grasptk export``, ``predict``, ``plan --planner grconvnet --set source=model:RUN_DIR`` and
``toolkit.models.load``. See :mod:`toolkit.models.grasp_network.importer`.
"""

from __future__ import annotations

import argparse

HELP = "import published GR-ConvNet weights (legacy torch pickle) as a toolkit run directory"

KINDS = ("grconvnet",)


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("kind", choices=KINDS, help="what FILE holds (grconvnet: GR-ConvNet grconvnet3)")
    parser.add_argument("file", metavar="FILE", help="the checkpoint file")
    parser.add_argument("--out", required=True, metavar="RUN_DIR", help="run directory to write")
    parser.add_argument("--width-scale-px", dest="width_scale_px", type=float, default=None,
                        help="decoding width scale recorded in the run (default 150, the reference's; "
                             "the weights were trained with 112)")


def run(args: argparse.Namespace) -> int:
    from toolkit.models.grasp_network.importer import import_grconvnet

    meta = import_grconvnet(args.file, args.out, args.width_scale_px)
    src = meta["source"]
    known = f"published {src['published_name']}" if src["published"] else "NOT a published checkpoint"
    print(f"imported {src['file']} ({src['n_parameters']:,} parameters, sha256 {src['sha256'][:12]}..., {known})")
    print(f"decoding width_scale_px {meta['decode']['width_scale_px']:g} (the reference decodes with 150); "
          f"trained with {meta['training']['train_width_scale_px']:g} (--width-scale-px 112, or the planner's "
          "--set width_scale_px=112)")
    print(f"wrote {args.out}")
    return 0
