"""NaVAE inference: K prior samples in one batch, then the two inference filters (Sec. III-A.3).

    clouds (N_l, N_p, 4) --PointNet--> per-point logits --rasterise--> I_seg (Hm, Wm)
                                  \\--> global features (N_l, G)
    [global features, past states, goal, I_seg] --prior encoder--> (mu_p, Sigma_p), h_x, h_map
    z_1..z_K ~ N(mu_p, Sigma_p) --GRU decoder--> K trajectories (K, N_w, 2) in the base frame

A candidate is *feasible* when it passes both filters:
  * acceleration: no step changes the speed (or, with accel_mode="vector", the velocity vector) by
    more than max_accel_mps2 x dt between consecutive waypoints, starting from the current velocity;
  * I_seg: no waypoint falls where I_seg < seg_threshold (non-traversable); off-map is unseen (1).
Infeasible candidates are returned too, flagged, so the caller can count and draw them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
import torch

from semnav.models.checkpoint import load_checkpoint
from semnav.models.heatmap import MapGeometry, sample_map, segmentation_heatmap
from semnav.models.navae import NaVAE, NavaeConfig
from semnav.models.pointnet import PointNet


@dataclass(frozen=True)
class GeneratorSettings:
    samples: int = 200  # K
    max_accel_mps2: float = 0.5
    accel_mode: Literal["speed", "vector"] = "speed"
    seg_filter: bool = True
    seg_threshold: float = 0.8
    velocity_noise: float = 0.0
    max_point_height_m: float | None = 1.2  # points above this (canopies) stay out of I_seg

    @classmethod
    def from_config(
        cls, gen: object, robot_height_m: float = 0.8, canopy_factor: float = 1.5
    ) -> GeneratorSettings:
        """From semnav.config.schema.GeneratorConfig (duck-typed)."""
        return cls(
            samples=gen.samples,  # type: ignore[attr-defined]
            max_accel_mps2=gen.max_accel_mps2,  # type: ignore[attr-defined]
            accel_mode=gen.accel_mode,  # type: ignore[attr-defined]
            seg_filter=gen.seg_filter,  # type: ignore[attr-defined]
            seg_threshold=gen.seg_threshold,  # type: ignore[attr-defined]
            velocity_noise=gen.velocity_noise,  # type: ignore[attr-defined]
            max_point_height_m=robot_height_m * canopy_factor,
        )


@dataclass
class Observation:
    """The processed LiDAR part of x, reusable for several generate() calls."""

    lidar_global: torch.Tensor  # (1, N_l, G)
    iseg: torch.Tensor  # (1, Hm, Wm) in [0, 2]
    dropped_points: int = 0  # non-finite points removed


@dataclass
class Candidates:
    trajectories_m: np.ndarray  # (K, N_w, 2) float32, base frame
    velocities_mps: np.ndarray  # (K, N_w, 2) float32
    feasible: np.ndarray  # (K,) bool: passed every enabled filter
    accel_ok: np.ndarray  # (K,) bool
    seg_ok: np.ndarray  # (K,) bool
    iseg: np.ndarray  # (Hm, Wm) float32
    geometry: MapGeometry = field(default_factory=MapGeometry)

    @property
    def n_feasible(self) -> int:
        return int(self.feasible.sum())


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise ValueError("device 'cuda' requested but CUDA is not available")
    return torch.device(name)


def acceleration_ok(
    vel_mps: torch.Tensor, v0_mps: torch.Tensor, dt_s: float, max_accel_mps2: float, mode: str
) -> torch.Tensor:
    """The acceleration filter of Sec. III-A.3: (B, K, T, 2) velocities, (B, 2) current -> (B, K)."""
    v_prev = torch.cat(
        (v0_mps[:, None, None, :].expand(-1, vel_mps.shape[1], 1, 2), vel_mps[:, :, :-1]), dim=2
    )
    if mode == "vector":
        acc = torch.linalg.vector_norm(vel_mps - v_prev, dim=-1) / dt_s
    else:
        acc = (
            torch.linalg.vector_norm(vel_mps, dim=-1) - torch.linalg.vector_norm(v_prev, dim=-1)
        ).abs() / dt_s
    return (acc <= max_accel_mps2 + 1e-6).all(dim=-1)


def seg_ok(iseg: torch.Tensor, pos_m: torch.Tensor, geometry: MapGeometry, threshold: float) -> torch.Tensor:
    """The I_seg filter of Sec. III-A.3: (B, Hm, Wm), (B, K, T, 2) -> (B, K); off-map = unseen (1)."""
    vals = sample_map(iseg - 1.0, pos_m, geometry, padding="zeros") + 1.0  # (B, K, T)
    return (vals >= threshold).all(dim=-1)


class NavaeGenerator:
    """PointNet + NaVAE + filters, on one device, in inference mode."""

    def __init__(
        self,
        pointnet: PointNet,
        navae: NaVAE,
        settings: GeneratorSettings = GeneratorSettings(),
        device: str = "cpu",
    ) -> None:
        self.device = resolve_device(device)
        self.pointnet = pointnet.to(self.device).eval().fused_for_inference()  # BatchNorm folded
        self.navae = navae.to(self.device).eval()
        self.settings = settings
        self.cfg: NavaeConfig = navae.cfg
        self.geometry = self.cfg.geometry

    @classmethod
    def from_checkpoint(
        cls,
        path: str | Path,
        expected: NavaeConfig | None = None,
        settings: GeneratorSettings = GeneratorSettings(),
        device: str = "cpu",
    ) -> NavaeGenerator:
        ckpt = load_checkpoint(path, expected=expected)
        if ckpt.navae is None:
            raise ValueError(f"{path}: a PointNet-only checkpoint cannot generate trajectories")
        return cls(ckpt.pointnet, ckpt.navae, settings, device)

    # ------------------------------------------------------------------ observation processing
    @torch.inference_mode()
    def process_observation(self, clouds: np.ndarray | torch.Tensor) -> Observation:
        """(N_l, N, 4) voxelised clouds in the current base frame -> PointNet features and I_seg."""
        c = torch.as_tensor(clouds, dtype=torch.float32, device=self.device)
        n_l = self.cfg.n_clouds
        if c.ndim != 3 or c.shape[0] != n_l or c.shape[2] != 4:
            raise ValueError(f"clouds: expected ({n_l}, N, 4) (x, y, z, intensity), got {tuple(c.shape)}")
        valid = torch.isfinite(c).all(dim=-1)  # (N_l, N)
        dropped = int((~valid).sum())
        if c.shape[1] == 0:
            c = c.new_zeros(n_l, 1, 4)
            valid = torch.zeros(n_l, 1, dtype=torch.bool, device=self.device)
        c = torch.nan_to_num(c, nan=0.0, posinf=0.0, neginf=0.0)
        out = self.pointnet(c, valid)  # logits (N_l, N, 2), global (N_l, G)
        use = valid
        if self.settings.max_point_height_m is not None:
            use = use & (c[..., 2] <= self.settings.max_point_height_m)
        iseg = segmentation_heatmap(
            c[..., :2].reshape(1, -1, 2),
            out.margin.reshape(1, -1),
            self.geometry,
            self.cfg.heatmap_sigma_px,
            use.reshape(1, -1),
        )  # (1, Hm, Wm)
        return Observation(lidar_global=out.global_feature.unsqueeze(0), iseg=iseg, dropped_points=dropped)

    # ------------------------------------------------------------------ sampling and filters
    @torch.inference_mode()
    def generate(
        self,
        obs: Observation,
        states: np.ndarray | torch.Tensor,
        goal_polar: np.ndarray | torch.Tensor,
        seed: int | None = None,
    ) -> Candidates:
        """K candidates for one observation: (K, N_w, 2) base-frame trajectories + feasibility flags."""
        s = torch.as_tensor(states, dtype=torch.float32, device=self.device)
        g = torch.as_tensor(goal_polar, dtype=torch.float32, device=self.device)
        nv = self.cfg.history_states
        if s.shape != (nv, 4):
            raise ValueError(f"states: expected ({nv}, 4) (x, y, vx, vy), got {tuple(s.shape)}")
        if g.shape != (2,):
            raise ValueError(f"goal_polar: expected (2,) (rho, theta), got {tuple(g.shape)}")
        if not (torch.isfinite(s).all() and torch.isfinite(g).all()):
            raise ValueError("states / goal_polar contain NaN or Inf")
        gen = None
        if seed is not None:
            gen = torch.Generator(device=self.device)
            gen.manual_seed(seed)
        st = self.settings
        ctx = self.navae.encode_context(obs.lidar_global, s.unsqueeze(0), g.unsqueeze(0), obs.iseg)
        pos, vel = self.navae.sample_trajectories(ctx, st.samples, gen, st.velocity_noise)  # (1, K, T, 2)
        a_ok = acceleration_ok(vel, s[-1:, 2:], self.cfg.waypoint_dt_s, st.max_accel_mps2, st.accel_mode)
        if st.seg_filter:
            s_ok = seg_ok(obs.iseg, pos, self.geometry, st.seg_threshold)
        else:
            s_ok = torch.ones_like(a_ok)
        feasible = a_ok & s_ok
        return Candidates(
            trajectories_m=pos[0].cpu().numpy(),
            velocities_mps=vel[0].cpu().numpy(),
            feasible=feasible[0].cpu().numpy(),
            accel_ok=a_ok[0].cpu().numpy(),
            seg_ok=s_ok[0].cpu().numpy(),
            iseg=obs.iseg[0].cpu().numpy(),
            geometry=self.geometry,
        )

    def __call__(
        self, clouds: np.ndarray, states: np.ndarray, goal_polar: np.ndarray, seed: int | None = None
    ) -> Candidates:
        return self.generate(self.process_observation(clouds), states, goal_polar, seed)


def load_generator(cfg: object, device: str | None = None) -> NavaeGenerator:
    """The generator the config asks for (semnav.config.RootConfig, duck-typed).

    Loads `generator.checkpoint` and checks its architecture against `model` (and the robot's
    velocity normaliser); a mismatch raises CheckpointError naming each differing field.
    """
    from semnav.models.checkpoint import read_config
    from semnav.models.pointnet import PointNetConfig

    gen_cfg = cfg.generator  # type: ignore[attr-defined]
    path = Path(gen_cfg.checkpoint)
    if not path.is_absolute() and not path.exists():
        # relative to the repository / installed package root, not only the working directory
        import semnav

        alt = Path(semnav.__file__).resolve().parent.parent / path
        if alt.exists():
            path = alt
    stored = read_config(path)
    expected = NavaeConfig.from_model_config(
        cfg.model,  # type: ignore[attr-defined]
        cfg.robot.max_speed_mps,  # type: ignore[attr-defined]
        PointNetConfig.from_dict(stored["pointnet"]),
    )
    settings = GeneratorSettings.from_config(gen_cfg, cfg.robot.height_m, cfg.elevation.canopy_factor)  # type: ignore[attr-defined]
    return NavaeGenerator.from_checkpoint(path, expected, settings, device or gen_cfg.device)
