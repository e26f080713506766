"""A bound on detours: the goal term pulls harder once the robot has strayed too far (ours).

J_goal = alpha_1 log(1 + d) + ... (Sec. III-B.3) flattens with distance: 100 m from the goal, a
candidate that ends 8 m nearer gains alpha_1 * 0.16 over one that ends 8 m farther, less than one
grass waypoint costs. A path of cheap terrain leading away then wins generator step after generator
step, and the robot can follow it for minutes, away from the goal, to the edge of the world.

`DetourGuard` lets the paper's selection take its detours, up to a budget: while the robot is no
more than `budget_m` farther from the goal than the closest it has been, nothing changes. Past
that, J_goal measures to a point `selection.detour_horizon_m` (h) toward the goal (`goal_within`,
`selection_now`), where its slope is alpha_1 / (1 + h) per metre instead of alpha_1 / (1 + d),
until the robot is closer than it has ever been. A new goal (one that moves by more than `reset_m`
in its own frame), a goal reached or no goal at all start afresh. Within `detour_horizon_m` of the
goal the bound changes nothing (J_goal measures to the goal itself there either way).
"""

from __future__ import annotations

import math

from semnav.config.schema import SelectionConfig


class DetourGuard:
    """Whether the robot is on a detour past its budget, from its distance to the goal."""

    def __init__(self, budget_m: float | None, reset_m: float = 5.0) -> None:
        self.budget_m = budget_m  # None: never engage (the paper)
        self.reset_m = float(reset_m)
        self.best_m = math.inf  # the closest the robot has been to the goal
        self.engaged = False
        self.engagements = 0
        self._goal: tuple[str, float, float] | None = None

    def reset(self) -> None:
        """Forget the closest distance (the goal was reached or cleared)."""
        self._goal, self.best_m, self.engaged = None, math.inf, False

    def update(self, goal: tuple[str, float, float], distance_m: float) -> bool:
        """Whether the goal term should pull harder now, given the goal as (frame, x [m], y [m]) in
        a frame where it stays put (a GPS goal's scaled latitude/longitude, not its odometry
        position, which moves with every fix) and the robot's distance to it."""
        if self.budget_m is None or not math.isfinite(distance_m):
            return False
        g = self._goal
        if g is None or g[0] != goal[0] or math.hypot(goal[1] - g[1], goal[2] - g[2]) > self.reset_m:
            self._goal, self.best_m, self.engaged = goal, math.inf, False
        if distance_m < self.best_m:
            self.best_m = distance_m
            self.engaged = False  # closer than ever: the detour is over
        elif not self.engaged and distance_m > self.best_m + self.budget_m:
            self.engaged = True
            self.engagements += 1
        return self.engaged


def selection_now(sel: SelectionConfig, detour: bool) -> SelectionConfig:
    """The selection settings to score with: `sel`, with J_goal's horizon shortened to
    `sel.detour_horizon_m` during a detour (`DetourGuard`)."""
    if not detour:
        return sel
    h = sel.detour_horizon_m
    h = h if sel.goal_horizon_m is None else min(sel.goal_horizon_m, h)
    return sel.model_copy(update={"goal_horizon_m": h})
