"""A small synthetic frame for `semnav frame`: a LiDAR cloud, a rendered image and a calibration.

The scene, in the base frame: flat ground, a 1 m high block 5-5.6 m ahead on the left half of the
path, a tree canopy at 2.5 m over the right, and a handful of NaN returns. The image is rendered with
the config's camera: a 1 m checkerboard on the ground, the block in brown, sky above the horizon.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import yaml

from semnav.camera import CameraModel
from semnav.config.schema import CameraConfig, LidarConfig

BLOCK_X = (5.0, 5.6)
BLOCK_Y = (-0.5, 3.0)
BLOCK_H = 1.0


def scene_cloud_base(rng: np.random.Generator, n_ground: int = 60_000) -> np.ndarray:
    """(N, 4) x y z intensity in the base frame."""
    r = np.sqrt(rng.uniform(2.5**2, 20.0**2, n_ground))
    a = rng.uniform(-np.pi, np.pi, n_ground)
    ground = np.stack(
        [r * np.cos(a), r * np.sin(a), rng.normal(0, 0.01, n_ground), rng.uniform(0, 1, n_ground)], 1
    )
    bx, by, bz = np.meshgrid(np.arange(*BLOCK_X, 0.05), np.arange(*BLOCK_Y, 0.05), np.arange(0, BLOCK_H, 0.1))
    block = np.stack([bx.ravel(), by.ravel(), bz.ravel(), np.full(bx.size, 0.5)], 1)
    cx, cy = np.meshgrid(np.arange(3.0, 7.0, 0.1), np.arange(-4.0, -1.0, 0.1))
    canopy = np.stack([cx.ravel(), cy.ravel(), np.full(cx.size, 2.5), np.full(cx.size, 0.2)], 1)
    bad = np.full((5, 4), np.nan)
    return np.concatenate([ground, block, canopy, bad]).astype(np.float32)


def render_image(camera: CameraModel) -> np.ndarray:
    """(H, W, 3) BGR: ground checkerboard, sky, the block."""
    rays = camera.pixel_rays()  # (H, W, 3)
    c = camera.center_robot
    ground = rays[..., 2] < -1e-6
    t = np.where(ground, -c[2] / np.minimum(rays[..., 2], -1e-6), 0.0)  # ray length to z = 0
    gx = c[0] + t * rays[..., 0]
    gy = c[1] + t * rays[..., 1]
    checker = (np.floor(gx) + np.floor(gy)) % 2 == 0
    img = np.empty(rays.shape, np.uint8)
    img[:] = (235, 206, 135)  # sky
    img[ground & checker] = (150, 150, 150)
    img[ground & ~checker] = (80, 140, 80)
    x0, x1 = BLOCK_X
    y0, y1 = BLOCK_Y
    corners = np.array([[x, y, z] for x in (x0, x1) for y in (y0, y1) for z in (0.0, BLOCK_H)])
    proj = camera.project(corners)
    hull = cv2.convexHull(np.round(proj.uv).astype(np.int32))
    cv2.fillConvexPoly(img, hull, (40, 70, 120))
    return img


def write_frame(directory: Path, seed: int = 0) -> dict[str, Path]:
    """Write cloud.bin (KITTI layout, LiDAR frame), image.png, calib.yaml and calib.txt (KITTI)."""
    directory.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    cam_cfg = CameraConfig()
    camera = CameraModel.from_config(cam_cfg)
    T_base_lidar = np.asarray(LidarConfig().T_base_lidar)
    base = scene_cloud_base(rng)
    T_lidar_base = np.linalg.inv(T_base_lidar)
    lidar = base.copy()
    lidar[:, :3] = base[:, :3] @ T_lidar_base[:3, :3].T + T_lidar_base[:3, 3]
    paths = {
        "cloud": directory / "cloud.bin",
        "image": directory / "image.png",
        "calib_yaml": directory / "calib.yaml",
        "calib_txt": directory / "calib.txt",
    }
    lidar.astype(np.float32).tofile(paths["cloud"])
    cv2.imwrite(str(paths["image"]), render_image(camera))
    T_cam_lidar = np.asarray(cam_cfg.T_rc) @ T_base_lidar
    paths["calib_yaml"].write_text(
        yaml.safe_dump(
            {
                "K": camera.K.tolist(),
                "distortion": list(cam_cfg.distortion),
                "T_lidar_to_camera": T_cam_lidar.tolist(),
                "width": cam_cfg.width_px,
                "height": cam_cfg.height_px,
            }
        )
    )
    P2 = np.hstack([camera.K, np.zeros((3, 1))])
    txt = [
        "P2: " + " ".join(f"{v:.9e}" for v in P2.ravel()),
        "R0_rect: " + " ".join(f"{v:.9e}" for v in np.eye(3).ravel()),
        "Tr_velo_to_cam: " + " ".join(f"{v:.9e}" for v in T_cam_lidar[:3].ravel()),
    ]
    paths["calib_txt"].write_text("\n".join(txt) + "\n")
    return paths
