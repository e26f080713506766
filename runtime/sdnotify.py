"""systemd notifications (sd_notify(3)) over a stdlib datagram socket: READY, WATCHDOG, STOPPING.

Under `Type=notify` systemd passes `$NOTIFY_SOCKET` (a path, or `@name` for the abstract namespace)
and, with `WatchdogSec=`, `$WATCHDOG_USEC` (and `$WATCHDOG_PID`). The service says READY=1 once its
tasks run, pings WATCHDOG=1 at half the watchdog interval, and says STOPPING=1 when it begins to
stop. The pings are sent by an asyncio task (`watchdog_loop`) on the runtime's event loop: a loop
that blocks (a stuck callback, a heavy compute that slipped onto the loop) stops the pings, systemd
sees no ping within WatchdogSec and restarts the service (RELIABILITY #10, sd_watchdog_enabled(3)).

Outside systemd (no `$NOTIFY_SOCKET`) every method is a no-op, so `semnav run` behaves the same on
a laptop terminal. Send errors are logged once and counted, never raised: a notification must
never take the runtime down.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import socket
from collections.abc import Mapping

from runtime.clock import Clock, WallClock
from semnav.log import get_logger


class Notifier:
    def __init__(
        self,
        address: str | bytes | None,
        watchdog_interval_s: float | None = None,
        clock: Clock | None = None,
    ):
        """`address`: the NOTIFY_SOCKET value (a path or '@abstract'); None disables everything."""
        self.address = _socket_address(address) if address else None
        self.watchdog_interval_s = (
            watchdog_interval_s if watchdog_interval_s and watchdog_interval_s > 0 else None
        )
        self.clock: Clock = clock or WallClock()
        self.sent = 0
        self.send_errors = 0
        self.watchdog_pings = 0
        self.log = get_logger("sdnotify")
        self._sock: socket.socket | None = None
        self._task: asyncio.Task[None] | None = None

    @classmethod
    def from_env(
        cls, environ: Mapping[str, str] | None = None, clock: Clock | None = None, unset: bool = False
    ) -> Notifier:
        """From $NOTIFY_SOCKET, $WATCHDOG_USEC and $WATCHDOG_PID (the watchdog is ours only if the
        PID is unset or ours). `unset=True` removes them from os.environ so that child processes do
        not notify in our name."""
        env = os.environ if environ is None else environ
        address = env.get("NOTIFY_SOCKET") or None
        interval_s = None
        usec = env.get("WATCHDOG_USEC")
        pid = env.get("WATCHDOG_PID")
        if usec and (not pid or pid.strip() == str(os.getpid())):
            with contextlib.suppress(ValueError):
                interval_s = int(usec) / 1e6
        if unset and environ is None:
            for key in ("NOTIFY_SOCKET", "WATCHDOG_USEC", "WATCHDOG_PID"):
                os.environ.pop(key, None)
        return cls(address, interval_s, clock)

    @property
    def enabled(self) -> bool:
        return self.address is not None

    @property
    def ping_period_s(self) -> float | None:
        """Half the watchdog interval, as sd_watchdog_enabled(3) recommends."""
        return None if self.watchdog_interval_s is None else self.watchdog_interval_s / 2.0

    # ---- notifications ------------------------------------------------------------------------
    def notify(self, *fields: str) -> bool:
        """Send `KEY=VALUE` fields in one datagram. False when disabled or when sending failed."""
        if self.address is None or not fields:
            return False
        payload = "\n".join(fields).encode()
        try:
            if self._sock is None:
                self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
                self._sock.setblocking(False)  # a full socket buffer must not block the loop
            self._sock.sendto(payload, self.address)
        except OSError as exc:
            if self.send_errors == 0:
                self.log.warning("sd_notify failed", address=repr(self.address), error=repr(exc))
            self.send_errors += 1
            return False
        self.sent += 1
        return True

    def ready(self, status: str | None = None) -> bool:
        fields = ["READY=1", f"MAINPID={os.getpid()}"]
        if status:
            fields.append(f"STATUS={_one_line(status)}")
        return self.notify(*fields)

    def stopping(self, status: str | None = None) -> bool:
        fields = ["STOPPING=1"]
        if status:
            fields.append(f"STATUS={_one_line(status)}")
        return self.notify(*fields)

    def status(self, text: str) -> bool:
        return self.notify(f"STATUS={_one_line(text)}")

    def watchdog(self) -> bool:
        ok = self.notify("WATCHDOG=1")
        self.watchdog_pings += int(ok)
        return ok

    def extend_timeout(self, seconds: float) -> bool:
        """Ask for more start-up (or stop) time, e.g. while a model loads (EXTEND_TIMEOUT_USEC)."""
        return self.notify(f"EXTEND_TIMEOUT_USEC={int(seconds * 1e6)}")

    # ---- the watchdog on the event loop ---------------------------------------------------------
    async def watchdog_loop(self) -> None:
        """Ping WATCHDOG=1 every half interval, on monotonic deadlines, until cancelled.

        It runs on the event loop on purpose: if the loop blocks, the pings stop. After a stall the
        next deadline is the next one still ahead (no burst of catch-up pings). Returns at once when
        there is no watchdog.
        """
        period = self.ping_period_s
        if not self.enabled or period is None:
            return
        deadline = self.clock.now()
        while True:
            self.watchdog()
            now = self.clock.now()
            deadline += period
            if deadline <= now:  # the loop was blocked past a deadline: skip the missed ones
                deadline = now + period
            await self.clock.sleep_until(deadline)

    def start_watchdog(self) -> asyncio.Task[None] | None:
        """Start `watchdog_loop` as a task on the running loop (None when there is no watchdog)."""
        if self._task is None and self.enabled and self.ping_period_s is not None:
            self._task = asyncio.get_running_loop().create_task(self.watchdog_loop(), name="sd-watchdog")
        return self._task

    async def stop_watchdog(self) -> None:
        task, self._task = self._task, None
        if task is not None:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None


def _socket_address(value: str | bytes) -> str | bytes:
    """'@name' is the abstract namespace (a leading NUL byte); anything else is a path."""
    if isinstance(value, bytes):
        return value
    if value.startswith("@"):
        return b"\0" + value[1:].encode()
    return value


def _one_line(text: str) -> str:
    return " ".join(str(text).split())
