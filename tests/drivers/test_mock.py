"""`semnav mock`: the embedded scenes, the publisher process (real CDR, rates, cmd_vel), and replay."""

from __future__ import annotations

import threading
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from drivers import ros_codec as rc
from drivers.zenoh_session import cdr_encoding, open_session
from semnav.config import load_config
from semnav.harness.mock.replay import ReplayPublisher
from semnav.harness.mock.scene import SCENES, default_scene
from semnav.messages import MessageError, Odometry, VelocityCommand
from semnav.recording import Recorder
from tests.drivers.conftest import FAST_OPEN, endpoint, free_port
from tests.drivers.procs import get_json, start_mock, stop, wait_reply


@pytest.fixture(scope="module")
def cfg():
    return load_config(None, [])


def test_scenes_are_deterministic_with_routes_in_range(cfg):
    for name, spec in SCENES.items():
        a, b = default_scene(cfg, name), default_scene(cfg, name)
        assert a.start == b.start and a.goal_xy == b.goal_xy and a.seed == b.seed
        assert np.array_equal(a.world.cls, b.world.cls)
        assert spec.route_m[0] <= a.route_length_m <= spec.route_m[1]
        straight = float(np.hypot(a.goal_xy[0] - a.start[0], a.goal_xy[1] - a.start[1]))
        assert straight <= a.route_length_m + 1e-6
    with pytest.raises(ValueError, match="unknown scene"):
        default_scene(cfg, "nope")


@pytest.fixture(scope="module")
def mock_proc():
    port = free_port()
    proc = start_mock(port, "short")
    try:
        yield proc, port
    finally:
        stop(proc)


def test_mock_publishes_real_cdr_at_rates_and_follows_cmd_vel(cfg, mock_proc):
    proc, port = mock_proc
    z = cfg.zenoh
    counts: Counter[str] = Counter()
    last: dict[str, bytes] = {}
    lock = threading.Lock()

    def on(name):
        def cb(sample):
            with lock:
                counts[name] += 1
                last[name] = sample.payload.to_bytes()

        return cb

    with open_session(z, listen=[], connect=[endpoint(port)], multicast_scouting=False, extra=FAST_OPEN) as s:
        status = wait_reply(s, "sim/status", proc)
        assert status["scene"]["name"] == "short" and status["reached"] is False
        subs = [
            s.declare_subscriber(k, on(n))
            for n, k in {
                "odom": "odometry/filtered",
                "lidar": "ouster/points",
                "camera": "camera/image_raw",
                "gt": "sim/classes",
                "info": "camera/camera_info",
            }.items()
        ]
        deadline = time.monotonic() + 30
        while min(counts[n] for n in ("odom", "lidar", "camera", "gt", "info")) == 0:
            assert time.monotonic() < deadline, f"not every stream arrived: {dict(counts)}"
            time.sleep(0.1)
        with lock:
            counts.clear()
        time.sleep(2.0)
        with lock:
            got, payloads = dict(counts), dict(last)
        # odometry runs at 5x the sensor rate; rendering drops frames, it never queues them
        assert got["odom"] > 2 * got["lidar"] > 0 and got["camera"] > 0, got
        cloud = rc.decode_pointcloud2(payloads["lidar"])
        img = rc.decode_image(payloads["camera"])
        classes = rc.decode_class_image(payloads["gt"])
        odom0 = rc.decode_odometry(payloads["odom"])
        assert cloud.points.shape[1] == 4 and cloud.points.shape[0] > 1000
        assert img.rgb.shape == (cfg.camera.height_px, cfg.camera.width_px, 3)
        assert classes.classes.shape == img.rgb.shape[:2]
        assert abs(odom0.v_mps) < 1e-6  # no cmd_vel yet: standing
        p0 = status["path_length_m"]

        # drive forward for ~1.5 s with real Twist messages, then stop sending (cmd timeout)
        pub = s.declare_publisher("cmd_vel", encoding=cdr_encoding(rc.TWIST))
        for _ in range(75):
            pub.put(rc.encode_twist(VelocityCommand(0.8, 0.0)))
            time.sleep(0.02)
        moving = wait_reply(s, "sim/status", proc)
        assert moving["cmd_vel"]["received"] > 0 and moving["path_length_m"] > p0 + 0.3, moving
        assert moving["v_mps"] > 0.2
        pub.put(b"\x00\x01garbage")  # counted by reason, ignored
        stopped = wait_reply(s, "sim/status", proc, timeout_s=10, until=lambda r: abs(r["v_mps"]) < 0.05)
        assert stopped["cmd_vel"]["rejected"] == {"cdr": 1}
        assert stopped["rates_hz"]["odom"] > 0 and stopped["published"]["lidar"] > 0
        pub.undeclare()
        for sub in subs:
            sub.undeclare()


