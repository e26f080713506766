"""Replay regression, in the manner of openpilot's process replay.

tests/replay/data/closedloop.mcap is a 10 s closed-loop episode of the in-process simulator,
recorded by `semnav.replay.simrecord` (arc fan, oracle segmenter: no trained weights), and
closedloop.reference.npz the outputs its replay gave when it was committed
(`python -m tests.replay.make_reference` remakes both). A replay must match the reference within
`Tolerances`; a change of behaviour shows up as a failed diff with a report of what moved.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

from drivers import ros_codec as rc
from semnav.cli import main
from semnav.config import load_config
from semnav.recording import Recorder, read_messages, recording_info
from semnav.replay import (
    config_sets,
    diff_outputs,
    load_outputs,
    recording_metadata,
    replay,
    replay_config,
    sets_from_metadata,
)
from semnav.replay.runner import ReplayClock
from semnav.replay.simrecord import EPOCH0_NS, record_sim_episode
from tests.replay.make_reference import RECORDING, REFERENCE
from tests.replay.scene import CONFIG_SETS, MAX_LIDAR_POINTS, scene


@pytest.fixture(scope="module")
def recorded_cfg():  # type: ignore[no-untyped-def]
    return replay_config(None, sets_from_metadata(recording_info(RECORDING).metadata), [])


@pytest.fixture(scope="module")
def replayed(tmp_path_factory: pytest.TempPathFactory, recorded_cfg):  # type: ignore[no-untyped-def]
    out, stats = replay(RECORDING, recorded_cfg)
    path = out.save(tmp_path_factory.mktemp("replay") / "out.npz")
    return out, stats, path


def test_committed_data_is_small_and_self_describing() -> None:
    assert RECORDING.stat().st_size < 2_000_000
    assert REFERENCE.stat().st_size < 200_000
    info = recording_info(RECORDING)
    assert info.finished and info.profile == "ros2"
    assert sets_from_metadata(info.metadata) == config_sets(load_config(None, CONFIG_SETS))


def test_replay_matches_the_committed_reference(replayed) -> None:  # type: ignore[no-untyped-def]
    _, stats, path = replayed
    report = diff_outputs(load_outputs(path), load_outputs(REFERENCE))
    assert report.ok, report.text()
    assert stats.delivered == {"camera": 51, "goal": 1, "gt_classes": 51, "lidar": 51, "odom": 501}
    assert not stats.undecodable and not stats.other_topics


def test_replay_is_deterministic(replayed, recorded_cfg) -> None:  # type: ignore[no-untyped-def]
    first, _, _ = replayed
    again, _ = replay(RECORDING, recorded_cfg)
    a, b = first.arrays(), again.arrays()
    for key in a:
        if key != "meta":
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def test_replay_reproduces_the_closed_loop_commands(tmp_path: Path) -> None:
    """Open-loop replay of a fresh recording gives the commands the live closed loop sent.

    Recorded here, with the code under test (the committed recording was made by an earlier
    version, whose behaviour the reference outputs pin instead).
    """
    cfg = load_config(None, CONFIG_SETS)
    world, start, goal = scene()
    rec = record_sim_episode(
        cfg, world, start, goal, tmp_path, duration_s=4.0, max_lidar_points=MAX_LIDAR_POINTS
    )
    sent = [
        (m.log_time_ns, rc.decode_twist(m.cdr_bytes)) for m in read_messages(rec.files, topics=["/cmd_vel"])
    ]
    t = np.array([(ns - EPOCH0_NS) / 1e9 for ns, _ in sent])
    vw = np.array([[c.v_mps, c.w_radps] for _, c in sent])
    out, _ = replay(
        rec.files, replay_config(None, sets_from_metadata(recording_info(rec.files[0]).metadata), [])
    )
    assert len(sent) == len(out.cmd_t) == 200
    np.testing.assert_allclose(np.asarray(out.cmd_t), t, atol=1e-9)
    np.testing.assert_allclose(np.asarray(out.cmd_vw), vw, atol=1e-9)
    assert np.abs(vw[:, 0]).max() > 0.5  # the robot drove
    plans = list(read_messages(rec.files, topics=["/semnav/plan"]))
    assert 0 < len(plans) <= len(out.plan_t)  # the recorder polled the plan slot every 0.1 s
    # the candidate sets are recorded (semnav_msgs/msg/CandidateSet) and are those the replay makes
    cands = [
        rc.decode_candidates(m.cdr_bytes, schema=m.ros_type)
        for m in read_messages(rec.files, topics=["/semnav/candidates"])
    ]
    assert 0 < len(cands) <= len(out.cand_t)
    for (_trajs, feasible, costs, best, _), feasible2, costs2, best2 in zip(
        cands, out.cand_feasible, out.cand_cost, out.cand_best, strict=False
    ):
        np.testing.assert_array_equal(feasible, feasible2)
        np.testing.assert_allclose(costs, costs2, rtol=1e-6)  # float32 on the wire
        assert (-1 if best is None else best) == best2


def test_outputs_cover_plans_candidates_cost_images_and_status(replayed) -> None:  # type: ignore[no-untyped-def]
    out, _, path = replayed
    z = load_outputs(path)
    assert out.counts() == {
        "commands": 500,
        "plans": 31,
        "candidate_sets": 9,
        "cost_images": 25,
        "status": 10,
    }
    assert z["cand_trajs_odom"].shape == (9, 41, 12, 2)
    assert z["cost_hist"].sum(axis=1) == pytest.approx(np.ones(25), abs=1e-9)  # oracle: only class costs
    last = json.loads(str(z["status_json"][-1]))
    assert last["counts"]["switches"] >= 2  # plans do switch: what the hysteresis decides


def test_cli_diff_passes(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    rc_ = main(["replay", str(RECORDING), "-o", str(tmp_path / "o.npz"), "--ref", str(REFERENCE)])
    text = capsys.readouterr().out
    assert rc_ == 0, text
    assert "replay matches the reference" in text and "ok   commands: 500" in text


def test_cli_diff_fails_readably_when_a_parameter_changes(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    rc_ = main(
        [
            "replay",
            str(RECORDING),
            "-o",
            str(tmp_path / "o.npz"),
            "--ref",
            str(REFERENCE),
            "--set",
            "selection.hysteresis=1.5",
        ]
    )
    text = capsys.readouterr().out
    assert rc_ == 1
    assert "replay differs from the reference" in text
    assert "note config differs from the reference's: selection.hysteresis (default) -> 1.5" in text
    assert "FAIL commands:" in text and "first at t=" in text and "max |dv|" in text
    assert "FAIL status:" in text and "counts.switches" in text
    assert "ok   cost images: 25" in text  # perception did not change


def test_cli_diff_reports_candidate_costs_next_to_infeasible_ones(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    # The paper's alpha1 instead of ours: every candidate's goal cost changes; the infeasible ones
    # are inf in both and are not compared (inf - inf once raised here).
    args = ["replay", str(RECORDING), "-o", str(tmp_path / "o.npz"), "--ref", str(REFERENCE)]
    assert main([*args, "--set", "selection.alpha1=2"]) == 1
    text = capsys.readouterr().out
    assert np.isinf(load_outputs(REFERENCE)["cand_cost"][0]).any()
    assert "FAIL candidate sets: costs differs in 9 of 9" in text and "max |diff|" in text
    assert "ok   cost images: 25" in text


def test_diff_reports_missing_outputs(replayed) -> None:  # type: ignore[no-untyped-def]
    _, _, path = replayed
    ref = load_outputs(path)
    cut = dict(ref)
    cut["cmd_t"], cut["cmd_vw"], cut["cmd_reason"] = (
        ref["cmd_t"][:-3],
        ref["cmd_vw"][:-3],
        ref["cmd_reason"][:-3],
    )
    report = diff_outputs(cut, ref)
    assert not report.ok
    assert "FAIL commands: 497 in the replay, 500 in the reference" in report.lines


def test_committed_recording_reads_with_rosbags_and_mcap_ros2() -> None:
    with AnyReader([RECORDING]) as reader:
        n = 0
        for conn, _t, raw in reader.messages():
            reader.deserialize(raw, conn.msgtype)
            n += 1
    assert n == recording_info(RECORDING).messages == 1230
    with open(RECORDING, "rb") as f:
        decoded = list(make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages())
    assert len(decoded) == 1230
    topics = {ch.topic for _, ch, _, _ in decoded}
    assert {
        "/ouster/points",
        "/camera/image_raw/compressed",
        "/cmd_vel",
        "/semnav/plan",
        "/semnav/status",
    } <= topics


def test_sim_recording_is_deterministic(tmp_path: Path) -> None:
    cfg = load_config(None, CONFIG_SETS)
    runs = []
    for name in ("a", "b"):
        world, start, goal = scene()
        rec = record_sim_episode(
            cfg, world, start, goal, tmp_path / name, duration_s=1.0, max_lidar_points=MAX_LIDAR_POINTS
        )
        runs.append(list(read_messages(rec.files)))
    assert len(runs[0]) > 50
    assert runs[0] == runs[1]


def test_recorded_config_round_trip() -> None:
    cfg = load_config(
        None, [*CONFIG_SETS, "collision.densify_step_m=1e-05", 'segmentation.classes.0.name="road"']
    )
    sets = config_sets(cfg)
    assert 'segmentation.classes=[{"name": "road", "cost": 0.0}' in next(s for s in sets if "classes" in s)
    assert replay_config(None, sets, []) == cfg
    assert replay_config(None, sets, ["selection.hysteresis=0.1"]).selection.hysteresis == 0.1
    assert config_sets(load_config(None, [])) == []


def test_undecodable_inputs_are_counted_not_raised(tmp_path: Path) -> None:
    from semnav.messages import CameraImage, GoalPose, Odometry, VelocityCommand

    cfg = load_config(None, CONFIG_SETS)
    with Recorder(tmp_path, metadata=recording_metadata(cfg)) as rec:
        rec.write("goal_pose", rc.POSE_STAMPED, rc.encode_goal_pose(GoalPose(5.0, 0.0)), EPOCH0_NS)
        for i in range(10):
            o = rc.encode_odometry(Odometry(0.0, 0.0, 0.0, 0.0, 0.0, i * 0.02))
            rec.write("odometry/filtered", rc.ODOMETRY, o[:-7] if i == 4 else o, EPOCH0_NS + i * 20_000_000)
        rec.write("somebody/else", rc.TWIST, rc.encode_twist(VelocityCommand(0.0, 0.0)), EPOCH0_NS + 1)
        # the config reads the compressed camera: the raw transport is not delivered (as live)
        raw = rc.encode_image(CameraImage(np.zeros((120, 160, 3), np.uint8), 0.0))
        rec.write("camera/image_raw", rc.IMAGE, raw, EPOCH0_NS + 2)
    out, stats = replay(tmp_path, cfg)
    assert stats.delivered == {"goal": 1, "odom": 9}
    assert stats.undecodable == {"odom/cdr": 1}
    assert stats.other_topics == {"/camera/image_raw": 1, "/somebody/else": 1}
    assert out.meta["final_status"]["inputs"]["rejected"] == {"odom": {"cdr": 1}}
    assert all(v == 0.0 for v, _ in out.cmd_vw)  # no LiDAR: the gate holds the robot


def test_cli_errors_are_one_line(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert main(["replay", str(tmp_path / "nothing.mcap")]) == 1
    assert capsys.readouterr().err.startswith("error: no recording at")
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    assert main(["replay", str(RECORDING), "--ref", str(bad)]) == 1
    assert "not a replay output file" in capsys.readouterr().err


def test_replay_clock_tolerates_rounding_but_not_going_back() -> None:
    clock = ReplayClock()
    clock.advance_to(0.30000000000000004)
    clock.advance_to(0.3)  # what SimScheduler asks after ending a run at 3 * 0.1
    assert clock.now() == 0.30000000000000004
    with pytest.raises(ValueError, match="cannot go back"):
        clock.advance_to(0.2)
