"""The recorder: ROS 2 CDR messages into MCAP files (ros2 profile), off the event loop.

`Recorder.write(topic, ros_type, cdr_bytes, log_time_ns)` is what a runtime task or a transport
callback calls. It only appends to a bounded queue and returns: the bytes are written to disk by one
writer thread. The alternative, writing synchronously in small chunks, would put zstd compression and
file writes of LiDAR clouds and camera frames (about 1 MB each, 10 Hz) on the event loop that also
runs the 50 Hz planner (RELIABILITY #4). A full queue drops the new message and counts it, it never
blocks the caller and never grows memory (RELIABILITY #8): `queue_max_bytes` bounds the messages
queued and those the writer thread has taken but not yet written, together. With `max_lag_s` (the
runtime: `chunk_max_s`) a message that waited longer than that for the writer is dropped and
counted ("dropped_late"), so the file never falls seconds behind when the writer cannot keep up
(a LiDAR flood: 64 MiB of 3.1 MB clouds waited 5 s, all lost to a SIGKILL; issue 21).

Durability (RELIABILITY #12). The writer thread finishes the open chunk (mcap's `Writer.flush`)
once its oldest message was handed to `write` `chunk_max_s` ago, or when it outgrows
`chunk_size_bytes`. A finished chunk is in the kernel's page cache, so a SIGKILL loses only the
messages of the open chunk and the queue: at most about `chunk_max_s`. `semnav recording salvage`
turns such a file into an indexed one. Files rotate every `rotate_s`, and each finished file is
fsync'ed. `close()` (the runtime's shutdown hook on SIGTERM/SIGINT) drains the queue and finishes
the file: summary, indexes and footer.

File names. By default `<prefix>_<UTC stamp>_<index>.mcap` in `directory`. With `file_name`
(`semnav run --record run.mcap`) the first file is exactly that name, created and given its MCAP
header when the recorder starts, so it exists, under the name the user gave, from the start and
after a crash (salvage it with `semnav recording salvage`; the next `--record` to the same name
does it first: `semnav.recording.salvage.set_aside`). Any later file (rotation) is named
`<stem>_<UTC stamp>_<index>.mcap` beside it.

The CDR bytes are written exactly as received; the schema of each ROS type is generated once by
rosbags' typestore (`semnav.recording.schemas`).
"""

from __future__ import annotations

import asyncio
import os
import threading
import time
from collections import Counter, deque
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, Literal, Protocol

from mcap.writer import CompressionType, Writer

from semnav.log import get_logger
from semnav.msgs import typestore as default_typestore
from semnav.recording.schemas import Ros2Schema, UnknownTypeError, ros2_schema

PROFILE = "ros2"
LIBRARY = "semnav-recorder"
MESSAGE_ENCODING = "cdr"

Compression = Literal["zstd", "lz4", "none"]
_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}

_MIN_WAIT_S = 0.005  # shortest real wait of the writer thread (no busy loop under a SimClock)


class Clock(Protocol):
    """What the recorder reads of a clock: `runtime.clock.WallClock` and `SimClock` are ones (the
    recording library sits below the runtime and imports nothing of it)."""

    def now(self) -> float:
        """Monotonic time [s]: chunk ages."""
        ...

    def wall(self) -> float:
        """Epoch time [s]: file names."""
        ...


class SystemClock:
    """The default: time.monotonic and time.time, as `runtime.clock.WallClock`."""

    def now(self) -> float:
        return time.monotonic()

    def wall(self) -> float:
        return time.time()


@dataclass(frozen=True, slots=True)
class _Item:
    topic: str
    schema: Ros2Schema
    data: bytes
    log_time_ns: int
    publish_time_ns: int
    enqueued_s: float  # clock.now() when write() accepted it [s]


#: The writer thread syncs the file to disk every this many bytes. Without it the kernel held up to
#: ~30 s of writes (its dirty expiry): 500 MB under LiDAR floods, and the fsync that finishes the
#: file on SIGTERM took 1.4 s of the 2 s stop budget (RELIABILITY #15, issue 21).
SYNC_EVERY_BYTES = 16 * 1024 * 1024


