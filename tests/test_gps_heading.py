"""The odometry frame's heading against ENU from GPS fixes (semnav.gps_heading)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from semnav.geometry import latlon_from_enu
from semnav.gps_heading import GpsHeading

LAT0, LON0 = 52.0, 13.0


def drive(
    est: GpsHeading,
    enu: np.ndarray,
    yaw_of_odom: np.ndarray,
    noise_m: float,
    seed: int = 0,
    odom0: np.ndarray | None = None,
) -> np.ndarray:
    """Feed fixes at ENU positions `enu` (N, 2) with the odometry frame turned by yaw (N,) from ENU.

    Odometry positions are integrated from the ENU steps turned by the frame's yaw at each step,
    as a drifting gyro makes them (from `odom0`); fixes carry white noise. Returns the last
    odometry position.
    """
    rng = np.random.default_rng(seed)
    odom = np.zeros(2) if odom0 is None else odom0
    for k in range(len(enu)):
        if k:
            c, s = math.cos(yaw_of_odom[k]), math.sin(yaw_of_odom[k])
            d = enu[k] - enu[k - 1]
            odom = odom + np.array([c * d[0] - s * d[1], s * d[0] + c * d[1]])
        e, n = enu[k] + rng.normal(0.0, noise_m, 2)
        lat, lon = latlon_from_enu(float(e), float(n), LAT0, LON0)
        est.add(lat, lon, (float(odom[0]), float(odom[1])))
    return odom


def test_a_fixed_rotation_is_recovered_on_a_straight_line_and_on_a_curve() -> None:
    t = np.linspace(0.0, 60.0, 301)  # 5 Hz fixes at 1 m/s
    straight = np.stack([t * math.cos(0.7), t * math.sin(0.7)], axis=-1)
    curve = np.stack([20.0 * np.sin(t / 20.0), 20.0 * (1 - np.cos(t / 20.0))], axis=-1)
    for path in (straight, curve):
        est = GpsHeading(window_m=30.0, min_travel_m=5.0)
        drive(est, path, np.full(len(t), 0.4), noise_m=0.3)
        assert est.yaw_rad == pytest.approx(0.4, abs=0.02)
        dx, dy = est.to_odom(10.0, 0.0)  # east, seen in a frame turned by +0.4 rad
        assert math.atan2(dy, dx) == pytest.approx(0.4, abs=0.02)


def test_a_drifting_frame_is_followed_over_the_window() -> None:
    t = np.linspace(0.0, 300.0, 1501)
    path = np.stack([t, 5.0 * np.sin(t / 15.0)], axis=-1)  # winding, ~1 m/s
    yaw = 0.004 * t  # a 0.004 rad/s gyro bias: 1.2 rad after 300 s
    est = GpsHeading(window_m=30.0, min_travel_m=5.0)
    drive(est, path, yaw, noise_m=0.3)
    # The window's mean drift lags the newest by ~half the window's duration (15 s: 0.06 rad).
    assert est.yaw_rad == pytest.approx(yaw[-1], abs=0.1)
    assert abs(est.yaw_rad - yaw[-1]) < 0.2 * yaw[-1]


def test_nothing_is_estimated_before_the_minimum_travel_nor_while_standing() -> None:
    est = GpsHeading(window_m=30.0, min_travel_m=5.0)
    t = np.linspace(0.0, 4.0, 21)  # 4 m driven: under the minimum
    drive(est, np.stack([t, 0 * t], axis=-1), np.full(len(t), 0.5), noise_m=0.0)
    assert est.yaw_rad == 0.0
    t = np.linspace(0.0, 20.0, 101)
    odom = drive(est, np.stack([t, 0 * t], axis=-1), np.full(len(t), 0.5), noise_m=0.0)
    assert est.yaw_rad == pytest.approx(0.5, abs=1e-6)
    before = est.yaw_rad
    # Standing still under GPS noise: the fixes scatter, the odometry does not move; no update.
    drive(est, np.tile([20.0, 0.0], (200, 1)), np.full(200, 0.5), noise_m=0.3, seed=5, odom0=odom)
    assert est.yaw_rad == before


def test_non_finite_fixes_are_ignored() -> None:
    est = GpsHeading()
    est.add(float("nan"), LON0, (0.0, 0.0))
    est.add(LAT0, float("inf"), (1.0, 0.0))
    assert est.yaw_rad == 0.0 and est.travel_m == 0.0


def test_back_and_forth_on_the_spot_keeps_the_last_good_estimate() -> None:
    est = GpsHeading(window_m=30.0, min_travel_m=10.0)
    t = np.linspace(0.0, 30.0, 151)
    odom = drive(est, np.stack([t, 0 * t], axis=-1), np.full(len(t), 0.3), noise_m=0.3)
    good = est.yaw_rad
    assert good == pytest.approx(0.3, abs=0.03)
    # 0.6 m steps back and forth, 60 times: 36 m of travel, ~0.3 m of spread.
    wiggle = np.array([[30.0 + 0.6 * (k % 2), 0.0] for k in range(60)])
    drive(est, wiggle, np.full(60, 0.3), noise_m=0.3, seed=7, odom0=odom)
    # Fits on the wiggle alone would pick an angle out of GPS noise; they are refused.
    assert est.rejected > 0 and est.yaw_rad == pytest.approx(0.3, abs=0.03)
