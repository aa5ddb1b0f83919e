"""Training, evaluation, export and prediction for the generative residual grasp network.

The network (:mod:`toolkit.models.grconvnet`) sees one square ``imgsz`` input window of a scene
and predicts per-pixel grasp maps; this module builds those windows, the training targets, the
training run and its export bundle, and the predictors that serve it.

**Input window** (both protocols are one affine map, :class:`InputWindow`, from original image
pixels to network-input pixels; augmentation composes into the same map):

* ``protocol: crop`` (the reference evaluation): a ``crop_size`` (224) px window centred on the
  mean of the ground-truth corners, clamped inside the image exactly as
  :func:`toolkit.metrics.crop_origins`, resized to ``imgsz``. At prediction time, where there is
  no ground truth, the window is centred on ``center_xy`` (default: the image centre).
* ``protocol: full``: the whole image scaled by ``imgsz / max(H, W)`` and centred (letterbox,
  zero padding after normalisation).

**Preprocessing** (``model.json`` records it): RGB ``/255`` minus its mean over the window's
valid pixels; depth (metres, NaN = hole) minus its mean over valid pixels, clipped to ``[-1, 1]``;
padding and holes are 0. Channels: ``rgb`` = r, g, b; ``depth`` = depth; ``rgbd`` = depth, r, g, b.

**Targets** (the GG-CNN/GR-ConvNet way): every positive rectangle, in input pixels, fills its
central third along the closing direction (full jaw size across it) with quality 1,
``cos 2theta``, ``sin 2theta`` and ``min(width / max_width_px, 1)``; later rectangles overwrite
earlier ones; a pixel belongs to a rectangle when its centre does.

**Augmentation** (training samples only, never validation or test): random rotation
(``degrees``), zoom (``scale``: magnification in ``[1 - scale, 1 + scale]``) and translation
(``translate``: fraction of ``imgsz``) applied to the image and the rectangles through the same
affine map, then the Albumentations transforms listed in ``albumentations`` on the RGB window.

**Runs** (``training/<name>/`` by default): ``weights/best.pt`` (highest validation Cornell
accuracy; ties keep the lower validation loss), ``weights/last.pt`` (with optimizer state, for
``resume``), ``config.yaml`` (resolved), ``metrics.json`` (per-epoch losses and validation
accuracy, best epoch, protocol, split; after training the best weights are scored once on the
test part, reported and never used for selection), ``results.png``.

Entry points: :func:`train_run`, :func:`export_bundle`, :func:`load_bundle`,
:func:`evaluate_predictor`. ``torch`` is imported inside functions; the ONNX predictor never
imports it.
"""

from __future__ import annotations

import io
import json
import math
import os
import time
import warnings
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from toolkit.errors import UserError
from toolkit.geometry import Grasp2D, OrientedBox, corners_to_rect
from toolkit.models.grconvnet import INPUT_CHANNELS, MAP_NAMES, DecodeConfig, NetConfig, decode_maps

__all__ = [
    "GraspNetworkConfig",
    "InputWindow",
    "crop_window",
    "full_window",
    "prepare_input",
    "make_targets",
    "train_run",
    "export_bundle",
    "load_bundle",
    "is_grasp_network_bundle",
    "is_grasp_network_checkpoint",
    "GraspMapDataset",
    "evaluate_predictor",
    "OnnxGraspNetPredictor",
    "TorchGraspNetPredictor",
]

TASK = "grasp-network"
BUNDLE_FORMAT = "grasptk-grasp-network/1"
PROTOCOLS = ("crop", "full")


# --------------------------------------------------------------------------------------------
# config


@dataclass(frozen=True)
class AugmentConfig:
    """Training-sample augmentation (Ultralytics names; 0 disables each).

    Attributes:
        degrees: rotation uniform in ``[-degrees, degrees]``.
        translate: shift uniform in ``[-translate, translate]`` times ``imgsz`` per axis.
        scale: magnification uniform in ``[1 - scale, 1 + scale]``.
        fliplr, flipud: probabilities of a horizontal / vertical flip.
        albumentations: photometric transforms on the RGB window,
            ``[{name: RandomBrightnessContrast, p: 0.5, ...params}]``.
    """

    degrees: float = 180.0
    translate: float = 0.1
    scale: float = 0.25
    fliplr: float = 0.5
    flipud: float = 0.0
    albumentations: list[dict] = field(default_factory=list)

    def __post_init__(self) -> None:
        if not 0.0 <= self.scale < 1.0 or self.translate < 0 or self.degrees < 0:
            raise ValueError("augment: scale must be in [0, 1), translate and degrees >= 0")
        if not (0.0 <= self.fliplr <= 1.0 and 0.0 <= self.flipud <= 1.0):
            raise ValueError("augment: fliplr and flipud are probabilities in [0, 1]")


