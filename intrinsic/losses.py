"""Eq. 3.1 (four cross-reconstruction terms, MSE) and Eq. 3.2 (cosine lighting loss), plus the optional
direct supervision with ground-truth passes and the decomposition error measures used in evaluation."""

from __future__ import annotations

import torch
import torch.nn.functional as F


def recon_terms(A, S, I) -> dict[str, torch.Tensor]:
    """A, S, I: lists [A1, A2, A3] etc. of (N, 3, H, W). I1 = ref, I2 = same albedo, I3 = same shading."""
    (A1, A2, A3), (S1, S2, S3), (I1, I2, I3) = A, S, I
    return {
        "L1": F.mse_loss(A2 * S1, I1),  # A2 = A1
        "L2": F.mse_loss(A1 * S2, I2),
        "L3": F.mse_loss(A1 * S3, I1),  # S3 = S1
        "L4": F.mse_loss(A3 * S1, I3),
    }


def lighting_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Eq. 3.2: ``1 - v_gt . v_pred / |v_pred|`` (mean over the batch)."""
    return (1.0 - (pred * target).sum(dim=1) / pred.norm(dim=1).clamp_min(1e-8)).mean()


def supervised_shading_target(gt_shading: torch.Tensor, gt_albedo: torch.Tensor, white: float) -> torch.Tensor:
    """The shading that direct supervision asks for: the ground truth, capped where albedo x shading would pass
    the white point ``white`` (> 0) of the clipped reconstruction target, so that A x S_target is that target.
    Unclipped, a few sunlit shading peaks (up to 165 where the image's mean is 0.18) make up nearly all of the MSE."""
    if white <= 0:
        return gt_shading
    return torch.minimum(gt_shading, white / gt_albedo.clamp_min(1e-3))


def total_loss(A, S, I, suns, sun_gt, w_recon=1.0, w_light=1.0, gt_albedo=None, gt_shading=None,
               w_supervised=0.0) -> dict[str, torch.Tensor]:
    terms = recon_terms(A, S, I)
    terms["recon"] = sum(terms[k] for k in ("L1", "L2", "L3", "L4"))
    terms["lighting"] = sum(lighting_loss(p, t) for p, t in zip(suns, sun_gt)) / len(suns)
    total = w_recon * terms["recon"] + w_light * terms["lighting"]
    if w_supervised > 0 and gt_albedo is not None:
        terms["supervised"] = sum(F.mse_loss(a, g) for a, g in zip(A, gt_albedo)) + \
            sum(F.mse_loss(s, g) for s, g in zip(S, gt_shading))
        total = total + w_supervised * terms["supervised"]
    terms["total"] = total
    return terms


def si_mse(pred: torch.Tensor, gt: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
    """Scale-invariant MSE per image (Grosse et al. 2009): MSE after the best scalar fit of pred to gt."""
    if mask is None:
        mask = torch.ones_like(gt[:, :1])
    m = mask.expand_as(gt)
    alpha = (pred * gt * m).sum(dim=(1, 2, 3)) / (pred * pred * m).sum(dim=(1, 2, 3)).clamp_min(1e-10)
    err = ((alpha[:, None, None, None] * pred - gt) ** 2 * m).sum(dim=(1, 2, 3))
    return err / m.sum(dim=(1, 2, 3)).clamp_min(1)


def local_mse(pred: torch.Tensor, gt: torch.Tensor, window: int = 20, mask=None) -> torch.Tensor:
    """Local MSE: scale-invariant MSE over half-overlapping windows, averaged (Grosse et al. 2009). Per-window
    sums come from one pooling pass each: with a = <p, g> / <p, p>, the window's error is
    a^2 <p, p> - 2 a <p, g> + <g, g> over its (masked) pixels and channels."""
    if mask is None:
        mask = torch.ones_like(gt[:, :1])
    m = mask.expand_as(gt)
    H, W = gt.shape[-2:]
    kh, kw = min(window, H), min(window, W)
    step = max(window // 2, 1)

    def sums(x):  # (N, C, H, W) -> (N, windows): sum over channels and each window
        return F.avg_pool2d(x.sum(dim=1, keepdim=True), (kh, kw), stride=step).flatten(1) * (kh * kw)

    pp, pg, gg, n = sums(pred * pred * m), sums(pred * gt * m), sums(gt * gt * m), sums(m)
    alpha = pg / pp.clamp_min(1e-10)
    err = (alpha * alpha * pp - 2 * alpha * pg + gg).clamp_min(0)
    return (err / n.clamp_min(1)).mean(dim=1)
