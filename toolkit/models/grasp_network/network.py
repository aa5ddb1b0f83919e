"""The generative residual grasp networks (GR-ConvNet family): two variants, one map layout.

Both map an ``(B, C, S, S)`` input (RGB, depth or depth+RGB; ``S`` a multiple of 4) to four
per-pixel maps of the same size, stacked as one ``(B, 4, S, S)`` tensor in this channel order
(:data:`MAP_NAMES`):

0. ``quality``: grasp quality (no output activation, as the reference);
1. ``cos2t`` and 2. ``sin2t``: ``cos(2 theta)`` and ``sin(2 theta)`` of the closing direction
   (the doubled angle makes a grasp and its half turn the same value);
3. ``width``: the opening along the closing direction in input pixels divided by a scale (the
   toolkit's runs: ``max_width_px``, 150 by default; the published weights: trained with 112,
   see :mod:`toolkit.models.grasp_network.decoding`).

``arch: toolkit`` (the default of the toolkit's own training runs): a 3-layer encoder (9x9 s1,
4x4 s2, 4x4 s2; channels ``c, 2c, 4c``; batch norm + ReLU), ``residual_blocks`` residual blocks
at ``4c``, a decoder of two 4x4 s2 transposed convolutions (``2c``, ``c``, batch norm + ReLU)
and a 9x9 convolution + ReLU, optional dropout, four 1x1 heads.

``arch: grconvnet3`` (the published GR-ConvNet, layer for layer as the pickled authors' model:
``conv1`` 9x9 s1 p4, ``conv2``/``conv3`` 4x4 s2 p1, each + batch norm + ReLU; ``res1..res5``
(conv-bn-ReLU-conv-bn plus the identity); ``conv4`` ConvTranspose 4x4 s2 p1 output-padding 1
and ``conv5`` ConvTranspose 4x4 s2 p2 output-padding 1, each + batch norm + ReLU (``S/4 ->
S/2+1 -> S+1``); ``conv6`` ConvTranspose 9x9 s1 p4 with no activation; per head a dropout
(p 0.1) then a 2x2 convolution (``S+1 -> S``). Its parameter names are the authors' (``conv1``,
``res3.bn2``, ``pos_output``, ...), so an imported state loads as is; 479,156 parameters at
``c = 16``. It stays a variant: the toolkit's runs, configs and bundles keep ``arch: toolkit``
(1x1 heads, no odd-sized intermediate maps) unless a config asks for ``grconvnet3``.

``torch`` is imported only by :func:`build_model`.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

__all__ = ["MAP_NAMES", "INPUT_CHANNELS", "ARCHS", "NetConfig", "build_model"]

MAP_NAMES = ("quality", "cos2t", "sin2t", "width")

#: Input kinds and their channel layouts (depth first, as the reference RGB-D network).
INPUT_CHANNELS = {"rgb": ("r", "g", "b"), "depth": ("depth",), "rgbd": ("depth", "r", "g", "b")}

#: Architecture variants (:class:`NetConfig` ``arch``).
ARCHS = ("toolkit", "grconvnet3")


@dataclass(frozen=True)
class NetConfig:
    """Network size.

    Attributes:
        input: ``rgb``, ``depth`` or ``rgbd`` (see :data:`INPUT_CHANNELS`).
        channels: base channel count ``c`` (encoder ``c, 2c, 4c``).
        residual_blocks: number of residual blocks at ``4c`` channels (grconvnet3: 5).
        dropout: dropout before the heads (0 disables it; grconvnet3: 0.1).
        arch: ``toolkit`` or ``grconvnet3`` (see the module docstring).
    """

    input: str = "rgbd"
    channels: int = 16
    residual_blocks: int = 3
    dropout: float = 0.0
    arch: str = "toolkit"

    def __post_init__(self) -> None:
        if self.arch not in ARCHS:
            raise ValueError(f"arch must be one of {', '.join(ARCHS)}, got {self.arch!r}")
        if self.input not in INPUT_CHANNELS:
            raise ValueError(f"input must be one of {', '.join(INPUT_CHANNELS)}, got {self.input!r}")
        if self.channels < 1 or self.residual_blocks < 0:
            raise ValueError("channels must be >= 1 and residual_blocks >= 0")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"dropout must be in [0, 1), got {self.dropout}")

    @property
    def in_channels(self) -> int:
        return len(INPUT_CHANNELS[self.input])


# --------------------------------------------------------------------------------------------
# model (torch)


@functools.cache
def _module_classes():
    """The torch module classes, defined on first use so that importing this file needs no torch."""
    import torch
    from torch import nn

    class ResidualBlock(nn.Module):
        """Two 3x3 conv + batch norm layers with an identity shortcut."""

        def __init__(self, channels: int) -> None:
            super().__init__()
            self.conv1 = nn.Conv2d(channels, channels, 3, padding=1)
            self.bn1 = nn.BatchNorm2d(channels)
            self.conv2 = nn.Conv2d(channels, channels, 3, padding=1)
            self.bn2 = nn.BatchNorm2d(channels)

        def forward(self, x):
            y = torch.relu(self.bn1(self.conv1(x)))
            return x + self.bn2(self.conv2(y))

    def conv_bn(cin: int, cout: int, k: int, s: int, p: int) -> nn.Sequential:
        return nn.Sequential(nn.Conv2d(cin, cout, k, stride=s, padding=p), nn.BatchNorm2d(cout), nn.ReLU())

    def deconv_bn(cin: int, cout: int) -> nn.Sequential:
        return nn.Sequential(nn.ConvTranspose2d(cin, cout, 4, stride=2, padding=1), nn.BatchNorm2d(cout),
                             nn.ReLU())

    class GRConvNet(nn.Module):
        """``(B, C, S, S)`` -> ``(B, 4, S, S)`` maps (quality, cos2t, sin2t, width); ``S % 4 == 0``."""

        def __init__(self, cfg: NetConfig) -> None:
            super().__init__()
            c = cfg.channels
            self.cfg = cfg
            self.encoder = nn.Sequential(conv_bn(cfg.in_channels, c, 9, 1, 4), conv_bn(c, 2 * c, 4, 2, 1),
                                         conv_bn(2 * c, 4 * c, 4, 2, 1))
            self.residual = nn.Sequential(*[ResidualBlock(4 * c) for _ in range(cfg.residual_blocks)])
            self.decoder = nn.Sequential(deconv_bn(4 * c, 2 * c), deconv_bn(2 * c, c),
                                         nn.Conv2d(c, c, 9, padding=4), nn.ReLU())
            self.dropout = nn.Dropout(cfg.dropout) if cfg.dropout > 0 else nn.Identity()
            self.heads = nn.ModuleList([nn.Conv2d(c, 1, 1) for _ in MAP_NAMES])

        def forward(self, x):
            y = self.dropout(self.decoder(self.residual(self.encoder(x))))
            return torch.cat([head(y) for head in self.heads], dim=1)

    class GRConvNet3(nn.Module):
        """The published layers and parameter names; ``(B, C, S, S)`` -> ``(B, 4, S, S)``."""

        def __init__(self, cfg: NetConfig) -> None:
            super().__init__()
            c = cfg.channels
            self.cfg = cfg
            self.conv1 = nn.Conv2d(cfg.in_channels, c, 9, stride=1, padding=4)
            self.bn1 = nn.BatchNorm2d(c)
            self.conv2 = nn.Conv2d(c, 2 * c, 4, stride=2, padding=1)
            self.bn2 = nn.BatchNorm2d(2 * c)
            self.conv3 = nn.Conv2d(2 * c, 4 * c, 4, stride=2, padding=1)
            self.bn3 = nn.BatchNorm2d(4 * c)
            self.res_names = [f"res{i + 1}" for i in range(cfg.residual_blocks)]
            for name in self.res_names:
                setattr(self, name, ResidualBlock(4 * c))
            self.conv4 = nn.ConvTranspose2d(4 * c, 2 * c, 4, stride=2, padding=1, output_padding=1)
            self.bn4 = nn.BatchNorm2d(2 * c)
            self.conv5 = nn.ConvTranspose2d(2 * c, c, 4, stride=2, padding=2, output_padding=1)
            self.bn5 = nn.BatchNorm2d(c)
            self.conv6 = nn.ConvTranspose2d(c, c, 9, stride=1, padding=4)
            self.head_names = ("pos_output", "cos_output", "sin_output", "width_output")
            for name in self.head_names:
                setattr(self, name, nn.Conv2d(c, 1, 2))
            self.dropout_names = ("dropout_pos", "dropout_cos", "dropout_sin", "dropout_wid")
            for name in self.dropout_names:
                setattr(self, name, nn.Dropout(cfg.dropout) if cfg.dropout > 0 else nn.Identity())

        def forward(self, x):
            x = torch.relu(self.bn1(self.conv1(x)))
            x = torch.relu(self.bn2(self.conv2(x)))
            x = torch.relu(self.bn3(self.conv3(x)))
            for name in self.res_names:
                x = getattr(self, name)(x)
            x = torch.relu(self.bn4(self.conv4(x)))
            x = torch.relu(self.bn5(self.conv5(x)))
            x = self.conv6(x)
            return torch.cat([getattr(self, h)(getattr(self, d)(x))
                              for h, d in zip(self.head_names, self.dropout_names)], dim=1)

    return {"toolkit": GRConvNet, "grconvnet3": GRConvNet3}


def build_model(cfg: NetConfig):
    """A freshly initialised network (a ``torch.nn.Module``) for ``cfg`` (its ``arch``)."""
    return _module_classes()[cfg.arch](cfg)

