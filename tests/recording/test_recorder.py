"""Recorder -> MCAP -> mcap's readers, mcap_ros2's decoder and rosbags; rotation, chunk timing, limits."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest
from mcap.reader import NonSeekingReader, make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.typesys import Stores, get_typestore

from semnav.config.schema import RecordingConfig
from semnav.recording import Recorder, has_summary, read_messages, recording_info
from tests.conftest import FakeClock

TS = get_typestore(Stores.ROS2_HUMBLE)
T = TS.types
T0_NS = 1_700_000_000_000_000_000


def cdr_string(text: str) -> bytes:
    return bytes(TS.serialize_cdr(T["std_msgs/msg/String"](data=text), "std_msgs/msg/String"))


def cdr_twist(vx: float) -> bytes:
    v3 = T["geometry_msgs/msg/Vector3"]
    msg = T["geometry_msgs/msg/Twist"](linear=v3(x=vx, y=0.0, z=0.0), angular=v3(x=0.0, y=0.0, z=0.5))
    return bytes(TS.serialize_cdr(msg, "geometry_msgs/msg/Twist"))


def cdr_path(n: int) -> bytes:
    stamp = T["builtin_interfaces/msg/Time"](sec=1, nanosec=2)
    header = T["std_msgs/msg/Header"](stamp=stamp, frame_id="odom")
    poses = [
        T["geometry_msgs/msg/PoseStamped"](
            header=header,
            pose=T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=float(k), y=-float(k), z=0.0),
                orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
            ),
        )
        for k in range(n)
    ]
    return bytes(TS.serialize_cdr(T["nav_msgs/msg/Path"](header=header, poses=poses), "nav_msgs/msg/Path"))


def record_sample(directory: Path, **kwargs: object) -> tuple[Recorder, list[tuple[int, str, str, bytes]]]:
    sent: list[tuple[int, str, str, bytes]] = []
    with Recorder(directory, **kwargs) as rec:  # type: ignore[arg-type]
        for i in range(60):
            t = T0_NS + i * 20_000_000
            items = [("/cmd_vel", "geometry_msgs/msg/Twist", cdr_twist(0.01 * i), t)]
            if i % 5 == 0:
                items.append(
                    ("/semnav/status", "std_msgs/msg/String", cdr_string(json.dumps({"i": i})), t + 1)
                )
            if i % 20 == 0:
                items.append(("/semnav/plan", "nav_msgs/msg/Path", cdr_path(12), t + 2))
            for topic, ros_type, data, tt in items:
                assert rec.write(topic, ros_type, data, tt)
                sent.append((tt, topic, ros_type, data))
    return rec, sent


def test_round_trip_mcap_reader_and_our_reader(tmp_path: Path) -> None:
    rec, sent = record_sample(tmp_path)
    assert len(rec.files) == 1 and has_summary(rec.files[0])
    with open(rec.files[0], "rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == len(sent)
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
        raw = [(m.log_time, c.topic, s.name, m.data) for s, c, m in reader.iter_messages(log_time_order=True)]
    assert raw == sorted(sent)  # the bytes exactly as handed over
    assert list(read_messages(tmp_path)) == sorted(sent)
    assert [m.topic for m in read_messages(tmp_path, topics=["semnav/plan"])] == ["/semnav/plan"] * 3


def test_mcap_ros2_decoder_reads_every_message(tmp_path: Path) -> None:
    rec, sent = record_sample(tmp_path)
    with open(rec.files[0], "rb") as f:
        decoded = list(make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages())
    assert len(decoded) == len(sent)
    by_topic: dict[str, list[object]] = {}
    for _schema, channel, _msg, obj in decoded:
        by_topic.setdefault(channel.topic, []).append(obj)
    assert by_topic["/cmd_vel"][7].linear.x == pytest.approx(0.07)  # type: ignore[attr-defined]
    assert json.loads(by_topic["/semnav/status"][2].data) == {"i": 10}  # type: ignore[attr-defined]
    plan = by_topic["/semnav/plan"][0]
    assert len(plan.poses) == 12 and plan.poses[3].pose.position.y == -3.0  # type: ignore[attr-defined]


def test_rosbags_reads_the_bare_mcap(tmp_path: Path) -> None:
    rec, sent = record_sample(tmp_path)
    with RosbagsReader(rec.files[0]) as reader:
        assert reader.message_count == len(sent)
        assert {c.topic: c.msgtype for c in reader.connections} == {
            "/cmd_vel": "geometry_msgs/msg/Twist",
            "/semnav/status": "std_msgs/msg/String",
            "/semnav/plan": "nav_msgs/msg/Path",
        }
        out = [(t, c.topic, TS.deserialize_cdr(raw, c.msgtype)) for c, t, raw in reader.messages()]
    assert len(out) == len(sent)
    twists = [m for _, topic, m in out if topic == "/cmd_vel"]
    assert twists[59].linear.x == pytest.approx(0.59)
    # AnyReader builds its typestore from the schemas in the file (no typestore passed in).
    with AnyReader([rec.files[0]]) as reader:
        plans = [
            reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages() if c.topic == "/semnav/plan"
        ]
    assert len(plans) == 3 and plans[0].poses[11].pose.position.x == 11.0


def test_bad_input_is_counted_not_raised(tmp_path: Path) -> None:
    with Recorder(tmp_path) as rec:
        assert not rec.write("/x", "no_such_pkg/msg/Thing", b"\x00\x01\x00\x00", T0_NS)
        assert not rec.write("", "std_msgs/msg/String", cdr_string("a"), T0_NS)
        assert not rec.write("/x", "std_msgs/msg/String", "not bytes", T0_NS)  # type: ignore[arg-type]
        assert not rec.write("/x", "std_msgs/msg/String", cdr_string("a"), -5)
        assert not rec.write("/x", "not a type", cdr_string("a"), T0_NS)
        assert rec.write("zenoh/key", "std_msgs/String", cdr_string("a"), T0_NS)  # short type name is fine
    assert rec.rejected == {"unknown_type": 2, "bad_topic": 1, "bad_payload": 1, "bad_time": 1}
    assert not rec.write("/x", "std_msgs/msg/String", cdr_string("late"), T0_NS)  # after close
    assert rec.rejected["not_recording"] == 1
    assert [(m.topic, m.ros_type) for m in read_messages(tmp_path)] == [("/zenoh/key", "std_msgs/msg/String")]


def test_full_queue_drops_and_counts_without_blocking(tmp_path: Path) -> None:
    rec = Recorder(tmp_path, queue_max_bytes=1000)  # not started: nothing drains the queue
    rec._thread = object()  # type: ignore[assignment]  # accept writes as if running
    payload = bytes(400)
    results = [rec.write("/big", "std_msgs/msg/String", payload, T0_NS + i) for i in range(5)]
    assert results == [True, True, False, False, False]
    assert rec.dropped_full["/big"] == 3 and rec.status()["queued_bytes"] == 800


def test_time_based_chunk_is_on_disk_before_close(tmp_path: Path) -> None:
    clock = FakeClock()
    rec = Recorder(tmp_path, chunk_size_bytes=10 * 1024 * 1024, chunk_max_s=0.5, clock=clock).start()
    try:
        for i in range(10):
            assert rec.write("/cmd_vel", "geometry_msgs/msg/Twist", cdr_twist(i), T0_NS + i)
        deadline = time.monotonic() + 5.0
        while rec.written < 10 and time.monotonic() < deadline:
            time.sleep(0.01)
        time.sleep(0.1)
        assert _readable_messages(rec.files[0]) == 0  # the chunk is still open: 0.5 s not elapsed
        clock.tick(0.6)
        n = 0
        while n < 10 and time.monotonic() < deadline:
            time.sleep(0.02)
            n = _readable_messages(rec.files[0])
        assert n == 10  # the open chunk was finished by time, with the file still being written
        assert not has_summary(rec.files[0])
    finally:
        rec.close()
    assert has_summary(rec.files[0])


def _readable_messages(path: Path) -> int:
    n = 0
    with open(path, "rb") as f:
        try:
            for _ in NonSeekingReader(f).iter_messages(log_time_order=False):
                n += 1
        except Exception:
            pass
    return n


def test_rotation_splits_files_and_reader_merges_them_in_order(tmp_path: Path) -> None:
    clock = FakeClock()
    sent = []
    with Recorder(tmp_path, rotate_s=10.0, clock=clock) as rec:
        for i in range(30):
            t = T0_NS + i * 1_000_000_000
            assert rec.write("/s", "std_msgs/msg/String", cdr_string(str(i)), t)
            sent.append(t)
            clock.tick(1.0)
    assert len(rec.files) == 3 and all(has_summary(p) for p in rec.files)
    assert [recording_info(p).messages for p in rec.files] == [10, 10, 10]
    assert [m.log_time_ns for m in read_messages(tmp_path)] == sent
    assert [m.log_time_ns for m in read_messages(rec.files[::-1])] == sent  # order comes from log time


def test_from_config_uses_the_config_values(tmp_path: Path) -> None:
    cfg = RecordingConfig(directory=str(tmp_path / "rec"), chunk_max_s=0.25, rotate_s=60.0, compression="lz4")
    rec = Recorder.from_config(cfg)
    assert (rec.chunk_max_s, rec.rotate_s, rec.compression) == (0.25, 60.0, "lz4")
    with rec:
        assert rec.write("/s", "std_msgs/msg/String", cdr_string("x"), T0_NS)
    assert [m.cdr_bytes for m in read_messages(tmp_path / "rec")] == [cdr_string("x")]


def test_invalid_parameters_are_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="chunk_max_s"):
        Recorder(tmp_path, chunk_max_s=0)
    with pytest.raises(ValueError, match="compression"):
        Recorder(tmp_path, compression="bz2")  # type: ignore[arg-type]


def test_replay_contract_with_the_drivers_codec(tmp_path: Path) -> None:
    """What the runtime records with drivers.ros_codec decodes back to the same internal messages."""
    import numpy as np

    from drivers import ros_codec
    from semnav.messages import Odometry, PointCloud, VelocityCommand

    pts = np.random.default_rng(0).uniform(-5, 5, (2560, 4)).astype(np.float32)  # (N, 4)
    cloud = PointCloud(points=pts, stamp_s=12.5, frame_id="base")
    odom = Odometry(x_m=1.0, y_m=-2.0, yaw_rad=0.3, v_mps=0.8, w_radps=0.1, stamp_s=12.5)
    cmd = VelocityCommand(v_mps=0.5, w_radps=-0.2)
    plan = np.array([[0.0, 0.0], [1.0, 0.5], [2.0, 1.5]])  # (T, 2)
    with Recorder(tmp_path) as rec:
        assert rec.write("ouster/points", ros_codec.POINTCLOUD2, ros_codec.encode_pointcloud2(cloud), T0_NS)
        assert rec.write("odometry/filtered", ros_codec.ODOMETRY, ros_codec.encode_odometry(odom), T0_NS + 1)
        assert rec.write("cmd_vel", ros_codec.TWIST, ros_codec.encode_twist(cmd), T0_NS + 2)
        assert rec.write("semnav/plan", ros_codec.PATH, ros_codec.encode_path(plan, 12.5), T0_NS + 3)
    got = {m.topic: m for m in read_messages(tmp_path)}
    assert list(got) == ["/ouster/points", "/odometry/filtered", "/cmd_vel", "/semnav/plan"]
    back = ros_codec.decode_pointcloud2(
        got["/ouster/points"].cdr_bytes, schema=got["/ouster/points"].ros_type
    )
    np.testing.assert_array_equal(back.points, pts)
    assert ros_codec.decode_odometry(got["/odometry/filtered"].cdr_bytes).x_m == pytest.approx(1.0)
    assert ros_codec.decode_twist(got["/cmd_vel"].cdr_bytes, schema=got["/cmd_vel"].ros_type).w_radps == -0.2
    waypoints, _stamp = ros_codec.decode_path(got["/semnav/plan"].cdr_bytes)
    np.testing.assert_allclose(waypoints, plan)


def test_candidate_sets_record_with_their_definition_and_decode_without_semnav(tmp_path: Path) -> None:
    """A recorded semnav_msgs/msg/CandidateSet carries its .msg text in the MCAP schema: mcap_ros2's
    decoder and rosbags' AnyReader (a typestore built from the file alone) read it field by field."""
    import numpy as np

    from drivers import ros_codec

    rng = np.random.default_rng(1)
    k, t = 5, 12
    trajs = rng.normal(size=(k, t, 2)).astype(np.float32)  # (K, T, 2)
    feasible = np.array([True, False, True, True, False])
    costs = np.where(feasible, rng.random(k), np.inf).astype(np.float32)
    with Recorder(tmp_path) as rec:
        data = ros_codec.encode_candidates(trajs, feasible, costs, 2, 12.25)
        assert rec.write("semnav/candidates", ros_codec.CANDIDATES, data, T0_NS)
    with open(rec.files[0], "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        [(schema, channel, _msg, obj)] = list(reader.iter_decoded_messages())
    assert (schema.name, schema.encoding, channel.topic) == (
        "semnav_msgs/msg/CandidateSet",
        "ros2msg",
        "/semnav/candidates",
    )
    text = schema.data.decode()
    assert text.startswith("std_msgs/Header header\n") and "float32[] waypoints" in text
    assert "MSG: builtin_interfaces/Time" in text  # dependencies appended, as `ros2 bag record` does
    assert (obj.num_candidates, obj.num_waypoints, obj.selected) == (k, t, 2)
    assert (obj.header.stamp.sec, obj.header.stamp.nanosec, obj.header.frame_id) == (12, 250_000_000, "base")
    np.testing.assert_array_equal(np.asarray(obj.waypoints, np.float32).reshape(k, t, 2), trajs)
    assert list(obj.feasible) == feasible.tolist()
    np.testing.assert_array_equal(np.asarray(obj.costs, np.float32), costs)
    with AnyReader([rec.files[0]]) as any_reader:
        [(conn, _, raw)] = list(any_reader.messages())
        msg = any_reader.deserialize(raw, conn.msgtype)
    assert conn.msgtype == "semnav_msgs/msg/CandidateSet" and msg.selected == 2
    np.testing.assert_array_equal(np.asarray(msg.feasible), feasible)


def test_the_queue_bound_covers_the_batch_the_writer_holds(tmp_path: Path, monkeypatch) -> None:
    """While the writer thread writes one batch, a flood may only fill what is left of
    `queue_max_bytes`: the bytes it holds count until written (they were zeroed when it took the
    batch, so twice the bound was held under LiDAR floods, issue 21)."""
    import threading

    rec = Recorder(tmp_path, queue_max_bytes=4000, chunk_size_bytes=1 << 20)
    gate, busy = threading.Event(), threading.Event()
    write_item = rec._write_item

    def slow(item):  # the disk (or zstd) is slow: the first message holds the writer
        busy.set()
        gate.wait(5.0)
        write_item(item)

    monkeypatch.setattr(rec, "_write_item", slow)
    rec.start()
    try:
        payload = cdr_string("x" * 990)  # ~1000 bytes
        assert rec.write("/big", "std_msgs/msg/String", payload, T0_NS)
        assert busy.wait(5.0)  # the writer took it and is stuck writing it
        accepted = sum(rec.write("/big", "std_msgs/msg/String", payload, T0_NS + i) for i in range(1, 10))
        held = rec.status()["queued_bytes"]
    finally:
        gate.set()
        rec.close()
    assert accepted == 3, f"{accepted} more accepted while the writer held one (old code: 4)"
    assert held <= 4000
    assert rec.dropped_full["/big"] == 6


def test_the_writer_syncs_behind_so_finishing_has_little_left(tmp_path: Path, monkeypatch) -> None:
    """Every SYNC_EVERY_BYTES handed to the kernel are fdatasync'ed by the writer thread, so the
    fsync that finishes the file on SIGTERM does not write the last ~30 s of a flood (issue 21)."""
    import os

    from semnav.recording import writer

    synced: list[int] = []
    real = os.fdatasync
    monkeypatch.setattr(writer.os, "fdatasync", lambda fd: (synced.append(fd), real(fd)))
    monkeypatch.setattr(writer, "SYNC_EVERY_BYTES", 100_000)
    payload = cdr_string("x" * 20_000)
    with Recorder(tmp_path, chunk_size_bytes=30_000, compression="none") as rec:
        for i in range(30):  # 600 kB in 30 chunks
            rec.write("/big", "std_msgs/msg/String", payload, T0_NS + i)
            time.sleep(0.005)
        deadline = time.monotonic() + 5.0
        while rec.status()["written"] < 30 and time.monotonic() < deadline:
            time.sleep(0.01)
    assert len(synced) >= 4, synced  # ~6 x 100 kB; the old writer synced only in finish()


def test_with_max_lag_a_message_that_waited_too_long_is_dropped_not_written(tmp_path: Path) -> None:
    """RELIABILITY #12 under floods: a writer that cannot keep up drops what waited longer than
    `max_lag_s` (counted), so the file is never seconds behind what a SIGKILL would cut."""
    clock = FakeClock()
    rec = Recorder(tmp_path, clock=clock, chunk_max_s=0.5, max_lag_s=0.5)
    payload = cdr_string("y")
    rec.start()
    with rec._cond:  # the writer thread waits for the queue's lock: it is "behind"
        assert rec.write("/old", "std_msgs/msg/String", payload, T0_NS)
        clock.tick(2.0)
        assert rec.write("/new", "std_msgs/msg/String", payload, T0_NS + 1)
    rec.close()
    st = rec.status()
    assert st["dropped_late"] == {"/old": 1} and st["written"] == 1
    assert [m.topic for m in read_messages(rec.files[0])] == ["/new"]
