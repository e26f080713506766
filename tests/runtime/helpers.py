"""Shared set-up for closed-loop runtime tests: a fast test config and command-trace checks."""

from __future__ import annotations

import numpy as np

from semnav.config import load_config
from semnav.config.schema import RootConfig

# The runtime's logic at lower sensor cost: the OS1's 512-column mode and a 320x240 camera (the
# same 90 deg field of view). Arcs instead of NaVAE keep these tests independent of trained weights.
FAST = (
    "generator.kind=arcs",
    "lidar.columns=512",
    "camera.width_px=320",
    "camera.height_px=240",
    "camera.fx=160",
    "camera.fy=160",
    "camera.cx=160",
    "camera.cy=120",
)


def fast_config(*sets: str) -> RootConfig:
    return load_config(sets=[*FAST, *sets])


def assert_bounded_decel(cmds: np.ndarray, decel_mps2: float, t0: float, t1: float) -> None:
    """Between t0 and t1 the speed never drops faster than `decel_mps2` (no step to zero)."""
    sel = (cmds[:, 0] >= t0) & (cmds[:, 0] <= t1)
    t, v = cmds[sel, 0], cmds[sel, 1]
    dv = np.diff(v)
    dt = np.diff(t)
    assert np.all(-dv <= decel_mps2 * dt + 1e-6), f"speed dropped by {(-dv / dt).max():.2f} m/s^2"


def first_time_at_zero(cmds: np.ndarray, after: float) -> float:
    """The first time after `after` at which the applied speed and yaw rate are both zero."""
    sel = (cmds[:, 0] >= after) & (np.abs(cmds[:, 1]) < 1e-9) & (np.abs(cmds[:, 2]) < 1e-9)
    assert sel.any(), f"the command never reached zero after t = {after}"
    return float(cmds[sel, 0][0])


def ramp_time_s(cmds: np.ndarray, t: float, decel_mps2: float, yaw_decel_radps2: float) -> float:
    """How long the bounded ramp from the command applied at t to zero takes."""
    v, w = cmds[cmds[:, 0] <= t][-1, 1:]
    return max(abs(float(v)) / decel_mps2, abs(float(w)) / yaw_decel_radps2)
