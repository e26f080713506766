"""The 50 Hz control task: local planner, recovery turn, safety gate, command out.

Every period it picks a mode: `recovery` (turn in place after the generator found nothing
feasible, until the configured angle is turned or a newer plan arrives), `follow` (track the plan
with the configured local planner, DWA or pure pursuit), or `hold` (no plan yet, goal reached).
Whatever the mode, the command goes through the safety gate before it reaches the sink, so a stale
input, a stale plan, a non-finite value or an obstacle inside the stop distance stops the robot.

A stale camera does not stop the robot but degrades it (RELIABILITY #1): `degraded_reason` says so,
the generator scores with geometric costs only (`semnav.selection.scoring.geometric_only`) and the
gate caps the speed at `safety.degraded_max_speed_mps`; the entry and the exit are logged once.
"""

from __future__ import annotations

import math
from typing import Any, Protocol

import numpy as np

from runtime.slots import SlotBoard
from runtime.state import ElevationState, RecoveryRequest
from runtime.task import Task
from semnav.config.schema import RootConfig
from semnav.control.dwa import DWAPlanner, LocalCommand
from semnav.control.path import lookahead_point
from semnav.control.pure_pursuit import PurePursuitPlanner
from semnav.control.safety import GateInputs, SafetyGate
from semnav.geometry import Pose2D, wrap_angle
from semnav.messages import Odometry, VelocityCommand

GATED_INPUTS = ("odom", "lidar")  # RELIABILITY #1: stale = stop
DEGRADING_INPUTS = ("camera",)  # RELIABILITY #1: stale = degraded (geometric costs, reduced speed)


def degraded_reason(board: SlotBoard, now: float) -> str:
    """Why the runtime runs degraded now ('' when it does not): the same rule for every task."""
    stale = board.stale(DEGRADING_INPUTS, now)
    return "stale input: " + ",".join(stale) if stale else ""


class CommandOut(Protocol):
    def send(self, cmd: VelocityCommand) -> None: ...


def _to_base(pose: Pose2D, p_odom: np.ndarray) -> np.ndarray:
    """(2,) `pose.to_base` of one odom point, on Python floats (the same arithmetic, so bits)."""
    c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
    dx, dy = float(p_odom[0]) - pose.x_m, float(p_odom[1]) - pose.y_m
    return np.array([c * dx + s * dy, c * dy - s * dx])


def make_local_planner(cfg: RootConfig) -> DWAPlanner | PurePursuitPlanner:
    if cfg.planner.kind == "dwa":
        return DWAPlanner(cfg.planner, cfg.robot)
    return PurePursuitPlanner(cfg.planner, cfg.robot)


