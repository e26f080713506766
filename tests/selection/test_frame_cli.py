"""`semnav frame` end to end on a synthetic frame generated here."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from semnav.cli import main
from semnav.io import parse_pose, read_cloud
from semnav.io.clouds import read_pcd

from .synthetic_frame import BLOCK_X, write_frame


@pytest.fixture(scope="module")
def frame(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    return write_frame(tmp_path_factory.mktemp("frame"))


def _run(frame: dict[str, Path], out: Path, *extra: str) -> dict:
    js = out / "frame.json"
    rc = main(
        ["frame", "--cloud", str(frame["cloud"]), "--image", str(frame["image"]), "--goal", "12,3",
         "--out-dir", str(out), "--json", str(js), *extra]
    )  # fmt: skip
    assert rc == 0
    return json.loads(js.read_text())


def test_frame_writes_json_schema_and_pictures(frame: dict[str, Path], tmp_path: Path, capsys) -> None:
    doc = _run(frame, tmp_path, "--calib", str(frame["calib_yaml"]))
    assert set(doc) == {
        "candidates", "selected", "elevation", "segmenter", "waypoints_frame", "inputs", "warnings"
    }  # fmt: skip
    assert doc["warnings"] == []
    assert doc["segmenter"] == "flat (no segmentation)"
    assert set(doc["elevation"]) == {"known_fraction"} and 0 < doc["elevation"]["known_fraction"] < 1
    cands = doc["candidates"]
    assert len(cands) == 200
    for c in cands:
        assert set(c) == {"feasible", "first_collision", "semantic_cost", "goal_cost", "waypoints"}
        assert (c["first_collision"] is None) == c["feasible"]
    # The block 5 m ahead stops the straight arcs but not all of them.
    assert 0 < sum(c["feasible"] for c in cands) < 200
    sel = doc["selected"]
    assert sel is not None and cands[sel]["feasible"]
    totals = [c["semantic_cost"] + c["goal_cost"] for c in cands]
    assert totals[sel] == pytest.approx(min(t for t, c in zip(totals, cands, strict=True) if c["feasible"]))
    out = capsys.readouterr().out
    assert "FLAT" in out and "no segmentation model" in out and "nonfinite 5" in out
    for name in ("overlay.png", "elevation.png"):
        img = cv2.imread(str(tmp_path / name))
        assert img is not None and img.std() > 10
    assert cv2.imread(str(tmp_path / "overlay.png")).shape == (480, 640, 3)


def test_kitti_calib_matches_yaml(frame: dict[str, Path], tmp_path: Path) -> None:
    a = _run(frame, tmp_path / "a", "--calib", str(frame["calib_yaml"]))
    b = _run(frame, tmp_path / "b", "--calib", str(frame["calib_txt"]))
    assert a.pop("inputs")["calib"] != b.pop("inputs")["calib"]
    assert a == b


def test_cost_image_changes_the_choice(frame: dict[str, Path], tmp_path: Path) -> None:
    flat = _run(frame, tmp_path / "flat", "--calib", str(frame["calib_yaml"]))
    # Grass (cost 2) right of column 380, where the flat map's choice runs: it now goes left.
    cost = np.zeros((480, 640), np.float32)
    cost[:, 380:] = 2.0
    np.save(tmp_path / "cost.npy", cost)
    doc = _run(
        frame,
        tmp_path / "cost",
        "--calib",
        str(frame["calib_yaml"]),
        "--cost-image",
        str(tmp_path / "cost.npy"),
    )
    assert doc["selected"] != flat["selected"]
    assert [c["feasible"] for c in doc["candidates"]] == [c["feasible"] for c in flat["candidates"]]


def test_bad_inputs_exit_2(frame: dict[str, Path], tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.bin"
    np.zeros(7, np.float32).tofile(bad)
    rc = main(["frame", "--cloud", str(bad), "--image", str(frame["image"]), "--out-dir", str(tmp_path)])
    assert rc == 2 and "multiple of 4" in capsys.readouterr().err
    rc = main(["frame", "--cloud", str(frame["cloud"]), "--image", str(frame["image"]), "--goal", "1"])
    assert rc == 2 and "--goal" in capsys.readouterr().err
    npy = tmp_path / "flat.npy"
    np.save(npy, np.zeros((10, 2), np.float32))
    with pytest.raises(ValueError, match=r"expected shape \(N, >=3\), got \(10, 2\)"):
        read_cloud(npy)


def test_checkpoint_hook_reports_missing_file(frame: dict[str, Path], tmp_path: Path) -> None:
    rc_or_exc: object
    try:
        rc_or_exc = main(
            ["frame", "--cloud", str(frame["cloud"]), "--image", str(frame["image"]),
             "--checkpoint", str(tmp_path / "nope"), "--out-dir", str(tmp_path)]
        )  # fmt: skip
    except (FileNotFoundError, ValueError) as exc:  # the model package's own clear error
        rc_or_exc = exc
    assert rc_or_exc != 0


def test_pcd_ascii_and_binary(tmp_path: Path) -> None:
    pts = np.array([[1.0, 2.0, 3.0, 0.5], [4.0, 5.0, 6.0, 0.25]], np.float32)
    head = "VERSION .7\nFIELDS x y z intensity\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\nWIDTH 2\nHEIGHT 1\nPOINTS 2\n"
    (tmp_path / "a.pcd").write_text(
        head + "DATA ascii\n" + "\n".join(" ".join(map(str, r)) for r in pts) + "\n"
    )
    (tmp_path / "b.pcd").write_bytes((head + "DATA binary\n").encode() + pts.tobytes())
    np.testing.assert_allclose(read_pcd(tmp_path / "a.pcd"), pts)
    np.testing.assert_allclose(read_cloud(tmp_path / "b.pcd"), pts)


def test_parse_pose() -> None:
    T = parse_pose("1,2,3,0,0,90")
    np.testing.assert_allclose(T @ [1.0, 0.0, 0.0, 1.0], [1.0, 3.0, 3.0, 1.0], atol=1e-12)
    assert BLOCK_X[0] > 0


def test_oracle_segmenter_from_gt_classes_file(frame: dict[str, Path], tmp_path: Path, capsys) -> None:
    # Ground truth: sim class "pavement" (id 1) everywhere but "wall" (id 10) on the right half.
    from semnav.sim.classes import CLASS_NAMES

    gt = np.full((480, 640), CLASS_NAMES.index("pavement"), np.uint8)
    gt[:, 320:] = CLASS_NAMES.index("wall")
    cv2.imwrite(str(tmp_path / "gt.png"), gt)
    doc = _run(
        frame, tmp_path, "--calib", str(frame["calib_yaml"]), "--segmenter", "oracle",
        "--gt-classes", str(tmp_path / "gt.png"), "--set", "segmentation.oracle.pixel_flip_prob=0",
        "--set", "segmentation.oracle.blobs_per_frame=0", "--set", "segmentation.oracle.confusion_prob=0",
    )  # fmt: skip
    assert doc["segmenter"] == "oracle (ground truth + noise)"
    out = capsys.readouterr().out
    assert "cost map: oracle (ground truth + noise)" in out and "0 pixels flipped" in out
    costmap = cv2.imread(str(tmp_path / "costmap.png"))
    assert costmap is not None and costmap.shape == (480, 640, 3)
    # Paths to the left (pavement, cost 0) are cheaper than those to the right (wall, cost 3).
    sel = doc["candidates"][doc["selected"]]
    assert sel["semantic_cost"] < max(c["semantic_cost"] for c in doc["candidates"])


def test_a_hole_in_view_costs_the_paths_over_it(frame: dict[str, Path], tmp_path: Path, capsys) -> None:
    from semnav.sim.classes import CLASS_NAMES

    gt = np.full((480, 640), CLASS_NAMES.index("pavement"), np.uint8)
    gt[300:350, 380:470] = CLASS_NAMES.index("hole")  # on the ground ahead, right of the centre line
    cv2.imwrite(str(tmp_path / "gt.png"), gt)
    args = (
        "--calib", str(frame["calib_yaml"]), "--segmenter", "oracle", "--gt-classes", str(tmp_path / "gt.png"),
        "--set", "segmentation.oracle.pixel_flip_prob=0", "--set", "segmentation.oracle.blobs_per_frame=0",
        "--set", "segmentation.oracle.confusion_prob=0",
    )  # fmt: skip
    holed = _run(frame, tmp_path, *args)
    out = capsys.readouterr().out
    n_cells = int(out.split("keep-out: ")[1].split()[0])
    assert n_cells > 50
    paper = _run(frame, tmp_path, *args, "--set", "selection.keep_out_classes=[]")
    assert "keep-out:" not in capsys.readouterr().out
    sem = np.array([c["semantic_cost"] for c in holed["candidates"]])
    sem_paper = np.array([c["semantic_cost"] for c in paper["candidates"]])
    over = sem > sem_paper + 1.0  # the candidates whose path crosses the hole pay the keep-out cost
    assert 0 < over.sum() < len(sem)
    assert not over[holed["selected"]]


def test_oracle_needs_ground_truth(frame: dict[str, Path], tmp_path: Path, capsys) -> None:
    rc = main(
        ["frame", "--cloud", str(frame["cloud"]), "--image", str(frame["image"]), "--calib",
         str(frame["calib_yaml"]), "--segmenter", "oracle", "--out-dir", str(tmp_path)]
    )  # fmt: skip
    assert rc == 2 and "needs ground-truth classes" in capsys.readouterr().err


def test_a_class_set_the_config_would_refuse_is_refused(
    frame: dict[str, Path], tmp_path: Path, capsys
) -> None:
    """--classes go through the config's prompt-set validator, as a live update does."""
    from semnav.sim.classes import CLASS_NAMES

    gt = np.full((480, 640), CLASS_NAMES.index("pavement"), np.uint8)
    cv2.imwrite(str(tmp_path / "gt.png"), gt)
    base = ["frame", "--cloud", str(frame["cloud"]), "--image", str(frame["image"]), "--calib",
            str(frame["calib_yaml"]), "--segmenter", "oracle", "--gt-classes", str(tmp_path / "gt.png"),
            "--out-dir", str(tmp_path)]  # fmt: skip
    assert main([*base, "--classes", "pavement=0,grass=2"]) == 2  # drops the keep-out class hole
    err = capsys.readouterr().err
    assert "classes:" in err and "hole" in err


