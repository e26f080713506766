"""A coarse route to the goal (ours): checked at intake, followed with a look-ahead point.

A goal may come with a route (`GoalPose.route`): a list of odometry-frame points ending at the
goal, e.g. from a map's road graph or an operator's clicks, spaced metres to tens of metres apart.
The observation task follows it (`RouteFollower`): the robot's place on the route is its nearest
point on the polyline, searched only ahead of where it was (a route that doubles back is not
skipped along), and the selection scores toward the point ``selection.route_lookahead_m`` farther
along (J_goal and the ``progress`` scorer); the goal itself stays the route's last point (goal
reached, the status, the detour bound).

`route_problems` says what makes a route unusable, one line each: too few or too many points,
a non-finite coordinate, consecutive points closer than `MIN_SPACING_M` (a repeated point) or
farther apart than `MAX_SPACING_M` (not a route but two goals), a last point that is not the goal.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

MIN_POINTS = 2
MAX_POINTS = 2000
MIN_SPACING_M = 0.1
MAX_SPACING_M = 200.0


def route_problems(points: ArrayLike, goal_xy: Sequence[float] | None = None) -> list[str]:
    """Why `points` (N, 2) is not a usable route; [] when it is."""
    try:
        p = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError) as err:
        return [f"route: expected a list of [x, y] points [m] ({err})"]
    if p.ndim != 2 or p.shape[1] != 2:
        return [f"route: expected a list of [x, y] points [m], got shape {p.shape}"]
    errs: list[str] = []
    if not MIN_POINTS <= len(p) <= MAX_POINTS:
        errs.append(f"route: {len(p)} points, expected {MIN_POINTS} to {MAX_POINTS}")
    bad = np.flatnonzero(~np.isfinite(p).all(axis=1))
    if len(bad):
        errs.append(f"route: point {int(bad[0])} is not finite ({p[bad[0]].tolist()})")
        return errs
    if len(p) >= 2:
        gap = np.hypot(*np.diff(p, axis=0).T)
        k = int(np.argmin(gap))
        if gap[k] < MIN_SPACING_M:
            errs.append(
                f"route: points {k} and {k + 1} are {gap[k]:.3g} m apart (at least {MIN_SPACING_M} m)"
            )
        k = int(np.argmax(gap))
        if gap[k] > MAX_SPACING_M:
            errs.append(f"route: points {k} and {k + 1} are {gap[k]:.4g} m apart (at most {MAX_SPACING_M} m)")
    if goal_xy is not None and len(p) and math.dist(p[-1], goal_xy) > 1e-6:
        errs.append(f"route: the last point {p[-1].tolist()} is not the goal {list(goal_xy)}")
    return errs


def point_along(points: FloatArray, cum: FloatArray, s_m: float) -> FloatArray:
    """(2,) the point at arc length `s_m` along the polyline (clamped to its ends)."""
    s = min(max(s_m, 0.0), float(cum[-1]))
    i = int(np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(points) - 2))
    seg = cum[i + 1] - cum[i]
    f = 0.0 if seg <= 0 else (s - cum[i]) / seg
    return points[i] + f * (points[i + 1] - points[i])


class RouteFollower:
    """Where the robot is along one route and the look-ahead point it is scored toward."""

    def __init__(self, points: ArrayLike, lookahead_m: float, search_m: float | None = None):
        self.points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        if route_problems(self.points):
            raise ValueError("; ".join(route_problems(self.points)))
        self.lookahead_m = float(lookahead_m)
        # how far ahead of its last place the robot's nearest point is searched for
        self.search_m = 2.0 * self.lookahead_m if search_m is None else float(search_m)
        seg = np.hypot(*np.diff(self.points, axis=0).T)
        self.cum = np.concatenate([[0.0], np.cumsum(seg)])
        self.s_m = 0.0  # the robot's place along the route [m], never decreasing

    @property
    def length_m(self) -> float:
        return float(self.cum[-1])

    def update(self, xy: Sequence[float]) -> FloatArray:
        """The robot at `xy` (odometry frame): its place is its nearest point on the route within
        `search_m` ahead of the last place; returns (2,) the look-ahead point."""
        p = np.asarray(xy, dtype=np.float64).reshape(2)
        a, b = self.points[:-1], self.points[1:]
        d = b - a
        L2 = np.maximum((d**2).sum(axis=1), 1e-12)
        t = np.clip(((p - a) * d).sum(axis=1) / L2, 0.0, 1.0)
        s = self.cum[:-1] + t * np.sqrt(L2)
        ok = (s >= self.s_m - 1e-9) & (s <= self.s_m + self.search_m)
        # segments behind the current place still count from the place itself
        ok |= (self.cum[1:] >= self.s_m) & (self.cum[:-1] <= self.s_m)
        s = np.where(ok, np.maximum(s, self.s_m), np.inf)
        near = a + t[:, None] * d
        dist = np.where(ok, np.hypot(*(near - p).T), np.inf)
        k = int(np.argmin(dist))
        if np.isfinite(dist[k]):
            self.s_m = max(self.s_m, float(s[k]))
        return point_along(self.points, self.cum, self.s_m + self.lookahead_m)
