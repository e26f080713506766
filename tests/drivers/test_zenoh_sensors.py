"""ZenohSensorSource over real Zenoh sessions on loopback (127.0.0.1, explicit endpoints, scouting off)."""

from __future__ import annotations

import asyncio
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh

from drivers import ros_codec as rc
from drivers.zenoh_sensors import DEFAULT_INPUTS, ZenohSensorSource
from drivers.zenoh_session import cdr_encoding, open_session
from semnav.config.schema import ZenohConfig, ZenohKeys
from semnav.messages import (
    CameraImage,
    ClassImage,
    GoalPose,
    Odometry,
    PointCloud,
)
from tests.drivers.conftest import endpoint, free_port
from tests.drivers.publisher_proc import expected_messages

REPO = Path(__file__).resolve().parents[2]


async def _wait_for(cond, timeout_s: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if cond():
            return True
        await asyncio.sleep(0.02)
    return cond()


async def _matched(session, key: str, **opts) -> zenoh.Publisher:
    """A publisher on `key` once a subscriber is known to it (a put before that goes nowhere)."""
    pub = session.declare_publisher(key, **opts)
    assert await _wait_for(lambda: pub.matching_status.matching), f"no subscriber on {key}"
    return pub


def test_two_processes_exchange_real_cdr(zcfg):
    """A publisher subprocess -> this process's SensorSource: every input decoded to the exact values."""
    port = free_port()

    async def run() -> tuple[dict, dict, set]:
        loop = asyncio.get_running_loop()
        got: dict[str, object] = {}
        threads: set[int] = set()

        def deliver(name: str, msg: object) -> None:
            threads.add(threading.get_ident())
            got[name] = msg

        with open_session(zcfg, listen=[endpoint(port)], connect=[], multicast_scouting=False) as session:
            src = ZenohSensorSource(session, zcfg)
            src.start(loop, deliver)
            proc = subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "tests.drivers.publisher_proc",
                    "--connect",
                    endpoint(port),
                    "--seconds",
                    "20",
                ],
                cwd=REPO,
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                env={**os.environ, "PYTHONPATH": str(REPO)},
            )
            try:
                want = {"lidar", "camera", "camera_info", "odom", "goal", "gps"}
                ok = await _wait_for(
                    lambda: want <= set(got) and src.counters.count("odom", "cdr") >= 1, timeout_s=20.0
                )
                stats = src.stats()
            finally:
                out, err = proc.communicate(timeout=20)  # closes stdin: the publisher stops
                src.close()
            assert ok, f"missing {want - set(got)}; stats {stats}; publisher stderr: {err.decode()[-2000:]}"
            assert proc.returncode == 0, err.decode()[-2000:]
            assert b"published" in out
        return got, stats, threads

    got, stats, threads = asyncio.run(run())
    exp = expected_messages()
    np.testing.assert_array_equal(got["lidar"].points, exp["lidar"].points)
    assert got["lidar"].stamp_s == pytest.approx(exp["lidar"].stamp_s)
    np.testing.assert_array_equal(got["camera"].rgb, exp["camera"].rgb)  # sent as bgr8, delivered as RGB
    np.testing.assert_array_equal(got["camera_info"].K, exp["camera_info"].K)
    o, eo = got["odom"], exp["odom"]
    assert (o.x_m, o.y_m, o.v_mps, o.w_radps, o.stamp_s) == (eo.x_m, eo.y_m, eo.v_mps, eo.w_radps, eo.stamp_s)
    assert o.yaw_rad == pytest.approx(eo.yaw_rad, abs=1e-12)
    assert got["goal"] == exp["goal"]
    assert got["gps"] == exp["gps"]
    assert stats["rejected"]["odom"]["cdr"] >= 1  # the garbage payloads, counted by reason
    assert threads == {threading.get_ident()}  # deliver ran on the loop thread only (asyncio.run here)


