"""Shared fixtures."""

from __future__ import annotations

import pytest

from runtime.clock import SimClock


class FakeClock(SimClock):
    """A clock the test moves by hand."""

    def tick(self, dt: float) -> None:
        self.advance_to(self.now() + dt)


@pytest.fixture
def fake_clock() -> FakeClock:
    return FakeClock()
