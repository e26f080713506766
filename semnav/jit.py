"""Numba-compiled kernels: one decorator and a warm-up.

The per-sample and per-point loops of the collision filter (semnav.selection.collision) and of the
voxeliser (semnav.data.voxel) are compiled with numba: one pass over the data, no temporaries, the
GIL released. Compiled code is cached on disk (``__pycache__`` next to the module, or
``NUMBA_CACHE_DIR``; deploy/semnav.service points it at /var/cache/semnav/numba). Where no cache
directory is writable, the kernels still work and are compiled once per process instead.

Compiling takes a few seconds on the first run (loading from the cache ~0.3 s): `warm_up` does it
before a real-time loop starts, so the first planning cycle does not pay for it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

import numba

F = TypeVar("F", bound=Callable[..., Any])


def njit(fn: F) -> F:
    """``numba.njit(cache=True, nogil=True)``, without the cache when no directory can hold it."""
    try:
        return numba.njit(cache=True, nogil=True)(fn)  # type: ignore[return-value]
    except RuntimeError:  # numba: "cannot cache function ...: no locator available"
        return numba.njit(nogil=True)(fn)  # type: ignore[return-value]


def warm_up() -> None:
    """Compile (or load from the cache) every kernel, on tiny inputs of the runtime's dtypes."""
    import numpy as np

    from semnav.config.schema import CollisionConfig
    from semnav.data.voxel import voxel_indices
    from semnav.selection.collision import FootprintMap, collision_filter

    rng = np.random.default_rng(0)
    # The runtime's clouds are float32 (semnav.geometry.transform_points3); a wild one takes the
    # unpacked path, compiled here too so that it never compiles (holding the GIL) mid-run. Other
    # dtypes (datagen's float64 clouds) compile on first use.
    voxel_indices(rng.uniform(-1, 1, (8, 4)).astype(np.float32), 0.15, 4, rng, 30.0)
    voxel_indices(np.array([[0, 0, 0, 0], [1e12, -1e12, 1e9, 0]], np.float32), 0.15, 4, rng)
    fmap = FootprintMap(np.zeros((4, 4), np.float32), (0.0, -0.2), 0.1, 0.1, 1)
    collision_filter(np.zeros((1, 2, 2)), fmap, CollisionConfig())