def test_clipseg_without_weights_says_how_to_provide_them(
    frame: dict[str, Path], tmp_path: Path, capsys
) -> None:
    rc = main(
        ["frame", "--cloud", str(frame["cloud"]), "--image", str(frame["image"]), "--calib",
         str(frame["calib_yaml"]), "--segmenter", "clipseg", "--out-dir", str(tmp_path),
         "--set", f"segmentation.clipseg.model={tmp_path / 'no-such-model'}"]
    )  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 2 and "does not exist" in err and "semnav models fetch" in err and "--random-weights" in err


def test_sim_frame_with_the_oracle(tmp_path: Path, capsys) -> None:
    js = tmp_path / "sim.json"
    rc = main(["frame", "--sim", "3", "--segmenter", "oracle", "--goal", "12,2", "--out-dir", str(tmp_path),
               "--json", str(js)])  # fmt: skip
    assert rc == 0
    doc = json.loads(js.read_text())
    assert doc["segmenter"] == "oracle (ground truth + noise)" and len(doc["candidates"]) == 200
    assert doc["elevation"]["known_fraction"] > 0.05
    assert "sim frame: seed 3" in capsys.readouterr().out
    for name in ("overlay.png", "elevation.png", "costmap.png"):
        img = cv2.imread(str(tmp_path / name))
        assert img is not None and img.std() > 10


