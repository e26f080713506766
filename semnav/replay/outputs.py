"""What a replay produces, its file format, and the diff against reference outputs.

The output file is one `.npz` (numpy's zip of arrays, written compressed and read with
`numpy.load(path)` without pickling):

| array               | shape / type      | content                                                   |
|---------------------|-------------------|-----------------------------------------------------------|
| `meta`              | str (JSON)        | input file, its sha256, config overrides, counts, version |
| `cmd_t`             | (N,) float64      | replay time of every command sent [s], from the first msg |
| `cmd_vw`            | (N, 2) float64    | v [m/s], w [rad/s] after the safety gate                  |
| `cmd_reason`        | (N,) str          | why the gate changed it ("" when it did not)              |
| `plan_t`            | (P,) float64      | time of every plan written [s]                            |
| `plan_cost`         | (P,) float64      | its cost (inf when infeasible)                            |
| `plan_n_traversed`  | (P,) int64        | waypoints already traversed                               |
| `plan_offsets`      | (P + 1,) int64    | rows of `plan_waypoints` of plan i: [off[i], off[i+1])    |
| `plan_waypoints`    | (sum T, 2) f64    | the waypoints [m], odometry frame                         |
| `cand_t`            | (C,) float64      | time of every candidate set [s]                           |
| `cand_best`         | (C,) int64        | selected index, -1 when none was feasible                 |
| `cand_feasible`     | (C, K) bool       | Eq. (filtro-col) and the generator's own filters          |
| `cand_cost`         | (C, K) float64    | total cost J (inf where infeasible)                       |
| `cand_trajs_odom`   | (C, K, T, 2) f32  | candidate waypoints [m], odometry frame                   |
| `cost_t`            | (I,) float64      | time of every cost image [s]                              |
| `cost_stats`        | (I, 4) float64    | mean, std, min, max of I_c                                |
| `cost_hist`         | (I, L) float64    | fraction of pixels at each class cost level `cost_levels` |
| `cost_levels`       | (L,) float64      | the distinct class costs                                  |
| `cost_grid`         | (I, 6, 8) float64 | I_c block means on a 6 x 8 grid (rows x columns)          |
| `status_t`          | (S,) float64      | time of every status structure [s]                        |
| `status_json`       | (S,) str          | the status structure (runtime.assembly.collect_status)    |

`diff_outputs(replayed, reference)` compares stream by stream within `Tolerances` and returns a
report whose lines say what differs, where first, and by how much.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

GRID = (6, 8)  # rows, columns of the cost-image block means
FORMAT = "semnav-replay/1"


@dataclass
class ReplayOutputs:
    meta: dict[str, Any] = field(default_factory=dict)
    cmd_t: list[float] = field(default_factory=list)
    cmd_vw: list[tuple[float, float]] = field(default_factory=list)
    cmd_reason: list[str] = field(default_factory=list)
    plan_t: list[float] = field(default_factory=list)
    plan_cost: list[float] = field(default_factory=list)
    plan_n_traversed: list[int] = field(default_factory=list)
    plan_waypoints: list[NDArray[np.float64]] = field(default_factory=list)
    cand_t: list[float] = field(default_factory=list)
    cand_best: list[int] = field(default_factory=list)
    cand_feasible: list[NDArray[np.bool_]] = field(default_factory=list)
    cand_cost: list[NDArray[np.float64]] = field(default_factory=list)
    cand_trajs_odom: list[NDArray[np.float32]] = field(default_factory=list)
    cost_t: list[float] = field(default_factory=list)
    cost_stats: list[NDArray[np.float64]] = field(default_factory=list)
    cost_hist: list[NDArray[np.float64]] = field(default_factory=list)
    cost_levels: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    cost_grid: list[NDArray[np.float64]] = field(default_factory=list)
    status_t: list[float] = field(default_factory=list)
    status_json: list[str] = field(default_factory=list)

    # ---- collecting ------------------------------------------------------------------------------
    def add_cost_image(self, t: float, cost: NDArray[np.floating]) -> None:
        c = np.asarray(cost, dtype=np.float64)  # (H, W)
        self.cost_t.append(t)
        self.cost_stats.append(np.array([c.mean(), c.std(), c.min(), c.max()]))
        levels = self.cost_levels
        self.cost_hist.append(np.array([(np.abs(c - lv) < 1e-6).mean() for lv in levels]))
        self.cost_grid.append(block_means(c, GRID))

    def counts(self) -> dict[str, int]:
        return {
            "commands": len(self.cmd_t),
            "plans": len(self.plan_t),
            "candidate_sets": len(self.cand_t),
            "cost_images": len(self.cost_t),
            "status": len(self.status_t),
        }

    # ---- the file --------------------------------------------------------------------------------
    def arrays(self) -> dict[str, NDArray[Any]]:
        k = self.cand_feasible[0].shape[0] if self.cand_feasible else 0
        tt = self.cand_trajs_odom[0].shape[1] if self.cand_trajs_odom else 0
        lens = [len(w) for w in self.plan_waypoints]
        return {
            "meta": np.array(json.dumps({"format": FORMAT, **self.meta}, sort_keys=True)),
            "cmd_t": np.asarray(self.cmd_t, np.float64),
            "cmd_vw": np.asarray(self.cmd_vw, np.float64).reshape(-1, 2),
            "cmd_reason": np.asarray(self.cmd_reason, dtype=str),
            "plan_t": np.asarray(self.plan_t, np.float64),
            "plan_cost": np.asarray(self.plan_cost, np.float64),
            "plan_n_traversed": np.asarray(self.plan_n_traversed, np.int64),
            "plan_offsets": np.concatenate([[0], np.cumsum(lens)]).astype(np.int64),
            "plan_waypoints": np.concatenate(self.plan_waypoints).astype(np.float64)
            if self.plan_waypoints
            else np.zeros((0, 2)),
            "cand_t": np.asarray(self.cand_t, np.float64),
            "cand_best": np.asarray(self.cand_best, np.int64),
            "cand_feasible": np.asarray(self.cand_feasible, bool).reshape(-1, k),
            "cand_cost": np.asarray(self.cand_cost, np.float64).reshape(-1, k),
            "cand_trajs_odom": np.asarray(self.cand_trajs_odom, np.float32).reshape(-1, k, tt, 2),
            "cost_t": np.asarray(self.cost_t, np.float64),
            "cost_stats": np.asarray(self.cost_stats, np.float64).reshape(-1, 4),
            "cost_hist": np.asarray(self.cost_hist, np.float64).reshape(-1, len(self.cost_levels)),
            "cost_levels": np.asarray(self.cost_levels, np.float64),
            "cost_grid": np.asarray(self.cost_grid, np.float64).reshape(-1, *GRID),
            "status_t": np.asarray(self.status_t, np.float64),
            "status_json": np.asarray(self.status_json, dtype=str),
        }

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "wb") as f:  # a file object: np.savez would append ".npz" to a bare name
            np.savez_compressed(f, **self.arrays())  # type: ignore[arg-type]
        return path


def block_means(c: NDArray[np.float64], grid: tuple[int, int]) -> NDArray[np.float64]:
    """(H, W) -> (rows, cols) means over equal blocks (edges split as evenly as possible)."""
    rows = np.array_split(np.arange(c.shape[0]), grid[0])
    cols = np.array_split(np.arange(c.shape[1]), grid[1])
    return np.array([[c[np.ix_(r, k)].mean() if r.size and k.size else 0.0 for k in cols] for r in rows])


def load_outputs(path: str | Path) -> dict[str, NDArray[Any]]:
    """The arrays of an output file; `meta` decoded to a dict. Clear errors for a wrong file."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: not a replay output file ({exc})") from None
    if "meta" not in arrays:
        raise ValueError(f"{path}: not a replay output file (no 'meta')")
    meta = json.loads(str(arrays["meta"]))
    if meta.get("format") != FORMAT:
        raise ValueError(f"{path}: format {meta.get('format')!r}, expected {FORMAT!r}")
    out: dict[str, Any] = dict(arrays)
    out["meta"] = meta
    return out


