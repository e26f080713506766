import math

import torch

from semnav.models.heatmap import MapGeometry
from semnav.models.losses import (
    LossWeights,
    beta_at,
    collision_loss,
    combine_losses,
    coverage_nll,
    kl_diag_gaussians,
    lme_nll,
    plain_nll,
    smooth_cost_map,
)

GEO = MapGeometry(size_m=18.0, resolution_m=0.2, x_min_m=-1.0, y_min_m=-9.0)


def test_lme_equals_plain_likelihood_for_one_path() -> None:
    ll = torch.randn(5, 1) * 10
    mask = torch.ones(5, 1, dtype=torch.bool)
    assert torch.allclose(lme_nll(ll, mask), plain_nll(ll, mask))
    assert torch.allclose(lme_nll(ll, mask), -ll[:, 0])


def test_lme_ignores_padded_paths() -> None:
    ll = torch.tensor([[-3.0, -1.0, 100.0]])
    mask = torch.tensor([[True, True, False]])
    expected = -(math.log(math.exp(-3.0) + math.exp(-1.0)) - math.log(2.0))
    assert abs(float(lme_nll(ll, mask)[0]) - expected) < 1e-5


def test_gradient_flows_mostly_into_winning_hypothesis() -> None:
    ll = torch.tensor([[-40.0, -12.0, -35.0, -30.0]], requires_grad=True)
    mask = torch.ones(1, 4, dtype=torch.bool)
    lme_nll(ll, mask).sum().backward()
    g = -ll.grad[0]  # weight each hypothesis gets in the update
    assert int(g.argmax()) == 1
    assert float(g[1]) > 0.99 * float(g.sum())
    # the mode-averaging baseline spreads the gradient evenly
    ll2 = ll.detach().clone().requires_grad_(True)
    plain_nll(ll2, mask).sum().backward()
    assert torch.allclose(ll2.grad, torch.full_like(ll2.grad, -0.25))


def test_kl_non_negative_and_zero_for_equal() -> None:
    torch.manual_seed(0)
    mu_a, mu_b = torch.randn(100, 16), torch.randn(100, 16)
    lv_a, lv_b = torch.randn(100, 16), torch.randn(100, 16)
    kl = kl_diag_gaussians(mu_a, lv_a, mu_b, lv_b)
    assert bool((kl >= 0).all())
    assert torch.allclose(kl_diag_gaussians(mu_a, lv_a, mu_a, lv_a), torch.zeros(100), atol=1e-5)
    # against the closed form of torch.distributions
    pa = torch.distributions.Normal(mu_a, torch.exp(0.5 * lv_a))
    pb = torch.distributions.Normal(mu_b, torch.exp(0.5 * lv_b))
    ref = torch.distributions.kl_divergence(pa, pb).sum(-1)
    assert torch.allclose(kl, ref, rtol=1e-4, atol=1e-4)


def _wall_map() -> torch.Tensor:
    m = torch.zeros(1, 90, 90)
    m[0, 30:35, :] = 1.0  # a wall across the whole map between x = 5 and 6 m
    m[0, 30:35, 40:50] = 0.0  # with a 2 m gap around y = 0
    return smooth_cost_map(m, 2.0)


def test_collision_loss_free_path_lower_than_through_wall() -> None:
    cmap = _wall_map()
    t = torch.arange(1, 13, dtype=torch.float32)
    through_gap = torch.stack([t, torch.zeros(12)], -1)  # along y = 0
    through_wall = torch.stack([t, torch.full((12,), 5.0)], -1)  # along y = 5 m
    paths = torch.stack([through_gap, through_wall]).unsqueeze(0)  # (1, 2, 12, 2)
    free = collision_loss(paths[:, :1], cmap, GEO)
    wall = collision_loss(paths[:, 1:], cmap, GEO)
    assert float(free) < 0.05
    assert float(wall) > float(free) + 0.3


def test_collision_loss_gradient_pushes_waypoint_off_the_wall() -> None:
    cmap = _wall_map()
    p = torch.tensor([[[[5.4, 3.0]]]], requires_grad=True)  # on the wall's edge, near the gap
    collision_loss(p, cmap, GEO).sum().backward()
    # moving against the gradient moves toward lower cost; check a small step lowers the loss
    with torch.no_grad():
        q = p - 0.05 * p.grad / p.grad.norm()
    assert float(collision_loss(q, cmap, GEO)) < float(collision_loss(p.detach(), cmap, GEO))


