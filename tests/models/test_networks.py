import math

import pytest
import torch

from semnav.models.navae import NaVAE, NavaeConfig
from semnav.models.pointnet import PointNet, weighted_cross_entropy


def _context_inputs(cfg: NavaeConfig, b: int) -> tuple[torch.Tensor, ...]:
    g = cfg.pointnet.global_dim
    return (
        torch.randn(b, cfg.n_clouds, g),
        torch.randn(b, cfg.history_states, 4),
        torch.rand(b, 2) * 10,
        torch.rand(b, cfg.geometry.cells, cfg.geometry.cells) * 2,
    )


def test_pointnet_shapes_and_mask(tiny_cfg: NavaeConfig) -> None:
    pn = PointNet(tiny_cfg.pointnet).eval()
    pts = torch.randn(2, 100, 4)
    out = pn(pts)
    assert out.logits.shape == (2, 100, 2)
    assert out.global_feature.shape == (2, tiny_cfg.pointnet.global_dim)
    assert out.margin.shape == (2, 100)
    # masked points do not reach the global feature
    valid = torch.ones(2, 100, dtype=torch.bool)
    valid[:, 50:] = False
    pts2 = pts.clone()
    pts2[:, 50:] = 1000.0
    assert torch.allclose(pn(pts, valid).global_feature, pn(pts2, valid).global_feature)


def test_pointnet_rejects_bad_shape(tiny_cfg: NavaeConfig) -> None:
    with pytest.raises(ValueError, match=r"expects \(B, N, 4\)"):
        PointNet(tiny_cfg.pointnet)(torch.randn(2, 100, 3))


def test_weighted_cross_entropy_uses_mask_and_weights() -> None:
    logits = torch.tensor([[[2.0, 0.0], [0.0, 2.0], [5.0, -5.0]]])
    labels = torch.tensor([[0, 0, 1]])
    mask = torch.tensor([[True, True, False]])
    loss = weighted_cross_entropy(logits, labels, mask, (1.0, 3.0))
    ref = torch.nn.functional.cross_entropy(logits[0, :2], labels[0, :2])
    assert torch.allclose(loss, ref)
    assert float(weighted_cross_entropy(logits, labels, torch.zeros_like(mask), (1.0, 3.0))) == 0.0


def test_navae_shapes(tiny_cfg: NavaeConfig) -> None:
    m = NaVAE(tiny_cfg)
    b, mpaths, z = 3, 4, tiny_cfg.latent_dim
    ctx = m.encode_context(*_context_inputs(tiny_cfg, b))
    assert ctx.h_x.shape == (b, tiny_cfg.feature_dim)
    assert ctx.mu_p.shape == (b, z) and ctx.logvar_p.shape == (b, z)
    futures = torch.cumsum(torch.rand(b, mpaths, 12, 2), 2)
    mu_q, lv_q = m.encode_posterior(ctx, futures)
    assert mu_q.shape == (b, mpaths, z) and lv_q.shape == (b, mpaths, z)
    dec = m.decode(ctx, mu_q)
    assert dec.mu_v.shape == (b, mpaths, 12, 2)
    assert dec.positions_m.shape == (b, mpaths, 12, 2)
    # p_{t+1} = p_t + v_t dt, velocities normalised by v_max
    step = tiny_cfg.max_speed_mps * tiny_cfg.waypoint_dt_s
    assert torch.allclose(dec.positions_m, torch.cumsum(dec.mu_v * step, dim=2), atol=1e-5)
    ll = m.position_log_likelihood(dec, futures)
    assert ll.shape == (b, mpaths)
    ll1 = m.position_log_likelihood(m.decode(ctx, ctx.mu_p.unsqueeze(1)), futures)  # one decode vs all M
    assert ll1.shape == (b, mpaths)
    pos, vel = m.sample_trajectories(ctx, 7)
    assert pos.shape == (b, 7, 12, 2) and vel.shape == (b, 7, 12, 2)
    assert torch.allclose(pos, torch.cumsum(vel * tiny_cfg.waypoint_dt_s, 2), atol=1e-5)


