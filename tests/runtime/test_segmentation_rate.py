"""The segmentation task when its segmenter cannot keep the configured rate: it runs as fast as the
segmenter allows, and the status says so next to the configured rate (simulated clock)."""

from __future__ import annotations

import numpy as np
import pytest
from structlog.testing import capture_logs

from runtime.clock import SimClock
from runtime.simulated import SimScheduler
from runtime.slots import SlotBoard
from runtime.state import make_board
from runtime.task import Task
from runtime.tasks.segmentation import SegmentationTask
from semnav.messages import CameraImage, Odometry
from semnav.perception import FlatSegmenter

from .helpers import fast_config


class Camera(Task):
    """Camera at 10 Hz and odometry: a new frame for every segmentation step."""

    def __init__(self, board: SlotBoard, shape: tuple[int, int]):
        super().__init__("camera", 10.0)
        self.board, self.shape = board, shape

    def step(self, now: float) -> None:
        self.board["odom"].write(Odometry(0.0, 0.0, 0.0, 0.0, 0.0, now))
        self.board["camera"].write(CameraImage(np.zeros((*self.shape, 3), np.uint8), now))


def _run(seconds_per_frame: float, duration_s: float = 24.0) -> tuple[SimScheduler, SegmentationTask, list]:
    cfg = fast_config(f"latency.segmentation_s={seconds_per_frame}")
    clock = SimClock()
    board = make_board(cfg, clock)
    seg = SegmentationTask(cfg, board, FlatSegmenter([(c.name, c.cost) for c in cfg.segmentation.classes]))
    sched = SimScheduler([Camera(board, (cfg.camera.height_px, cfg.camera.width_px)), seg], clock=clock)
    with capture_logs() as logs:
        sched.run(duration_s)
    return sched, seg, logs


def test_a_segmenter_of_1_2_periods_runs_at_1_over_1_2_of_the_rate_and_says_so() -> None:
    sched, seg, logs = _run(seconds_per_frame=0.48)  # 480 ms a frame against 2.5 Hz (400 ms)
    st = sched.status()["segmentation"]
    assert seg.rate_hz == st["rate_hz"] == 2.5
    assert st["frames"] == seg.frames >= 49  # 24 s / 0.48 s; skipping to every other boundary: 30
    assert st["achieved_hz"] == pytest.approx(2.5 / 1.2, rel=1e-3)
    assert st["max_hz"] == pytest.approx(2.5 / 1.2, rel=1e-3) and st["keeps_rate"] is False
    assert st["step_ms_p50"] == pytest.approx(480.0)
    slow = [e for e in logs if e["event"].startswith("task slower than its configured rate")]
    assert len(slow) == 1 and slow[0]["log_level"] == "warning" and slow[0]["task"] == "segmentation"
    assert slow[0]["configured_hz"] == 2.5 and slow[0]["max_hz"] == pytest.approx(2.083, abs=1e-3)


def test_a_fast_segmenter_keeps_the_rate_on_the_grid_silently() -> None:
    sched, _, logs = _run(seconds_per_frame=0.1, duration_s=10.0)
    st = sched.status()["segmentation"]
    assert st["steps"] == 25 and st["achieved_hz"] == pytest.approx(2.5) and st["keeps_rate"] is True
    assert st["max_hz"] == pytest.approx(10.0) and st["overruns"] == 0
    assert not [e for e in logs if "slower than its configured rate" in e["event"]]
