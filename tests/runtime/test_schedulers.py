"""The two schedulers: counts, order and latency under simulated or virtual time, never wall time."""

import asyncio
import gc
import heapq
import itertools
import os
import signal
import threading
import time

import pytest

from runtime.clock import SimClock
from runtime.realtime import RealtimeScheduler
from runtime.simulated import SimScheduler
from runtime.slots import SlotBoard
from runtime.task import Task


class Counter(Task):
    def __init__(self, name, rate_hz, journal):
        super().__init__(name, rate_hz)
        self.count = 0
        self.journal = journal

    def step(self, now):
        self.count += 1
        self.journal.append((round(now, 6), self.name))

    def on_stop(self):
        self.journal.append(("stop", self.name))


class SlowModel(Task):
    """A heavy task: reads `inp`, writes `out` after its modelled latency."""

    heavy = True

    def __init__(self, board, rate_hz, latency_s):
        super().__init__("model", rate_hz, latency_s=latency_s)
        self.board = board

    def snapshot(self, now):
        return self.board["inp"].value

    def compute(self, inputs, now):
        return (inputs, now)

    def publish(self, outputs, now):
        self.board["out"].write(outputs)


class Boom(Task):
    def step(self, now):
        raise RuntimeError("boom")


def make_set(journal):
    return [Counter("planner", 50.0, journal), Counter("seg", 2.5, journal), Counter("gen", 0.5, journal)]


class VirtualClock:
    """Virtual time for the real-time scheduler: each `sleep_until` is answered at once, in deadline
    order (ties in the order the waits began), by `drive`, which runs as a loop hook and asks the
    scheduler to stop when the next deadline reaches `until_s`. Deterministic: no wall time."""

    def __init__(self) -> None:
        self.t = 0.0
        self._waits: list = []  # heap of (deadline, seq, future)
        self._seq = 0

    def now(self) -> float:
        return self.t

    def wall(self) -> float:
        return 1_700_000_000.0 + self.t

    async def sleep_until(self, deadline: float) -> None:
        fut = asyncio.get_running_loop().create_future()
        heapq.heappush(self._waits, (deadline, self._seq, fut))
        self._seq += 1
        await fut

    async def drive(self, sched: RealtimeScheduler, until_s: float) -> None:
        while True:
            for _ in range(5):  # let every woken task run its step and wait again
                await asyncio.sleep(0)
            deadline, _, fut = heapq.heappop(self._waits)
            if deadline >= until_s:
                sched.request_stop("virtual time elapsed")
                return
            self.t = max(self.t, deadline)
            fut.set_result(None)


def run_virtual(tasks, until_s: float) -> tuple[RealtimeScheduler, str]:
    clock = VirtualClock()
    sched = RealtimeScheduler(tasks, clock=clock, handle_signals=False)
    sched.loop_hooks.append(lambda: clock.drive(sched, until_s))
    return sched, asyncio.run(sched.run())


def test_sim_scheduler_exact_counts_for_60_s_without_waiting(monkeypatch):
    """60 s of simulated time: exact counts on the exact grid, and no real sleep anywhere."""

    def no_sleep(*a, **k):
        raise AssertionError("the simulated scheduler must not wait on the wall clock")

    monkeypatch.setattr(time, "sleep", no_sleep)
    monkeypatch.setattr(asyncio, "sleep", no_sleep)
    journal = []
    tasks = make_set(journal)
    sched = SimScheduler(tasks)
    sched.run(60.0)
    assert [t.count for t in tasks] == [3000, 150, 30]
    assert [t for t, n in journal if n == "gen"] == [2.0 * k for k in range(30)]
    assert [t for t, n in journal if n == "seg"][:4] == [0.0, 0.4, 0.8, 1.2]
    assert sched.clock.now() == pytest.approx(60.0)


def test_sim_scheduler_order_is_registration_order_at_equal_times():
    journal = []
    tasks = make_set(journal)
    SimScheduler(tasks).run(2.0)
    assert journal[:3] == [(0.0, "planner"), (0.0, "seg"), (0.0, "gen")]
    at_0_4 = [n for t, n in journal if t == 0.4]
    assert at_0_4 == ["planner", "seg"]


def test_sim_scheduler_is_deterministic():
    runs = []
    for _ in range(2):
        journal = []
        SimScheduler(make_set(journal)).run(10.0)
        runs.append(journal)
    assert runs[0] == runs[1]