# --------------------------------------------------------------------------------------------------
# Real-file inputs, extrinsics, recordings, the overlay's validity (semnav.io)
# --------------------------------------------------------------------------------------------------
def _same_run(a: dict, b: dict) -> None:
    """Two runs agree on every candidate, whatever their inputs were."""
    a, b = dict(a), dict(b)
    a.pop("inputs"), b.pop("inputs")
    assert a == b


def test_json_waypoints_are_the_candidates_in_metres_in_the_base_frame(
    frame: dict[str, Path], tmp_path: Path
) -> None:
    from semnav.config import load_config
    from semnav.selection.pipeline import default_candidates

    doc = _run(frame, tmp_path, "--calib", str(frame["calib_yaml"]))
    wp = np.array([c["waypoints"] for c in doc["candidates"]])
    assert wp.shape == (200, 12, 2) and doc["waypoints_frame"].startswith("base")
    np.testing.assert_allclose(wp, default_candidates(load_config(None, [])), atol=1e-4)
    # A blocked candidate's first collision indexes the waypoint at the block.
    blocked = next(c for c in doc["candidates"] if not c["feasible"])
    x_hit = blocked["waypoints"][blocked["first_collision"]][0]
    assert BLOCK_X[0] - 1.5 < x_hit < BLOCK_X[1] + 1.5  # the block, 5-5.6 m ahead


