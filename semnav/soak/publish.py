"""The reliability suite's abusive publisher: floods, fuzz, oversize payloads and a counted stream.

    python -m semnav.soak.publish --connect tcp/127.0.0.1:PORT --seconds 30 --flood --fuzz

It publishes no good odometry, LiDAR or camera of its own (the robot, `semnav mock`, does), only:

* ``--flood``      bursts of 3.1 MB clouds (131072 points x 24 bytes: an OS-1 128 scan, issue 21's
                   measurement) put as fast as the link takes them, for ``--burst-s`` every
                   ``--period-s``; the points lie on the ground, so they hide the scene but add
                   no obstacle;
* ``--fuzz``       every 40 ms a round of malformed inputs on the real keys (`malformed`): NaN and
                   Inf odometry, truncated CDR, mis-sized clouds, random bytes, a cloud in an
                   unknown frame and one with a stale stamp;
* ``--oversize N`` N payloads over ``--oversize-bytes`` on the LiDAR key (RELIABILITY #7);
* ``--count N``    N GPS fixes (about one in five malformed) at 1 kHz, congestion control BLOCK,
                   for the accounting check (received + superseded + rejected = sent).

It stops when time runs out or stdin closes and prints one JSON line of what it sent.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import threading
import time

import numpy as np
import zenoh

from drivers import ros_codec as rc
from drivers.zenoh_session import cdr_encoding, keys_for, open_session
from semnav.config.schema import ZenohConfig
from semnav.messages import CameraImage, GpsFix, Odometry, PointCloud

FLOOD_POINTS = 131072  # one OS-1 128 scan (128 x 1024)
FLOOD_POINT_STEP = 24  # bytes per point: 3.1 MB a cloud
FUZZ_PERIOD_S = 0.04
COUNT_PERIOD_S = 0.001


def ground_cloud(n: int, ground_z_m: float, stamp_s: float, frame_id: str = "lidar") -> PointCloud:
    """`n` returns from flat ground 4-30 m around the sensor, `ground_z_m` below it [m]."""
    rng = np.random.default_rng(3)
    az = rng.uniform(-math.pi, math.pi, n)
    r = rng.uniform(4.0, 30.0, n)
    z = np.full(n, ground_z_m)
    pts = np.stack([r * np.cos(az), r * np.sin(az), z, rng.uniform(0, 1, n)], 1)
    return PointCloud(pts.astype(np.float32), stamp_s, frame_id)


def malformed(rng: np.random.Generator, now_s: float, ground_z_m: float) -> list[tuple[str, bytes, str]]:
    """One round of bad inputs: (input, payload, what), each one that must be refused and counted."""
    good_odom = rc.encode_odometry(Odometry(0.0, 0.0, 0.0, 0.0, 0.0, now_s))
    cloud = rc.encode_pointcloud2(ground_cloud(512, ground_z_m, now_s))
    image = rc.encode_image(CameraImage(np.zeros((48, 64, 3), np.uint8), now_s, "camera"))
    junk = rng.integers(0, 256, int(rng.integers(0, 300)), dtype=np.uint8).tobytes()
    return [
        ("odom", rc.encode_odometry(Odometry(float("nan"), 0.0, 0.0, 0.5, 0.0, now_s)), "nan"),
        ("odom", rc.encode_odometry(Odometry(0.0, 0.0, 0.0, float("inf"), 0.0, now_s)), "inf"),
        ("odom", good_odom[: len(good_odom) // 2], "truncated"),
        ("odom", junk, "junk"),
        ("lidar", cloud[:-100], "mis-sized"),
        ("lidar", junk, "junk"),
        ("lidar", rc.encode_pointcloud2(ground_cloud(512, ground_z_m, now_s, "nowhere")), "frame"),
        ("lidar", rc.encode_pointcloud2(ground_cloud(512, ground_z_m, now_s - 5.0)), "stale_stamp"),
        ("camera", image[: len(image) - 7], "truncated"),
    ]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--connect", required=True)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--flood", action="store_true")
    ap.add_argument("--burst-s", type=float, default=3.0, help="flood: length of each burst [s]")
    ap.add_argument("--period-s", type=float, default=6.0, help="flood: one burst every [s]")
    ap.add_argument("--fuzz", action="store_true")
    ap.add_argument("--oversize", type=int, default=0, metavar="N")
    ap.add_argument("--oversize-bytes", type=int, default=16 * 1024 * 1024)
    ap.add_argument("--count", type=int, default=0, metavar="N")
    ap.add_argument("--ground-z", type=float, default=-0.5, help="ground below the LiDAR [m]")
    args = ap.parse_args(argv)
    cfg = ZenohConfig()
    stop = threading.Event()
    threading.Thread(target=lambda: (sys.stdin.read(), stop.set()), daemon=True).start()
    rng = np.random.default_rng(7)
    keys = keys_for(cfg.keys, "lidar", "camera", "odom", "gps")
    types = {"lidar": rc.POINTCLOUD2, "camera": rc.IMAGE, "odom": rc.ODOMETRY, "gps": rc.NAVSATFIX}
    sent: dict[str, int] = {"flood": 0, "fuzz": 0, "oversize": 0, "count": 0, "count_bad": 0}
    flood_bytes = 0
    with open_session(cfg, listen=[], connect=[args.connect], multicast_scouting=False) as session:
        pubs = {n: session.declare_publisher(k, encoding=cdr_encoding(types[n])) for n, k in keys.items()}
        counted = session.declare_publisher(
            keys["gps"], encoding=cdr_encoding(rc.NAVSATFIX), congestion_control=zenoh.CongestionControl.BLOCK
        )
        # Oversize payloads must reach the runtime to be counted there: BLOCK, not the flood's DROP
        # (under load the transmit queue dropped one of three at this end).
        oversize = session.declare_publisher(
            keys["lidar"],
            encoding=cdr_encoding(rc.POINTCLOUD2),
            congestion_control=zenoh.CongestionControl.BLOCK,
        )
        deadline = time.monotonic() + 5.0
        while not all(p.matching_status.matching for p in (*pubs.values(), counted, oversize)):
            if time.monotonic() > deadline or stop.wait(0.05):
                break
        t0 = time.monotonic()
        big = ground_cloud(FLOOD_POINTS, args.ground_z, 0.0).points
        next_fuzz = t0
        for _ in range(args.oversize):
            oversize.put(bytes(args.oversize_bytes + 1024))
            sent["oversize"] += 1
        while not stop.is_set() and time.monotonic() - t0 < args.seconds:
            now = time.monotonic()
            if sent["count"] < args.count:
                for _ in range(min(20, args.count - sent["count"])):
                    if rng.random() < 0.2:
                        counted.put(rng.integers(0, 256, 40, dtype=np.uint8).tobytes())
                        sent["count_bad"] += 1
                    else:
                        counted.put(rc.encode_gps_fix(GpsFix(46.52, 6.57, 400.0, time.time())))
                    sent["count"] += 1
            if args.fuzz and now >= next_fuzz:
                for name, payload, _what in malformed(rng, time.time(), args.ground_z):
                    pubs[name].put(payload)
                    sent["fuzz"] += 1
                next_fuzz = now + FUZZ_PERIOD_S
            if args.flood and ((now - t0) % args.period_s) < args.burst_s:
                payload = rc.encode_pointcloud2(
                    PointCloud(big, time.time(), "lidar"), point_step=FLOOD_POINT_STEP
                )
                end = now + 0.02
                while time.monotonic() < end and not stop.is_set():
                    pubs["lidar"].put(payload)
                    sent["flood"] += 1
                    flood_bytes += len(payload)
            else:
                stop.wait(COUNT_PERIOD_S if sent["count"] < args.count else 0.01)
        print(json.dumps({"sent": sent, "flood_bytes": flood_bytes}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
