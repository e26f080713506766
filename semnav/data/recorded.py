"""Training samples from recorded drives: the paper's automatic labels on a robot's own recordings.

The paper labels 15 teleoperated runs of its robot (Sec. IV-A): a static semantic map of each run,
NavFN from every pose (sampled every 0.5 s) to each reachable frontier within R_max = 15 m, paths
kept when their end points are > 0.5 m apart. `semnav datagen --from-recording` does the same from
MCAP recordings (semnav's own, or any ROS 2 MCAP with PointCloud2, Image and Odometry under the
input topics of `drivers.topics`), in three streamed passes so that an hour-long drive holds only
its maps and a few seconds of scans in memory:

1. **Odometry** (small): the drive's poses by log time, its extent and the grid that covers it.
2. **The drive's map** (`DriveMap`), in the odometry frame: every scan, placed at the pose of its
   stamp, moved by its frame's transform (`frames`) and cleaned by the runtime's intake
   (`semnav.lidar_intake`: no-returns, minimum range, body box) gives per cell and scan the span
   of its returns below the canopy cut (a step, or flat ground) and the number of returns;
   every class image (the configured segmenter's argmax on the camera image; in simulator
   recordings the ground-truth class image) votes for the ground cells 2-15 m ahead, one vote
   per cell and view, fused by majority: a cell's ground point, at the height the last second's
   scans measured there, is projected through the camera model, and votes with its pixel's class
   if the line from the camera to it passes above every surface the LiDAR saw (`_ViewGround`; a
   ground point seen against the sky is not a vote). Odometry is 2-D: a height is relative to
   the base at the scan that saw it, so on hilly ground heights drift with the distance driven;
   the step test is therefore per scan (a cell is an obstacle when most scans that saw it in
   detail saw a step, unless the views saw its ground clear: `DriveMap.obstacle`).
3. **Samples** every `labels.sample_dt_s` along the drive: the last L scans (voxelised as for the
   simulator's data), the past states, a goal `labels.recorded_goal_ahead_m` further along the
   driven path, and the futures: `FutureLabeller` on a local map's cost grid (node cost 1 + w x
   class cost; strict, and inflated, where the class is strict or where most scans saw a step
   of more than `labels.recorded_step_m`; not entered where the drive knew nothing,
   `known_cells`). The local map holds
   only what was stamped within `labels.recorded_map_window_s` (30 s) around the sample: wheel
   odometry's heading drifts (in the simulator's 10-minute drive, by 51 deg), which smears a map
   of the whole drive; over 30 s it moves a cell 15 m away by well under a metre. The whole
   drive's map is still drawn, as an overview (and to show that drift).

The shards and manifest are those of the simulator's data set (`semnav.data.format`), so
`semnav train`, `semnav datagen --stats` and `semnav evaluate generator` read them unchanged.
"""

from __future__ import annotations

import bisect
import json
import math
import time
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from semnav.camera import CameraModel
from semnav.config.schema import RootConfig
from semnav.data.datagen import (
    _rebase_cloud,
    base_to_world,
    dims_from_config,
    future_arrays,
    semmap_cell_centres,
)
from semnav.data.format import FORMAT_NAME, FORMAT_VERSION, sample_schema, write_manifest, write_shard
from semnav.data.labels import CostGrid, FutureLabeller, to_base
from semnav.data.voxel import voxel_indices
from semnav.lidar_intake import IntakeSettings, lidar_intake
from semnav.log import get_logger
from semnav.messages import MessageError
from semnav.recording.reader import read_messages, recording_files

F32 = NDArray[np.float32]
F64 = NDArray[np.float64]
UNSEEN = 255  # class id of a cell no view reached


class RecordingError(ValueError):
    """A recording that cannot become a data set (missing topics, no motion, unreadable)."""


# --------------------------------------------------------------------------------------------------
# Class sources: what a class id means (cost, strict, preferred), and how a frame gives class ids
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ClassMeaning:
    names: tuple[str, ...]
    cost: F32  # (C,) class cost C_i
    strict: NDArray[np.bool_]  # (C,) never to be entered
    preferred: NDArray[np.bool_]  # (C,) the lowest-cost (walkway) classes

    @property
    def votes_for_ground(self) -> NDArray[np.bool_]:
        """(C,) classes a ground cell can be: not the sky (a ground point seen against the sky is a
        flat-ground projection past a crest, not a sky cell)."""
        return np.array([n != "sky" for n in self.names])


def sim_class_meaning(cfg: RootConfig) -> ClassMeaning:
    """The simulator's classes, for its ground-truth class images."""
    from semnav.sim.classes import ClassTable

    t = ClassTable(cfg.sim)
    return ClassMeaning(tuple(t.names), t.cost, t.strict, t.preferred)


def prompt_class_meaning(cfg: RootConfig) -> ClassMeaning:
    """The configured prompt classes, for a segmenter's argmax: strict are the keep-out classes
    (`selection.keep_out_classes`, e.g. hole) and those at the highest cost; preferred those at the
    lowest."""
    classes = cfg.segmentation.classes
    cost = np.array([c.cost for c in classes], dtype=np.float32)
    keep_out = set(cfg.selection.keep_out_classes)
    strict = np.array([c.name in keep_out for c in classes]) | (cost >= cost.max())
    return ClassMeaning(tuple(c.name for c in classes), cost, strict, cost <= cost.min())


# --------------------------------------------------------------------------------------------------
# Pass 1: odometry
# --------------------------------------------------------------------------------------------------
@dataclass
class Trajectory:
    t_s: F64  # (T,) stamps [s], increasing
    xy: F64  # (T, 2) odometry frame [m]
    yaw: F64  # (T,) [rad], unwrapped
    v_mps: F64  # (T,)
    log_offset_s: float = 0.0  # median log time - stamp: turns a stamp window into a log-time one

    def log_window_ns(self, t0: float, t1: float, margin_s: float = 2.0) -> tuple[int, int]:
        """The log-time window [ns] that holds the messages stamped in [t0, t1] (with a margin)."""
        return (
            round((t0 + self.log_offset_s - margin_s) * 1e9),
            round((t1 + self.log_offset_s + margin_s) * 1e9),
        )

    def pose_at(self, t: float) -> tuple[float, float, float] | None:
        """Interpolated (x, y, yaw) at `t`; None outside the recorded span."""
        if not self.t_s[0] <= t <= self.t_s[-1]:
            return None
        x = float(np.interp(t, self.t_s, self.xy[:, 0]))
        y = float(np.interp(t, self.t_s, self.xy[:, 1]))
        return x, y, float(np.interp(t, self.t_s, self.yaw))

    def v_at(self, t: float) -> float:
        return float(np.interp(t, self.t_s, self.v_mps))

    @property
    def s_m(self) -> F64:
        """(T,) distance driven up to each pose [m]."""
        return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(self.xy, axis=0).T))])


