"""The NaVAE training objective (Sec. III-A.4).

    L_total = beta KL(p_theta || q_phi) + L_recon + lambda L_col

with L_recon either the paper's log-mean-exp form (eq. navae-recon-loss) or, for the BaseL
ablation, the MUSE-VAE ELBO (eq. elbo). All functions take per-path log-likelihoods so that they
can be tested on their own; `navae_loss` wires them to the network.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import torch

from semnav.models.heatmap import MapGeometry, gaussian_blur, sample_map


def kl_diag_gaussians(
    mu_a: torch.Tensor, logvar_a: torch.Tensor, mu_b: torch.Tensor, logvar_b: torch.Tensor
) -> torch.Tensor:
    """KL(N(mu_a, diag e^logvar_a) || N(mu_b, diag e^logvar_b)), summed over the last axis.

    The paper's term is KL(p_theta || q_phi): call with a = prior, b = posterior (eq. elbo).
    (..., Z) -> (...); non-negative up to rounding.
    """
    var_ratio = torch.exp(logvar_a - logvar_b)
    diff2 = (mu_a - mu_b) ** 2 * torch.exp(-logvar_b)
    return 0.5 * (var_ratio + diff2 - 1.0 - (logvar_a - logvar_b)).sum(dim=-1)


def masked_mean(x: torch.Tensor, mask: torch.Tensor, dim: int = -1) -> torch.Tensor:
    m = mask.to(x.dtype)
    return (x * m).sum(dim) / m.sum(dim).clamp(min=1.0)


def lme_nll(ll: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Log-mean-exp reconstruction for the prior (Sec. III-A.4, eq. navae-recon-loss, first term).

    -log( (1/M) sum_m p(y_m | z_p, x) ) with ll: (B, M) log p(y_m | z_p, x) and mask: (B, M) the
    valid paths (M = count per sample). A soft winner-takes-all: d/d ll_m = softmax_m(ll).
    Returns (B,).
    """
    neg = torch.finfo(ll.dtype).min
    lse = torch.logsumexp(torch.where(mask, ll, neg), dim=-1)
    count = mask.sum(dim=-1).clamp(min=1).to(ll.dtype)
    return -(lse - torch.log(count))


