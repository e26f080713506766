"""The process helpers of the run / mock / dry-run tests: they live in `semnav.soak.procs` (the
reliability suite, `semnav soak`, uses them too)."""

from semnav.soak.procs import QUIET, get_json, semnav, start_mock, stop, wait_reply

__all__ = ["QUIET", "get_json", "semnav", "start_mock", "stop", "wait_reply"]
