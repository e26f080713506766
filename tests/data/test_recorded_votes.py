"""Where a recorded drive's class votes land (semnav.data.recorded.build_drive_map): on the ground the
LiDAR measured, not on the plane z = 0 of the base frame, on a synthetic sloped scene recorded as
the robot records it (odometry, LiDAR, the simulator's class image)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drivers import ros_codec as rc
from drivers.topics import inputs
from semnav.camera import CameraModel
from semnav.config import RootConfig
from semnav.data.recorded import UNSEEN, build_drive_map, read_trajectory
from semnav.messages import ClassImage, Odometry, PointCloud
from semnav.recording import Recorder
from semnav.recording.reader import recording_files
from semnav.replay.runner import ReplayClock
from semnav.sim.classes import SimClass

STRIPE_M = 3.0  # pavement and grass stripes across the way ahead, this wide along x
WALL = (6.0, 6.6, -1.0, 1.0, 1.0)  # x0, x1, y0, y1 [m], height [m] of a wall ahead, where there is one


@dataclass(frozen=True)
class Scene:
    """Terrain z = ground(x) under stripes of pavement and grass, and optionally a wall ahead."""

    ground: Callable[[np.ndarray], np.ndarray]
    wall: bool = False

    def in_wall(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        x0, x1, y0, y1, _ = WALL
        return self.wall & (x >= x0) & (x < x1) & (y >= y0) & (y < y1)

    def surface(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return self.ground(x) + np.where(self.in_wall(x, y), WALL[4], 0.0)

    def class_at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        stripe = np.where((np.floor(x / STRIPE_M) % 2) == 0, SimClass.PAVEMENT, SimClass.GRASS)
        return np.where(self.in_wall(x, y), SimClass.WALL, stripe).astype(np.uint8)


def _render(cam: CameraModel, scene: Scene) -> np.ndarray:
    """(H, W) class image of the scene: each pixel's ray marched to the surface (sky if none)."""
    u, v = np.meshgrid(np.arange(cam.width_px), np.arange(cam.height_px))
    rays = cam.pixel_rays(np.stack([u.ravel(), v.ravel()], axis=1).astype(np.float64))  # (N, 3) robot
    c = cam.center_robot
    out = np.full(rays.shape[0], SimClass.SKY, np.uint8)
    alive = rays[:, 2] < 0.05  # rays at or above the horizon see the sky
    for t in np.arange(0.05, 40.0, 0.04):
        idx = np.flatnonzero(alive)
        if idx.size == 0:
            break
        p = c + t * rays[idx]
        hit = p[:, 2] <= scene.surface(p[:, 0], p[:, 1])
        out[idx[hit]] = scene.class_at(p[hit, 0], p[hit, 1])
        alive[idx[hit]] = False
    return out.reshape(cam.height_px, cam.width_px)


def _record(cfg: RootConfig, d: Path, scene: Scene) -> list[Path]:
    """2 s standing at the odometry origin: odometry at 20 Hz, a scan (returns every 0.25 m on the
    ground around the robot, and up the wall's faces) and a class image every 0.5 s."""
    cam = CameraModel.from_config(cfg.camera)
    img = _render(cam, scene)
    gx, gy = np.meshgrid(np.arange(-15.0, 18.0, 0.25), np.arange(-15.0, 15.0, 0.25))
    r = np.hypot(gx, gy)
    keep = (r > 1.5) & (r < 18.0)
    x, y = gx[keep], gy[keep]
    xyz = [np.stack([x, y, scene.ground(x)], axis=1)]
    w = scene.in_wall(x, y)
    for z in np.arange(0.25, WALL[4] + 0.01, 0.25):
        xyz.append(np.stack([x[w], y[w], scene.ground(x[w]) + z], axis=1))
    p = np.concatenate(xyz)
    pts = np.concatenate([p, np.full((len(p), 1), 0.5)], axis=1).astype(np.float32)
    t = inputs(cfg.zenoh)
    rec = Recorder.from_config(cfg.recording, ReplayClock(epoch0_s=0.0), prefix="slope")
    rec.directory = d
    rec.start()
    for k in range(41):
        s = 0.05 * k
        o = Odometry(0.0, 0.0, 0.0, 0.0, 0.0, s, "odom", "base_link")
        rec.write(t["odom"].topic, rc.ODOMETRY, rc.encode_odometry(o), round(s * 1e9))
        if k % 10 == 5:
            lidar, gt = t["lidar"], t["gt_classes"]
            rec.write(
                lidar.topic, lidar.ros_type, lidar.encode(PointCloud(pts, s, "base")), round(s * 1e9) + 1
            )
            rec.write(gt.topic, gt.ros_type, gt.encode(ClassImage(img, s)), round(s * 1e9) + 2)
    rec.close()
    return recording_files(d)


