"""PointNet for per-point binary traversability segmentation (Sec. III-A.2).

Pre-trained on its own with a weighted cross-entropy on the synthetic labels, then frozen while
NaVAE trains. It gives two things to NaVAE: a global feature per cloud (the max-pooled point
features, turned into h_lidar by an FC layer inside NaVAE) and per-point logits, rasterised into
the heatmap I_seg (semnav.models.heatmap).

The network follows Qi et al. (PointNet) without the input/feature transform nets: the clouds are
already in the robot's base frame, so rotation invariance is not wanted. Sizes are much smaller than
the original (a 128-d instead of 1,024-d global feature) so that three clouds of 2,560 points run
in about 2 ms on a CPU; BatchNorm (an affine map at inference) instead of per-point LayerNorm for
the same reason. The segmentation head adds the global feature through its own linear
map, computed once per cloud instead of once per point (same function as concatenation).
"""

from __future__ import annotations

import itertools
from dataclasses import asdict, dataclass, field

import torch
import torch.nn.functional as F
from torch import nn
from torch.nn.utils.fusion import fuse_linear_bn_eval


@dataclass(frozen=True)
class PointNetConfig:
    in_dim: int = 4  # x, y, z [m], intensity
    local_dims: tuple[int, ...] = (32, 64)  # per-point MLP before the split (local features)
    global_dims: tuple[int, ...] = (128,)  # per-point MLP before max-pooling
    head_dim: int = 64  # segmentation head hidden size
    xyz_scale_m: float = 10.0  # coordinates are divided by this before the first layer

    @property
    def global_dim(self) -> int:
        return self.global_dims[-1]

    def to_dict(self) -> dict[str, object]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, object]) -> PointNetConfig:
        d = dict(d)
        for k in ("local_dims", "global_dims"):
            if k in d:
                d[k] = tuple(d[k])  # type: ignore[arg-type]
        return cls(**d)  # type: ignore[arg-type]


def _mlp(dims: list[int]) -> nn.Sequential:
    """Shared per-point MLP on flattened points (P, C_in) -> (P, C_out); BatchNorm over points."""
    layers: list[nn.Module] = []
    for a, b in itertools.pairwise(dims):
        layers += [nn.Linear(a, b), nn.BatchNorm1d(b), nn.ReLU(inplace=True)]
    return nn.Sequential(*layers)


def fold_batchnorm(mlp: nn.Sequential) -> nn.Sequential:
    """The same per-point MLP in eval mode with each BatchNorm folded into the Linear before it
    (torch.nn.utils.fusion.fuse_linear_bn_eval): one pass over the points per layer instead of
    two. Only valid for inference (running statistics)."""
    layers: list[nn.Module] = []
    for m in mlp:
        if isinstance(m, nn.BatchNorm1d) and layers and isinstance(layers[-1], nn.Linear):
            layers[-1] = fuse_linear_bn_eval(layers[-1], m)
        else:
            layers.append(m)
    return nn.Sequential(*layers).eval()


@dataclass
class PointNetOutput:
    logits: torch.Tensor  # (B, N, 2): [traversable, non-traversable]
    global_feature: torch.Tensor  # (B, G)
    extra: dict[str, torch.Tensor] = field(default_factory=dict)

    @property
    def margin(self) -> torch.Tensor:
        """(B, N) logit(traversable) - logit(not), the score rasterised into I_seg."""
        return self.logits[..., 0] - self.logits[..., 1]


