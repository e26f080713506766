"""Fixtures for the driver tests: free loopback ports, session pairs that are always closed, and a
fake session that lets tests drive the real subscriber callbacks without a transport."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest

from drivers.zenoh_session import open_session
from semnav.config.schema import ZenohConfig
from semnav.soak.procs import FAST_OPEN, endpoint, free_port

__all__ = ["FAST_OPEN", "endpoint", "free_port"]


@pytest.fixture
def zcfg() -> ZenohConfig:
    return ZenohConfig()


@pytest.fixture
def session_pair(zcfg: ZenohConfig) -> Iterator[tuple[Any, Any, int]]:
    """(listening session, connecting session, port) on loopback, scouting off; closed afterwards."""
    port = free_port()
    a = open_session(zcfg, listen=[endpoint(port)], connect=[], multicast_scouting=False, extra=FAST_OPEN)
    try:
        b = open_session(zcfg, listen=[], connect=[endpoint(port)], multicast_scouting=False, extra=FAST_OPEN)
        try:
            yield a, b, port
        finally:
            b.close()
    finally:
        a.close()


class FakePayload:
    def __init__(self, data: bytes):
        self._data = data

    def __len__(self) -> int:
        return len(self._data)

    def to_bytes(self) -> bytes:
        return self._data


class FakeSample:
    def __init__(self, data: bytes, encoding: str = "zenoh/bytes"):
        self.payload = FakePayload(data)
        self.encoding = encoding


class FakeSubscriber:
    def __init__(self, session: FakeSession, key: str):
        self._session, self.key = session, key

    def undeclare(self) -> None:
        self._session.callbacks.pop(self.key, None)


class FakeSession:
    """Just enough of zenoh.Session for ZenohSensorSource: `put` calls the subscriber synchronously."""

    def __init__(self) -> None:
        self.callbacks: dict[str, Any] = {}

    def declare_subscriber(self, key: str, callback: Any) -> FakeSubscriber:
        self.callbacks[key] = callback
        return FakeSubscriber(self, key)

    def put(self, key: str, data: bytes, encoding: str = "zenoh/bytes") -> None:
        self.callbacks[key](FakeSample(data, encoding))


@pytest.fixture
def fake_session() -> FakeSession:
    return FakeSession()
