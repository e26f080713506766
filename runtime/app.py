"""`semnav run`: the runtime process, wired to Zenoh (real robots, the mock, the dry run).

    RuntimeApp(cfg, connect=[...]).build()  # segmenter + candidate source (model loads) first
    await app.run(duration_s=None)          # until SIGINT/SIGTERM (or the duration, or a monitor)

What it wires, in order:

1. the segmenter and the candidate source (NaVAE checkpoint or arcs), before any transport, so a
   missing checkpoint or CLIPSeg weights fail with one clear line and nothing half-open;
2. the Zenoh session (the JSON5 file of `zenoh.session_config`, with the overrides), then on it:
   the command sink (`cmd_vel`, real-time priority, express), the output sink (plan, candidate
   set, cost image), the sensor source (one subscriber per input; `gt_classes` too when the
   segmenter is the oracle), the control queryables (`semnav/status`, `semnav/prompts`,
   `semnav/goal`) with the liveliness token, and the optional recording tap;
3. `Runtime` and the `RealtimeScheduler` over its tasks; sd_notify READY once the loop runs, the
   watchdog pinged from the loop.

Shutdown (RELIABILITY #15), within `stop_timeout_s` (2 s) of the signal: first, with every task
still running, the safety gate ramps the command to zero at `safety.fault_decel_mps2` (1 m/s at
2 m/s^2: 0.5 s of 50 Hz commands; cut short, with a warning, if it would leave less than
`SHUTDOWN_RESERVE_S` for the rest); then, as scheduler shutdown hooks: STOPPING, the control and
sensor subscriptions closed, a zero command published, outputs closed, the recording finished; the
session is closed in `finally` whatever happened. `shutdown_s` (logged as "runtime stopped" and
printed by `semnav run`) runs from the stop request (the signal) to the session closed.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import time
from collections.abc import Awaitable, Callable, Sequence
from pathlib import Path
from typing import Any

from drivers import ros_codec as rc
from drivers.topics import outputs
from drivers.zenoh_command import ZenohCommandSink
from drivers.zenoh_control import ZenohControl
from drivers.zenoh_outputs import ZenohOutputSink
from drivers.zenoh_recording import RecordingTap
from drivers.zenoh_sensors import DEFAULT_INPUTS, ZenohSensorSource
from drivers.zenoh_session import open_session
from runtime.assembly import Runtime
from runtime.candidates import CandidateSource, make_source
from runtime.clock import Clock, WallClock
from runtime.realtime import RealtimeScheduler
from runtime.sdnotify import Notifier
from runtime.task import Task
from semnav.config.schema import RootConfig
from semnav.log import get_logger
from semnav.messages import GoalPose, GpsGoal
from semnav.perception.factory import build_segmenter
from semnav.perception.segmenter import Segmenter

#: A coroutine run next to the tasks once they run (the dry run's progress monitor); when it
#: returns, the runtime stops with the string it returned as the reason.
Monitor = Callable[["RuntimeApp"], Awaitable[str | None]]

STOP_TIMEOUT_S = 2.0
SHUTDOWN_RESERVE_S = 0.6  # of the stop budget, kept for closing inputs, outputs, recording, session
ROTATE_NEVER_S = 1e9  # `--record FILE.mcap` writes one file


class StatusRecorderTask(Task):
    """Writes each new status snapshot into the recording (std_msgs/String JSON on the status
    topic, as the simulated recorder does), so a recorded run carries its status (issue 9)."""

    name = "status_recorder"

    def __init__(self, cfg: RootConfig, board: Any, recorder: Any, clock: Clock):
        super().__init__(rate_hz=cfg.rates.tasks.status_hz)
        self.board, self.recorder, self.clock = board, recorder, clock
        self.topic = outputs(cfg.zenoh)["status"].topic
        self._seq = 0

    def step(self, now: float) -> None:
        s = self.board["status"].latest()
        if s is None or s.seq == self._seq:
            return
        self._seq = s.seq
        msg = rc.ros_type(STATUS_TYPE)(data=json.dumps(s.value, sort_keys=True, default=str))
        data = bytes(rc.typestore().serialize_cdr(msg, STATUS_TYPE))
        self.recorder.write(self.topic, STATUS_TYPE, data, round(self.clock.wall() * 1e9))  # log time [ns]


STATUS_TYPE = rc.STRING


class RuntimeApp:
    def __init__(
        self,
        cfg: RootConfig,
        *,
        listen: Sequence[str] | None = None,
        connect: Sequence[str] | None = None,
        multicast_scouting: bool | None = None,
        zenoh_extra: dict[str, Any] | None = None,
        config_dir: str | Path | None = None,
        record_path: str | Path | None = None,
        segmenter: Segmenter | None = None,
        source: CandidateSource | None = None,
        seed: int = 0,
        handle_signals: bool = True,
    ):
        self.cfg = cfg
        self.listen, self.connect = listen, connect
        self.multicast_scouting = multicast_scouting
        self.zenoh_extra = zenoh_extra
        self.config_dir = config_dir
        self.record_path = Path(record_path) if record_path is not None else None
        self.segmenter, self.source = segmenter, source
        self.seed = seed
        self.handle_signals = handle_signals
        self.log = get_logger("runtime.app")
        self.runtime: Runtime | None = None
        self.scheduler: RealtimeScheduler | None = None
        self.session: Any = None
        self.sensors: ZenohSensorSource | None = None
        self.command: ZenohCommandSink | None = None
        self.outputs: ZenohOutputSink | None = None
        self.control: ZenohControl | None = None
        self.recorder: Any = None
        self.tap: RecordingTap | None = None
        self.notifier: Notifier | None = None
        self.recording_files: list[Path] = []
        self.stop_reason: str | None = None
        self.shutdown_s: float | None = None  # request_stop -> session closed [s]
        self._stop_requested_at: float | None = None

    # ---- set-up --------------------------------------------------------------------------------
    def build(self) -> RuntimeApp:
        """Load the segmenter and the candidate source (raises with a clear message if missing),
        and compile the numba kernels (semnav.jit) so that the first planning cycle runs at speed."""
        from runtime.malloc import MMAP_THRESHOLD_BYTES, bound_large_allocations
        from semnav.jit import warm_up

        if bound_large_allocations():  # RELIABILITY #8: large buffers go back to the system
            self.log.info(
                "malloc: buffers from 1 MiB up are mapped apart", threshold_bytes=MMAP_THRESHOLD_BYTES
            )
        warm_up()
        if self.segmenter is None:
            self.segmenter = build_segmenter(self.cfg.segmentation, self.cfg.sim)
        if self.source is None:
            self.source = make_source(
                self.cfg, None if self.cfg.generator.device == "auto" else self.cfg.generator.device
            )
        return self

    def inputs(self) -> tuple[str, ...]:
        extra = ("gt_classes",) if self.cfg.segmentation.backend == "oracle" else ()
        return (*DEFAULT_INPUTS, *extra)

    def _wire(self, loop: asyncio.AbstractEventLoop) -> RealtimeScheduler:
        cfg, z = self.cfg, self.cfg.zenoh
        assert self.segmenter is not None and self.source is not None
        self.session = open_session(
            z,
            self.config_dir,
            listen=self.listen,
            connect=self.connect,
            multicast_scouting=self.multicast_scouting,
            extra=self.zenoh_extra,
        )
        clock = WallClock()
        self.command = ZenohCommandSink(self.session, z)
        self.outputs = ZenohOutputSink(self.session, z)
        rt = Runtime(cfg, clock, self.segmenter, self.source, self.command, self.outputs, seed=self.seed)
        self.runtime = rt
        if self.record_path is not None or cfg.recording.enabled:
            self._start_recording(clock)
        tasks = list(rt.tasks)
        if self.recorder is not None:
            tasks.append(StatusRecorderTask(cfg, rt.board, self.recorder, clock))
        sched = RealtimeScheduler(
            tasks, clock, stop_timeout_s=STOP_TIMEOUT_S, handle_signals=self.handle_signals
        )
        self.scheduler = sched
        rt.scheduler_status = sched.status
        rt.driver_stats = self.driver_stats
        self.sensors = ZenohSensorSource(self.session, z, self.inputs())
        self.sensors.start(loop, rt.deliver)
        self.control = ZenohControl(
            self.session,
            z,
            loop,
            status_fn=self.status,
            get_prompts_fn=rt.prompts,
            set_prompts_fn=rt.set_prompts,
            get_goal_fn=self.goal,
            set_goal_fn=rt.set_goal,
        )
        self.notifier = Notifier.from_env(unset=True)
        sched.loop_hooks.append(self._on_loop_started)
        sched.add_drain_hook(self._ramp_to_zero)
        sched.add_shutdown_hook(self._stop_inputs)
        sched.add_shutdown_hook(self._zero_and_close_outputs)
        sched.add_shutdown_hook(self._finish_recording)
        return sched

    def _start_recording(self, clock: WallClock) -> None:
        from semnav.recording import Recorder
        from semnav.recording.salvage import salvage_unfinished, set_aside

        rc = self.cfg.recording
        if self.record_path is not None:
            self.record_path.parent.mkdir(parents=True, exist_ok=True)
            moved, report = set_aside(self.record_path)  # what the last run left at this name
            if moved is not None:
                self._log_salvage(report, kept=moved)
            self.recorder = Recorder(
                self.record_path.parent,
                chunk_size_bytes=rc.chunk_size_bytes,
                chunk_max_s=rc.chunk_max_s,
                rotate_s=ROTATE_NEVER_S,
                clock=clock,
                compression=rc.compression,
                queue_max_bytes=rc.queue_max_bytes,
                prefix=self.record_path.stem,
                file_name=self.record_path.name,
                max_lag_s=rc.chunk_max_s,  # RELIABILITY #12: never seconds behind under floods
            )
        else:
            if Path(rc.directory).is_dir():
                try:
                    for report in salvage_unfinished(rc.directory):
                        self._log_salvage(report, kept=report.source)
                except Exception as exc:  # salvage never keeps the runtime from starting
                    self.log.error("salvage of earlier recordings failed", error=repr(exc))
            self.recorder = Recorder.from_config(rc, clock, max_lag_s=rc.chunk_max_s)
        self.recorder.start()
        self.tap = RecordingTap(self.session, self.cfg.zenoh, self.recorder)

    def _log_salvage(self, report: Any, kept: Path) -> None:
        if report is None:
            self.log.info("earlier recording kept", path=str(kept))
        elif report.output is None:
            self.log.error("earlier recording not salvaged", path=str(kept), error=report.stop_error)
        else:
            self.log.warning(
                "earlier recording was unfinished (a crash): salvaged",
                kept=str(kept),
                salvaged=str(report.output),
                messages=report.messages,
                lost_bytes=report.lost_bytes,
            )

    # ---- snapshots for the control threads -------------------------------------------------------
    def status(self) -> dict[str, Any]:
        """The latest status (written by the status task on the loop); any thread."""
        s = None if self.runtime is None else self.runtime.board["status"].value
        return s if s is not None else {"mode": "starting"}

    def goal(self) -> dict[str, Any] | None:
        assert self.runtime is not None
        b = self.runtime.board
        gps = b["gps_goal"].latest()
        odom = b["goal"].latest()
        if gps is not None and (odom is None or gps.stamp > odom.stamp):
            g: GpsGoal = gps.value
            return {"lat": g.lat_deg, "lon": g.lon_deg}
        if odom is not None:
            p: GoalPose = odom.value
            out = {"x": p.x_m, "y": p.y_m, "frame": p.frame_id}
            if p.route is not None:
                out["route"] = [list(q) for q in p.route]
            return out
        return None

    def driver_stats(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        if self.sensors is not None:
            out["sensors"] = self.sensors.stats()
        if self.command is not None:
            out["cmd_vel"] = self.command.stats()
        if self.outputs is not None:
            out["outputs"] = self.outputs.stats()
        if self.control is not None:
            out["control"] = self.control.stats()
        if self.recorder is not None:
            out["recording"] = self.recorder.status()
        return out

    # ---- lifecycle -----------------------------------------------------------------------------
    async def _on_loop_started(self) -> None:
        assert self.notifier is not None
        self.notifier.ready(f"semnav running: {len(self.runtime.tasks) if self.runtime else 0} tasks")
        self.notifier.start_watchdog()
        self.log.info(
            "runtime ready",
            inputs=self.sensors.keys if self.sensors else {},
            control=self.control.keys if self.control else {},
        )

    def _stop_started(self) -> float:
        """time.monotonic() of the stop request (the signal), as the scheduler saw it."""
        if self.scheduler is not None and self.scheduler.stop_requested_at is not None:
            self._stop_requested_at = self._stop_requested_at or self.scheduler.stop_requested_at
        self._stop_requested_at = self._stop_requested_at or time.monotonic()
        return self._stop_requested_at

    def _stop_deadline(self) -> float:
        """time.monotonic() by which stopping must be done (RELIABILITY #15)."""
        return self._stop_started() + STOP_TIMEOUT_S

    @property
    def stop_requested_at(self) -> float | None:
        """time.monotonic() of the stop request (the signal); None before one."""
        return self._stop_requested_at

    async def _ramp_to_zero(self) -> None:
        """The command ramps to zero at the fault deceleration while the planner task still runs
        (RELIABILITY #3, #15); returns when the gate's output is zero or its time is up."""
        if self.runtime is None:
            return
        ctl = self.runtime.control
        ctl.shutdown = True
        end = self._stop_deadline() - SHUTDOWN_RESERVE_S
        slot = self.runtime.board["command"]
        v0, t0 = ctl.gate.v_out, time.monotonic()
        while ctl.gate.v_out != 0.0 or ctl.gate.w_out != 0.0:
            left = end - time.monotonic()
            if left <= 0:
                self.log.warning(
                    "shutdown ramp cut short: the zero command is a step",
                    v_mps=round(ctl.gate.v_out, 3),
                    w_radps=round(ctl.gate.w_out, 3),
                )
                return
            with contextlib.suppress(TimeoutError):
                await slot.wait_newer(slot.seq, timeout_s=left)
        self.log.info("shutdown ramp done", from_v_mps=round(v0, 3), ramp_s=round(time.monotonic() - t0, 3))

    async def _stop_inputs(self) -> None:
        self._stop_started()
        if self.notifier is not None:
            self.notifier.stopping(f"stopping: {self.scheduler.stop_reason if self.scheduler else ''}")
            await self.notifier.stop_watchdog()
        if self.control is not None:
            self.control.close()
        if self.sensors is not None:
            self.sensors.close()

    async def _zero_and_close_outputs(self) -> None:
        if self.command is not None:
            self.command.close()  # publishes the zero command first
        if self.outputs is not None:
            self.outputs.close()

    async def _finish_recording(self) -> None:
        if self.tap is not None:
            self.tap.close()
        if self.recorder is not None:
            # What is left of the budget, less a little for closing the session.
            left = self._stop_deadline() - 0.2 - time.monotonic()
            await self.recorder.aclose(timeout_s=max(0.1, left))

    def request_stop(self, reason: str) -> None:
        if self.scheduler is not None:
            self.scheduler.request_stop(reason)
            self._stop_started()

    async def run(self, duration_s: float | None = None, monitor: Monitor | None = None) -> str:
        """Run until a signal, `duration_s`, or `monitor` returns. Returns the stop reason."""
        if self.segmenter is None or self.source is None:
            self.build()
        loop = asyncio.get_running_loop()
        monitor_task: asyncio.Task[Any] | None = None
        try:
            sched = self._wire(loop)
            if monitor is not None:

                async def _monitor() -> None:
                    reason = await monitor(self)
                    self.request_stop(reason or "monitor finished")

                async def _start_monitor() -> None:
                    nonlocal monitor_task
                    monitor_task = asyncio.create_task(_monitor(), name="monitor")

                sched.loop_hooks.append(_start_monitor)
            self.stop_reason = await sched.run(duration_s)
        finally:
            t_stop = self._stop_started()
            if monitor_task is not None and not monitor_task.done():
                monitor_task.cancel()
                with contextlib.suppress(asyncio.CancelledError, Exception):
                    await monitor_task
            self._close_all()
            self.shutdown_s = time.monotonic() - t_stop
        self.log.info("runtime stopped", reason=self.stop_reason, shutdown_s=round(self.shutdown_s, 3))
        return self.stop_reason or "stopped"

    def _close_all(self) -> None:
        """Idempotent: whatever the shutdown hooks did not reach (an exception during set-up)."""
        for what in (self.control, self.sensors, self.command, self.outputs, self.tap):
            if what is not None:
                with contextlib.suppress(Exception):
                    what.close()
        if self.recorder is not None:
            self.recorder.close(timeout_s=5.0)
            self._place_recording()
        if self.notifier is not None:
            self.notifier.close()
        if self.session is not None:
            with contextlib.suppress(Exception):
                self.session.close()
            self.session = None

    def _place_recording(self) -> None:
        """The files written (`--record FILE.mcap`: FILE.mcap itself, written under its name from
        the start)."""
        self.recording_files = [Path(p) for p in self.recorder.files]
        self.log.info("recording written", files=[str(p) for p in self.recording_files])
