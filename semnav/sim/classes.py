"""The one class table of the simulated world: ids, names and their map to segmentation prompts.

Ids are fixed here (they index arrays saved in worlds and shards); what each class *is* in the
world -- traversability, cost, height profile, appearance, LiDAR reflectivity -- comes from config
(`SimConfig.classes`, one block per class, so `--set sim.classes.grass.cost=1` works).

Traversability levels (the paper's evaluation, Sec. IV):
* ``preferred``: paved surfaces a pedestrian path is made of (EPT counts time on them);
* ``soft``: drivable but not preferred (grass, dirt, sand, curbs);
* ``strict``: never drivable; touching one is a collision.

Map to the segmentation prompts of config (`segmentation.classes`, the paper's table: pavement,
grass, tree, wall, stairs, person, hole, sky). An oracle segmenter names a sim class by its own name
when the prompt list has it (a user who adds the prompt "gravel" gets gravel), and otherwise by the
class's configured ``prompt``:

==========  ==========  ====================================
sim class   prompt      why
==========  ==========  ====================================
pavement    pavement
tile        pavement    paved walkway of the campus profile
gravel      pavement    path surface of the unseen profile
curb        pavement    edge of a paved path
grass       grass
dirt        grass       bare ground of lawns
sand        grass       bare ground of lawns
bush        tree        vegetation that blocks
tree        tree        trunk
canopy      tree        leaves above the robot
wall        wall
building    wall        a facade is a wall to the camera
stairs      stairs
hole        hole        holes and ditches
person      person
sky         sky         camera only
==========  ==========  ====================================
"""

from __future__ import annotations

from collections.abc import Sequence
from enum import IntEnum
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from semnav.config.schema import SimConfig


class SimClass(IntEnum):
    SKY = 0
    PAVEMENT = 1
    TILE = 2
    GRAVEL = 3
    GRASS = 4
    DIRT = 5
    SAND = 6
    CURB = 7
    BUSH = 8
    TREE = 9
    WALL = 10
    BUILDING = 11
    STAIRS = 12
    HOLE = 13
    PERSON = 14
    CANOPY = 15


#: Class names in id order (``CLASS_NAMES[SimClass.GRASS] == "grass"``).
CLASS_NAMES: tuple[str, ...] = tuple(c.name.lower() for c in SimClass)
NUM_CLASSES = len(CLASS_NAMES)

TRAVERSABILITY_LEVELS = ("preferred", "soft", "strict")


def class_id(name: str) -> int:
    try:
        return int(SimClass[name.upper()])
    except KeyError:
        raise ValueError(f"unknown sim class {name!r}; known: {', '.join(CLASS_NAMES)}") from None


class ClassTable:
    """Per-class lookup arrays built once from `SimConfig.classes` (index with a class-id array)."""

    def __init__(self, cfg: SimConfig) -> None:
        specs = [getattr(cfg.classes, n) for n in CLASS_NAMES]
        self.names = CLASS_NAMES
        self.traversability = tuple(s.traversability for s in specs)
        self.cost = np.array([s.cost for s in specs], dtype=np.float32)  # (C,)
        self.strict = np.array([s.traversability == "strict" for s in specs])  # (C,) bool
        self.preferred = np.array([s.traversability == "preferred" for s in specs])  # (C,) bool
        self.traversable = ~self.strict  # (C,) bool: preferred or soft
        self.height_m = np.array([s.height_m for s in specs], dtype=np.float32)  # (C,)
        self.rgb = np.array([s.color_rgb for s in specs], dtype=np.float32) / 255.0  # (C, 3)
        self.color_jitter = np.array([s.color_jitter for s in specs], dtype=np.float32)  # (C,)
        self.texture = tuple(s.texture for s in specs)
        self.texture_scale_m = np.array([s.texture_scale_m for s in specs], dtype=np.float32)
        self.reflectivity = np.array([s.reflectivity for s in specs], dtype=np.float32)  # (C,)
        self.prompt = tuple(s.prompt for s in specs)
        self.strict_cost = float(cfg.strict_cost)

    def cost_of(self, cls: NDArray[np.integer]) -> NDArray[np.float32]:
        """Class default cost per cell; strict classes get `strict_cost`."""
        c = np.where(self.strict, np.float32(self.strict_cost), self.cost)
        return c[cls]

    def prompt_index(self, prompts: Sequence[str]) -> NDArray[np.int64]:
        """(C,) index into `prompts` for each sim class, -1 where neither name nor prompt is listed."""
        pos = {p: i for i, p in enumerate(prompts)}
        out = np.full(NUM_CLASSES, -1, dtype=np.int64)
        for i, name in enumerate(self.names):
            out[i] = pos.get(name, pos.get(self.prompt[i], -1))
        return out
