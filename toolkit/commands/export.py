"""``grasptk export RUN_DIR --format onnx [--imgsz N]``: write ``RUN_DIR/export/`` (model.onnx + model.json).

Options can also come from ``--config FILE`` (keys run_dir, format, imgsz, opset) and ``--set``.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

from toolkit.config import add_config_args, num, resolve
from toolkit.errors import UserError
from toolkit.export import FORMATS

HELP = "export a training run to an ONNX bundle (model.onnx + model.json) usable without ultralytics"


@dataclass(frozen=True)
class ExportOptions:
    run_dir: str = ""
    format: str = "onnx"
    imgsz: int | None = num(None, 32, 8192)
    opset: int | None = num(None, 7, 30)


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run_dir", nargs="?", metavar="RUN_DIR", help="a training/<run> folder")
    parser.add_argument("--format", choices=FORMATS, help="export format (default onnx)")
    parser.add_argument("--imgsz", type=int, help="square input size (default: training imgsz)")
    parser.add_argument("--opset", type=int, help="ONNX opset (default: Ultralytics' choice)")
    add_config_args(parser)


def run(args: argparse.Namespace) -> int:
    from toolkit.export import export_run

    opts = resolve(ExportOptions, args, {k: getattr(args, k, None) for k in ("run_dir", "format", "imgsz", "opset")})
    if not opts.run_dir:
        raise UserError("RUN_DIR is required: grasptk export training/<run>")
    from toolkit.models.grasp_network import export_bundle, is_grasp_network_checkpoint

    best = Path(opts.run_dir) / "weights" / "best.pt"
    if best.is_file() and is_grasp_network_checkpoint(best):
        if opts.format != "onnx":
            raise UserError(f"grasp-network runs export to onnx only, not {opts.format!r}")
        out = export_bundle(opts.run_dir, opset=opts.opset or 17)
    else:
        out = export_run(opts.run_dir, opts.format, opts.imgsz, opts.opset)
    print(f"wrote {out / 'model.onnx'} and {out / 'model.json'}")
    return 0