def _cam_to_lidar_quaternion(frame: dict[str, Path]) -> str:
    """The camera optical frame in the LiDAR frame as tf prints it: x y z qx qy qz qw."""
    import yaml
    from scipy.spatial.transform import Rotation

    T_cam_lidar = np.array(yaml.safe_load(frame["calib_yaml"].read_text())["T_lidar_to_camera"])
    T_lidar_cam = np.linalg.inv(T_cam_lidar)
    q = Rotation.from_matrix(T_lidar_cam[:3, :3]).as_quat()
    return " ".join(repr(float(v)) for v in (*T_lidar_cam[:3, 3], *q))


def _camera_info_yaml(path: Path) -> Path:
    from semnav.config.schema import CameraConfig

    c = CameraConfig()
    path.write_text(
        f"image_width: {c.width_px}\nimage_height: {c.height_px}\ncamera_name: front\n"
        f"camera_matrix:\n  rows: 3\n  cols: 3\n  data: [{c.fx}, 0.0, {c.cx}, 0.0, {c.fy}, {c.cy}, 0.0, 0.0, 1.0]\n"
        f"distortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  data: {list(c.distortion)}\n"
        "rectification_matrix:\n  rows: 3\n  cols: 3\n  data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]\n"
        f"projection_matrix:\n  rows: 3\n  cols: 4\n  data: [{c.fx}, 0.0, {c.cx}, 0.0, 0.0, {c.fy}, {c.cy}, 0.0, "
        "0.0, 0.0, 1.0, 0.0]\n"
    )
    return path


def test_camera_info_yaml_with_a_tf_pose_matches_the_4x4_calib(
    frame: dict[str, Path], tmp_path: Path
) -> None:
    ref = _run(frame, tmp_path / "ref", "--calib", str(frame["calib_yaml"]))
    info = _camera_info_yaml(tmp_path / "camera_info.txt")
    doc = _run(frame, tmp_path / "q", "--calib", str(info), "--cam-to-lidar", _cam_to_lidar_quaternion(frame))
    _same_run(ref, doc)
    # The same cloud as a binary PLY reads to the same result.
    pts = np.fromfile(frame["cloud"], np.float32).reshape(-1, 4)
    head = f"ply\nformat binary_little_endian 1.0\nelement vertex {len(pts)}\n" + "".join(
        f"property float {n}\n" for n in ("x", "y", "z", "intensity")
    )
    (tmp_path / "cloud.ply").write_bytes((head + "end_header\n").encode() + pts.tobytes())
    js = tmp_path / "ply.json"
    rc = main(
        ["frame", "--cloud", str(tmp_path / "cloud.ply"), "--image", str(frame["image"]), "--goal", "12,3",
         "--calib", str(frame["calib_yaml"]), "--out-dir", str(tmp_path / "ply"), "--json", str(js)]
    )  # fmt: skip
    assert rc == 0
    _same_run(ref, json.loads(js.read_text()))


def test_backwards_lidar_x_warns_and_yaw_180_fixes_it(frame: dict[str, Path], tmp_path: Path, capsys) -> None:
    """The Ouster case: the cloud and the camera pose are in a LiDAR frame whose x points backwards;
    a --lidar-to-base without the 180 deg yaw puts the camera looking backwards."""
    from semnav.config.schema import LidarConfig

    flip = np.diag([-1.0, -1.0, 1.0, 1.0])  # yaw 180: ouster frame <- the synthetic LiDAR frame
    pts = np.fromfile(frame["cloud"], np.float32).reshape(-1, 4)
    pts[:, :3] = pts[:, :3] @ flip[:3, :3].T
    pts.tofile(tmp_path / "ouster.bin")
    import yaml

    T_cam_lidar = np.array(yaml.safe_load(frame["calib_yaml"].read_text())["T_lidar_to_camera"])
    T_ouster_cam = flip @ np.linalg.inv(T_cam_lidar)
    (tmp_path / "cam.yaml").write_text(yaml.safe_dump({"matrix": T_ouster_cam.tolist()}))
    xyz = np.asarray(LidarConfig().T_base_lidar)[:3, 3]
    assert np.allclose(np.asarray(LidarConfig().T_base_lidar)[:3, :3], np.eye(3))
    info = _camera_info_yaml(tmp_path / "info.yaml")

    def run(out: str, pose: str) -> dict:
        js = tmp_path / f"{out}.json"
        rc = main(
            ["frame", "--cloud", str(tmp_path / "ouster.bin"), "--image", str(frame["image"]), "--goal", "12,3",
             "--calib", str(info), "--cam-to-lidar", str(tmp_path / "cam.yaml"), "--lidar-to-base", pose,
             "--out-dir", str(tmp_path / out), "--json", str(js)]
        )  # fmt: skip
        assert rc == 0
        return json.loads(js.read_text())

    wrong = run("wrong", ",".join(map(str, xyz)))
    err = capsys.readouterr().err
    assert len(wrong["warnings"]) == 1 and "every candidate is behind the camera" in wrong["warnings"][0]
    assert "warning: every candidate is behind the camera" in err and "--lidar-to-base" in err
    img = cv2.imread(str(tmp_path / "wrong" / "overlay.png"))
    src = cv2.imread(str(frame["image"]))
    drawn = np.any(img != src, axis=2)
    assert not drawn[100:].any()  # below the label box: not one path pixel
    right = run("right", ",".join(map(str, (*xyz, 0, 0, 180))))
    assert right["warnings"] == []
    _same_run(right, _run(frame, tmp_path / "ref", "--calib", str(frame["calib_yaml"])))


