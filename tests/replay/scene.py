"""The replay regression scene: a small hand-built world and the config the recording was made with.

Pavement with a grass band and a low wall across the straight line to the goal, so that the
semantic and goal scorers disagree and plans switch (what the hysteresis decides). The config
keeps the recording small (a 16-beam LiDAR thinned to 1024 points, a 160 x 120 JPEG camera at 5 Hz) and independent of
trained weights (the arc fan and the oracle segmenter).
"""

from __future__ import annotations

from semnav.sim.classes import SimClass
from semnav.sim.world import World, flat_world

DURATION_S = 10.0
SEED = 0
MAX_LIDAR_POINTS = 1024

CONFIG_SETS = [
    "generator.kind=arcs",
    "generator.samples=41",
    "segmentation.backend=oracle",
    "camera.width_px=160",
    "camera.height_px=120",
    "camera.fx=80.0",
    "camera.fy=80.0",
    "camera.cx=80.0",
    "camera.cy=60.0",
    "lidar.beams=16",
    "lidar.columns=512",
    "rates.tasks.generator_hz=1.0",
    "rates.inputs.lidar.rate_hz=5.0",
    "rates.inputs.camera.rate_hz=5.0",
    "zenoh.camera_transport=compressed",
]


def scene() -> tuple[World, tuple[float, float, float], tuple[float, float]]:
    res = 0.1
    w = flat_world(size_m=30.0, resolution_m=res, surface=int(SimClass.PAVEMENT))

    def paint(x0: float, x1: float, y0: float, y1: float, cls: SimClass, height_m: float = 0.0) -> None:
        i0, i1, j0, j1 = round(y0 / res), round(y1 / res), round(x0 / res), round(x1 / res)
        w.cls[i0:i1, j0:j1] = int(cls)
        w.surface_m[i0:i1, j0:j1] = w.ground_m[i0:i1, j0:j1] + height_m

    paint(7.0, 12.0, 9.0, 21.0, SimClass.GRASS)
    paint(14.0, 14.6, 12.5, 17.5, SimClass.WALL, 1.2)
    return w, (3.0, 15.0, 0.0), (26.0, 15.5)
