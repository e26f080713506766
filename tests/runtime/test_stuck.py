"""The generator's stuck check: a followed plan that does not move the robot leads to a recovery turn."""

from __future__ import annotations

import math

import numpy as np

from runtime.candidates import make_source
from runtime.clock import SimClock
from runtime.state import CloudStack, Observation, VoxelSettings, make_board
from runtime.tasks.generator import GeneratorTask
from semnav.geometry import Pose2D
from tests.runtime.helpers import fast_config


def _obs(x: float, goal_bearing_rad: float) -> Observation:
    return Observation(
        Pose2D(x, 0.0, 0.0), 0.0, CloudStack((), 3, VoxelSettings(0.15, 1, None)), np.zeros((10, 4), np.float32),
        (50.0, 0.0), (50.0, goal_bearing_rad), 3,
    )  # fmt: skip


def test_no_progress_for_stuck_s_is_stuck_and_progress_resets_the_clock() -> None:
    cfg = fast_config()  # recovery.stuck_s 15, stuck_distance_m 0.3
    gen = GeneratorTask(cfg, make_board(cfg, SimClock()), make_source(cfg))
    assert not gen._stuck(_obs(0.0, 0.2), 0.0)
    assert not gen._stuck(_obs(0.1, 0.2), 10.0)
    assert gen._stuck(_obs(0.25, 0.2), 15.0)  # 0.25 m in 15 s
    assert not gen._stuck(_obs(1.0, 0.2), 16.0)  # moved: measured from here on
    assert not gen._stuck(_obs(1.2, 0.2), 30.0)
    assert gen._stuck(_obs(1.2, 0.2), 31.0)


def test_a_stuck_robot_is_asked_to_turn_toward_the_goal_side() -> None:
    cfg = fast_config()
    board = make_board(cfg, SimClock())
    gen = GeneratorTask(cfg, board, make_source(cfg))
    gen._request_recovery(_obs(0.0, -0.4), 20.0)  # the goal is to the right
    req = board["recovery"].value
    assert req is not None and gen.recoveries == 1
    assert req.angle_rad == -math.radians(cfg.recovery.angle_deg)
    assert not gen._stuck(_obs(0.0, -0.4), 21.0)  # the turn starts a new measurement