def _topics(cfg: RootConfig) -> dict[str, Any]:
    from drivers.topics import inputs

    return inputs(cfg.zenoh)


def read_trajectory(paths: Sequence[Path], cfg: RootConfig) -> Trajectory:
    odom = _topics(cfg)["odom"]
    ts, xs, ys, yaws, vs, offsets = [], [], [], [], [], []
    for m in read_messages(paths, topics=[odom.topic]):
        try:
            o = odom.decode(m.cdr_bytes, m.ros_type)
        except MessageError:
            continue  # counted by the runtime's rules; a bad message is simply not a pose
        if ts and o.stamp_s <= ts[-1]:
            continue
        offsets.append(m.log_time_ns * 1e-9 - o.stamp_s)
        ts.append(o.stamp_s)
        xs.append(o.x_m)
        ys.append(o.y_m)
        yaws.append(o.yaw_rad)
        vs.append(o.v_mps)
    if len(ts) < 2:
        raise RecordingError(f"no odometry on {odom.topic} (the recording needs nav_msgs/Odometry there)")
    return Trajectory(
        np.array(ts),
        np.stack([xs, ys], axis=1),
        np.unwrap(np.array(yaws)),
        np.array(vs),
        float(np.median(offsets)),
    )


# --------------------------------------------------------------------------------------------------
# Pass 2: the drive's map
# --------------------------------------------------------------------------------------------------
@dataclass
class DriveMap:
    """The 2.5-D semantic map of one drive, in the odometry frame (cell (i, j) covers
    x in [x0 + j res, ...), y in [y0 + i res, ...): rows run along y, as `CostGrid`)."""

    origin_m: tuple[float, float]  # (x0, y0) [m]
    resolution_m: float
    returns: NDArray[np.int32]  # (H, W) returns below the canopy cut, all scans
    step_votes: NDArray[np.uint16]  # (H, W) scans whose returns in the cell span > recorded_step_m
    flat_votes: NDArray[np.uint16]  # (H, W) scans with >= 2 returns in the cell spanning less
    votes: NDArray[np.uint16]  # (H, W, C) one per view that saw the cell as class c
    meaning: ClassMeaning
    classes_from: str  # "ground-truth class images" (simulator recordings) or "segmenter: <backend>"

    @property
    def shape(self) -> tuple[int, int]:
        return self.returns.shape  # type: ignore[return-value]

    @cached_property
    def obstacle(self) -> NDArray[np.bool_]:
        """(H, W) cells most scans that saw them in detail saw as a step (a wall, a trunk, a curb
        higher than the step): per scan, so 2-D odometry's height drift between scans is harmless;
        unless the camera saw the cell's ground, unhidden, as a traversable class in most of its
        views and in at least `CLEAR_VIEWS` (what moved away: a person walking a walkway leaves
        a trail of cells whose few scans in detail all saw the person, and no scan in detail saw
        free; on the 40 s drive more than half of the false obstacles lay within 0.35 m of a
        walkway's centre line)."""
        m = self.meaning
        ground = self.votes[..., ~m.strict].sum(axis=2)
        other = self.votes[..., m.strict].sum(axis=2)
        seen_clear = (ground >= CLEAR_VIEWS) & (ground > other)
        return (self.step_votes > self.flat_votes) & ~seen_clear

    def cells(self, xy: F64) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.bool_]]:
        """(N, 2) odometry-frame points -> (i, j, inside)."""
        fi = np.floor((xy[:, 1] - self.origin_m[1]) / self.resolution_m)
        fj = np.floor((xy[:, 0] - self.origin_m[0]) / self.resolution_m)
        h, w = self.shape
        inside = (fi >= 0) & (fi < h) & (fj >= 0) & (fj < w)
        return np.where(inside, fi, 0).astype(np.intp), np.where(inside, fj, 0).astype(np.intp), inside

    @cached_property
    def classes(self) -> NDArray[np.uint8]:
        """(H, W) majority class per cell; UNSEEN where no view reached it. Read once the map is
        built (`build_drive_map`): every sample of a segment reads the same grid."""
        seen = self.votes.sum(axis=2) > 0
        return np.where(seen, self.votes.argmax(axis=2), UNSEEN).astype(np.uint8)

    def class_at(self, xy: F64) -> NDArray[np.uint8]:
        i, j, inside = self.cells(xy)
        return np.where(inside, self.classes[i, j], UNSEEN).astype(np.uint8)

    def per_class(self, cls: NDArray[np.uint8], values: NDArray[Any], unseen: Any) -> NDArray[Any]:
        """`values` (C,) looked up per class id in `cls`, `unseen` where the id is UNSEEN."""
        lut = np.append(values, np.asarray(unseen, dtype=values.dtype))
        return lut[np.where(cls == UNSEEN, len(values), cls)]

    def cost_grid(self, cfg: RootConfig, unseen_cost: float) -> tuple[CostGrid, NDArray[np.uint8]]:
        """The labels' planning grid: node cost 1 + w x class cost (`unseen_cost` for a cell the
        LiDAR saw but no view did), strict where the class is strict or where the returns span
        more than `labels.recorded_step_m` (an obstacle), both inflated; not entered where the drive
        knew nothing (`known_cells`), not inflated: the unknown is not an obstacle to keep clear of."""
        cls = self.classes
        m = self.meaning
        cost = self.per_class(cls, m.cost, unseen_cost).astype(np.float64)
        strict = self.per_class(cls, m.strict, False) | self.obstacle
        unknown = ~known_cells(self.returns > 0, cls, self.resolution_m)
        return planning_grid(strict, unknown, cost, self.resolution_m, cfg), cls


CLEAR_VIEWS = 2  # views of a cell's ground as traversable that clear a step the scans saw there
KNOWN_CLOSE_M = 0.4  # holes of a drive's knowledge this narrow are known (`known_cells`) [m]


