"""Regenerate the pinned sensor references in tests/sim/data/ (run only on purpose).

    .venv/bin/python tests/sim/make_reference.py

The references were first written by the straightforward renderer and LiDAR (before the speed
work); `test_reference.py` checks that today's outputs still match them within noise. Rewrite
them only when a change of the rendered picture is intended, and say so in the commit.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from semnav.camera import CameraModel
from semnav.config import load_config
from semnav.sim.worldgen import generate_world

OUT = Path(__file__).parent / "data" / "sensor_reference.npz"
WORLD = ("campus", 7, 50.0)  # profile, seed, size [m]
YAWS_T = ((0.6, 0.0), (-0.9, 4.0))  # yaw [rad], time [s] of each pose
SCALE = 0.5  # camera references at 320 x 240 keep the file small


def render_all() -> dict[str, np.ndarray]:
    from semnav.sim.camera_render import CameraRenderer, scaled_camera
    from semnav.sim.lidar import LidarSim

    cfg = load_config()
    world = generate_world(cfg.sim, WORLD[0], WORLD[1], size_m=WORLD[2])
    cam = scaled_camera(CameraModel.from_config(cfg.camera), SCALE)
    renderer = CameraRenderer(cam, cfg.sim)
    lidar = LidarSim(cfg.lidar, cfg.sim)
    out: dict[str, np.ndarray] = {}
    for k, (yaw, t) in enumerate(YAWS_T):
        line = world.walkways[k]  # a pose on a walkway: a typical view along a path
        x, y = (float(v) for v in line[len(line) // 2])
        f = renderer.render(world, (x, y, yaw), t)
        out[f"rgb_{k}"] = f.rgb
        out[f"classes_{k}"] = f.classes
        out[f"depth_{k}"] = f.depth_m.astype(np.float16)
        s = lidar.scan(world, (x, y, yaw), t, rng=None)
        mask = np.zeros((cfg.lidar.columns, cfg.lidar.beams), dtype=bool)
        mask[s.column, s.ring] = True
        out[f"lidar_mask_{k}"] = np.packbits(mask.ravel())  # rays with a return, column-major
        out[f"lidar_range_{k}"] = s.range_m.astype(np.float16)
        out[f"lidar_class_{k}"] = s.classes
    return out


if __name__ == "__main__":
    OUT.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(OUT, **render_all())
    print(f"wrote {OUT} ({OUT.stat().st_size / 1e3:.0f} kB)")
