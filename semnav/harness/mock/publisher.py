"""`semnav mock`: a simulated robot over Zenoh, with the message types of a real one.

It runs one `SimEpisode` in real time and speaks the zenoh-bridge-ros2dds convention on the keys of
`cfg.zenoh.keys`:

| key (default)            | type                        | rate                                 |
|--------------------------|-----------------------------|--------------------------------------|
| `odometry/filtered`      | nav_msgs/Odometry           | `rates.inputs.odom` (50 Hz)          |
| `ouster/points`          | sensor_msgs/PointCloud2     | `rates.inputs.lidar` (10 Hz)         |
| `camera/image_raw`       | sensor_msgs/Image rgb8      | `rates.inputs.camera` (10 Hz)        |
| `sim/classes`            | sensor_msgs/Image mono8     | with every camera frame (oracle)     |
| `camera/camera_info`     | sensor_msgs/CameraInfo      | 1 Hz                                 |
| `cmd_vel` (in)           | Twist or TwistStamped       | drives the robot (`zenoh.cmd_vel_type`) |
| `sim/status` (queryable) | JSON ground truth           | on request                           |
| `sim/fault` (queryable)  | JSON faults to inject       | on request (`semnav soak`)           |

One loop thread integrates the latest `cmd_vel` (zero after `cmd_timeout_s` without one, as a
robot's base controller does) at the odometry rate and publishes odometry. LiDAR and camera frames
are rendered by worker processes (`semnav/harness/mock/render.py`); a frame that falls due while its
worker is still busy is dropped and counted, so odometry keeps its rate and sensor frames never lag
behind the robot. `sim/status` reports the true pose, distance to goal, path length, collisions and
the achieved rates: the dry run's ground truth. A get on `sim/fault` with `{"mute": ["odom",
"lidar", "camera"], "nan_odom": true}` stops those streams or turns the odometry's position into
NaN until the next such get (`{}` clears them); the reliability suite injects its faults so.

The zenoh subscriber callback only stores the latest payload (no decoding, no zenoh calls); the
loop decodes it. Status queries are taken from a channel and answered by the loop.
"""

from __future__ import annotations

import json
import threading
import time
from collections import deque
from typing import Any

import zenoh

from drivers import ros_codec as rc
from drivers.topics import inputs, outputs
from drivers.zenoh_session import cdr_encoding, direct_callback, key, sample_schema
from semnav.camera import CameraModel
from semnav.config.schema import RootConfig
from semnav.harness.mock.render import RenderWorker, Request
from semnav.harness.mock.scene import Scene
from semnav.log import get_logger
from semnav.messages import CameraIntrinsics, MessageError, Odometry
from semnav.sim.episode import SimEpisode

CAMERA_INFO_PERIOD_S = 1.0
FAULT_KEY = "sim/fault"
FAULT_STREAMS = ("odom", "lidar", "camera")
RATE_WINDOW_S = 5.0
MAX_STEP_S = 0.1  # a longer stall of the loop is integrated as this (the robot does not teleport)


class _Rate:
    """Achieved rate over the last `window_s` seconds, and the total count."""

    def __init__(self, window_s: float = RATE_WINDOW_S):
        self.window_s = window_s
        self.times: deque[float] = deque()
        self.count = 0

    def tick(self, now: float) -> None:
        self.count += 1
        self.times.append(now)
        while self.times and self.times[0] < now - self.window_s:
            self.times.popleft()

    def hz(self, now: float) -> float:
        while self.times and self.times[0] < now - self.window_s:
            self.times.popleft()
        if len(self.times) < 2:
            return 0.0
        return (len(self.times) - 1) / max(self.times[-1] - self.times[0], 1e-6)


