"""Training-run options of the grasp network (``configs/train/grasp-network.yaml``)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from toolkit.config import num
from toolkit.models.grasp_network.decoding import REFERENCE_DECODE, DecodeConfig
from toolkit.models.grasp_network.network import NetConfig

TASK = "grasp-network"
BUNDLE_FORMAT = "grasptk-grasp-network/1"
PROTOCOLS = ("crop", "full")
#: Input preprocessing profiles (:mod:`toolkit.models.grasp_network.window`).
PREPROCESS_PROFILES = ("toolkit", "reference")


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

    degrees: float = num(180.0, 0.0, 180.0)
    translate: float = num(0.1, 0.0, 1.0)
    scale: float = num(0.25, 0.0, 0.99)
    fliplr: float = num(0.5, 0.0, 1.0)
    flipud: float = num(0.0, 0.0, 1.0)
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
        arch: ``toolkit`` (default) or ``grconvnet3`` (the published layers; see
            :mod:`toolkit.models.grasp_network.network`).
        max_width_px: width-map normalisation of the training targets (input px); the published
            GR-ConvNet trained with 112.
        preprocess: ``toolkit`` (resampled window, means over valid pixels, NaN-aware) or
            ``reference`` (the published pipeline's crop and normalisation; ``crop`` protocol
            with ``crop_size == imgsz``; see :mod:`toolkit.models.grasp_network.window`).
        decoding: ``toolkit`` or ``reference`` (:mod:`toolkit.models.grasp_network.decoding`).
        width_scale_px: decoding's width scale (input px per width-map unit); None = ``max_width_px``.
            Imported GR-ConvNet runs set the reference's 150 (it trained with 112).
        init: start from another grasp-network run's weights: a run folder (its
            ``weights/best.pt``, else ``last.pt``) or a ``.pt`` file (resolved as for Ultralytics
            runs, :func:`toolkit.train.init_weights`). The network must have the same layers
            (``input``, ``channels``, ``residual_blocks``, ``arch``); the resolved path and its
            sha256 are saved in the run's ``config.yaml`` (``init``, ``init_sha256``), its
            checkpoints and the export bundle's ``model.json`` (``init``).
        model: the older name of ``init`` (a ``.pt``; same loading, checks and record).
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
    fold: int = num(0, 0, 99)
    folds: int = num(5, 2, 100)
    val_fraction: float = num(0.1, 0.0, 0.9)
    input: str = "rgbd"
    protocol: str = "crop"
    imgsz: int = num(224, 32, 4096)
    crop_size: int = num(224, 32, 4096)
    channels: int = num(16, 1, 1024)
    residual_blocks: int = num(3, 0, 64)
    dropout: float = num(0.0, 0.0, 1.0)
    arch: str = "toolkit"
    max_width_px: float = num(150.0, 1.0, 1e5)
    preprocess: str = "toolkit"
    decoding: str = "toolkit"
    width_scale_px: float | None = num(None, 0.001, 1e5)
    init: str | None = None
    model: str | None = None
    epochs: int = num(30, 1, 100_000)
    time: float | None = num(None, 0.0, 10000.0)
    patience: int = num(0, 0, 100_000)
    batch: int = num(8, 1, 4096)
    lr0: float = num(1e-3, 0.0, 10.0)
    weight_decay: float = num(0.0, 0.0, 1.0)
    device: str = "auto"
    seed: int = num(0, 0, None)
    workers: int = num(0, 0, 256)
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
        if self.preprocess not in PREPROCESS_PROFILES:
            raise ValueError(f"preprocess must be one of {', '.join(PREPROCESS_PROFILES)}, got {self.preprocess!r}")
        if self.preprocess == "reference" and (self.protocol != "crop" or self.crop_size != self.imgsz):
            raise ValueError("preprocess: reference needs protocol: crop and crop_size == imgsz (no resize)")
        self.net  # noqa: B018 - validates the network fields
        self.decode  # noqa: B018 - validates the decoding fields

    @property
    def net(self) -> NetConfig:
        return NetConfig(self.input, self.channels, self.residual_blocks, self.dropout, self.arch)

    @property
    def decode(self) -> DecodeConfig:
        scale = self.max_width_px if self.width_scale_px is None else self.width_scale_px
        if self.decoding == "reference":
            return replace(REFERENCE_DECODE, width_scale_px=scale)
        return DecodeConfig(profile=self.decoding, width_scale_px=scale)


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


