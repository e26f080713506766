"""deploy/zenoh/acl.json5 with `semnav run` itself (RELIABILITY #13), not a stub runtime.

A router with the shipped ACL, the runtime as its client (user `semnav`, deploy/zenoh/client.json5),
and two clients: `viewer`'s goal (goal_pose and a semnav/goal set), prompt set and cmd_vel reach
neither the runtime nor cmd_vel's subscribers; `operator`'s do; the viewer still reads the status.
The checks are `semnav.soak.acl.acl_rows`, which the reliability suite (tests/test_soak.py, run
by CI) runs too; this test is the same check alone.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from semnav.soak.acl import acl_rows


@pytest.mark.slow  # one runtime start-up (~10-60 s on 2 loaded cores); CI runs it in tests/test_soak.py
def test_viewer_cannot_command_the_real_runtime_operator_can(tmp_path: Path) -> None:
    rows = acl_rows(tmp_path)
    for r in rows:
        print(f"{r[1]}: {r[2]} -> {'pass' if r[4] else 'FAIL'}")
    assert [r[4] for r in rows] == [True, True], rows
