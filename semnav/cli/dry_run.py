"""`semnav dry-run`: the main job. The mock robot and the runtime over Zenoh on loopback, to a goal.

1. The runtime's models load first (the shipped NaVAE checkpoint, the oracle segmenter, or CLIPSeg
   with `--segmenter clipseg`): a missing checkpoint or missing weights is one clear line, exit 2.
2. `semnav mock` starts as a separate process, listening on a free loopback port (explicit
   endpoints, multicast scouting off), on the embedded default scene.
3. The runtime runs in this process (`runtime.app.RuntimeApp`), connected to the mock, listening on
   a second free port for zenoh-cli (printed). It reads the goal from the mock's `sim/status` and
   sends it through its own `semnav/goal` queryable, as an operator would.
4. One progress line every few seconds; the run ends when the mock reports the goal reached (ground
   truth: the true distance within `goal.tolerance_m`), when the runtime says it arrived, on a
   collision, or at `--timeout`.
5. The mock is stopped; its final report (true distance, path length) and the runtime's counts make
   the summary. `--json PATH` writes exactly {"reached", "distance_to_goal_m", "time_s",
   "path_length_m", "recoveries", "switches", "commands"}. Exit 0 iff the goal was reached.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from semnav.cli.common import add_config_args, config_from_args
from semnav.soak.procs import endpoint, free_port

PROGRESS_EVERY_S = 3.0
POLL_S = 0.5
MOCK_START_TIMEOUT_S = 90.0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("dry-run", help="mock world + runtime over Zenoh on loopback, driving to a goal")
    p.add_argument("--json", dest="json_path", default=None, metavar="PATH", help="write the summary JSON")
    p.add_argument(
        "--segmenter",
        choices=("oracle", "clipseg", "flat"),
        default=None,
        help="default: segmentation.backend",
    )
    p.add_argument(
        "--generator",
        choices=("arcs", "navae"),
        default=None,
        help="candidate source (default: generator.kind, i.e. NaVAE from generator.checkpoint; "
        "arcs: the fixed arc fan, no weights needed)",
    )
    p.add_argument("--record", metavar="FILE.mcap", default=None, help="record the run (runtime side)")
    p.add_argument(
        "--timeout", type=float, default=300.0, metavar="S", help="give up after S seconds of driving"
    )
    p.add_argument("--scene", default="default", help="embedded scene: default (~30-60 m) or short (~10 m)")
    p.add_argument(
        "--logs", metavar="DIR", default=None, help="keep the mock's log here (default: a temp dir)"
    )
    p.add_argument("--verbose", action="store_true", help="the runtime's info logs on stderr")
    add_config_args(p)
    p.set_defaults(func=_run)


def _config_passthrough(args: argparse.Namespace) -> list[str]:
    out: list[str] = []
    if getattr(args, "config", None):
        out += ["--config", args.config]
    for s in getattr(args, "sets", None) or []:
        out += ["--set", s]
    return out


def _get_json(session: Any, selector: str, payload: str | None = None, timeout_s: float = 2.0) -> dict | None:
    """The first ok reply of a get, parsed; None when nothing (or only errors) came back."""
    for r in session.get(selector, payload=payload, timeout=timeout_s):
        if r.ok is not None:
            return json.loads(r.ok.payload.to_bytes())
        raise RuntimeError(f"{selector}: {r.err.payload.to_bytes().decode(errors='replace')}")
    return None


class Progress:
    """The monitor coroutine run next to the runtime tasks (blocking zenoh gets go to a thread)."""

    def __init__(self, mock: subprocess.Popen, timeout_s: float, status_key: str, goal_key: str):
        self.mock = mock
        self.timeout_s = timeout_s
        self.status_key, self.goal_key = status_key, goal_key
        self.first: dict | None = None
        self.last: dict | None = None
        self.goal_sent_t: float | None = None  # mock sim time when the goal went out [s]
        self.reason = "stopped"

    async def __call__(self, app: Any) -> str:
        get = _get_json
        deadline = time.monotonic() + MOCK_START_TIMEOUT_S
        while self.first is None:
            if self.mock.poll() is not None:
                return "mock exited"
            if time.monotonic() > deadline:
                return f"mock not reachable within {MOCK_START_TIMEOUT_S:.0f} s"
            try:
                self.first = await asyncio.to_thread(get, app.session, self.status_key, None, 1.0)
            except RuntimeError:
                self.first = None
            if self.first is None:
                await asyncio.sleep(POLL_S)
        scene = self.first["scene"]
        gx, gy = scene["goal_odom"]
        reply = await asyncio.to_thread(get, app.session, self.goal_key, json.dumps({"x": gx, "y": gy}), 5.0)
        self.goal_sent_t = float(self.first["t_s"])
        print(
            f"goal sent: ({gx:.2f}, {gy:.2f}) m in the odom frame, {self.first['distance_to_goal_m']:.1f} m "
            f"straight, route ~{scene['route_length_m']:.1f} m; runtime replied {json.dumps(reply)}",
            flush=True,
        )
        t0 = time.monotonic()
        next_print = t0
        rt = app.runtime
        while True:
            await asyncio.sleep(POLL_S)
            if self.mock.poll() is not None:
                return "mock exited"
            try:
                s = await asyncio.to_thread(get, app.session, self.status_key, None, 1.0)
            except RuntimeError:
                s = None
            if s is not None:
                self.last = s
            now = time.monotonic()
            if self.last is not None and now >= next_print:
                next_print += PROGRESS_EVERY_S
                print(
                    f"t {now - t0:6.1f} s  distance {self.last['distance_to_goal_m']:6.2f} m  "
                    f"v {self.last['v_mps']:4.2f} m/s  mode {rt.control.mode:<8s}  switches {rt.switches:3d}  "
                    f"recoveries {rt.generator.recoveries:2d}  sensors [Hz] lidar {self.last['rates_hz']['lidar']:.1f} "
                    f"camera {self.last['rates_hz']['camera']:.1f} odom {self.last['rates_hz']['odom']:.0f}",
                    flush=True,
                )
            gs = rt.board["goal_state"].value
            if self.last is not None and self.last["reached"]:
                return "goal reached"
            if self.last is not None and self.last["done"]:
                return "collision"
            if gs is not None and gs.reached:
                return "runtime reports goal reached"
            if now - t0 > self.timeout_s:
                return "timeout"


def _stop_mock(mock: subprocess.Popen) -> None:
    if mock.poll() is None:
        mock.send_signal(signal.SIGTERM)
        try:
            mock.wait(timeout=10)
        except subprocess.TimeoutExpired:
            mock.kill()
            mock.wait(timeout=5)


def _run(args: argparse.Namespace) -> int:
    from semnav.cli.run import build_app
    from semnav.config.schema import LoggingConfig
    from semnav.log import configure_logging

    if args.segmenter is not None:
        args.sets = [*(getattr(args, "sets", None) or []), f"segmentation.backend={args.segmenter}"]
    # The generator comes first so that an explicit --set generator.kind=... still wins.
    if args.generator is not None:
        args.sets = [f"generator.kind={args.generator}", *(getattr(args, "sets", None) or [])]
    cfg = config_from_args(args)
    configure_logging(LoggingConfig(level="info" if args.verbose else "warning", format=cfg.logging.format))
    print(
        f"semnav dry-run: generator {cfg.generator.kind}"
        + (f" ({cfg.generator.checkpoint})" if cfg.generator.kind == "navae" else "")
        + f", segmenter {cfg.segmentation.backend}, planner {cfg.planner.kind}, scene {args.scene!r}",
        flush=True,
    )
    if cfg.generator.kind == "arcs":
        print("  candidates: the fixed arc fan, not NaVAE (--generator arcs)", flush=True)
    rt_args = argparse.Namespace(
        listen=None, connect=None, record=args.record, seed=0, config=getattr(args, "config", None)
    )
    mock_port, rt_port = free_port(), free_port()
    while rt_port == mock_port:
        rt_port = free_port()
    app = build_app(
        rt_args,
        cfg,
        multicast_scouting=False,
        zenoh_extra={"scouting/delay": 0},
    )
    if app is None:
        return 2
    app.listen, app.connect = [endpoint(rt_port)], [endpoint(mock_port)]

    logs = Path(args.logs) if args.logs else Path(tempfile.mkdtemp(prefix="semnav-dry-run-"))
    logs.mkdir(parents=True, exist_ok=True)
    report = logs / "mock_report.json"
    report.unlink(missing_ok=True)
    cmd = [
        sys.executable,
        "-m",
        "semnav",
        "mock",
        "--scene",
        args.scene,
        "--listen",
        endpoint(mock_port),
        "--report",
        str(report),
        "--duration",
        str(args.timeout + MOCK_START_TIMEOUT_S + 60),
        "--set",
        "zenoh.multicast_scouting=false",
        "--set",
        "logging.format=json",
        *_config_passthrough(args),
    ]
    env = {k: v for k, v in os.environ.items() if k not in ("NOTIFY_SOCKET", "WATCHDOG_USEC", "WATCHDOG_PID")}
    with open(logs / "mock.log", "w") as mock_log:
        mock = subprocess.Popen(cmd, stdout=mock_log, stderr=subprocess.STDOUT, env=env)
    print(
        f"mock: pid {mock.pid}, {endpoint(mock_port)}, log {logs / 'mock.log'}; runtime: zenoh-cli at "
        f"{endpoint(rt_port)} (e.g. zenoh --connect {endpoint(rt_port)} get -s semnav/status)",
        flush=True,
    )
    k = cfg.zenoh.keys
    progress = Progress(mock, args.timeout, k.sim_status, k.goal_control)
    t_start = time.monotonic()
    try:
        reason = asyncio.run(app.run(monitor=progress))
    except Exception as exc:  # the session config, a port taken meanwhile: one line, no traceback
        print(f"semnav dry-run: the runtime failed: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    finally:
        _stop_mock(mock)
    final: dict[str, Any] | None = None
    if report.is_file():
        final = json.loads(report.read_text())
    final = final or progress.last
    if final is None or progress.goal_sent_t is None:
        print(f"semnav dry-run: failed ({reason}); see {logs / 'mock.log'}", file=sys.stderr)
        return 1
    rt = app.runtime
    assert rt is not None
    reached = bool(final["reached"])
    t_end = final["reached_at_s"] if reached else final["t_s"]
    summary = {
        "reached": reached,
        "distance_to_goal_m": float(final["distance_to_goal_m"]),
        "time_s": round(float(t_end) - progress.goal_sent_t, 2),
        "path_length_m": float(final["path_length_m"]),
        "recoveries": int(rt.generator.recoveries),
        "switches": int(rt.switches),
        "commands": int(rt.control.commands),
    }
    print(
        f"\nsummary: {'REACHED' if reached else 'NOT reached'} ({reason}) in {summary['time_s']:.1f} s, "
        f"path {summary['path_length_m']:.1f} m (route ~{final['scene']['route_length_m']:.1f} m), "
        f"final distance {summary['distance_to_goal_m']:.2f} m, recoveries {summary['recoveries']}, "
        f"switches {summary['switches']}, commands {summary['commands']}, collisions {final['collisions']}",
        flush=True,
    )
    print(
        "mock rates [Hz]: "
        + ", ".join(f"{n} {v}" for n, v in final["mean_rates_hz"].items())
        + f" (dropped frames {final['dropped']}); wall {time.monotonic() - t_start:.0f} s; "
        + f"runtime shutdown {app.shutdown_s or 0.0:.2f} s"
        + (f"; recording {', '.join(map(str, app.recording_files))}" if app.recording_files else ""),
        flush=True,
    )
    if args.json_path:
        Path(args.json_path).write_text(json.dumps(summary, indent=1) + "\n")
    return 0 if reached else 1