class _OpenFile:
    """One MCAP file being written, with its schema and channel ids."""

    def __init__(self, path: Path, chunk_size_bytes: int, compression: Compression, opened_s: float):
        self.path = path
        self.stream: IO[bytes] = open(path, "xb")  # noqa: SIM115 - closed in finish()
        self.writer = Writer(
            self.stream,
            chunk_size=chunk_size_bytes,
            compression=_COMPRESSION[compression],
        )
        self.writer.start(profile=PROFILE, library=LIBRARY)
        self.opened_s = opened_s
        self.schema_ids: dict[str, int] = {}
        self.channel_ids: dict[tuple[str, str], int] = {}
        self.sequence: Counter[int] = Counter()  # per channel, so a reader can spot gaps
        self.messages = 0
        self.synced_bytes = 0  # file position of the last fdatasync

    def sync_behind(self, every_bytes: int) -> bool:
        """fdatasync once `every_bytes` more were written (the writer thread): the final fsync in
        `finish()` then has little left to write."""
        pos = self.stream.tell()
        if pos - self.synced_bytes < every_bytes:
            return False
        self.stream.flush()
        os.fdatasync(self.stream.fileno())
        self.synced_bytes = pos
        return True

    def channel(self, topic: str, schema: Ros2Schema) -> int:
        key = (topic, schema.name)
        cid = self.channel_ids.get(key)
        if cid is None:
            sid = self.schema_ids.get(schema.name)
            if sid is None:
                sid = self.writer.register_schema(schema.name, schema.encoding, schema.data)
                self.schema_ids[schema.name] = sid
            cid = self.writer.register_channel(topic, MESSAGE_ENCODING, sid, metadata={})
            self.channel_ids[key] = cid
        return cid

    def finish(self) -> None:
        self.writer.finish()
        self.stream.flush()
        os.fsync(self.stream.fileno())
        self.stream.close()


