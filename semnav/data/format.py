"""The training-sample format of the synthetic data set: schema, shard writer and loader.

One *sample* is what NaVAE and PointNet see at one instant of a driven route (Sec. IV-A of the
paper, made automatic by `semnav.data.labels`). Samples are stacked into *shards*: one ``.npz``
file (numpy's zip of ``.npy`` arrays; no pickle, ``allow_pickle=False`` on load) whose arrays have a
leading batch axis ``B``. A directory of shards has one ``manifest.json``.

Frames and units
----------------
* **Base frame** of the current pose: x forward, y left, z up [m], origin on the ground under the
  robot centre (the robot frame of `semnav.camera`). Everything geometric in a sample is in it.
* Time runs oldest -> newest along every history axis: the last entry is "now".
* Speeds [m/s], angles [rad], LiDAR intensity in [0, 1].

Arrays of one sample (shapes without the batch axis; ``L`` = `n_clouds` = 3, ``P`` = `n_points` =
2560, ``S`` = history states = 10, ``M`` = `max_paths`, ``W`` = waypoints = 12, ``G`` = semantic map
cells per side = 90)

=================  =========  ===========  =====================================================
name               dtype      shape        meaning
=================  =========  ===========  =====================================================
clouds             float32    (L, P, 4)    x, y, z [m], intensity; the last L LiDAR scans, each
                                           voxelised to exactly P points (`semnav.data.voxel`),
                                           all in the *current* base frame; oldest first.
cloud_labels       uint8      (L, P)       1 = traversable (preferred or soft class), 0 = not.
cloud_label_mask   bool       (L, P)       False where the label must be ignored: canopy points
                                           higher than canopy_factor x robot height above the
                                           ground under them (paper Sec. III-A.1).
cloud_classes      uint8      (L, P)       ground-truth class id (`semnav.sim.classes`).
states             float32    (S, 4)       x, y [m], vx, vy [m/s] of the past S poses, spaced
                                           history_dt_s = 0.5 s; the last row is now (x = y = 0).
goal_polar         float32    (2,)         rho [m], theta [rad] of the route goal.
futures            float32    (M, W, 2)    x, y [m] of M ground-truth futures; waypoint k is at
                                           t = (k + 1) * waypoint_dt_s (1 s). Rows >= n_futures
                                           are zero padding.
future_vel         float32    (M, W, 2)    vx, vy [m/s] by differencing: (p_k - p_{k-1}) / dt,
                                           with p_{-1} = the origin.
future_mask        bool       (M,)         True for the n_futures real rows.
n_futures          int32      ()           M_i, the number of ground-truth futures (>= 1).
driven_future      float32    (W, 2)       the route actually driven next (the "teleoperated"
                                           trajectory), same timing as futures.
semmap_cost        float32    (G, G)       local semantic traversability cost map for the
                                           collision loss (Eq. col-loss): class default cost;
                                           strict classes and off-world cells = strict_cost.
semmap_classes     uint8      (G, G)       class id of each semantic-map cell.
pose_world         float32    (3,)         x, y [m], yaw [rad] of now in the world (debugging).
world_index        int32      ()           which world of the data set.
route_index        int32      ()           which route of that world.
t_s                float32    ()           time along the route [s].
=================  =========  ===========  =====================================================

Semantic-map layout: cell ``[i, j]`` has its centre at ``x = semmap_x_min_m + (i + 0.5) * res``,
``y = -size / 2 + (j + 0.5) * res`` in the base frame (row i runs forward, column j runs left).
``res`` and the extent are stored in the manifest (``semmap``) and default to 0.2 m and 18 m x 18 m
with x from -1 m to 17 m, like the forward-facing elevation map.
"""

from __future__ import annotations

import json
import zipfile
from collections import OrderedDict
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

FORMAT_NAME = "semnav-samples"
FORMAT_VERSION = 1
MANIFEST_NAME = "manifest.json"


@dataclass(frozen=True)
class SampleDims:
    """The sizes that fix the shapes of a sample."""

    n_clouds: int = 3  # L
    n_points: int = 2560  # P
    history_states: int = 10  # S
    max_paths: int = 8  # M
    n_waypoints: int = 12  # W
    semmap_cells: int = 90  # G


def sample_schema(d: SampleDims) -> dict[str, tuple[str, tuple[int, ...]]]:
    """name -> (dtype, shape) of one sample, for the given sizes."""
    L, P, S, M, W, G = d.n_clouds, d.n_points, d.history_states, d.max_paths, d.n_waypoints, d.semmap_cells
    return {
        "clouds": ("float32", (L, P, 4)),
        "cloud_labels": ("uint8", (L, P)),
        "cloud_label_mask": ("bool", (L, P)),
        "cloud_classes": ("uint8", (L, P)),
        "states": ("float32", (S, 4)),
        "goal_polar": ("float32", (2,)),
        "futures": ("float32", (M, W, 2)),
        "future_vel": ("float32", (M, W, 2)),
        "future_mask": ("bool", (M,)),
        "n_futures": ("int32", ()),
        "driven_future": ("float32", (W, 2)),
        "semmap_cost": ("float32", (G, G)),
        "semmap_classes": ("uint8", (G, G)),
        "pose_world": ("float32", (3,)),
        "world_index": ("int32", ()),
        "route_index": ("int32", ()),
        "t_s": ("float32", ()),
    }


def dims_from_schema(schema: Mapping[str, Any]) -> SampleDims:
    """Recover SampleDims from a manifest's ``schema`` entry."""
    L, P, _ = schema["clouds"]["shape"]
    M, W, _ = schema["futures"]["shape"]
    return SampleDims(
        n_clouds=L,
        n_points=P,
        history_states=schema["states"]["shape"][0],
        max_paths=M,
        n_waypoints=W,
        semmap_cells=schema["semmap_cost"]["shape"][0],
    )


