"""GR-ConvNet alone as a planner: a grasp network's top peaks, in full-image pixels.

``grasptk plan --planner grconvnet --cornell ROOT --set source=model:RUN_DIR --set protocol=crop``

The model is any grasp-network run, bundle or imported run (:func:`toolkit.models.load`); its
own preprocessing and decoding profiles apply (an imported GR-ConvNet: the reference's).

* ``protocol: crop`` is the **reference evaluation protocol**: one window of the model's crop
  size centred on the scene's ground truth (:func:`toolkit.metrics.reference_crop_centre`), as
  the published tables do. It reads the labels, so it measures the network, not a deployable
  planner; score it with ``grasptk eval --protocol crop``. A scene without ground truth gets the
  image centre (``info.window = "image centre"``).
* ``protocol: full`` sees the whole image through a **tiling**: windows of the crop size on a
  grid that covers the image with the fewest windows per axis (``ceil(side / crop)``, spread
  evenly from edge to edge: tops 0/128/256 and lefts 0/208/416 for 480x640 and 224 px), each
  preprocessed and normalised on its own; every window's peaks are mapped to image pixels, merged
  best quality first, and a peak within ``min_distance_px`` of a better one from another window
  is dropped. Score it with ``grasptk eval --protocol full``. (Feeding the whole 480x640 frame
  through the fully convolutional network was measured at 17-50 % with the reference code: the
  network only saw GT-centred crops in training.)

A network trained with ``protocol: full`` (whole letterboxed images) is run once on the whole
image whatever ``protocol`` says.

``width_scale_px`` overrides the model's decoding scale: the published weights decode with the
reference's 150 but were trained with 112 (``--set width_scale_px=112`` is the fix).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Any, ClassVar

from toolkit.config import num
from toolkit.errors import UserError
from toolkit.geometry import Grasp2D
from toolkit.planners import common
from toolkit.planners.base import PlanResult

__all__ = ["GRConvNetConfig", "GRConvNetPlanner", "tile_origins", "merge_tiles"]

PROTOCOLS = ("crop", "full")


@dataclass(frozen=True)
class GRConvNetConfig:
    """Options of the grconvnet planner (``configs/plan/grconvnet.yaml``).

    Attributes:
        source: ``model:PATH`` (a grasp-network run, bundle or imported run); required.
        protocol: ``crop`` (GT-centred window, the reference protocol) or ``full`` (tiling).
        width_scale_px: decoding width scale (input px per width-map unit); None = the model's.
        top_k: grasps kept per scene.
        conf: minimum peak quality (exclusive), on top of the decoding's own threshold; None = none.
        min_distance_px: ``full``: a peak this close (Chebyshev, px) to a better one of another
            window is dropped; None = the model's decoding ``min_distance_px``.
    """

    source: str = ""
    protocol: str = "crop"
    width_scale_px: float | None = num(None, 0.001, 1e5)
    top_k: int = num(5, 1, 1000)
    conf: float | None = num(None, 0.0, 1.0)
    min_distance_px: float | None = num(None, 1.0, 1e5)

    def __post_init__(self) -> None:
        if self.protocol not in PROTOCOLS:
            raise ValueError(f"protocol must be one of {', '.join(PROTOCOLS)}, got {self.protocol!r}")
        if self.source and not self.source.startswith("model:"):
            raise ValueError(f"source must be model:PATH, got {self.source!r}")
        if self.width_scale_px is not None and self.width_scale_px <= 0:
            raise ValueError(f"width_scale_px must be > 0, got {self.width_scale_px}")
        if self.top_k < 1:
            raise ValueError(f"top_k must be >= 1, got {self.top_k}")


def tile_origins(image_hw: tuple[int, int], size: int) -> list[tuple[int, int]]:
    """Top-left ``(left, top)`` of the tiling windows (module docstring), row by row.

    Args:
        image_hw: ``(H, W)``.
        size: window side (px), at most ``min(H, W)``.

    Returns:
        ``ceil(H / size) * ceil(W / size)`` integer origins.
    """
    h, w = image_hw
    if size > min(h, w):
        raise UserError(f"a {size} px window does not fit a {w}x{h} image")

    def axis(n_px: int) -> list[int]:
        n = math.ceil(n_px / size)
        return [0] if n == 1 else [round(i * (n_px - size) / (n - 1)) for i in range(n)]

    return [(left, top) for top in axis(h) for left in axis(w)]


def merge_tiles(per_tile: list[list[Grasp2D]], min_distance_px: float, top_k: int) -> list[Grasp2D]:
    """Grasps of several windows, best first; a grasp within ``min_distance_px`` (Chebyshev) of a
    better one from another window is dropped.

    Args:
        per_tile: each window's grasps in image pixels.
        min_distance_px: suppression radius.
        top_k: maximum number kept.
    """
    tagged = sorted(((g, t) for t, gs in enumerate(per_tile) for g in gs), key=lambda gt: -gt[0].score)
    kept: list[tuple[Grasp2D, int]] = []
    for g, t in tagged:
        if len(kept) >= top_k:
            break
        if all(t == kt or max(abs(g.x - k.x), abs(g.y - k.y)) > min_distance_px for k, kt in kept):
            kept.append((g, t))
    return [g for g, _ in kept]


class GRConvNetPlanner:
    """Registry entry ``grconvnet``: a grasp network's peaks, crop (reference) or full (tiling)."""

    name: ClassVar[str] = "grconvnet"
    Config = GRConvNetConfig

    def plan_scene(self, scene, config: GRConvNetConfig | None = None) -> PlanResult:
        """Plan one Cornell-layout scene; timing of the network windows and the decoding."""
        cfg = config or GRConvNetConfig()
        path = common.parse_model_source(cfg.source, ("model",)) if cfg.source else None
        if path is None:
            raise UserError("planner grconvnet needs --set source=model:PATH (a grasp-network run or bundle)")
        t0 = time.perf_counter()
        predictor = common.load_predictor(path)
        if getattr(predictor, "task", None) != "grasp" or not hasattr(predictor, "predict_maps"):
            raise UserError(f"{path}: not a grasp-network model (planner grconvnet)")
        decode = predictor.decode
        if cfg.width_scale_px is not None:
            decode = replace(decode, width_scale_px=float(cfg.width_scale_px))
        rgb = scene.rgb() if predictor.input_kind != "depth" else None
        depth = scene.depth_or_derived() if predictor.input_kind != "rgb" else None
        src = rgb if rgb is not None else depth
        if src is None:
            return PlanResult([], [], reason="no image for the network's input")
        t1 = time.perf_counter()
        info: dict[str, Any] = {"protocol": cfg.protocol, "width_scale_px": decode.width_scale_px,
                                "decoding": decode.profile}
        size = predictor.crop_size
        if predictor.protocol == "full":  # a network trained on whole (letterboxed) images
            grasps = predictor.predict_grasps(rgb, depth, conf=cfg.conf, top_k=cfg.top_k, decode=decode)
            info["window"] = "the model's whole-image window"
        elif cfg.protocol == "crop":
            from toolkit.metrics import reference_crop_centre

            corners = scene.positive_corners()
            if len(corners):
                centre = reference_crop_centre(corners)
                info["window"] = "ground-truth centre (reference protocol)"
            else:
                centre = (src.shape[1] / 2, src.shape[0] / 2)
                info["window"] = "image centre"
            grasps = predictor.predict_grasps(rgb, depth, conf=cfg.conf, top_k=cfg.top_k, center_xy=centre,
                                              decode=decode)
            win = predictor.window(src.shape[:2], centre)
            info["crop_left_top"] = [int(win.center_x - win.imgsz / win.scale / 2),
                                     int(win.center_y - win.imgsz / win.scale / 2)]
        else:
            origins = tile_origins(src.shape[:2], size)
            per_tile = [predictor.predict_grasps(rgb, depth, conf=cfg.conf, top_k=cfg.top_k,
                                                 center_xy=(left + size / 2, top + size / 2), decode=decode)
                        for left, top in origins]
            dist = decode.min_distance_px if cfg.min_distance_px is None else cfg.min_distance_px
            grasps = merge_tiles(per_tile, dist, cfg.top_k)
            info["tiles"] = [list(o) for o in origins]
        t2 = time.perf_counter()
        timing = {"read": (t1 - t0) * 1e3, "network": (t2 - t1) * 1e3}
        if not grasps:
            return PlanResult([], [], reason="no peak above the decoding threshold", timing_ms=timing, info=info)
        extras = [{"quality": g.score} for g in grasps]
        return PlanResult(list(grasps), extras, None, timing, info)
