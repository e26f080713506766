from __future__ import annotations

import numpy as np
import pytest

from semnav.camera import CameraModel
from semnav.config import RootConfig
from semnav.sim.camera_render import CameraRenderer, scaled_camera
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


def test_class_only_render_equals_full_render(cfg: RootConfig) -> None:
    from semnav.sim.worldgen import generate_world

    world = generate_world(cfg.sim, "campus", 3, size_m=40.0)
    line = world.walkways[0]
    x, y = (float(v) for v in line[len(line) // 2])
    cam = scaled_camera(CameraModel.from_config(cfg.camera), 0.25)
    r = CameraRenderer(cam, cfg.sim)
    full = r.render(world, (x, y, 0.3), 2.0)
    light = r.render(world, (x, y, 0.3), 2.0, rgb=False)
    assert light.rgb is None and full.rgb is not None
    np.testing.assert_array_equal(light.classes, full.classes)
    np.testing.assert_array_equal(light.depth_m, full.depth_m)
    np.testing.assert_array_equal(r.render_classes(world, (x, y, 0.3), 2.0), full.classes)
    assert len(np.unique(full.classes)) >= 3  # a real view, not an empty one


def test_scaled_camera_keeps_the_geometry(cfg: RootConfig) -> None:
    cam = CameraModel.from_config(cfg.camera)
    half = scaled_camera(cam, 0.5)
    assert half.image_shape == (cam.height_px // 2, cam.width_px // 2)
    p = np.array([[6.0, 1.5, -0.4], [12.0, -2.0, 1.0]])  # robot-frame points
    np.testing.assert_allclose(half.project(p).uv, (cam.project(p).uv + 0.5) * 0.5 - 0.5, atol=1e-6)
    # The downscaled render is the full one seen at half resolution: the marker still lands there.
    world, pose = _marker_world()
    frame = CameraRenderer(half, cfg.sim).render(world, pose)
    u, v = half.project(np.array([[8.0, 1.0, 0.0]])).uv[0]
    rows, cols = np.nonzero(frame.classes == SimClass.SAND)
    assert rows.size >= 1
    assert abs(cols.mean() - u) < 1.0 and abs(rows.mean() - v) < 1.0
    for bad in (0.0, -1.0, 5.0):
        with pytest.raises(ValueError, match="factor"):
            scaled_camera(cam, bad)


def test_frame_depth_alias(cfg: RootConfig) -> None:
    cam = scaled_camera(CameraModel.from_config(cfg.camera), 0.1)
    frame = CameraRenderer(cam, cfg.sim).render(flat_world(20.0), (10.0, 10.0, 0.0), rgb=False)
    assert frame.depth is frame.depth_m and frame.rgb is None
