"""The single-image sun-direction network of the four-stage approach (Sec. 4.2.1, Fig. 4.6).

A convolutional stem, 8 (paper) or 6 (compact) ResNeXt bottleneck blocks each followed by CBAM, global
average pooling and one dense layer to a 3D sun vector in the (crop's) camera frame. The vector is not
normalised: L_norm (Eq. 4.2) pulls its length to 1.

Inputs are sRGB images scaled to [0, 1], NCHW, normalised inside the network with fixed ImageNet-style
statistics so exported ONNX models need no preprocessing beyond the resize.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from estimator.core.errors import InputError

from .layers import BottleneckCBAM


@dataclass(frozen=True)
class SunNetConfig:
    name: str
    input_size: int
    stem_channels: int
    stem_kernel: int
    stem_stride: int
    stem_pool: bool
    # per block: (3x3 filters, cardinality, stride, output channels)
    blocks: tuple[tuple[int, int, int, int], ...]


SUNNET_CONFIGS = {
    # The paper's configuration: 256x256 input, 8 bottleneck blocks with CBAM (Fig. 4.6).
    "paper": SunNetConfig("paper", 256, 64, 7, 2, True, (
        (64, 32, 1, 128), (64, 32, 1, 128), (128, 32, 2, 256), (128, 32, 1, 256),
        (256, 32, 2, 512), (256, 32, 1, 512), (512, 32, 2, 1024), (512, 32, 1, 1024))),
    # Compact: trains and runs on a 2-core CPU (about 0.35 s per batch of 64 there); 64x64 input, 6 blocks.
    "compact": SunNetConfig("compact", 64, 32, 5, 2, False, (
        (32, 8, 2, 64), (48, 8, 1, 96), (64, 8, 2, 128), (96, 8, 1, 192), (128, 8, 2, 256), (128, 8, 1, 256))),
    # Tiny: for tests.
    "tiny": SunNetConfig("tiny", 32, 8, 3, 2, False, ((8, 2, 1, 16), (16, 4, 2, 32))),
}

_MEAN = (0.485, 0.456, 0.406)
_STD = (0.229, 0.224, 0.225)


class SunNet(nn.Module):
    def __init__(self, cfg: SunNetConfig):
        super().__init__()
        self.cfg = cfg
        layers = [nn.Conv2d(3, cfg.stem_channels, cfg.stem_kernel, stride=cfg.stem_stride,
                            padding=cfg.stem_kernel // 2, bias=False),
                  nn.BatchNorm2d(cfg.stem_channels), nn.ReLU(inplace=True)]
        if cfg.stem_pool:
            layers.append(nn.MaxPool2d(3, stride=2, padding=1))
        c = cfg.stem_channels
        for width, card, stride, out in cfg.blocks:
            layers.append(BottleneckCBAM(c, width, card, stride, out))
            c = out
        self.features = nn.Sequential(*layers)
        self.head = nn.Linear(c, 3)
        self.register_buffer("mean", torch.tensor(_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(_STD).view(1, 3, 1, 1), persistent=False)

    def forward(self, x):
        """x: (N, 3, S, S) sRGB in [0, 1] -> (N, 3) sun vectors in each input's camera frame."""
        f = self.features((x - self.mean) / self.std)
        return self.head(f.mean(dim=(2, 3)))


def build_sunnet(name: str) -> SunNet:
    if name not in SUNNET_CONFIGS:
        raise InputError(f"unknown model config {name!r} (choose from {', '.join(SUNNET_CONFIGS)})")
    return SunNet(SUNNET_CONFIGS[name])