# --------------------------------------------------------------------------------------------------
# The diff
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Tolerances:
    """Absolute tolerances; replay under the simulated clock is deterministic, so they only absorb
    floating-point differences between machines (BLAS, libm), not behaviour."""

    time_s: float = 1e-6
    command: float = 1e-6  # m/s and rad/s
    waypoint_m: float = 1e-5
    cost: float = 1e-5  # J, and the cost-image statistics
    fraction: float = 1e-6  # cost-image histogram


# Status fields compared (the rest, like slot ages and task rates, is kept but not diffed).
STATUS_FIELDS = (
    "mode",
    "stop_reason",
    "counts.switches",
    "counts.recoveries",
    "counts.commands",
    "counts.inputs",
)


@dataclass
class DiffReport:
    lines: list[str] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.failures

    def fail(self, line: str) -> None:
        self.failures.append(line)
        self.lines.append("FAIL " + line)

    def good(self, line: str) -> None:
        self.lines.append("ok   " + line)

    def text(self) -> str:
        head = (
            "replay matches the reference"
            if self.ok
            else f"replay differs from the reference ({len(self.failures)} streams)"
        )
        return "\n".join([head, *self.lines])


def _first_bad(bad: Any) -> int:
    return int(np.flatnonzero(bad)[0])


def _fmt_t(t: NDArray[np.float64], i: int) -> str:
    return f"t={t[i]:.3f} s" if i < len(t) else f"#{i}"


