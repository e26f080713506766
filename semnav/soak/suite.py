"""The reliability suite: RELIABILITY.md's promises, measured on real processes over Zenoh on loopback.

    semnav soak                  # the short run (CI: about 2-3 minutes on a loaded 2-core host)
    semnav soak --minutes 10     # issue 21's "10 minutes of driving" under floods and fuzz

Processes: `semnav mock` (the robot: odometry, LiDAR, camera, classes; it follows cmd_vel and takes
faults on `sim/fault`), one `semnav run` connected to it (recording to an MCAP file, with a
systemd notify socket and watchdog), this process (a Zenoh session on the runtime: it sets goals,
reads status, logs every cmd_vel and samples the runtime's resident memory) and
`python -m semnav.soak.publish` (floods, fuzz, oversize payloads, a counted stream). With `--acl`
a second runtime runs behind a router with deploy/zenoh/acl.json5 (`semnav.soak.acl`).

Order: bad configs refused; drive; odometry, LiDAR and camera stopped in turn, NaN odometry; a
bad prompt set; then the soak (`--minutes` of floods and fuzz while driving, goals alternating),
the recording copied mid-run and salvaged; SIGTERM while driving. Each check adds a `Row`; the
table is printed and the exit code is 1 if any measured row fails. Promises #2 (no plan) and #9
(a wall-clock jump) cannot be caused from outside the process: their rows name the tests that
cover them under the simulated clock, and do not count.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import math
import os
import shutil
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from drivers import ros_codec as rc
from drivers.zenoh_session import direct_callback, open_session
from semnav.config.schema import RootConfig
from semnav.messages import MessageError
from semnav.soak.procs import (
    FAST_OPEN,
    QUIET,
    endpoint,
    free_port,
    get_json,
    rss_mb,
    semnav,
    start_mock,
    stop,
    wait_reply,
)

#: Resident memory the runtime must stay under through the soak [MB] (RELIABILITY #8): ~300 MB
#: after start-up, up to 64 MiB of recorder queue, the clouds in flight. Measured on the 2-core
#: host (docs/RELIABILITY.md): peaks of 404-444 MB under floods (the 10-minute soak: 444 MB under
#: the 450 MB bound it then had; 480 leaves headroom on a loaded CI host); the old code, 587 MB.
RSS_CEILING_MB = 480.0
#: ... and at most this much above the runtime's RSS before the floods [MB]: up to 64 MiB of recorder
#: queue and the clouds in flight. What start-up itself takes varies with the host and the code (a
#: fresh-clone CI run here started at 391 MB and peaked 119 MB above it); the old code rose 248 MB.
RSS_GROWTH_MB = 160.0
#: RSS may rise this much from the soak's first half to its second [MB]: "levels off".
RSS_LEVEL_MB = 30.0
LEVEL_MIN_S = 120.0  # ... judged in soaks at least this long [s]
MAX_PAYLOAD_BYTES = 4 * 1024 * 1024  # the runtime's zenoh.max_payload_bytes here: 3.1 MB clouds pass
TRANSPORT_MAX_BYTES = 8 * 1024 * 1024
CRUISE_MPS = 0.4  # "driving": a command at least this fast
STOP_SLACK_S = 0.15  # delivery, the gate's step and this process's own scheduling [s]
WATCHDOG_S = 2.0
MAX_GATE_DT_S = 0.2  # runtime.tasks.control: the gate's longest step [s]


@dataclass
class Row:
    n: int  # the RELIABILITY.md promise
    promise: str
    figure: str
    bound: str
    ok: bool | None  # None: not measured here (covered by the named tests)
    tests: str = ""  # the tests that fail on the old code and pass now (docs/RELIABILITY.md)


class CmdLog:
    """Every cmd_vel the runtime publishes: (receive time [monotonic s], v, w); undecodable or
    non-finite ones are counted apart."""

    def __init__(self, cmd_vel_type: str):
        self.cmd_vel_type = cmd_vel_type
        self.items: list[tuple[float, float, float]] = []
        self.bad = 0
        self.lock = threading.Lock()

    def __call__(self, sample: Any) -> None:
        t = time.monotonic()
        try:
            c = rc.decode_cmd_vel(sample.payload.to_bytes(), self.cmd_vel_type)
        except MessageError:
            with self.lock:
                self.bad += 1
            return
        with self.lock:
            self.items.append((t, c.v_mps, c.w_radps))

    def since(self, t0: float) -> list[tuple[float, float, float]]:
        with self.lock:
            return [c for c in self.items if c[0] >= t0]

    def last(self) -> tuple[float, float, float] | None:
        with self.lock:
            return self.items[-1] if self.items else None


class NotifySocket:
    """A systemd notify socket: the runtime's READY=1 / WATCHDOG=1 datagrams, with receive times.
    `address` is a path, or `@name` for an abstract socket (as systemd may give)."""

    def __init__(self, address: str | Path):
        self.address = str(address)
        bind_to = b"\0" + self.address[1:].encode() if self.address.startswith("@") else self.address
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(bind_to)
        self.sock.settimeout(0.05)
        self.received: list[tuple[float, list[str]]] = []  # (monotonic s, the datagram's fields)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data = self.sock.recv(4096)
            except TimeoutError:
                continue
            except OSError:
                return
            self.received.append((time.monotonic(), data.decode(errors="replace").split("\n")))

    def times_of(self, field: str) -> list[float]:
        return [t for t, fields in self.received if field in fields]

    def fields(self) -> list[str]:
        return [f for _, fields in self.received for f in fields]

    def pings(self) -> list[float]:
        return self.times_of("WATCHDOG=1")

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.sock.close()


class RssSampler:
    def __init__(self, pid: int, period_s: float = 0.5):
        self.pid, self.period_s = pid, period_s
        self.samples: list[tuple[float, float]] = []  # (monotonic s, MB)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(self.period_s):
            mb = rss_mb(self.pid)
            if mb is None:
                return
            self.samples.append((time.monotonic(), mb))

    def between(self, t0: float, t1: float) -> list[float]:
        return [mb for t, mb in self.samples if t0 <= t <= t1]

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)


def _periods_ms(cmds: list[tuple[float, float, float]]) -> list[float]:
    return [(b[0] - a[0]) * 1e3 for a, b in itertools.pairwise(cmds)]


def _pct(values: list[float], q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, round(q * (len(s) - 1)))]


def _rejected(counters: dict[str, Any], name: str) -> dict[str, int]:
    return dict(counters.get("rejected", {}).get(name, {}))


def _delta(after: dict[str, int], before: dict[str, int]) -> dict[str, int]:
    return {k: v - before.get(k, 0) for k, v in after.items() if v - before.get(k, 0)}


class Soak:
    def __init__(
        self,
        minutes: float = 0.5,
        workdir: Path | None = None,
        acl: bool = True,
        log: Callable[[str], None] | None = None,
        rss_ceiling_mb: float = RSS_CEILING_MB,
        slack_s: float = STOP_SLACK_S,
    ):
        """`slack_s`: what a stop bound allows beyond the staleness limit and the fault ramp, for
        delivery and this host's scheduling (the suite's own bound: STOP_SLACK_S)."""
        self.soak_s = minutes * 60.0
        self.slack_s = slack_s
        self.acl = acl
        self.rss_ceiling_mb = rss_ceiling_mb
        self.cfg = RootConfig()
        self.rows: list[Row] = []
        self._own_workdir = workdir is None
        self.workdir = Path(tempfile.mkdtemp(prefix="semnav-soak-")) if workdir is None else Path(workdir)
        self.workdir.mkdir(parents=True, exist_ok=True)
        self.say = log or (lambda s: print(s, file=sys.stderr, flush=True))
        self.procs: list[subprocess.Popen] = []
        self.goals: list[tuple[float, float]] = []
        self.goal_index = 0

    # ---- helpers -----------------------------------------------------------------------------------
    def row(self, *args: Any, **kw: Any) -> Row:
        r = Row(*args, **kw)
        self.rows.append(r)
        mark = {True: "pass", False: "FAIL", None: "-"}[r.ok]
        self.say(f"  #{r.n:<2} {r.promise}: {r.figure} (bound {r.bound}) {mark}")
        return r

    def status(self) -> dict[str, Any]:
        r = get_json(self.session, "semnav/status", timeout_s=2.0)
        return r[1] if r is not None and r[0] else {}

    def sensors(self) -> dict[str, Any]:
        return self.status().get("counts", {}).get("drivers", {}).get("sensors", {})

    def fault(self, **faults: Any) -> None:
        r = get_json(self.session, "sim/fault", faults, timeout_s=2.0)
        if r is None or not r[1].get("ok"):
            raise RuntimeError(f"sim/fault {faults} not taken: {r}")

    def wait(self, pred: Callable[[], Any], timeout_s: float, period_s: float = 0.05) -> Any:
        deadline = time.monotonic() + timeout_s
        while True:
            v = pred()
            if v:
                return v
            if time.monotonic() > deadline:
                return v
            if self.run.poll() is not None:
                raise RuntimeError(f"semnav run exited ({self.run.returncode})")
            time.sleep(period_s)

    def set_goal(self) -> None:
        x, y = self.goals[self.goal_index % len(self.goals)]
        get_json(self.session, "semnav/goal", {"x": x, "y": y}, timeout_s=3.0)

    def drive(self, timeout_s: float = 60.0) -> float:
        """Until the robot cruises (a goal reached: the next one); returns the speed [m/s]."""
        deadline = time.monotonic() + timeout_s
        last_set = time.monotonic()
        while time.monotonic() < deadline:
            c = self.cmds.last()
            if c is not None and c[1] >= CRUISE_MPS and time.monotonic() - c[0] < 0.2:
                return c[1]
            if time.monotonic() - last_set > 4.0:  # stopped: reached, or the plan was lost
                goal = self.status().get("goal") or {}
                if goal.get("reached") or goal.get("distance_m") is None or goal["distance_m"] < 2.0:
                    self.goal_index += 1
                self.set_goal()
                last_set = time.monotonic()
            time.sleep(0.05)
        raise RuntimeError(f"the robot did not reach {CRUISE_MPS} m/s within {timeout_s} s")

    def keep_driving(self) -> None:
        """Between other work: a reached (or nearly reached) goal gives way to the next one."""
        goal = self.status().get("goal") or {}
        if goal.get("reached") or (goal.get("distance_m") is not None and goal["distance_m"] < 2.0):
            self.goal_index += 1
            self.set_goal()

    # ---- the run ---------------------------------------------------------------------------------
    def run_all(self) -> list[Row]:
        t_start = time.monotonic()
        try:
            bad_config = self._start_bad_configs()
            self._start()
            self._check_bad_configs(bad_config)
            self._drive_rate("driving")
            for stream in ("odom", "lidar"):
                self._stale_stops(stream)
            self._camera_degrades()
            self._nan_odometry()
            self._prompt_refused()
            self._soak()
            self._sigterm()
            self._recording()
            if self.acl:
                from semnav.soak.acl import acl_rows

                for r in acl_rows(self.workdir / "acl"):
                    self.row(*r)
        except Exception as exc:
            self.row(0, "the suite itself", f"stopped: {exc}", "runs to the end", False)
        finally:
            self._close()
            if self._own_workdir:  # the recordings of a soak are GBs: kept only in a --workdir
                shutil.rmtree(self.workdir, ignore_errors=True)
        self._untestable_rows()
        self.say(f"soak done in {time.monotonic() - t_start:.0f} s")
        return sorted(self.rows, key=lambda r: r.n)

    def _start_bad_configs(self) -> subprocess.Popen:
        return semnav(
            "run", "--listen", endpoint(free_port()), *QUIET,
            "--set", "rates.inputs.odom.timeout_s=0.01", "--set", "safety.fault_decel_mps2=-1",
        )  # fmt: skip

    def _check_bad_configs(self, proc: subprocess.Popen) -> None:
        code, _, err = stop(proc, timeout_s=120)
        lines = [ln for ln in err.splitlines() if "timeout_s" in ln or "fault_decel_mps2" in ln]
        self.row(
            11, "a bad config refuses to start, one line per error",
            f"exit {code}, {len(lines)} error lines (2 errors)", "exit 2, 2 lines", code == 2 and len(lines) == 2,
            "tests/config/test_config.py (test_staleness_must_cover_two_periods, test_cli_config_check_exit_codes)",
        )  # fmt: skip

    def _start(self) -> None:
        mock_port, self.rt_port = free_port(), free_port()
        self.mock = start_mock(mock_port, "default", stderr=subprocess.DEVNULL, stdout=subprocess.DEVNULL)
        self.procs.append(self.mock)
        self.notify = NotifySocket(self.workdir / "notify.sock")
        self.record = self.workdir / "run.mcap"
        if self.record.exists():
            self.record.unlink()
        env = dict(os.environ, NOTIFY_SOCKET=self.notify.address, WATCHDOG_USEC=str(int(WATCHDOG_S * 1e6)))
        self.stderr_path = self.workdir / "run.stderr"
        self._stderr = open(self.stderr_path, "w")  # noqa: SIM115 - closed in _close
        self.run = semnav(
            "run", "--connect", endpoint(mock_port), "--listen", endpoint(self.rt_port),
            "--record", str(self.record), "--set", "generator.kind=arcs", *QUIET,
            "--set", "logging.level=info",
            "--set", f"zenoh.max_payload_bytes={MAX_PAYLOAD_BYTES}",
            "--set", f"zenoh.transport_max_message_bytes={TRANSPORT_MAX_BYTES}",
            env=env, stdout=subprocess.DEVNULL, stderr=self._stderr,
        )  # fmt: skip
        self.procs.append(self.run)
        self.rss = RssSampler(self.run.pid)
        self.session = open_session(
            self.cfg.zenoh,
            listen=[],
            connect=[endpoint(self.rt_port)],
            multicast_scouting=False,
            extra=FAST_OPEN,
        )
        self.cmds = CmdLog(self.cfg.zenoh.cmd_vel_type)
        self.cmd_sub = self.session.declare_subscriber("cmd_vel", direct_callback(self.cmds))
        t0 = time.monotonic()
        wait_reply(
            self.session, "semnav/status", self.run, timeout_s=180,
            until=lambda r: r.get("slot_age_s", {}).get("lidar") is not None,
        )  # fmt: skip
        sim = wait_reply(self.session, "sim/status", self.mock, timeout_s=60)
        self.say(f"runtime and mock up in {time.monotonic() - t0:.0f} s (RSS {rss_mb(self.run.pid):.0f} MB)")
        self.goals = [tuple(sim["scene"]["goal_odom"]), (0.0, 0.0)]
        self.set_goal()

    def _drive_rate(self, what: str, seconds: float = 8.0) -> None:
        self.drive()
        t0 = time.monotonic()
        time.sleep(seconds)
        self._rate_row(what, t0, time.monotonic())

    def _rate_row(self, what: str, t0: float, t1: float) -> None:
        cmds = [c for c in self.cmds.since(t0) if c[0] <= t1]
        periods = _periods_ms(cmds)
        if len(periods) < 10:
            self.row(4, f"50 Hz command rate held ({what})", f"{len(cmds)} commands", "50 Hz", False)
            return
        mean = statistics.fmean(periods)
        planner = self.status().get("tasks", {}).get("planner", {})
        self.row(
            4, f"50 Hz command rate held ({what})",
            f"mean {mean:.2f} ms, p99 {_pct(periods, 0.99):.1f} ms, max {max(periods):.1f} ms over "
            f"{len(periods)} periods; planner overruns {planner.get('overruns')}",
            "mean 20 ms +-3 %, max < 40 ms", abs(mean - 20.0) <= 0.6 and max(periods) < 40.0,
            "tests/runtime/test_faults.py::test_segmentation_five_times_slower_does_not_starve_control",
        )  # fmt: skip

    def _stale_stops(self, stream: str) -> None:
        limit = {
            "odom": self.cfg.rates.inputs.odom.timeout_s,
            "lidar": self.cfg.rates.inputs.lidar.timeout_s,
        }[stream]
        fault = self.cfg.safety.fault_decel_mps2
        v0 = self.drive()
        t_mute = time.monotonic()
        self.fault(mute=[stream])
        try:

            def zero_at() -> float | None:
                cmds = self.cmds.since(t_mute)
                for i, c in enumerate(cmds):
                    if c[1] == 0.0 and c[2] == 0.0 and all(d[1] == 0.0 for d in cmds[i:]):
                        return c[0] if len(cmds) - i >= 10 else None
                return None

            t_zero = self.wait(zero_at, limit + 4.0)
            reason = str(self.status().get("stop_reason"))
        finally:
            self.fault()
        cmds = self.cmds.since(t_mute)
        drops = [a[1] - b[1] for a, b in itertools.pairwise(cmds)]
        v0 = max([v0] + [c[1] for c in cmds])  # it may still speed up until the input is stale
        bound = limit + v0 / fault + self.slack_s
        figure = (
            "no zero command" if t_zero is None else f"zero {t_zero - t_mute:.2f} s after the last message"
        )
        smooth = not drops or max(drops) <= fault * MAX_GATE_DT_S + 1e-6
        self.row(
            1, f"stale {stream} stops the robot (from {v0:.2f} m/s at most)",
            f"{figure}; max step {max(drops, default=0):.3f} m/s; reason {reason!r}",
            f"<= {bound:.2f} s ({limit:g} s + v/{fault:g} m/s^2 + {self.slack_s:g} s), a ramp",
            t_zero is not None and t_zero - t_mute <= bound and smooth and stream in reason,
            "tests/runtime/test_faults.py::test_stale_input_stops_robot_at_the_fault_deceleration",
        )  # fmt: skip

    def _camera_degrades(self) -> None:
        limit = self.cfg.rates.inputs.camera.timeout_s
        status_period = 1.0 / self.cfg.rates.tasks.status_hz
        self.drive()
        # Start from normal operation: on a slow host the camera (the mock renders it) may itself
        # fall behind its staleness limit, and a degraded state before the fault measures nothing.
        normal_before = self.wait(lambda: self.status().get("operation") == "normal", 30.0, 0.2)
        inputs0 = self.status().get("counts", {}).get("inputs", {})
        t_mute = time.monotonic()
        self.fault(mute=["camera"])
        try:
            degraded = self.wait(
                lambda: self.status().get("operation") == "degraded", limit + status_period + 3
            )
            t_deg = time.monotonic()
            time.sleep(1.5)
            moving = max((c[1] for c in self.cmds.since(t_deg)), default=0.0)
        finally:
            self.fault()
        back = self.wait(lambda: self.status().get("operation") == "normal", limit + status_period + 15, 0.2)
        # What the runtime refused of the camera meanwhile (e.g. stamps older than
        # frames.stamp_tolerance_s from a mock too slow to render): why it did not come back.
        refused = _delta(
            _rejected(self.status().get("counts", {}).get("inputs", {}), "camera"),
            _rejected(inputs0, "camera"),
        )
        bound = limit + status_period + 0.5
        self.row(
            1, "stale camera degrades, does not stop",
            ("" if normal_before else "normal operation never reached before the fault (camera slower "
             "than its staleness limit on this host); ")
            + f"'degraded' in status {t_deg - t_mute:.2f} s after the last frame; still driving at "
            f"{moving:.2f} m/s; normal again: {bool(back)}"
            + ("" if back else f" (camera refused meanwhile: {refused or 'nothing'})"),
            f"<= {bound:.1f} s ({limit:g} s + status period {status_period:g} s + 0.5 s), v > 0",
            bool(normal_before) and bool(degraded) and t_deg - t_mute <= bound and moving > 0.05 and bool(back),
            "tests/runtime/test_faults.py::test_stale_camera_degrades_without_stopping_and_recovers",
        )  # fmt: skip

    def _nan_odometry(self) -> None:
        limit = self.cfg.rates.inputs.odom.timeout_s
        before = _rejected(self.sensors(), "odom")
        bad0 = self.cmds.bad
        v0 = self.drive()
        t0 = time.monotonic()
        self.fault(nan_odom=True)
        try:
            t_zero = self.wait(
                lambda: next((c[0] for c in self.cmds.since(t0) if c[1] == 0.0 and c[2] == 0.0), None),
                limit + 4.0,
            )
            time.sleep(0.5)
            rejected = _delta(_rejected(self.sensors(), "odom"), before)
        finally:
            self.fault()
        v0 = max([v0] + [c[1] for c in self.cmds.since(t0)])
        bound = limit + v0 / self.cfg.safety.fault_decel_mps2 + self.slack_s
        n_bad = self.cmds.bad - bad0
        self.row(
            6, "NaN odometry rejected and counted, never reaches a command",
            f"rejected {rejected}; zero {'never' if t_zero is None else f'{t_zero - t0:.2f} s'} after the first; "
            f"non-finite commands {n_bad}",
            f"counted, zero <= {bound:.2f} s, 0 non-finite", bool(rejected) and t_zero is not None
            and t_zero - t0 <= bound and n_bad == 0,
            "tests/runtime/test_faults.py::test_nan_input_is_rejected_counted_and_never_commanded, tests/drivers/test_codec_fuzz.py",
        )  # fmt: skip

    def _prompt_refused(self) -> None:
        r0 = get_json(self.session, "semnav/prompts")
        before = r0[1] if r0 else None
        bad = {"classes": [{"name": "grass", "cost": 1}, {"name": "grass", "cost": 2}]}
        r = get_json(self.session, "semnav/prompts", bad, timeout_s=5.0)
        r1 = get_json(self.session, "semnav/prompts")
        after = r1[1] if r1 else None
        errors = (r[1] or {}).get("errors", []) if r is not None else []
        self.row(
            14, "an invalid prompt set is refused with the reason; the set stays",
            f"reply ok={None if r is None else r[0]}, {len(errors)} reason(s) "
            f"({errors[0][:60] if errors else ''}); set unchanged: {before == after}",
            "refused, a reason, unchanged", r is not None and not r[0] and bool(errors) and before == after,
            "tests/config/test_prompt_updates.py, tests/drivers/test_zenoh_control.py",
        )  # fmt: skip

    def _soak(self) -> None:
        self.drive()
        s0 = self.sensors()
        rt0 = self.status().get("counts", {}).get("inputs", {})
        bad0 = self.cmds.bad
        t0 = time.monotonic()
        rss_before = statistics.fmean(self.rss.between(t0 - 5.0, t0) or [rss_mb(self.run.pid) or 0.0])
        ground_z = -float(self.cfg.lidar.T_base_lidar[2][3])
        pub = subprocess.Popen(
            [sys.executable, "-m", "semnav.soak.publish", "--connect", endpoint(self.rt_port),
             "--seconds", f"{self.soak_s:g}", "--flood", "--fuzz", "--oversize", "3",
             "--oversize-bytes", str(MAX_PAYLOAD_BYTES), "--count", "2000", "--ground-z", f"{ground_z:g}"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        self.procs.append(pub)
        copied = False
        deadline = time.monotonic() + self.soak_s + 60.0
        while pub.poll() is None and time.monotonic() < deadline:
            if not copied and time.monotonic() - t0 > min(10.0, self.soak_s / 2):
                self._copy_recording()
                copied = True
            self.keep_driving()
            time.sleep(1.0)
        out, _err = pub.communicate(timeout=30)
        t1 = time.monotonic()
        if not copied:
            self._copy_recording()
        sent = json.loads(out.strip().splitlines()[-1])["sent"] if out.strip() else {}
        time.sleep(1.0)
        s1 = self.sensors()
        rt1 = self.status().get("counts", {}).get("inputs", {})
        self._rate_row("floods and fuzz", t0, t1)
        # RELIABILITY #8: memory
        samples = self.rss.between(t0, t1 + 1.0)
        half = (t0 + t1) / 2
        first, second = self.rss.between(t0, half), self.rss.between(half, t1)
        peak = max(samples, default=float("nan"))
        rise = max(second, default=0.0) - max(first, default=0.0)
        levels = self.soak_s >= LEVEL_MIN_S  # a few clouds' halves say nothing about levelling off
        self.row(
            8, f"floods cannot grow memory ({self.soak_s / 60:g} min, {sent.get('flood', 0)} x 3.1 MB clouds)",
            f"RSS {rss_before:.0f} MB before, peak {peak:.0f} MB, 2nd half - 1st half {rise:+.0f} MB",
            f"peak <= {self.rss_ceiling_mb:.0f} MB or <= {RSS_GROWTH_MB:.0f} MB above before, "
            + (f"rise <= {RSS_LEVEL_MB:.0f} MB" if levels else f"rise judged from {LEVEL_MIN_S / 60:g} min"),
            (peak <= self.rss_ceiling_mb or peak - rss_before <= RSS_GROWTH_MB)
            and (rise <= RSS_LEVEL_MB or not levels),
            "tests/drivers/test_zenoh_sensors.py::test_samples_are_handled_on_zenohs_thread_and_never_queued_"
            "behind_a_stall; tests/test_soak.py",
        )  # fmt: skip
        # RELIABILITY #7: oversize
        oversize = _delta(_rejected(s1, "lidar"), _rejected(s0, "lidar")).get("oversize", 0)
        self.row(
            7, "oversized payloads refused and counted",
            f"{oversize} of {sent.get('oversize', 0)} counted 'oversize' ({MAX_PAYLOAD_BYTES} B limit)",
            "all counted", sent.get("oversize", 0) > 0 and oversize == sent.get("oversize"),
            "tests/drivers/test_session_and_counters.py, tests/drivers/test_zenoh_sensors.py",
        )  # fmt: skip
        # RELIABILITY #6: fuzz
        rej = {n: _delta(_rejected(s1, n), _rejected(s0, n)) for n in ("odom", "lidar", "camera")}
        rt_rej = {
            n: _delta(_rejected(rt1, n), _rejected(rt0, n)) for n in ("lidar",)
        }  # the runtime's frame and stamp checks
        n_bad = self.cmds.bad - bad0
        alive = self.run.poll() is None
        self.row(
            6, "malformed input rejected and counted, never a non-finite Twist",
            f"{sent.get('fuzz', 0)} sent; decoders rejected {rej}; non-finite commands {n_bad}; alive {alive}",
            "every kind counted, 0 non-finite", alive and n_bad == 0 and all(rej.values()),
            "tests/drivers/test_codec_fuzz.py, tests/test_kernel_fuzz.py",
        )  # fmt: skip
        self.row(
            16, "unknown frame and stale stamp refused, counted by reason",
            f"runtime rejected lidar {rt_rej['lidar']}",
            "'frame' and 'stale_stamp' counted", {"frame", "stale_stamp"} <= set(rt_rej["lidar"]),
            "tests/drivers/test_frames.py, tests/runtime/test_frames_intake.py",
        )  # fmt: skip
        # message accounting on the counted stream
        n = sent.get("count", 0)
        g0, g1 = s0, s1
        acc = {
            k: g1.get(k, {}).get("gps", 0) - g0.get(k, {}).get("gps", 0) for k in ("received", "superseded")
        }
        acc["rejected"] = sum(_delta(_rejected(g1, "gps"), _rejected(g0, "gps")).values())
        total = sum(acc.values())
        self.row(
            6, "message accounting: received + superseded + rejected = sent",
            f"{acc['received']} + {acc['superseded']} + {acc['rejected']} = {total} of {n} sent "
            f"({sent.get('count_bad', 0)} malformed)",
            "equal", n > 0 and total == n,
            "tests/drivers/test_zenoh_sensors.py::test_a_burst_flood_does_not_grow_memory_and_the_latest_wins",
        )  # fmt: skip

    def _copy_recording(self) -> None:
        """The file as a SIGKILL would leave it: its bytes now (salvaged and read after the run).
        The time is taken after the copy: what was appended while copying may be in it, so the
        loss measured from then is an upper bound."""
        self.copy = self.workdir / "killed-copy.mcap"
        shutil.copyfile(self.record, self.copy)
        self.copy_wall_s = time.time()

    def _sigterm(self) -> None:
        v0 = self.drive()
        self.tasks_seen = self.status().get("tasks", {})
        fault = self.cfg.safety.fault_decel_mps2
        t_sig = time.monotonic()
        self.run.send_signal(signal.SIGTERM)
        try:
            code = self.run.wait(timeout=30)
        except subprocess.TimeoutExpired:
            code = None
        t_exit = time.monotonic()
        time.sleep(0.3)
        self._stderr.flush()
        err = self.stderr_path.read_text(errors="replace")
        cmds = self.cmds.since(t_sig)
        before = [c for c in self.cmds.since(t_sig - 1.0) if c[0] < t_sig]
        v = [before[-1][1] if before else v0] + [c[1] for c in cmds]
        drops = [a - b for a, b in itertools.pairwise(v)]
        try:
            shutdown_s = float(err.rsplit("shutdown", 1)[1].split()[0])
        except (IndexError, ValueError):
            shutdown_s = math.nan
        last_zero = bool(cmds) and cmds[-1][1] == 0.0 and cmds[-1][2] == 0.0
        ramp = (
            bool(drops) and max(drops) <= fault * MAX_GATE_DT_S + 1e-6 and sum(d > 1e-9 for d in drops) >= 3
        )
        self.row(
            3, f"SIGTERM: a ramp at the fault deceleration (from {v0:.2f} m/s)",
            f"{len(cmds)} commands after the signal, max step {max(drops, default=0):.3f} m/s, last zero: {last_zero}",
            f"step <= {fault * MAX_GATE_DT_S:.2f} m/s ({fault:g} m/s^2 x {MAX_GATE_DT_S} s), last zero",
            ramp and last_zero, "tests/drivers/test_sigterm_ramp.py",
        )  # fmt: skip
        self.row(
            15, "SIGTERM: zero, recording finished, session closed",
            f"exit {code}, shutdown {shutdown_s:.2f} s (exit seen {t_exit - t_sig:.2f} s after the signal)",
            "exit 0, shutdown < 2 s", code == 0 and shutdown_s < 2.0,
            "tests/drivers/test_sigterm_ramp.py, tests/runtime/test_schedulers.py::test_realtime_shutdown_order_and_hooks_on_sigterm",
        )  # fmt: skip
        pings = [t for t in self.notify.pings() if t < t_sig]
        gaps = [b - a for a, b in itertools.pairwise(pings)]
        ready = bool(self.notify.times_of("READY=1"))
        self.row(
            10, "watchdog pinged while running (Type=notify, WatchdogSec)",
            f"READY={int(ready)}, {len(pings)} pings, longest gap {max(gaps, default=math.nan):.2f} s",
            f"READY, gaps < {WATCHDOG_S:g} s", ready and len(gaps) > 0 and max(gaps) < WATCHDOG_S,
            "tests/deploy/test_sdnotify.py::test_blocked_event_loop_stops_the_pings_so_the_watchdog_fires",
        )  # fmt: skip
        lateness = {k: v.get("late_steps") for k, v in self._last_tasks().items() if isinstance(v, dict)}
        self.row(
            5, "lateness measured: every task counts its late steps",
            f"late steps {lateness}", "counted for every task", bool(lateness)
            and all(isinstance(x, int) for x in lateness.values()),
            "tests/runtime/test_ratekeeper.py::test_lateness_is_counted_and_warned_once_per_window",
        )  # fmt: skip

    def _last_tasks(self) -> dict[str, Any]:
        return getattr(self, "tasks_seen", {}) or {}

    def _recording(self) -> None:
        from semnav.recording import has_summary, recording_info
        from semnav.recording.salvage import salvage

        info = recording_info(self.record)
        rep = salvage(self.copy, self.workdir / "killed-copy.salvaged.mcap", overwrite=True)
        lost_s = math.nan if rep.last_ns is None else self.copy_wall_s - rep.last_ns / 1e9
        self.row(
            12, "a clean stop finishes the recording",
            f"{self.record.name}: finished {info.finished}, {info.messages} messages, {info.duration_s:.0f} s",
            "finished (summary)", info.finished and has_summary(self.record),
            "tests/recording/test_crash.py::test_a_stop_signal_finishes_the_file",
        )  # fmt: skip
        self.row(
            12, "SIGKILL loses at most the last chunk / second",
            f"copy taken mid-run salvaged: {rep.messages} messages, last {lost_s:.2f} s before the copy",
            f"<= 1 s (chunk_max_s {self.cfg.recording.chunk_max_s:g} s)",
            rep.output is not None and lost_s <= 1.0,
            "tests/recording/test_crash.py::test_sigkill_mid_write_then_salvage_loses_at_most_one_second, "
            "tests/drivers/test_run_record.py",
        )  # fmt: skip

    def _untestable_rows(self) -> None:
        self.row(
            2, "no new plan for too long stops the robot", "not caused from outside the process",
            "2 generator periods", None, "tests/runtime/test_faults.py::test_frozen_generator_stops_robot_after_plan_timeout",
        )  # fmt: skip
        self.row(
            9, "freshness on the monotonic clock: a wall-clock jump changes nothing",
            "not caused from outside (no clock change on a shared host)", "", None,
            "tests/runtime/test_schedulers.py::test_wall_clock_jump_changes_no_deadline_or_freshness",
        )  # fmt: skip

    def _close(self) -> None:
        for p in reversed(self.procs):
            if p.poll() is None:
                with contextlib.suppress(Exception):
                    if p.stdin is not None:
                        p.stdin.close()
                stop(p, timeout_s=20)
        for name in ("cmd_sub",):
            with contextlib.suppress(Exception):
                getattr(self, name).undeclare()
        with contextlib.suppress(Exception):
            self.session.close()
        for name in ("rss", "notify"):
            with contextlib.suppress(Exception):
                getattr(self, name).close()
        with contextlib.suppress(Exception):
            self._stderr.close()


def table(rows: list[Row], with_tests: bool = False) -> str:
    head = ["#", "promise", "figure", "bound", "pass"] + (["test"] if with_tests else [])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        mark = {True: "pass", False: "**FAIL**", None: "(test only)"}[r.ok]
        cells = [str(r.n), r.promise, r.figure, r.bound, mark] + ([r.tests] if with_tests else [])
        lines.append("| " + " | ".join(c.replace("|", "/") for c in cells) + " |")
    return "\n".join(lines)