def known_cells(
    lidar: NDArray[np.bool_], classes: NDArray[np.uint8], resolution_m: float
) -> NDArray[np.bool_]:
    """(H, W) the cells the drive knew: a LiDAR return or a view, and the holes between them up to
    `KNOWN_CLOSE_M` wide (a closing). Past ~10 m a scan's returns on the ground lie a cell or more
    apart, so a cell of open ground often has none; taken as unknown, and inflated, those specks
    closed the ground beside the route to the labels' planner (on the 40 s drive the ground
    truth restricted to the raw returns reached 0.67 of the full ground truth's end points; with
    the unknown not inflated 0.75, and with the specks closed as well 0.81)."""
    seen = lidar | (classes != UNSEEN)
    r = max(1, round(KNOWN_CLOSE_M / resolution_m))
    return seen | ndimage.binary_closing(seen, structure=np.ones((2 * r + 1, 2 * r + 1), bool))


def planning_grid(
    strict: NDArray[np.bool_], unknown: NDArray[np.bool_], cost: F64, resolution_m: float, cfg: RootConfig
) -> CostGrid:
    """A recorded map's planning grid (also the label check's ground truth on what a drive knew):
    node cost 1 + w x `cost`, infinite within `labels.inflation_m` of a strict cell and on unknown
    cells; `CostGrid.strict` holds both (the labeller lets a robot standing inside an inflation
    leave through neither)."""
    lab = cfg.labels
    blocked = (ndimage.distance_transform_edt(~strict) * resolution_m <= lab.inflation_m) | unknown
    node = np.where(blocked, np.inf, 1.0 + lab.cost_weight * cost)
    return CostGrid(resolution_m, node, strict | unknown)


def _per_cell(cell: NDArray[np.intp], z: F32) -> tuple[NDArray[np.intp], F32, F32, NDArray[np.intp]]:
    """Per occupied cell of one scan: (cell, lowest z, highest z, returns), cells ascending."""
    if cell.size == 0:
        e = np.zeros(0, np.float32)
        return np.zeros(0, np.intp), e, e, np.zeros(0, np.intp)
    order = np.argsort(cell, kind="stable")
    c, zs = cell[order], z[order]
    uniq, start, count = np.unique(c, return_index=True, return_counts=True)
    return uniq, np.minimum.reduceat(zs, start), np.maximum.reduceat(zs, start), count


def _odom_xy(points_base: F32, pose: tuple[float, float, float]) -> F64:
    return base_to_world(points_base[:, :2].astype(np.float64), pose)


class _ClassImages:
    """Class ids per pixel of a recorded frame: the ground truth where the recording has it (the
    simulator's class image), else the configured segmenter's argmax on the camera image."""

    def __init__(self, cfg: RootConfig, has_gt: bool):
        self.cfg = cfg
        self.has_gt = has_gt
        self.segmenter: Any = None
        self.meaning = sim_class_meaning(cfg) if has_gt else prompt_class_meaning(cfg)

    def ids(self, msg: Any) -> NDArray[np.integer]:
        if self.has_gt:
            return np.asarray(msg.classes)
        if self.segmenter is None:
            from semnav.perception import build_segmenter

            self.segmenter = build_segmenter(self.cfg.segmentation, self.cfg.sim)
        res = self.segmenter.segment(msg.rgb)
        probs = np.asarray(res.probs)  # (C, h, w) per-class maps S_i
        ids = probs.argmax(axis=0).astype(np.uint8)
        h, w = msg.rgb.shape[:2]
        import cv2

        return cv2.resize(ids, (w, h), interpolation=cv2.INTER_NEAREST)


# Where a view's class pixels land (`_ViewGround`).
FAN_X_M = (2.0, 15.0)  # ground cells a view votes for: this far ahead [m] ...
FAN_Y_M = 12.0  # ... and this far to each side [m]
VIEW_SCANS_S = 1.0  # the ground under a view: the LiDAR scans stamped this long before it [s]
HEIGHT_CELL_M = 0.5  # ... lowest return per cell of this side [m] ...
HEIGHT_FILL_M = 1.5  # ... a cell this close to a measured one takes its height; farther, no vote [m]
OCCLUSION_TOL_M = 0.1  # a ray passing less than this below a surface still sees past it [m]
AZIMUTH_STEP_DEG = 0.5  # the occlusion test's horizon per this much azimuth


