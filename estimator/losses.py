"""Losses of the reference in torch.

- Eq. 4.1 to 4.4: ``L_sun = L_cosine + L_norm + L_hemi`` for sun vectors (also Eq. 3.2 for the intrinsic MLP).
- L_hemi takes the "up" direction explicitly: the thesis writes ``max(0, -z_pred)`` with z the altitude
  component; in our camera frames up is +Y for a level camera, and exactly ``R^T (0, 0, 1)`` for a known pose.
"""

from __future__ import annotations

import torch


def sun_losses(pred: torch.Tensor, target: torch.Tensor, up: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
    """pred (N, 3) raw network output, target (N, 3) unit vectors, up (N, 3) unit vectors or None (= +Y)."""
    norm = pred.norm(dim=1).clamp_min(1e-8)
    l_cos = 1.0 - (pred * target).sum(dim=1) / norm
    l_norm = (1.0 - norm) ** 2
    if up is None:
        alt = pred[:, 1]
    else:
        alt = (pred * up).sum(dim=1)
    l_hemi = torch.relu(-alt)
    terms = {"cosine": l_cos.mean(), "norm": l_norm.mean(), "hemi": l_hemi.mean()}
    terms["total"] = terms["cosine"] + terms["norm"] + terms["hemi"]
    return terms


def angular_error_deg_t(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    c = (pred * target).sum(dim=1) / (pred.norm(dim=1) * target.norm(dim=1)).clamp_min(1e-8)
    return torch.rad2deg(torch.arccos(c.clamp(-1, 1)))