def test_simulated_latency_of_a_heavy_task():
    clock = SimClock()
    board = SlotBoard(clock)
    board.add("inp")
    board.add("out")
    board["inp"].write("frame-0")
    model = SlowModel(board, rate_hz=2.5, latency_s=0.3)
    seen = []

    class Probe(Task):
        def step(self, now):
            seen.append((round(now, 3), board["out"].seq))

    sched = SimScheduler([model, Probe("probe", 100.0)], clock=clock)
    sched.run(0.31)
    # The model started at t=0 with a 0.3 s latency: its output is visible from t=0.30 on, not before.
    assert [s for t, s in seen if t < 0.3] == [0] * 30
    assert dict(seen)[0.3] == 1
    out = board["out"].latest()
    assert out is not None and out.stamp == pytest.approx(0.3) and out.value == ("frame-0", 0.0)


def test_slow_heavy_task_skips_deadlines():
    clock = SimClock()
    board = SlotBoard(clock)
    board.add("inp")
    board.add("out")
    model = SlowModel(board, rate_hz=2.5, latency_s=2.0)  # 5x its period
    sched = SimScheduler([model], clock=clock)
    sched.run(10.0)
    rk = sched.keepers["model"]
    # Starts at 0, 2, 4, 6 and 8 (each at once after the one before, never a burst); the one started
    # at 8 is still in flight at t = 10, so 4 steps completed, each dropping 4 of the 5 deadlines it
    # overran (the step that starts at once stands for the fifth).
    assert rk.steps == 4
    assert rk.overruns == 4 and rk.skipped == 16
    assert board["out"].seq == 4


def test_measured_latency_mode_uses_compute_wall_time(monkeypatch):
    clock = SimClock()
    board = SlotBoard(clock)
    board.add("inp")
    board.add("out")

    ticks = iter([10.0, 10.125, 10.5, 10.75])  # the wall clock the scheduler reads around compute

    class Measured(SlowModel):
        def compute(self, inputs, now):
            computed.append(now)
            return super().compute(inputs, now)

    computed: list[float] = []
    monkeypatch.setattr("runtime.simulated.time.perf_counter", lambda: next(ticks))
    sched = SimScheduler([Measured(board, 1.0, latency_s=None)], clock=clock, measured_scale=2.0)
    sched.run(0.5)
    out = board["out"].latest()
    # compute took 0.125 s of (faked) wall time: its output appears 2 x 0.125 s after it started
    assert computed == [0.0] and out is not None and out.stamp == 0.25


def test_failing_step_is_counted_not_fatal():
    journal = []
    boom = Boom("boom", 10.0)
    ok = Counter("ok", 10.0, journal)
    sched = SimScheduler([boom, ok])
    sched.run(1.0)
    assert boom.errors == 10 and ok.count == 10


def test_realtime_scheduler_runs_the_same_tasks():
    """Under virtual time the real-time scheduler steps each task on the same grid as the
    simulated one: 0.5 s is 25 planner steps at 0, 20, ... 480 ms and 5 segmentation steps."""
    journal = []
    tasks = [Counter("planner", 50.0, journal), Counter("seg", 10.0, journal)]
    sched, reason = run_virtual(tasks, until_s=0.5)
    assert reason == "virtual time elapsed"
    sim_journal = []
    SimScheduler([Counter("planner", 50.0, sim_journal), Counter("seg", 10.0, sim_journal)]).run(0.5)
    for name, want in (("planner", 25), ("seg", 5)):
        times = [t for t, n in journal if n == name and t != "stop"]
        assert times == [t for t, n in sim_journal if n == name and t != "stop"] and len(times) == want
    assert sched.keepers["planner"].steps == 25 and sched.keepers["planner"].skipped == 0
    # cancelled in registration order, each task's on_stop called
    assert [n for t, n in journal if t == "stop"] == ["planner", "seg"]