class _ViewGround:
    """The ground and surfaces around a camera view, in its base frame, from the LiDAR scans of
    the last `VIEW_SCANS_S`: where its class pixels land, and which ground cells it can see.

    The votes used to be the pixels of ground points on the plane z = 0 of the base frame: on a
    slope up the pixel aimed 10 m ahead shows the ground a few metres ahead (its class was voted
    10 m out), past a crest one far beyond, and behind a wall or a trunk the pixel shows the
    obstacle (the walkway behind it was voted wall). Here a fan cell's ground point is at its
    measured height (lowest return per `HEIGHT_CELL_M` cell; a cell farther than `HEIGHT_FILL_M`
    from any return gets no vote), and votes only if the straight line from the camera to it
    passes above every surface the LiDAR saw on the way (highest return per fine cell, below the
    canopy cut). Scan heights are relative to the base at their scan (2-D odometry): each older
    scan is shifted by its median height difference from the newest one on the cells both saw."""

    def __init__(self, scans: Sequence[F32], resolution_m: float):
        """`scans`: (N, 3) points in the view's base frame, oldest first (the newest sets the heights)."""
        self.res = resolution_m
        self.x0, self.y0 = -2.0, -FAN_Y_M - 2.0
        self.nx = math.ceil((FAN_X_M[1] + 2.0 - self.x0) / HEIGHT_CELL_M)
        self.ny = math.ceil((2 * FAN_Y_M + 4.0) / HEIGHT_CELL_M)
        ref = self._lowest(scans[-1])
        pts = [scans[-1]]
        for sc in scans[:-1]:
            low = self._lowest(sc)
            both = np.isfinite(low) & np.isfinite(ref)
            if both.sum() < 5:
                continue
            shifted = sc.copy()
            shifted[:, 2] += float(np.median(ref[both] - low[both]))
            pts.append(shifted)
        p = np.concatenate(pts)
        low = self._lowest(p)
        seen = np.isfinite(low)
        self.has_height = seen.any()
        if self.has_height:
            dist, (ii, jj) = ndimage.distance_transform_edt(~seen, return_indices=True)
            self.ground = np.where(dist * HEIGHT_CELL_M <= HEIGHT_FILL_M, low[ii, jj], np.nan)
        else:
            self.ground = low
        # Highest return per fine cell (the surfaces a ray must pass above), ground elsewhere.
        self.fnx = math.ceil(self.nx * HEIGHT_CELL_M / resolution_m)
        self.fny = math.ceil(self.ny * HEIGHT_CELL_M / resolution_m)
        fi, fj, ok = self._index(p[:, :2], resolution_m, self.fny, self.fnx)
        top = np.full(self.fny * self.fnx, -np.inf)
        np.maximum.at(top, (fi * self.fnx + fj)[ok], p[ok, 2])
        # A return every few fine cells on a wall or a trunk still blocks: each cell's top is the
        # highest of its 3 x 3 neighbourhood (a ray past an obstacle's edge is judged blocked).
        self.top = ndimage.maximum_filter(
            top.reshape(self.fny, self.fnx), size=3, mode="constant", cval=-np.inf
        )

    def _index(self, xy: F64 | F32, cell_m: float, ny: int, nx: int) -> tuple[NDArray[np.intp], ...]:
        i = np.floor((xy[..., 1] - self.y0) / cell_m).astype(np.intp)
        j = np.floor((xy[..., 0] - self.x0) / cell_m).astype(np.intp)
        ok = (i >= 0) & (i < ny) & (j >= 0) & (j < nx)
        return np.where(ok, i, 0), np.where(ok, j, 0), ok

    def _lowest(self, pts: F32) -> F64:
        i, j, ok = self._index(pts[:, :2], HEIGHT_CELL_M, self.ny, self.nx)
        low = np.full(self.ny * self.nx, np.inf)
        np.minimum.at(low, (i * self.nx + j)[ok], pts[ok, 2])
        low[~np.isfinite(low)] = np.nan
        return low.reshape(self.ny, self.nx)

    def ground_at(self, xy: F64) -> F64:
        """(N,) ground height [m] of base-frame points (N, 2); NaN where none was measured near."""
        i, j, ok = self._index(xy, HEIGHT_CELL_M, self.ny, self.nx)
        return np.where(ok, self.ground[i, j], np.nan)

    def surface_at(self, xy: F64) -> F64:
        i, j, ok = self._index(xy, self.res, self.fny, self.fnx)
        top = np.where(ok, self.top[i, j], -np.inf)
        g = self.ground_at(xy)
        return np.fmax(top, np.where(np.isnan(g), -np.inf, g))

    def visible(self, eye: F64, targets: F64) -> NDArray[np.bool_]:
        """(N,) whether the straight line from `eye` (3,) to each target (N, 3) passes above every
        surface on the way (from 0.3 m past the eye to 0.4 m short of the target).

        A horizon per azimuth: along each ray of a fan of `AZIMUTH_STEP_DEG` from the eye, the
        running maximum of the surfaces' slope seen from it, (surface - tol - eye z) / range; the
        line to a target passes above a surface at range r_s exactly when that surface's slope is
        below the target's, (target z - eye z) / range."""
        d_xy = targets[:, :2] - eye[:2]
        r_t = np.hypot(d_xy[:, 0], d_xy[:, 1])  # (N,)
        if len(targets) == 0:
            return np.ones(0, bool)
        az_t = np.arctan2(d_xy[:, 1], d_xy[:, 0])
        step = math.radians(AZIMUTH_STEP_DEG)
        b0 = math.floor(float(az_t.min()) / step)
        b_t = np.floor(az_t / step).astype(np.intp) - b0
        az = (np.arange(int(b_t.max()) + 1) + b0 + 0.5) * step  # (A,) bin centres
        r = np.arange(0.3, float(r_t.max()), self.res)  # (S,) ranges sampled
        if r.size == 0:
            return np.ones(len(targets), bool)
        q = eye[:2] + r[None, :, None] * np.stack([np.cos(az), np.sin(az)], axis=-1)[:, None, :]  # (A, S, 2)
        slope = (self.surface_at(q.reshape(-1, 2)).reshape(q.shape[:2]) - OCCLUSION_TOL_M - eye[2]) / r
        horizon = np.maximum.accumulate(slope, axis=1)  # (A, S) highest slope up to each range
        k = np.floor((r_t - 0.4 - 0.3) / self.res).astype(np.intp)  # last sample short of the target
        h = np.where(k >= 0, horizon[b_t, np.clip(k, 0, r.size - 1)], -np.inf)
        return h <= (targets[:, 2] - eye[2]) / np.maximum(r_t, 1e-6)


def _fan_cells(resolution_m: float) -> F64:
    """(M, 2) base-frame centres of the ground cells a view votes for."""
    gx, gy = np.meshgrid(
        np.arange(FAN_X_M[0], FAN_X_M[1], resolution_m),
        np.arange(-FAN_Y_M, FAN_Y_M, resolution_m),
        indexing="ij",
    )
    return np.stack([gx.ravel(), gy.ravel()], axis=1)


