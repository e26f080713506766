"""Metrics on hand-made paths with known values (docs/METRICS.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from semnav.config.schema import SimConfig
from semnav.eval.metrics import (
    discrete_frechet,
    episode_metrics,
    executed_path_traversability,
    frechet_distance,
    non_traversable_rate,
    reference_time_s,
    resample,
)
from semnav.sim.classes import ClassTable, SimClass
from semnav.sim.world import flat_world


def line(x0: float, x1: float, y: float, n: int) -> np.ndarray:
    return np.stack([np.linspace(x0, x1, n), np.full(n, y)], axis=1)


def test_frechet_parallel_lines_is_their_offset() -> None:
    assert discrete_frechet(line(0, 10, 0, 11), line(0, 10, 3, 11)) == pytest.approx(3.0)


def test_frechet_is_symmetric_and_zero_on_itself() -> None:
    a = np.array([[0, 0], [1, 2], [3, 1], [4, 4.0]])
    b = np.array([[0, 1], [2, 2], [4, 3.0]])
    assert discrete_frechet(a, a) == 0.0
    assert discrete_frechet(a, b) == pytest.approx(discrete_frechet(b, a))


def test_frechet_known_value_by_brute_force() -> None:
    rng = np.random.default_rng(3)
    a, b = rng.uniform(0, 10, (7, 2)), rng.uniform(0, 10, (5, 2))

    d = np.hypot(*(a[:, None] - b[None]).transpose(2, 0, 1))
    c = np.full((7, 5), np.inf)
    for i in range(7):
        for j in range(5):
            prev = (
                0.0
                if i == j == 0
                else min(
                    c[i - 1, j] if i else np.inf,
                    c[i, j - 1] if j else np.inf,
                    c[i - 1, j - 1] if i and j else np.inf,
                )
            )
            c[i, j] = max(d[i, j], prev)
    assert discrete_frechet(a, b) == pytest.approx(c[-1, -1])


def test_frechet_order_matters_unlike_hausdorff() -> None:
    # The same points walked backwards: Hausdorff 0, Fréchet the full length.
    fwd = line(0, 10, 0, 11)
    assert discrete_frechet(fwd, fwd[::-1]) == pytest.approx(10.0)


def test_frechet_resampling_removes_sampling_density() -> None:
    # One path sampled densely, the other with two points: resampled, they are the same curve.
    assert frechet_distance(line(0, 20, 0, 400), line(0, 20, 0, 2), step_m=0.5) == pytest.approx(
        0.0, abs=1e-9
    )
    # Without resampling the sparse one is 10 m from the dense middle.
    assert discrete_frechet(line(0, 20, 0, 401), line(0, 20, 0, 2)) == pytest.approx(10.0)


def test_frechet_detour() -> None:
    # A detour 4 m to the side in the middle of a straight route.
    ref = line(0, 20, 0, 2)
    detour = np.array([[0, 0], [8, 0], [10, 4], [12, 0], [20, 0.0]])
    assert frechet_distance(detour, ref) == pytest.approx(4.0, abs=0.05)


def test_resample_step_and_stationary_points() -> None:
    p = np.array([[0, 0], [0, 0], [3, 4], [3, 4.0]])  # 5 m long with repeats
    r = resample(p, 1.0)
    assert len(r) == 6 and np.allclose(r[-1], [3, 4])
    assert np.allclose(np.hypot(*np.diff(r, axis=0).T), 1.0)
    assert resample(np.array([[1.0, 1.0]] * 3), 0.5).shape == (1, 2)
    with pytest.raises(ValueError, match="step"):
        resample(p, 0.0)
    with pytest.raises(ValueError, match=r"\(N, 2\)"):
        resample(np.zeros((0, 2)), 0.5)


@pytest.fixture
def half_grass() -> tuple:
    """20 m x 20 m pavement, grass for x >= 10 m, a wall column at x in [15, 16), y >= 10."""
    w = flat_world(20.0, 0.1, int(SimClass.PAVEMENT))
    w.cls[:, 100:] = SimClass.GRASS
    w.cls[100:, 150:160] = SimClass.WALL
    return w, ClassTable(SimConfig())


def test_ept_is_the_length_share_on_preferred(half_grass: tuple) -> None:
    w, t = half_grass
    assert executed_path_traversability(line(1, 19, 5, 2), w, t) == pytest.approx(9 / 18, abs=0.01)
    assert executed_path_traversability(line(1, 9, 5, 2), w, t) == 1.0
    # Standing still on grass for a long time does not weigh more than the length driven.
    p = np.concatenate([line(1, 9, 5, 2), np.repeat([[11.0, 5.0]], 500, axis=0)])
    assert executed_path_traversability(p, w, t) == pytest.approx(9 / 10, abs=0.02)  # 1 m of 10 on grass


def test_ntr_counts_soft_strict_and_off_world(half_grass: tuple) -> None:
    w, t = half_grass
    wps = np.array(
        [[5, 5], [6, 6], [12, 5], [15.5, 15], [-1, 5], [5, 25.0]]  # pave, pave, grass, wall, off, off
    )
    assert non_traversable_rate(wps, w, t) == pytest.approx(4 / 6)
    assert non_traversable_rate(wps[:2], w, t) == 0.0
    assert math.isnan(non_traversable_rate(np.zeros((0, 2)), w, t))
    # Any leading shape: (steps, K, T, 2) pools every waypoint.
    assert non_traversable_rate(np.broadcast_to(wps, (3, 2, 6, 2)), w, t) == pytest.approx(4 / 6)


def test_reference_time_stops_at_the_success_radius() -> None:
    ref = line(0, 20, 0, 3)
    assert reference_time_s(ref, (20.0, 0.0), speed_mps=1.0, radius_m=5.0) == pytest.approx(15.0, abs=0.11)
    assert reference_time_s(ref, (20.0, 0.0), speed_mps=2.0, radius_m=0.0) == pytest.approx(10.0, abs=0.06)


def test_episode_metrics_success_t_ratio_and_failure(half_grass: tuple) -> None:
    w, t = half_grass
    ref = line(1, 19, 5, 2)
    goal = (19.0, 5.0)
    ts = np.linspace(0, 30, 301)
    path = np.stack([ts, 1 + 18 * ts / 30, np.full_like(ts, 5.0)], axis=1)  # 18 m in 30 s
    m = episode_metrics(
        path, goal, ref, w, t, np.zeros((0, 2)), 2, 0, "goal reached", reference_speed_mps=1.0
    )
    assert m.success and m.recoveries == 2 and not m.timeout
    # First within 5 m at x = 14 m: t = 13/18 * 30; reference: 13 m at 1 m/s.
    assert m.t_ratio == pytest.approx((13 / 18 * 30) / 13.0, rel=0.02)
    assert m.fd_m == pytest.approx(0.0, abs=1e-6)
    assert m.ept == pytest.approx(0.5, abs=0.01)
    short = path[:100]  # stopped 12 m short
    f = episode_metrics(short, goal, ref, w, t, np.zeros((0, 2)), 0, 0, "timeout", reference_speed_mps=1.0)
    assert not f.success and f.timeout and math.isnan(f.t_ratio)
    assert f.fd_m == pytest.approx(12.0, abs=0.3)
    c = episode_metrics(path, goal, ref, w, t, np.zeros((0, 2)), 0, 1, "collision", reference_speed_mps=1.0)
    assert not c.success  # a collision is a failure, even at the goal
