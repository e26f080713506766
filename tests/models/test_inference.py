import numpy as np
import pytest
import torch

from semnav.models.heatmap import MapGeometry
from semnav.models.inference import GeneratorSettings, NavaeGenerator, acceleration_ok, seg_ok
from semnav.models.navae import NaVAE, NavaeConfig
from semnav.models.pointnet import PointNet


@pytest.fixture
def gen(tiny_cfg: NavaeConfig) -> NavaeGenerator:
    torch.manual_seed(0)
    return NavaeGenerator(PointNet(tiny_cfg.pointnet), NaVAE(tiny_cfg), GeneratorSettings(samples=200))


def _obs() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    clouds = rng.uniform(-1, 15, (3, 300, 4)).astype(np.float32)
    states = np.zeros((10, 4), np.float32)
    return clouds, states, np.array([10.0, 0.0], np.float32)


def test_generate_shapes_and_flags(gen: NavaeGenerator) -> None:
    c = gen(*_obs(), seed=0)
    assert c.trajectories_m.shape == (200, 12, 2) and c.trajectories_m.dtype == np.float32
    assert c.feasible.shape == (200,) and c.feasible.dtype == bool
    assert np.array_equal(c.feasible, c.accel_ok & c.seg_ok)
    assert c.iseg.shape == (90, 90)


def test_one_batch_equals_prior_sampling(gen: NavaeGenerator) -> None:
    # K samples come from one batched decode: the same seed gives the same candidates
    a, b = gen(*_obs(), seed=5), gen(*_obs(), seed=5)
    np.testing.assert_array_equal(a.trajectories_m, b.trajectories_m)


def test_non_finite_points_are_dropped_and_counted(gen: NavaeGenerator) -> None:
    clouds, states, goal = _obs()
    clouds[0, :10, 0] = np.nan
    clouds[1, 5, 2] = np.inf
    obs = gen.process_observation(clouds)
    assert obs.dropped_points == 11
    c = gen.generate(obs, states, goal, seed=0)
    assert np.isfinite(c.trajectories_m).all()


def test_empty_clouds_do_not_crash(gen: NavaeGenerator) -> None:
    c = gen(np.zeros((3, 0, 4), np.float32), *_obs()[1:], seed=0)
    assert c.trajectories_m.shape == (200, 12, 2)
    assert np.allclose(c.iseg, 1.0)  # nothing seen


def test_bad_shapes_name_expected_and_actual(gen: NavaeGenerator) -> None:
    clouds, states, goal = _obs()
    with pytest.raises(ValueError, match=r"clouds: expected \(3, N, 4\).*got \(2, 300, 4\)"):
        gen(clouds[:2], states, goal)
    with pytest.raises(ValueError, match=r"states: expected \(10, 4\)"):
        gen(clouds, states[:5], goal)
    with pytest.raises(ValueError, match="NaN or Inf"):
        gen(clouds, states, np.array([np.nan, 0.0], np.float32))


def test_acceleration_filter() -> None:
    v0 = torch.tensor([[1.0, 0.0]])
    steady = torch.tensor([1.0, 0.0]).expand(12, 2)
    speed_up = torch.stack([torch.tensor([1.0 + 0.4 * (t + 1), 0.0]) for t in range(12)])
    turn = torch.stack(
        [torch.tensor([np.cos(0.5 * (t + 1)), np.sin(0.5 * (t + 1))], dtype=torch.float32) for t in range(12)]
    )
    v = torch.stack([steady, speed_up, turn]).unsqueeze(0)  # (1, 3, 12, 2)
    ok = acceleration_ok(v, v0, 1.0, 0.5, "speed")
    assert ok.tolist() == [[True, True, True]]
    jump = v.clone()
    jump[0, 0, 6] = torch.tensor([1.8, 0.0])
    assert acceleration_ok(jump, v0, 1.0, 0.5, "speed").tolist() == [[False, True, True]]
    # the vector mode also limits the turning (|dv| = 2 sin(0.25) = 0.49 per step, ok; faster turns not)
    assert acceleration_ok(v, v0, 1.0, 0.5, "vector").tolist() == [[True, True, True]]
    fast_turn = torch.stack(
        [torch.tensor([np.cos(0.8 * (t + 1)), np.sin(0.8 * (t + 1))], dtype=torch.float32) for t in range(12)]
    )
    assert acceleration_ok(fast_turn[None, None], v0, 1.0, 0.5, "vector").tolist() == [[False]]


def test_seg_filter() -> None:
    geo = MapGeometry(18.0, 0.2, -1.0, -9.0)
    iseg = torch.full((1, 90, 90), 1.5)
    iseg[0, 30:40, 45:90] = 0.2  # obstacle from x = 5 to 7 m on the left (y > 0)
    t = torch.arange(1, 13, dtype=torch.float32)
    right = torch.stack([t, -torch.ones(12)], -1)
    left = torch.stack([t, torch.full((12,), 3.0)], -1)
    off_map = torch.stack([-5 - t, torch.zeros(12)], -1)  # behind the map: unseen, allowed
    ok = seg_ok(iseg, torch.stack([right, left, off_map]).unsqueeze(0), geo, 0.8)
    assert ok.tolist() == [[True, False, True]]
