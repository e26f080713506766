"""The reliability suite (`semnav soak`, `make reliability`): RELIABILITY.md's promises on real
processes over Zenoh on loopback (semnav.soak.suite). CI runs the short suite (30 s of floods and
fuzz, ~3 minutes with the start-ups); the 10-minute soak is `slow`.

The command-rate rows (#4: mean period within 3 %, worst under 2x, measured at the receiver) are
printed but not asserted here: on a 2-core host shared with other jobs they measure the host (a
load average of 8-11 gave a 21-22 ms mean). The 50 Hz loop's own promise is asserted under
controlled load by tests/runtime/test_faults.py; `semnav soak` itself fails on them.
"""

from __future__ import annotations

import pytest

from semnav.soak.suite import Soak, table

HOST_TIMING_ROWS = {4}


def _run(minutes: float) -> None:
    rows = Soak(minutes=minutes).run_all()  # in a temp dir, removed after (its recording is large)
    print("\n" + table(rows))
    measured = {r.n for r in rows if r.ok is not None}
    assert measured >= {1, 3, 4, 5, 6, 7, 8, 10, 11, 12, 13, 14, 15, 16}, sorted(measured)
    failed = [r for r in rows if r.ok is False and r.n not in HOST_TIMING_ROWS]
    assert not failed, "\n".join(f"#{r.n} {r.promise}: {r.figure} (bound {r.bound})" for r in failed)


def test_short_reliability_suite() -> None:
    _run(0.5)


@pytest.mark.slow
@pytest.mark.timeout(1500)
def test_ten_minute_soak() -> None:
    _run(10.0)
