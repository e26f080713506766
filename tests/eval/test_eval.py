"""`semnav eval` end to end on a tiny world (two short episodes), and the odom -> world placement."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from semnav.cli import main
from semnav.eval.episodes import odom_to_world
from semnav.eval.systems import parse_systems
from semnav.geometry import Pose2D


def test_odom_to_world_undoes_start_frame_and_yaw_drift() -> None:
    start = (10.0, 5.0, 0.5)
    bias = 0.01  # odometry yaw drifts at 0.01 rad/s
    ts = np.arange(0.0, 40.0, 0.1)
    # True motion: straight along the start heading at 1 m/s.
    path = np.stack([ts, 10 + ts * math.cos(0.5), 5 + ts * math.sin(0.5)], axis=1)
    calls = []
    for t in np.arange(2.0, 40.0, 2.0):
        # Odometry integrates the same speed along a heading that drifts by bias * t, from (0, 0, 0).
        yaw_o = bias * t
        x_o = (math.sin(yaw_o) / bias) if bias else t
        y_o = (1 - math.cos(yaw_o)) / bias
        calls.append((float(t), Pose2D(x_o, y_o, yaw_o), np.array([[[2.0, 0.0]]])))  # 2 m ahead
    out = odom_to_world(calls, path, start)
    for (t, _, _), w in zip(calls, out, strict=True):
        want = np.array([10 + (t + 2) * math.cos(0.5), 5 + (t + 2) * math.sin(0.5)])
        assert np.allclose(w[0, 0], want, atol=0.05), (t, w[0, 0], want)


def test_parse_systems() -> None:
    assert [s.name for s in parse_systems("fixf,map-upper-bound")] == ["fixf", "map-upper-bound"]
    assert len(parse_systems(None)) == 9
    with pytest.raises(ValueError, match="unknown system"):
        parse_systems("fixf,nope")


def test_two_episode_eval(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    js = tmp_path / "eval.json"
    argv = [
        "--set", "generator.kind=arcs",
        "--set", "segmentation.backend=oracle",
        "eval", "--systems", "sem-navae,straight-dwa", "--episodes", "1", "--routes", "1",
        "--world-size", "50", "--route-length", "8", "14", "--timeout", "10",
        "--seed", "3", "--json", str(js), "--out", str(tmp_path / "out"), "--no-progress",
    ]  # fmt: skip
    rc = main(argv)
    assert rc == 0
    doc = json.loads(js.read_text())
    assert set(doc) == {"systems", "profile", "seed"} and doc["profile"] == "unseen" and doc["seed"] == 3
    assert set(doc["systems"]) == {"sem-navae", "straight-dwa"}
    out = tmp_path / "out"
    episodes = {e["system"]: e for e in map(json.loads, (out / "episodes.jsonl").read_text().splitlines())}
    assert set(episodes) == {"sem-navae", "straight-dwa"} and all(
        e["time_s"] <= 10.5 for e in episodes.values()
    )
    for name, row in doc["systems"].items():
        assert set(row) == {"SR", "FD", "EPT", "NTR", "T_ratio", "RB", "collisions", "episodes"}
        assert row["episodes"] == 1
        # one episode each: the summary is that episode's numbers, a success counted as 1
        e = episodes[name]
        assert row["SR"] == float(e["success"]) and e["success"] == (e["reason"] == "goal reached")
        for k, key in (("EPT", "ept"), ("NTR", "ntr"), ("FD", "fd_m")):
            assert row[k] == pytest.approx(e[key], abs=1e-6)
    table = capsys.readouterr().out
    assert "sem-navae" in table and "straight-dwa" in table and "±" in table
    assert (out / "route0_topdown.png").stat().st_size > 1000
    assert (out / "fpv_sem-navae_route0.png").exists()
    assert "| sem-navae |" in (out / "report.md").read_text()
    # Every episode was saved as it finished; a resume of the finished run runs none and writes the
    # same files (the real records' arrays and metrics through the episode files; tests/eval/test_resume.py)
    saved = sorted(f.name for f in (out / "episodes").iterdir())
    assert saved == ["sem-navae_route0_rep0_seed30000.npz", "straight-dwa_route0_rep0_seed30000.npz"]
    assert json.loads((out / "checkpoint.json").read_text())["systems"] == ["sem-navae", "straight-dwa"]
    before = {f.name: f.read_bytes() for f in out.iterdir() if f.is_file() and f.name != "checkpoint.json"}
    import semnav.eval.runner as R

    def no_episode(job: R.Job) -> R.EpisodeRecord:
        raise AssertionError(f"{job} was run again")

    monkeypatch.setattr(R, "_run", no_episode)
    assert main([*argv, "--resume"]) == 0
    assert "eval: resumed 2 of 2 episodes" in capsys.readouterr().err
    assert {
        f.name: f.read_bytes() for f in out.iterdir() if f.is_file() and f.name != "checkpoint.json"
    } == before


def test_eval_rejects_bad_input(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["eval", "--systems", "nope"]) == 2
    assert "unknown system" in capsys.readouterr().err
    assert main(["eval", "--episodes", "0"]) == 2


def test_collision_causes_are_counted_per_system() -> None:
    import numpy as np

    from semnav.eval.episodes import EpisodeRecord
    from semnav.eval.report import collision_causes, stop_reason

    def rec(system: str, reason: str, what: str | None) -> EpisodeRecord:
        return EpisodeRecord(system, "r", 0, 0, 0, {"collision_with": what}, reason, 1.0, np.zeros((1, 3)))

    recs = [
        rec("a", "collision", "hole"),
        rec("a", "collision", "wall"),
        rec("a", "collision", "hole"),
        rec("a", "goal reached", None),
        rec("b", "timeout", None),
        rec("b", "collision", None),
    ]
    assert collision_causes(recs) == {"a": {"hole": 2, "wall": 1}, "b": {"unknown": 1}}
    assert list(collision_causes(recs)["a"]) == ["hole", "wall"]  # most frequent first
    assert stop_reason(recs[0]) == "collision (hole)" and stop_reason(recs[3]) == "goal reached"


def test_identical_systems_run_once_and_episodes_repeat_exactly(monkeypatch: pytest.MonkeyPatch) -> None:
    """`dwa` is the default planner, so its episodes are sem-navae's: run once, copied, marked. The
    copy is honest only because an episode is a function of its configuration and seed: checked by
    running the same job twice."""
    import semnav.eval.runner as R
    from semnav.config import load_config
    from semnav.config.loader import with_overrides
    from semnav.eval.routes import make_routes
    from semnav.eval.systems import SYSTEMS

    cfg = with_overrides(load_config(), ["generator.kind=arcs", "segmentation.backend=oracle"])
    routes = make_routes(cfg, 1, seed=3, length_m=(8.0, 14.0), world_size_m=50.0)
    ran: list[str] = []
    real_run = R._run

    def counting(job: R.Job) -> R.EpisodeRecord:
        ran.append(job.system)
        return real_run(job)

    monkeypatch.setattr(R, "_run", counting)
    systems = [SYSTEMS["sem-navae"], SYSTEMS["dwa"], SYSTEMS["pure-pursuit"]]
    jobs = R.make_jobs([s.name for s in systems], 1, 1, 3) + R.make_jobs(["sem-navae"], 1, 1, 3)
    recs = R.run_jobs(cfg, systems, routes, jobs, workers=1, timeout_s=8.0, progress=False)
    assert ran == ["sem-navae", "pure-pursuit"]  # dwa and the repeated job are copies
    assert [r.system for r in recs] == ["sem-navae", "dwa", "pure-pursuit", "sem-navae"]
    assert recs[1].same_as == "sem-navae" and recs[1].metrics == recs[0].metrics
    assert recs[1].metrics is not recs[0].metrics and recs[1].path is not recs[0].path
    assert recs[1].row()["wall_s"] is None and recs[0].row()["wall_s"] > 0
    assert recs[0].same_as is None and recs[2].same_as is None
    assert recs[1].row()["same_as"] == "sem-navae" and "same_as" not in recs[0].row()
    measured = with_overrides(cfg, ["latency.mode=measured"])  # wall-time latencies: not repeatable
    assert R.system_identity(SYSTEMS["dwa"], cfg) == R.system_identity(SYSTEMS["sem-navae"], cfg)
    assert R.system_identity(SYSTEMS["dwa"], measured) != R.system_identity(SYSTEMS["sem-navae"], measured)
    # Run again for real: the same configuration and seed give the same episode.
    again = R.run_jobs(cfg, systems[:1], routes, jobs[:1], workers=1, timeout_s=8.0, progress=False)[0]
    assert again.metrics == recs[0].metrics
    assert np.array_equal(again.path, recs[0].path)


def _independent_ept(path_xy: np.ndarray, world, cfg) -> float:
    """Share of the path's length whose segment midpoints lie on preferred cells, from the world grid
    and the config's class table directly (not semnav.eval.metrics: its resampling and ClassTable)."""
    from semnav.sim.classes import CLASS_NAMES

    preferred = [
        i
        for i, name in enumerate(CLASS_NAMES)
        if getattr(cfg.sim.classes, name).traversability == "preferred"
    ]
    seg = np.diff(path_xy, axis=0)  # (N-1, 2)
    length = np.hypot(seg[:, 0], seg[:, 1])  # (N-1,)
    mid = path_xy[:-1] + seg / 2
    rows = np.floor(mid[:, 1] / world.resolution_m).astype(int)
    cols = np.floor(mid[:, 0] / world.resolution_m).astype(int)
    on = np.isin(world.cls[rows, cols], preferred)
    return float(length[on].sum() / length.sum())