def plain_nll(ll: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """-(1/M) sum_m log p(y_m | z, x): the plain likelihood averaged over the valid paths. (B,)"""
    return -masked_mean(ll, mask)


def smooth_cost_map(cost: torch.Tensor, sigma_px: float, off_map: float = 0.0) -> torch.Tensor:
    """GK(M_sem): the Gaussian-kernel-smoothed semantic (non-traversability) map, (B, H, W).

    Smoothing is done once per sample, before bilinear sampling at the waypoints (eq. col-loss).
    The map is padded with `off_map` (the cost of cells beyond its edge), the value
    `collision_loss` must be given for points off the map too.
    """
    if off_map == 0.0:
        return gaussian_blur(cost, sigma_px)
    return gaussian_blur(cost - off_map, sigma_px) + off_map


def collision_loss(
    positions_m: torch.Tensor, smoothed_cost: torch.Tensor, geometry: MapGeometry, off_map: float = 0.0
) -> torch.Tensor:
    """L_col = log( sum_{p in y'} GK(M_sem)(p) ) (Sec. III-A.4, eq. col-loss).

    positions_m: (B, S, T, 2) predicted waypoints [m]; smoothed_cost: (B, H, W) GK(M_sem), 0 on free
    cells and up to 1 on non-traversable ones, read bilinearly (torch grid_sample) so the gradient
    pushes waypoints downhill. The sum is shifted by 1 (log(1 + sum)) so a path on free cells scores
    exactly 0 and the log stays finite. Returns (B,) averaged over the S paths.

    Waypoints off the map cost `off_map` (use the value the map was smoothed with). It must not be
    0 when on-map terrain costs more than 0: a free outside lets the decoder escape L_col by
    leaving the map (driving backwards behind its rear edge), which is what training did with 0.
    """
    b, s, t, _ = positions_m.shape
    pts = positions_m.reshape(b, s * t, 2)
    vals = (sample_map(smoothed_cost - off_map, pts, geometry, padding="zeros") + off_map).reshape(b, s, t)
    vals = vals.clamp(min=0.0)
    return torch.log1p(vals.sum(dim=-1)).mean(dim=-1)


@dataclass(frozen=True)
class LossWeights:
    beta: float = 1.0  # KL weight (annealed by the schedule)
    collision: float = 10.0  # lambda
    loss: Literal["lme", "musevae"] = "lme"
    use_collision: bool = True
    coverage: float = 0.0  # weight of the prior coverage term (0 = the paper's objective)


@dataclass
class LossTerms:
    total: torch.Tensor  # ()
    recon_prior: torch.Tensor  # ()
    recon_post: torch.Tensor  # ()
    kl: torch.Tensor  # ()
    col: torch.Tensor  # ()
    recon_cover: torch.Tensor  # ()

    def as_floats(self) -> dict[str, float]:
        keys = ("total", "recon_prior", "recon_post", "kl", "col", "recon_cover")
        return {k: float(getattr(self, k).detach()) for k in keys}


def coverage_nll(ll: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """-(1/M) sum_m log( (1/S) sum_s p(y_m | z_s, x) ): every ground-truth path near some sample.

    The dual of eq. navae-recon-loss over S prior samples: log-mean-exp over the samples for each
    path, where the paper's term takes it over the paths for each sample. It asks the prior to
    cover all M paths at once, which a single sample per context cannot. ll: (B, S, M). (B,)
    """
    s = ll.shape[1]
    per_path = torch.logsumexp(ll, dim=1) - math.log(s)  # (B, M)
    return -masked_mean(per_path, mask)


def combine_losses(
    ll_prior: torch.Tensor,  # (B, M) or (B, S, M): log p(y_m | z_p^s, x)
    ll_post: torch.Tensor,  # (B, M) log p(y_m | z_q^m, x)
    kl: torch.Tensor,  # (B, M) KL(p || q_m)
    col: torch.Tensor,  # (B,) collision loss of the prior samples
    mask: torch.Tensor,  # (B, M) valid paths
    w: LossWeights,
) -> LossTerms:
    """L_total = beta KL + L_recon + lambda L_col, averaged over the batch.

    w.loss = "lme": L_recon = eq. navae-recon-loss (log-mean-exp for the prior, plain likelihood for
    the posterior). w.loss = "musevae": the BaseL ablation, eq. elbo (plain likelihood for both).
    Log-likelihoods are sums over the 2 T waypoint coordinates and KL a sum over the latent axes,
    as in the paper's formulas; samples without any ground-truth path are skipped. With S prior
    samples per context, the prior term is averaged over them (a Monte Carlo estimate of the
    expectation over z_p) and w.coverage > 0 adds `coverage_nll`.
    """
    has_path = mask.any(dim=-1)  # (B,) samples with at least one path
    keep = has_path.to(ll_prior.dtype)
    denom = keep.sum().clamp(min=1.0)
    ll3 = ll_prior if ll_prior.ndim == 3 else ll_prior.unsqueeze(1)  # (B, S, M)
    mask3 = mask.unsqueeze(1)  # (B, 1, M)
    prior_nll = (lme_nll(ll3, mask3) if w.loss == "lme" else plain_nll(ll3, mask3)).mean(dim=1)  # (B,)
    post_nll = plain_nll(ll_post, mask)
    kl_b = masked_mean(kl, mask)
    recon_prior = (prior_nll * keep).sum() / denom
    recon_post = (post_nll * keep).sum() / denom
    kl_mean = (kl_b * keep).sum() / denom
    col_mean = col.mean() if w.use_collision else col.new_zeros(())
    cov_mean = (coverage_nll(ll3, mask) * keep).sum() / denom
    total = recon_prior + recon_post + w.beta * kl_mean
    if w.use_collision:
        total = total + w.collision * col_mean
    if w.coverage > 0:
        total = total + w.coverage * cov_mean
    return LossTerms(
        total=total,
        recon_prior=recon_prior,
        recon_post=recon_post,
        kl=kl_mean,
        col=col_mean,
        recon_cover=cov_mean,
    )


def beta_at(epoch: float, start: float, end: float, warmup_epochs: int, ramp_epochs: int) -> float:
    """KL annealing: `start` during warm-up (until reconstruction is good), then a linear ramp."""
    if epoch < warmup_epochs:
        return start
    if ramp_epochs <= 0:
        return end
    f = min(1.0, (epoch - warmup_epochs) / ramp_epochs)
    return start + f * (end - start)
