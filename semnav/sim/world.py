"""The 2.5-D world: numpy layers at a fixed resolution, trees, walkways and people; npz + JSON files.

Layers (all ``(H, W)``, row ``i`` along +y, column ``j`` along +x; cell ``[i, j]`` has its centre at
``x = (j + 0.5) * res``, ``y = (i + 0.5) * res`` [m] in the world frame, whose origin is the south-west
corner):

* ``ground_m`` float32: terrain height [m] (holes and ditches are negative, stairs are real steps);
* ``surface_m`` float32: top of the solid column [m] (ground plus trunk, wall, building, bush,
  curb); equal to ``ground_m`` where nothing stands;
* ``cls`` uint8: class id (`semnav.sim.classes`) of the cell;
* ``canopy_bottom_m`` / ``canopy_top_m`` float32: the canopy layer [m], NaN where there is none.
  It floats above the ground: the LiDAR and camera see it, the robot drives under it.

Trees are also kept as a table (trunk and spheroid canopy per tree) so the ray casters intersect
canopies exactly. A 300 m x 300 m world at 0.1 m is 9 M cells x 17 bytes = 153 MB.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from semnav.jit import njit
from semnav.sim.classes import SimClass

WORLD_FORMAT = "semnav-world"
WORLD_VERSION = 1

F32 = NDArray[np.float32]

#: Columns of `World.trees` (T, 7).
TREE_COLUMNS = (
    "x_m",
    "y_m",
    "trunk_radius_m",
    "canopy_radius_m",
    "canopy_center_z_m",
    "canopy_half_height_m",
    "ground_m",
)

PERSON_RADIUS_M = 0.3
PERSON_HEIGHT_M = 1.75
#: A pedestrian waits while the robot stands in their way this far ahead (beyond its radius) [m]...
YIELD_AHEAD_M = 1.5
#: ...and within this much beyond the robot's radius plus their own, sideways [m].
YIELD_SIDE_M = PERSON_RADIUS_M + 0.2


@dataclass
class People:
    """Pedestrians walking back and forth along walkway polylines.

    Person k walks polyline ``walkway[k]`` at ``speed_mps[k]``, starting at arc length
    ``phase_m[k]``, and turns round at the ends (ping-pong): ``positions(t)`` is deterministic.
    People also yield to the robot (`World.yield_people`, driven by the simulator's physics
    step): one whose way the robot stands in waits, which shifts their schedule by the wait.
    """

    walkway: NDArray[np.int64]  # (N,) index into World.walkways
    speed_mps: F32  # (N,)
    phase_m: F32  # (N,)

    def __len__(self) -> int:
        return int(self.walkway.shape[0])


@dataclass
class World:
    resolution_m: float
    ground_m: F32  # (H, W)
    surface_m: F32  # (H, W)
    cls: NDArray[np.uint8]  # (H, W)
    canopy_bottom_m: F32  # (H, W), NaN = no canopy
    canopy_top_m: F32  # (H, W)
    trees: F32  # (T, 7) see TREE_COLUMNS
    walkways: list[F32]  # each (P_k, 2) polyline [m]
    people: People
    meta: dict[str, Any] = field(default_factory=dict)

    # ----------------------------------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int]:
        return self.cls.shape  # type: ignore[return-value]

    @property
    def size_m(self) -> tuple[float, float]:
        """(x extent, y extent) [m]."""
        h, w = self.shape
        return w * self.resolution_m, h * self.resolution_m

    def nbytes(self) -> int:
        layers = (self.ground_m, self.surface_m, self.cls, self.canopy_bottom_m, self.canopy_top_m)
        return int(sum(a.nbytes for a in layers) + self.trees.nbytes)

    def cell_index(
        self, xy: NDArray[np.floating]
    ) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.bool_]]:
        """(rows, cols, inside) of world points (..., 2); rows/cols clipped into the grid."""
        h, w = self.shape
        j = np.floor(xy[..., 0] / self.resolution_m).astype(np.intp)
        i = np.floor(xy[..., 1] / self.resolution_m).astype(np.intp)
        inside = (i >= 0) & (i < h) & (j >= 0) & (j < w)
        return np.clip(i, 0, h - 1), np.clip(j, 0, w - 1), inside

    def ground_at(self, xy: NDArray[np.floating]) -> F32:
        """Terrain height [m] under world points (..., 2) (nearest cell; edge cells outside)."""
        i, j, _ = self.cell_index(np.asarray(xy, dtype=np.float64))
        return self.ground_m[i, j]

    def class_at(self, xy: NDArray[np.floating], outside: int = int(SimClass.WALL)) -> NDArray[np.uint8]:
        """Class id under world points (..., 2); `outside` for points off the world."""
        i, j, inside = self.cell_index(np.asarray(xy, dtype=np.float64))
        return np.where(inside, self.cls[i, j], np.uint8(outside)).astype(np.uint8)

    # ----------------------------------------------------------------------------------------------
    def walkway_lengths(self) -> F32:
        return np.array([_polyline_length(p) for p in self.walkways], dtype=np.float32)

    def people_at(self, t_s: float) -> tuple[F32, F32]:
        """Positions (N, 2) [m] and headings (N,) [rad] of the people at time `t_s`.

        Vectorised over people, with each walkway's segments and arc lengths computed once per
        world, and the last answer kept: the physics step and the LiDAR ask for the same instant.
        The arithmetic is a per-person loop's (tests/sim/test_world.py keeps it), so results are
        identical.
        """
        if len(self.people) == 0:
            return np.zeros((0, 2), dtype=np.float32), np.zeros(0, dtype=np.float32)
        tab = self._crowd()
        if tab.last is not None and tab.last[0] == t_s:
            return tab.last[1].copy(), tab.last[2].copy()
        pos, heading = tab.at(t_s)
        tab.last = (t_s, pos, heading)
        return pos.copy(), heading.copy()

    def _crowd(self) -> _PeopleTable:
        tab = self.__dict__.get("_people_table")
        if tab is None or tab.people is not self.people or tab.walkways is not self.walkways:
            tab = self.__dict__["_people_table"] = _PeopleTable.build(self)  # new crowd: rebuilt
        return tab

    def reset_people(self) -> None:
        """Every pedestrian back on their own schedule (nobody has waited): an episode's start."""
        if len(self.people):
            tab = self._crowd()
            tab.wait, tab.last = np.zeros(tab.total.size), None

    def yield_people(
        self, t_s: float, dt_s: float, robot_xy: tuple[float, float], robot_radius_m: float
    ) -> int:
        """Pedestrians yield to the robot: each one walking toward it, with it in their way within
        `YIELD_AHEAD_M`, stands still for `dt_s` (their schedule shifts by `dt_s`). Positions at
        `t_s` are before the step. Returns how many waited. People who walked through a robot that
        had stopped in their way made collisions no robot could avoid; real pedestrians step aside
        or wait.
        """
        if len(self.people) == 0:
            return 0
        tab = self._crowd()
        pos, heading = self.people_at(t_s)
        rel_x = robot_xy[0] - pos[:, 0].astype(np.float64)
        rel_y = robot_xy[1] - pos[:, 1].astype(np.float64)
        c, s = np.cos(heading), np.sin(heading)
        along = c * rel_x + s * rel_y  # (N,) robot ahead of the person along their walk
        lateral = np.abs(c * rel_y - s * rel_x)
        moving = tab.speed * tab.total > 0
        waits = (
            moving
            & (along > 0)
            & (along < YIELD_AHEAD_M + robot_radius_m)
            & (lateral < robot_radius_m + YIELD_SIDE_M)
        )
        if waits.any():
            tab.wait = tab.wait + np.where(waits, dt_s, 0.0)
            tab.last = None
        return int(waits.sum())

    # ----------------------------------------------------------------------------------------------
    def save(self, path: str | Path) -> tuple[Path, Path]:
        """Write ``<path>.npz`` (layers, trees, walkways, people) and ``<path>.json`` (metadata)."""
        base = Path(path)
        base = base.with_suffix("") if base.suffix in (".npz", ".json") else base
        lengths = np.array([len(p) for p in self.walkways], dtype=np.int64)
        flat = (
            np.concatenate(self.walkways).astype(np.float32)
            if self.walkways
            else np.zeros((0, 2), np.float32)
        )
        npz = base.with_name(base.name + ".npz")
        with npz.open("wb") as f:
            np.savez_compressed(
                f,
                ground_m=self.ground_m,
                surface_m=self.surface_m,
                cls=self.cls,
                canopy_bottom_m=self.canopy_bottom_m,
                canopy_top_m=self.canopy_top_m,
                trees=self.trees,
                walkway_points=flat,
                walkway_lengths=lengths,
                people_walkway=self.people.walkway,
                people_speed_mps=self.people.speed_mps,
                people_phase_m=self.people.phase_m,
            )
        js = base.with_name(base.name + ".json")
        doc = {
            "format": WORLD_FORMAT,
            "version": WORLD_VERSION,
            "resolution_m": self.resolution_m,
            "shape": list(self.shape),
            "tree_columns": list(TREE_COLUMNS),
            "meta": self.meta,
        }
        js.write_text(json.dumps(doc, indent=2, sort_keys=True) + "\n")
        return npz, js

    @classmethod
    def load(cls, path: str | Path) -> World:
        base = Path(path)
        base = base.with_suffix("") if base.suffix in (".npz", ".json") else base
        doc = json.loads(base.with_name(base.name + ".json").read_text())
        if doc.get("format") != WORLD_FORMAT or doc.get("version") != WORLD_VERSION:
            raise ValueError(
                f"{base}: expected {WORLD_FORMAT} v{WORLD_VERSION}, got {doc.get('format')} v{doc.get('version')}"
            )
        with np.load(base.with_name(base.name + ".npz"), allow_pickle=False) as z:
            a = {k: z[k] for k in z.files}
        splits = np.cumsum(a["walkway_lengths"])[:-1]
        walkways = list(np.split(a["walkway_points"], splits)) if len(a["walkway_lengths"]) else []
        world = cls(
            resolution_m=float(doc["resolution_m"]),
            ground_m=a["ground_m"],
            surface_m=a["surface_m"],
            cls=a["cls"],
            canopy_bottom_m=a["canopy_bottom_m"],
            canopy_top_m=a["canopy_top_m"],
            trees=a["trees"],
            walkways=walkways,
            people=People(a["people_walkway"], a["people_speed_mps"], a["people_phase_m"]),
            meta=doc.get("meta", {}),
        )
        if list(world.shape) != doc["shape"]:
            raise ValueError(f"{base}: layer shape {world.shape} does not match the JSON {doc['shape']}")
        return world


