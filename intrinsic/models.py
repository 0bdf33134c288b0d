"""Sec. 3.2 / 3.3: a standard U-Net (288x288 in the paper) producing albedo (3 channels, in [0, 1]) and shading
(3 channels, >= 0), plus an MLP of three dense layers on the globally pooled deepest features that regresses
the sun direction (a 3D vector in the camera frame). ``skip=False`` gives the autoencoder Sec. 3.5 suggests.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import torch
from torch import nn

from estimator.core.errors import InputError


@dataclass(frozen=True)
class UNetConfig:
    name: str
    input_size: int
    base: int  # channels at full resolution; doubled at every level
    depth: int  # number of downsamplings
    mlp: tuple[int, int] = (256, 128)
    skip: bool = True


CONFIGS = {
    "paper": UNetConfig("paper", 288, 64, 4),
    "paper-autoencoder": UNetConfig("paper-autoencoder", 288, 64, 4, skip=False),
    "compact": UNetConfig("compact", 128, 16, 4, (128, 64)),
    "compact-autoencoder": UNetConfig("compact-autoencoder", 128, 16, 4, (128, 64), skip=False),
    "tiny": UNetConfig("tiny", 32, 4, 2, (16, 8)),
}


def _block(cin, cout):
    return nn.Sequential(nn.Conv2d(cin, cout, 3, padding=1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True),
                         nn.Conv2d(cout, cout, 3, padding=1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


class IntrinsicUNet(nn.Module):
    def __init__(self, cfg: UNetConfig):
        super().__init__()
        self.cfg = cfg
        ch = [cfg.base * 2**i for i in range(cfg.depth + 1)]
        self.down = nn.ModuleList([_block(3, ch[0])] + [_block(ch[i], ch[i + 1]) for i in range(cfg.depth)])
        self.pool = nn.MaxPool2d(2)
        self.up = nn.ModuleList([nn.ConvTranspose2d(ch[i + 1], ch[i], 2, stride=2) for i in reversed(range(cfg.depth))])
        mult = 2 if cfg.skip else 1
        self.dec = nn.ModuleList([_block(ch[i] * mult, ch[i]) for i in reversed(range(cfg.depth))])
        self.albedo = nn.Conv2d(ch[0], 3, 1)
        self.shading = nn.Conv2d(ch[0], 3, 1)
        h1, h2 = cfg.mlp
        self.mlp = nn.Sequential(nn.Linear(ch[-1], h1), nn.ReLU(inplace=True), nn.Linear(h1, h2), nn.ReLU(inplace=True),
                                 nn.Linear(h2, 3))

    def forward(self, x):
        """x (N, 3, S, S) -> albedo (N, 3, S, S) in [0, 1], shading (N, 3, S, S) >= 0, sun (N, 3)."""
        skips = []
        h = x
        for i, block in enumerate(self.down):
            h = block(h if i == 0 else self.pool(h))
            skips.append(h)
        sun = self.mlp(h.mean(dim=(2, 3)))
        for up, dec, skip in zip(self.up, self.dec, reversed(skips[:-1])):
            h = up(h)
            h = dec(torch.cat([h, skip], dim=1) if self.cfg.skip else h)
        return torch.sigmoid(self.albedo(h)), nn.functional.softplus(self.shading(h)), sun


def build(name: str, input_size: int = 0) -> IntrinsicUNet:
    """The named configuration; ``input_size`` > 0 trains and runs it at another square size (the network is
    fully convolutional up to the pooled sun head), which must be a multiple of 2**depth."""
    if name not in CONFIGS:
        raise InputError(f"unknown intrinsic model {name!r} (choose from {', '.join(CONFIGS)})")
    cfg = CONFIGS[name]
    if input_size:
        if input_size < 0 or input_size % 2**cfg.depth:
            raise InputError(f"input_size {input_size}: must be a positive multiple of {2**cfg.depth} for {name!r}")
        cfg = replace(cfg, input_size=input_size)
    return IntrinsicUNet(cfg)