@dataclass(frozen=True)
class GraspNetworkConfig:
    """A training run's options (``configs/train/grasp-network.yaml``); Ultralytics names where
    the meaning is the same (``data``, ``model``, ``epochs``, ``time``, ``patience``, ``imgsz``,
    ``batch``, ``device``, ``seed``, ``workers``, ``lr0``, ``project``, ``name``, ``augment``).

    Attributes:
        task: must be ``grasp-network``.
        data: the Cornell root (folders ``01``..``10`` or flat).
        split: a split file (``grasptk split``); None = a seeded image-wise ``folds``-fold split.
        fold: the fold to train on (its ``train`` part), validate on (``val``) and test on.
        folds, val_fraction: the fallback split's folds and validation share of each fold's
            non-test images.
        input: ``rgb``, ``depth`` or ``rgbd``.
        protocol: ``crop`` (reference 224 px crop) or ``full`` (whole image).
        imgsz: network input side (multiple of 4).
        crop_size: crop window side in original pixels (``crop`` protocol).
        channels, residual_blocks, dropout: network size (:class:`NetConfig`).
        max_width_px: width-map normalisation (input px).
        model: optional ``.pt`` of a previous grasp-network run to start from.
        epochs: maximum number of epochs.
        time: optional wall-clock budget in hours; training stops after the epoch that exceeds it.
        patience: stop after this many epochs without a better validation accuracy (0 = never).
        batch, lr0, weight_decay: optimisation (Adam).
        device: ``auto`` (cuda if available else cpu), ``cpu``, ``cuda``, ``cuda:N`` or ``N``.
        seed: seeds torch, numpy and every augmentation draw.
        workers: DataLoader worker processes.
        augment: :class:`AugmentConfig` (training samples only).
        project, name: the default run folder ``project/name``.
    """

    task: str = TASK
    data: str = ""
    split: str | None = None
    fold: int = 0
    folds: int = 5
    val_fraction: float = 0.1
    input: str = "rgbd"
    protocol: str = "crop"
    imgsz: int = 224
    crop_size: int = 224
    channels: int = 16
    residual_blocks: int = 3
    dropout: float = 0.0
    max_width_px: float = 150.0
    model: str | None = None
    epochs: int = 30
    time: float | None = None
    patience: int = 0
    batch: int = 8
    lr0: float = 1e-3
    weight_decay: float = 0.0
    device: str = "auto"
    seed: int = 0
    workers: int = 0
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    project: str = "training"
    name: str = "grasp-network"

    def __post_init__(self) -> None:
        if self.task != TASK:
            raise ValueError(f"task must be {TASK!r}, got {self.task!r}")
        if self.protocol not in PROTOCOLS:
            raise ValueError(f"protocol must be one of {', '.join(PROTOCOLS)}, got {self.protocol!r}")
        if self.imgsz < 8 or self.imgsz % 4:
            raise ValueError(f"imgsz must be a multiple of 4 and >= 8, got {self.imgsz}")
        if self.epochs < 1 or self.batch < 1 or self.workers < 0 or self.crop_size < 8 or self.patience < 0:
            raise ValueError("epochs and batch must be >= 1, workers and patience >= 0, crop_size >= 8")
        if self.time is not None and self.time <= 0:
            raise ValueError(f"time (hours) must be > 0, got {self.time}")
        NetConfig(self.input, self.channels, self.residual_blocks, self.dropout)

    @property
    def net(self) -> NetConfig:
        return NetConfig(self.input, self.channels, self.residual_blocks, self.dropout)

    @property
    def decode(self) -> DecodeConfig:
        return DecodeConfig(max_width_px=self.max_width_px)


def resolve_config(config: dict[str, Any] | GraspNetworkConfig) -> GraspNetworkConfig:
    """A validated config from a mapping (unknown keys are a UserError listing the valid ones)."""
    if isinstance(config, GraspNetworkConfig):
        return config
    from toolkit.config import from_dict

    return from_dict(GraspNetworkConfig, dict(config), where="grasp-network config")


def default_run_dir(config: dict[str, Any] | GraspNetworkConfig) -> Path:
    """``project/name`` of a config (``training/grasp-network`` by default)."""
    cfg = resolve_config(config)
    return Path(cfg.project) / cfg.name


# --------------------------------------------------------------------------------------------
# input window: original pixels <-> network-input pixels


@dataclass(frozen=True)
class InputWindow:
    """Affine map ``p_in = s R(rot) F (p - centre) + imgsz/2 + shift`` from original pixels to
    input pixels (both with the origin at the top-left pixel corner; ``F`` mirrors x and/or y).

    Attributes:
        center_x, center_y: original-pixel point that lands at the input centre (before shift).
        scale: input px per original px.
        imgsz: input side.
        rotation_rad: rotation (pixel frame, positive = clockwise on screen).
        shift_x, shift_y: input-pixel translation.
        flip_x, flip_y: mirror about the vertical / horizontal axis through the centre.
    """

    center_x: float
    center_y: float
    scale: float
    imgsz: int
    rotation_rad: float = 0.0
    shift_x: float = 0.0
    shift_y: float = 0.0
    flip_x: bool = False
    flip_y: bool = False

    def matrix(self) -> np.ndarray:
        """``(2, 3)`` ``[A | b]`` with ``p_in = A p + b``."""
        c, s = math.cos(self.rotation_rad), math.sin(self.rotation_rad)
        flip = np.diag([-1.0 if self.flip_x else 1.0, -1.0 if self.flip_y else 1.0])
        a = self.scale * np.array([[c, -s], [s, c]]) @ flip
        b = np.array([self.imgsz / 2 + self.shift_x, self.imgsz / 2 + self.shift_y]) - a @ [self.center_x,
                                                                                            self.center_y]
        return np.column_stack([a, b])

    def to_input(self, points_xy) -> np.ndarray:
        """``(..., 2)`` original pixels -> input pixels."""
        m = self.matrix()
        p = np.asarray(points_xy, dtype=np.float64)
        return p @ m[:, :2].T + m[:, 2]

    def to_original(self, points_xy) -> np.ndarray:
        """``(..., 2)`` input pixels -> original pixels."""
        m = self.matrix()
        p = np.asarray(points_xy, dtype=np.float64)
        return (p - m[:, 2]) @ np.linalg.inv(m[:, :2]).T

    def cv2_matrix(self) -> np.ndarray:
        """The map for ``cv2.warpAffine``, whose pixel centres sit at integer coordinates."""
        m = self.matrix()
        a, b = m[:, :2], m[:, 2]
        return np.column_stack([a, b + a @ [0.5, 0.5] - 0.5])

    def grasp_to_original(self, grasp: Grasp2D) -> Grasp2D:
        """A grasp in input pixels -> original pixels (score kept; the map is a similarity, so
        lengths divide by ``scale`` and the closing direction maps through the inverse)."""
        m = self.matrix()
        x, y = self.to_original([grasp.x, grasp.y])
        d = np.linalg.solve(m[:, :2], [math.cos(grasp.angle_rad), math.sin(grasp.angle_rad)])
        k = float(np.hypot(*d))
        return Grasp2D(float(x), float(y), math.atan2(d[1], d[0]), grasp.width * k, grasp.height * k, grasp.score)