def test_overlay_draws_nothing_past_the_distortion_fold() -> None:
    """A lens whose radial polynomial folds (k1 = -0.4: at r = 0.91, 42 deg off-axis) maps a path far to
    the side back into the image; those points are not valid and nothing is drawn there."""
    from types import SimpleNamespace

    from semnav.camera import CameraModel
    from semnav.cli.frame_draw import _densify, draw_overlay
    from semnav.config.schema import CameraConfig

    cam_cfg = CameraConfig(distortion=[-0.4, 0.0, 0.0, 0.0, 0.0])
    cam = CameraModel.from_config(cam_cfg)
    path = np.column_stack([np.linspace(3.0, 4.0, 12), np.linspace(0.0, 12.0, 12)])  # sweeping far left
    emap = SimpleNamespace(ground_height=lambda xy: np.zeros(len(np.atleast_2d(xy))))
    sel = SimpleNamespace(candidates=path[None], feasible=np.array([True]), selected=None, emap=emap)
    dense = _densify(path)
    proj = cam.project(np.column_stack([dense, np.zeros(len(dense))]))
    u, v = proj.uv[:, 0], proj.uv[:, 1]
    in_bounds = (u >= 0) & (u < 640) & (v >= 60) & (v < 480)
    folded = in_bounds & ~proj.valid & ~proj.behind_camera
    assert folded.sum() > 5 and proj.valid.sum() > 5  # the case exists: wrapped points land in the image
    black = np.zeros((480, 640, 3), np.uint8)
    img = draw_overlay(black, sel, cam, None, None)
    drawn = np.any(img != 0, axis=2)
    good = proj.uv[proj.valid]
    for uu, vv in proj.uv[folded]:
        if np.min(np.hypot(good[:, 0] - uu, good[:, 1] - vv)) > 10:  # away from the drawn segments
            assert not drawn[round(vv) - 1 : round(vv) + 2, round(uu) - 1 : round(uu) + 2].any()
    assert drawn[60:].sum() > 50  # the valid part is drawn