def _polyline_length(p: NDArray[np.floating]) -> float:
    if len(p) < 2:
        return 0.0
    d = np.diff(p, axis=0)
    return float(np.hypot(d[:, 0], d[:, 1]).sum())


def flat_world(
    size_m: float = 40.0,
    resolution_m: float = 0.1,
    surface: int = int(SimClass.PAVEMENT),
    ground_m: float = 0.0,
) -> World:
    """A flat, empty world of one class (for tests and sensor calibration)."""
    n = round(size_m / resolution_m)
    g = np.full((n, n), ground_m, dtype=np.float32)
    return World(
        resolution_m=resolution_m,
        ground_m=g,
        surface_m=g.copy(),
        cls=np.full((n, n), surface, dtype=np.uint8),
        canopy_bottom_m=np.full((n, n), np.nan, dtype=np.float32),
        canopy_top_m=np.full((n, n), np.nan, dtype=np.float32),
        trees=np.zeros((0, len(TREE_COLUMNS)), dtype=np.float32),
        walkways=[],
        people=People(np.zeros(0, np.int64), np.zeros(0, np.float32), np.zeros(0, np.float32)),
        meta={"kind": "flat"},
    )


def add_tree(
    world: World, x_m: float, y_m: float, trunk_r: float, canopy_r: float, bottom_m: float, depth_m: float
) -> None:
    """Add one tree (trunk cells, canopy layer and tree table row); heights are above the ground."""
    res = world.resolution_m
    g = float(world.ground_at(np.array([x_m, y_m])))
    zc = g + bottom_m + 0.5 * depth_m
    hh = 0.5 * depth_m
    h, w = world.shape
    r_cells = int(np.ceil(canopy_r / res)) + 1
    ci, cj = int(y_m / res), int(x_m / res)
    i0, i1 = max(0, ci - r_cells), min(h, ci + r_cells + 1)
    j0, j1 = max(0, cj - r_cells), min(w, cj + r_cells + 1)
    if i0 >= i1 or j0 >= j1:
        return
    yy = (np.arange(i0, i1) + 0.5)[:, None] * res - y_m
    xx = (np.arange(j0, j1) + 0.5)[None, :] * res - x_m
    d2 = xx**2 + yy**2  # (h', w')
    trunk = d2 <= trunk_r**2
    if not trunk.any():  # a trunk always covers at least its own cell
        trunk = d2 <= d2.min()
    sub_cls = world.cls[i0:i1, j0:j1]
    sub_cls[trunk] = SimClass.TREE
    sub_s = world.surface_m[i0:i1, j0:j1]
    sub_s[trunk] = np.maximum(sub_s[trunk], zc)
    inside = d2 < canopy_r**2
    half = hh * np.sqrt(np.clip(1.0 - d2 / canopy_r**2, 0.0, 1.0))
    bot = world.canopy_bottom_m[i0:i1, j0:j1]
    top = world.canopy_top_m[i0:i1, j0:j1]
    nb = np.where(inside, zc - half, np.nan)
    nt = np.where(inside, zc + half, np.nan)
    bot[...] = np.fmin(bot, nb)
    top[...] = np.fmax(top, nt)
    row = np.array([[x_m, y_m, trunk_r, canopy_r, zc, hh, g]], dtype=np.float32)
    world.trees = np.concatenate([world.trees, row]) if world.trees.size else row