def test_all_inputs_in_process_compressed_camera_and_ground_truth(session_pair):
    a, b, _ = session_pair
    cfg = ZenohConfig(camera_transport="compressed")

    async def run() -> dict:
        got: dict[str, object] = {}
        src = ZenohSensorSource(a, cfg, inputs=[*DEFAULT_INPUTS, "gt_classes"])
        src.start(asyncio.get_running_loop(), lambda n, m: got.__setitem__(n, m))
        try:
            img = CameraImage(np.full((8, 10, 3), (10, 200, 30), np.uint8), 1.0)
            (await _matched(b, src.keys["camera"])).put(rc.encode_compressed_image(img, fmt="png"))
            classes = ClassImage(np.full((8, 10), 7, np.uint8), 1.0)
            (await _matched(b, src.keys["gt_classes"])).put(rc.encode_class_image(classes))
            (await _matched(b, src.keys["gps_goal"])).put(rc.encode_navsatfix(10.0, 20.0))
            assert await _wait_for(lambda: {"camera", "gt_classes", "gps_goal"} <= set(got))
        finally:
            src.close()
        return got

    got = asyncio.run(run())
    assert (got["camera"].rgb == (10, 200, 30)).all()
    assert (got["gt_classes"].classes == 7).all()
    assert (got["gps_goal"].lat_deg, got["gps_goal"].lon_deg) == (10.0, 20.0)


def test_bad_inputs_are_counted_by_reason_over_zenoh(session_pair):
    a, b, _ = session_pair
    cfg = ZenohConfig(max_payload_bytes=4096)

    async def run() -> tuple[dict, dict]:
        got: dict[str, object] = {}
        src = ZenohSensorSource(a, cfg)
        src.start(asyncio.get_running_loop(), lambda n, m: got.__setitem__(n, m))
        k = src.keys
        odom = rc.encode_odometry(Odometry(0, 0, 0, 0, 0, 0))
        nan_odom = rc.encode_odometry(Odometry(0, float("nan"), 0, 0, 0, 0))
        try:
            for name in ("lidar", "odom", "goal", "gps"):
                await _matched(b, k[name])
            sends = [
                (k["lidar"], rc.encode_pointcloud2(PointCloud(np.zeros((1000, 4), np.float32), 0.0)), None),
                (k["odom"], odom, cdr_encoding(rc.POINTCLOUD2)),  # declares another type
                (k["goal"], b'{"x": 1, "y": 2}', zenoh.Encoding.APPLICATION_JSON),  # JSON on a CDR key
                (k["odom"], nan_odom, None),
                (k["odom"], odom[:20], None),
                (k["gps"], rc.encode_navsatfix(0, 0, status=-1), None),
            ]
            for key_, data, enc in sends:
                b.put(key_, data, encoding=enc)
                await asyncio.sleep(0.05)  # one at a time: nothing superseded
            b.put(k["odom"], odom, encoding=cdr_encoding(rc.ODOMETRY))
            assert await _wait_for(lambda: "odom" in got)
            await asyncio.sleep(0.05)
        finally:
            src.close()
        return got, src.stats()

    got, stats = asyncio.run(run())
    assert stats["rejected"] == {
        "lidar": {"oversize": 1},
        "odom": {"type": 1, "nan": 1, "cdr": 1},
        "goal": {"type": 1},
        "gps": {"no_fix": 1},
    }
    assert stats["received"] == {"odom": 1} and set(got) == {"odom"}


def test_namespace_prefixes_every_key(session_pair):
    a, b, _ = session_pair
    cfg = ZenohConfig(keys=ZenohKeys(namespace="/panther/"))

    async def run() -> dict:
        got: dict[str, object] = {}
        src = ZenohSensorSource(a, cfg, inputs=["goal"])
        src.start(asyncio.get_running_loop(), lambda n, m: got.__setitem__(n, m))
        try:
            assert src.keys == {"goal": "panther/goal_pose"}
            await _matched(b, "panther/goal_pose")
            b.put("goal_pose", rc.encode_goal_pose(GoalPose(1.0, 1.0)))  # not ours
            b.put("panther/goal_pose", rc.encode_goal_pose(GoalPose(2.0, 3.0)))
            assert await _wait_for(lambda: "goal" in got)
            await asyncio.sleep(0.1)
        finally:
            src.close()
        return got

    assert asyncio.run(run())["goal"] == GoalPose(2.0, 3.0)