def test_combine_losses_ablations() -> None:
    ll_prior = torch.tensor([[-10.0, -2.0]])
    ll_post = torch.tensor([[-1.0, -1.0]])
    kl = torch.tensor([[3.0, 5.0]])
    col = torch.tensor([0.5])
    mask = torch.ones(1, 2, dtype=torch.bool)
    lme = combine_losses(ll_prior, ll_post, kl, col, mask, LossWeights(beta=0.5, collision=10.0))
    base = combine_losses(ll_prior, ll_post, kl, col, mask, LossWeights(beta=0.5, loss="musevae"))
    nocol = combine_losses(ll_prior, ll_post, kl, col, mask, LossWeights(beta=0.5, use_collision=False))
    assert abs(float(base.recon_prior) - 6.0) < 1e-5  # plain average
    assert float(lme.recon_prior) < float(base.recon_prior)  # LME <= plain (Jensen)
    assert abs(float(lme.total) - (float(lme.recon_prior) + 1.0 + 0.5 * 4.0 + 10 * 0.5)) < 1e-4
    assert abs(float(nocol.total) - (float(nocol.recon_prior) + 1.0 + 0.5 * 4.0)) < 1e-4


def test_beta_schedule() -> None:
    assert beta_at(0, 0.0, 1.0, 5, 10) == 0.0
    assert beta_at(4.9, 0.0, 1.0, 5, 10) == 0.0
    assert abs(beta_at(10, 0.0, 1.0, 5, 10) - 0.5) < 1e-9
    assert beta_at(100, 0.0, 1.0, 5, 10) == 1.0


def test_leaving_the_map_does_not_escape_the_collision_loss() -> None:
    # All soft terrain (0.25): a path forward over it must not cost more than one that drives
    # backwards off the map's rear edge (x < -1 m), which read as free before the fix.
    soft = 0.25
    cmap = smooth_cost_map(torch.full((1, 90, 90), soft), 2.0, off_map=soft)
    t = torch.arange(1, 13, dtype=torch.float32)
    forward = torch.stack([t, torch.zeros(12)], -1)
    backward = torch.stack([-t, torch.zeros(12)], -1)
    paths = torch.stack([forward, backward]).unsqueeze(0)  # (1, 2, 12, 2)
    fwd = collision_loss(paths[:, :1], cmap, GEO, off_map=soft)
    bwd = collision_loss(paths[:, 1:], cmap, GEO, off_map=soft)
    assert abs(float(fwd) - float(bwd)) < 1e-4
    assert abs(float(cmap[0, 0, 0]) - soft) < 1e-5  # the padding does not fade the edges to free
    # with a free outside (the old behaviour) going backwards would win by a wide margin
    assert float(collision_loss(paths[:, 1:], smooth_cost_map(torch.full((1, 90, 90), soft), 2.0), GEO)) < 0.1


def test_coverage_prefers_samples_spread_over_the_paths() -> None:
    """coverage_nll is low when every path has a sample near it, whatever the paper's term says."""
    # ll[b, s, m] for S = 2 samples and M = 2 paths: spread = one sample on each path,
    # collapsed = both samples on path 0.
    spread = torch.tensor([[[-1.0, -50.0], [-50.0, -1.0]]])
    collapsed = torch.tensor([[[-1.0, -50.0], [-1.0, -50.0]]])
    mask = torch.ones(1, 2, dtype=torch.bool)
    assert float(coverage_nll(spread, mask)) < float(coverage_nll(collapsed, mask)) - 10.0
    # the paper's LME term (per sample, over the paths) cannot tell the two apart
    w = LossWeights(beta=0.0, use_collision=False)
    post, kl, col = torch.zeros(1, 2), torch.zeros(1, 2), torch.zeros(1)
    a = combine_losses(spread, post, kl, col, mask, w)
    b = combine_losses(collapsed, post, kl, col, mask, w)
    assert abs(float(a.recon_prior) - float(b.recon_prior)) < 1e-5
    # with a weight, the coverage term enters the total; padded paths are ignored
    wc = LossWeights(beta=0.0, use_collision=False, coverage=1.0)
    assert float(combine_losses(collapsed, post, kl, col, mask, wc).total) > float(
        combine_losses(spread, post, kl, col, mask, wc).total
    )
    pad = torch.tensor([[True, False]])  # path 1 is padding: only the samples' fit to path 0 counts
    assert abs(float(coverage_nll(collapsed, pad)) - 1.0) < 1e-5
    assert abs(float(coverage_nll(spread, pad)) - (1.0 + math.log(2.0))) < 1e-4