def crop_window(center_xy, image_hw: tuple[int, int], crop_size: int, imgsz: int) -> InputWindow:
    """The reference crop: ``crop_size`` px centred on ``center_xy`` and clamped inside the image
    (the window :func:`toolkit.metrics.crop_origins` uses), resized to ``imgsz``."""
    from toolkit.metrics import MetricConfig, crop_origins

    h, w = image_hw
    mc = MetricConfig(protocol="crop", crop_size_px=crop_size, image_width_px=w, image_height_px=h)
    x0, y0 = crop_origins(np.asarray(center_xy, dtype=np.float64).reshape(1, 2), mc)[0]
    return InputWindow(x0 + crop_size / 2, y0 + crop_size / 2, imgsz / crop_size, imgsz)


def full_window(image_hw: tuple[int, int], imgsz: int) -> InputWindow:
    """The whole image, scaled by ``imgsz / max(H, W)`` and centred (letterbox)."""
    h, w = image_hw
    return InputWindow(w / 2, h / 2, imgsz / max(h, w), imgsz)


def base_window(protocol: str, image_hw: tuple[int, int], crop_size: int, imgsz: int,
                center_xy=None) -> InputWindow:
    """The protocol's window; ``center_xy`` (crop only) defaults to the image centre."""
    if protocol == "full":
        return full_window(image_hw, imgsz)
    if center_xy is None:
        center_xy = (image_hw[1] / 2, image_hw[0] / 2)
    return crop_window(center_xy, image_hw, crop_size, imgsz)


def gt_center(corners: np.ndarray) -> np.ndarray:
    """Mean of all ground-truth corners ``(N, 4, 2)`` -> ``(2,)`` (the reference crop centre)."""
    return np.asarray(corners, dtype=np.float64).reshape(-1, 2).mean(axis=0)


# --------------------------------------------------------------------------------------------
# preprocessing