def _close(a: NDArray[Any], b: NDArray[Any], tol: float) -> NDArray[np.bool_]:
    """Elementwise |a - b| <= tol, with inf == inf and nan == nan."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    same = (a == b) | (np.isnan(a) & np.isnan(b))
    with np.errstate(invalid="ignore"):
        return same | (np.abs(a - b) <= tol)


def _max_abs(a: NDArray[Any], b: NDArray[Any]) -> float:
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    fin = np.isfinite(a) & np.isfinite(b)
    return float(np.abs(a[fin] - b[fin]).max()) if fin.any() else math.nan  # inf - inf: not compared


def _count(rep: DiffReport, what: str, n: int, n_ref: int) -> bool:
    if n != n_ref:
        rep.fail(f"{what}: {n} in the replay, {n_ref} in the reference")
        return False
    return True


def _times(rep: DiffReport, what: str, t: NDArray[Any], t_ref: NDArray[Any], tol: Tolerances) -> bool:
    bad = ~_close(t, t_ref, tol.time_s)
    if bad.any():
        i = _first_bad(bad)
        rep.fail(
            f"{what}: {int(bad.sum())} of {len(t)} at other times (first #{i}: {t[i]:.6f} s vs {t_ref[i]:.6f} s)"
        )
        return False
    return True


def diff_outputs(out: dict[str, Any], ref: dict[str, Any], tol: Tolerances = Tolerances()) -> DiffReport:
    """Compare two loaded output files (`load_outputs`), stream by stream."""
    rep = DiffReport()
    changed = _config_change(ref["meta"].get("config_sets", []), out["meta"].get("config_sets", []))
    if changed:
        rep.lines.append("note config differs from the reference's: " + "; ".join(changed))
    if out["meta"].get("input_sha256") != ref["meta"].get("input_sha256"):
        rep.lines.append("note the input recording differs from the reference's (sha256)")

    # commands
    n, n_ref = len(out["cmd_t"]), len(ref["cmd_t"])
    if _count(rep, "commands", n, n_ref) and _times(rep, "commands", out["cmd_t"], ref["cmd_t"], tol):
        vw, vw_ref = out["cmd_vw"], ref["cmd_vw"]
        bad = ~_close(vw, vw_ref, tol.command).all(axis=1)
        reasons = out["cmd_reason"] != ref["cmd_reason"]
        if bad.any():
            i = _first_bad(bad)
            dv = np.abs(vw - vw_ref).max(axis=0)
            rep.fail(
                f"commands: {int(bad.sum())} of {n} differ (first at {_fmt_t(out['cmd_t'], i)}: "
                f"v {vw[i, 0]:+.4f} vs {vw_ref[i, 0]:+.4f} m/s, w {vw[i, 1]:+.4f} vs {vw_ref[i, 1]:+.4f} rad/s; "
                f"max |dv| {dv[0]:.4f} m/s, max |dw| {dv[1]:.4f} rad/s)"
            )
        elif reasons.any():
            i = _first_bad(reasons)
            rep.fail(
                f"commands: gate reason differs in {int(reasons.sum())} of {n} "
                f"(first at {_fmt_t(out['cmd_t'], i)}: {out['cmd_reason'][i]!r} vs {ref['cmd_reason'][i]!r})"
            )
        else:
            rep.good(f"commands: {n}, max |dv| {_max_abs(vw[:, 0], vw_ref[:, 0]) if n else 0:.2g} m/s")

    # plans
    n, n_ref = len(out["plan_t"]), len(ref["plan_t"])
    if _count(rep, "plans", n, n_ref) and _times(rep, "plans", out["plan_t"], ref["plan_t"], tol):
        off, off_ref = out["plan_offsets"], ref["plan_offsets"]
        msgs = []
        for i in range(n):
            a = out["plan_waypoints"][off[i] : off[i + 1]]
            b = ref["plan_waypoints"][off_ref[i] : off_ref[i + 1]]
            if a.shape != b.shape:
                msgs.append(f"#{i} at {_fmt_t(out['plan_t'], i)}: {len(a)} vs {len(b)} waypoints")
            elif not _close(a, b, tol.waypoint_m).all():
                msgs.append(
                    f"#{i} at {_fmt_t(out['plan_t'], i)}: waypoints off by up to {_max_abs(a, b):.3f} m"
                )
            elif not _close(out["plan_cost"][i], ref["plan_cost"][i], tol.cost):
                msgs.append(
                    f"#{i} at {_fmt_t(out['plan_t'], i)}: cost {out['plan_cost'][i]:.4f} vs {ref['plan_cost'][i]:.4f}"
                )
            elif out["plan_n_traversed"][i] != ref["plan_n_traversed"][i]:
                msgs.append(
                    f"#{i} at {_fmt_t(out['plan_t'], i)}: {out['plan_n_traversed'][i]} vs "
                    f"{ref['plan_n_traversed'][i]} waypoints traversed"
                )
        if msgs:
            rep.fail(f"plans: {len(msgs)} of {n} differ (first {msgs[0]})")
        else:
            rep.good(f"plans: {n}")

    # candidate sets
    n, n_ref = len(out["cand_t"]), len(ref["cand_t"])
    if _count(rep, "candidate sets", n, n_ref) and _times(
        rep, "candidate sets", out["cand_t"], ref["cand_t"], tol
    ):
        if out["cand_feasible"].shape != ref["cand_feasible"].shape:
            rep.fail(
                f"candidate sets: K {out['cand_feasible'].shape[1:]} vs {ref['cand_feasible'].shape[1:]}"
            )
        else:
            checks = [
                ("selected candidate", out["cand_best"] != ref["cand_best"]),
                ("feasibility", (out["cand_feasible"] != ref["cand_feasible"]).any(axis=1)),
                ("costs", ~_close(out["cand_cost"], ref["cand_cost"], tol.cost).all(axis=1)),
                (
                    "trajectories",
                    ~_close(out["cand_trajs_odom"], ref["cand_trajs_odom"], tol.waypoint_m)
                    .reshape(n, -1)
                    .all(axis=1),
                ),
            ]
            failed = False
            for what, bad in checks:
                if bad.any():
                    i = _first_bad(bad)
                    extra = (
                        f": {out['cand_best'][i]} vs {ref['cand_best'][i]}"
                        if what == "selected candidate"
                        else f", max |diff| {_max_abs(out['cand_cost'][i], ref['cand_cost'][i]):.4f}"
                        if what == "costs"
                        else ""
                    )
                    rep.fail(
                        f"candidate sets: {what} differs in {int(bad.sum())} of {n} "
                        f"(first at {_fmt_t(out['cand_t'], i)}{extra})"
                    )
                    failed = True  # every aspect that differs gets its line
            if not failed:
                rep.good(f"candidate sets: {n} (K = {out['cand_feasible'].shape[1]})")

    # cost images
    n, n_ref = len(out["cost_t"]), len(ref["cost_t"])
    if _count(rep, "cost images", n, n_ref) and _times(rep, "cost images", out["cost_t"], ref["cost_t"], tol):
        same_levels = (
            out["cost_levels"].shape == ref["cost_levels"].shape
            and _close(out["cost_levels"], ref["cost_levels"], tol.cost).all()
        )
        bad_stats = ~_close(out["cost_stats"], ref["cost_stats"], tol.cost).all(axis=1)
        bad_grid = ~_close(out["cost_grid"], ref["cost_grid"], tol.cost).reshape(n, -1).all(axis=1)
        bad_hist = (
            ~_close(out["cost_hist"], ref["cost_hist"], tol.fraction).all(axis=1)
            if same_levels
            else np.ones(n, bool)
        )
        bad = bad_stats | bad_grid | bad_hist
        if not same_levels:
            rep.fail(
                f"cost images: class cost levels {out['cost_levels'].tolist()} vs {ref['cost_levels'].tolist()}"
            )
        elif bad.any():
            i = _first_bad(bad)
            rep.fail(
                f"cost images: {int(bad.sum())} of {n} differ (first at {_fmt_t(out['cost_t'], i)}: "
                f"mean {out['cost_stats'][i, 0]:.4f} vs {ref['cost_stats'][i, 0]:.4f})"
            )
        else:
            rep.good(f"cost images: {n}")

    # status
    n, n_ref = len(out["status_t"]), len(ref["status_t"])
    if _count(rep, "status", n, n_ref):
        msgs = []
        for i in range(n):
            a, b = json.loads(str(out["status_json"][i])), json.loads(str(ref["status_json"][i]))
            for name in STATUS_FIELDS:
                va, vb = _field(a, name), _field(b, name)
                if va != vb:
                    msgs.append(f"{name} at {_fmt_t(out['status_t'], i)}: {va!r} vs {vb!r}")
                    break
        if msgs:
            rep.fail(f"status: {len(msgs)} of {n} differ (first {msgs[0]})")
        else:
            rep.good(f"status: {n} ({', '.join(STATUS_FIELDS)})")
    return rep


def _field(tree: dict[str, Any], dotted: str) -> Any:
    node: Any = tree
    for part in dotted.split("."):
        node = node.get(part) if isinstance(node, dict) else None
    return node


def _config_change(ref_sets: list[str], sets: list[str]) -> list[str]:
    a = dict(s.partition("=")[::2] for s in ref_sets)
    b = dict(s.partition("=")[::2] for s in sets)
    out = []
    for key in sorted(set(a) | set(b)):
        if a.get(key) != b.get(key):
            out.append(f"{key} {a.get(key, '(default)')} -> {b.get(key, '(default)')}")
    return out
