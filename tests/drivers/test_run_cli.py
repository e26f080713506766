"""`semnav run` against `semnav mock`, two processes on loopback, driven with zenoh-cli: status, a
prompt change (and a refused one), a goal, cmd_vel; then SIGTERM: a zero command and a clean exit."""

from __future__ import annotations

import base64
import json
import subprocess
import threading
import time

import pytest

from drivers import ros_codec as rc
from drivers.zenoh_session import open_session
from semnav.config.schema import ZenohConfig
from tests.drivers.conftest import FAST_OPEN, endpoint, free_port
from tests.drivers.procs import QUIET, semnav, start_mock, stop, wait_reply
from tests.drivers.test_zenoh_control import ZENOH_CLI, _cli


@pytest.fixture
def live():
    """(mock, run, runtime port): the runtime with the arc generator, connected to the mock."""
    mock_port, rt_port = free_port(), free_port()
    mock = start_mock(mock_port, "short")
    run = semnav(
        "run",
        "--connect",
        endpoint(mock_port),
        "--listen",
        endpoint(rt_port),
        "--set",
        "generator.kind=arcs",
        "--duration",
        "120",
        *QUIET,
    )
    try:
        yield mock, run, rt_port
    finally:
        stop(run)
        stop(mock)


@pytest.mark.slow  # two process start-ups and six zenoh-cli runs: ~30-60 s on 2 loaded cores
def test_zenoh_cli_against_semnav_run_and_a_clean_stop(live):
    assert ZENOH_CLI, "zenoh-cli (dev dependency) is not installed"
    mock, run, port = live
    cfg = ZenohConfig()
    twists: list[bytes] = []
    with open_session(
        cfg, listen=[], connect=[endpoint(port)], multicast_scouting=False, extra=FAST_OPEN
    ) as s:
        sub = s.declare_subscriber("cmd_vel", lambda smp: twists.append(smp.payload.to_bytes()))
        # the runtime is up and receives the mock's sensors (the mock is reached through the runtime)
        st = wait_reply(
            s, "semnav/status", run, until=lambda r: r.get("slot_age_s", {}).get("lidar") is not None
        )
        assert st["generator"] == "arcs" and st["goal"] is None
        sim = wait_reply(s, "sim/status", mock)

        rc_, out, err = _cli(port, "get", "-s", "semnav/status", "--decoder", "json")
        assert rc_ == 0, err
        status = json.loads(out)
        assert status["mode"] in ("hold", "follow") and "planner" in status["tasks"]
        assert status["counts"]["inputs"]["received"]["odom"] > 0
        assert status["counts"]["drivers"]["sensors"]["received"]["gt_classes"] > 0

        rc_, out, err = _cli(port, "get", "-s", "semnav/prompts", "--decoder", "json")
        classes = json.loads(out)["classes"]
        changed = [{**c, "cost": c["cost"] + 0.5} if c["name"] == "grass" else c for c in classes]
        assert changed != classes
        rc_, out, err = _cli(
            port, "get", "-s", "semnav/prompts", "-v", json.dumps({"classes": changed}), "--decoder", "json"
        )
        assert rc_ == 0 and json.loads(out)["ok"] is True, err
        rc_, out, err = _cli(port, "get", "-s", "semnav/prompts", "--decoder", "json")
        assert json.loads(out)["classes"] == changed
        dup = {"classes": [{"name": "grass", "cost": 1}, {"name": "grass", "cost": 2}]}
        rc_, out, err = _cli(port, "get", "-s", "semnav/prompts", "-v", json.dumps(dup), "--decoder", "json")
        assert out.strip() == "" and "Received error" in err, (out, err)

        gx, gy = sim["scene"]["goal_odom"]
        goal = json.dumps({"x": gx, "y": gy})
        rc_, out, err = _cli(port, "get", "-s", "semnav/goal", "-v", goal, "--decoder", "json")
        assert rc_ == 0 and json.loads(out)["goal"] == {"x": gx, "y": gy, "frame": "odom"}, err
        # with a goal the runtime plans and the mock moves
        moved = wait_reply(s, "sim/status", mock, timeout_s=60, until=lambda r: r["path_length_m"] > 0.5)
        assert moved["cmd_vel"]["received"] > 0

        # zenoh-cli subscribe -k cmd_vel sees the runtime's Twist commands (base64 CDR)
        proc = subprocess.Popen(
            [ZENOH_CLI, "--connect", endpoint(port), "--listen", "tcp/127.0.0.1:0", "--cfg",
             "scouting/multicast/enabled:false", "subscribe", "-k", "cmd_vel"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        try:
            line = [""]
            t = threading.Thread(target=lambda: line.__setitem__(0, proc.stdout.readline()), daemon=True)
            t.start()
            t.join(timeout=20)
            cmd = rc.decode_twist(base64.b64decode(line[0].strip()))
            assert abs(cmd.v_mps) <= 2.0
        finally:
            proc.terminate()
            proc.communicate(timeout=10)

        code, _, err = stop(run)
        assert code == 0, err[-2000:]
        assert "shutdown" in err
        time.sleep(0.3)
        last = rc.decode_twist(twists[-1])
        assert (last.v_mps, last.w_radps) == (0.0, 0.0)  # zero on shutdown
        sub.undeclare()
    shutdown_s = float(err.rsplit("shutdown", 1)[1].split()[0])
    assert shutdown_s < 2.0
