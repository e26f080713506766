"""The in-memory fakes keep the Zenoh drivers' contracts."""

from __future__ import annotations

import asyncio
import threading

import numpy as np

from drivers.base import CommandSink, OutputSink, SensorSource
from drivers.memory import MemoryCommandSink, MemoryOutputSink, MemorySensorSource
from semnav.messages import GoalPose, Odometry, VelocityCommand


def test_memory_source_delivers_latest_on_the_loop_thread():
    async def run():
        src = MemorySensorSource()
        assert isinstance(src, SensorSource)
        got, threads = [], set()

        def deliver(name, msg):
            threads.add(threading.get_ident())
            got.append((name, msg))

        src.start(asyncio.get_running_loop(), deliver)

        def producer():
            for i in range(50):
                src.push("odom", Odometry(float(i), 0, 0, 0, 0, float(i)))

        t = threading.Thread(target=producer)
        t.start()
        t.join()
        await asyncio.sleep(0.01)
        src.deliver_now("goal", GoalPose(1, 2))
        src.reject("lidar", "nan")
        src.close()
        src.push("odom", Odometry(99, 0, 0, 0, 0, 99))
        await asyncio.sleep(0.01)
        return got, threads, src.stats()

    got, threads, stats = asyncio.run(run())
    assert threads == {threading.get_ident()}
    assert got[0] == ("odom", Odometry(49.0, 0, 0, 0, 0, 49.0))  # the latest of the burst
    assert got[-1] == ("goal", GoalPose(1, 2))
    assert stats["received"] == {"odom": 1, "goal": 1}
    assert stats["superseded"] == {"odom": 49}
    assert stats["rejected"] == {"lidar": {"nan": 1}}


def test_memory_command_sink_zero_on_close_and_no_nan():
    sink = MemoryCommandSink()
    assert isinstance(sink, CommandSink)
    sink.send(VelocityCommand(1.0, 0.5))
    sink.send(VelocityCommand(float("nan"), 0.0))
    sink.close()
    sink.close()
    sink.send(VelocityCommand(2.0, 0.0))
    assert [(c.v_mps, c.w_radps) for c in sink.commands] == [(1.0, 0.5), (0.0, 0.0), (0.0, 0.0)]
    assert sink.stats() == {"sent": 3, "refused": 1, "errors": 0}


def test_memory_output_sink_checks_shapes():
    sink = MemoryOutputSink()
    assert isinstance(sink, OutputSink)
    sink.publish_plan(np.zeros((12, 2)), 1.0)
    sink.publish_plan(np.zeros((12, 3)), 2.0)
    sink.publish_candidates(np.zeros((5, 12, 2)), np.ones(5, bool), np.zeros(5), 2, 1.0)
    sink.publish_candidates(np.zeros((5, 12, 2)), np.ones(5, bool), np.zeros(5), 7, 1.0)
    sink.publish_cost_image(np.zeros((4, 4)), 4.0, 1.0)
    sink.publish_cost_image(np.zeros((4, 4)), float("nan"), 1.0)
    assert sink.plan is not None and sink.plan[1] == 1.0
    assert sink.candidates is not None and sink.candidates.selected == 2
    assert sink.cost_image is not None
    assert sink.stats()["refused"] == {
        "plan": {"shape": 1},
        "candidates": {"range": 1},
        "cost_image": {"shape": 1},
    }
