"""Subprocess helpers for the mock / run / dry-run tests: `python -m semnav ...` on loopback ports."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from typing import Any

from tests.drivers.conftest import endpoint

QUIET = ["--set", "logging.level=warning", "--set", "zenoh.multicast_scouting=false"]


def semnav(*args: str, **kw: Any) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "semnav", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kw,
    )


def start_mock(port: int, scene: str = "short", *extra: str) -> subprocess.Popen:
    return semnav("mock", "--scene", scene, "--listen", endpoint(port), "--duration", "300", *QUIET, *extra)


def stop(proc: subprocess.Popen, timeout_s: float = 15.0) -> tuple[int, str, str]:
    """SIGTERM, wait, and collect the output (SIGKILL if it does not stop)."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        out, err = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate(timeout=5)
    return proc.returncode, out, err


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
        assert proc.poll() is None, f"process exited: {proc.communicate()[1][-2000:]}"
        r = get_json(session, selector, timeout_s=1.0)
        if r is not None and r[0] and (until is None or until(r[1])):
            return r[1]
        assert time.monotonic() < deadline, f"{selector} did not answer within {timeout_s} s"
        time.sleep(0.2)