class MockPublisher:
    """Publishes `scene` on an open session (the caller owns and closes it); `run()` blocks."""

    def __init__(
        self,
        session: Any,
        cfg: RootConfig,
        scene: Scene,
        seed: int = 0,
        cmd_timeout_s: float = 0.5,
    ):
        self.cfg = cfg
        self.scene = scene
        self.ep = SimEpisode(cfg, scene.world, scene.start, scene.goal_xy, seed=seed)
        self.cmd_timeout_s = cmd_timeout_s
        self.log = get_logger("harness.mock", scene=scene.name)
        ins, outs = inputs(cfg.zenoh), outputs(cfg.zenoh)  # the one topic table
        published = ("odom", "lidar", "camera", "gt_classes", "camera_info")  # camera: zenoh.camera_transport
        self.keys = {n: ins[n].key for n in published} | {
            "cmd_vel": outs["cmd_vel"].key,
            "status": key(cfg.zenoh.keys, cfg.zenoh.keys.sim_status),
            "fault": key(cfg.zenoh.keys, FAULT_KEY),
        }
        self._pubs = {
            n: session.declare_publisher(ins[n].key, encoding=cdr_encoding(ins[n].ros_type))
            for n in published
        }
        self._lock = threading.Lock()
        self._cmd_payload: tuple[bytes, str | None, float] | None = None  # guarded by _lock
        self._cmd_sub = session.declare_subscriber(self.keys["cmd_vel"], direct_callback(self._on_cmd))
        self._status_q = session.declare_queryable(self.keys["status"], complete=True)
        self._fault_q = session.declare_queryable(self.keys["fault"], complete=True)
        self.mute: set[str] = set()  # streams not published ("odom", "lidar", "camera")
        self.nan_odom = False  # the odometry's position is NaN
        self.withheld = {"odom": 0, "lidar": 0, "camera": 0}  # messages not sent for a fault
        self.cmd = (0.0, 0.0)
        self.cmd_stamp: float | None = None
        self.cmd_received = 0
        self.cmd_rejected: dict[str, int] = {}
        self.rates = {n: _Rate() for n in ("odom", "lidar", "camera")}
        self.dropped = {"lidar": 0, "camera": 0}
        self.reached_at_s: float | None = None
        self.started_at: float | None = None
        cam = CameraModel.from_config(cfg.camera)
        self._camera_info = rc.encode_camera_info(
            CameraIntrinsics(cam.width_px, cam.height_px, cam.K, cam.distortion), 0.0, "camera"
        )
        self.workers: dict[str, RenderWorker] = {}
        self._closed = False

    # ---- zenoh thread ----------------------------------------------------------------------------
    def _on_cmd(self, sample: Any) -> None:
        """Store the latest cmd_vel payload; never blocks, never decodes."""
        try:
            data = sample.payload.to_bytes()
            schema = sample_schema(sample)
        except Exception:
            return
        with self._lock:
            self._cmd_payload = (data, schema, time.monotonic())

    # ---- the loop ----------------------------------------------------------------------------------
    def start_workers(self, timeout_s: float = 60.0) -> None:
        """Spawn the render workers and wait until they are ready (imports, renderer set-up)."""
        for i, kind in enumerate(("lidar", "camera")):
            if kind not in self.workers:
                self.workers[kind] = RenderWorker(kind, self.cfg, self.scene.world, seed=1000 + i)
        for w in self.workers.values():
            if not w.wait_ready(timeout_s):
                raise RuntimeError(f"{w.kind} render worker not ready within {timeout_s} s")

    def _take_cmd(self, now: float) -> tuple[float, float]:
        with self._lock:
            item, self._cmd_payload = self._cmd_payload, None
        if item is not None:
            data, schema, t_rx = item
            try:
                z = self.cfg.zenoh
                c = rc.decode_cmd_vel(data, z.cmd_vel_type, max_bytes=z.max_payload_bytes, schema=schema)
                self.cmd, self.cmd_stamp = (c.v_mps, c.w_radps), t_rx
                self.cmd_received += 1
            except MessageError as err:
                self.cmd_rejected[err.reason] = self.cmd_rejected.get(err.reason, 0) + 1
        if self.cmd_stamp is None or now - self.cmd_stamp > self.cmd_timeout_s:
            return 0.0, 0.0
        return self.cmd

    def _publish_odom(self, now: float) -> None:
        if "odom" in self.mute:
            self.withheld["odom"] += 1
            return
        o = self.ep.odometry()
        x_m = float("nan") if self.nan_odom else o.x_m
        msg = Odometry(x_m, o.y_m, o.yaw_rad, o.v_mps, o.w_radps, time.time())
        self._pubs["odom"].put(rc.encode_odometry(msg, frame_id="odom", child_frame_id="base_link"))
        self.rates["odom"].tick(now)

    def _sensors(self, now: float, due: dict[str, bool]) -> None:
        for kind, w in self.workers.items():
            out = w.poll()
            if out is not None and kind in self.mute:
                self.withheld[kind] += 1
            elif out is not None:
                for name, payload in out.items():
                    self._pubs[name].put(payload)
                self.rates[kind].tick(now)
            if due[kind]:
                if w.idle:
                    w.submit(Request(self.ep.sim.ground_truth_pose(), self.ep.t_s, time.time()))
                else:
                    self.dropped[kind] += 1

    def _set_faults(self, query: Any) -> None:
        try:
            req = json.loads(query.payload.to_bytes()) if query.payload is not None else {}
            mute = set(req.get("mute", []))
            unknown = sorted(mute - set(FAULT_STREAMS))
            if unknown:
                raise ValueError(f"unknown stream(s) {unknown}; known: {list(FAULT_STREAMS)}")
            self.mute, self.nan_odom = mute, bool(req.get("nan_odom", False))
            self.log.info("faults set", mute=sorted(self.mute), nan_odom=self.nan_odom)
            reply = {"ok": True, "mute": sorted(self.mute), "nan_odom": self.nan_odom}
        except (ValueError, AttributeError, TypeError) as exc:
            reply = {"ok": False, "error": str(exc)}
        query.reply(self.keys["fault"], json.dumps(reply).encode(), encoding=zenoh.Encoding.APPLICATION_JSON)

    def _answer_queries(self) -> None:
        while True:
            q = self._fault_q.try_recv()
            if q is None:
                break
            try:
                self._set_faults(q)
            except Exception as exc:
                self.log.debug("fault reply failed", error=str(exc))
            finally:
                q.drop()
        while True:
            q = self._status_q.try_recv()
            if q is None:
                return
            try:
                q.reply(
                    self.keys["status"],
                    json.dumps(self.status()).encode(),
                    encoding=zenoh.Encoding.APPLICATION_JSON,
                )
            except Exception as exc:
                self.log.debug("status reply failed", error=str(exc))
            finally:
                q.drop()

    def step(self, now: float, dt_s: float) -> None:
        v, w = self._take_cmd(now)
        if dt_s > 0:
            self.ep.step(v, w, min(dt_s, MAX_STEP_S))
        if self.reached_at_s is None and self.ep.distance_to_goal_m <= self.cfg.goal.tolerance_m:
            self.reached_at_s = self.ep.t_s
            self.log.info("goal reached (ground truth)", t_s=round(self.ep.t_s, 2))
        self._publish_odom(now)

    def run(self, stop: threading.Event, duration_s: float | None = None) -> dict[str, Any]:
        """Publish until `stop` is set (or `duration_s` passes); returns the final status."""
        r = self.cfg.rates.inputs
        period = 1.0 / r.odom.rate_hz
        sensor_period = {"lidar": 1.0 / r.lidar.rate_hz, "camera": 1.0 / r.camera.rate_hz}
        t0 = time.monotonic()
        self.started_at = t0
        next_step = t0
        next_sensor = dict.fromkeys(sensor_period, t0)
        next_info = t0
        last = t0
        self.log.info("mock publishing", keys=self.keys, start=self.scene.start, goal=self.scene.goal_xy)
        while not stop.is_set():
            now = time.monotonic()
            if duration_s is not None and now - t0 >= duration_s:
                break
            self.step(now, now - last)
            last = now
            due = {k: now >= next_sensor[k] for k in sensor_period}
            for k, is_due in due.items():
                if is_due:
                    next_sensor[k] = max(next_sensor[k] + sensor_period[k], now)
            self._sensors(now, due)
            if now >= next_info:
                self._pubs["camera_info"].put(self._camera_info)
                next_info = now + CAMERA_INFO_PERIOD_S
            self._answer_queries()
            next_step += period
            if next_step < time.monotonic():  # overrun: skip, do not burst
                next_step = time.monotonic() + period
            stop.wait(max(0.0, next_step - time.monotonic()))
        return self.status()

    # ---- ground truth --------------------------------------------------------------------------
    def status(self) -> dict[str, Any]:
        now = time.monotonic()
        x, y, yaw = self.ep.sim.ground_truth_pose()
        elapsed = 0.0 if self.started_at is None else now - self.started_at
        return {
            "scene": {
                "name": self.scene.name,
                "seed": self.scene.seed,
                "start": list(self.scene.start),
                "goal_xy": list(self.scene.goal_xy),
                "goal_odom": [round(v, 4) for v in self.ep.goal_odom],
                "route_length_m": round(self.scene.route_length_m, 2),
            },
            "t_s": round(self.ep.t_s, 3),
            "pose": {"x_m": round(x, 3), "y_m": round(y, 3), "yaw_rad": round(yaw, 4)},
            "v_mps": round(self.ep.odometry().v_mps, 3),
            "distance_to_goal_m": round(self.ep.distance_to_goal_m, 3),
            "reached": self.reached_at_s is not None,
            "reached_at_s": None if self.reached_at_s is None else round(self.reached_at_s, 3),
            "path_length_m": round(self.ep.log.path_length_m, 3),
            "collisions": self.ep.log.collisions,
            "done": self.ep.done,
            "rates_hz": {n: round(rt.hz(now), 2) for n, rt in self.rates.items()},
            "mean_rates_hz": {n: round(rt.count / max(elapsed, 1e-6), 2) for n, rt in self.rates.items()},
            "published": {n: rt.count for n, rt in self.rates.items()},
            "dropped": dict(self.dropped),
            "faults": {"mute": sorted(self.mute), "nan_odom": self.nan_odom, "withheld": dict(self.withheld)},
            "render": {n: w.stats() for n, w in self.workers.items()},
            "cmd_vel": {
                "received": self.cmd_received,
                "rejected": dict(self.cmd_rejected),
                "last": list(self.cmd),
                "age_s": None if self.cmd_stamp is None else round(now - self.cmd_stamp, 3),
            },
        }

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        for w in self.workers.values():
            w.close()
        for ent in (self._cmd_sub, self._status_q, self._fault_q, *self._pubs.values()):
            try:
                ent.undeclare()
            except Exception as exc:
                self.log.debug("undeclare failed", error=str(exc))