@njit
def _people_at(start, seg, seg_len, cum, n_seg, total, first, phase, speed, t, pos, d):  # pragma: no cover
    """Ping-pong along each walkway: arc length (phase + speed t_k) mod 2 L, folded back past L;
    t_k is person k's own clock (the time less what they have waited)."""
    for k in range(total.shape[0]):
        if not total[k] > 0:  # a zero-length walkway: the person stands at its first vertex
            pos[k, 0], pos[k, 1] = first[k, 0], first[k, 1]
            d[k, 0], d[k, 1] = 1.0, 0.0  # heading 0
            continue
        s = (phase[k] + speed[k] * t[k]) % (2 * total[k])
        forward = s <= total[k]
        if not forward:
            s = 2 * total[k] - s
        m = -1
        for v in range(cum.shape[1]):  # vertices at arc length <= s (cum ascends, +inf padding)
            if cum[k, v] <= s:
                m += 1
        m = min(max(m, 0), max(n_seg[k] - 1, 0))
        f = (s - cum[k, m]) / max(seg_len[k, m], 1e-9)
        pos[k, 0] = start[k, m, 0] + f * seg[k, m, 0]
        pos[k, 1] = start[k, m, 1] + f * seg[k, m, 1]
        sign = 1.0 if forward else -1.0
        d[k, 0], d[k, 1] = sign * seg[k, m, 0], sign * seg[k, m, 1]  # walking direction


