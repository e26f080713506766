"""SensorSource over Zenoh: one subscriber per input key, CDR payloads decoded off the transport thread.

Data path (RELIABILITY #6, #7, #8):

    zenoh thread          count and drop an oversize payload, else copy it to bytes and store it
                          as the input's latest pending payload, notify; O(1), never blocks, never
                          calls zenoh (zenoh calls it directly: `direct_callback`)
    decoder thread        take all pending payloads, decode + validate each (ros_codec), count
                          rejections by reason, store results as the latest outbox entries, and
                          schedule ONE flush on the loop with `loop.call_soon_threadsafe`
    event loop thread     flush: `deliver(name, msg)` for every outbox entry

Each stage keeps at most one item per input, so a flood cannot grow memory: a newer payload
replaces an older one that was not decoded yet (counted as "superseded"). With
`decode_in_thread=False` the decoding happens in the loop's flush instead (deterministic tests).
"""

from __future__ import annotations

import asyncio
import contextlib
import threading
from collections.abc import Callable, Iterable
from functools import partial
from typing import Any

from drivers import topics as topic_table
from drivers.base import Deliver, SensorSource
from drivers.rejections import InputCounters
from drivers.topics import DEFAULT_LIMITS, DecodeLimits
from drivers.zenoh_session import direct_callback, sample_schema
from semnav.config.schema import ZenohConfig
from semnav.log import get_logger
from semnav.messages import MessageError

#: Inputs subscribed to unless told otherwise ("gt_classes" only in simulation, when asked).
DEFAULT_INPUTS = ("lidar", "camera", "camera_info", "odom", "goal", "gps", "gps_goal")


