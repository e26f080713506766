"""Training on recorded drives: a scripted drive in simulation is recorded (MCAP, as the robot records),
a data set is built from the recording, its labels are checked against the world's ground truth,
and a shipped checkpoint is fine-tuned on it for a step."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from semnav.cli import main
from semnav.config import load_config
from semnav.config.loader import with_overrides
from semnav.data.format import SampleDataset, read_manifest
from semnav.data.labels import PathFollower, drive_route
from semnav.data.recorded import RecordingError, dataset_from_recordings
from semnav.replay.drive import compare_with_ground_truth

REPO = Path(__file__).resolve().parents[2]
CAMPUS = REPO / "semnav" / "assets" / "navae" / "campus"


@pytest.fixture(scope="module")
def drive(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 30 s scripted drive through a small world, recorded with thinned scans."""
    d = tmp_path_factory.mktemp("drive")
    rc = main(
        ["world", "--profile", "unseen", "--seed", "1", "--size", "120", "--drive", str(d),
         "--minutes", "0.5", "--lidar-points", "4000", "--camera-hz", "2.5"]
    )  # fmt: skip
    assert rc == 0
    return d


@pytest.fixture(scope="module")
def dataset(drive: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("set")
    rc = main(
        ["datagen", "--from-recording", str(drive), "--out", str(out), "--compare-drive", str(drive),
         "--no-progress"]
    )  # fmt: skip
    assert rc == 0
    return out


def test_the_recording_is_what_a_robot_records(drive: Path) -> None:
    from semnav.recording.reader import recording_info

    (mcap,) = sorted(drive.glob("*.mcap"))
    info = recording_info(mcap).as_dict()
    assert set(info["topics"]) == {
        "/ouster/points",
        "/odometry/filtered",
        "/camera/image_raw",
        "/sim/classes",
    }
    assert info["topics"]["/ouster/points"]["type"] == "sensor_msgs/msg/PointCloud2"
    assert info["metadata"]["semnav"]["world_seed"] == "1"
    assert info["finished"] and info["duration_s"] == pytest.approx(30.0, abs=1.0)
    truth = np.load(drive / "ground_truth.npz")
    assert truth["pose"].shape[1] == 3 and len(truth["t_s"]) > 1000  # 50 Hz for 30 s
    driven = np.hypot(*np.diff(truth["pose"][:, :2], axis=0).T).sum()
    assert driven > 15.0  # the teleoperator drove (cruise ~1 m/s, turning in place at first)


def test_the_set_has_the_simulator_sets_format_and_sane_labels(dataset: Path) -> None:
    m = read_manifest(dataset)
    assert m["source"] == "recordings" and m["drives"][0]["classes_from"] == "ground-truth class images"
    assert m["n_samples"] >= 10  # a sample every 0.5 s, less the history and the last 12 s
    assert (dataset / m["drives"][0]["map_png"]).stat().st_size > 1000
    ds = SampleDataset(dataset)
    s = ds[len(ds) // 2]
    n = int(s["n_futures"])
    assert 1 <= n <= s["futures"].shape[0] and s["future_mask"][:n].all() and not s["future_mask"][n:].any()
    ends = np.hypot(*s["futures"][:n, -1].T)
    assert (ends > 5.0).all() and (ends < 16.0).all()  # frontier paths to R_max = 15 m
    assert np.isfinite(s["clouds"]).all() and (np.abs(s["clouds"][..., :2]) < 21.0).all()
    assert 0.2 < s["cloud_labels"].mean() <= 1.0 and s["goal_polar"][0] > 0


def test_labels_agree_with_the_ground_truth(dataset: Path, drive: Path, tmp_path: Path) -> None:
    """The recorded labels' end points lie near the ground truth's (the figures of a 30 s drive:
    the map holds only what the drive saw), and far better than the same labels mirrored
    left-right, which keep every length and turn but not the world."""
    import shutil

    from semnav.data.format import load_shard, write_shard

    cfg = load_config()
    q = json.loads((dataset / "label_quality.json").read_text())
    assert q == compare_with_ground_truth(cfg, dataset, drive)
    assert q["samples"] >= 10
    assert q["endpoint_recall"] >= 0.3 and q["endpoint_precision"] >= 0.3
    # The split: the ground truth on what the drive knew is a part of the full ground truth's
    # labels (coverage costs recall, not precision), and the drive's map knew most of each disc.
    ko, m = q["known_only"], q["map"]
    assert ko["known_only_vs_ground_truth"]["precision"] >= 0.8
    assert ko["recorded_vs_known_only"]["f1"] is not None and m["known_share"] > 0.5
    assert 0.0 < m["class_accuracy"] <= 1.0 and 0.0 < m["classified_share"] <= m["known_share"]
    mirrored = tmp_path / "mirrored"
    shutil.copytree(dataset, mirrored)
    m = read_manifest(mirrored)
    dims = SampleDataset(mirrored).dims
    for sh in m["shards"]:
        arrays = load_shard(mirrored / sh["file"], dims)
        arrays["futures"][..., 1] *= -1
        rows = [{k: v[i] for k, v in arrays.items()} for i in range(sh["n_samples"])]
        write_shard(mirrored / sh["file"], rows, dims, True)
    w = compare_with_ground_truth(cfg, mirrored, drive)
    assert q["endpoint_f1"] > w["endpoint_f1"] + 0.15


def test_fine_tuning_starts_from_the_checkpoint(dataset: Path, tmp_path: Path) -> None:
    import torch

    from semnav.models.checkpoint import load_checkpoint

    run = tmp_path / "run"
    rc = main(
        ["train", "navae", "--data", str(dataset), "--init", str(CAMPUS), "--out", str(run),
         "--epochs", "1", "--max-steps", "1", "--batch-size", "4", "--device", "cpu", "--threads", "1"]
    )  # fmt: skip
    assert rc == 0
    tuned = load_checkpoint(run / "last").navae
    init = load_checkpoint(CAMPUS).navae
    assert tuned is not None and init is not None
    a = torch.cat([p.flatten() for p in tuned.state_dict().values() if p.is_floating_point()])
    b = torch.cat([p.flatten() for p in init.state_dict().values() if p.is_floating_point()])
    # One step at training.finetune_lr (1e-4) moves the weights a little, not to a new init.
    assert 0 < float((a - b).abs().max()) < 0.01


def test_a_recording_without_the_needed_topics_is_refused(tmp_path: Path) -> None:
    from drivers import ros_codec as rc
    from semnav.messages import Odometry
    from semnav.recording import Recorder
    from semnav.replay.runner import ReplayClock

    cfg = load_config()
    rec = Recorder.from_config(cfg.recording, ReplayClock(epoch0_s=0.0), prefix="odom_only")
    rec.directory = tmp_path
    rec.start()
    topic = "/" + cfg.zenoh.keys.odom.strip("/")
    for k in range(20):
        o = Odometry(0.1 * k, 0.0, 0.0, 1.0, 0.0, 0.05 * k, "odom", "base_link")
        rec.write(topic, rc.ODOMETRY, rc.encode_odometry(o), round(0.05 * k * 1e9))
    rec.close()
    with pytest.raises(RecordingError, match=r"no LiDAR on .* the recording has: /"):
        dataset_from_recordings(cfg, [tmp_path], tmp_path / "out", show_progress=False)
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["datagen", "--from-recording", str(empty), "--out", str(tmp_path / "o2")]) == 2


def test_the_path_follower_is_the_teleoperator_of_the_synthetic_set() -> None:
    """`drive_route` (the synthetic set's driven routes) and the scripted drive share one
    follower: the same route comes out of both (drive_route's own loop, before the follower was
    factored out, gave this path: the follower must end where the path ends)."""
    cfg = with_overrides(load_config(), [])
    t = np.linspace(0, np.pi, 60)
    path = np.stack([10 * np.cos(t) + 20, 10 * np.sin(t) + 20], axis=1)
    route = drive_route(path, cfg.robot, 1.2, 0.5, dt_s=0.1)
    assert np.hypot(*(route.xy[-1] - path[-1])) < 1.0
    f = PathFollower(path, 1.2)
    v, w = f.command(*path[0], f.initial_yaw()) or (0.0, 0.0)
    assert v > 0 and abs(w) < 1.0
    for x, y in [*route.xy[::5], route.xy[-1]]:  # followed along the driven route, it ends there
        cmd = f.command(float(x), float(y), 0.0)
    assert cmd is None