class FormatError(ValueError):
    """A sample or shard that does not match the schema; the message names expected vs actual."""


def check_sample(sample: Mapping[str, np.ndarray], dims: SampleDims) -> None:
    """Raise FormatError unless `sample` has exactly the schema's arrays, dtypes and shapes."""
    schema = sample_schema(dims)
    missing = sorted(set(schema) - set(sample))
    extra = sorted(set(sample) - set(schema))
    if missing or extra:
        raise FormatError(f"sample arrays: missing {missing}, unexpected {extra}")
    for name, (dtype, shape) in schema.items():
        a = np.asarray(sample[name])
        if a.shape != shape or a.dtype != np.dtype(dtype):
            raise FormatError(f"{name}: expected {dtype} {shape}, got {a.dtype} {a.shape}")


def stack_samples(samples: list[Mapping[str, np.ndarray]], dims: SampleDims) -> dict[str, np.ndarray]:
    """Validate and stack samples into shard arrays with a leading batch axis (B, ...)."""
    if not samples:
        raise FormatError("cannot stack an empty list of samples")
    for s in samples:
        check_sample(s, dims)
    return {name: np.stack([np.asarray(s[name]) for s in samples]) for name in sample_schema(dims)}


def write_shard(
    path: str | Path, samples: list[Mapping[str, np.ndarray]], dims: SampleDims, compress: bool
) -> int:
    """Write samples to one ``.npz`` shard; returns the number of samples written."""
    arrays = stack_samples(samples, dims)
    p = Path(path)
    tmp = p.with_name(p.name + ".tmp")
    with tmp.open("wb") as f:
        (np.savez_compressed if compress else np.savez)(f, **arrays)  # type: ignore[arg-type]
    tmp.replace(p)
    return len(samples)


def load_shard(path: str | Path, dims: SampleDims | None = None) -> dict[str, np.ndarray]:
    """Load one shard: name -> (B, ...) numpy array. Checks the schema when `dims` is given."""
    try:
        with np.load(Path(path), allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        raise FormatError(f"{path}: not a readable npz shard ({exc})") from None
    if dims is not None:
        schema = sample_schema(dims)
        if set(arrays) != set(schema):
            raise FormatError(f"{path}: arrays {sorted(arrays)} do not match the schema {sorted(schema)}")
        b = {a.shape[0] if a.ndim else -1 for a in arrays.values()}
        if len(b) != 1:
            raise FormatError(f"{path}: arrays disagree on the batch size ({sorted(b)})")
        for name, (dtype, shape) in schema.items():
            a = arrays[name]
            if a.shape[1:] != shape or a.dtype != np.dtype(dtype):
                raise FormatError(f"{path}: {name}: expected {dtype} (B, *{shape}), got {a.dtype} {a.shape}")
    return arrays


def read_manifest(directory: str | Path) -> dict[str, Any]:
    p = Path(directory) / MANIFEST_NAME
    try:
        manifest = json.loads(p.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise FormatError(f"{p}: cannot read the manifest ({exc})") from None
    if manifest.get("format") != FORMAT_NAME or manifest.get("version") != FORMAT_VERSION:
        raise FormatError(
            f"{p}: expected format {FORMAT_NAME!r} version {FORMAT_VERSION}, "
            f"got {manifest.get('format')!r} version {manifest.get('version')}"
        )
    return manifest


def write_manifest(directory: str | Path, manifest: Mapping[str, Any]) -> Path:
    p = Path(directory) / MANIFEST_NAME
    tmp = p.with_name(p.name + ".tmp")
    tmp.write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
    tmp.replace(p)
    return p


class SampleDataset:
    """All samples of a datagen directory, indexable like a map-style dataset (torch-free).

    ``ds[i]`` is a dict name -> numpy array of one sample (shapes as in the module docstring).
    Shards are loaded lazily and the `cache_shards` most recently used ones are kept in memory.
    A torch ``DataLoader`` can wrap it directly (numpy arrays collate to tensors).
    """

    def __init__(self, directory: str | Path, cache_shards: int = 4) -> None:
        self.directory = Path(directory)
        self.manifest = read_manifest(self.directory)
        self.dims = dims_from_schema(self.manifest["schema"])
        self.shards: list[dict[str, Any]] = list(self.manifest["shards"])
        counts = np.array([int(s["n_samples"]) for s in self.shards], dtype=np.int64)
        self._starts = np.concatenate([[0], np.cumsum(counts)])
        self._cache: OrderedDict[int, dict[str, np.ndarray]] = OrderedDict()
        self._cache_size = max(1, cache_shards)

    def __len__(self) -> int:
        return int(self._starts[-1])

    def locate(self, index: int) -> tuple[int, int]:
        """(shard number, row in that shard) of a global sample index."""
        n = len(self)
        if not -n <= index < n:
            raise IndexError(f"sample index {index} out of range for {n} samples")
        index %= n
        shard = int(np.searchsorted(self._starts, index, side="right") - 1)
        return shard, index - int(self._starts[shard])

    def shard_arrays(self, shard: int) -> dict[str, np.ndarray]:
        if shard in self._cache:
            self._cache.move_to_end(shard)
            return self._cache[shard]
        arrays = load_shard(self.directory / self.shards[shard]["file"], self.dims)
        self._cache[shard] = arrays
        if len(self._cache) > self._cache_size:
            self._cache.popitem(last=False)
        return arrays

    def __getitem__(self, index: int) -> dict[str, np.ndarray]:
        shard, row = self.locate(index)
        return {k: v[row] for k, v in self.shard_arrays(shard).items()}

    def __iter__(self) -> Iterator[dict[str, np.ndarray]]:
        for i in range(len(self)):
            yield self[i]
