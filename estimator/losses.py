"""Losses of the reference in torch.

- Eq. 4.1 to 4.4: ``L_sun = L_cosine + L_norm + L_hemi`` for sun vectors (also Eq. 3.2 for the intrinsic MLP).
- L_hemi takes the "up" direction explicitly: the thesis writes ``max(0, -z_pred)`` with z the altitude
  component; in our camera frames up is +Y for a level camera, and exactly ``R^T (0, 0, 1)`` for a known pose.
- ``decoupled`` (ours, not the thesis'): L_cosine replaced by an elevation term and an azimuth term. Under
  L_cosine a crop whose azimuth the network cannot tell is best answered by the mean of the possible suns, which
  points up: the network's answers then sit high whatever the truth (96 validation sequences, the four-stage
  network trained under Eq. 4.4: low suns answered at a median 60.8 deg, suns of 15-35 deg at 73.3 deg with the
  azimuth 9.4 deg off; docs/eval/elevation-bias-validation-four-stage-v2/). Here
  the elevation is learned by its own L1 term, which no azimuth doubt can move, and the azimuth by the cosine
  between the horizontal parts, weighted by the cosine of the true elevation (a high sun's azimuth matters less).
"""

from __future__ import annotations

import torch

LOSSES = ("eq4.4", "decoupled")


def _up(pred: torch.Tensor, up: torch.Tensor | None) -> torch.Tensor:
    if up is not None:
        return up
    return torch.tensor([0.0, 1.0, 0.0], dtype=pred.dtype, device=pred.device).expand_as(pred)


def sun_losses(pred: torch.Tensor, target: torch.Tensor, up: torch.Tensor | None = None,
               kind: str = "eq4.4") -> dict[str, torch.Tensor]:
    """pred (N, 3) raw network output, target (N, 3) unit vectors, up (N, 3) unit vectors or None (= +Y).
    ``kind``: ``eq4.4`` (the thesis) or ``decoupled`` (elevation and azimuth terms instead of L_cosine)."""
    if kind not in LOSSES:
        raise ValueError(f"unknown sun loss {kind!r} (choose from {', '.join(LOSSES)})")
    up = _up(pred, up)
    norm = pred.norm(dim=1).clamp_min(1e-8)
    l_norm = (1.0 - norm) ** 2
    alt = (pred * up).sum(dim=1)
    l_hemi = torch.relu(-alt)
    l_cos = 1.0 - (pred * target).sum(dim=1) / norm
    terms = {"cosine": l_cos.mean(), "norm": l_norm.mean(), "hemi": l_hemi.mean()}
    if kind == "eq4.4":
        terms["total"] = terms["cosine"] + terms["norm"] + terms["hemi"]
        return terms
    alt_true = (target * up).sum(dim=1).clamp(-1.0, 1.0)
    el_pred = torch.asin((alt / norm).clamp(-1.0 + 1e-6, 1.0 - 1e-6))
    terms["elevation"] = (el_pred - torch.asin(alt_true)).abs().mean()
    h_pred = pred - alt[:, None] * up
    h_true = target - alt_true[:, None] * up
    w = h_true.norm(dim=1)  # cos(true elevation)
    cos_az = (h_pred * h_true).sum(dim=1) / (h_pred.norm(dim=1) * w).clamp_min(1e-6)
    terms["azimuth"] = (w * (1.0 - cos_az)).mean()
    terms["total"] = terms["elevation"] + terms["azimuth"] + terms["norm"] + terms["hemi"]  # L_cosine only logged
    return terms


def angular_error_deg_t(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    c = (pred * target).sum(dim=1) / (pred.norm(dim=1) * target.norm(dim=1)).clamp_min(1e-8)
    return torch.rad2deg(torch.arccos(c.clamp(-1, 1)))