def test_paper_sizes() -> None:
    cfg = NavaeConfig()
    assert (cfg.feature_dim, cfg.latent_dim, cfg.n_waypoints, cfg.history_states) == (256, 512, 12, 10)
    m = NaVAE(cfg)
    n_params = sum(p.numel() for p in m.parameters())
    assert n_params * 4 < 25e6  # fp32 weights fit the 25 MB budget


def test_likelihood_prefers_the_decoded_path(tiny_cfg: NavaeConfig) -> None:
    m = NaVAE(tiny_cfg)
    ctx = m.encode_context(*_context_inputs(tiny_cfg, 1))
    dec = m.decode(ctx, ctx.mu_p.unsqueeze(1))
    same = dec.positions_m.detach()
    far = same + 3.0
    ll = m.position_log_likelihood(dec, torch.cat([same, far], dim=1)).detach()
    assert float(ll[0, 0]) > float(ll[0, 1])


def test_config_dict_round_trip(tiny_cfg: NavaeConfig) -> None:
    assert NavaeConfig.from_dict(tiny_cfg.to_dict()) == tiny_cfg


def test_pairwise_likelihood_matches_per_pair(tiny_cfg: NavaeConfig) -> None:
    m = NaVAE(tiny_cfg)
    ctx = m.encode_context(*_context_inputs(tiny_cfg, 2))
    dec = m.decode(ctx, torch.randn(2, 3, tiny_cfg.latent_dim))  # S = 3 samples
    futures = torch.cumsum(torch.rand(2, 4, 12, 2), 2)  # M = 4 paths
    ll = m.pairwise_log_likelihood(dec, futures)
    assert ll.shape == (2, 3, 4)
    for s in range(3):
        one = type(dec)(dec.mu_v[:, s : s + 1], dec.log_sigma_v[:, s : s + 1], dec.positions_m[:, s : s + 1])
        assert torch.allclose(ll[:, s], m.position_log_likelihood(one, futures), atol=1e-4)


def test_decoder_spread_is_bounded(tiny_cfg: NavaeConfig) -> None:
    """The velocity std stays within [exp(LOG_SIGMA_MIN) v_max, velocity_std_max_mps] and reaches
    the upper bound, however far the raw output goes either way."""
    from semnav.models.navae import LOG_SIGMA_MIN

    m = NaVAE(tiny_cfg)
    ctx_in = _context_inputs(tiny_cfg, 2)
    z = torch.randn(2, 5, tiny_cfg.latent_dim)

    def std_for(raw_bias: float) -> torch.Tensor:
        with torch.no_grad():
            m.dec_out.bias[2:] = raw_bias
            dec = m.decode(m.encode_context(*ctx_in), z)
        return torch.exp(dec.log_sigma_v) * tiny_cfg.max_speed_mps  # (B, S, T, 2) [m/s]

    wide = std_for(-50.0)  # softplus -> 0: the widest the decoder can go
    cap = tiny_cfg.velocity_std_max_mps
    assert float(wide.max()) <= cap * (1 + 1e-5)
    assert float(wide.min()) >= cap * 0.99
    narrow = std_for(50.0)  # the other way: held at the lower clamp
    floor = math.exp(LOG_SIGMA_MIN) * tiny_cfg.max_speed_mps
    assert torch.allclose(narrow, torch.full_like(narrow, floor), rtol=1e-5)


def test_folded_batchnorm_gives_the_same_outputs(tiny_cfg: NavaeConfig) -> None:
    """PointNet.fused_for_inference folds each BatchNorm into its Linear: same logits and features."""
    pn = PointNet(tiny_cfg.pointnet)
    pn.train()
    with torch.no_grad():  # non-trivial running statistics
        for _ in range(3):
            pn(torch.randn(2, 64, 4) * 5)
    pn.eval()
    fused = pn.fused_for_inference()
    assert not any(isinstance(m, torch.nn.BatchNorm1d) for m in fused.modules())
    pts = torch.randn(3, 50, 4) * 5
    valid = torch.rand(3, 50) > 0.2
    with torch.no_grad():
        a, b = pn(pts, valid), fused(pts, valid)
    assert torch.allclose(a.logits, b.logits, atol=1e-4)
    assert torch.allclose(a.global_feature, b.global_feature, atol=1e-4)
