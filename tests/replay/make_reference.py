"""Regenerate the replay regression data: the recording and its reference outputs.

    .venv/bin/python -m tests.replay.make_reference            # both (the recording is deterministic)
    .venv/bin/python -m tests.replay.make_reference --outputs  # only the reference outputs

Run it when a change of behaviour is intended, and commit the new files with the change: the
reference outputs are what `tests/replay/test_replay.py` holds every later replay to. The same is
`semnav replay tests/replay/data/closedloop.mcap -o tests/replay/data/closedloop.reference.npz`.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
from pathlib import Path

from semnav.config import load_config
from semnav.recording import recording_info
from semnav.replay import replay, replay_config, sets_from_metadata
from semnav.replay.simrecord import record_sim_episode
from tests.replay.scene import CONFIG_SETS, DURATION_S, MAX_LIDAR_POINTS, SEED, scene

DATA = Path(__file__).resolve().parent / "data"
RECORDING = DATA / "closedloop.mcap"
REFERENCE = DATA / "closedloop.reference.npz"


def make_recording(path: Path = RECORDING) -> Path:
    cfg = load_config(None, CONFIG_SETS)
    world, start, goal = scene()
    with tempfile.TemporaryDirectory() as tmp:
        rec = record_sim_episode(
            cfg, world, start, goal, tmp, duration_s=DURATION_S, seed=SEED, max_lidar_points=MAX_LIDAR_POINTS
        )
        if len(rec.files) != 1:
            raise RuntimeError(f"expected one file, got {rec.files}")
        path.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(str(rec.files[0]), path)
    print(f"{path}: {rec.messages} messages, {rec.time_s:.1f} s ({rec.reason}), {path.stat().st_size} bytes")
    return path


def make_reference(recording: Path = RECORDING, path: Path = REFERENCE) -> Path:
    cfg = replay_config(None, sets_from_metadata(recording_info(recording).metadata), [])
    out, _ = replay(recording, cfg, seed=SEED)
    out.meta["inputs"] = [recording.name]
    out.save(path)
    print(f"{path}: {out.counts()}, {path.stat().st_size} bytes")
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--outputs", action="store_true", help="keep the recording; remake the reference outputs")
    args = ap.parse_args()
    if not args.outputs:
        make_recording()
    make_reference()


if __name__ == "__main__":
    main()
