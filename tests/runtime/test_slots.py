import asyncio
import math
import threading

import pytest

from runtime.clock import WallClock
from runtime.slots import Slot, SlotBoard


def test_fresh_then_stale(fake_clock):
    s = Slot("odom", fake_clock, timeout_s=0.2)
    assert not s.fresh() and math.isinf(s.age()) and s.seq == 0
    s.write({"x": 1})
    assert s.fresh() and s.age() == 0.0
    fake_clock.tick(0.2)
    assert s.fresh()  # exactly at the timeout is still fresh
    fake_clock.tick(0.01)
    assert not s.fresh()
    assert s.age() == pytest.approx(0.21)


def test_sequence_numbers_and_latest_value(fake_clock):
    s = Slot("lidar", fake_clock)
    assert [s.write(i) for i in range(5)] == [1, 2, 3, 4, 5]
    assert s.value == 4 and s.seq == 5
    latest = s.latest()
    assert latest is not None and latest.value == 4 and latest.seq == 5


def test_no_timeout_means_fresh_once_written(fake_clock):
    s = Slot("goal", fake_clock, timeout_s=None)
    s.write(1)
    fake_clock.tick(1e6)
    assert s.fresh()


def test_flood_keeps_only_latest(fake_clock):
    s = Slot("camera", fake_clock)
    for i in range(100_000):
        s.write(i)
    assert s.value == 99_999
    assert len(s._waiters) == 0  # nothing queued


def test_wait_newer_returns_only_newer_values():
    async def main():
        s = Slot("x", WallClock())
        s.write("a")
        got_now = await s.wait_newer(0)  # already newer: returns at once
        assert got_now.value == "a"
        waiter = asyncio.create_task(s.wait_newer(s.seq))
        await asyncio.sleep(0)
        assert not waiter.done()
        s.write("b")
        got = await asyncio.wait_for(waiter, 1.0)
        assert got.value == "b" and got.seq == 2
        with pytest.raises(TimeoutError):
            await s.wait_newer(s.seq, timeout_s=0.01)

    asyncio.run(main())


def test_threadsafe_write_never_blocks_the_writer():
    """A transport thread hands values to the loop with call_soon_threadsafe and returns at once."""

    async def main():
        loop = asyncio.get_running_loop()
        s = Slot("lidar", WallClock())
        done = threading.Event()

        def transport_thread():
            for i in range(1000):
                s.write_threadsafe(loop, i)
            done.set()

        th = threading.Thread(target=transport_thread)
        th.start()
        # The loop is not running callbacks while we block here in a plain wait, yet the writer
        # finishes: it never waits on the loop.
        assert done.wait(5.0)
        th.join()
        got = await asyncio.wait_for(s.wait_newer(998), 1.0)
        assert got.value == 999

    asyncio.run(main())


def test_board_ages_and_validity(fake_clock):
    b = SlotBoard(fake_clock)
    b.add("odom", 0.2)
    b.add("lidar", 1.0)
    with pytest.raises(KeyError):
        b.add("odom")
    b["odom"].write(1)
    assert b.stale(["odom", "lidar"]) == ["lidar"]
    b["lidar"].write(2)
    fake_clock.tick(0.5)
    assert b.all_fresh(["lidar"]) and not b.all_fresh(["odom", "lidar"])
    assert b.ages() == {"odom": 0.5, "lidar": 0.5}


def test_pose_history_interpolates_at_a_sensor_stamp_and_clamps_outside() -> None:
    import math

    from runtime.state import PoseHistory
    from semnav.geometry import Pose2D

    h = PoseHistory(maxlen=4)
    assert h.at(1.0) is None
    h.append(1.0, Pose2D(0.0, 0.0, math.pi - 0.1))
    h.append(2.0, Pose2D(1.0, 2.0, -math.pi + 0.1))  # across the +-pi wrap
    h.append(1.5, Pose2D(9.0, 9.0, 0.0))  # out of order: ignored
    p = h.at(1.5)
    assert p is not None and abs(p.x_m - 0.5) < 1e-9 and abs(p.y_m - 1.0) < 1e-9
    assert abs(abs(p.yaw_rad) - math.pi) < 1e-9, "the short way round the wrap"
    assert h.at(0.0) == Pose2D(0.0, 0.0, math.pi - 0.1) and h.at(5.0) == Pose2D(1.0, 2.0, -math.pi + 0.1)
    for k in range(3, 8):
        h.append(float(k), Pose2D(float(k), 0.0, 0.0))
    assert h.at(0.0) == Pose2D(4.0, 0.0, 0.0), "bounded: only the last maxlen poses are kept"
