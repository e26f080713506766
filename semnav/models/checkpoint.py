"""Checkpoints: a directory with safetensors weights, a JSON config and JSON training metadata.

    <dir>/weights.safetensors   tensors, prefixed "pointnet." and (for NaVAE) "navae."
    <dir>/config.json           {"format", "version", "kind", "pointnet": {...}, "navae": {...}}
    <dir>/meta.json             training metadata (data, recipe, epochs, metrics, time, versions)
    <dir>/train_state.safetensors + train_state.json   optimiser/scheduler/RNG state (resumable
                                runs only; never shipped)

No pickle anywhere: optimiser state is flattened into named tensors plus JSON scalars.
Loading checks that the stored architecture equals the one the caller's config asks for, and
names each field that differs.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from safetensors.torch import load_file, save_file

from semnav.models.navae import NaVAE, NavaeConfig
from semnav.models.pointnet import PointNet, PointNetConfig

FORMAT = "semnav-navae-checkpoint"
VERSION = 1
WEIGHTS = "weights.safetensors"
CONFIG = "config.json"
META = "meta.json"
STATE = "train_state.safetensors"
STATE_JSON = "train_state.json"


class CheckpointError(ValueError):
    """A checkpoint that is missing, malformed, or does not match the expected configuration."""


@dataclass
class Checkpoint:
    kind: str  # "pointnet" or "navae"
    pointnet: PointNet
    navae: NaVAE | None
    meta: dict[str, Any]
    path: Path


def _write_json(path: Path, obj: Mapping[str, Any]) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(obj, indent=2, sort_keys=True) + "\n")
    tmp.replace(path)


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, tuple | list):
        return [_jsonable(x) for x in obj]
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    return obj


def save_checkpoint(
    directory: str | Path,
    pointnet: PointNet,
    navae: NaVAE | None = None,
    meta: Mapping[str, Any] | None = None,
) -> Path:
    """Write weights, config and metadata into `directory` (created). Returns the directory."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    tensors = {f"pointnet.{k}": v.detach().cpu().contiguous() for k, v in pointnet.state_dict().items()}
    config: dict[str, Any] = {
        "format": FORMAT,
        "version": VERSION,
        "kind": "pointnet" if navae is None else "navae",
        "pointnet": _jsonable(pointnet.cfg.to_dict()),
    }
    if navae is not None:
        tensors.update({f"navae.{k}": v.detach().cpu().contiguous() for k, v in navae.state_dict().items()})
        config["navae"] = _jsonable(navae.cfg.to_dict())
    tmp = d / (WEIGHTS + ".tmp")
    save_file(tensors, str(tmp))
    tmp.replace(d / WEIGHTS)
    _write_json(d / CONFIG, config)
    _write_json(d / META, dict(meta or {}))
    return d


def config_differences(stored: Mapping[str, Any], expected: Mapping[str, Any], prefix: str = "") -> list[str]:
    """'field: checkpoint A, config B' for each differing leaf (floats compared to 1e-9)."""
    out: list[str] = []
    for k in sorted(set(stored) | set(expected)):
        a, b = stored.get(k, "<missing>"), expected.get(k, "<missing>")
        name = f"{prefix}{k}"
        if isinstance(a, Mapping) and isinstance(b, Mapping):
            out += config_differences(a, b, name + ".")
        elif isinstance(a, float | int) and isinstance(b, float | int) and not isinstance(a, bool):
            if abs(float(a) - float(b)) > 1e-9:
                out.append(f"{name}: checkpoint {a}, config {b}")
        elif a != b:
            out.append(f"{name}: checkpoint {a}, config {b}")
    return out


