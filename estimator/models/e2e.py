"""The end-to-end spatio-temporal network (Sec. 4.2.2, Fig. 4.2): a CNN turns every crop of every frame into a
token, the stacked cyclic positional encoding (Eq. 4.13) of the camera yaw and the crop's angular position is
added (Eq. 4.12), a Transformer encoder attends over all tokens, and a dense head gives, per token, the sun
direction in that frame's camera frame and the 9 normalised Lalonde-Matthews sky parameters.

Alignment (each token's sun vector to the world frame with its camera pose) and the mean over tokens are
done outside the network, by :func:`estimator.core.e2e.aggregate_tokens` at inference and :func:`align_mean` in
training, so the exported ONNX takes any number of tokens (frames x crops).

Inputs: ``crops`` (B, T, 3, S, S) sRGB in [0, 1] and ``posenc`` (B, T, width) from
:func:`estimator.core.posenc.stacked_encoding`. Output: (B, T, 12) = sun (3) + normalised parameters (9).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from estimator.core.errors import InputError

from .sunnet import SUNNET_CONFIGS, SunNet

N_PARAMS = 9  # w_sun (3), w_sky (3), beta, kappa, turbidity
N_OUT = 3 + N_PARAMS


@dataclass(frozen=True)
class E2EConfig:
    name: str
    backbone: str  # resnet18 (torchvision) | sunnet-compact | sunnet-tiny (the four-stage trunks)
    input_size: int
    width: int  # token width = transformer width; the stacked encoding fills it
    layers: int
    heads: int
    mlp: int
    dropout: float


E2E_CONFIGS = {
    # The paper's configuration (Sec. 4.3.2): ResNet18 tokens, 4 layers, 4 heads, width 512, MLP 1024, dropout 0.2.
    "paper": E2EConfig("paper", "resnet18", 128, 512, 4, 4, 1024, 0.2),
    # Compact: the four-stage compact trunk (so it can start from that network's weights) and a narrower
    # Transformer of the same depth; trains on a 2-core CPU.
    "compact": E2EConfig("compact", "sunnet-compact", 64, 192, 4, 4, 384, 0.1),
    # Tiny: for tests.
    "tiny": E2EConfig("tiny", "sunnet-tiny", 32, 48, 1, 2, 64, 0.0),
}

_MEAN = (0.485, 0.456, 0.406)
_STD = (0.229, 0.224, 0.225)


class _Backbone(nn.Module):
    """Crops (N, 3, S, S) in [0, 1] -> (N, width) features."""

    def __init__(self, kind: str, width: int):
        super().__init__()
        if kind == "resnet18":
            from torchvision.models import resnet18

            net = resnet18(weights=None)
            net.fc = nn.Identity()
            self.net, c = net, 512
        elif kind.startswith("sunnet-"):
            sn = SunNet(SUNNET_CONFIGS[kind.split("-", 1)[1]])
            self.net, c = nn.Sequential(sn.features, nn.AdaptiveAvgPool2d(1), nn.Flatten()), sn.head.in_features
        else:
            raise InputError(f"unknown backbone {kind!r}")
        self.proj = nn.Identity() if c == width else nn.Linear(c, width)
        self.register_buffer("mean", torch.tensor(_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(_STD).view(1, 3, 1, 1), persistent=False)

    def forward(self, x):
        return self.proj(self.net((x - self.mean) / self.std))


class EncoderLayer(nn.Module):
    """A post-norm Transformer encoder layer (as ``nn.TransformerEncoderLayer`` with ReLU), written with plain
    ops so the ONNX export keeps the number of tokens dynamic (torch's fused attention bakes it in)."""

    def __init__(self, width: int, heads: int, mlp: int, dropout: float):
        super().__init__()
        if width % heads:
            raise InputError(f"transformer width {width} is not a multiple of {heads} heads")
        self.heads = heads
        self.qkv = nn.Linear(width, 3 * width)
        self.out = nn.Linear(width, width)
        self.ff = nn.Sequential(nn.Linear(width, mlp), nn.ReLU(), nn.Dropout(dropout), nn.Linear(mlp, width))
        self.norm1, self.norm2 = nn.LayerNorm(width), nn.LayerNorm(width)
        self.drop1, self.drop2, self.drop_attn = nn.Dropout(dropout), nn.Dropout(dropout), nn.Dropout(dropout)

    def forward(self, x):
        b, t, w = x.shape
        q, k, v = self.qkv(x).view(b, t, 3, self.heads, w // self.heads).permute(2, 0, 3, 1, 4).unbind(0)
        att = torch.softmax(q @ k.transpose(-1, -2) * (w // self.heads) ** -0.5, dim=-1)
        y = (self.drop_attn(att) @ v).transpose(1, 2).reshape(b, t, w)
        x = self.norm1(x + self.drop1(self.out(y)))
        return self.norm2(x + self.drop2(self.ff(x)))


class E2ENet(nn.Module):
    def __init__(self, cfg: E2EConfig):
        super().__init__()
        self.cfg = cfg
        self.backbone = _Backbone(cfg.backbone, cfg.width)
        self.encoder = nn.Sequential(*[EncoderLayer(cfg.width, cfg.heads, cfg.mlp, cfg.dropout)
                                       for _ in range(cfg.layers)])
        self.head = nn.Linear(cfg.width, N_OUT)

    def forward(self, crops, posenc):
        b, t = crops.shape[0], crops.shape[1]
        tokens = self.backbone(crops.flatten(0, 1)).view(b, t, -1) + posenc
        return self.head(self.encoder(tokens))

    def load_backbone(self, sunnet_state: dict) -> int:
        """Start the trunk from a four-stage SunNet checkpoint's weights (same trunk config); returns the
        number of tensors loaded."""
        if not self.cfg.backbone.startswith("sunnet-"):
            raise InputError(f"init_backbone: config {self.cfg.name!r} has a {self.cfg.backbone} trunk, not a SunNet")
        feats = {k[len("features."):]: v for k, v in sunnet_state.items() if k.startswith("features.")}
        try:
            self.backbone.net[0].load_state_dict(feats)
        except RuntimeError as exc:
            raise InputError(f"init_backbone: the checkpoint's trunk does not match {self.cfg.backbone} ({exc})") from exc
        return len(feats)


def align_mean(out: torch.Tensor, R_world_from_camera: torch.Tensor):
    """(B, T, 12) token outputs and (B, T, 3, 3) poses -> world sun vector (B, 3) and parameters (B, 9), the
    means over tokens after alignment (Sec. 4.2.2, Alignment), and every token's aligned sun (B, T, 3).
    Training's copy of :func:`estimator.core.e2e.aggregate_tokens`, kept differentiable."""
    sun = torch.einsum("btij,btj->bti", R_world_from_camera, out[..., :3])
    return sun.mean(dim=1), out[..., 3:].mean(dim=1), sun


def build_e2e(name: str) -> E2ENet:
    if name not in E2E_CONFIGS:
        raise InputError(f"unknown model config {name!r} (choose from {', '.join(E2E_CONFIGS)})")
    return E2ENet(E2E_CONFIGS[name])