class ZenohSensorSource(SensorSource):
    """Subscribes to `cfg.keys.*` on an open session (which the caller owns and closes)."""

    def __init__(
        self,
        session: Any,
        cfg: ZenohConfig,
        inputs: Iterable[str] = DEFAULT_INPUTS,
        *,
        limits: DecodeLimits = DEFAULT_LIMITS,
        decode_in_thread: bool = True,
        counters: InputCounters | None = None,
    ):
        table = topic_table.inputs(cfg, limits)  # the one topic table: key, type, bounded decoder
        names = list(inputs)
        unknown = sorted(set(names) - set(table))
        if unknown:
            raise ValueError(f"unknown input(s) {unknown}; known: {sorted(table)}")
        self._streams = {n: table[n] for n in names}  # {input name: drivers.topics.Topic}
        self._session = session
        self._max_bytes = cfg.max_payload_bytes
        self._transport_max_bytes = cfg.transport_max_message_bytes
        self._decode_in_thread = decode_in_thread
        self.counters = counters or InputCounters(source="zenoh")
        self._log = get_logger("drivers.zenoh_sensors")
        self._cond = threading.Condition()
        self._pending: dict[str, tuple[bytes | MessageError, str | None]] = {}  # guarded by _cond
        self._outbox: dict[str, object] = {}  # guarded by _cond
        self._flush_scheduled = False  # guarded by _cond
        self._closed = False
        self._subscribers: list[Any] = []
        self._thread: threading.Thread | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._deliver: Deliver | None = None

    @property
    def keys(self) -> dict[str, str]:
        """{input name: zenoh key} of the subscriptions."""
        return {n: t.key for n, t in self._streams.items()}

    # ---- SensorSource --------------------------------------------------------------------------
    def start(self, loop: asyncio.AbstractEventLoop, deliver: Deliver) -> None:
        if self._loop is not None:
            raise RuntimeError("ZenohSensorSource already started")
        self._loop, self._deliver = loop, deliver
        if self._decode_in_thread:
            self._thread = threading.Thread(target=self._decode_worker, name="semnav-decode", daemon=True)
            self._thread.start()
        for name, t in self._streams.items():
            self._subscribers.append(
                self._session.declare_subscriber(t.key, direct_callback(partial(self._on_sample, name)))
            )
        self._log.info("subscribed", inputs=self.keys)

    def close(self) -> None:
        with self._cond:
            if self._closed:
                return
            self._closed = True
            self._pending.clear()
            self._outbox.clear()
            self._cond.notify_all()
        for sub in self._subscribers:
            try:
                sub.undeclare()
            except Exception as exc:  # session already closed: nothing left to undeclare
                self._log.debug("undeclare failed", error=str(exc))
        self._subscribers.clear()
        if self._thread is not None:
            self._thread.join(timeout=2.0)

    def stats(self) -> dict:
        """Counts by input (received, rejected by reason, superseded) and the size limits: a sample
        over `max_payload_bytes` is counted as oversize; one over `transport_max_message_bytes`
        never arrives (zenoh drops it)."""
        return {
            **self.counters.stats(),
            "limits": {
                "max_payload_bytes": self._max_bytes,
                "transport_max_message_bytes": self._transport_max_bytes,
            },
        }

    # ---- zenoh thread --------------------------------------------------------------------------
    def _on_sample(self, name: str, sample: Any) -> None:
        """Runs on a zenoh thread: copy, size check, hand over. Never blocks, never calls zenoh."""
        item: bytes | MessageError
        schema: str | None = None
        try:
            size = len(sample.payload)
            if size > self._max_bytes:
                # Counted here and dropped: it is not copied, and it does not supersede the valid
                # payload that may be pending (a stream of oversize samples starved the input).
                err = MessageError("oversize", f"{size} bytes over the {self._max_bytes}-byte limit")
                self.counters.rejected(name, err)
                return
            item = sample.payload.to_bytes()
            schema = sample_schema(sample)
        except Exception as exc:  # a sample we cannot even read
            item = MessageError("transport", f"unreadable sample: {exc}")
        with self._cond:
            if self._closed:
                return
            replaced = name in self._pending
            self._pending[name] = (item, schema)
            schedule = not self._decode_in_thread and not self._flush_scheduled
            if schedule:
                self._flush_scheduled = True
            self._cond.notify()
        if replaced:
            self.counters.superseded(name)
        if schedule:
            self._call_soon(self._flush)

    # ---- decoding (decoder thread, or the loop) ------------------------------------------------
    def _decode_one(self, name: str, item: bytes | MessageError, schema: str | None) -> object | None:
        """A validated message, or None after counting the rejection."""
        try:
            if isinstance(item, MessageError):
                raise item
            return self._streams[name].decode(item, schema)
        except MessageError as err:
            self.counters.rejected(name, err)
        except Exception as exc:  # a decoder bug: counted and logged, never fatal
            self._log.exception("decoder failed", input=name)
            self.counters.rejected(name, MessageError("internal", f"{type(exc).__name__}: {exc}"))
        return None

    def _decode_worker(self) -> None:
        while True:
            with self._cond:
                while not self._pending and not self._closed:
                    self._cond.wait()
                if self._closed:
                    return
                batch, self._pending = self._pending, {}
            decoded = {
                n: m
                for n, (item, schema) in batch.items()
                if (m := self._decode_one(n, item, schema)) is not None
            }
            if not decoded:
                continue
            replaced: list[str] = []
            with self._cond:
                if self._closed:
                    return
                for n, m in decoded.items():
                    if n in self._outbox:
                        replaced.append(n)
                    self._outbox[n] = m
                schedule = not self._flush_scheduled
                self._flush_scheduled = True
            for n in replaced:
                self.counters.superseded(n)
            if schedule:
                self._call_soon(self._flush)

    def _call_soon(self, fn: Callable[[], None]) -> None:
        assert self._loop is not None
        with contextlib.suppress(RuntimeError):  # the loop is closed: the runtime is shutting down
            self._loop.call_soon_threadsafe(fn)

    # ---- event loop ----------------------------------------------------------------------------
    def _flush(self) -> None:
        with self._cond:
            self._flush_scheduled = False
            if self._closed:
                return
            if self._decode_in_thread:
                out, self._outbox = self._outbox, {}
            else:
                batch, self._pending = self._pending, {}
        if not self._decode_in_thread:
            out = {
                n: m
                for n, (item, schema) in batch.items()
                if (m := self._decode_one(n, item, schema)) is not None
            }
        assert self._deliver is not None
        for name, msg in out.items():
            self.counters.received(name)
            try:
                self._deliver(name, msg)
            except Exception:
                self._log.exception("deliver failed", input=name)