def test_episode_metrics_follow_the_executed_path() -> None:
    """A run that reaches the goal: SR 1, EPT = the share of its path on preferred cells (computed
    here independently); the same route cut short by a 1 s timeout is a failure, and the summary
    averages the two (SR 0.5)."""
    from semnav.config import load_config, with_overrides
    from semnav.eval.episodes import run_job
    from semnav.eval.routes import load_world, make_routes
    from semnav.eval.runner import aggregate
    from semnav.eval.systems import SYSTEMS

    cfg = with_overrides(load_config(environ={}), ["generator.kind=arcs", "segmentation.backend=oracle"])
    route = make_routes(cfg, 2, seed=3, length_m=(8.0, 14.0), world_size_m=50.0)[1]
    ok = run_job(cfg, SYSTEMS["sem-navae"], route, 1, 0, 3, timeout_s=30.0)
    assert ok.reason == "goal reached", ok.reason
    assert len(ok.path) < 2000  # a short episode's path is kept whole (no decimation)
    path = ok.path[:, 1:]  # (N, 2) world x, y
    m = ok.metrics
    assert m["success"] is True and m["collisions"] == 0 and not m["timeout"]
    assert math.dist(path[-1], route.goal_xy) <= 5.0 < math.dist(path[0], route.goal_xy)
    ept = _independent_ept(path, load_world(cfg, route), cfg)
    assert 0.3 < ept < 0.95  # this route crosses grass: EPT is neither trivially 0 nor 1
    assert m["ept"] == pytest.approx(ept, abs=0.03)
    assert math.isfinite(m["t_ratio"]) and m["t_ratio"] > 0

    cut = run_job(cfg, SYSTEMS["sem-navae"], route, 1, 0, 3, timeout_s=1.0)  # < 3 m at <= 2 m/s
    assert cut.reason == "timeout" and cut.metrics["success"] is False and cut.metrics["timeout"]
    assert math.isnan(cut.metrics["t_ratio"])
    row = aggregate([ok, cut], ["sem-navae"])["sem-navae"]
    assert row["SR"] == 0.5 and row["timeouts"] == 1 and row["episodes"] == 2
    assert row["T_ratio"] == pytest.approx(m["t_ratio"])  # over successes only
    assert row["EPT"] == pytest.approx((m["ept"] + cut.metrics["ept"]) / 2)