def warp_window(image: np.ndarray, window: InputWindow, nearest: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Sample an image into the window (bilinear; zero outside).

    Args:
        image: ``(H, W)`` or ``(H, W, 3)``.
        window: the map.
        nearest: nearest-neighbour sampling instead of bilinear.

    Returns:
        ``(warped (S, S[, 3]) same dtype, inside (S, S) bool)``.
    """
    import cv2

    s = window.imgsz
    m = window.cv2_matrix()
    flags = cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR
    warped = cv2.warpAffine(image, m, (s, s), flags=flags, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    return warped, window_inside(image.shape[:2], window)


def window_inside(image_hw: tuple[int, int], window: InputWindow) -> np.ndarray:
    """``(S, S)`` bool: input pixels whose centre samples the image (False in padding)."""
    import cv2

    s = window.imgsz
    ones = np.ones(image_hw, dtype=np.uint8)
    return cv2.warpAffine(ones, window.cv2_matrix(), (s, s), flags=cv2.INTER_NEAREST,
                          borderMode=cv2.BORDER_CONSTANT, borderValue=0).astype(bool)


def normalise_rgb(rgb_window: np.ndarray, inside: np.ndarray) -> np.ndarray:
    """``(S, S, 3)`` uint8 -> ``(3, S, S)`` float32: ``/255`` minus the mean over ``inside``; 0 outside."""
    x = rgb_window.astype(np.float32) / np.float32(255.0)
    if inside.any():
        x = x - x[inside].mean()
    x[~inside] = 0.0
    return np.ascontiguousarray(x.transpose(2, 0, 1))


def normalise_depth(depth_window: np.ndarray, inside: np.ndarray) -> np.ndarray:
    """``(S, S)`` metres (NaN holes) -> ``(1, S, S)`` float32: minus the valid mean, clipped to
    ``[-1, 1]``; holes and outside 0."""
    d = depth_window.astype(np.float32)
    valid = inside & np.isfinite(d)
    out = np.zeros_like(d)
    if valid.any():
        out[valid] = np.clip(d[valid] - d[valid].mean(), -1.0, 1.0)
    return out[None]


def prepare_input(rgb: np.ndarray | None, depth: np.ndarray | None, input_kind: str, window: InputWindow,
                  photometric=None) -> np.ndarray:
    """The network input for one scene.

    Args:
        rgb: ``(H, W, 3)`` uint8 RGB (needed for ``rgb``/``rgbd``).
        depth: ``(H, W)`` float32 metres, NaN = hole (needed for ``depth``/``rgbd``).
        input_kind: ``rgb``, ``depth`` or ``rgbd``.
        window: the input window.
        photometric: optional callable ``(S, S, 3) uint8 -> uint8`` applied to the RGB window
            (training augmentation).

    Returns:
        ``(C, S, S)`` float32, channels as :data:`toolkit.models.grconvnet.INPUT_CHANNELS`.

    Raises:
        UserError: a needed modality is missing.
    """
    channels = INPUT_CHANNELS[input_kind]
    parts = []
    if "depth" in channels:
        if depth is None:
            raise UserError(f"the grasp network's input is {input_kind!r}: it needs a depth image")
        d = np.asarray(depth, dtype=np.float32)
        d_win, inside = warp_window(np.where(np.isfinite(d), d, np.nan).astype(np.float32), window, nearest=False)
        parts.append(normalise_depth(d_win, inside))
    if "r" in channels:
        if rgb is None:
            raise UserError(f"the grasp network's input is {input_kind!r}: it needs an RGB image")
        rgb_win, inside = warp_window(np.ascontiguousarray(rgb, dtype=np.uint8), window)
        if photometric is not None:
            rgb_win = photometric(rgb_win)
        parts.append(normalise_rgb(rgb_win, inside))
    return np.concatenate(parts, axis=0)


# --------------------------------------------------------------------------------------------
# targets


def make_targets(corners_in: np.ndarray, imgsz: int, max_width_px: float) -> np.ndarray:
    """Training maps from positive rectangles in input pixels.

    Args:
        corners_in: ``(N, 4, 2)`` Cornell-order corners in input pixels.
        imgsz: map side ``S``.
        max_width_px: width normalisation.

    Returns:
        ``(4, S, S)`` float32 in :data:`MAP_NAMES` order (see the module docstring).
    """
    maps = np.zeros((len(MAP_NAMES), imgsz, imgsz), dtype=np.float32)
    c = np.asarray(corners_in, dtype=np.float64).reshape(-1, 4, 2)
    if not len(c):
        return maps
    centres = np.arange(imgsz) + 0.5
    for x, y, a, w, h in corners_to_rect(c):
        # bounding box of the filled part, then an exact centre-in-rectangle test
        ca, sa = abs(math.cos(a)), abs(math.sin(a))
        ext_x, ext_y = ca * w / 6 + sa * h / 2, sa * w / 6 + ca * h / 2
        c0, c1 = max(int(math.floor(x - ext_x)), 0), min(int(math.ceil(x + ext_x)) + 1, imgsz)
        r0, r1 = max(int(math.floor(y - ext_y)), 0), min(int(math.ceil(y + ext_y)) + 1, imgsz)
        if c0 >= c1 or r0 >= r1:
            continue
        dx = centres[None, c0:c1] - x
        dy = centres[r0:r1, None] - y
        u = dx * math.cos(a) + dy * math.sin(a)
        v = -dx * math.sin(a) + dy * math.cos(a)
        inside = (np.abs(u) <= w / 6 + 1e-9) & (np.abs(v) <= h / 2 + 1e-9)
        for k, value in enumerate((1.0, math.cos(2 * a), math.sin(2 * a), min(w / max_width_px, 1.0))):
            maps[k, r0:r1, c0:c1][inside] = value
    return maps


# --------------------------------------------------------------------------------------------
# data


@dataclass
class SceneData:
    """One loaded scene: ``rgb (H, W, 3) uint8 | None``, ``depth (H, W) float32 | None``,
    ``corners (N, 4, 2)`` positive rectangles."""

    image_id: str
    rgb: np.ndarray | None
    depth: np.ndarray | None
    corners: np.ndarray

    @property
    def hw(self) -> tuple[int, int]:
        src = self.rgb if self.rgb is not None else self.depth
        return src.shape[:2]


def load_scenes(root, ids: Sequence[str], input_kind: str) -> tuple[list[SceneData], list[dict]]:
    """Load the scenes a run needs, skipping and reporting bad ones.

    Returns:
        ``(scenes, skipped)`` where ``skipped`` is ``[{"image": id, "reason": str}]``.
    """
    from toolkit.cornell import CornellDataset

    ds = root if hasattr(root, "scene") else CornellDataset(root)
    channels = INPUT_CHANNELS[input_kind]
    scenes, skipped = [], []
    for image_id in ids:
        try:
            scene = ds.scene(image_id)
            corners = np.asarray(scene.positive_corners(), dtype=np.float64)
            rgb = scene.rgb() if "r" in channels else None
            depth = scene.depth_or_derived() if "depth" in channels else None
        except UserError as exc:
            skipped.append({"image": str(image_id), "reason": str(exc)})
            continue
        if "r" in channels and rgb is None:
            skipped.append({"image": image_id, "reason": "no RGB image (r.png)"})
        elif "depth" in channels and depth is None:
            skipped.append({"image": image_id, "reason": "no depth (d.tiff) and no point cloud"})
        elif not len(corners):
            skipped.append({"image": image_id, "reason": "no positive rectangles"})
        else:
            scenes.append(SceneData(image_id, rgb, depth, corners))
    return scenes, skipped


def build_photometric(specs: Sequence[dict]):
    """An Albumentations ``Compose`` from ``[{name: ..., p: ..., **params}]``, or None if empty.

    Raises:
        UserError: unknown transform name or bad parameters.
    """
    if not specs:
        return None
    import albumentations as A

    transforms = []
    for i, spec in enumerate(specs):
        if not isinstance(spec, dict) or "name" not in spec:
            raise UserError(f"albumentations[{i}]: expected a mapping with a 'name', got {spec!r}")
        params = {k: v for k, v in spec.items() if k != "name"}
        cls = getattr(A, str(spec["name"]), None)
        if cls is None:
            raise UserError(f"albumentations[{i}]: unknown transform {spec['name']!r}")
        try:
            transforms.append(cls(**params))
        except (TypeError, ValueError) as exc:
            raise UserError(f"albumentations[{i}] ({spec['name']}): {exc}") from None
    return A.Compose(transforms)


def sample_window(scene: SceneData, cfg: GraspNetworkConfig, rng: np.random.Generator | None) -> InputWindow:
    """The scene's protocol window (crop centred on its ground truth), randomly rotated, zoomed,
    shifted and flipped when ``rng`` is given (training)."""
    win = base_window(cfg.protocol, scene.hw, cfg.crop_size, cfg.imgsz, gt_center(scene.corners))
    if rng is None:
        return win
    aug = cfg.augment
    rot = math.radians(rng.uniform(-aug.degrees, aug.degrees))
    zoom = rng.uniform(1.0 - aug.scale, 1.0 + aug.scale)
    shift = rng.uniform(-aug.translate, aug.translate, size=2) * cfg.imgsz
    flips = rng.uniform(size=2) < [aug.fliplr, aug.flipud]
    return replace(win, scale=win.scale * zoom, rotation_rad=rot, shift_x=float(shift[0]),
                   shift_y=float(shift[1]), flip_x=bool(flips[0]), flip_y=bool(flips[1]))


def make_sample(scene: SceneData, cfg: GraspNetworkConfig, rng: np.random.Generator | None,
                photometric=None) -> tuple[np.ndarray, np.ndarray]:
    """``(input (C, S, S), targets (4, S, S))`` float32 for one scene (augmented when ``rng``)."""
    win = sample_window(scene, cfg, rng)
    photo = None
    if photometric is not None and rng is not None:
        seed = int(rng.integers(0, 2**31 - 1))

        def photo(img):
            photometric.set_random_seed(seed)
            return photometric(image=img)["image"]

    x = prepare_input(scene.rgb, scene.depth, cfg.input, win, photo)
    y = make_targets(win.to_input(scene.corners), cfg.imgsz, cfg.max_width_px)
    return x, y


class GraspMapDataset:
    """Map-style dataset (for ``torch.utils.data.DataLoader``): scene ``i`` -> ``(input (C, S, S),
    targets (4, S, S))`` float32 arrays. Training samples are augmented with an rng seeded by
    ``(seed, epoch, i)``, so results do not depend on the worker count; set :attr:`epoch` before
    each pass. Plain Python, hence picklable for worker processes."""

    def __init__(self, scenes: list[SceneData], cfg: GraspNetworkConfig, train: bool) -> None:
        self.scenes = scenes
        self.cfg = cfg
        self.train = train
        self.photometric = build_photometric(cfg.augment.albumentations) if train else None
        self.epoch = 0

    def __len__(self) -> int:
        return len(self.scenes)

    def __getitem__(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        rng = np.random.default_rng([self.cfg.seed, self.epoch, i]) if self.train else None
        return make_sample(self.scenes[i], self.cfg, rng, self.photometric)


# --------------------------------------------------------------------------------------------
# predictors


class _GraspNetPredictorBase:
    """Preprocessing, decoding and mapping back shared by the ONNX and PyTorch predictors.

    Attributes:
        task: ``"grasp"``.
        names: ``["grasp"]``.
        imgsz: network input side.
        meta: the bundle's ``model.json`` content (``input``, ``protocol``, ``crop_size``, ...).
    """

    task = "grasp"

    def __init__(self, meta: dict) -> None:
        self.meta = meta
        self.names = ["grasp"]
        self.imgsz = int(meta["imgsz"])
        self.input_kind = str(meta["input"])
        self.protocol = str(meta["protocol"])
        self.crop_size = int(meta["crop_size"])
        self.decode = DecodeConfig(**meta["decode"])

    def _run(self, x: np.ndarray) -> np.ndarray:
        """``(B, C, S, S)`` float32 -> ``(B, 4, S, S)`` float32 raw maps."""
        raise NotImplementedError

    def window(self, image_hw: tuple[int, int], center_xy=None) -> InputWindow:
        """The input window for an image of ``image_hw`` (crop centred on ``center_xy``)."""
        return base_window(self.protocol, image_hw, self.crop_size, self.imgsz, center_xy)

    def predict_maps(self, image_rgb: np.ndarray | None, depth: np.ndarray | None = None,
                     center_xy=None) -> tuple[np.ndarray, InputWindow]:
        """Raw maps ``(4, S, S)`` of one image and the window they refer to."""
        if depth is not None and np.ndim(depth) != 2:
            raise UserError(f"depth must be an (H, W) array in metres, got shape {np.shape(depth)}")
        if image_rgb is not None and (np.ndim(image_rgb) != 3 or np.shape(image_rgb)[2] != 3):
            raise UserError(f"image_rgb must be an (H, W, 3) uint8 array, got shape {np.shape(image_rgb)}")
        src = image_rgb if image_rgb is not None else depth
        if src is None:
            raise UserError("predict needs an RGB image or a depth image")
        win = self.window(np.shape(src)[:2], center_xy)
        x = prepare_input(image_rgb, depth, self.input_kind, win)
        return self._run(x[None])[0], win

    def predict_grasps(self, image_rgb: np.ndarray | None, depth: np.ndarray | None = None,
                       conf: float | None = 0.0, top_k: int = 5, center_xy=None) -> list[Grasp2D]:
        """Ranked grasps in original image pixels.

        Args:
            image_rgb: ``(H, W, 3)`` uint8 RGB (None for a depth-only model).
            depth: ``(H, W)`` float32 metres (NaN = hole), for ``depth``/``rgbd`` models.
            conf: minimum smoothed quality (exclusive); None keeps every peak.
            top_k: maximum number of grasps.
            center_xy: ``crop`` protocol: window centre in original pixels (default: image
                centre; the reference evaluation uses the mean ground-truth corner).

        Returns:
            Grasp2D list, best first, centres inside the image (never in letterbox padding);
            jaw size = half the opening width.
        """
        maps, win = self.predict_maps(image_rgb, depth, center_xy)
        src = image_rgb if image_rgb is not None else depth
        inside = window_inside(np.shape(src)[:2], win)  # no grasp centres in letterbox padding
        return [win.grasp_to_original(g) for g in decode_maps(maps, self.decode, conf, top_k, mask=inside)]

    def predict(self, image_rgb: np.ndarray, depth: np.ndarray | None = None, conf: float | None = 0.0,
                top_k: int = 5) -> list[OrientedBox]:
        """The grasps as OrientedBox (``w`` = opening, class ``grasp``), for the common interface."""
        return [OrientedBox(g.x, g.y, g.width, g.height, g.angle_rad, 0, g.score, "grasp")
                for g in self.predict_grasps(image_rgb, depth, conf, top_k)]


class OnnxGraspNetPredictor(_GraspNetPredictorBase):
    """An export bundle (``model.onnx`` + ``model.json``) served with onnxruntime (no torch)."""

    def __init__(self, bundle_dir: str | os.PathLike) -> None:
        import onnxruntime as ort

        d = Path(bundle_dir)
        d = d.parent if d.suffix.lower() == ".onnx" else d
        meta = read_bundle_meta(d)
        super().__init__(meta)
        onnx_path = d / meta.get("onnx", "model.onnx")
        if not onnx_path.is_file():
            raise UserError(f"{onnx_path}: ONNX model not found")
        self.session = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
        self.input_name = self.session.get_inputs()[0].name

    def _run(self, x: np.ndarray) -> np.ndarray:
        return self.session.run(None, {self.input_name: np.ascontiguousarray(x, dtype=np.float32)})[0]


class TorchGraspNetPredictor(_GraspNetPredictorBase):
    """A ``.pt`` checkpoint of a grasp-network run (or a live model) served with PyTorch."""

    def __init__(self, weights: str | os.PathLike | None = None, device: str | None = None,
                 model=None, cfg: GraspNetworkConfig | None = None, checkpoint: dict | None = None) -> None:
        import torch

        if model is None:  # ``checkpoint``: an already read ``read_checkpoint`` dict
            ckpt = checkpoint if checkpoint is not None else read_checkpoint(weights)
            cfg = resolve_config(ckpt["config"])
            model = _model_from_state(cfg, ckpt["model_state"])
        self.cfg = cfg
        super().__init__(_bundle_preprocessing(cfg))
        self.device = torch.device(device or "cpu")
        self.model = model.to(self.device).eval()

    def _run(self, x: np.ndarray) -> np.ndarray:
        import torch

        self.model.eval()
        with torch.no_grad():
            return self.model(torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32)).to(self.device)).cpu().numpy()


def read_bundle_meta(bundle_dir: str | os.PathLike) -> dict:
    """``model.json`` of a grasp-network bundle.

    Raises:
        InputFileError / UserError: missing, unreadable or of another task.
    """
    from toolkit.errors import InputFileError

    path = Path(bundle_dir) / "model.json"
    if not path.is_file():
        raise UserError(f"{path}: model.json not found (not an export bundle)")
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise InputFileError(path, f"not valid JSON: {exc}") from None
    if not isinstance(meta, dict) or meta.get("task") != TASK:
        raise InputFileError(path, f"not a {TASK} bundle (task {meta.get('task')!r})")
    return meta


def is_grasp_network_bundle(path: str | os.PathLike) -> bool:
    """True when ``path`` (a folder or its ``model.onnx``) has a ``model.json`` of this task."""
    p = Path(path)
    d = p.parent if p.suffix.lower() == ".onnx" else p
    try:
        return json.loads((d / "model.json").read_text(encoding="utf-8")).get("task") == TASK
    except (OSError, ValueError, AttributeError):
        return False


def is_grasp_network_checkpoint(path: str | os.PathLike) -> bool:
    """True when ``path`` is a ``.pt`` written by :func:`train_run` (loads it on the CPU)."""
    p = Path(path)
    if p.suffix.lower() != ".pt" or not p.is_file():
        return False
    try:
        read_checkpoint(p)
    except UserError:
        return False
    return True


def load_bundle(path: str | os.PathLike, device: str | None = None) -> _GraspNetPredictorBase:
    """A predictor for a bundle folder, its ``model.onnx``, or a run's ``.pt`` checkpoint.

    Raises:
        UserError: missing path or unknown kind.
    """
    p = Path(path)
    if not p.exists():
        raise UserError(f"{p}: model not found")
    if p.suffix.lower() == ".pt":
        return TorchGraspNetPredictor(p, device=device)
    if p.is_dir() or p.suffix.lower() == ".onnx":
        return OnnxGraspNetPredictor(p)
    raise UserError(f"{p}: not a grasp-network model (expected a .pt, a .onnx or a bundle folder)")


def evaluate_predictor(predictor: _GraspNetPredictorBase, scenes: Sequence[SceneData], iou_mode: str = "exact",
                       top_k: int = 1):
    """Cornell metric (``toolkit.metrics.evaluate``) of a predictor on loaded scenes, in the
    predictor's protocol (crop windows centred on each scene's ground truth).

    Returns:
        ``(MetricsResult, predictions {image_id: [Grasp2D]})``.
    """
    from toolkit.metrics import MetricConfig, evaluate

    preds, gts = {}, {}
    h, w = (scenes[0].hw if scenes else (480, 640))
    for s in scenes:
        center = gt_center(s.corners) if predictor.protocol == "crop" else None
        preds[s.image_id] = predictor.predict_grasps(s.rgb, s.depth, conf=None, top_k=max(5, top_k),
                                                     center_xy=center)
        gts[s.image_id] = s.corners
    mc = MetricConfig(protocol=predictor.protocol, crop_size_px=predictor.crop_size, iou_mode=iou_mode,
                      top_k=top_k, image_width_px=w, image_height_px=h)
    return evaluate(preds, gts, mc), preds


# --------------------------------------------------------------------------------------------
# checkpoints


def _bundle_preprocessing(cfg: GraspNetworkConfig) -> dict:
    """The preprocessing/decoding part of ``model.json`` (also what predictors read)."""
    return {
        "imgsz": cfg.imgsz,
        "input": cfg.input,
        "channels": list(INPUT_CHANNELS[cfg.input]),
        "protocol": cfg.protocol,
        "crop_size": cfg.crop_size,
        "decode": asdict(cfg.decode),
    }


def _model_from_state(cfg: GraspNetworkConfig, state: dict):
    from toolkit.models.grconvnet import build_model

    model = build_model(cfg.net)
    model.load_state_dict(state)
    return model


def read_checkpoint(path) -> dict:
    """A grasp-network ``.pt`` (a dict with ``model_state``, ``config``, ...).

    Raises:
        InputFileError: not a grasp-network checkpoint.
    """
    import torch

    from toolkit.errors import InputFileError

    p = Path(path)
    if not p.is_file():
        raise UserError(f"{p}: checkpoint not found")
    try:
        ckpt = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - torch raises many kinds for bad files
        raise InputFileError(p, f"cannot read checkpoint: {str(exc).splitlines()[0]}") from None
    if not isinstance(ckpt, dict) or ckpt.get("task") != TASK or "model_state" not in ckpt:
        raise InputFileError(p, f"not a {TASK} checkpoint")
    return ckpt


def _save_checkpoint(path: Path, payload: dict) -> None:
    import torch

    from toolkit.io import atomic_write_bytes

    buf = io.BytesIO()
    torch.save(payload, buf)
    atomic_write_bytes(path, buf.getvalue())


# --------------------------------------------------------------------------------------------
# training


def select_device(device: str) -> str:
    """``auto`` -> ``cuda`` if available else ``cpu``; ``"0"`` -> ``cuda:0``; others as given."""
    import torch

    d = str(device).strip().lower()
    if d in ("", "auto"):
        return "cuda" if torch.cuda.is_available() else "cpu"
    if d.isdigit():
        d = f"cuda:{d}"
    if d.startswith("cuda") and not torch.cuda.is_available():
        raise UserError(f"device {device!r} requested but CUDA is not available")
    return d


def resolve_split(cfg: GraspNetworkConfig, ids: Sequence[str]) -> tuple[dict[str, list[str]], dict]:
    """``({"train", "val", "test"} ids, split description)`` from the split file or the fallback.

    Raises:
        UserError: ids missing from the dataset, an empty train or val part.
    """
    from toolkit.cornell.splits import load_split, make_image_split

    if cfg.split:
        split = load_split(cfg.split)
        info = {"file": str(cfg.split), "kind": split.kind, "seed": split.seed, "fold": cfg.fold}
    else:
        split = make_image_split(list(ids), folds=cfg.folds, seed=cfg.seed, val_fraction=cfg.val_fraction)
        info = {"file": None, "kind": "image", "seed": cfg.seed, "folds": cfg.folds,
                "val_fraction": cfg.val_fraction, "fold": cfg.fold,
                "note": "no split file: seeded image-wise k-fold made at training time"}
    parts = {p: split.part(cfg.fold, p) for p in ("train", "val", "test")}
    known = set(ids)
    missing = sorted({i for p in parts.values() for i in p} - known)
    if missing:
        raise UserError(f"{cfg.split}: {len(missing)} split image(s) not in {cfg.data} "
                        f"(first: {', '.join(missing[:3])})")
    for p in ("train", "val"):
        if not parts[p]:
            raise UserError(f"fold {cfg.fold} has an empty {p} part: model selection needs a validation part")
    info.update({f"n_{p}": len(v) for p, v in parts.items()})
    return parts, info


def _loss(pred, target):
    """Sum of smooth-L1 losses over the four maps (the reference loss); also per map."""
    import torch.nn.functional as F

    per_map = [F.smooth_l1_loss(pred[:, k], target[:, k]) for k in range(len(MAP_NAMES))]
    return sum(per_map), [float(v.detach()) for v in per_map]


def _epoch_pass(model, loader, device, optimizer=None) -> float:
    import torch

    model.train(optimizer is not None)
    total, n = 0.0, 0
    with torch.set_grad_enabled(optimizer is not None):
        for x, y in loader:
            x, y = x.to(device), y.to(device)
            loss, _ = _loss(model(x), y)
            if optimizer is not None:
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()
            total += float(loss.detach()) * len(x)
            n += len(x)
    return total / max(n, 1)


def _write_curves(path: Path, epochs: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from toolkit.io import atomic_write_bytes

    e = [r["epoch"] for r in epochs]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.5))
    ax1.plot(e, [r["train_loss"] for r in epochs], label="train")
    ax1.plot(e, [r["val_loss"] for r in epochs], label="val")
    ax1.set(xlabel="epoch", ylabel="loss (sum of smooth L1)", title="loss")
    ax1.legend()
    ax2.plot(e, [r["val_accuracy"] for r in epochs], marker="o")
    ax2.set(xlabel="epoch", ylabel="accuracy", ylim=(0, 1), title="validation Cornell accuracy")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())


def _stop_reason(cfg: GraspNetworkConfig, history: list[dict], best: dict) -> str | None:
    """Why training stops early after the last epoch in ``history`` (``time``/``patience``), or None."""
    if cfg.time is not None and sum(r["time_s"] for r in history) >= cfg.time * 3600:
        return f"time budget ({cfg.time} h)"
    if cfg.patience and best["epoch"] is not None and history[-1]["epoch"] - best["epoch"] >= cfg.patience:
        return f"patience ({cfg.patience} epochs without a better validation accuracy)"
    return None


def train_run(config: dict[str, Any] | GraspNetworkConfig, run_dir: str | os.PathLike,
              resume: bool = False) -> dict:
    """Train (or resume) a grasp-network run into ``run_dir``.

    Args:
        config: the run's options (:class:`GraspNetworkConfig` keys).
        run_dir: the run folder (``training/<name>/`` by convention).
        resume: continue from ``run_dir/weights/last.pt`` (model, optimizer, history); the saved
            config is used, except that a larger ``epochs`` in ``config`` extends the run.

    Returns:
        The ``metrics.json`` content.

    Raises:
        UserError: bad config, data, split, or nothing to resume.
    """
    import torch
    import yaml

    from toolkit import __version__
    from toolkit.config import to_dict
    from toolkit.cornell import CornellDataset
    from toolkit.io import atomic_write_json, atomic_write_text

    run_dir = Path(run_dir)
    cfg = resolve_config(config)
    ckpt = None
    if resume:
        last = run_dir / "weights" / "last.pt"
        if not last.is_file():
            raise UserError(f"{last}: nothing to resume (no last.pt)")
        ckpt = read_checkpoint(last)
        saved = resolve_config(ckpt["config"])
        cfg = replace(saved, epochs=max(saved.epochs, cfg.epochs))
    if not cfg.data:
        raise UserError("grasp-network config: 'data' (the Cornell root) is required")

    torch.manual_seed(cfg.seed)
    np.random.seed(cfg.seed % 2**32)
    device = select_device(cfg.device)
    ds = CornellDataset(cfg.data)
    parts, split_info = resolve_split(cfg, ds.ids)
    loaded = {p: load_scenes(ds, ids, cfg.input) for p, ids in parts.items()}
    scenes = {p: v[0] for p, v in loaded.items()}
    skipped = [dict(s, part=p) for p, v in loaded.items() for s in v[1]]
    if not scenes["train"] or not scenes["val"]:
        raise UserError(f"{cfg.data}: no usable train or validation scene (skipped: {len(skipped)})")

    from toolkit.models.grconvnet import build_model

    model = build_model(cfg.net).to(device)
    if ckpt is None and cfg.model:
        model.load_state_dict(read_checkpoint(cfg.model)["model_state"])
    optimizer = torch.optim.Adam(model.parameters(), lr=cfg.lr0, weight_decay=cfg.weight_decay)
    history: list[dict] = []
    best = {"epoch": None, "val_accuracy": -1.0, "val_loss": math.inf}
    if ckpt is not None:
        model.load_state_dict(ckpt["model_state"])
        optimizer.load_state_dict(ckpt["optimizer_state"])
        history = list(ckpt["history"])
        best = dict(ckpt["best"])

    train_ds = GraspMapDataset(scenes["train"], cfg, train=True)
    val_ds = GraspMapDataset(scenes["val"], cfg, train=False)
    val_loader = torch.utils.data.DataLoader(val_ds, batch_size=cfg.batch, shuffle=False, num_workers=cfg.workers)
    weights = run_dir / "weights"
    resolved = to_dict(cfg)
    atomic_write_text(run_dir / "config.yaml", yaml.safe_dump(resolved, sort_keys=False))
    predictor = TorchGraspNetPredictor(model=model, cfg=cfg, device=device)

    def metrics_doc(status: str) -> dict:
        return {"task": TASK, "status": status, "protocol": cfg.protocol, "iou_mode": "exact",
                "input": cfg.input, "imgsz": cfg.imgsz, "split": split_info, "device": device,
                "epochs": history, "best_epoch": best["epoch"], "best_val_accuracy": best["val_accuracy"],
                "selection": "highest validation Cornell accuracy (exact IoU, top-1); ties: lower val loss",
                "skipped": skipped, "toolkit_version": __version__}

    start_epoch = len(history)
    stopped = None
    for epoch in range(start_epoch, cfg.epochs):
        t0 = time.perf_counter()
        train_ds.epoch = epoch
        gen = torch.Generator().manual_seed(cfg.seed * 1000 + epoch)
        loader = torch.utils.data.DataLoader(train_ds, batch_size=cfg.batch, shuffle=True, generator=gen,
                                             num_workers=cfg.workers, drop_last=False)
        train_loss = _epoch_pass(model, loader, device, optimizer)
        val_loss = _epoch_pass(model, val_loader, device)
        result, _ = evaluate_predictor(predictor, scenes["val"])
        record = {"epoch": epoch + 1, "train_loss": train_loss, "val_loss": val_loss,
                  "val_accuracy": result.accuracy, "time_s": round(time.perf_counter() - t0, 3)}
        history.append(record)
        improved = (result.accuracy > best["val_accuracy"]
                    or (result.accuracy == best["val_accuracy"] and val_loss < best["val_loss"]))
        payload = {"task": TASK, "config": resolved, "epoch": epoch + 1, "history": history,
                   "model_state": model.state_dict(), "toolkit_version": __version__}
        if improved:
            best = {"epoch": epoch + 1, "val_accuracy": result.accuracy, "val_loss": val_loss}
            _save_checkpoint(weights / "best.pt", dict(payload, best=best))
        _save_checkpoint(weights / "last.pt", dict(payload, best=best, optimizer_state=optimizer.state_dict()))
        atomic_write_json(run_dir / "metrics.json", metrics_doc("training"))
        _write_curves(run_dir / "results.png", history)
        stop = _stop_reason(cfg, history, best)
        if stop:
            stopped = stop
            break

    doc = metrics_doc("done")
    doc["stopped"] = stopped or f"epochs ({cfg.epochs})"
    if scenes["test"]:
        best_pred = TorchGraspNetPredictor(weights / "best.pt", device=device)
        test = {}
        for mode in ("exact", "raster"):
            res, _ = evaluate_predictor(best_pred, scenes["test"], iou_mode=mode)
            test[mode] = {"accuracy": res.accuracy, "n_images": res.n_images, "n_success": res.n_success}
        doc["test"] = {"weights": "best.pt", "protocol": cfg.protocol, "accuracy": test["exact"]["accuracy"],
                       "n_images": test["exact"]["n_images"], "by_iou_mode": test,
                       "note": "scored once after training; never used for model selection"}
    atomic_write_json(run_dir / "metrics.json", doc)
    return doc


# --------------------------------------------------------------------------------------------
# export


def export_bundle(run_dir: str | os.PathLike, weights: str = "best.pt", opset: int = 17) -> Path:
    """Export a run's weights to ``run_dir/export/`` (``model.onnx`` + ``model.json``).

    Uses the legacy TorchScript-based ONNX exporter (``dynamo=False``; the dynamo exporter needs
    onnxscript). Input ``input`` ``(B, C, S, S)`` float32, output ``maps`` ``(B, 4, S, S)``.

    Returns:
        The export folder.

    Raises:
        UserError: no such weights.
    """
    import torch

    from toolkit import __version__
    from toolkit.io import atomic_write_bytes, atomic_write_json

    run_dir = Path(run_dir)
    wpath = Path(weights) if Path(weights).is_absolute() else run_dir / "weights" / weights
    if not wpath.is_file() and weights == "best.pt":
        wpath = run_dir / "weights" / "last.pt"
    ckpt = read_checkpoint(wpath)
    cfg = resolve_config(ckpt["config"])
    model = _model_from_state(cfg, ckpt["model_state"]).eval()
    dummy = torch.zeros(1, cfg.net.in_channels, cfg.imgsz, cfg.imgsz)
    buf = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # the legacy exporter announces its removal
        torch.onnx.export(model, (dummy,), buf, dynamo=False, opset_version=opset, input_names=["input"],
                          output_names=["maps"], dynamic_axes={"input": {0: "batch"}, "maps": {0: "batch"}})
    out = run_dir / "export"
    atomic_write_bytes(out / "model.onnx", buf.getvalue())
    metrics_path = run_dir / "metrics.json"
    metrics = json.loads(metrics_path.read_text(encoding="utf-8")) if metrics_path.is_file() else {}
    meta = {
        "format": BUNDLE_FORMAT,
        "task": TASK,
        "names": ["grasp"],
        "onnx": "model.onnx",
        "opset": opset,
        **_bundle_preprocessing(cfg),
        "preprocessing": {
            "window": ("crop: crop_size px centred on a point (reference: mean ground-truth corner), clamped "
                       "inside the image, resized to imgsz" if cfg.protocol == "crop" else
                       "full: whole image scaled by imgsz / max(H, W), centred, zero padding"),
            "rgb": "RGB order, /255, minus the mean over the window's valid pixels, 0 outside the image",
            "depth": "metres, minus the mean over valid pixels, clipped to [-1, 1], 0 at holes/outside",
            "layout": "NCHW float32, channels as 'channels'",
            "resampling": "bilinear (cv2.warpAffine), pixel centres at +0.5",
        },
        "input_name": "input",
        "output_name": "maps",
        "output_layout": {"shape": "(B, 4, imgsz, imgsz)", "channels": list(MAP_NAMES),
                          "width": "opening in input px / decode.max_width_px"},
        "angle_convention": ("closing direction, atan2(dy, dx) in pixel coordinates (y down), wrapped to "
                             "[-pi/2, pi/2); angle = 0.5 * atan2(sin2t, cos2t)"),
        "jaw_size_rule": "height (jaw size) = half the opening width (the reference implementation's rule)",
        "weights": wpath.name,
        "epoch": ckpt.get("epoch"),
        "train_config": ckpt["config"],
        "metrics": {k: metrics.get(k) for k in ("best_epoch", "best_val_accuracy", "protocol", "split", "test")
                    if k in metrics},
        "toolkit_version": __version__,
    }
    atomic_write_json(out / "model.json", meta)
    return out