def test_realtime_overrun_starts_the_next_step_at_once_under_virtual_time():
    """A step that takes 2.5 periods (virtual time advanced inside it) is followed by the next step
    at once, on a grid re-anchored there; the deadlines it overran are dropped, not run in a burst."""
    journal = []

    class Overrun(Counter):
        def step(self, now):
            super().step(now)
            if self.count == 2:
                clock.t += 0.05  # this step lasts 50 ms of a 20 ms period

    planner = Overrun("planner", 50.0, journal)
    clock = VirtualClock()
    sched = RealtimeScheduler([planner], clock=clock, handle_signals=False)
    sched.loop_hooks.append(lambda: clock.drive(sched, 0.2))
    asyncio.run(sched.run())
    times = [t for t, n in journal if n == "planner" and t != "stop"]
    assert times[:5] == pytest.approx([0.0, 0.02, 0.07, 0.09, 0.11])  # 0.04 dropped, none run late
    rk = sched.keepers["planner"]
    assert rk.overruns == 1 and rk.skipped == 1


@pytest.mark.parametrize("scheduler", ["simulated", "realtime"])
def test_a_task_of_1_2_periods_achieves_1_over_1_2_of_its_rate(scheduler):
    """The segmenter case: 480 ms a frame at 2.5 Hz (400 ms) runs at 2.08 Hz, not at 1.25 Hz (every
    other boundary); the status says so next to the configured rate."""
    if scheduler == "simulated":
        board = SlotBoard(SimClock())
        board.add("inp")
        board.add("out")
        sched = SimScheduler([SlowModel(board, rate_hz=2.5, latency_s=0.48)], clock=board.clock)
        sched.run(24.0)
    else:

        class Busy(Task):  # each step takes 480 ms of virtual time
            def step(self, now):
                clock.t += 0.48

        clock = VirtualClock()
        sched = RealtimeScheduler([Busy("model", 2.5)], clock=clock, handle_signals=False)
        sched.loop_hooks.append(lambda: clock.drive(sched, 24.0))
        asyncio.run(sched.run())
    st = sched.status()["model"]
    assert 49 <= st["steps"] <= 50  # 24 s / 0.48 s; every other boundary would give 30
    assert st["rate_hz"] == 2.5 and st["achieved_hz"] == pytest.approx(2.5 / 1.2, rel=1e-3)
    assert st["max_hz"] == pytest.approx(2.5 / 1.2, rel=1e-3) and st["keeps_rate"] is False
    assert st["overruns"] == st["steps"] and st["late_steps"] == 0


def test_realtime_run_freezes_what_existed_before_it_and_gives_it_back():
    """A full collection must not walk the models loaded at start-up while the planner waits."""
    seen = []

    class Probe(Task):
        def step(self, now):
            seen.append(gc.get_freeze_count())

    sched = RealtimeScheduler([Probe("probe", 50.0)], handle_signals=False)
    before = gc.get_freeze_count()
    asyncio.run(sched.run(duration_s=0.2))
    assert seen and min(seen) > before  # frozen while the tasks ran
    assert gc.get_freeze_count() == before  # a process-wide setting, given back


def test_realtime_start_up_failure_still_gives_back_the_process_settings():
    """A loop hook that raises (e.g. a driver that cannot start) must not leave the collector
    frozen or the GIL switch interval changed for the rest of the process."""
    import sys

    def boom():
        raise RuntimeError("driver failed")

    sched = RealtimeScheduler([Counter("planner", 50.0, [])], handle_signals=False)
    sched.loop_hooks.append(boom)
    before, switch = gc.get_freeze_count(), sys.getswitchinterval()
    with pytest.raises(RuntimeError, match="driver failed"):
        asyncio.run(sched.run(duration_s=0.2))
    assert gc.get_freeze_count() == before and sys.getswitchinterval() == switch


def test_realtime_heavy_task_runs_off_the_loop():
    """A 200 ms compute in a worker thread must not stall a 50 Hz task on the loop."""
    clock_board = SlotBoard(__import__("runtime.clock", fromlist=["WallClock"]).WallClock())
    clock_board.add("inp")
    clock_board.add("out")
    clock_board["inp"].write(1)

    threads = []
    stepped = threading.Event()
    waited: list[bool] = []
    target: list[int] = []

    class Planner(Counter):
        def step(self, now):
            super().step(now)
            if target and self.count >= target[0]:
                stepped.set()

    class Blocking(SlowModel):
        """Its compute waits until the planner has stepped 5 more times: on the loop's thread
        that could never happen (the wait would time out)."""

        def compute(self, inputs, now):
            threads.append(threading.get_ident())
            target.append(planner.count + 5)
            waited.append(stepped.wait(timeout=20.0))
            return super().compute(inputs, now)

        def publish(self, outputs, now):
            super().publish(outputs, now)
            sched.request_stop("published")

    journal = []
    planner = Planner("planner", 50.0, journal)
    sched = RealtimeScheduler([planner, Blocking(clock_board, 5.0, None)], handle_signals=False)
    reason = asyncio.run(sched.run(duration_s=60.0))
    assert reason == "published" and waited == [True]  # the planner stepped while compute blocked
    assert threads and threading.get_ident() not in threads  # never on the loop's thread
    assert clock_board["out"].seq == 1