@dataclass
class _PeopleTable:
    """Every person's walkway as padded arrays (N, M) (M = the longest walkway's segment count)."""

    start: NDArray[np.float64]  # (N, M, 2) segment start points (float32 values)
    seg: NDArray[np.float64]  # (N, M, 2) segment vectors (float32 values)
    seg_len: NDArray[np.float64]  # (N, M) segment lengths (float32 values), padding 0
    cum: NDArray[np.float64]  # (N, M + 1) arc length at each vertex, padding +inf
    n_seg: NDArray[np.intp]  # (N,)
    total: NDArray[np.float64]  # (N,) walkway length (float32 sum)
    first: NDArray[np.float32]  # (N, 2) first vertex (people on zero-length walkways stay there)
    phase: NDArray[np.float64]  # (N,)
    speed: NDArray[np.float64]  # (N,)
    people: People  # what the table was built from (identity checked)
    walkways: list[F32]
    wait: NDArray[np.float64]  # (N,) how long each person has waited for the robot [s]
    last: tuple[float, F32, F32] | None = None  # the latest (t, positions, headings)

    @classmethod
    def build(cls, world: World) -> _PeopleTable:
        ppl = world.people
        n = len(ppl)
        lines = [world.walkways[int(ppl.walkway[k])] for k in range(n)]
        m = max(max(len(ln) - 1 for ln in lines), 1)
        start = np.zeros((n, m, 2))
        seg = np.zeros((n, m, 2))
        seg_len = np.zeros((n, m))
        cum = np.full((n, m + 1), np.inf)
        n_seg = np.zeros(n, dtype=np.intp)
        total = np.zeros(n)
        first = np.zeros((n, 2), dtype=np.float32)
        for k, line in enumerate(lines):
            d = np.diff(line, axis=0)  # float32, as in the loop
            dl = np.hypot(d[:, 0], d[:, 1])
            p = len(dl)
            n_seg[k] = p
            start[k, :p], seg[k, :p], seg_len[k, :p] = line[:-1], d, dl
            cum[k, 0] = 0.0
            cum[k, 1 : p + 1] = np.cumsum(dl)
            total[k] = float(dl.sum())
            first[k] = line[0]
        phase = ppl.phase_m.astype(np.float64)
        speed = ppl.speed_mps.astype(np.float64)
        return cls(
            start, seg, seg_len, cum, n_seg, total, first, phase, speed, ppl, world.walkways, np.zeros(n)
        )

    def at(self, t_s: float) -> tuple[F32, F32]:
        n = self.total.size
        pos = np.empty((n, 2), dtype=np.float32)
        d = np.empty((n, 2), dtype=np.float32)
        _people_at(
            self.start, self.seg, self.seg_len, self.cum, self.n_seg, self.total, self.first,
            self.phase, self.speed, float(t_s) - self.wait, pos, d,
        )  # fmt: skip
        return pos, np.arctan2(d[:, 1], d[:, 0])
