"""Replay: recorded MCAP inputs through the runtime tasks under the simulated clock.

    cfg = replay_config(None, sets_from_metadata(recording_info(path).metadata), [])
    outputs, stats = replay(path, cfg)
    outputs.save("out.npz")
    report = diff_outputs(load_outputs("out.npz"), load_outputs("reference.npz"))

`semnav replay FILE.mcap` is the command; `record_sim_episode` makes recordings in simulation.
"""

from semnav.replay.outputs import DiffReport, ReplayOutputs, Tolerances, diff_outputs, load_outputs
from semnav.replay.recorded_config import config_sets, recording_metadata, replay_config, sets_from_metadata
from semnav.replay.runner import ReplayStats, replay

__all__ = [
    "DiffReport",
    "ReplayOutputs",
    "ReplayStats",
    "Tolerances",
    "config_sets",
    "diff_outputs",
    "load_outputs",
    "recording_metadata",
    "replay",
    "replay_config",
    "sets_from_metadata",
]