def _rss_bytes() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def test_a_burst_flood_does_not_grow_memory_and_the_latest_wins(session_pair):
    """200 x 1 MiB clouds while the event loop is busy: memory stays flat, one (the newest) is delivered."""
    a, b, _ = session_pair
    n_msgs, n_points = 200, 65536  # 16 B per point: 1 MiB per cloud
    base = np.zeros((n_points, 4), np.float32)
    payload = rc.encode_pointcloud2(PointCloud(base, 0.0))
    # The stamp sits in the header, at the same offset in every payload: patch it per message.
    stamp_off = 4  # CDR header, then Header.stamp.sec (int32)

    loop = asyncio.new_event_loop()
    got: list[PointCloud] = []
    src = ZenohSensorSource(a, ZenohConfig(), inputs=["lidar"])
    try:
        src.start(loop, lambda n, m: got.append(m))
        pub = loop.run_until_complete(
            _matched(b, src.keys["lidar"], congestion_control=zenoh.CongestionControl.BLOCK)
        )
        template = bytearray(payload)
        rss0 = _rss_bytes()
        peak = rss0
        for i in range(1, n_msgs + 1):  # the loop is NOT running: nothing can be delivered meanwhile
            template[stamp_off : stamp_off + 4] = i.to_bytes(4, "little")
            pub.put(bytes(template))
            if i % 20 == 0:
                peak = max(peak, _rss_bytes())
        time.sleep(0.5)  # the decoder thread catches up
        peak = max(peak, _rss_bytes())
        loop.run_until_complete(asyncio.sleep(0.05))  # one flush
        stats = src.stats()
    finally:
        src.close()
        loop.close()
    growth_mb = (peak - rss0) / 2**20
    assert growth_mb < 64, f"RSS grew {growth_mb:.0f} MiB for {n_msgs} MiB of flood"
    assert len(got) == 1 and got[0].stamp_s == float(n_msgs), [c.stamp_s for c in got]
    assert stats["received"]["lidar"] == 1
    assert stats["superseded"]["lidar"] == n_msgs - 1  # every sample accounted for
    assert stats.get("rejected", {}) == {}


def test_close_stops_delivery_and_is_idempotent(session_pair):
    a, b, _ = session_pair

    async def run() -> list:
        got: list = []
        src = ZenohSensorSource(a, ZenohConfig(), inputs=["odom"])
        src.start(asyncio.get_running_loop(), lambda n, m: got.append(m))
        await _matched(b, src.keys["odom"])
        b.put(src.keys["odom"], rc.encode_odometry(Odometry(0, 0, 0, 0, 0, 0)))
        assert await _wait_for(lambda: len(got) == 1)
        src.close()
        src.close()
        b.put(src.keys["odom"], rc.encode_odometry(Odometry(1, 0, 0, 0, 0, 0)))
        await asyncio.sleep(0.2)
        with pytest.raises(RuntimeError):
            src.start(asyncio.get_running_loop(), lambda n, m: None)
        return got

    assert len(asyncio.run(run())) == 1


def test_unknown_input_name_is_refused(fake_session):
    with pytest.raises(ValueError, match="unknown input"):
        ZenohSensorSource(fake_session, ZenohConfig(), inputs=["sonar"])


def test_a_17_mb_cloud_is_counted_as_oversize_not_lost_in_the_transport(session_pair):
    """RELIABILITY #7 with the default limits: a 17.3 MB PointCloud2 (over the 16 MiB payload limit)
    crosses the transport (its limit is higher) and is counted as oversize by the driver, which
    reports both limits; the next normal cloud is received."""
    a, b, _ = session_pair  # opened with the default ZenohConfig
    cfg = ZenohConfig()
    n_big = 17_300_000 // 16  # x, y, z, intensity float32: 16 bytes a point
    big = rc.encode_pointcloud2(PointCloud(np.zeros((n_big, 4), np.float32), 0.0))
    small = rc.encode_pointcloud2(PointCloud(np.ones((100, 4), np.float32), 0.0))
    assert cfg.max_payload_bytes < len(big) < cfg.transport_max_message_bytes

    async def run() -> tuple[dict, dict]:
        got: dict[str, object] = {}
        src = ZenohSensorSource(a, cfg, ["lidar"])
        src.start(asyncio.get_running_loop(), lambda n, m: got.__setitem__(n, m))
        try:
            # BLOCK: a 17 MB put under DROP may lose fragments at the sender, which is not the point
            pub = await _matched(b, src.keys["lidar"], congestion_control=zenoh.CongestionControl.BLOCK)
            pub.put(big)
            assert await _wait_for(lambda: src.stats()["rejected"].get("lidar"), timeout_s=20.0)
            pub.put(small)
            assert await _wait_for(lambda: "lidar" in got, timeout_s=10.0)
        finally:
            src.close()
        return got, src.stats()

    got, stats = asyncio.run(run())
    assert stats["rejected"] == {"lidar": {"oversize": 1}}
    assert stats["received"] == {"lidar": 1} and got["lidar"].points.shape == (100, 4)
    assert stats["limits"] == {
        "max_payload_bytes": cfg.max_payload_bytes,
        "transport_max_message_bytes": cfg.transport_max_message_bytes,
    }


