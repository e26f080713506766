"""NaVAE: the conditional VAE with a learned prior that proposes K trajectories (Sec. III-A.3).

    prior encoder   p_theta(z | x):   h_lidar = FC(PointNet global features of the 3 clouds)
                                      h_goal  = MLP_2(goal (rho, theta))
                                      h_traj  = LSTM(past states)          (single cell)
                                      h_x, (mu_p, Sigma_p) = FC(LayerNorm([h_lidar; h_goal; h_traj]))
                                      h_map   = CNN(I_seg)
    posterior       q_phi(z | x, y):  BiLSTM over the ground-truth future -> (mu_q, Sigma_q)
    decoder         p_psi(y | z, x):  GRU, autoregressive in velocity space, inputs z, h_x, h_map;
                                      a Gaussian over each velocity v_t (normalised by v_max);
                                      p_{t+1} = p_t + v_t dt.

The decoder is "perception-constrained": besides the global h_map, each step reads the I_seg value
and the CNN feature map bilinearly at the current position, so the velocity it proposes next knows
what lies under the trajectory. It feeds back its mean velocity; the likelihood of a ground-truth
path is the one of the integrated Gaussian (position mean = sum of mean velocities x dt, position
variance = sum of velocity variances x dt^2, as in Trajectron++). The velocity std is bounded by
`velocity_std_max_mps`, so that one sample cannot cover several futures by widening. At inference
the candidates integrate the mean velocities of K prior samples z (diversity from z); optional
per-step noise (`velocity_noise` > 0) samples the Gaussians instead, which breaks the acceleration
filter because it is independent from step to step (docs/MODEL_CARD.md).

The GRU input projection W [z; h_x; h_map; step inputs] is split into the part that is constant over
the sequence (computed once, and once per context for h_x and h_map) and the small per-step part.

Frames and units: everything is in the current robot base frame; positions in metres, velocities in
m/s outside this module's normalised internals.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import asdict, dataclass, field

import torch
import torch.nn.functional as F
from torch import nn

from semnav.models.heatmap import MapGeometry
from semnav.models.pointnet import PointNetConfig

LOG_SIGMA_MIN = -5.0
LOGVAR_MIN = -12.0
LOGVAR_MAX = 6.0


@dataclass(frozen=True)
class NavaeConfig:
    n_clouds: int = 3  # N_l
    history_states: int = 10  # N_v
    n_waypoints: int = 12  # N_w
    waypoint_dt_s: float = 1.0
    max_speed_mps: float = 2.0  # velocity normaliser
    feature_dim: int = 256
    latent_dim: int = 512  # N_z
    decoder_hidden: int = 256
    map_channels: tuple[int, ...] = (16, 32, 32)  # CNN over I_seg, stride 2 each
    position_scale_m: float = 10.0  # past positions are divided by this
    heatmap_size_m: float = 18.0
    heatmap_resolution_m: float = 0.2
    heatmap_x_min_m: float = -1.0
    heatmap_y_min_m: float = -9.0
    heatmap_sigma_px: float = 5.0
    velocity_std_max_mps: float = 0.5  # upper bound of the decoder's per-step velocity std
    pointnet: PointNetConfig = field(default_factory=PointNetConfig)

    @property
    def geometry(self) -> MapGeometry:
        return MapGeometry(
            self.heatmap_size_m, self.heatmap_resolution_m, self.heatmap_x_min_m, self.heatmap_y_min_m
        )

    def to_dict(self) -> dict[str, object]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, object]) -> NavaeConfig:
        d = dict(d)
        d["map_channels"] = tuple(d.get("map_channels", cls.map_channels))  # type: ignore[arg-type]
        d["pointnet"] = PointNetConfig.from_dict(d.get("pointnet", {}))  # type: ignore[arg-type]
        return cls(**d)  # type: ignore[arg-type]

    @classmethod
    def from_model_config(
        cls, m: object, max_speed_mps: float, pointnet: PointNetConfig | None = None
    ) -> NavaeConfig:
        """From semnav.config.schema.ModelConfig (duck-typed to keep this module config-free)."""
        size = float(m.heatmap_size_m)  # type: ignore[attr-defined]
        return cls(
            n_clouds=m.n_clouds,  # type: ignore[attr-defined]
            history_states=m.history_states,  # type: ignore[attr-defined]
            n_waypoints=m.n_waypoints,  # type: ignore[attr-defined]
            waypoint_dt_s=m.waypoint_dt_s,  # type: ignore[attr-defined]
            max_speed_mps=max_speed_mps,
            feature_dim=m.feature_dim,  # type: ignore[attr-defined]
            latent_dim=m.latent_dim,  # type: ignore[attr-defined]
            decoder_hidden=getattr(m, "decoder_hidden", 256),
            heatmap_size_m=size,
            heatmap_resolution_m=m.heatmap_resolution_m,  # type: ignore[attr-defined]
            heatmap_x_min_m=getattr(m, "heatmap_x_min_m", -size / 2),
            heatmap_y_min_m=-size / 2,
            heatmap_sigma_px=m.heatmap_sigma_px,  # type: ignore[attr-defined]
            velocity_std_max_mps=getattr(m, "velocity_std_max_mps", 0.5),
            pointnet=pointnet or PointNetConfig(),
        )


def _gaussian_log_likelihood(err2: torch.Tensor, var: torch.Tensor) -> torch.Tensor:
    """sum over the last two axes (waypoints, x/y) of log N(err; 0, var): (..., T, 2) -> (...)."""
    return (-0.5 * (err2 / var + torch.log(2.0 * math.pi * var))).sum(dim=(-1, -2))


@dataclass
class Context:
    """Everything the decoder needs from one observation x (B contexts)."""

    h_x: torch.Tensor  # (B, F)
    mu_p: torch.Tensor  # (B, Z)
    logvar_p: torch.Tensor  # (B, Z)
    ctx_gates: torch.Tensor  # (B, 3H): W_ctx [h_x; h_map] + b, constant over the sequence
    h0: torch.Tensor  # (B, H)
    iseg: torch.Tensor  # (B, 1, Hm, Wm)
    fmap: torch.Tensor  # (B, C, h, w): CNN features read at each step
    v0: torch.Tensor  # (B, 2) current velocity, normalised by v_max


@dataclass
class DecoderOutput:
    mu_v: torch.Tensor  # (B, S, T, 2) normalised mean velocities
    log_sigma_v: torch.Tensor  # (B, S, T, 2) normalised log std of velocities
    positions_m: torch.Tensor  # (B, S, T, 2) integrated mean positions [m]


class NaVAE(nn.Module):
    def __init__(self, cfg: NavaeConfig = NavaeConfig()) -> None:
        super().__init__()
        self.cfg = cfg
        f, z, h = cfg.feature_dim, cfg.latent_dim, cfg.decoder_hidden
        g = cfg.pointnet.global_dim
        # prior encoder
        self.lidar_fc = nn.Linear(cfg.n_clouds * g, f)
        self.goal_mlp = nn.Sequential(nn.Linear(3, f), nn.ReLU(inplace=True), nn.Linear(f, f))
        self.traj_lstm = nn.LSTM(4, f, num_layers=1, batch_first=True)
        self.prior_norm = nn.LayerNorm(3 * f)
        self.prior_fc = nn.Linear(3 * f, f)
        self.prior_latent = nn.Linear(f, 2 * z)
        # map CNN over I_seg
        chans = [1, *cfg.map_channels]
        convs: list[nn.Module] = []
        for i, (a, b) in enumerate(itertools.pairwise(chans)):
            k = 5 if i == 0 else 3
            convs += [nn.Conv2d(a, b, k, stride=2, padding=k // 2), nn.ReLU(inplace=True)]
        self.map_convs = nn.ModuleList(convs)
        self.map_pool = nn.AdaptiveAvgPool2d(4)
        self.map_fc = nn.Linear(chans[-1] * 16, f)
        self.local_channels = 1 + cfg.map_channels[1]  # I_seg + the second conv's features
        # posterior encoder (training only)
        self.post_lstm = nn.LSTM(4, f // 2, num_layers=1, batch_first=True, bidirectional=True)
        self.post_fc = nn.Sequential(nn.Linear(2 * f, f), nn.ReLU(inplace=True), nn.Linear(f, 2 * z))
        # decoder GRU, its input projection split into constant and per-step parts
        self.dec_h0 = nn.Linear(f, h)
        self.dec_z = nn.Linear(z, 3 * h, bias=False)
        self.dec_ctx = nn.Linear(2 * f, 3 * h)
        self.dec_step = nn.Linear(2 + 2 + self.local_channels, 3 * h, bias=False)
        self.dec_hh = nn.Linear(h, 3 * h)
        self.dec_out = nn.Linear(h, 4)

    @property
    def log_sigma_max(self) -> float:
        """Upper bound of the normalised log velocity std (velocity_std_max_mps / v_max).

        A bounded spread keeps the likelihood from explaining several ground-truth paths with one
        wide Gaussian: the mean must commit to a path, so the latent z has to carry the choice.
        """
        return math.log(self.cfg.velocity_std_max_mps / self.cfg.max_speed_mps)

    # ------------------------------------------------------------------ prior encoder
    def encode_goal(self, goal: torch.Tensor) -> torch.Tensor:
        """(B, 2) polar goal (rho [m], theta [rad]) -> (B, 3) network input."""
        rho, theta = goal[..., 0].clamp(min=0.0), goal[..., 1]
        return torch.stack((torch.log1p(rho) / 3.0, torch.cos(theta), torch.sin(theta)), dim=-1)

    def normalise_states(self, past: torch.Tensor) -> torch.Tensor:
        """(B, N_v, 4) (x, y [m], vx, vy [m/s]) -> normalised."""
        return torch.cat(
            (past[..., :2] / self.cfg.position_scale_m, past[..., 2:] / self.cfg.max_speed_mps), -1
        )

    def encode_context(
        self,
        lidar_global: torch.Tensor,  # (B, N_l, G) PointNet global features
        past: torch.Tensor,  # (B, N_v, 4)
        goal: torch.Tensor,  # (B, 2)
        iseg: torch.Tensor,  # (B, Hm, Wm)
    ) -> Context:
        b = lidar_global.shape[0]
        h_lidar = F.relu(self.lidar_fc(lidar_global.reshape(b, -1)))  # (B, F)
        h_goal = self.goal_mlp(self.encode_goal(goal))  # (B, F)
        states = self.normalise_states(past)  # (B, N_v, 4)
        _, (h_n, _) = self.traj_lstm(states)
        h_traj = h_n[-1]  # (B, F)
        h = self.prior_norm(torch.cat((h_lidar, h_goal, h_traj), dim=-1))  # (B, 3F)
        h_x = F.relu(self.prior_fc(h))  # (B, F)
        mu_p, logvar_p = self.prior_latent(h_x).chunk(2, dim=-1)  # (B, Z) each
        x = iseg.unsqueeze(1) - 1.0  # (B, 1, Hm, Wm), centred: 0 = unseen
        fmap = x
        for i, layer in enumerate(self.map_convs):
            x = layer(x)
            if i == 3:  # after the second conv's ReLU
                fmap = x
        h_map = F.relu(self.map_fc(self.map_pool(x).flatten(1)))  # (B, F)
        ctx_gates = self.dec_ctx(torch.cat((h_x, h_map), dim=-1))  # (B, 3H)
        return Context(
            h_x=h_x,
            mu_p=mu_p,
            logvar_p=logvar_p.clamp(LOGVAR_MIN, LOGVAR_MAX),
            ctx_gates=ctx_gates,
            h0=torch.tanh(self.dec_h0(h_x)),
            iseg=iseg.unsqueeze(1),
            fmap=fmap,
            v0=past[:, -1, 2:] / self.cfg.max_speed_mps,
        )

    # ------------------------------------------------------------------ posterior encoder
    def encode_posterior(self, ctx: Context, future_m: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """q_phi(z | x, y): (B, M, T, 2) future positions [m] -> (mu_q, logvar_q), each (B, M, Z)."""
        b, m, t, _ = future_m.shape
        vel = torch.diff(future_m, dim=2, prepend=torch.zeros_like(future_m[:, :, :1]))
        vel = vel / (self.cfg.waypoint_dt_s * self.cfg.max_speed_mps)  # (B, M, T, 2) normalised
        seq = torch.cat((vel, future_m / self.cfg.position_scale_m), dim=-1).reshape(b * m, t, 4)
        _, (h_n, _) = self.post_lstm(seq)  # h_n: (2, B*M, F/2)
        h_y = torch.cat((h_n[0], h_n[1]), dim=-1).reshape(b, m, -1)  # (B, M, F)
        h = torch.cat((h_y, ctx.h_x.unsqueeze(1).expand(b, m, -1)), dim=-1)  # (B, M, 2F)
        mu_q, logvar_q = self.post_fc(h).chunk(2, dim=-1)
        return mu_q, logvar_q.clamp(LOGVAR_MIN, LOGVAR_MAX)

    # ------------------------------------------------------------------ decoder
    def _read_map(self, ctx: Context, pos_m: torch.Tensor) -> torch.Tensor:
        """Local map features at (B, S, 2) positions -> (B, S, C). Off-map reads as unseen (0)."""
        uv = self.cfg.geometry.to_grid_coords(pos_m).unsqueeze(1)  # (B, 1, S, 2)
        a = F.grid_sample(ctx.iseg - 1.0, uv, mode="bilinear", padding_mode="zeros", align_corners=False)
        b = F.grid_sample(ctx.fmap, uv, mode="bilinear", padding_mode="zeros", align_corners=False)
        return torch.cat((a, b), dim=1).squeeze(2).transpose(1, 2)  # (B, S, C)

    def decode(self, ctx: Context, z: torch.Tensor, steps: int | None = None) -> DecoderOutput:
        """Roll the GRU out for S latent samples per context: z (B, S, Z) -> (B, S, T, ...).

        Implements p_psi(y | z, x) and p_{t+1} = p_t + v_t dt on the mean velocities.
        """
        b, s, _ = z.shape
        t_steps = steps or self.cfg.n_waypoints
        hid = self.cfg.decoder_hidden
        const = self.dec_z(z) + ctx.ctx_gates.unsqueeze(1)  # (B, S, 3H)
        h = ctx.h0.unsqueeze(1).expand(b, s, hid)  # (B, S, H)
        v = ctx.v0.unsqueeze(1).expand(b, s, 2)  # (B, S, 2) normalised
        pos = z.new_zeros(b, s, 2)  # (B, S, 2) [m]
        step_m = self.cfg.max_speed_mps * self.cfg.waypoint_dt_s
        log_sigma_max = self.log_sigma_max
        mus, log_sigmas, positions = [], [], []
        for _ in range(t_steps):
            local = self._read_map(ctx, pos)  # (B, S, C)
            gi = const + self.dec_step(torch.cat((v, pos / self.cfg.position_scale_m, local), dim=-1))
            gh = self.dec_hh(h)  # (B, S, 3H)
            i_r, i_z, i_n = gi.chunk(3, dim=-1)
            h_r, h_z, h_n = gh.chunk(3, dim=-1)
            r = torch.sigmoid(i_r + h_r)
            u = torch.sigmoid(i_z + h_z)
            n = torch.tanh(i_n + r * h_n)
            h = (1.0 - u) * n + u * h  # (B, S, H)
            out = self.dec_out(h)  # (B, S, 4)
            v = torch.tanh(out[..., :2]) * 1.25  # normalised velocity, |v| <= 1.25 v_max per axis
            log_sigma = (log_sigma_max - F.softplus(out[..., 2:])).clamp(min=LOG_SIGMA_MIN)
            pos = pos + v * step_m
            mus.append(v)
            log_sigmas.append(log_sigma)
            positions.append(pos)
        return DecoderOutput(
            mu_v=torch.stack(mus, dim=2),
            log_sigma_v=torch.stack(log_sigmas, dim=2),
            positions_m=torch.stack(positions, 2),
        )

    def position_log_likelihood(self, dec: DecoderOutput, future_m: torch.Tensor) -> torch.Tensor:
        """log p_psi(y | z, x) of ground-truth paths under the integrated velocity Gaussians.

        dec: (B, S, T, .) with S = 1 (broadcast against all M paths) or S = M (one each);
        future_m: (B, M, T, 2) [m]. Returns (B, M), summed over waypoints and axes.
        """
        var = self._position_variance(dec)  # (B, S, T, 2) [m^2]
        return _gaussian_log_likelihood((future_m - dec.positions_m) ** 2, var)  # (B, M)

    def pairwise_log_likelihood(self, dec: DecoderOutput, future_m: torch.Tensor) -> torch.Tensor:
        """log p_psi(y_m | z_s, x) for every sample s and path m: (B, S, T, .), (B, M, T, 2) -> (B, S, M)."""
        var = self._position_variance(dec).unsqueeze(2)  # (B, S, 1, T, 2)
        err2 = (future_m.unsqueeze(1) - dec.positions_m.unsqueeze(2)) ** 2  # (B, S, M, T, 2)
        return _gaussian_log_likelihood(err2, var)  # (B, S, M)

    def _position_variance(self, dec: DecoderOutput) -> torch.Tensor:
        """Integrated position variance: sum of velocity variances x dt^2, (B, S, T, 2) [m^2]."""
        step_m = self.cfg.max_speed_mps * self.cfg.waypoint_dt_s
        return torch.cumsum(torch.exp(2.0 * dec.log_sigma_v) * step_m**2, dim=2)

    # ------------------------------------------------------------------ sampling
    def sample_trajectories(
        self, ctx: Context, k: int, generator: torch.Generator | None = None, velocity_noise: float = 0.0
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Draw K prior samples per context in one batch.

        Returns positions (B, K, T, 2) [m] and velocities (B, K, T, 2) [m/s]: z ~ N(mu_p, Sigma_p),
        v_t ~ N(mu_v, sigma_v^2) (noise scaled by `velocity_noise`), p_{t+1} = p_t + v_t dt.
        """
        b = ctx.mu_p.shape[0]
        eps = torch.randn(b, k, self.cfg.latent_dim, generator=generator, device=ctx.mu_p.device)
        z = ctx.mu_p.unsqueeze(1) + torch.exp(0.5 * ctx.logvar_p).unsqueeze(1) * eps  # (B, K, Z)
        dec = self.decode(ctx, z)
        vel = dec.mu_v
        if velocity_noise > 0:
            noise = torch.randn(vel.shape, generator=generator, device=vel.device)
            vel = vel + velocity_noise * torch.exp(dec.log_sigma_v) * noise
        vel_mps = vel * self.cfg.max_speed_mps  # (B, K, T, 2)
        pos = torch.cumsum(vel_mps * self.cfg.waypoint_dt_s, dim=2)
        return pos, vel_mps