def build_drive_map(
    paths: Sequence[Path],
    cfg: RootConfig,
    traj: Trajectory,
    progress: Callable[[int], None] | None = None,
    window_s: tuple[float, float] | None = None,
) -> DriveMap:
    """The map of the whole drive, or of the scans and views stamped within `window_s` (a local
    map: odometry's heading drift over a long drive smears a global one, ~50 deg in 10 minutes
    in the simulator's drives, while over a 30 s window it moves a cell 15 m away by < 1 m)."""
    from semnav.frames import TransformTable

    topics = _topics(cfg)
    lab = cfg.labels
    res = lab.plan_resolution_m
    margin = lab.r_max_m + 5.0
    if window_s is None:
        within = np.ones(len(traj.t_s), bool)
        log_lo, log_hi = None, None
    else:
        within = (traj.t_s >= window_s[0]) & (traj.t_s <= window_s[1])
        log_lo, log_hi = traj.log_window_ns(*window_s)
    lo = traj.xy[within].min(axis=0) - margin
    hi = traj.xy[within].max(axis=0) + margin
    w, h = (np.ceil((hi - lo) / res).astype(int) + 1).tolist()
    names = {topics["lidar"].topic: "lidar", topics["camera"].topic: "camera"}
    if "gt_classes" in topics:
        names[topics["gt_classes"].topic] = "gt_classes"
    seen_topics = {m.topic for m in _peek(paths)}
    if topics["lidar"].topic not in seen_topics:
        raise RecordingError(
            f"no LiDAR on {topics['lidar'].topic} (sensor_msgs/PointCloud2); the recording has: "
            + ", ".join(sorted(seen_topics))
        )
    has_gt = "gt_classes" in topics and topics["gt_classes"].topic in seen_topics
    if not has_gt and topics["camera"].topic not in seen_topics:
        raise RecordingError(
            f"no camera on {topics['camera'].topic} (sensor_msgs/Image or CompressedImage): the "
            "semantic layer needs it; the recording has: " + ", ".join(sorted(seen_topics))
        )
    src = _ClassImages(cfg, has_gt)
    if has_gt:
        names.pop(topics["camera"].topic)
    n_cls = len(src.meaning.cost)
    returns = np.zeros((h, w), np.int32)
    step_votes = np.zeros((h, w), np.uint16)
    flat_votes = np.zeros((h, w), np.uint16)
    votes = np.zeros((h, w, n_cls), np.uint16)
    source = "ground-truth class images" if has_gt else f"segmenter: {cfg.segmentation.backend}"
    dmap = DriveMap(
        (float(lo[0]), float(lo[1])), res, returns, step_votes, flat_votes, votes, src.meaning, source
    )
    frames = TransformTable.from_config(cfg)
    intake = IntakeSettings.from_config(cfg)
    canopy = cfg.elevation.canopy_factor * cfg.robot.height_m
    cam = CameraModel.from_config(cfg.camera)
    eye = cam.center_robot
    # Ground cells a view votes for, 2-15 m ahead (base frame), placed on the measured ground.
    fan = _fan_cells(res)
    fan = fan[np.hypot(*(fan - eye[:2]).T) > 0.5]
    ground_ok = src.meaning.votes_for_ground
    recent: deque[tuple[float, F64, F32]] = deque()  # (stamp, odometry xy (N, 2), z (N,)) of scans
    for m in read_messages(paths, topics=list(names), start_ns=log_lo, end_ns=log_hi):
        kind = names[m.topic]
        try:
            msg = topics[kind].decode(m.cdr_bytes, m.ros_type)
        except MessageError:
            continue
        pose = traj.pose_at(msg.stamp_s)
        if pose is None:
            continue
        in_window = window_s is None or window_s[0] <= msg.stamp_s <= window_s[1]
        if kind == "lidar":
            try:
                T = frames.base_from(msg.frame_id)
            except MessageError:
                continue
            pts = lidar_intake(msg.points, T, intake)[0]
            near = np.hypot(pts[:, 0], pts[:, 1]) <= lab.cloud_max_range_m
            pts = pts[near & (pts[:, 2] <= canopy)]
            odom_xy = _odom_xy(pts, pose)
            recent.append((msg.stamp_s, odom_xy, pts[:, 2].copy()))
            while recent and recent[0][0] < msg.stamp_s - VIEW_SCANS_S - 0.5:
                recent.popleft()
            if not in_window:
                continue  # (a scan just before the window still places the first views' votes)
            i, j, inside = dmap.cells(odom_xy)
            flat_idx = (i * w + j)[inside]
            cell, lo_z, hi_z, count = _per_cell(flat_idx, pts[inside, 2])
            returns.ravel()[cell] += count.astype(np.int32)
            span = hi_z - lo_z
            step_votes.ravel()[cell[span > lab.recorded_step_m]] += 1
            flat_votes.ravel()[cell[(span <= lab.recorded_step_m) & (count >= 2)]] += 1
            if progress is not None:
                progress(1)
        elif in_window:
            cells, c = _view_votes(src.ids(msg), cam, eye, fan, recent, msg.stamp_s, pose, res)
            ok = c < n_cls
            ok[ok] = ground_ok[c[ok]]
            i, j, inside = dmap.cells(base_to_world(cells, pose))
            sel = inside & ok
            np.add.at(votes, (i[sel], j[sel], c[sel]), 1)
    return dmap


def _view_votes(
    ids: NDArray[np.integer],
    cam: CameraModel,
    eye: F64,
    fan: F64,
    recent: Iterable[tuple[float, F64, F32]],
    stamp_s: float,
    pose: tuple[float, float, float],
    resolution_m: float,
) -> tuple[F64, NDArray[np.intp]]:
    """One view's votes: (M, 2) base-frame fan cells and (M,) the class id of the pixel each one's
    ground point lands in (`_ViewGround`); none without a scan in the last `VIEW_SCANS_S`."""
    none = np.zeros((0, 2)), np.zeros(0, np.intp)
    if ids.shape != (cam.height_px, cam.width_px):
        return none
    scans = []
    for t, xy, z in recent:
        if stamp_s - VIEW_SCANS_S <= t <= stamp_s + 0.05:
            scans.append(np.concatenate([to_base(xy, pose), z[:, None]], axis=1).astype(np.float32))
    if not scans:
        return none
    view = _ViewGround(scans, resolution_m)
    if not view.has_height:
        return none
    z = view.ground_at(fan)
    has = np.isfinite(z)
    pts = np.concatenate([fan[has], z[has, None]], axis=1)  # (K, 3)
    proj = cam.project(pts)
    rows, cols = proj.pixel_indices()
    sel = np.flatnonzero(proj.valid)
    sel = sel[view.visible(eye, pts[sel])]
    return pts[sel, :2], ids[rows[sel], cols[sel]].astype(np.intp)


def _peek(paths: Sequence[Path], n: int = 2000) -> Iterable[Any]:
    """The first messages (topic discovery without reading the whole drive)."""
    for k, m in enumerate(read_messages(paths)):
        if k >= n:
            return
        yield m


