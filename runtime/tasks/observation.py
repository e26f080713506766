"""Observation processing: clouds, state history and goal, in the current base frame.

Each new LiDAR cloud is cleaned and moved into the base frame (semnav.lidar_intake: no-return
zeros, NaN, returns nearer than lidar.min_range_m and the robot's own body dropped, the ground
plane checked against z = 0; its frame_id's transform, semnav.frames) and kept with the
odometry pose it was taken at; the last N_l go out with every observation as a `CloudStack`,
voxelised to N_p points and re-expressed in the current base frame only when the generator reads
them (NaVAE's LiDAR input, Sec. III-A.1; runtime.state.CloudStack). The elevation map is built
from the full newest scan; the cells it leaves unknown (the LiDAR's near blind ring) keep the
heights earlier scans saw there for `elevation.fill_s` (semnav.selection.elevation.carry_forward),
and the local planner's obstacle cells it cannot see stay for `elevation.memory_s`
(semnav.control.obstacles.obstacle_map_from_elevation: the step test, the faces in the blind ring,
the hole cells of `collision.unknown.mode: holes`, the remembered cells). The footprint map (and
its hole map) is computed here once per scan and travels in the `ElevationState` to the
generator and the cost re-evaluation. The state history samples odometry every
`model.history_dt_s`. The goal comes from a pose in the odometry frame or a GPS goal (local ENU
around the current fix, turned into the odometry frame by the frame's heading against ENU that
semnav.gps_heading estimates from the fixes as the robot drives: wheel odometry's heading drifts).
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np

from runtime.slots import SlotBoard
from runtime.state import (
    CloudStack,
    ElevationState,
    GoalState,
    Observation,
    PoseHistory,
    StoredCloud,
    VoxelSettings,
)
from runtime.task import Task
from semnav.config.schema import RootConfig
from semnav.control.obstacles import grow_holes, obstacle_map_from_elevation, remember_holes
from semnav.frames import TransformTable
from semnav.geometry import (
    EARTH_RADIUS_M,
    Pose2D,
    enu_from_latlon,
    goal_polar,
    planar_to_matrix4,
    transform_points3,
)
from semnav.gps_heading import GpsHeading
from semnav.lidar_intake import IntakeReport, IntakeSettings, ground_warning, lidar_intake
from semnav.messages import GpsFix, GpsGoal, Odometry, PointCloud
from semnav.route import RouteFollower
from semnav.selection.collision import footprint_max_map
from semnav.selection.detour import DetourGuard
from semnav.selection.elevation import build_elevation_map, carry_forward, scan_seen_s
from semnav.selection.visited import VisitedMemory


def odom_pose(o: Odometry) -> Pose2D:
    return Pose2D(o.x_m, o.y_m, o.yaw_rad)


class ObservationTask(Task):
    name = "observation"
    heavy = True

    def __init__(
        self,
        cfg: RootConfig,
        board: SlotBoard,
        seed: int = 0,
        poses: PoseHistory | None = None,
        frames: TransformTable | None = None,
    ):
        super().__init__(rate_hz=cfg.rates.tasks.observation_hz, latency_s=cfg.latency.observation_s)
        self.poses = poses  # odometry by stamp: a cloud is placed at the pose it was captured from
        self.cfg = cfg
        self.board = board
        # base <- cloud frame by the cloud's frame_id (the intake refused frames it does not hold)
        self.frames = frames if frames is not None else TransformTable.from_config(cfg)
        self.seed = seed
        self.voxel = VoxelSettings(cfg.model.voxel_m, cfg.model.n_points, cfg.labels.cloud_max_range_m)
        self.clouds: deque[StoredCloud] = deque(maxlen=cfg.model.n_clouds)
        self.raw: tuple[np.ndarray, Pose2D, float] | None = None  # newest full cloud (base frame)
        self.history: deque[tuple[float, Pose2D, float]] = deque(maxlen=cfg.model.history_states)
        self._lidar_seq = 0
        self._gps_seq = 0
        g = cfg.goal
        self.heading = (
            GpsHeading(g.gps_heading_window_m, g.gps_heading_min_travel_m) if g.gps_heading else None
        )
        self.detour = DetourGuard(cfg.selection.detour_budget_m)
        sel = cfg.selection
        wants_visited = any(s.name == "visited" for s in sel.scorers)
        self.visited = VisitedMemory(sel.visited_cell_m, sel.visited_memory_s) if wants_visited else None
        self.route: RouteFollower | None = None  # the goal's route (semnav.route), when it has one
        self._route_of: tuple[tuple[float, float], ...] | None = None
        self._next_history_t = -math.inf
        self.goal_reached = False
        self.empty_clouds = 0
        self.intake = IntakeSettings.from_config(cfg)
        self.intake_counts = dict.fromkeys(("points", "nonfinite", "zero", "near", "body", "kept"), 0)
        self.ground_z_m = math.nan  # the newest scan's ground-plane figure (semnav.lidar_intake) [m]
        self._ground_warned = False

    # -- on the loop: pull new inputs into the task's own buffers --------------------------------
    def snapshot(self, now: float) -> Any:
        odom = self.board["odom"].latest()
        lidar = self.board["lidar"].latest()
        if odom is None:
            return None
        pose = odom_pose(odom.value)
        new_cloud = None
        if lidar is not None and lidar.seq != self._lidar_seq:
            self._lidar_seq = lidar.seq
            at = self.poses.at(lidar.value.stamp_s) if self.poses is not None else None
            new_cloud = (lidar.value, at or pose, lidar.seq)  # transformed off the loop
        gps = self.board["gps"].latest()
        if gps is not None and gps.seq != self._gps_seq and self.heading is not None:
            self._gps_seq = gps.seq
            fix: GpsFix = gps.value
            at = (self.poses.at(fix.stamp_s) if self.poses is not None else None) or pose
            self.heading.add(fix.lat_deg, fix.lon_deg, (at.x_m, at.y_m))
        if now >= self._next_history_t:
            self.history.append((now, pose, odom.value.v_mps))
            self._next_history_t = now + self.cfg.model.history_dt_s - 1e-6
        prev = self.board["elevation"].value
        return (
            pose, new_cloud, list(self.history), self._goal_odom(pose), self._goal_key(), prev, self._goal_route(),
        )  # fmt: skip

    def _goal_route(self) -> tuple[tuple[float, float], ...] | None:
        """The odometry-frame goal's route, when that goal is the active one and has one."""
        if self._gps_goal_active():
            return None
        goal = self.board["goal"].value
        return None if goal is None else goal.route

    def _add_cloud(self, cloud: PointCloud, pose: Pose2D, seq: int) -> None:
        T = self.frames.base_from(cloud.frame_id)  # the identity for a base frame
        # No-return zeros, NaN, too near, the robot's body: dropped; the rest in the base frame.
        pts, rep = lidar_intake(cloud.points, T, self.intake)
        self._note_intake(rep)
        if len(pts) == 0:
            self.empty_clouds += 1
        self.raw = (pts, pose, cloud.stamp_s)
        # Voxelised (cropped as the training clouds were) only if the generator reads it.
        self.clouds.append(StoredCloud(pts, pose, (self.seed, seq)))

    def _note_intake(self, rep: IntakeReport) -> None:
        """Add one cloud's intake counts to the totals; warn once if its ground is off z = 0."""
        for key, v in rep.as_dict().items():
            if key != "ground_z_m":
                self.intake_counts[key] += int(v)
        self.ground_z_m = rep.ground_z_m
        warning = ground_warning(rep, self.intake)
        if warning is not None and not self._ground_warned:
            self._ground_warned = True
            self.log.warning("ground plane off", detail=warning, ground_z_m=round(rep.ground_z_m, 3))

    def _gps_goal_active(self) -> bool:
        """A GPS goal is set, a fix is known, and the goal is newer than any odometry-frame goal."""
        goal = self.board["goal"].latest()
        gps_goal = self.board["gps_goal"].latest()
        return (
            gps_goal is not None
            and self.board["gps"].value is not None
            and (goal is None or gps_goal.stamp > goal.stamp)
        )

    def _goal_key(self) -> tuple[str, float, float] | None:
        """Where the goal is in its own fixed frame, in metres (lat/lon scaled for a GPS goal): the
        detour bound starts afresh when this moves, not when the odometry-frame goal does (a GPS
        goal's odometry position moves with every fix)."""
        if self._gps_goal_active():
            g: GpsGoal = self.board["gps_goal"].value
            lat, lon = math.radians(g.lat_deg), math.radians(g.lon_deg)
            return "gps", lat * EARTH_RADIUS_M, lon * EARTH_RADIUS_M * math.cos(lat)
        goal = self.board["goal"].value
        return None if goal is None else ("odom", goal.x_m, goal.y_m)

    def _goal_odom(self, pose: Pose2D) -> tuple[float, float] | None:
        goal = self.board["goal"].value
        if self._gps_goal_active():
            gps_goal: GpsGoal = self.board["gps_goal"].value
            fix: GpsFix = self.board["gps"].value
            e, n = enu_from_latlon(gps_goal.lat_deg, gps_goal.lon_deg, fix.lat_deg, fix.lon_deg)
            if self.heading is not None:  # the odometry frame's drift against east/north
                e, n = self.heading.to_odom(e, n)
            return pose.x_m + e, pose.y_m + n
        if goal is None:
            return None
        return goal.x_m, goal.y_m

    # -- worker thread: pure computation on the snapshot -----------------------------------------
    def compute(self, inputs: Any, now: float) -> Any:
        if inputs is None:
            return None
        pose, new_cloud, history, goal, goal_key, prev, route = inputs
        if new_cloud is not None:
            # In the worker: only this task's compute touches its cloud buffers (one worker per task).
            self._add_cloud(*new_cloud)
        stack = CloudStack(tuple(self.clouds), self.cfg.model.n_clouds, self.voxel)
        raw = self.raw
        states = self._states(pose, history)
        polar = goal_polar(pose, goal) if goal is not None else None
        if goal_key is None or polar is None or polar[0] <= self.cfg.goal.tolerance_m:
            self.detour.reset()  # no goal, or reached: a goal set again later starts afresh
            detour = False
        else:
            detour = self.detour.update(goal_key, polar[0])
        target = self._route_target(route, pose)
        visited = self.visited.update(pose, now) if self.visited is not None else None
        obs = Observation(pose, now, stack, states, goal, polar, len(stack.clouds), detour, target, visited)
        elev = None
        if raw is not None:
            # The full newest scan (not the voxelised network input), moved to the current pose.
            pts, cpose, _ = raw
            if cpose != pose:  # the robot moved since the scan
                pts = transform_points3(pts, planar_to_matrix4(cpose.relative_to(pose)))
            ecfg = self.cfg.elevation
            emap = build_elevation_map(pts, ecfg, self.cfg.robot.height_m, self.cfg.lidar)
            scan_h = emap.height_m  # this scan's own returns (carry_forward makes a new map)
            seen = scan_seen_s(emap, now)  # (n_x, n_y) now where the scan has a height, else -inf
            if prev is not None and prev.seen_s is not None and ecfg.fill_s > 0:
                rel = pose.relative_to(prev.pose)
                emap, seen = carry_forward(
                    emap, seen, prev.map, prev.seen_s, (rel.x_m, rel.y_m, rel.yaw_rad), now, ecfg.fill_s
                )
            # One footprint map (and hole map) per scan, for the collision filter's tasks and the
            # local planner's obstacle map alike.
            fmap = footprint_max_map(emap, self.cfg.robot.footprint_m)
            unknown = self.cfg.collision.unknown
            found = fmap.hole_cells if unknown.mode == "holes" else None
            hole_mem = dwa_holes = None
            if found is not None:  # holes stay while they pass through the blind ring
                old_holes = prev.holes if prev is not None else None
                hole_mem = remember_holes(
                    found, emap, scan_h, fmap.ground_m, pose, old_holes, now, unknown.hole_memory_s
                )
                fmap = fmap.with_remembered(hole_mem.obstacle)
                dwa_holes = grow_holes(
                    hole_mem.obstacle,
                    emap.resolution_m,
                    self.cfg.robot.footprint_m,
                    self.cfg.planner.clearance_m,
                )
            prev_om = prev.obstacles if prev is not None else None
            omap = obstacle_map_from_elevation(
                emap, scan_h, pose, prev_om, now, ecfg.memory_s, self.cfg.collision.face_min_m, dwa_holes
            )
            elev = ElevationState(emap, omap, pose, now, seen, fmap, hole_mem)
        return obs, elev

    def _route_target(
        self, route: tuple[tuple[float, float], ...] | None, pose: Pose2D
    ) -> tuple[float, float] | None:
        """The route's look-ahead point from `pose` (a new route starts its follower afresh)."""
        if route is None:
            self.route, self._route_of = None, None
            return None
        if route is not self._route_of:
            self.route = RouteFollower(route, self.cfg.selection.route_lookahead_m)
            self._route_of = route
        assert self.route is not None
        t = self.route.update((pose.x_m, pose.y_m))
        return float(t[0]), float(t[1])

    def _states(self, pose: Pose2D, history: list[tuple[float, Pose2D, float]]) -> np.ndarray:
        s = self.cfg.model.history_states
        states = np.zeros((s, 4), np.float32)
        rows = []
        for _, p, v in history:
            xy = pose.to_base([p.x_m, p.y_m])
            yaw = p.yaw_rad - pose.yaw_rad
            rows.append([xy[0], xy[1], v * math.cos(yaw), v * math.sin(yaw)])
        if rows:
            arr = np.asarray(rows, np.float32)
            states[s - len(arr) :] = arr
            states[: s - len(arr)] = arr[0]  # pad with the oldest known state
        return states

    # -- on the loop: publish ------------------------------------------------------------------
    def publish(self, outputs: Any, now: float) -> None:
        if outputs is None:
            return
        obs, elev = outputs
        self.board["observation"].write(obs)
        if elev is not None:
            self.board["elevation"].write(elev)
        if obs.goal_polar is not None:
            dist = obs.goal_polar[0]
            reached = dist <= self.cfg.goal.tolerance_m
            if reached and not self.goal_reached:
                self.log.info("goal reached", distance_m=round(dist, 2))
            self.goal_reached = reached
            self.board["goal_state"].write(GoalState(reached, dist))

    def status(self) -> dict[str, Any]:
        return {
            "clouds": len(self.clouds),
            "empty_clouds": self.empty_clouds,
            "intake": dict(self.intake_counts),
            "ground_z_m": None if math.isnan(self.ground_z_m) else round(self.ground_z_m, 3),
            "goal_reached": self.goal_reached,
            "detour": self.detour.engaged,
            "detours": self.detour.engagements,
            "route_m": None if self.route is None else round(self.route.s_m, 1),  # the place along it
            **(
                {"gps_heading_deg": round(math.degrees(self.heading.yaw_rad), 2)}
                if self.heading is not None
                else {}
            ),
        }
