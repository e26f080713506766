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


def test_overrun_skips_instead_of_bursting(fake_clock):
    log = ListLog()
    rk = RateKeeper("planner", 50.0, log=log)
    rk.start(0.0)
    rk.step_started(0.0)
    fake_clock.advance_to(0.075)  # a 75 ms step: deadlines at 20, 40 and 60 ms are missed
    nxt = rk.step_finished(fake_clock.now())
    assert nxt == pytest.approx(0.08)  # next boundary ahead, not 0.02
    assert rk.overruns == 1 and rk.skipped == 3
    # the next step starts on time relative to the new deadline: no burst of catch-up steps
    fake_clock.advance_to(nxt)
    assert rk.step_started(fake_clock.now()) == pytest.approx(0.0)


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
