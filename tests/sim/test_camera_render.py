from __future__ import annotations

import numpy as np

from semnav.camera import CameraModel
from semnav.config import RootConfig
from semnav.sim.camera_render import CameraRenderer
from semnav.sim.classes import SimClass
from semnav.sim.world import flat_world


def _marker_world() -> tuple:
    world = flat_world(40.0)
    res = world.resolution_m
    # A 0.4 m x 0.4 m sand patch centred at world (28.0, 21.0); the robot sits at (20, 20) facing +x.
    i0, j0 = round(20.8 / res), round(27.8 / res)
    world.cls[i0 : i0 + 4, j0 : j0 + 4] = SimClass.SAND
    return world, (20.0, 20.0, 0.0)


def test_rendered_marker_lands_where_projection_puts_it(cfg: RootConfig) -> None:
    cam = CameraModel.from_config(cfg.camera)
    world, pose = _marker_world()
    frame = CameraRenderer(cam, cfg.sim).render(world, pose)
    proj = cam.project(np.array([[8.0, 1.0, 0.0]]))  # the marker centre in the robot frame
    assert proj.valid[0]
    u, v = proj.uv[0]
    rows, cols = np.nonzero(frame.classes == SimClass.SAND)
    assert rows.size > 4
    assert frame.classes[round(v), round(u)] == SimClass.SAND
    assert abs(cols.mean() - u) < 1.5 and abs(rows.mean() - v) < 1.5


def test_rendered_marker_with_lens_distortion(cfg: RootConfig) -> None:
    cam_cfg = cfg.camera.model_copy(update={"distortion": [-0.25, 0.08, 0.001, -0.001, 0.0]})
    cam = CameraModel.from_config(cam_cfg)
    world, pose = _marker_world()
    frame = CameraRenderer(cam, cfg.sim).render(world, pose)
    u, v = cam.project(np.array([[8.0, 1.0, 0.0]])).uv[0]
    rows, cols = np.nonzero(frame.classes == SimClass.SAND)
    assert abs(cols.mean() - u) < 1.5 and abs(rows.mean() - v) < 1.5


def test_sky_above_horizon_and_depth(cfg: RootConfig) -> None:
    cam = CameraModel.from_config(cfg.camera)
    world = flat_world(60.0)
    frame = CameraRenderer(cam, cfg.sim).render(world, (30.0, 30.0, 0.0))
    assert frame.rgb.shape == (cfg.camera.height_px, cfg.camera.width_px, 3)
    assert (frame.classes[0] == SimClass.SKY).all()
    assert (frame.classes[-1] == SimClass.PAVEMENT).all()
    assert np.isinf(frame.depth_m[0]).all()
    # Bottom-centre pixel: depth equals the distance to where its ray meets the ground.
    h, w = cam.image_shape
    ray = cam.pixel_rays(np.array([[w / 2, h - 1.0]]))[0]
    c = cam.center_robot
    expected = -c[2] / ray[2]
    assert abs(frame.depth_m[h - 1, w // 2] - expected) < 0.1
    # Sky and ground look different.
    assert np.abs(frame.rgb[0].astype(int).mean(0) - frame.rgb[-1].astype(int).mean(0)).sum() > 60