class ControlTask(Task):
    name = "planner"

    def __init__(self, cfg: RootConfig, board: SlotBoard, sink: CommandOut | None = None):
        super().__init__(rate_hz=cfg.rates.tasks.planner_hz, latency_s=cfg.latency.planner_s)
        self.cfg = cfg
        self.board = board
        self.sink = sink
        self.local = make_local_planner(cfg)
        self.gate = SafetyGate(cfg.safety, cfg.robot, log=self.log)
        self.mode = "hold"
        self.commands = 0
        self.degraded = ""  # the degraded mode's reason; '' when running normally
        self.degraded_episodes = 0
        self.shutdown = False  # set by the stop sequence: ramp to zero at the fault limit
        self._last_t: float | None = None
        self._recovery_id = 0
        self._recovery_done_id = 0
        self._recovery_yaw0 = 0.0
        self._recovery_turned = 0.0
        self._last_yaw: float | None = None
        # The points ahead of the footprint's front edge that `_obstacle_ahead` checks (base frame).
        half = 0.5 * cfg.robot.footprint_m
        gx, gy = np.meshgrid(
            np.linspace(half, half + cfg.safety.stop_distance_m, 6),
            np.linspace(-half * 0.8, half * 0.8, 5),
            indexing="ij",
        )
        self._ahead = np.stack([gx.ravel(), gy.ravel()], axis=-1)  # (30, 2)
        self._path_of: Any = None  # the plan `_path` was made from
        self._path = np.zeros((1, 2))

    def step(self, now: float) -> None:
        dt = 1.0 / self.rate_hz if self._last_t is None else min(max(now - self._last_t, 1e-4), 0.2)
        self._last_t = now
        odom_s = self.board["odom"].latest()
        stale = tuple(self.board.stale(GATED_INPUTS, now))
        self._set_degraded(degraded_reason(self.board, now))
        cmd = LocalCommand(0.0, 0.0)
        hold = ""
        plan_stale = False
        obstacle_stop = False
        if odom_s is None:
            hold = "no odometry yet"
        else:
            odom: Odometry = odom_s.value
            pose = Pose2D(odom.x_m, odom.y_m, odom.yaw_rad)
            elev: ElevationState | None = self.board["elevation"].value
            plan_slot = self.board["plan"].latest()
            if plan_slot is not None and plan_slot.value is None:
                plan_slot = None  # dropped (a stuck turn with recovery.stuck_drops_plan): no plan
            rec_slot = self.board["recovery"].latest()
            goal_state = self.board["goal_state"].value
            recovering = (
                rec_slot is not None
                and rec_slot.value.id != self._recovery_done_id
                and (plan_slot is None or rec_slot.stamp > plan_slot.stamp)
            )
            if goal_state is not None and goal_state.reached:
                self.mode, hold = "hold", "goal reached"
            elif recovering:
                assert rec_slot is not None
                self.mode = "recovery"
                cmd = self._recovery(rec_slot.value, odom)
            elif plan_slot is not None:
                self.mode = "follow"
                plan = plan_slot.value  # semnav.selection.switching.ExecutingPlan
                plan_stale = not self.board["candidates"].fresh(now)
                # The plan's own polyline, from where it was made: the look-ahead runs from the
                # robot's projection onto it (prefixing the robot's pose would fold the path back
                # whenever the first waypoint is already behind).
                target_odom = lookahead_point(
                    self._plan_path(plan), np.array([pose.x_m, pose.y_m]), self.cfg.planner.lookahead_m
                )
                target = _to_base(pose, target_odom)
                cmd = self.local.plan(
                    pose, odom.v_mps, odom.w_radps, target, elev.obstacles if elev else None
                )
            else:
                self.mode, hold = "hold", "no plan yet"
            if elev is not None and self.mode != "recovery":
                obstacle_stop = self._obstacle_ahead(pose, elev)
        cap = self.cfg.safety.degraded_max_speed_mps if self.degraded else None
        v, w, reason = self.gate.filter(
            GateInputs(cmd.v_mps, cmd.w_radps, stale, plan_stale, obstacle_stop, hold, self.shutdown, cap), dt
        )
        out = VelocityCommand(v, w, reason)
        self.commands += 1
        self.board["command"].write(out)
        if self.sink is not None:
            self.sink.send(out)

    def _set_degraded(self, reason: str) -> None:
        if reason == self.degraded:
            return
        if reason and not self.degraded:
            self.degraded_episodes += 1
            self.log.warning(
                "degraded mode: geometric costs only, reduced speed",
                reason=reason,
                max_speed_mps=self.cfg.safety.degraded_max_speed_mps,
            )
        elif not reason:
            self.log.warning("degraded mode ended: normal operation", was=self.degraded)
        self.degraded = reason

    def _plan_path(self, plan: Any) -> np.ndarray:
        """(T+1, 2) the plan's origin, then its waypoints (odom): made once per plan, not per period.

        Plans (semnav.selection.switching.ExecutingPlan) are frozen and their arrays never written,
        so the plan object identifies its polyline.
        """
        if plan is not self._path_of:
            self._path = np.vstack([plan.origin_odom[None], plan.waypoints_odom])
            self._path_of = plan
        return self._path

    def _recovery(self, req: RecoveryRequest, odom: Odometry) -> LocalCommand:
        if req.id != self._recovery_id:
            self._recovery_id = req.id
            self._recovery_turned = 0.0
            self._last_yaw = odom.yaw_rad
            self.log.info("recovery turn", angle_deg=round(math.degrees(req.angle_rad), 1))
        if self._last_yaw is not None:
            self._recovery_turned += abs(float(wrap_angle(odom.yaw_rad - self._last_yaw)))
        self._last_yaw = odom.yaw_rad
        if self._recovery_turned >= abs(req.angle_rad):
            self._recovery_done_id = req.id
            return LocalCommand(0.0, 0.0)
        return LocalCommand(0.0, math.copysign(self.cfg.recovery.yaw_rate_radps, req.angle_rad))

    def _obstacle_ahead(self, pose: Pose2D, elev: ElevationState) -> bool:
        """An obstacle cell within the stop distance ahead of the footprint's front edge."""
        om = elev.obstacles
        return bool(om.least_clearance_from_pose(pose, self._ahead) < om.resolution_m * 0.5)

    @property
    def recovery_active(self) -> bool:
        return self.mode == "recovery"

    def status(self) -> dict[str, Any]:
        return {
            "mode": self.mode,
            "commands": self.commands,
            "stop_reason": self.gate.active_reason,
            "stops": dict(self.gate.stops),
            "operation": "degraded" if self.degraded else "normal",
            "degraded_reason": self.degraded,
            "degraded_episodes": self.degraded_episodes,
        }