def test_realtime_shutdown_order_and_hooks_on_sigterm():
    journal = []
    tasks = make_set(journal)
    sched = RealtimeScheduler(tasks)
    hooks = []
    sched.add_shutdown_hook(lambda: hooks.append("zero-velocity"))

    async def finish():
        hooks.append("finish-recording")

    sched.add_shutdown_hook(finish)

    async def main():
        loop = asyncio.get_running_loop()
        loop.call_later(0.2, os.kill, os.getpid(), signal.SIGTERM)
        return await sched.run()

    reason = asyncio.run(main())
    assert reason == "SIGTERM"
    assert [n for t, n in journal if t == "stop"] == ["planner", "seg", "gen"]
    assert hooks == ["zero-velocity", "finish-recording"]


def test_wall_clock_jump_changes_no_deadline_or_freshness(monkeypatch) -> None:
    """RELIABILITY #9: deadlines and slot ages use the monotonic clock; a jump of the wall clock
    (NTP step, operator setting the date) leaves the real-time loop's pacing and staleness alone."""
    import time as _time

    from runtime.clock import WallClock
    from runtime.slots import SlotBoard

    clock = WallClock()
    board = SlotBoard(clock)
    board.add("odom", 0.2)
    board["odom"].write("pose")
    real_time = _time.time
    monkeypatch.setattr(_time, "time", lambda: real_time() + 3600.0)  # the wall clock jumps 1 h
    assert board["odom"].fresh(clock.now()), "a wall-clock jump must not make an input stale"
    journal: list[float] = []
    started: list[float] = []

    class Planner(Counter):
        def on_start(self, now):
            started.append(now)  # the rate keeper's origin, microseconds later

    planner = Planner("planner", 50.0, journal)
    sched = RealtimeScheduler([planner], clock=clock, handle_signals=False)
    asyncio.run(sched.run(duration_s=0.5))
    times = [t for t, n in journal if n == "planner" and t != "stop"]
    assert times and len(started) == 1
    # the step times are monotonic seconds: no 1 h jump between them, and the k-th step never
    # starts before the k-th 20 ms deadline (late under load is allowed, early would be a burst)
    assert all(0 <= b - a < 60.0 for a, b in itertools.pairwise(times))
    assert all(k <= (t - started[0]) / 0.02 + 0.01 for k, t in enumerate(times))


def test_realtime_drain_hooks_run_first_with_the_tasks_still_running():
    """On SIGTERM the drain hooks (the runtime's shutdown ramp) run while the tasks still step, then
    the tasks stop and the shutdown hooks run; `stop_requested_at` is the signal's arrival."""
    journal = []
    tasks = make_set(journal)
    sched = RealtimeScheduler(tasks)
    order = []

    async def drain():
        n0 = tasks[0].count
        order.append("drain")
        await asyncio.sleep(0.2)
        order.append(("planner steps while draining", tasks[0].count - n0))

    sched.add_drain_hook(drain)
    sched.add_shutdown_hook(lambda: order.append("shutdown hook"))
    sent = []

    async def main():
        loop = asyncio.get_running_loop()
        loop.call_later(0.2, lambda: (sent.append(time.monotonic()), os.kill(os.getpid(), signal.SIGTERM)))
        return await sched.run()

    assert asyncio.run(main()) == "SIGTERM"
    assert order[0] == "drain" and order[2] == "shutdown hook"
    assert order[1][1] >= 1, order  # the 50 Hz task kept stepping through the drain
    assert 0.0 <= sched.stop_requested_at - sent[0] < 1.0  # taken at the signal, not later
    assert [n for t, n in journal if t == "stop"] == ["planner", "seg", "gen"]
