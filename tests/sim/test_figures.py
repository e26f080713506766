from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from semnav.cli import main as cli_main
from semnav.config import RootConfig
from semnav.sim.camera_render import CameraFrame
from semnav.sim.classes import ClassTable, SimClass
from semnav.sim.figures import camera_figure, lidar_figure, lidar_range_image
from semnav.sim.lidar import LidarScan
from semnav.sim.world import World


def test_world_command_writes_world_and_pictures(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "w"
    assert cli_main(["world", "--profile", "unseen", "--seed", "2", "--size", "40", "--out", str(out)]) == 0
    assert "walkways" in capsys.readouterr().out
    world = World.load(out / "world")
    assert world.shape == (400, 400) and world.meta  # npz + JSON round trip
    top = cv2.imread(str(out / "topdown.png"))
    assert top is not None and top.shape[0] == top.shape[1] == 400
    cam = cv2.imread(str(out / "camera.png"))
    assert cam is not None and cam.shape == (480, 2 * 640 + 4, 3)
    for name in ("lidar.png", "lidar_height.png", "lidar_range.png"):
        assert cv2.imread(str(out / name)) is not None
    views = json.loads((out / "views.json").read_text())
    assert views["lidar_returns"] > 10_000 and "sky" in views["camera_classes"]
    # Drawing a saved world needs no generation and writes no world files.
    again = tmp_path / "again"
    assert cli_main(["world", "--load", str(out / "world"), "--out", str(again), "--no-views"]) == 0
    assert (again / "topdown.png").exists() and not (again / "world.npz").exists()


def test_world_command_rejects_unknown_profile(tmp_path: Path) -> None:
    assert cli_main(["world", "--profile", "nope", "--out", str(tmp_path)]) == 2


def test_figures(cfg: RootConfig) -> None:
    table = ClassTable(cfg.sim)
    cls = np.full((4, 6), SimClass.GRASS, dtype=np.uint8)
    frame = CameraFrame(np.zeros((4, 6, 3), np.uint8), cls, np.ones((4, 6), np.float32))
    fig = camera_figure(frame, table)
    assert fig.shape == (4, 16, 3)
    assert (fig[0, 10] == (np.clip(table.rgb[SimClass.GRASS], 0, 1) * 255).astype(np.uint8)).all()
    with pytest.raises(ValueError, match="rgb=False"):
        camera_figure(CameraFrame(None, cls, frame.depth_m), table)
    pts = np.array([[10.0, 0.0, 0.0, 0.5], [0.0, -10.0, 1.0, 0.5]], dtype=np.float32)
    scan = LidarScan(
        pts,
        np.array([SimClass.WALL, SimClass.TREE], np.uint8),
        np.array([3, 40], np.uint16),
        np.array([0, 768], np.uint16),
        np.array([10.0, 10.0], np.float32),
    )
    img = lidar_figure(scan, table, extent_m=20.0, px=200)
    assert img.shape == (200, 200, 3)
    assert (img[50, 100] != 24).any()  # 10 m ahead: up from the centre
    assert (img[100, 150] != 24).any()  # 10 m to the right (y = -10)
    with pytest.raises(ValueError, match="by must be"):
        lidar_figure(scan, table, by="intensity")
    rimg = lidar_range_image(scan, 64, 1024, 60.0)
    assert rimg.shape == (256, 1024, 3)
    assert rimg[3 * 4, 1024 - 1 - 512].any()  # forward column in the middle
