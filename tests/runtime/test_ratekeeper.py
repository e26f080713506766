import pytest

from runtime.ratekeeper import RateKeeper


class ListLog:
    def __init__(self):
        self.warnings = []

    def warning(self, event, **kw):
        self.warnings.append((event, kw))


def test_on_time_steps_have_no_lag(fake_clock):
    rk = RateKeeper("planner", 50.0)
    rk.start(fake_clock.now())
    for _ in range(10):
        fake_clock.advance_to(rk.next_deadline)
        assert rk.step_started(fake_clock.now()) == 0.0
        fake_clock.tick(0.005)
        rk.step_finished(fake_clock.now())
    assert rk.steps == 10 and rk.overruns == 0 and rk.skipped == 0
    assert rk.next_deadline == pytest.approx(0.2)


def test_overrun_starts_the_next_step_at_once_without_a_burst(fake_clock):
    log = ListLog()
    rk = RateKeeper("planner", 50.0, log=log)
    rk.start(0.0)
    rk.step_started(0.0)
    fake_clock.advance_to(0.075)  # a 75 ms step: the deadlines at 20, 40 and 60 ms pass during it
    nxt = rk.step_finished(fake_clock.now())
    assert nxt == pytest.approx(0.075)  # at once: no wait for the 80 ms boundary, no catch-up run
    # 20 and 40 ms dropped; the step starting now stands for 60 ms's
    assert rk.overruns == 1 and rk.skipped == 2
    assert rk.step_started(fake_clock.now()) == pytest.approx(0.0)  # not late: its deadline is now
    fake_clock.tick(0.005)
    # the grid is re-anchored at the overrun's end: one period later, not at the old 80 ms point
    assert rk.step_finished(fake_clock.now()) == pytest.approx(0.095)


def test_a_task_that_keeps_up_stays_phase_locked(fake_clock):
    rk = RateKeeper("planner", 50.0)
    rk.start(0.0)
    starts = []
    for k in range(200):
        fake_clock.advance_to(rk.next_deadline)
        starts.append(rk.step_started(fake_clock.now()) or fake_clock.now())
        fake_clock.tick(0.019 if k % 7 else 0.0199)  # always inside the 20 ms period
        rk.step_finished(fake_clock.now())
    assert starts == [0.02 * k for k in range(200)]  # origin + k period exactly, no drift
    assert rk.overruns == rk.skipped == 0 and rk.keeps_rate() is True


@pytest.mark.parametrize("periods", [1.2, 1.5, 2.5])
def test_a_step_longer_than_the_period_runs_as_fast_as_it_can(fake_clock, periods):
    """A step of d > period: one step every d (rate 1 / d), not every ceil(d / period) periods."""
    log = ListLog()
    rk = RateKeeper("seg", 2.5, log=log)
    rk.start(0.0)
    for _ in range(60):
        fake_clock.advance_to(rk.next_deadline)
        rk.step_started(fake_clock.now())
        fake_clock.tick(periods * rk.period_s)
        rk.step_finished(fake_clock.now())
    assert rk.achieved_hz() == pytest.approx(2.5 / periods, rel=1e-6)  # 2.08 Hz at 1.2, not 1.25
    st = rk.stats()
    assert st["rate_hz"] == 2.5 and st["keeps_rate"] is False
    assert st["max_hz"] == pytest.approx(2.5 / periods, abs=1e-3)
    assert st["step_ms_p50"] == pytest.approx(400.0 * periods)
    assert rk.overruns == 60 and rk.late_steps == 0  # slow, but every step started when asked


def test_falling_behind_and_catching_up_are_logged_once_each(fake_clock):
    events = []

    class Log:
        def warning(self, event, **kw):
            events.append(("warning", event, kw))

        def info(self, event, **kw):
            events.append(("info", event, kw))

    rk = RateKeeper("seg", 2.5, log=Log())
    rk.start(0.0)
    for d in [0.5] * 10 + [0.1] * 30:
        fake_clock.advance_to(rk.next_deadline)
        rk.step_started(fake_clock.now())
        fake_clock.tick(d)
        rk.step_finished(fake_clock.now())
    assert [(lvl, e.split(";")[0]) for lvl, e, _ in events] == [
        ("warning", "task slower than its configured rate"),
        ("info", "task keeps its configured rate again"),
    ]
    assert events[0][2] == {"configured_hz": 2.5, "max_hz": 2.0, "step_ms_p50": 500.0}


def test_lateness_is_counted_and_warned_once_per_window(fake_clock):
    log = ListLog()
    rk = RateKeeper("seg", 10.0, log=log, lag_warn_fraction=0.5, warn_every_s=5.0)
    rk.start(0.0)
    for i in range(5):
        deadline = rk.next_deadline
        start = deadline + 0.07  # 70 ms late against a 100 ms period
        lateness = rk.step_started(start)
        assert lateness == pytest.approx(0.07)
        rk.step_finished(start + 0.001)
        assert rk.steps == i + 1
    assert rk.late_steps == 5
    assert rk.max_lateness_s == pytest.approx(0.07)
    assert len(log.warnings) == 1 and log.warnings[0][0] == "task late"


def test_invalid_rate_rejected():
    with pytest.raises(ValueError, match="must be > 0"):
        RateKeeper("x", 0.0)


def test_period_statistics(fake_clock):
    rk = RateKeeper("p", 50.0)
    rk.start(0.0)
    for k in range(101):
        t = k * 0.02 + (0.004 if k == 10 else 0.0)
        rk.step_started(t)
        rk.step_finished(t + 0.001)
    st = rk.period_stats_ms()
    assert st["mean_period_ms"] == pytest.approx(20.0, abs=1e-6)
    assert st["period_max_ms"] == pytest.approx(24.0)
    assert rk.achieved_hz() == pytest.approx(50.0, rel=1e-6)