# --------------------------------------------------------------------------------------------------
# Pass 3: samples
# --------------------------------------------------------------------------------------------------
def build_samples(
    paths: Sequence[Path],
    cfg: RootConfig,
    traj: Trajectory,
    meaning: ClassMeaning,
    drive_index: int,
    rng: np.random.Generator,
    emit: Callable[[dict[str, np.ndarray]], None],
    max_samples: int | None = None,
    maps: LocalMapLog | None = None,
) -> int:
    """Stream the scans once more and emit one sample every `labels.sample_dt_s`; returns the count.

    The samples of each `labels.recorded_map_segment_s` share one local map, built from the scans
    and views stamped within `labels.recorded_map_window_s` around the segment (`build_drive_map`
    with a window): the futures are planned on what the robot saw around then, in an odometry
    frame that has not drifted far. `maps` keeps each local map and which samples it labelled
    (the label check, `semnav.replay.drive.compare_with_ground_truth`, reads them)."""
    from semnav.frames import TransformTable

    lab, d = cfg.labels, dims_from_config(cfg)
    seg_s = lab.recorded_map_segment_s
    half_s = max(0.0, (lab.recorded_map_window_s - seg_s) / 2.0)
    t0 = float(traj.t_s[0])
    local: _LocalMap | None = None

    def local_map(t: float) -> _LocalMap:
        nonlocal local
        seg = int((t - t0) // seg_s)
        if local is None or local.segment != seg:
            a = t0 + seg * seg_s
            dmap = build_drive_map(paths, cfg, traj, window_s=(a - half_s, a + seg_s + half_s))
            grid, _ = dmap.cost_grid(cfg, unseen_cost=lab.recorded_unseen_cost)
            labeller = FutureLabeller.from_grid(
                grid, lab, cfg.robot, cfg.model.n_waypoints, cfg.model.waypoint_dt_s
            )
            local = _LocalMap(seg, dmap, labeller)
            if maps is not None:
                maps.add_map(seg, dmap)
        return local

    traversable_lut = np.append(~meaning.strict, True)  # UNSEEN: judged by height alone
    semmap_xy = semmap_cell_centres(cfg)  # (G, G, 2) base frame
    frames = TransformTable.from_config(cfg)
    intake = IntakeSettings.from_config(cfg)
    canopy = cfg.elevation.canopy_factor * cfg.robot.height_m
    s_cum = traj.s_m
    lidar = _topics(cfg)["lidar"]
    keep_s = d.n_clouds * lab.cloud_dt_s + 1.0
    scans: deque[tuple[float, F32, tuple[float, float, float]]] = deque()
    t_next = traj.t_s[0] + max(lab.sample_dt_s, d.history_states * cfg.model.history_dt_s)
    t_last = traj.t_s[-1] - d.n_waypoints * cfg.model.waypoint_dt_s
    n = 0
    for msg_rec in read_messages(paths, topics=[lidar.topic]):
        try:
            msg = lidar.decode(msg_rec.cdr_bytes, msg_rec.ros_type)
            T = frames.base_from(msg.frame_id)
        except MessageError:
            continue
        pose = traj.pose_at(msg.stamp_s)
        if pose is None:
            continue
        scans.append((msg.stamp_s, lidar_intake(msg.points, T, intake)[0], pose))
        while scans and scans[0][0] < msg.stamp_s - keep_s:
            scans.popleft()
        while t_next <= msg.stamp_s and t_next <= t_last:
            s = _sample(cfg, traj, local_map(t_next), traversable_lut, semmap_xy, canopy, s_cum, scans,
                        t_next, drive_index, rng)  # fmt: skip
            t_next += lab.sample_dt_s
            if s is not None:
                emit(s)
                if maps is not None and local is not None:
                    maps.add_sample(float(s["t_s"]), local.segment)
                n += 1
                if max_samples is not None and n >= max_samples:
                    return n
    return n


class LocalMapLog:
    """The local maps a drive's samples were labelled on (what the drive knew around each sample),
    kept small: per map its origin, class per cell (UNSEEN where no view reached), whether any
    LiDAR return fell in the cell, and the step test's obstacles; and per sample (by its `t_s`)
    the map it was labelled on. Written beside the shards (`drive00_local_maps.npz`) for the label
    check; training does not read it."""

    def __init__(self, resolution_m: float) -> None:
        self.resolution_m = resolution_m
        self.maps: dict[int, dict[str, np.ndarray]] = {}
        self.sample_t_s: list[float] = []
        self.sample_segment: list[int] = []

    def add_map(self, segment: int, dmap: DriveMap) -> None:
        self.maps[segment] = {
            "origin_m": np.array(dmap.origin_m, np.float64),
            "classes": dmap.classes,
            "lidar": dmap.returns > 0,
            "obstacle": dmap.obstacle,
        }

    def add_sample(self, t_s: float, segment: int) -> None:
        self.sample_t_s.append(t_s)
        self.sample_segment.append(segment)

    def save(self, path: Path) -> Path:
        arrays: dict[str, np.ndarray] = {
            "resolution_m": np.float64(self.resolution_m),
            "sample_t_s": np.array(self.sample_t_s, np.float64),
            "sample_segment": np.array(self.sample_segment, np.int64),
            "segments": np.array(sorted(self.maps), np.int64),
        }
        for seg, m in self.maps.items():
            arrays.update({f"s{seg:05d}_{k}": v for k, v in m.items()})
        np.savez_compressed(path, **arrays)  # type: ignore[arg-type]
        return path


@dataclass(frozen=True)
class SavedLocalMap:
    """One local map as `LocalMapLog` saved it (odometry frame; rows along y, as `DriveMap`)."""

    origin_m: tuple[float, float]
    resolution_m: float
    classes: NDArray[np.uint8]  # (H, W) UNSEEN where no view reached the cell
    lidar: NDArray[np.bool_]  # (H, W) some return fell in the cell
    obstacle: NDArray[np.bool_]  # (H, W) most scans saw a step there

    @cached_property
    def known(self) -> NDArray[np.bool_]:
        """(H, W) cells the drive knew (`known_cells`: the labels' planner enters no other)."""
        return known_cells(self.lidar, self.classes, self.resolution_m)

    def cells(self, xy: F64) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.bool_]]:
        """(..., 2) odometry-frame points -> (i, j, inside), as `DriveMap.cells`."""
        fi = np.floor((xy[..., 1] - self.origin_m[1]) / self.resolution_m)
        fj = np.floor((xy[..., 0] - self.origin_m[0]) / self.resolution_m)
        h, w = self.classes.shape
        inside = (fi >= 0) & (fi < h) & (fj >= 0) & (fj < w)
        return np.where(inside, fi, 0).astype(np.intp), np.where(inside, fj, 0).astype(np.intp), inside

    def cell_xy(self, i: NDArray[np.integer], j: NDArray[np.integer]) -> F64:
        r = self.resolution_m
        return np.stack([self.origin_m[0] + (j + 0.5) * r, self.origin_m[1] + (i + 0.5) * r], axis=-1)


