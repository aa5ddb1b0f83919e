"""``grasptk bench grconvnet``: latency of the published GR-ConvNet through the toolkit, CPU.

The checkpoint (default: the shared ``epoch_30_iou_0.97``) is imported into a temporary run and
exported to ONNX. Timed, after a warm-up, with ``--threads`` intra-op threads (default 1):

* ``forward 224``: one 1x4x224x224 input through PyTorch and through the ONNX bundle;
* ``forward 480x640``: the whole frame through PyTorch (the fully convolutional network accepts
  it; the reference measured 292-442 ms there);
* ``scene crop``: a whole grconvnet planner call per Cornell scene, ``protocol: crop`` (images
  read, reference preprocessing, forward, reference decoding), PyTorch;
* ``scene full``: the same with ``protocol: full`` (nine 224 px windows).

``--quick`` times 3 calls and 2 scenes (a smoke test, not the figure).
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np

from toolkit.benchmarks import time_calls_ms
from toolkit.errors import UserError

HELP = "GR-ConvNet latency: forward 224 (torch, ONNX), forward 480x640, per scene crop and full (median, p95)"


def _shared() -> Path:
    return Path(os.environ.get("GRASPTK_SHARED_DATA", Path(__file__).resolve().parents[2].parent / "shared" / "data"))


def configure(parser) -> None:
    shared = _shared()
    parser.add_argument("--weights", default=str(shared / "weights" / "grconvnet3-cornell-rgbd-ch16" / "epoch_30_iou_0.97"),
                        help="GR-ConvNet legacy checkpoint (default: the shared epoch_30)")
    parser.add_argument("--cornell", default=str(shared / "cornell-sample"), help="Cornell root for per-scene timing")
    parser.add_argument("--scenes", type=int, default=10, help="scenes timed per protocol (default 10)")
    parser.add_argument("--threads", type=int, default=1, help="intra-op threads (default 1)")


def _row(stage: str, backend: str, t: np.ndarray, note: str = "") -> dict:
    return {"stage": stage, "backend": backend, "median_ms": float(np.median(t)),
            "p95_ms": float(np.percentile(t, 95)), "n": int(len(t)), "note": note}


def run(args) -> list[dict]:
    import torch

    from toolkit.data import open_dataset
    from toolkit.models.grasp_network import export_bundle, load_bundle
    from toolkit.models.grasp_network.bundle import OnnxGraspNetPredictor
    from toolkit.models.grasp_network.importer import import_grconvnet
    from toolkit.planners import common
    from toolkit.planners.grconvnet import GRConvNetConfig, GRConvNetPlanner

    quick = bool(getattr(args, "quick", False))
    repeat = getattr(args, "repeat", None) or (3 if quick else 20)
    n_scenes = 2 if quick else args.scenes
    if not Path(args.weights).is_file():
        raise UserError(f"{args.weights}: GR-ConvNet checkpoint not found (--weights FILE)")
    torch.set_num_threads(max(1, args.threads))
    rows = []
    with tempfile.TemporaryDirectory(prefix="grasptk-bench-grconvnet-") as tmp:
        run_dir = Path(tmp) / "run"
        import_grconvnet(args.weights, run_dir)
        export_bundle(run_dir)
        torch_pred = load_bundle(run_dir)
        onnx_pred = OnnxGraspNetPredictor(run_dir / "export", threads=args.threads)
        x = np.random.default_rng(0).normal(0, 0.3, (1, 4, 224, 224)).astype(np.float32)
        rows.append(_row("forward 224", "torch", time_calls_ms(lambda: torch_pred._run(x), repeat, warmup=2)))
        rows.append(_row("forward 224", "onnx", time_calls_ms(lambda: onnx_pred._run(x), repeat, warmup=2)))
        big = np.random.default_rng(1).normal(0, 0.3, (1, 4, 480, 640)).astype(np.float32)
        with torch.no_grad():
            rows.append(_row("forward 480x640", "torch",
                             time_calls_ms(lambda: torch_pred.model(torch.from_numpy(big)), max(3, repeat // 4), warmup=2),
                             "whole frame; output 4x480x640"))
        ds = open_dataset(args.cornell)
        ids = list(ds.ids)[:n_scenes]
        planner = GRConvNetPlanner()
        common.clear_predictor_cache()
        common._PREDICTORS[str(run_dir)] = torch_pred  # the timed planner uses the loaded model
        for protocol in ("crop", "full"):
            cfg = GRConvNetConfig(source=f"model:{run_dir}", protocol=protocol, top_k=1)
            planner.plan_scene(ds.scene(ids[0]), cfg)  # warm-up
            t = []
            for i in ids:
                scene = ds.scene(i)  # fresh scene: images are read inside the timed call
                t0 = time.perf_counter()
                planner.plan_scene(scene, cfg)
                t.append((time.perf_counter() - t0) * 1e3)
            rows.append(_row(f"scene {protocol}", "torch", np.asarray(t),
                             "read + preprocess + forward + decode" + (", 9 windows" if protocol == "full" else "")))
        common.clear_predictor_cache()
    for r in rows:
        r["threads"] = args.threads
    return rows
