"""The camera model: projection, flags, pixel rays, distortion round trip."""

from __future__ import annotations

import numpy as np
import pytest

from semnav.camera import CameraModel
from semnav.config.schema import CameraConfig


def _cam(distortion=(0.0, 0.0, 0.0, 0.0, 0.0)) -> CameraModel:
    cfg = CameraConfig(distortion=list(distortion))
    return CameraModel.from_config(cfg)


def test_default_extrinsics_centre_and_axis() -> None:
    cam = _cam()
    # Config says: 0.35 m ahead, 0.9 m up, pitched 8 deg down.
    np.testing.assert_allclose(cam.center_robot, [0.35, 0.0, 0.9], atol=1e-5)
    # The optical axis through the principal point looks forward and 8 deg down.
    ray = cam.pixel_rays(np.array([[320.0, 240.0]]))[0]
    np.testing.assert_allclose(ray, [np.cos(np.radians(8)), 0.0, -np.sin(np.radians(8))], atol=1e-5)


def test_project_pinhole_known_point() -> None:
    T = np.eye(4)
    T[:3, :3] = [[0, -1, 0], [0, 0, -1], [1, 0, 0]]  # robot x fwd -> optical z
    cam = CameraModel([[100, 0, 50], [0, 100, 40], [0, 0, 1]], np.zeros(5), T, 100, 80)
    uv, valid, depth = cam.project([[2.0, 0.5, -0.2], [2.0, 0.0, 0.0]])
    # x_cam = -y = -0.5, y_cam = -z = 0.2, z = 2 -> u = 50 + 100 * -0.25, v = 40 + 100 * 0.1
    np.testing.assert_allclose(uv, [[25.0, 50.0], [50.0, 40.0]])
    np.testing.assert_array_equal(valid, [True, True])
    np.testing.assert_allclose(depth, [2.0, 2.0])


def test_behind_and_outside_flagged_never_wrapped() -> None:
    cam = _cam()
    pts = np.array(
        [
            [5.0, 0.0, 0.0],  # ahead on the ground: valid
            [-5.0, 0.0, 0.0],  # behind the robot: behind the camera
            [5.0, 40.0, 0.0],  # far to the left: in front, outside the image
            [np.nan, 0.0, 0.0],  # bad input: flagged, not valid
        ]
    )
    proj = cam.project(pts)
    np.testing.assert_array_equal(proj.valid, [True, False, False, False])
    np.testing.assert_array_equal(proj.behind_camera, [False, True, False, True])
    np.testing.assert_array_equal(proj.outside_image, [False, False, True, False])
    assert np.all(np.isnan(proj.uv[1]))  # no mirrored pixel for a point behind
    assert proj.uv[2, 0] < 0  # left of the image, unwrapped


def test_strong_barrel_fold_is_outside() -> None:
    # k1 = -0.4 folds at r = sqrt(1 / 1.2) ~ 0.91: a point at 70 deg off-axis would land back in the image.
    cam = _cam((-0.4, 0.0, 0.0, 0.0, 0.0))
    ang = np.radians(70.0)
    # Camera optical axis is pitched 8 deg down; build a point 70 deg to the left of it in the camera frame.
    p_cam = np.array([[-np.sin(ang) * 5, 0.0, np.cos(ang) * 5]])
    p_robot = (np.linalg.inv(cam.T_rc) @ np.append(p_cam[0], 1.0))[:3][None]
    proj = cam.project(p_robot)
    assert not proj.valid[0]
    assert proj.outside_image[0]


@pytest.mark.parametrize(
    "dist", [(0.0, 0.0, 0.0, 0.0, 0.0), (-0.28, 0.07, 0.001, -0.0005, 0.0), (0.1, -0.05, 0.0, 0.0, 0.01)]
)
def test_pixel_ray_round_trip(dist) -> None:
    cam = _cam(dist)
    rays = cam.pixel_rays()  # (H, W, 3)
    assert rays.shape == (480, 640, 3)
    np.testing.assert_allclose(np.linalg.norm(rays, axis=-1), 1.0, atol=1e-12)
    sub = rays[::37, ::41].reshape(-1, 3)
    vs, us = np.meshgrid(np.arange(480)[::37], np.arange(640)[::41], indexing="ij")
    pts = cam.center_robot + 7.0 * sub  # points 7 m along each ray
    uv, valid, _ = cam.project(pts)
    assert valid.all()
    np.testing.assert_allclose(uv[:, 0], us.ravel(), atol=1e-4)
    np.testing.assert_allclose(uv[:, 1], vs.ravel(), atol=1e-4)


def test_pixel_indices_rounding() -> None:
    cam = _cam()
    proj = cam.project(cam.center_robot + 3.0 * cam.pixel_rays(np.array([[10.4, 20.6], [639.4, 479.4]])))
    rows, cols = proj.pixel_indices()
    np.testing.assert_array_equal(rows, [21, 479])
    np.testing.assert_array_equal(cols, [10, 639])


def test_bad_shapes_name_expected_and_actual() -> None:
    cam = _cam()
    with pytest.raises(ValueError, match=r"expected shape \(N, 3\), got \(4, 2\)"):
        cam.project(np.zeros((4, 2)))
    with pytest.raises(ValueError, match=r"K: expected shape \(3, 3\), got \(3, 4\)"):
        CameraModel(np.zeros((3, 4)), np.zeros(5), np.eye(4), 10, 10)
    with pytest.raises(ValueError, match="distortion"):
        CameraModel(np.eye(3), np.zeros(4), np.eye(4), 10, 10)
    with pytest.raises(ValueError, match="rotation"):
        CameraModel(np.eye(3), np.zeros(5), np.diag([1.0, 1.0, 2.0, 1.0]), 10, 10)
    with pytest.raises(ValueError, match=r"uv: expected shape \(N, 2\)"):
        cam.pixel_rays(np.zeros((3,)))


def test_distortion_matches_opencv_project_points() -> None:
    import cv2

    cam = _cam((-0.28, 0.07, 0.001, -0.0005, 0.01))
    rng = np.random.default_rng(0)
    xy = rng.uniform(-0.8, 0.8, (500, 2))
    obj = np.column_stack([xy, np.ones(len(xy))]).reshape(-1, 1, 3)
    ref, _ = cv2.projectPoints(obj, np.zeros(3), np.zeros(3), cam.K, cam.distortion)
    np.testing.assert_allclose(cam.distort_normalised(xy), ref.reshape(-1, 2), atol=1e-8)