def test_mcap_at_takes_the_nearest_frame(frame: dict[str, Path], tmp_path: Path, capsys) -> None:
    from drivers import ros_codec as rc
    from semnav.config import load_config
    from semnav.messages import CameraImage, PointCloud
    from semnav.recording import Recorder
    from semnav.replay.recorded_config import recording_metadata

    # A semnav recording at 10 Hz, no camera_info: the scene is cloud 1 only, clouds 0 and 2 have
    # no block (every arc free). Topics and config as the runtime's recording tap writes them.
    scene = np.fromfile(frame["cloud"], np.float32).reshape(-1, 4)
    ground_only = scene[scene[:, 2] < np.nanmin(scene[:, 2]) + 0.3]
    rgb = np.ascontiguousarray(cv2.imread(str(frame["image"]))[..., ::-1])
    r = Recorder(tmp_path / "rec", rotate_s=1e6, metadata=recording_metadata(load_config(None, []))).start()
    t0_ns = 1_750_000_000 * 10**9
    for i, cloud in enumerate((ground_only, scene, ground_only)):
        t_ns = t0_ns + i * 10**8
        assert r.write(
            "/ouster/points",
            rc.POINTCLOUD2,
            rc.encode_pointcloud2(PointCloud(cloud, 0.1 * i, "os_sensor")),
            t_ns,
        )
        assert r.write("/camera/image_raw", rc.IMAGE, rc.encode_image(CameraImage(rgb, 0.1 * i)), t_ns)
    assert r.close()
    (rec,) = r.files

    def run(at: str, *extra: str) -> dict:
        js = tmp_path / f"at{at}.json"
        assert main(["frame", "--mcap", str(rec), "--at", at, "--goal", "12,3", "--out-dir", str(tmp_path / at),
                     "--json", str(js), *extra]) == 0  # fmt: skip
        return json.loads(js.read_text())

    mid = run("0.12")
    out = capsys.readouterr().out
    assert (
        "cloud /ouster/points at 0.100 s" in out
        and "camera_info none" in out
        and "extrinsics: config camera.T_rc" in out
    )
    assert (
        mid["inputs"]["cloud_at_s"] == pytest.approx(0.1)
        and mid["inputs"]["topics"]["image"] == "/camera/image_raw"
    )
    _same_run(mid, _run(frame, tmp_path / "files", "--calib", str(frame["calib_yaml"])))
    # Cloud 0 is the scene with its block cut out: the block's shadow is a void in the ground
    # returns with nothing in front, what the LiDAR-only holes (the default) read as a drop; with
    # unknown.mode free every arc is free there.
    early = run("0.04", "--set", "collision.unknown.mode=free")
    assert early["inputs"]["cloud_at_s"] == 0.0 and all(c["feasible"] for c in early["candidates"])
    # A recording without a cloud topic names what it has.
    rc2 = main(
        [
            "frame",
            "--mcap",
            str(rec),
            "--at",
            "0",
            "--cloud-topic",
            "/velodyne_points",
            "--out-dir",
            str(tmp_path),
        ]
    )
    err = capsys.readouterr().err
    assert rc2 == 2 and "/velodyne_points: the recording has no such topic" in err and "/ouster/points" in err
    rc3 = main(["frame", "--mcap", str(rec), "--out-dir", str(tmp_path)])
    assert rc3 == 2 and "--mcap FILE and --at SECONDS go together" in capsys.readouterr().err


def test_plain_ros2_mcap_with_a_fisheye_camera_info(frame: dict[str, Path], tmp_path: Path, capsys) -> None:
    """Any ROS 2 MCAP: topics found by type, the camera_info's equidistant lens, a tf pose."""
    from semnav.config.schema import CameraConfig

    from ..io.mcap_files import write_ros2_mcap

    c = CameraConfig()
    K = np.array([[c.fx, 0.0, c.cx], [0.0, c.fy, c.cy], [0.0, 0.0, 1.0]])
    scene = np.fromfile(frame["cloud"], np.float32).reshape(-1, 4)
    bag = write_ros2_mcap(
        tmp_path / "bag.mcap", scene, cv2.imread(str(frame["image"])), [0.0, 0.1], [0.0, 0.1],
        K=K, distortion_model="equidistant", D=np.array([0.02, -0.01, 0.0, 0.0]),
    )  # fmt: skip
    js = tmp_path / "bag.json"
    rc = main(
        ["frame", "--mcap", str(bag), "--at", "0.08", "--goal", "12,3", "--cam-to-lidar",
         _cam_to_lidar_quaternion(frame), "--out-dir", str(tmp_path / "bag"), "--json", str(js)]
    )  # fmt: skip
    assert rc == 0
    out = capsys.readouterr().out
    assert (
        "camera: camera_info topic /cam/camera_info, equidistant" in out
        and "extrinsics: --cam-to-lidar" in out
    )
    doc = json.loads(js.read_text())
    assert doc["inputs"]["topics"] == {
        "cloud": "/lidar/points", "image": "/cam/image_raw/compressed", "camera_info": "/cam/camera_info"
    }  # fmt: skip
    assert doc["inputs"]["cloud_at_s"] == pytest.approx(0.1) and doc["warnings"] == []
    ref = _run(frame, tmp_path / "ref", "--calib", str(frame["calib_yaml"]))
    assert [c["feasible"] for c in doc["candidates"]] == [c["feasible"] for c in ref["candidates"]]
