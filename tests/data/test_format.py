from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from semnav.data.format import (
    FORMAT_NAME,
    FORMAT_VERSION,
    FormatError,
    SampleDataset,
    SampleDims,
    check_sample,
    load_shard,
    sample_schema,
    write_manifest,
    write_shard,
)

DIMS = SampleDims(n_clouds=3, n_points=16, history_states=10, max_paths=4, n_waypoints=12, semmap_cells=8)


def _random_sample(rng: np.random.Generator, dims: SampleDims) -> dict[str, np.ndarray]:
    out = {}
    for name, (dtype, shape) in sample_schema(dims).items():
        if dtype == "bool":
            out[name] = rng.random(shape) > 0.5
        elif dtype.startswith("float"):
            out[name] = rng.normal(size=shape).astype(dtype)
        else:
            out[name] = rng.integers(0, 5, size=shape).astype(dtype)
    return out


@pytest.mark.parametrize("compress", [False, True])
def test_shard_round_trip(tmp_path: Path, compress: bool) -> None:
    rng = np.random.default_rng(0)
    samples = [_random_sample(rng, DIMS) for _ in range(5)]
    write_shard(tmp_path / "a.npz", samples[:3], DIMS, compress)
    write_shard(tmp_path / "b.npz", samples[3:], DIMS, compress)
    schema = {k: {"dtype": d, "shape": list(s)} for k, (d, s) in sample_schema(DIMS).items()}
    write_manifest(
        tmp_path,
        {
            "format": FORMAT_NAME,
            "version": FORMAT_VERSION,
            "schema": schema,
            "shards": [{"file": "a.npz", "n_samples": 3}, {"file": "b.npz", "n_samples": 2}],
        },
    )
    ds = SampleDataset(tmp_path, cache_shards=1)
    assert len(ds) == 5
    for i, ref in enumerate(samples):
        got = ds[i]
        check_sample(got, DIMS)
        for k in ref:
            np.testing.assert_array_equal(got[k], ref[k])
    np.testing.assert_array_equal(ds[-1]["clouds"], samples[-1]["clouds"])
    with pytest.raises(IndexError):
        ds[5]


def test_bad_sample_names_expected_and_actual() -> None:
    s = _random_sample(np.random.default_rng(1), DIMS)
    s["clouds"] = s["clouds"][:, :8]
    with pytest.raises(FormatError, match=r"clouds: expected float32 \(3, 16, 4\), got float32 \(3, 8, 4\)"):
        check_sample(s, DIMS)


def test_load_shard_rejects_garbage(tmp_path: Path) -> None:
    p = tmp_path / "x.npz"
    p.write_bytes(b"not a zip")
    with pytest.raises(FormatError, match="not a readable npz"):
        load_shard(p, DIMS)