class PointNet(nn.Module):
    def __init__(self, cfg: PointNetConfig = PointNetConfig()) -> None:
        super().__init__()
        self.cfg = cfg
        self.local_mlp = _mlp([cfg.in_dim, *cfg.local_dims])
        self.global_mlp = _mlp([cfg.local_dims[-1], *cfg.global_dims])
        self.head_local = nn.Linear(cfg.local_dims[-1], cfg.head_dim)
        self.head_global = nn.Linear(cfg.global_dim, cfg.head_dim, bias=False)
        self.head_out = nn.Linear(cfg.head_dim, 2)

    def fused_for_inference(self) -> PointNet:
        """A copy in eval mode with the BatchNorms folded into their Linears (same outputs)."""
        import copy

        fused = copy.deepcopy(self).eval()
        fused.local_mlp = fold_batchnorm(fused.local_mlp)
        fused.global_mlp = fold_batchnorm(fused.global_mlp)
        return fused

    def normalise(self, points: torch.Tensor) -> torch.Tensor:
        """(B, N, 4) raw (x, y, z, intensity) -> network input; intensity is taken as given."""
        xyz = points[..., :3] / self.cfg.xyz_scale_m
        return torch.cat((xyz, points[..., 3:]), dim=-1)

    def forward(self, points: torch.Tensor, valid: torch.Tensor | None = None) -> PointNetOutput:
        """points: (B, N, 4) in the base frame; valid: (B, N) bool (padding points excluded from
        the max-pool). Returns logits (B, N, 2) and the global feature (B, G)."""
        if points.ndim != 3 or points.shape[-1] != self.cfg.in_dim:
            raise ValueError(f"PointNet expects (B, N, {self.cfg.in_dim}) points, got {tuple(points.shape)}")
        b, n, _ = points.shape
        x = self.normalise(torch.nan_to_num(points)).reshape(b * n, -1)  # (B*N, 4)
        local_flat = self.local_mlp(x)  # (B*N, L)
        local = local_flat.view(b, n, -1)  # (B, N, L)
        global_feature = self._global_max_pool(local_flat, b, n, valid)  # (B, G)
        hid = self.head_local(local)  # (B, N, H)
        hid += self.head_global(global_feature).unsqueeze(1)
        return PointNetOutput(logits=self.head_out(hid.relu_()), global_feature=global_feature)

    def _global_max_pool(
        self, local_flat: torch.Tensor, b: int, n: int, valid: torch.Tensor | None
    ) -> torch.Tensor:
        """max over the valid points of global_mlp(local) -> (B, G); 0 for a cloud with none.

        With BatchNorm folded (inference), global_mlp ends in Linear + ReLU, and since x -> x + b and
        ReLU are monotone, max_n ReLU(W x_n + b) = ReLU(max_n (W x_n) + b) exactly: the bias and
        the ReLU are applied to the (B, G) maximum instead of the (B, N, G) per-point features.
        """
        mlp = self.global_mlp
        last, act = mlp[-2], mlp[-1]
        if isinstance(last, nn.Linear) and isinstance(act, nn.ReLU):
            pre = mlp[:-2](local_flat)  # the layers before the last Linear (none for one layer)
            g = torch.mm(pre, last.weight.t()).view(b, n, -1)  # (B, N, G) W x, no bias
            if valid is not None and not bool(valid.all()):
                g.masked_fill_(~valid.unsqueeze(-1), float("-inf"))
            top = g.amax(dim=1)  # (B, G); -inf for an all-padding cloud
            if last.bias is not None:
                top = top + last.bias
            return top.clamp_min(0.0)  # ReLU; -inf -> 0
        g = mlp(local_flat).view(b, n, -1)  # (B, N, G) (training: BatchNorm in between)
        if valid is not None:
            g = g.masked_fill(~valid.unsqueeze(-1), float("-inf"))
        return torch.nan_to_num(g.amax(dim=1), neginf=0.0)  # all-padding clouds


def weighted_cross_entropy(
    logits: torch.Tensor, labels: torch.Tensor, mask: torch.Tensor, class_weights: tuple[float, float]
) -> torch.Tensor:
    """The PointNet pre-training loss: weighted cross-entropy over labelled points (Sec. III-A.2).

    logits: (B, N, 2); labels: (B, N) int, 0 = traversable, 1 = non-traversable; mask: (B, N) bool,
    False for unlabelled points (canopies, padding). Mean over labelled points, weighted per class.
    """
    w = torch.tensor(class_weights, dtype=logits.dtype, device=logits.device)
    flat_logits = logits.reshape(-1, 2)
    flat_labels = labels.reshape(-1).long().clamp(0, 1)
    m = mask.reshape(-1)
    if not bool(m.any()):
        return logits.sum() * 0.0
    return F.cross_entropy(flat_logits[m], flat_labels[m], weight=w)
