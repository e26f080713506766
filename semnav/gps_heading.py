"""The odometry frame's heading against east-north-up, estimated from GPS fixes.

A GPS goal arrives as latitude/longitude; the observation task turns it into an odometry-frame
point by adding the goal's east/north offset from the current fix to the current odometry
position. That assumes the odometry frame's axes point east and north. Wheel odometry with a gyro
holds that only at the start: a yaw-rate bias of b rad/s turns its axes by b t (0.002 rad/s is
about 35 degrees after 5 minutes), and a goal 150 m away then sits 90 m off to the side, so the
robot steers ever farther round it.

`GpsHeading` measures that rotation while the robot drives: over the last `window_m` of travel,
the rotation d that best maps the fixes' east/north positions onto the odometry positions at
the fixes' stamps (2-D least squares about the centroids):

    d = atan2(sum_i a_i x b_i, sum_i a_i . b_i),  a_i = enu_i - mean(enu),  b_i = odom_i - mean(odom).

Positions on a straight line fix it as well as a curve does. Until `min_travel_m` has been driven
the estimate is 0: the frame is taken as ENU-aligned, as robot_localization's `odom` with an
absolute heading is (and the simulator's is at the start); an odometry frame that is not aligned
at the start is found once the robot has driven. The estimate is held while the robot stands
still, and a fit is refused (the last one kept) when the window's positions spread less than
`min_travel_m` / 4 RMS (back and forth on the spot) or miss the fitted rotation by more than
`max_residual_m` RMS (a GPS jump). The window is short enough that the drift within it is small (a
few hundredths of a radian at the bias above) and long enough that GPS noise averages out (0.3 m
per fix over 30 m of travel: ~0.005 rad by a rough estimate; the tests check 0.02 rad on 60 m).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from semnav.geometry import enu_from_latlon


class GpsHeading:
    """Rotation from east/north into the odometry frame, from (fix, odometry position) pairs."""

    def __init__(
        self,
        window_m: float = 30.0,
        min_travel_m: float = 10.0,
        spacing_m: float = 0.5,
        max_residual_m: float = 2.0,
    ) -> None:
        self.window_m = float(window_m)
        self.min_travel_m = float(min_travel_m)
        self.spacing_m = float(spacing_m)
        self.max_residual_m = float(max_residual_m)
        self.rejected = 0  # fits refused (too little spread, or too large a residual)
        self._datum: tuple[float, float] | None = None  # (lat, lon) of the first fix
        self._pairs: deque[tuple[float, float, float, float, float]] = deque()  # e, n, x, y, travel
        self._travel = 0.0  # odometry distance driven between stored pairs [m]
        self.yaw_rad = 0.0  # odometry yaw minus ENU yaw: ENU vectors turn by this into odometry

    def add(self, lat_deg: float, lon_deg: float, odom_xy: tuple[float, float]) -> None:
        """One fix and the odometry position at its stamp."""
        if not (math.isfinite(lat_deg) and math.isfinite(lon_deg)):
            return
        if self._datum is None:
            self._datum = (lat_deg, lon_deg)
        e, n = enu_from_latlon(lat_deg, lon_deg, *self._datum)
        x, y = float(odom_xy[0]), float(odom_xy[1])
        if self._pairs:
            step = math.hypot(x - self._pairs[-1][2], y - self._pairs[-1][3])
            if step < self.spacing_m:
                return  # standing still (or nearly): nothing new about the heading
            self._travel += step
        self._pairs.append((e, n, x, y, self._travel))
        while self._pairs and self._pairs[0][4] < self._travel - self.window_m:
            self._pairs.popleft()
        if self._travel - self._pairs[0][4] >= self.min_travel_m and len(self._pairs) >= 3:
            fit = self._fit()
            if fit is None:
                self.rejected += 1
            else:
                self.yaw_rad = fit

    def _fit(self) -> float | None:
        p = np.asarray(self._pairs, dtype=np.float64)  # (N, 5)
        a = p[:, 0:2] - p[:, 0:2].mean(axis=0)  # ENU, centred
        b = p[:, 2:4] - p[:, 2:4].mean(axis=0)  # odometry, centred
        if math.sqrt(float(np.mean(np.sum(b * b, axis=1)))) < 0.25 * self.min_travel_m:
            return None  # the positions hardly spread: GPS noise would pick the angle
        cross = float(np.sum(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]))
        dot = float(np.sum(a * b))
        yaw = math.atan2(cross, dot)
        c, s = math.cos(yaw), math.sin(yaw)
        r = b - np.stack([c * a[:, 0] - s * a[:, 1], s * a[:, 0] + c * a[:, 1]], axis=-1)
        if math.sqrt(float(np.mean(np.sum(r * r, axis=1)))) > self.max_residual_m:
            return None  # the fixes do not fit one rotation of the odometry track
        return yaw

    def to_odom(self, east_m: float, north_m: float) -> tuple[float, float]:
        """An east/north offset [m] as an odometry-frame offset."""
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        return c * east_m - s * north_m, s * east_m + c * north_m

    @property
    def travel_m(self) -> float:
        return self._travel