def read_config(directory: str | Path) -> dict[str, Any]:
    p = Path(directory) / CONFIG
    try:
        cfg = json.loads(p.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise CheckpointError(f"{p}: cannot read the checkpoint config ({exc})") from None
    if cfg.get("format") != FORMAT or cfg.get("version") != VERSION:
        raise CheckpointError(
            f"{p}: expected format {FORMAT!r} version {VERSION}, got {cfg.get('format')!r} version {cfg.get('version')}"
        )
    return cfg


def load_checkpoint(
    directory: str | Path,
    expected: NavaeConfig | PointNetConfig | None = None,
    map_location: str | torch.device = "cpu",
) -> Checkpoint:
    """Load a checkpoint directory. With `expected`, the stored architecture must equal it.

    Raises CheckpointError with one line per differing field, or when tensors are missing or
    mis-shaped.
    """
    d = Path(directory)
    cfg = read_config(d)
    kind = cfg.get("kind")
    if kind not in ("pointnet", "navae"):
        raise CheckpointError(f"{d}: unknown checkpoint kind {kind!r}")
    pn_cfg = PointNetConfig.from_dict(cfg["pointnet"])
    nv_cfg = NavaeConfig.from_dict(cfg["navae"]) if kind == "navae" else None
    if expected is not None:
        if isinstance(expected, NavaeConfig):
            if nv_cfg is None:
                raise CheckpointError(f"{d}: a PointNet-only checkpoint, but a NaVAE was expected")
            diffs = config_differences(_jsonable(nv_cfg.to_dict()), _jsonable(expected.to_dict()))
        else:
            diffs = config_differences(_jsonable(pn_cfg.to_dict()), _jsonable(expected.to_dict()))
        if diffs:
            raise CheckpointError(f"{d}: checkpoint does not match the config:\n  " + "\n  ".join(diffs))
    try:
        tensors = load_file(str(d / WEIGHTS), device=str(map_location))
    except (OSError, RuntimeError, ValueError) as exc:
        raise CheckpointError(f"{d / WEIGHTS}: cannot read weights ({exc})") from None
    pointnet = PointNet(pn_cfg)
    _load_prefixed(pointnet, tensors, "pointnet.", d)
    navae = None
    if nv_cfg is not None:
        navae = NaVAE(nv_cfg)
        _load_prefixed(navae, tensors, "navae.", d)
    meta_path = d / META
    meta = json.loads(meta_path.read_text()) if meta_path.exists() else {}
    pointnet.to(map_location).eval()
    if navae is not None:
        navae.to(map_location).eval()
    return Checkpoint(kind=str(kind), pointnet=pointnet, navae=navae, meta=meta, path=d)


def _load_prefixed(
    module: torch.nn.Module, tensors: Mapping[str, torch.Tensor], prefix: str, d: Path
) -> None:
    sd = {k[len(prefix) :]: v for k, v in tensors.items() if k.startswith(prefix)}
    own = module.state_dict()
    missing = sorted(set(own) - set(sd))
    unexpected = sorted(set(sd) - set(own))
    bad = [
        f"{k}: checkpoint {tuple(sd[k].shape)}, model {tuple(own[k].shape)}"
        for k in own
        if k in sd and sd[k].shape != own[k].shape
    ]
    if missing or unexpected or bad:
        raise CheckpointError(
            f"{d}: {prefix[:-1]} weights do not fit the architecture: missing {missing[:5]}, "
            f"unexpected {unexpected[:5]}, shape mismatches {bad[:5]}"
        )
    module.load_state_dict(sd, strict=True)


# ------------------------------------------------------------------ resumable training state
def save_train_state(
    directory: str | Path, optimizer: torch.optim.Optimizer, scalars: Mapping[str, Any]
) -> None:
    """Optimiser state as named tensors + JSON (no pickle), for `--resume`."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    sd = optimizer.state_dict()
    tensors: dict[str, torch.Tensor] = {}
    plain_state: dict[str, dict[str, Any]] = {}
    for pid, st in sd["state"].items():
        plain_state[str(pid)] = {}
        for k, v in st.items():
            if torch.is_tensor(v):
                tensors[f"opt.{pid}.{k}"] = v.detach().cpu().contiguous()
            else:
                plain_state[str(pid)][k] = v
    tensors["rng.torch"] = torch.get_rng_state()
    tmp = d / (STATE + ".tmp")
    save_file(tensors, str(tmp))
    tmp.replace(d / STATE)
    _write_json(d / STATE_JSON, {"param_groups": sd["param_groups"], "plain_state": plain_state, **scalars})


def load_train_state(directory: str | Path, optimizer: torch.optim.Optimizer) -> dict[str, Any]:
    """Restore the optimiser (and the torch RNG) written by save_train_state; returns the scalars."""
    d = Path(directory)
    try:
        tensors = load_file(str(d / STATE))
        info = json.loads((d / STATE_JSON).read_text())
    except (OSError, json.JSONDecodeError, RuntimeError, ValueError) as exc:
        raise CheckpointError(f"{d}: cannot read the training state ({exc})") from None
    state: dict[int, dict[str, Any]] = {}
    for key, v in tensors.items():
        if key.startswith("opt."):
            _, pid, name = key.split(".", 2)
            state.setdefault(int(pid), {})[name] = v
    for pid, plain in info.pop("plain_state").items():
        state.setdefault(int(pid), {}).update(plain)
    optimizer.load_state_dict({"state": state, "param_groups": info.pop("param_groups")})
    if "rng.torch" in tensors:
        torch.set_rng_state(tensors["rng.torch"])
    return info
