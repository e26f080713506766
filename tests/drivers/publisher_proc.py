"""A separate process publishing real CDR sensor messages over Zenoh (tests/drivers/test_zenoh_sensors.py).

    python -m tests.drivers.publisher_proc --connect tcp/127.0.0.1:PORT [--seconds 10]

It publishes the deterministic `expected_messages()` on the default keys every 20 ms, plus one
garbage payload on the odometry key every 10th round, until stdin closes or time runs out.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time

import numpy as np

from drivers import ros_codec as rc
from drivers.zenoh_session import cdr_encoding, keys_for, open_session
from semnav.config.schema import ZenohConfig
from semnav.messages import CameraImage, CameraIntrinsics, GoalPose, GpsFix, Odometry, PointCloud

GARBAGE = b"\x00\x01\x00\x00garbage"


def expected_messages() -> dict[str, object]:
    rng = np.random.default_rng(42)
    return {
        "lidar": PointCloud(rng.normal(size=(2560, 4)).astype(np.float32), 100.5, "lidar"),
        "camera": CameraImage(rng.integers(0, 256, (48, 64, 3), dtype=np.uint8), 100.25, "camera"),
        "camera_info": CameraIntrinsics(
            64, 48, np.array([[50.0, 0, 32], [0, 50.0, 24], [0, 0, 1]]), np.zeros(5)
        ),
        "odom": Odometry(3.0, -1.5, 0.25, 0.8, 0.05, 100.0),
        "goal": GoalPose(25.0, 10.0, "odom"),
        "gps": GpsFix(46.52, 6.57, 400.0, 100.0),
    }


def payloads() -> dict[str, tuple[bytes, str]]:
    m = expected_messages()
    return {
        "lidar": (rc.encode_pointcloud2(m["lidar"], point_step=32), rc.POINTCLOUD2),  # type: ignore[arg-type]
        "camera": (rc.encode_image(m["camera"], encoding="bgr8"), rc.IMAGE),  # type: ignore[arg-type]
        "camera_info": (rc.encode_camera_info(m["camera_info"]), rc.CAMERA_INFO),  # type: ignore[arg-type]
        "odom": (rc.encode_odometry(m["odom"]), rc.ODOMETRY),  # type: ignore[arg-type]
        "goal": (rc.encode_goal_pose(m["goal"]), rc.POSE_STAMPED),  # type: ignore[arg-type]
        "gps": (rc.encode_gps_fix(m["gps"]), rc.NAVSATFIX),  # type: ignore[arg-type]
    }


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--connect", required=True)
    ap.add_argument("--seconds", type=float, default=10.0)
    args = ap.parse_args()
    cfg = ZenohConfig()
    stop = threading.Event()
    threading.Thread(target=lambda: (sys.stdin.read(), stop.set()), daemon=True).start()
    keys = keys_for(cfg.keys, "lidar", "camera", "camera_info", "odom", "goal", "gps")
    with open_session(cfg, listen=[], connect=[args.connect], multicast_scouting=False) as session:
        data = payloads()
        pubs = {n: session.declare_publisher(keys[n], encoding=cdr_encoding(t)) for n, (_, t) in data.items()}
        garbage = session.declare_publisher(keys["odom"])
        deadline = time.monotonic() + args.seconds
        i = 0
        while not stop.is_set() and time.monotonic() < deadline:
            for n, (payload, _) in data.items():
                pubs[n].put(payload)
            if i % 10 == 5:
                garbage.put(GARBAGE)
            i += 1
            stop.wait(0.02)
        print(f"published {i} rounds", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
