"""A scripted drive: the simulated robot follows a route the way a teleoperator would, recorded.

This is what a team does on its own robot before training: drive it along the walkways with a
joystick while `semnav run --record` (or `ros2 bag record`) writes the sensors. Here the simulator
stands in for the robot, under the simulated clock: a chain of walkway-preferring routes through one
procedural world (Dijkstra legs on its cost map, `semnav.data.labels.plan_route`) is followed by the
same pure-pursuit "teleoperator" the synthetic data set uses (`PathFollower`), on the simulator's
physics with its odometry noise, and every sensor message the simulator publishes (LiDAR, camera,
odometry, GPS, and the ground-truth class image) is encoded to ROS 2 CDR and written to MCAP under
the runtime's input topics, as the robot records. The recording's metadata names the world
(profile, seed, size), so the labels built from it can be checked against the world's ground truth
(`compare_with_ground_truth`).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from runtime.clock import SimClock
from runtime.simulated import SimScheduler
from runtime.slots import SlotBoard
from runtime.task import Task
from semnav.config.schema import RootConfig
from semnav.data.datagen import base_to_world
from semnav.data.labels import CostGrid, FutureLabeller, PathFollower, grid_dijkstra, plan_route, to_base
from semnav.data.recorded import UNSEEN, RecordingError, planning_grid
from semnav.harness.simworld import SimWorldTask
from semnav.messages import VelocityCommand
from semnav.recording import Recorder
from semnav.replay.recorded_config import recording_metadata
from semnav.replay.runner import ReplayClock
from semnav.replay.simrecord import EPOCH0_NS, SimRecordingWriter
from semnav.sim.classes import ClassTable
from semnav.sim.episode import SimEpisode
from semnav.sim.world import World
from semnav.sim.worldgen import generate_world

F64 = np.ndarray
TELEOP_LOOKAHEAD_M = 1.2  # shorter than the synthetic set's 2 m: corners are not cut into walls
GROUND_TRUTH_FILE = "ground_truth.npz"  # beside the recording: true poses and the world's name


@dataclass
class DriveRecording:
    files: list[Path]
    messages: int
    time_s: float  # simulated time driven [s]
    distance_m: float  # true path length driven [m]
    route: F64  # (P, 2) the route the teleoperator followed, world frame [m]
    world_meta: dict[str, str]


def drive_route_chain(
    cfg: RootConfig, world: World, length_m: float, rng: np.random.Generator, leg_m: tuple[float, float]
) -> F64:
    """(P, 2) world-frame route of at least `length_m` (or as long as the world allows): Dijkstra
    legs on the labels' route grid between random preferred cells `leg_m` apart, each leg starting
    where the last ended (a teleoperator's tour of the walkways)."""
    table = ClassTable(cfg.sim)
    lab = cfg.labels
    # Kept clear by the footprint's half-diagonal and 0.5 m (a teleoperator does not brush walls;
    # the labels' 0.5 m inflation is less than the 0.9 m footprint's 0.64 m half-diagonal).
    clear_m = max(lab.inflation_m, cfg.robot.footprint_m / math.sqrt(2.0) + 0.5)
    grid = CostGrid.from_world(world, table, lab.route_resolution_m, clear_m, lab.cost_weight)
    # The route keeps R_max (and 5 m) from the world's edge, so that the disc every label plans in
    # lies in the world: past the edge the simulator's sensors see its edge cells continued while
    # its ground truth (and the labels built on it) has a wall.
    edge_m = min(lab.r_max_m + 5.0, 0.2 * min(world.size_m))
    centres = grid.cell_xy(*np.indices(grid.node_cost.shape))  # (H, W, 2) [m]
    near_edge = np.any((centres < edge_m) | (centres > np.asarray(world.size_m) - edge_m), axis=-1)
    grid.node_cost[near_edge] = np.inf
    pref = np.argwhere(table.preferred[world.cls[::5, ::5]])  # (N, 2) i, j on a 5-cell lattice
    if len(pref) < 2:
        raise ValueError("the world has no preferred (walkway) cells to drive on")
    cells_xy = (pref[:, ::-1] + 0.5) * 5 * world.resolution_m  # (N, 2) x, y [m]
    margin = min(10.0, 0.1 * min(world.size_m))  # the world's edge is a wall
    inner = np.all((cells_xy >= margin) & (cells_xy <= np.asarray(world.size_m) - margin), axis=1)
    cells_xy = cells_xy[inner]
    ij = np.array([grid.to_cell(c) for c in cells_xy]).reshape(-1, 2)
    cells_xy = cells_xy[np.isfinite(grid.node_cost[ij[:, 0], ij[:, 1]])]  # not inside an inflation
    if len(cells_xy) < 2:
        raise ValueError(f"the world has no walkway cells {margin:.0f} m or more from its edge")
    here = cells_xy[rng.integers(len(cells_xy))]
    legs: list[F64] = []
    total = 0.0
    cells_ij = np.array([grid.to_cell(c) for c in cells_xy]).reshape(-1, 2)
    for _ in range(400):
        if total >= length_m:
            break
        cost_to, _ = grid_dijkstra(grid.node_cost, grid.to_cell(here), grid.resolution_m)
        d = np.hypot(*(cells_xy - here).T)
        reach = np.isfinite(cost_to[cells_ij[:, 0], cells_ij[:, 1]])
        near = np.flatnonzero((d >= leg_m[0]) & (d <= leg_m[1]) & reach)
        if near.size == 0:
            if legs:
                break  # a dead end: the tour ends here
            here = cells_xy[rng.integers(len(cells_xy))]  # an island of walkway: start elsewhere
            continue
        goal = cells_xy[rng.choice(near)]
        path = plan_route(grid, here, goal)
        if path is None or len(path) < 4:
            continue
        if legs:
            path = path[1:]
        legs.append(path)
        total += float(np.hypot(*np.diff(path, axis=0).T).sum())
        here = path[-1]
    if not legs:
        raise ValueError("no drivable route found in this world")
    return np.concatenate(legs)


class TeleopTask(Task):
    """The teleoperator: pure pursuit on the robot's true pose, written as the velocity command.
    It keeps the true poses it drove from (the simulator's ground truth, saved beside the recording)."""

    def __init__(self, episode: SimEpisode, board: SlotBoard, follower: PathFollower, rate_hz: float):
        super().__init__(name="teleop", rate_hz=rate_hz)
        self.ep, self.board, self.follower = episode, board, follower
        self.finished = False
        self.truth: list[tuple[float, float, float, float, float]] = []  # (t, x, y, yaw, v)

    def step(self, now: float) -> None:
        x, y, yaw = (float(v) for v in self.ep.sim.state.pose)
        self.truth.append((now, x, y, yaw, float(self.ep.sim.state.v_mps)))
        cmd = self.follower.command(x, y, yaw)
        if cmd is None:
            self.finished = True
            cmd = (0.0, 0.0)
        self.board["command"].write(VelocityCommand(*cmd))


def _drives_clear(
    cfg: RootConfig,
    world: World,
    route: F64,
    cruise_mps: float,
    start: tuple[float, float, float],
    duration_s: float,
    seed: int,
) -> bool:
    """Drive `route` on the simulator's physics alone (no sensors; the true motion depends only on
    the commands, which depend only on the true pose): True when it stays clear of everything."""
    ep = SimEpisode(cfg, world, start, (float(route[-1, 0]), float(route[-1, 1])), seed=seed)
    follower = PathFollower(route, cruise_mps, TELEOP_LOOKAHEAD_M)
    dt = 1.0 / cfg.rates.tasks.planner_hz
    for _ in range(round(duration_s / dt)):
        x, y, yaw = (float(v) for v in ep.sim.state.pose)
        cmd = follower.command(x, y, yaw)
        if cmd is None:
            break
        ep.step(cmd[0], cmd[1], dt)
        if ep.log.collisions:
            return False
    return True


def record_scripted_drive(
    cfg: RootConfig,
    directory: str | Path,
    *,
    profile: str = "unseen",
    world_seed: int = 0,
    world_size_m: float | None = None,
    duration_s: float = 600.0,
    seed: int = 0,
    prefix: str = "drive",
    max_lidar_points: int | None = None,
    camera_hz: float | None = None,
    progress: bool = True,
) -> DriveRecording:
    """Drive one procedural world for `duration_s` simulated seconds and record it under `directory`.

    `max_lidar_points` thins each scan (every n-th return) before it is recorded, for small test
    recordings; the default records the scans as the simulator's OS1-like LiDAR gives them.
    `camera_hz` records the camera slower than its configured rate (the labels need a few views of
    each cell, not every frame)."""
    from tqdm import tqdm

    world = generate_world(cfg.sim, profile, world_seed, size_m=world_size_m)
    rng = np.random.default_rng(np.random.SeedSequence([seed, world_seed, 22]))
    cruise = min(cfg.labels.speed_mps, cfg.robot.max_speed_mps)
    size = min(world.size_m)
    leg = (min(40.0, 0.3 * size), min(120.0, 0.8 * size))
    for _attempt in range(8):  # a route the teleoperator drives without touching anything
        route = drive_route_chain(cfg, world, cruise * duration_s * 1.2, rng, leg)
        start = (
            float(route[0, 0]),
            float(route[0, 1]),
            PathFollower(route, cruise, TELEOP_LOOKAHEAD_M).initial_yaw(),
        )
        if _drives_clear(cfg, world, route, cruise, start, duration_s, seed):
            break
    else:
        raise RuntimeError("no route of this world could be driven without a collision; try another seed")
    follower = PathFollower(route, cruise, TELEOP_LOOKAHEAD_M)
    world_meta = {
        "world_profile": profile,
        "world_seed": str(world_seed),
        "world_size_m": "" if world_size_m is None else str(world_size_m),
        "drive_seed": str(seed),
    }
    clock = ReplayClock(epoch0_s=EPOCH0_NS / 1e9)
    rec = Recorder.from_config(
        cfg.recording,
        clock,
        prefix=prefix,
        metadata=recording_metadata(cfg, source="semnav.replay.drive", **world_meta),
    )
    rec.directory = Path(directory)
    rec.start()
    writer = SimRecordingWriter(cfg, rec, clock)
    ep = SimEpisode(cfg, world, start, (float(route[-1, 0]), float(route[-1, 1])), seed=seed)
    board = SlotBoard(SimClock())
    board.add("command")
    board.add("goal_state")

    def deliver(name: str, msg: object) -> None:
        from semnav.messages import PointCloud

        if name == "lidar" and max_lidar_points is not None and isinstance(msg, PointCloud):
            n = msg.points.shape[0]
            if n > max_lidar_points:
                msg = PointCloud(msg.points[:: -(-n // max_lidar_points)].copy(), msg.stamp_s, msg.frame_id)
        if name == "goal":
            return  # a teleoperated drive has no goal
        writer.input(name, msg)

    r = cfg.rates
    sched: SimScheduler
    teleop = TeleopTask(ep, board, follower, r.tasks.planner_hz)
    sim_task = SimWorldTask(
        ep,
        board,
        deliver,
        physics_hz=r.tasks.planner_hz,
        lidar_hz=r.inputs.lidar.rate_hz,
        camera_hz=camera_hz or r.inputs.camera.rate_hz,
        odom_hz=r.inputs.odom.rate_hz,
        stop=lambda reason: sched.request_stop(reason),
        timeout_s=duration_s,
        gps_hz=None,  # (a GPS fix is optional in a recording; the teleoperated drive has none)
    )
    sched = SimScheduler([teleop, sim_task], clock=clock)
    bar = tqdm(total=round(duration_s), unit="sim s", disable=not progress, desc="drive")
    try:
        while sched.stop_reason is None and not teleop.finished:
            sched.run(1.0)
            bar.update(1)
    finally:
        bar.close()
        sched.shutdown()
        rec.close()
    status = rec.status()
    if status["dropped_full"] or status["rejected"] or status["failed"]:
        raise RuntimeError(f"the recorder lost messages: {status}")
    truth = np.asarray(teleop.truth, dtype=np.float64)  # (T, 5)
    np.savez_compressed(
        Path(directory) / GROUND_TRUTH_FILE,
        t_s=truth[:, 0],
        pose=truth[:, 1:4],
        v_mps=truth[:, 4],
        world=json.dumps(world_meta),
    )
    path = ep.executed_path()
    dist = float(np.hypot(*np.diff(path[:, 1:], axis=0).T).sum()) if len(path) > 1 else 0.0
    if ep.log.collisions:
        raise RuntimeError(f"the scripted drive collided at {ep.log.collided_at}; try another seed")
    return DriveRecording(list(rec.files), writer.messages, clock.now(), dist, route, world_meta)


@dataclass
class GroundTruth:
    """A scripted drive's true poses (world frame) and its world: the simulator's ground truth."""

    t_s: F64  # (T,) simulated time = the recording's stamps [s]
    pose: F64  # (T, 3) x, y, yaw [m, m, rad]
    v_mps: F64  # (T,)
    world: World

    def pose_at(self, t: float) -> tuple[float, float, float] | None:
        if not self.t_s[0] <= t <= self.t_s[-1]:
            return None
        k = int(np.clip(np.searchsorted(self.t_s, t), 0, len(self.t_s) - 1))
        return float(self.pose[k, 0]), float(self.pose[k, 1]), float(self.pose[k, 2])


def load_ground_truth(directory: str | Path, cfg: RootConfig) -> GroundTruth:
    """The ground truth a scripted drive left beside its recording (`ground_truth.npz`)."""
    p = Path(directory) / GROUND_TRUTH_FILE
    if not p.is_file():
        raise FileNotFoundError(f"{p}: not a scripted drive's directory (semnav world --drive)")
    z = np.load(p)
    meta = json.loads(str(z["world"]))
    size = meta.get("world_size_m") or None
    world = generate_world(
        cfg.sim, meta["world_profile"], int(meta["world_seed"]), size_m=None if size is None else float(size)
    )
    return GroundTruth(z["t_s"], z["pose"], z["v_mps"], world)


# --------------------------------------------------------------------------------------------------
# How good the labels are: against the simulator's ground truth
# --------------------------------------------------------------------------------------------------
def _endpoint_match(ref_b: F64, lab_b: F64, tolerance_m: float) -> tuple[float | None, float | None]:
    """(recall, precision) of the label futures `lab_b` (m, W, 2) against the reference `ref_b`
    (M, W, 2), by their end points; None where a side is empty (recall with no labels is 0,
    precision with no reference is 0)."""
    if len(ref_b) == 0:
        return None, (0.0 if len(lab_b) else None)
    if len(lab_b) == 0:
        return 0.0, None
    d = np.hypot(*(ref_b[:, None, -1] - lab_b[None, :, -1]).transpose(2, 0, 1))  # (M, m)
    return float((d.min(axis=1) <= tolerance_m).mean()), float((d.min(axis=0) <= tolerance_m).mean())


class _Pr:
    """Mean recall and precision over samples, and their F1."""

    def __init__(self) -> None:
        self.r: list[float] = []
        self.p: list[float] = []

    def add(self, rp: tuple[float | None, float | None]) -> None:
        if rp[0] is not None:
            self.r.append(rp[0])
        if rp[1] is not None:
            self.p.append(rp[1])

    def summary(self) -> dict[str, float | None]:
        if not self.r or not self.p:
            return {"recall": None, "precision": None, "f1": None}
        r, p = float(np.mean(self.r)), float(np.mean(self.p))
        return {"recall": round(r, 3), "precision": round(p, 3), "f1": round(2 * r * p / max(r + p, 1e-9), 3)}


def _odom_to_world(
    xy_odom: F64, pose_odom: tuple[float, float, float], pose_true: tuple[float, float, float]
) -> F64:
    """Odometry-frame points -> world, by the rigid map that takes the odometry pose to the true one
    (what the drive knew around a sample, placed where it truly is)."""
    return base_to_world(to_base(xy_odom, pose_odom), pose_true)


def _world_to_odom(
    xy_world: F64, pose_odom: tuple[float, float, float], pose_true: tuple[float, float, float]
) -> F64:
    return base_to_world(to_base(xy_world, pose_true), pose_odom)


class _KnownOnlyLabeller:
    """The ground truth's labels on what the drive knew: the world's planning grid (classes,
    strict cells) where the sample's local map knew the cell (`known_cells`), not to be entered
    elsewhere, by the recorded labels' own rule (`planning_grid`); the same Dijkstra and frontiers
    (`FutureLabeller`) on a window around the pose."""

    def __init__(self, cfg: RootConfig, world: World, table: ClassTable):
        lab = cfg.labels
        self.cfg = cfg
        self.grid0 = CostGrid.from_world(world, table, lab.plan_resolution_m, 0.0, lab.cost_weight)
        res = self.grid0.resolution_m
        self.half = math.ceil(lab.r_max_m / res) + math.ceil(lab.inflation_m / res) + 3  # cells

    def futures(self, local: Any, pose_true: tuple[float, float, float], pose_odom: tuple[float, float, float],
                v_mps: float) -> F64:  # fmt: skip
        """(M, W, 2) world-frame futures from the true pose."""
        lab, g = self.cfg.labels, self.grid0
        res = g.resolution_m
        ci, cj = g.to_cell(np.asarray(pose_true[:2]))
        h, w = g.node_cost.shape
        i0, i1 = max(0, ci - self.half), min(h, ci + self.half + 1)
        j0, j1 = max(0, cj - self.half), min(w, cj + self.half + 1)
        if i0 >= i1 or j0 >= j1:
            return np.zeros((0, self.cfg.model.n_waypoints, 2))
        ii, jj = np.mgrid[i0:i1, j0:j1]
        centres = g.cell_xy(ii, jj)  # (h', w', 2) world
        mi, mj, inside = local.cells(_world_to_odom(centres.reshape(-1, 2), pose_odom, pose_true))
        known = (inside & local.known[mi, mj]).reshape(ii.shape)
        cost = (g.node_cost[i0:i1, j0:j1] - 1.0) / max(lab.cost_weight, 1e-9)  # class cost (inf: strict)
        grid = planning_grid(
            g.strict[i0:i1, j0:j1], ~known, np.where(np.isfinite(cost), cost, 0.0), res, self.cfg
        )
        labeller = FutureLabeller.from_grid(
            grid,
            lab,
            self.cfg.robot,
            self.cfg.model.n_waypoints,
            self.cfg.model.waypoint_dt_s,
        )
        corner = np.array([j0 * res, i0 * res])
        x, y = pose_true[0] - corner[0], pose_true[1] - corner[1]
        # The pose in the window's cell (ci - i0, cj - j0) as in the world's grid, whatever the
        # rounding of the subtraction.
        x += (cj - j0 - math.floor(x / res)) * 1e-9
        y += (ci - i0 - math.floor(y / res)) * 1e-9
        return labeller.futures((x, y, pose_true[2]), v_mps) + corner


class _MapCheck:
    """Per-cell check of the local maps against the world's classes, on the cells within R_max of
    each sample's pose (what its labels plan on), summed over samples: how much the drive knew
    (any return or view; a camera view) and, on the cells a view classified, the confusion of the
    recorded class against the true one; strict cells (a strict class or a step) against the
    world's strict classes, on the cells the drive knew."""

    def __init__(self, cfg: RootConfig, world: World, table: ClassTable, names: list[str] | None):
        self.world, self.table, self.r_max = world, table, cfg.labels.r_max_m
        n = len(table.names)
        self.same_classes = names is not None and list(names) == list(table.names)
        self.confusion = np.zeros((n, n + 1), np.int64)  # (true, recorded | unseen)
        self.cells = self.off_world = self.on_world = self.known = self.classified = 0
        self.strict_tp = self.strict_true = self.strict_rec = 0

    def add(
        self, local: Any, pose_odom: tuple[float, float, float], pose_true: tuple[float, float, float]
    ) -> None:
        if not self.same_classes:
            return
        res = local.resolution_m
        r = math.ceil(self.r_max / res)
        ci, cj, inside = local.cells(np.asarray(pose_odom[:2])[None])
        if not inside[0]:
            return
        h, w = local.classes.shape
        ii, jj = np.mgrid[
            max(0, ci[0] - r) : min(h, ci[0] + r + 1), max(0, cj[0] - r) : min(w, cj[0] + r + 1)
        ]
        xy = local.cell_xy(ii, jj)
        disc = np.hypot(*(xy - np.asarray(pose_odom[:2])).transpose(2, 0, 1)) <= self.r_max
        xy_w = _odom_to_world(xy[disc], pose_odom, pose_true)
        on_world = self.world.cell_index(xy_w)[2]
        self.cells += int(disc.sum())
        self.off_world += int((~on_world).sum())
        # Off the world the sensors see its edge cells continued (a simulator artefact) while the
        # ground truth has a wall: such cells are counted, not checked.
        ii, jj = ii[disc][on_world], jj[disc][on_world]
        true = self.world.class_at(xy_w[on_world])
        rec = local.classes[ii, jj]
        known = local.known[ii, jj]
        seen = rec != UNSEEN
        n = len(self.table.names)
        np.add.at(self.confusion, (true, np.where(seen, rec, n)), 1)
        self.on_world += int(on_world.sum())
        self.known += int(known.sum())
        self.classified += int(seen.sum())
        strict_true = self.table.strict[true] & known
        strict_rec = (
            np.append(self.table.strict, False)[np.where(seen, rec, n)] | local.obstacle[ii, jj]
        ) & known
        self.strict_tp += int((strict_true & strict_rec).sum())
        self.strict_true += int(strict_true.sum())
        self.strict_rec += int(strict_rec.sum())

    def summary(self) -> dict[str, Any] | None:
        if not self.same_classes or self.on_world == 0:
            return None
        names = list(self.table.names)
        c = self.confusion[:, :-1]
        correct = int(np.trace(c))
        true_tot = c.sum(axis=1)
        per_class = {
            names[k]: {"cells": int(true_tot[k]), "recall": round(float(c[k, k] / true_tot[k]), 3)}
            for k in range(len(names))
            if true_tot[k] > 0
        }
        off = [
            (int(c[a, b]), names[a], names[b]) for a in range(len(names)) for b in range(len(names)) if a != b
        ]
        off.sort(reverse=True)
        cost_same = float(
            (c * (self.table.cost[:, None] == self.table.cost[None, :])).sum() / max(self.classified, 1)
        )
        return {
            "cells": self.cells,
            "off_world_share": round(self.off_world / self.cells, 3),
            "known_share": round(self.known / self.on_world, 3),
            "classified_share": round(self.classified / self.on_world, 3),
            "class_accuracy": round(correct / max(self.classified, 1), 3),
            "class_cost_agreement": round(cost_same, 3),
            "class_recall": per_class,
            "top_confusions": [
                {"true": a, "recorded": b, "share_of_classified": round(k / max(self.classified, 1), 4)}
                for k, a, b in off[:8]
                if k > 0
            ],
            "strict_recall": round(self.strict_tp / max(self.strict_true, 1), 3),
            "strict_precision": round(self.strict_tp / max(self.strict_rec, 1), 3),
            "confusion": {
                "true_rows": names,
                "recorded_cols": [*names, "unseen"],
                "counts": self.confusion.tolist(),
            },
        }


def compare_with_ground_truth(
    cfg: RootConfig, dataset_dir: str | Path, drive_dir: str | Path, tolerance_m: float = 1.5
) -> dict[str, Any]:
    """Labels built from a simulator recording against those built from the world's ground truth
    at the same (true) poses, sample by sample, in the base frame (where both live):

    * end-point recall: the share of ground-truth futures whose end lies within `tolerance_m` of a
      recorded future's end; precision: the share of recorded futures whose end lies within
      `tolerance_m` of a ground-truth one; F1 of the two;
    * preferred share: the share of label waypoints on preferred (walkway) cells of the true world,
      for the recorded and for the ground-truth labels.

    Where the data set kept its local maps (`LocalMapLog`), the disagreement is split in two:

    * `known_only`: the ground truth's labels on what the drive knew (the world's classes on the
      cells its local map knew, the rest not entered, as the recorded planner treats them); the
      recorded labels against those (`recorded_vs_known_only`: the labelling error alone) and
      those against the full ground truth's (`known_only_vs_ground_truth`: what the map's coverage
      alone costs);
    * `map`: per cell within R_max of each pose, how much the drive knew and how right its classes
      and strict cells are (`_MapCheck`).

    `drive_dir` is a scripted drive's directory (`semnav world --drive`): its recording names the
    world, and its ground_truth.npz holds the true poses."""
    from semnav.data.format import SampleDataset, read_manifest
    from semnav.data.recorded import load_local_maps

    truth = load_ground_truth(drive_dir, cfg)
    table = ClassTable(cfg.sim)
    gt_labeller = FutureLabeller(
        truth.world, table, cfg.labels, cfg.robot, cfg.model.n_waypoints, cfg.model.waypoint_dt_s
    )
    manifest = read_manifest(dataset_dir)
    ds = SampleDataset(dataset_dir)
    local_maps: dict[int, tuple[dict[int, Any], F64, np.ndarray]] = {}
    for k, d in enumerate(manifest.get("drives", [])):
        if d.get("local_maps") and (Path(dataset_dir) / d["local_maps"]).is_file():
            local_maps[k] = load_local_maps(Path(dataset_dir) / d["local_maps"])
    known_only = _KnownOnlyLabeller(cfg, truth.world, table) if local_maps else None
    map_check = _MapCheck(cfg, truth.world, table, manifest.get("classes", {}).get("names"))
    full, rec_vs_known, known_vs_full = _Pr(), _Pr(), _Pr()
    pref_rec, pref_gt = [], []
    n = n_known_empty = off_world_ends = n_ends = 0
    for k in range(len(ds)):
        s = ds[k]
        t = float(s["t_s"])
        pose = truth.pose_at(t)
        if pose is None:
            continue
        k_now = int(np.searchsorted(truth.t_s, t))
        v = float(truth.v_mps[min(k_now, len(truth.v_mps) - 1)])
        gt_w = gt_labeller.futures(pose, v)  # (M, W, 2) world
        if len(gt_w) == 0:
            continue
        rec = np.asarray(s["futures"])[np.asarray(s["future_mask"], bool)]  # (m, W, 2) base
        gt_b = to_base(gt_w, pose)
        full.add(_endpoint_match(gt_b, rec, tolerance_m))
        rec_w = base_to_world(rec.reshape(-1, 2).astype(np.float64), pose)
        pref_rec.append(float(table.preferred[truth.world.class_at(rec_w)].mean()))
        ends_w = base_to_world(rec[:, -1].astype(np.float64), pose)
        off_world_ends += int((~truth.world.cell_index(ends_w)[2]).sum())
        n_ends += len(rec)
        pref_gt.append(float(table.preferred[truth.world.class_at(gt_w.reshape(-1, 2))].mean()))
        n += 1
        maps = local_maps.get(int(s["world_index"]))
        if maps is None or known_only is None:
            continue
        by_seg, sample_t, sample_seg = maps
        i_t = int(np.argmin(np.abs(sample_t - t)))
        local = by_seg[int(sample_seg[i_t])]
        pose_odom = tuple(float(x) for x in s["pose_world"])
        ko_b = to_base(known_only.futures(local, pose, pose_odom, v), pose)  # type: ignore[arg-type]
        n_known_empty += int(len(ko_b) == 0)
        rec_vs_known.add(_endpoint_match(ko_b, rec, tolerance_m))
        known_vs_full.add(_endpoint_match(gt_b, ko_b, tolerance_m))
        map_check.add(local, pose_odom, pose)  # type: ignore[arg-type]
    if n == 0:
        raise RecordingError("no sample could be compared (no ground-truth futures at its poses)")
    f = full.summary()
    out: dict[str, Any] = {
        "samples": n,
        "tolerance_m": tolerance_m,
        "endpoint_recall": f["recall"],
        "endpoint_precision": f["precision"],
        "endpoint_f1": f["f1"],
        "preferred_share_recorded": round(float(np.mean(pref_rec)), 3),
        "preferred_share_ground_truth": round(float(np.mean(pref_gt)), 3),
        # Recorded end points off the simulated world (where its sensors see the edge continued
        # and its ground truth has a wall): not a labelling error a real drive can have.
        "recorded_ends_off_world": round(off_world_ends / max(n_ends, 1), 3),
    }
    if known_only is not None:
        out["known_only"] = {
            "samples_without_futures": n_known_empty,
            "recorded_vs_known_only": rec_vs_known.summary(),
            "known_only_vs_ground_truth": known_vs_full.summary(),
        }
        out["map"] = map_check.summary()
    return out


__all__ = [
    "DriveRecording",
    "TeleopTask",
    "compare_with_ground_truth",
    "drive_route_chain",
    "load_ground_truth",
    "record_scripted_drive",
]
