"""Processes on loopback for the reliability suite and the process tests: `python -m semnav ...`
started with free 127.0.0.1 ports, stopped with SIGTERM, and asked over Zenoh queries.

(These were tests/drivers/procs.py; `semnav soak` needs them, so they live in the package and the
tests import them from here.)
"""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import time
from typing import Any

#: Do not wait the default 500 ms for gossip at open (callers wait for matching entities instead).
FAST_OPEN = {"scouting/delay": 0}
QUIET = ["--set", "logging.level=warning", "--set", "zenoh.multicast_scouting=false"]


def free_port() -> int:
    """A TCP port free on 127.0.0.1 right now (bound and released)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def endpoint(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


def semnav(*args: str, **kw: Any) -> subprocess.Popen:
    kw.setdefault("stdout", subprocess.PIPE)
    kw.setdefault("stderr", subprocess.PIPE)
    return subprocess.Popen([sys.executable, "-m", "semnav", *args], text=True, **kw)


def start_mock(port: int, scene: str = "short", *extra: str, **kw: Any) -> subprocess.Popen:
    return semnav(
        "mock", "--scene", scene, "--listen", endpoint(port), "--duration", "3600", *QUIET, *extra, **kw
    )


def stop(proc: subprocess.Popen, timeout_s: float = 15.0) -> tuple[int, str, str]:
    """SIGTERM, wait, and collect the output (SIGKILL if it does not stop)."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        out, err = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate(timeout=5)
    return proc.returncode, out or "", err or ""


def get_json(
    session: Any, selector: str, payload: Any = None, timeout_s: float = 2.0
) -> tuple[bool, Any] | None:
    """(ok, parsed JSON) of the first reply, None without a reply."""
    if isinstance(payload, dict | list):
        payload = json.dumps(payload)
    for r in session.get(selector, payload=payload, timeout=timeout_s):
        if r.ok is not None:
            return True, json.loads(r.ok.payload.to_bytes())
        try:
            return False, json.loads(r.err.payload.to_bytes())
        except ValueError:  # zenoh's own error reply (e.g. a timeout), not the queryable's
            return None
    return None


def wait_reply(
    session: Any, selector: str, proc: subprocess.Popen, timeout_s: float = 90.0, until: Any = None
) -> Any:
    """Poll `selector` until it answers (and `until(reply)` holds); fails if `proc` exits first."""
    deadline = time.monotonic() + timeout_s
    while True:
        if proc.poll() is not None:
            err = proc.communicate()[1] or ""
            raise AssertionError(f"process exited ({proc.returncode}): {err[-2000:]}")
        r = get_json(session, selector, timeout_s=1.0)
        if r is not None and r[0] and (until is None or until(r[1])):
            return r[1]
        if time.monotonic() > deadline:
            raise AssertionError(f"{selector} did not answer within {timeout_s} s")
        time.sleep(0.2)


def rss_mb(pid: int) -> float | None:
    """Resident memory of process `pid` [MB] (VmRSS of /proc/PID/status); None once it is gone."""
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None
