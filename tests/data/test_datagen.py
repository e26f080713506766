from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from semnav.config import RootConfig
from semnav.data.datagen import dims_from_config, generate_dataset
from semnav.data.format import SampleDataset, check_sample
from semnav.sim.classes import ClassTable, SimClass


@pytest.fixture(scope="module")
def small_set(tmp_path_factory: pytest.TempPathFactory, cfg: RootConfig) -> Path:
    out = tmp_path_factory.mktemp("ds")
    generate_dataset(
        cfg, out, n_worlds=2, samples_per_world=6, seed=5, world_size_m=70.0, show_progress=False
    )
    return out


def test_samples_match_the_schema_and_make_sense(small_set: Path, cfg: RootConfig) -> None:
    ds = SampleDataset(small_set)
    assert len(ds) == 12
    dims = dims_from_config(cfg)
    table = ClassTable(cfg.sim)
    for i in range(len(ds)):
        s = ds[i]
        check_sample(s, dims)
        n = int(s["n_futures"])
        assert 1 <= n <= cfg.labels.max_paths and s["future_mask"].sum() == n
        assert not s["futures"][n:].any()
        np.testing.assert_allclose(s["states"][-1, :2], 0.0, atol=1e-5)  # now = the origin
        # Differenced velocities reproduce the waypoints.
        np.testing.assert_allclose(
            np.cumsum(s["future_vel"][:n], axis=1) * cfg.model.waypoint_dt_s, s["futures"][:n], atol=1e-4
        )
        assert (np.hypot(*s["future_vel"][:n].reshape(-1, 2).T) <= cfg.robot.max_speed_mps + 1e-3).all()
        # Labels follow the classes; canopy points are masked.
        np.testing.assert_array_equal(s["cloud_labels"], table.traversable[s["cloud_classes"]])
        assert np.isfinite(s["clouds"]).all()
        assert (
            np.hypot(s["clouds"][..., 0], s["clouds"][..., 1]) <= cfg.labels.cloud_max_range_m + 1.0
        ).all()
        canopy = s["cloud_classes"] == SimClass.CANOPY  # canopies float > 1.5 x robot height
        assert not s["cloud_label_mask"][canopy].any()
        assert s["cloud_label_mask"][s["cloud_classes"] == SimClass.GRASS].all()


def test_deterministic_for_a_seed(small_set: Path, tmp_path: Path, cfg: RootConfig) -> None:
    generate_dataset(
        cfg, tmp_path, n_worlds=2, samples_per_world=6, seed=5, world_size_m=70.0, show_progress=False
    )
    a, b = SampleDataset(small_set), SampleDataset(tmp_path)
    assert [s["file"] for s in a.shards] == [s["file"] for s in b.shards]
    for i in range(len(a)):
        for k, v in a[i].items():
            np.testing.assert_array_equal(v, b[i][k], err_msg=k)


def test_cli_stats_prints_and_draws(small_set: Path, tmp_path: Path) -> None:
    png = tmp_path / "s.png"
    r = subprocess.run(
        [sys.executable, "-m", "semnav", "datagen", "--stats", str(small_set), "--png", str(png)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    assert "samples 12" in r.stdout and "mean paths per sample" in r.stdout
    assert "path length histogram" in r.stdout and "curvature" in r.stdout
    assert png.stat().st_size > 1000


def test_cli_bad_input(tmp_path: Path) -> None:
    r = subprocess.run(
        [sys.executable, "-m", "semnav", "datagen", "--stats", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and "manifest" in r.stderr


@pytest.mark.slow
def test_same_set_for_any_number_of_workers(small_set: Path, tmp_path: Path, cfg: RootConfig) -> None:
    generate_dataset(
        cfg,
        tmp_path,
        n_worlds=2,
        samples_per_world=6,
        seed=5,
        world_size_m=70.0,
        workers=2,
        show_progress=False,
    )
    a, b = SampleDataset(small_set), SampleDataset(tmp_path)
    assert len(a) == len(b) == 12
    for i in range(len(a)):
        for k, v in a[i].items():
            np.testing.assert_array_equal(v, b[i][k], err_msg=k)
