"""`semnav eval --out DIR` saves every episode as it finishes; `--resume` runs only the missing ones.

The bookkeeping tests replace the episode runner (`semnav.eval.runner._run`) with a cheap fake
whose record is a function of its job, as a real episode is of its configuration and seed, so a
resumed run must give the uninterrupted run's files byte for byte. The real runner goes through a
save and a resume in tests/eval/test_eval.py::test_two_episode_eval.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import semnav.eval.runner as R
from semnav.cli import main
from semnav.eval.checkpoint import EPISODES, load_record, save_record
from semnav.eval.episodes import EpisodeRecord

SETS = ["--set", "generator.kind=arcs", "--set", "segmentation.backend=oracle"]
# sem-navae and dwa are one configuration: dwa's 4 episodes are copies, so 8 of 12 episodes run
EVAL = [
    "eval", "--systems", "sem-navae,dwa,straight-dwa", "--episodes", "2", "--routes", "2",
    "--world-size", "50", "--route-length", "8", "14", "--timeout", "10", "--seed", "3",
    "--no-progress", "--no-plots",
]  # fmt: skip
OUTPUTS = ("summary.json", "episodes.jsonl", "report.md")


def fake_record(job: R.Job) -> EpisodeRecord:
    """A record with what a real one holds (arrays, NaN, numpy scalars), from its job alone."""
    rng = np.random.default_rng(job.seed * 7 + len(job.system))
    ok = bool(rng.random() < 0.5)
    return EpisodeRecord(
        job.system,
        R._W["routes"][job.route_index].name,
        job.route_index,
        job.repeat,
        job.seed,
        {
            "success": ok,
            "fd_m": float(rng.uniform(0, 20)),
            "ept": np.float64(rng.random()),
            "ntr": float(rng.random()),
            "t_ratio": float(rng.uniform(1, 3)) if ok else math.nan,
            "recoveries": np.int64(rng.integers(0, 3)),
            "collisions": 0,
            "timeout": not ok,
            "stalled": False,
            "time_s": float(rng.uniform(5, 10)),
            "switches_per_100m": float(rng.uniform(0, 5)),
            "reeval_switches_per_100m": 0.5,
            "ept_rel": math.nan,
            "collision_with": None,
        },
        "goal reached" if ok else "timeout",
        float(rng.uniform(1, 2)),
        rng.normal(size=(50, 3)),
        [rng.normal(size=(4, 8, 2)).astype(np.float32) for _ in range(2)],
        [2.0, 4.0],
    )


@pytest.fixture
def ran(monkeypatch: pytest.MonkeyPatch) -> list[R.Job]:
    """The jobs the (fake) episode runner ran, in order."""
    jobs: list[R.Job] = []

    def fake(job: R.Job) -> EpisodeRecord:
        jobs.append(job)
        return fake_record(job)

    monkeypatch.setattr(R, "_run", fake)
    return jobs


def run_eval(out: Path, *extra: str, sets: tuple[str, ...] = ()) -> int:
    return main([*SETS, *sets, *EVAL, "--out", str(out), *extra])


def outputs(out: Path) -> dict[str, str]:
    return {name: (out / name).read_text() for name in OUTPUTS}


def test_every_episode_is_saved_and_a_resume_runs_only_the_missing_ones(
    tmp_path: Path, ran: list[R.Job], capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    assert run_eval(out) == 0
    files = sorted((out / EPISODES).iterdir())
    assert len(ran) == 8 and len(files) == 8  # one file per episode run, none for dwa's copies
    assert {f.name for f in files} == {
        f"{s}_route{r}_rep{k}_seed{3 * 10_000 + r * 100 + k}.npz"
        for s in ("sem-navae", "straight-dwa")
        for r in range(2)
        for k in range(2)
    }
    ident = json.loads((out / "checkpoint.json").read_text())
    assert ident["systems"] == ["sem-navae", "dwa", "straight-dwa"] and ident["seed"] == 3
    assert ident["episodes"] == 2 and ident["timeout_s"] == 10.0 and len(ident["routes"]) == 2
    assert len(ident["config_sha256"]) == 64 and "commit" in ident
    assert {"start", "goal_xy", "reference_length_m"} <= set(ident["routes"][0])
    whole = outputs(out)

    gone = [files[1], files[6]]
    for f in gone:
        f.unlink()
    kept = {f: f.stat().st_mtime_ns for f in files if f not in gone}
    for name in OUTPUTS:
        (out / name).unlink()
    ran.clear()
    capsys.readouterr()
    assert run_eval(out, "--resume") == 0
    assert sorted(f"{j.system}_route{j.route_index}_rep{j.repeat}_seed{j.seed}.npz" for j in ran) == sorted(
        f.name for f in gone
    )
    assert f"eval: resumed 9 of 12 episodes from {out}" in capsys.readouterr().err  # 6 saved + 3 copies
    assert {f: f.stat().st_mtime_ns for f in kept} == kept  # the saved episodes are not rewritten
    assert all(f.exists() for f in gone)
    assert outputs(out) == whole  # the table, the episodes and the report of the uninterrupted run

    ran.clear()
    assert run_eval(out, "--resume") == 0 and ran == []  # nothing left to run
    assert outputs(out) == whole


def test_a_damaged_or_foreign_episode_file_is_reported_and_run_again(
    tmp_path: Path, ran: list[R.Job], capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    assert run_eval(out) == 0
    whole = outputs(out)
    files = sorted((out / EPISODES).iterdir())
    truncated, garbage, foreign = files[0], files[3], files[5]
    truncated.write_bytes(truncated.read_bytes()[:100])
    garbage.write_text("not an npz")
    foreign.write_bytes(files[4].read_bytes())  # another episode's record under this name
    ran.clear()
    capsys.readouterr()
    assert run_eval(out, "--resume") == 0
    err = capsys.readouterr().err
    assert f"{truncated} is damaged" in err and f"{garbage} is damaged" in err
    assert f"{foreign} holds another episode" in err
    assert sorted(R.episode_seed(3, j.route_index, j.repeat) for j in ran) == sorted(
        load_record(f).seed for f in (truncated, garbage, foreign)
    )
    assert "resumed 7 of 12 episodes" in err  # 5 saved + 2 copies
    assert outputs(out) == whole
    assert load_record(truncated).path.shape == (50, 3)  # written whole again


def test_a_failed_episode_is_run_again(tmp_path: Path, ran: list[R.Job]) -> None:
    out = tmp_path / "out"
    assert run_eval(out) == 0
    files = sorted((out / EPISODES).iterdir())
    rec = load_record(files[2])
    rec.error = "RuntimeError: boom"
    save_record(out, rec)
    ran.clear()
    assert run_eval(out, "--resume") == 0
    assert [(j.system, j.seed) for j in ran] == [(rec.system, rec.seed)]
    assert load_record(files[2]).error is None


@pytest.mark.parametrize(
    ("change", "fields"),
    [
        ({"sets": ("--set", "planner.cruise_speed_mps=1.0")}, ["config_sha256"]),
        ({"args": ("--seed", "4")}, ["routes", "seed"]),
        ({"args": ("--timeout", "12")}, ["timeout_s"]),
        ({"args": ("--episodes", "3")}, ["episodes"]),
        ({"args": ("--systems", "sem-navae")}, ["systems"]),
    ],
)
def test_resume_refuses_another_run(
    tmp_path: Path,
    ran: list[R.Job],
    capsys: pytest.CaptureFixture[str],
    change: dict[str, tuple[str, ...]],
    fields: list[str],
) -> None:
    out = tmp_path / "out"
    assert run_eval(out) == 0
    before = {f.name: f.read_bytes() for f in (out / EPISODES).iterdir()}
    ran.clear()
    capsys.readouterr()
    # later arguments override EVAL's
    assert run_eval(out, *change.get("args", ()), "--resume", sets=change.get("sets", ())) == 2
    err = capsys.readouterr().err
    differ = [
        ln.split(" differs")[0].removeprefix("eval: --resume: ")
        for ln in err.splitlines()
        if " differs (" in ln
    ]
    assert differ == fields, err
    if "seed" in fields:
        assert "seed differs (saved 3, now 4)" in err
    if "timeout_s" in fields:
        assert "timeout_s differs (saved 10.0, now 12.0)" in err
    assert ran == [] and {f.name: f.read_bytes() for f in (out / EPISODES).iterdir()} == before


def test_another_commit_is_a_warning(
    tmp_path: Path, ran: list[R.Job], capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import semnav.cli.eval as E

    out = tmp_path / "out"
    monkeypatch.setattr(E, "_commit", lambda: "aaaaaaa")
    assert run_eval(out) == 0
    monkeypatch.setattr(E, "_commit", lambda: "bbbbbbb")
    ran.clear()
    capsys.readouterr()
    assert run_eval(out, "--resume") == 0 and ran == []
    err = capsys.readouterr().err
    assert 'eval: --resume: warning: commit differs (saved "aaaaaaa", now "bbbbbbb")' in err
    assert "resumed 12 of 12" in err
    assert "commit `bbbbbbb (resumed episodes: aaaaaaa)`" in (out / "report.md").read_text()


def test_without_resume_a_run_starts_afresh(
    tmp_path: Path, ran: list[R.Job], capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    assert run_eval(out) == 0
    (out / EPISODES / ".x.npz.123.tmp").write_bytes(b"half")  # what a killed write leaves
    ran.clear()
    capsys.readouterr()
    assert run_eval(out) == 0 and len(ran) == 8
    assert (
        f"eval: removed 8 saved episodes of an earlier run from {out / EPISODES}" in capsys.readouterr().err
    )
    assert len(list((out / EPISODES).iterdir())) == 8


def test_resume_needs_out_and_starts_fresh_on_an_empty_dir(
    tmp_path: Path, ran: list[R.Job], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main([*SETS, *EVAL, "--resume"]) == 2
    assert "--resume continues the table run saved in --out DIR" in capsys.readouterr().err
    assert main([*SETS, "eval", "prompts", "--out", str(tmp_path), "--resume"]) == 2
    out = tmp_path / "new"
    assert run_eval(out, "--resume") == 0 and len(ran) == 8
    assert "nothing to resume" in capsys.readouterr().err
    assert (out / "checkpoint.json").exists() and len(list((out / EPISODES).iterdir())) == 8
