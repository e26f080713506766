"""CommandSink over Zenoh: geometry_msgs/Twist on `cmd_vel`, real-time priority, express.

`send` runs on the event loop at the planner rate: one CDR encode (~tens of us) and a non-blocking
put (congestion control DROP: a late command is worth less than the next one). A command that is
not finite never leaves: a zero is sent in its place and counted (RELIABILITY #6). `close` sends a
zero first (RELIABILITY #15).
"""

from __future__ import annotations

import threading
from typing import Any

import zenoh

from drivers.base import CommandSink
from drivers.ros_codec import TWIST, encode_twist
from drivers.zenoh_session import cdr_encoding, key
from semnav.config.schema import ZenohConfig
from semnav.log import get_logger
from semnav.messages import MessageError, VelocityCommand

ZERO = VelocityCommand(0.0, 0.0, reason="zero")


class ZenohCommandSink(CommandSink):
    def __init__(self, session: Any, cfg: ZenohConfig):
        self.key = key(cfg.keys, cfg.keys.cmd_vel)
        self._pub = session.declare_publisher(
            self.key,
            encoding=cdr_encoding(TWIST),
            priority=zenoh.Priority.REAL_TIME,
            express=True,
            congestion_control=zenoh.CongestionControl.DROP,
        )
        self._zero = encode_twist(ZERO)
        self._lock = threading.Lock()  # close() may come from a signal handler's thread
        self._closed = False
        self.sent = 0
        self.refused = 0  # non-finite commands replaced by zero
        self.errors = 0  # puts that failed (session gone)
        self._log = get_logger("drivers.zenoh_command", key=self.key)

    def send(self, cmd: VelocityCommand) -> None:
        try:
            payload = encode_twist(cmd)
        except MessageError as err:
            self.refused += 1
            if self.refused == 1 or self.refused % 100 == 0:
                self._log.error("non-finite command replaced by zero", detail=str(err), refused=self.refused)
            payload = self._zero
        with self._lock:
            if self._closed:
                return
            self._put(payload)

    def _put(self, payload: bytes) -> bool:
        try:
            self._pub.put(payload)
        except Exception as exc:
            self.errors += 1
            if self.errors == 1:
                self._log.error("cmd_vel put failed", error=str(exc))
            return False
        self.sent += 1
        return True

    def close(self) -> None:
        with self._lock:
            if self._closed:
                return
            zero_sent = self._put(self._zero)
            self._closed = True
            try:
                self._pub.undeclare()
            except Exception as exc:
                self._log.debug("undeclare failed", error=str(exc))
        self._log.info("command sink closed", zero_sent=zero_sent, sent=self.sent, refused=self.refused)

    def stats(self) -> dict:
        return {"sent": self.sent, "refused": self.refused, "errors": self.errors}