def test_samples_are_handled_on_zenohs_thread_and_never_queued_behind_a_stall(session_pair):
    """zenoh-python calls a plain Python callable from its own Python thread through an unbounded
    channel: while that thread waits (the GIL busy, a slow consumer) every arriving sample is
    queued there, which grew `semnav run` by hundreds of MB under LiDAR floods (issue 21). The
    source's handler runs on zenoh's thread instead: a stalled handler holds the link, and a
    flooding publisher's congestion control drops what cannot be sent, so nothing piles up."""
    a, b, _ = session_pair
    loop = asyncio.new_event_loop()
    src = ZenohSensorSource(a, ZenohConfig(), inputs=["lidar"], decode_in_thread=False)
    threads: list[threading.Thread] = []
    release = threading.Event()
    on_sample = src._on_sample

    def stalled(name, sample):  # the first call waits, as a handler would behind a busy GIL
        threads.append(threading.current_thread())
        if len(threads) == 1:
            release.wait(5.0)
        on_sample(name, sample)

    src._on_sample = stalled  # type: ignore[method-assign]
    n_msgs = 100
    payload = rc.encode_pointcloud2(PointCloud(np.zeros((65536, 4), np.float32), 0.0))  # 1 MiB
    try:
        src.start(loop, lambda n, m: None)
        pub = loop.run_until_complete(_matched(b, src.keys["lidar"]))  # congestion control: drop
        pub.put(payload)
        assert loop.run_until_complete(_wait_for(lambda: len(threads) >= 1)), threads
        for _ in range(n_msgs):
            pub.put(payload)
        time.sleep(0.5)
        release.set()
        time.sleep(1.0)
    finally:
        src.close()
        loop.close()
    # Handled after the stall: what the link and the publisher's queue held, not every sample.
    print(f"{len(threads) - 1} of {n_msgs} handled after the stall")
    assert len(threads) - 1 < n_msgs // 3, f"{len(threads) - 1} of {n_msgs} samples were queued"  # old: 65
    names = {t.name for t in threads}
    assert not any(isinstance(t, threading.Thread) and "pyo3" in t.name for t in threads), names
    assert all(isinstance(t, threading._DummyThread) for t in threads), names  # zenoh's own (Rust) thread


def test_an_oversize_sample_is_counted_at_once_and_never_supersedes_a_pending_one(fake_session):
    """RELIABILITY #7: an oversize sample is refused in the transport callback. It used to take the
    input's pending place (as an error), so the valid cloud before it was lost as "superseded"."""
    cfg = ZenohConfig(max_payload_bytes=100_000, transport_max_message_bytes=100_000)
    loop = asyncio.new_event_loop()
    got: list[object] = []
    src = ZenohSensorSource(fake_session, cfg, inputs=["lidar"], decode_in_thread=False)
    try:
        src.start(loop, lambda n, m: got.append(m))
        key_ = src.keys["lidar"]
        fake_session.put(key_, rc.encode_pointcloud2(PointCloud(np.ones((100, 4), np.float32), 1.0)))
        fake_session.put(key_, bytes(200_000))  # oversize, while the valid one waits for the loop
        assert src.stats()["rejected"] == {"lidar": {"oversize": 1}}  # counted in the callback
        loop.run_until_complete(asyncio.sleep(0.01))
        stats = src.stats()
    finally:
        src.close()
        loop.close()
    assert [c.stamp_s for c in got] == [1.0]
    assert stats["received"] == {"lidar": 1} and stats.get("superseded", {}) == {}