def _drive_map(cfg: RootConfig, tmp_path: Path, scene: Scene) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(classes, x, y) per cell of the scene's drive map (x, y: cell centres [m])."""
    files = _record(cfg, tmp_path, scene)
    dmap = build_drive_map(files, cfg, read_trajectory(files, cfg))
    h, w = dmap.shape
    ii, jj = np.mgrid[0:h, 0:w]
    x = dmap.origin_m[0] + (jj + 0.5) * dmap.resolution_m
    y = dmap.origin_m[1] + (ii + 0.5) * dmap.resolution_m
    return dmap.classes, x, y


def _vote_accuracy(cfg: RootConfig, tmp_path: Path, scene: Scene) -> tuple[float, float]:
    """(share of the classified cells 2.5-14 m ahead whose class is their true one, share of those
    cells classified), away from the stripes' borders."""
    cls, x, y = _drive_map(cfg, tmp_path, scene)
    border = np.abs(x / STRIPE_M - np.round(x / STRIPE_M)) * STRIPE_M < 0.3
    ahead = (x > 2.5) & (x < 14.0) & (np.abs(y) < 0.4 * x) & ~border
    seen = ahead & (cls != UNSEEN)
    right = seen & (cls == scene.class_at(x, y))
    return float(right.sum() / max(seen.sum(), 1)), float(seen.sum() / max(ahead.sum(), 1))


def test_votes_land_on_their_cells_on_flat_ground(cfg: RootConfig, tmp_path: Path) -> None:
    acc, seen = _vote_accuracy(cfg, tmp_path, Scene(np.zeros_like))
    assert seen > 0.9 and acc > 0.97


def test_votes_land_on_their_cells_on_a_slope(cfg: RootConfig, tmp_path: Path) -> None:
    """Uphill from 3 m ahead at 10 %: the ray of the pixel that shows ground 10 m ahead on z = 0
    meets the slope at ~6.4 m, so votes placed on z = 0 carry the near stripes' classes far out;
    placed on the measured ground they stay right."""
    acc, seen = _vote_accuracy(cfg, tmp_path, Scene(lambda x: 0.10 * np.maximum(x - 3.0, 0.0)))
    assert seen > 0.9 and acc > 0.95


def test_votes_land_on_their_cells_past_a_crest(cfg: RootConfig, tmp_path: Path) -> None:
    """Flat to 5 m ahead, then downhill at 4 %: the ray aimed at z = 0 10 m ahead meets the ground
    at ~21 m, so z = 0 votes carry the far stripes' classes in."""
    acc, _ = _vote_accuracy(cfg, tmp_path, Scene(lambda x: np.where(x < 5.0, 0.0, -0.04 * (x - 5.0))))
    assert acc > 0.95


def test_cells_hidden_behind_a_wall_get_no_votes(cfg: RootConfig, tmp_path: Path) -> None:
    """A 1 m wall 6 m ahead: the ground behind it is hidden from the camera. A vote placed there
    on z = 0 is the wall's (the ray to such a cell ends on the wall), which would make walkway
    behind every obstacle look strict; votes are cast only where the ray reaches the ground."""
    cls, x, y = _drive_map(cfg, tmp_path, Scene(np.zeros_like, wall=True))
    behind = (x > WALL[1] + 0.3) & (x < 8.5) & (np.abs(y) < 0.6)
    assert behind.sum() > 20
    assert (cls[behind] == SimClass.WALL).mean() < 0.05
    front = (x > 3.0) & (x < WALL[0] - 0.3) & (np.abs(y) < 0.6)
    assert (cls[front] == Scene(np.zeros_like).class_at(x[front], y[front])).mean() > 0.95