def test_sim_fault_mutes_a_stream_and_nan_odometry_until_cleared(cfg, mock_proc):
    """The reliability suite's fault injection: `sim/fault` stops a stream or makes the odometry
    NaN until the next set; an unknown stream is refused."""
    proc, port = mock_proc
    odom: list[tuple[float, float]] = []  # (receive time, x)
    lock = threading.Lock()

    def on_odom(sample):
        try:
            x = rc.decode_odometry(sample.payload.to_bytes()).x_m
        except MessageError as err:  # the decoder refuses the NaN pose
            x = float("nan") if err.reason == "nan" else float("inf")
        with lock:
            odom.append((time.monotonic(), x))

    z = cfg.zenoh
    with open_session(z, listen=[], connect=[endpoint(port)], multicast_scouting=False, extra=FAST_OPEN) as s:
        wait_reply(s, "sim/status", proc)
        sub = s.declare_subscriber("odometry/filtered", on_odom)
        time.sleep(0.5)
        assert get_json(s, "sim/fault", {"mute": ["odom"]})[1]["mute"] == ["odom"]
        t_mute = time.monotonic()
        time.sleep(0.6)
        with lock:
            late = [t for t, _ in odom if t > t_mute + 0.2]
        assert late == []
        assert get_json(s, "sim/fault", {"nan_odom": True})[1] == {"ok": True, "mute": [], "nan_odom": True}
        time.sleep(0.3)
        with lock:
            assert odom and np.isnan(odom[-1][1])
        assert get_json(s, "sim/fault", {})[1]["nan_odom"] is False
        time.sleep(0.3)
        with lock:
            assert np.isfinite(odom[-1][1])
        assert get_json(s, "sim/fault", {"mute": ["sonar"]})[1]["ok"] is False
        status = wait_reply(s, "sim/status", proc)
        assert status["faults"]["withheld"]["odom"] > 0 and status["faults"]["mute"] == []
        sub.undeclare()


def test_replay_publishes_recorded_inputs_but_never_cmd_vel(cfg, tmp_path: Path, session_pair):
    rec = Recorder(tmp_path, chunk_max_s=0.1).start()
    t0 = time.time_ns()
    for i in range(20):
        o = rc.encode_odometry(Odometry(0.1 * i, 0.0, 0.0, 0.5, 0.0, i * 0.01))
        rec.write("/odometry/filtered", rc.ODOMETRY, o, t0 + i * 10_000_000)
        rec.write("/cmd_vel", rc.TWIST, rc.encode_twist(VelocityCommand(0.5, 0.0)), t0 + i * 10_000_000)
    assert rec.close()
    (path,) = rec.files
    a, b, _ = session_pair
    got: list[bytes] = []
    cmd: list[bytes] = []
    subs = [
        b.declare_subscriber("odometry/filtered", lambda s: got.append(s.payload.to_bytes())),
        b.declare_subscriber("cmd_vel", lambda s: cmd.append(s.payload.to_bytes())),
    ]
    probe = a.declare_publisher("odometry/filtered")
    deadline = time.monotonic() + 5
    while not probe.matching_status.matching:
        assert time.monotonic() < deadline
        time.sleep(0.01)
    probe.undeclare()
    rp = ReplayPublisher(a, cfg, path, speed=4.0)
    stats = rp.run(threading.Event())
    rp.close()
    deadline = time.monotonic() + 5
    while len(got) < 20 and time.monotonic() < deadline:
        time.sleep(0.02)
    assert stats == {"published": {"odometry/filtered": 20}, "skipped": {"cmd_vel": 20}}
    assert [rc.decode_odometry(g).x_m for g in got] == pytest.approx([0.1 * i for i in range(20)])
    assert cmd == []
    for s in subs:
        s.undeclare()
    with pytest.raises(FileNotFoundError):
        ReplayPublisher(a, cfg, tmp_path / "missing.mcap")