def load_local_maps(path: Path) -> tuple[dict[int, SavedLocalMap], F64, NDArray[np.int64]]:
    """(maps by segment, sample t_s (N,), sample segment (N,)) of a `LocalMapLog` file."""
    with np.load(path, allow_pickle=False) as z:
        res = float(z["resolution_m"])
        maps = {
            int(seg): SavedLocalMap(
                tuple(float(v) for v in z[f"s{seg:05d}_origin_m"]),  # type: ignore[arg-type]
                res,
                z[f"s{seg:05d}_classes"],
                z[f"s{seg:05d}_lidar"],
                z[f"s{seg:05d}_obstacle"],
            )
            for seg in z["segments"]
        }
        return maps, z["sample_t_s"], z["sample_segment"]


class _LocalMap(NamedTuple):
    """The map the samples of one segment are labelled on, and its labeller."""

    segment: int
    dmap: DriveMap
    labeller: FutureLabeller


def _sample(
    cfg: RootConfig,
    traj: Trajectory,
    local: _LocalMap,
    traversable_lut: NDArray[np.bool_],
    semmap_xy: F64,
    canopy_m: float,
    s_cum: F64,
    scans: deque[tuple[float, F32, tuple[float, float, float]]],
    t_s: float,
    drive_index: int,
    rng: np.random.Generator,
) -> dict[str, np.ndarray] | None:
    lab, d = cfg.labels, dims_from_config(cfg)
    pose = traj.pose_at(t_s)
    if pose is None:
        return None
    dmap, labeller, cls_map = local.dmap, local.labeller, local.dmap.classes
    ox, oy = dmap.origin_m
    pose_grid = (pose[0] - ox, pose[1] - oy, pose[2])  # the labeller's grid has its corner at 0
    fut_g = labeller.futures(pose_grid, traj.v_at(t_s))  # (M, W, 2) grid frame
    if len(fut_g) == 0:
        return None
    stamps = [s[0] for s in scans]
    clouds = np.zeros((d.n_clouds, d.n_points, 4), np.float32)
    labels = np.zeros((d.n_clouds, d.n_points), np.uint8)
    mask = np.zeros((d.n_clouds, d.n_points), bool)
    classes = np.zeros((d.n_clouds, d.n_points), np.uint8)
    for li in range(d.n_clouds):
        t_k = t_s - (d.n_clouds - 1 - li) * lab.cloud_dt_s  # oldest first
        k = min(max(bisect.bisect_right(stamps, t_k) - 1, 0), len(scans) - 1)
        if not scans or abs(stamps[k] - t_k) > lab.cloud_dt_s:
            continue  # no scan near that time
        _, pts, pose_k = scans[k]
        cloud = _rebase_cloud(pts, pose_k, pose, 0.0, 0.0)
        idx, _ = voxel_indices(cloud, cfg.model.voxel_m, d.n_points, rng, lab.cloud_max_range_m)
        if idx[0] < 0:
            continue
        clouds[li] = cloud[idx]
        i, j, inside = dmap.cells(_odom_xy(pts, pose_k))
        c = np.where(inside, cls_map[i, j], UNSEEN)[idx]
        # Height above the lowest return of the point's cell in the same scan (drift-free).
        flat_idx = np.where(inside, i * dmap.shape[1] + j, -1)
        cells, lo_z, _, _ = _per_cell(flat_idx, pts[:, 2])
        low = lo_z[np.searchsorted(cells, flat_idx[idx])]
        above = pts[idx, 2] - low
        # A point is traversable ground if its cell's class is and it lies within a step of the
        # cell's lowest return (a person or a wall on a walkway cell is not).
        ground = traversable_lut[np.minimum(c, len(traversable_lut) - 1)] & (above <= lab.recorded_step_m)
        labels[li] = ground.astype(np.uint8)
        classes[li] = np.where(c == UNSEEN, 0, c).astype(np.uint8)
        mask[li] = above <= canopy_m
    states = np.zeros((d.history_states, 4), np.float32)
    c_, s_ = math.cos(pose[2]), math.sin(pose[2])
    for si in range(d.history_states):
        t_k = max(t_s - (d.history_states - 1 - si) * cfg.model.history_dt_s, float(traj.t_s[0]))
        p_k = traj.pose_at(t_k) or pose
        v = traj.v_at(t_k)
        vw = v * np.array([math.cos(p_k[2]), math.sin(p_k[2])])
        states[si, :2] = to_base(np.array(p_k[:2]), pose)
        states[si, 2:] = [c_ * vw[0] + s_ * vw[1], -s_ * vw[0] + c_ * vw[1]]
    s_now = float(np.interp(t_s, traj.t_s, s_cum))
    goal_s = min(s_now + lab.recorded_goal_ahead_m, float(s_cum[-1]))
    goal_xy = np.array([np.interp(goal_s, s_cum, traj.xy[:, 0]), np.interp(goal_s, s_cum, traj.xy[:, 1])])
    g_b = to_base(goal_xy, pose)
    goal = np.array([math.hypot(*g_b), math.atan2(g_b[1], g_b[0])], np.float32)
    futures, vel, f_mask, n_f = future_arrays(to_base(fut_g, pose_grid), d, cfg.model.waypoint_dt_s)
    t_future = t_s + cfg.model.waypoint_dt_s * np.arange(1, d.n_waypoints + 1)
    driven = np.stack([traj.pose_at(min(t, float(traj.t_s[-1]))) or pose for t in t_future])[:, :2]
    sem_cls = dmap.class_at(base_to_world(semmap_xy.reshape(-1, 2), pose)).reshape(semmap_xy.shape[:2])
    sem_cost = dmap.per_class(sem_cls, dmap.meaning.cost, lab.recorded_unseen_cost)
    return {
        "clouds": clouds,
        "cloud_labels": labels,
        "cloud_label_mask": mask,
        "cloud_classes": classes,
        "states": states,
        "goal_polar": goal,
        "futures": futures,
        "future_vel": vel.astype(np.float32),
        "future_mask": f_mask,
        "n_futures": np.int32(n_f),
        "driven_future": to_base(driven, pose).astype(np.float32),
        "semmap_cost": sem_cost.astype(np.float32),
        "semmap_classes": np.where(sem_cls == UNSEEN, 0, sem_cls).astype(np.uint8),
        "pose_world": np.array(pose, np.float32),
        "world_index": np.int32(drive_index),
        "route_index": np.int32(0),
        "t_s": np.float32(t_s - traj.t_s[0]),
    }


