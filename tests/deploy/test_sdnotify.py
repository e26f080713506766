"""sd_notify over a fake NOTIFY_SOCKET: READY, WATCHDOG, STOPPING, and a blocked loop detected."""

from __future__ import annotations

import asyncio
import itertools
import os
import time
import uuid
from pathlib import Path

import pytest

from runtime.sdnotify import Notifier
from semnav.soak.suite import NotifySocket


class FakeSystemd(NotifySocket):
    """systemd's notify socket, faked: the reliability suite's (semnav.soak.suite.NotifySocket)."""


@pytest.fixture
def fake_systemd(tmp_path: Path):  # type: ignore[no-untyped-def]
    fs = FakeSystemd(str(tmp_path / "notify.sock"))
    yield fs
    fs.close()


def _settle(fs: FakeSystemd, n: int) -> None:
    deadline = time.monotonic() + 2.0
    while len(fs.received) < n and time.monotonic() < deadline:
        time.sleep(0.01)


def test_no_notify_socket_means_no_ops() -> None:
    n = Notifier.from_env({})
    assert not n.enabled and n.ping_period_s is None
    assert not n.ready() and not n.watchdog() and not n.stopping()
    asyncio.run(asyncio.wait_for(n.watchdog_loop(), 1.0))  # returns at once: nothing to ping


def test_watchdog_interval_comes_from_env_and_pid() -> None:
    env = {"NOTIFY_SOCKET": "/run/x.sock", "WATCHDOG_USEC": "2000000"}
    assert Notifier.from_env(env).ping_period_s == pytest.approx(1.0)  # half of WatchdogSec=2
    assert Notifier.from_env({**env, "WATCHDOG_PID": str(os.getpid())}).ping_period_s == pytest.approx(1.0)
    assert Notifier.from_env({**env, "WATCHDOG_PID": str(os.getpid() + 1)}).ping_period_s is None
    assert Notifier.from_env({**env, "WATCHDOG_USEC": "soon"}).ping_period_s is None


def test_ready_watchdog_stopping_received(fake_systemd: FakeSystemd) -> None:
    n = Notifier.from_env({"NOTIFY_SOCKET": fake_systemd.address, "WATCHDOG_USEC": "100000"})

    async def service() -> None:
        assert n.ready("tasks running")
        n.start_watchdog()
        await asyncio.sleep(0.35)
        assert n.stopping("SIGTERM")
        await n.stop_watchdog()

    asyncio.run(service())
    n.close()
    _settle(fake_systemd, n.sent)
    assert n.send_errors == 0
    first, last = fake_systemd.received[0][1], fake_systemd.received[-1][1]
    assert first[0] == "READY=1" and f"MAINPID={os.getpid()}" in first and "STATUS=tasks running" in first
    assert last == ["STOPPING=1", "STATUS=SIGTERM"]
    pings = fake_systemd.times_of("WATCHDOG=1")
    assert len(pings) >= 3 and n.watchdog_pings == len(pings)  # every 50 ms for 0.35 s


def test_abstract_namespace_socket() -> None:
    address = f"@semnav-test-{uuid.uuid4().hex}"
    fs = FakeSystemd(address)
    try:
        n = Notifier.from_env({"NOTIFY_SOCKET": address})
        assert n.ready() and n.status("loading CLIPSeg\nstep 2") and n.extend_timeout(30)
        n.close()
        _settle(fs, 3)
        assert "READY=1" in fs.fields() and "STATUS=loading CLIPSeg step 2" in fs.fields()
        assert "EXTEND_TIMEOUT_USEC=30000000" in fs.fields()
    finally:
        fs.close()


def test_unreachable_socket_is_counted_not_raised(tmp_path: Path) -> None:
    n = Notifier.from_env({"NOTIFY_SOCKET": str(tmp_path / "nobody-listens.sock")})
    assert not n.ready() and not n.watchdog()
    assert n.send_errors == 2 and n.sent == 0
    n.close()


def test_blocked_event_loop_stops_the_pings_so_the_watchdog_fires(fake_systemd: FakeSystemd) -> None:
    """WatchdogSec = 0.6 s (pings every 0.3 s); a coroutine blocks the loop with time.sleep(1.2)."""
    watchdog_s = 0.6
    n = Notifier.from_env(
        {"NOTIFY_SOCKET": fake_systemd.address, "WATCHDOG_USEC": str(int(watchdog_s * 1e6))}
    )
    window: dict[str, float] = {}

    async def blocker() -> None:
        await asyncio.sleep(0.9)
        window["start"] = time.monotonic()
        time.sleep(1.2)  # the bug under test: blocking work on the event loop
        window["end"] = time.monotonic()

    async def service() -> None:
        n.start_watchdog()
        await blocker()
        await asyncio.sleep(0.9)
        await n.stop_watchdog()

    asyncio.run(service())
    n.close()
    _settle(fake_systemd, n.sent)
    pings = fake_systemd.times_of("WATCHDOG=1")
    gaps = [(a, b - a) for a, b in itertools.pairwise(pings)]
    # What systemd would do: fire when no ping arrived within WatchdogSec.
    fired = [(a, gap) for a, gap in gaps if gap > watchdog_s]
    print(
        f"\nwatchdog {watchdog_s} s, pings every {n.ping_period_s} s; loop blocked for "
        f"{window['end'] - window['start']:.2f} s; ping gaps [s]: {[round(g, 2) for _, g in gaps]}; "
        f"watchdog would fire {len(fired)} time(s)"
    )
    assert len(fired) == 1
    start, gap = fired[0]
    assert start <= window["start"] + 0.05 and gap >= 1.1  # the silence covers the blocked time
    assert sum(1 for t in pings if t < window["start"]) >= 3  # pings flowed before the block...
    assert sum(1 for t in pings if t > window["end"]) >= 2  # ...and resumed after it
