"""The reliability suite (`semnav soak`, `make reliability`): RELIABILITY.md's promises on real
processes over Zenoh on loopback (semnav.soak.suite). CI runs the short suite (30 s of floods and
fuzz, ~3 minutes with the start-ups); the 10-minute soak is `slow`.

The command-rate rows (#4: mean period within 3 %, worst under 2x, measured at the receiver) are
printed but not asserted here: on a 2-core host shared with other jobs they measure the host (a
load average of 8-11 gave a 21-22 ms mean). The 50 Hz loop's own promise is asserted under
controlled load by tests/runtime/test_faults.py; `semnav soak` itself fails on them. The stop
bounds get 1 s more than the suite's own here, and memory's levelling off is judged only in soaks of
2 minutes or more (the slow 10-minute one): 30 s of floods on a loaded host is a handful of clouds.
"""

from __future__ import annotations

import pytest

from semnav.soak.suite import Soak, table

HOST_TIMING_ROWS = {4}


def _run(minutes: float, slack_s: float = 0.15) -> None:
    rows = Soak(
        minutes=minutes, slack_s=slack_s
    ).run_all()  # in a temp dir, removed after (its recording is large)
    print("\n" + table(rows))
    measured = {r.n for r in rows if r.ok is not None}
    assert measured >= {1, 3, 4, 5, 6, 7, 8, 10, 11, 12, 13, 14, 15, 16}, sorted(measured)
    failed = [r for r in rows if r.ok is False and r.n not in HOST_TIMING_ROWS]
    assert not failed, "\n".join(f"#{r.n} {r.promise}: {r.figure} (bound {r.bound})" for r in failed)


def test_short_reliability_suite() -> None:
    # The stop bounds get 1 s more for delivery on a loaded CI host (the suite's own: 0.15 s); the
    # same stops are timed on the simulated clock by tests/runtime/test_faults.py.
    _run(0.5, slack_s=1.0)


@pytest.mark.slow
@pytest.mark.timeout(1500)
def test_ten_minute_soak() -> None:
    _run(10.0)