# --------------------------------------------------------------------------------------------------
# The whole set
# --------------------------------------------------------------------------------------------------
def dataset_from_recordings(
    cfg: RootConfig,
    recordings: Sequence[str | Path],
    out_dir: str | Path,
    *,
    seed: int = 0,
    max_samples: int | None = None,
    show_progress: bool = True,
) -> dict[str, Any]:
    """One drive per recording argument (a file, or a directory of a drive's split files): shards
    and manifest.json in `out_dir`, as `semnav datagen` writes them; returns the manifest."""
    import hashlib

    log = get_logger("data.recorded")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    dims = dims_from_config(cfg)
    t0 = time.perf_counter()
    shards: list[dict[str, Any]] = []
    drives: list[dict[str, Any]] = []
    classes: dict[str, list[Any]] = {}
    for k, rec in enumerate(recordings):
        files = recording_files(rec)
        if not files:
            raise RecordingError(f"no .mcap files in {rec}")
        info, drive_shards, meaning = _label_drive(cfg, files, k, out, seed, max_samples, show_progress)
        shards += drive_shards
        drives.append(info)
        classes = {
            "names": list(meaning.names),
            "strict": [bool(x) for x in meaning.strict],
            "preferred": [bool(x) for x in meaning.preferred],
        }
        log.info("drive labelled", recording=str(rec), samples=info["samples"], distance_m=info["distance_m"])
    schema = {k: {"dtype": dt, "shape": list(sh)} for k, (dt, sh) in sample_schema(dims).items()}
    cfg_blocks = {k: cfg.model_dump(mode="json")[k] for k in ("labels", "lidar", "robot", "model", "frames")}
    lab = cfg.labels
    manifest = {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "schema": schema,
        "seed": seed,
        "profile": "recorded",
        "source": "recordings",
        "drives": drives,
        # What the class ids of semmap_classes / cloud_classes mean (training reads strict/preferred).
        "classes": classes,
        "n_worlds": len(recordings),
        "n_samples": int(sum(s["n_samples"] for s in shards)),
        "shards": sorted(shards, key=lambda s: s["file"]),
        "semmap": {
            "resolution_m": lab.semmap_resolution_m,
            "size_m": lab.semmap_size_m,
            "x_min_m": lab.semmap_x_min_m,
            "y_min_m": -lab.semmap_size_m / 2,
        },
        "frames": "base frame of the current pose: x forward, y left, z up [m]",
        "config_digest": hashlib.sha256(json.dumps(cfg_blocks, sort_keys=True).encode()).hexdigest()[:16],
        "config": cfg_blocks,
        "elapsed_s": round(time.perf_counter() - t0, 2),
        "created_unix": int(time.time()),
    }
    write_manifest(out, manifest)
    return manifest


def _label_drive(
    cfg: RootConfig,
    files: Sequence[Path],
    k: int,
    out: Path,
    seed: int,
    max_samples: int | None,
    show_progress: bool,
) -> tuple[dict[str, Any], list[dict[str, Any]], ClassMeaning]:
    """Drive `k`'s three passes: its manifest entry, its shards (written to `out`), its classes."""
    from tqdm import tqdm

    dims = dims_from_config(cfg)
    traj = read_trajectory(files, cfg)
    n_scans = sum(1 for _ in read_messages(files, topics=[_topics(cfg)["lidar"].topic]))
    with tqdm(total=n_scans, unit="scan", desc=f"map {k}", disable=not show_progress) as bar:
        dmap = build_drive_map(files, cfg, traj, progress=bar.update)
    shards: list[dict[str, Any]] = []
    samples: list[dict[str, np.ndarray]] = []
    rng = np.random.default_rng(np.random.SeedSequence([seed, k, 7]))

    def flush() -> None:
        name = f"d{k:05d}-{len(shards):03d}.npz"
        n = write_shard(out / name, samples, dims, cfg.labels.compress)
        shards.append({"file": name, "n_samples": n, "world_index": k, "world_seed": -1})
        samples.clear()

    n_expected = int((traj.t_s[-1] - traj.t_s[0]) / cfg.labels.sample_dt_s)
    with tqdm(total=n_expected, unit="sample", desc=f"samples {k}", disable=not show_progress) as bar:

        def emit(s: dict[str, np.ndarray]) -> None:
            samples.append(s)
            bar.update(1)
            if len(samples) >= cfg.labels.samples_per_shard:
                flush()

        maps = LocalMapLog(dmap.resolution_m)
        n = build_samples(files, cfg, traj, dmap.meaning, k, rng, emit, max_samples, maps)
    if samples:
        flush()
    png = save_drive_png(dmap, traj, out / f"drive{k:02d}_map.png")
    local_maps = maps.save(out / f"drive{k:02d}_local_maps.npz")
    info = {
        "recording": [str(f) for f in files],
        "samples": n,
        "duration_s": round(float(traj.t_s[-1] - traj.t_s[0]), 2),
        "distance_m": round(float(traj.s_m[-1]), 1),
        "map_png": png.name,
        "local_maps": local_maps.name,
        "classes_from": dmap.classes_from,
    }
    return info, shards, dmap.meaning


def save_drive_png(dmap: DriveMap, traj: Trajectory, path: Path) -> Path:
    """Top-down picture of a drive's map: class cost (grey, darker = costlier), strict cells red,
    cells nothing reached black, the driven route blue."""
    from semnav.png import save_png

    cls = dmap.classes
    m = dmap.meaning
    cost = dmap.per_class(cls, m.cost, np.nan)
    top = float(np.nanmax(m.cost[~m.strict])) if (~m.strict).any() else 1.0
    grey = np.where(np.isnan(cost), 0.0, 230.0 - 180.0 * np.clip(cost / max(top, 1e-6), 0, 1))
    img = np.repeat(grey[..., None], 3, axis=2).astype(np.uint8)
    strict = dmap.per_class(cls, m.strict, False)
    img[strict] = (200, 40, 40)
    img[(cls == UNSEEN) & (dmap.returns > 0)] = (120, 120, 160)
    i, j, inside = dmap.cells(traj.xy)
    img[i[inside], j[inside]] = (30, 80, 230)
    return save_png(img[::-1], path, channels="rgb")  # north up