class Recorder:
    """Records ROS 2 CDR messages into rotating MCAP files under `directory`.

    Use as `with Recorder(...) as rec:` or call `start()` and `close()`. Thread-safe: `write` may be
    called from the event loop and from transport threads alike.
    """

    def __init__(
        self,
        directory: str | os.PathLike[str],
        chunk_size_bytes: int = 256 * 1024,
        chunk_max_s: float = 0.5,
        rotate_s: float = 300.0,
        clock: Clock | None = None,
        *,
        typestore: Any = None,
        compression: Compression = "zstd",
        queue_max_bytes: int = 64 * 1024 * 1024,
        prefix: str = "semnav",
        metadata: Mapping[str, str] | None = None,
        file_name: str | None = None,
        max_lag_s: float | None = None,
    ):
        if chunk_size_bytes <= 0:
            raise ValueError(f"chunk_size_bytes must be > 0 (got {chunk_size_bytes})")
        if not chunk_max_s > 0:
            raise ValueError(f"chunk_max_s must be > 0 (got {chunk_max_s})")
        if not rotate_s > 0:
            raise ValueError(f"rotate_s must be > 0 (got {rotate_s})")
        if compression not in _COMPRESSION:
            raise ValueError(f"compression must be one of {sorted(_COMPRESSION)} (got {compression!r})")
        if queue_max_bytes <= 0:
            raise ValueError(f"queue_max_bytes must be > 0 (got {queue_max_bytes})")
        if max_lag_s is not None and not max_lag_s > 0:
            raise ValueError(f"max_lag_s must be > 0 (got {max_lag_s})")
        self.directory = Path(directory)
        self.chunk_size_bytes = int(chunk_size_bytes)
        self.chunk_max_s = float(chunk_max_s)
        self.rotate_s = float(rotate_s)
        self.clock: Clock = clock or SystemClock()
        self.typestore = typestore if typestore is not None else default_typestore()
        self.compression: Compression = compression
        self.queue_max_bytes = int(queue_max_bytes)
        # A message that waited longer than this for the writer thread is dropped, not written
        # (counted "dropped_late"); None: every accepted message is written (simulated clocks).
        self.max_lag_s = None if max_lag_s is None else float(max_lag_s)
        self.prefix = prefix
        if file_name is not None and (not file_name.endswith(".mcap") or Path(file_name).name != file_name):
            raise ValueError(f"file_name must be a bare name ending in .mcap (got {file_name!r})")
        self.file_name = file_name  # the first file's exact name; None: stamped names only
        self.metadata = {str(k): str(v) for k, v in (metadata or {}).items()}
        self.log = get_logger("recorder")

        self._cond = threading.Condition()
        self._queue: deque[_Item] = deque()
        self._queue_bytes = 0
        self._closing = False
        self._thread: threading.Thread | None = None
        self._schemas: dict[str, Ros2Schema] = {}
        self._schemas_lock = threading.Lock()

        self._file: _OpenFile | None = None
        self._file_index = 0
        self._unflushed_since_s: float | None = None  # enqueue time of the oldest message not on disk

        # Counters (read by status(); written under _cond or by the writer thread only).
        self.accepted = 0
        self.written = 0
        self.bytes_written = 0
        self.dropped_full: Counter[str] = Counter()
        self.dropped_late: Counter[str] = Counter()
        self.rejected: Counter[str] = Counter()
        self.write_errors = 0
        self.failed: str | None = None
        self.files: list[Path] = []

    @classmethod
    def from_config(cls, cfg: Any, clock: Clock | None = None, **kwargs: Any) -> Recorder:
        """From a `RecordingConfig` (semnav.config.schema); extra keyword arguments pass through."""
        return cls(
            cfg.directory,
            chunk_size_bytes=cfg.chunk_size_bytes,
            chunk_max_s=cfg.chunk_max_s,
            rotate_s=cfg.rotate_s,
            clock=clock,
            **{"compression": cfg.compression, "queue_max_bytes": cfg.queue_max_bytes, **kwargs},
        )

    # ---- lifecycle -------------------------------------------------------------------------------
    def start(self) -> Recorder:
        if self._thread is not None:
            return self
        self.directory.mkdir(parents=True, exist_ok=True)
        if self.file_name is not None and self._file is None:
            # The named file exists, header on disk, when start() returns (before the writer
            # thread runs, which alone touches the file afterwards).
            try:
                self._open_file(self.clock.now())
            except Exception as exc:  # as in the writer thread: stop recording, never the runtime
                self.failed = repr(exc)
                self.write_errors += 1
                self.log.error("recording failed; no more messages are recorded", error=repr(exc))
        self._thread = threading.Thread(target=self._run, name="semnav-recorder", daemon=True)
        self._thread.start()
        self.log.info("recording", directory=str(self.directory), chunk_max_s=self.chunk_max_s)
        return self

    def __enter__(self) -> Recorder:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self, timeout_s: float = 5.0) -> bool:
        """Write what is queued and finish the file (summary, indexes, footer). Idempotent.

        Returns False if the writer thread did not finish within `timeout_s`.
        """
        with self._cond:
            self._closing = True
            self._cond.notify_all()
        thread = self._thread
        if thread is None:
            return True
        thread.join(timeout_s)
        if thread.is_alive():
            self.log.error("recorder did not finish in time", timeout_s=timeout_s, queued=len(self._queue))
            return False
        return True

    async def aclose(self, timeout_s: float = 5.0) -> bool:
        """`close()` from the event loop without blocking it (a shutdown hook)."""
        return await asyncio.to_thread(self.close, timeout_s)

    # ---- the caller's side -----------------------------------------------------------------------
    def write(
        self,
        topic: str,
        ros_type: str,
        cdr_bytes: bytes | bytearray | memoryview,
        log_time_ns: int,
        publish_time_ns: int | None = None,
    ) -> bool:
        """Queue one message. Never blocks on I/O; returns False (and counts why) if not accepted.

        `topic` is the ROS 2 topic; a Zenoh key without its leading slash gets one
        (zenoh-bridge-ros2dds maps `/cmd_vel` to the key `cmd_vel`). `ros_type` is `pkg/msg/Type`.
        `log_time_ns` is the receive time [ns since epoch]; `publish_time_ns` defaults to it.
        """
        if not isinstance(topic, str) or not topic.strip("/"):
            self._reject("bad_topic", topic)
            return False
        if not topic.startswith("/"):
            topic = "/" + topic
        schema = self._schema(ros_type)
        if schema is None:
            self._reject("unknown_type", ros_type)
            return False
        if not isinstance(cdr_bytes, bytes | bytearray | memoryview):
            self._reject("bad_payload", topic)
            return False
        if isinstance(log_time_ns, bool) or not isinstance(log_time_ns, int) or log_time_ns < 0:
            self._reject("bad_time", topic)
            return False
        data = bytes(cdr_bytes)  # no copy for bytes; a transport's buffer may be reused otherwise
        pub = log_time_ns if publish_time_ns is None else int(publish_time_ns)
        item = _Item(topic, schema, data, log_time_ns, pub, self.clock.now())
        with self._cond:
            if self._closing or self._thread is None or self.failed is not None:
                self.rejected["not_recording"] += 1
                return False
            if self._queue_bytes + len(data) > self.queue_max_bytes:
                self.dropped_full[topic] += 1
                return False
            self._queue.append(item)
            self._queue_bytes += len(data)
            self.accepted += 1
            self._cond.notify()
        return True

    def status(self) -> dict[str, Any]:
        return {
            "accepted": self.accepted,
            "written": self.written,
            "bytes_written": self.bytes_written,
            "queued": len(self._queue),
            "queued_bytes": self._queue_bytes,
            "dropped_full": dict(self.dropped_full),
            "dropped_late": dict(self.dropped_late),
            "rejected": dict(self.rejected),
            "write_errors": self.write_errors,
            "failed": self.failed,
            "file": str(self._file.path) if self._file else None,
            "files": len(self.files),
        }

    def _schema(self, ros_type: str) -> Ros2Schema | None:
        schema = self._schemas.get(ros_type)
        if schema is None:
            try:
                schema = ros2_schema(self.typestore, ros_type)
            except UnknownTypeError:
                return None
            with self._schemas_lock:
                self._schemas[ros_type] = schema
        return schema

    def _reject(self, reason: str, what: object) -> None:
        if self.rejected[reason] == 0:
            self.log.warning("message not recorded", reason=reason, what=repr(what)[:80])
        self.rejected[reason] += 1

    # ---- the writer thread -----------------------------------------------------------------------
    def _run(self) -> None:
        if self.failed:
            return  # the named file could not be opened in start()
        try:
            if self.file_name is not None and self._file is None:
                self._open_file(self.clock.now())  # the named file exists from the start
            while True:
                with self._cond:
                    while not self._queue and not self._closing:
                        timeout = self._flush_wait_s()
                        if timeout is not None and timeout <= 0:
                            break
                        self._cond.wait(timeout)
                    batch, self._queue = self._queue, deque()
                    closing = self._closing
                # The batch's bytes stay counted in `_queue_bytes` until each message is written:
                # zeroing the count when the batch was taken let a flood queue another
                # `queue_max_bytes` while the writer held the first, twice the bound (issue 21).
                while batch:
                    item = batch.popleft()
                    try:
                        if self._late(item):
                            self.dropped_late[item.topic] += 1
                        else:
                            self._write_item(item)
                            if self._file is not None:
                                self._file.sync_behind(SYNC_EVERY_BYTES)
                    finally:
                        with self._cond:
                            self._queue_bytes -= len(item.data)
                    del item
                if self._file is not None and self._flush_due():
                    self._file.writer.flush()
                    self._file.stream.flush()  # the finished chunk to the kernel, not a user buffer
                    self._unflushed_since_s = None
                if closing:
                    with self._cond:
                        if self._queue:
                            continue
                    break
        except Exception as exc:  # disk full, permission lost: stop recording, never the runtime
            self.failed = repr(exc)
            self.write_errors += 1
            self.log.error("recording failed; no more messages are recorded", error=repr(exc), exc_info=True)
        finally:
            self._finish_file()

    def _flush_wait_s(self) -> float | None:
        """Real seconds to wait before the open chunk is due, None if nothing is unflushed."""
        if self._unflushed_since_s is None:
            return None
        remaining = self._unflushed_since_s + self.chunk_max_s - self.clock.now()
        return remaining if remaining <= 0 else max(_MIN_WAIT_S, min(remaining, self.chunk_max_s))

    def _late(self, item: _Item) -> bool:
        return self.max_lag_s is not None and self.clock.now() - item.enqueued_s > self.max_lag_s

    def _flush_due(self) -> bool:
        since = self._unflushed_since_s
        return since is not None and self.clock.now() - since >= self.chunk_max_s

    def _write_item(self, item: _Item) -> None:
        # Rotation goes by the time write() accepted the message, so file boundaries do not depend
        # on how late the writer thread runs.
        if self._file is not None and item.enqueued_s - self._file.opened_s >= self.rotate_s:
            self._finish_file()
        if self._file is None:
            self._open_file(item.enqueued_s)
        f = self._file
        assert f is not None
        cid = f.channel(item.topic, item.schema)
        f.writer.add_message(
            channel_id=cid,
            log_time=item.log_time_ns,
            data=item.data,
            publish_time=item.publish_time_ns,
            sequence=f.sequence[cid] & 0xFFFFFFFF,
        )
        f.sequence[cid] += 1
        f.messages += 1
        self.written += 1
        self.bytes_written += len(item.data)
        if self._unflushed_since_s is None or item.enqueued_s < self._unflushed_since_s:
            self._unflushed_since_s = item.enqueued_s
        # mcap finishes the chunk itself when it outgrows chunk_size; the time bound is ours.

    def _open_file(self, now: float) -> None:
        stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime(self.clock.wall()))
        if self.file_name is not None and not self.files:
            path = self.directory / self.file_name  # open() "xb": never over an existing file
        else:
            while True:
                path = self.directory / f"{self.prefix}_{stamp}_{self._file_index:04d}.mcap"
                self._file_index += 1
                if not path.exists():
                    break
        self._file = _OpenFile(path, self.chunk_size_bytes, self.compression, now)
        if self.metadata:
            self._file.writer.add_metadata("semnav", self.metadata)
        self._file.stream.flush()  # the header is on disk: a reader sees an MCAP file at once
        self.files.append(path)
        self.log.info("recording file opened", path=str(path))

    def _finish_file(self) -> None:
        f, self._file = self._file, None
        self._unflushed_since_s = None
        if f is None:
            return
        try:
            f.finish()
            self.log.info("recording file finished", path=str(f.path), messages=f.messages)
        except Exception as exc:
            self.write_errors += 1
            self.log.error("could not finish recording file", path=str(f.path), error=repr(exc))
