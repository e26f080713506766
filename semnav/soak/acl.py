"""deploy/zenoh/acl.json5 with the real runtime (RELIABILITY #13): a router runs the shipped ACL
(only its listen port and credentials file replaced), `semnav run` is a client of it as user
`semnav` (deploy/zenoh/client.json5), and two clients try to command it: `viewer` (authenticated,
in no command rule) and `operator`.

What is checked, against the runtime's own answers: the viewer's goal (a goal_pose put and a
semnav/goal set), prompt set and cmd_vel never reach the runtime or the robot's cmd_vel
subscribers; the operator's do; the viewer may still read semnav/status.

The router and the clients are sessions of this process; `semnav run` is a subprocess.
"""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path
from typing import Any

import json5
import zenoh

from drivers import ros_codec as rc
from drivers.zenoh_session import REPO_ROOT, direct_callback
from semnav.messages import GoalPose, VelocityCommand
from semnav.soak.procs import QUIET, free_port, get_json, semnav, stop, wait_reply

DEPLOY = REPO_ROOT / "deploy" / "zenoh"
USERS = {"semnav": "pw-runtime", "operator": "pw-operator", "bridge": "pw-bridge", "viewer": "pw-viewer"}
TESTS = "tests/deploy/test_zenoh_acl.py, tests/deploy/test_zenoh_acl_runtime.py"


def router_config(port: int, credentials: Path, acl: bool = True) -> zenoh.Config:
    """The shipped router config with its listen port and credentials file replaced."""
    cfg = json5.loads((DEPLOY / "acl.json5").read_text())
    cfg["access_control"]["enabled"] = acl  # False only for a control experiment
    cfg["listen"]["endpoints"] = [f"tcp/127.0.0.1:{port}"]
    cfg["transport"]["auth"]["usrpwd"]["dictionary_file"] = str(credentials)
    return zenoh.Config.from_json5(json.dumps(cfg))


def client_dict(port: int, user: str, password: str) -> dict[str, Any]:
    cfg = json5.loads((DEPLOY / "client.json5").read_text())
    cfg["connect"]["endpoints"] = [f"tcp/127.0.0.1:{port}"]
    cfg["transport"]["auth"]["usrpwd"] = {"user": user, "password": password}
    return cfg


def client_config(port: int, user: str, password: str) -> zenoh.Config:
    return zenoh.Config.from_json5(json.dumps(client_dict(port, user, password)))


def write_credentials(path: Path) -> Path:
    path.write_text("".join(f"{u}:{p}\n" for u, p in USERS.items()))
    path.chmod(0o600)
    return path


class _Twists:
    def __init__(self) -> None:
        self.v: list[float] = []
        self.lock = threading.Lock()

    def __call__(self, sample: Any) -> None:
        try:
            c = rc.decode_twist(sample.payload.to_bytes())
        except Exception:
            return
        with self.lock:
            self.v.append(round(c.v_mps, 6))

    def has(self, v: float) -> bool:
        with self.lock:
            return round(v, 6) in self.v


def _goal(session: Any) -> Any:
    r = get_json(session, "semnav/goal", timeout_s=2.0)
    return None if r is None else r[1].get("goal")


def _classes(session: Any) -> Any:
    r = get_json(session, "semnav/prompts", timeout_s=2.0)
    return None if r is None else r[1].get("classes")


def acl_rows(workdir: Path, start_timeout_s: float = 180.0) -> list[tuple[Any, ...]]:
    """Rows (promise, text, figure, bound, ok, tests) for RELIABILITY #13, from a real runtime."""
    workdir.mkdir(parents=True, exist_ok=True)
    credentials = write_credentials(workdir / "credentials.txt")
    port = free_port()
    client = workdir / "runtime-client.json5"
    client.write_text(json.dumps(client_dict(port, "semnav", USERS["semnav"]), indent=2))
    sessions: list[Any] = []
    run = None
    try:
        sessions.append(zenoh.open(router_config(port, credentials)))
        run = semnav(
            "run", "--set", f"zenoh.session_config={client}", "--set", "generator.kind=arcs", *QUIET,
            "--duration", "600",
        )  # fmt: skip
        operator = zenoh.open(client_config(port, "operator", USERS["operator"]))
        viewer = zenoh.open(client_config(port, "viewer", USERS["viewer"]))
        sessions += [operator, viewer]
        wait_reply(operator, "semnav/status", run, timeout_s=start_timeout_s)
        seen_by_operator, seen_by_viewer = _Twists(), _Twists()
        subs = [
            operator.declare_subscriber("cmd_vel", direct_callback(seen_by_operator)),
            viewer.declare_subscriber("cmd_vel", direct_callback(seen_by_viewer)),
        ]
        time.sleep(0.5)
        # The viewer tries first; then the operator does the same.
        viewer.put("goal_pose", rc.encode_goal_pose(GoalPose(7.0, 3.0, "odom")))
        viewer_goal_set = get_json(viewer, "semnav/goal", {"x": 8.0, "y": 4.0}, timeout_s=1.5)
        classes0 = _classes(operator)
        changed = [{**c, "cost": c["cost"] + 0.5} if i == 0 else c for i, c in enumerate(classes0 or [])]
        viewer_prompts = get_json(viewer, "semnav/prompts", {"classes": changed}, timeout_s=1.5)
        viewer.put("cmd_vel", rc.encode_twist(VelocityCommand(0.123, 0.0)))
        viewer_status = get_json(viewer, "semnav/status", timeout_s=2.0)
        time.sleep(1.0)
        goal_after_viewer = _goal(operator)
        classes_after_viewer = _classes(operator)
        operator.put("goal_pose", rc.encode_goal_pose(GoalPose(7.0, 3.0, "odom")))
        deadline = time.monotonic() + 5.0
        while _goal(operator) is None and time.monotonic() < deadline:
            time.sleep(0.1)
        goal_after_operator = _goal(operator)
        operator_prompts = get_json(operator, "semnav/prompts", {"classes": changed}, timeout_s=5.0)
        classes_after_operator = _classes(operator)
        operator.put("cmd_vel", rc.encode_twist(VelocityCommand(0.321, 0.0)))
        time.sleep(1.0)
        for s in subs:
            s.undeclare()
        runtime_cmd_seen = seen_by_operator.has(0.0)
    finally:
        if run is not None:
            stop(run)
        for s in reversed(sessions):
            s.close()
    viewer_blocked = (
        goal_after_viewer is None
        and viewer_goal_set is None
        and viewer_prompts is None
        and classes_after_viewer == classes0
        and not seen_by_operator.has(0.123)
    )
    operator_ok = (
        goal_after_operator is not None
        and operator_prompts is not None
        and operator_prompts[0]
        and classes_after_operator == changed
        and seen_by_viewer.has(0.321)
    )
    return [
        (
            13, "ACL (deploy/zenoh/acl.json5) with semnav run: a viewer cannot command",
            f"viewer goal_pose -> runtime goal {goal_after_viewer}; semnav/goal set -> "
            f"{'no reply' if viewer_goal_set is None else viewer_goal_set}; prompt set -> "
            f"{'no reply' if viewer_prompts is None else viewer_prompts}, set unchanged "
            f"{classes_after_viewer == classes0}; cmd_vel 0.123 delivered {seen_by_operator.has(0.123)} "
            f"(the runtime's own cmd_vel delivered {runtime_cmd_seen}); status read "
            f"{viewer_status is not None}",
            "nothing reaches the runtime; status readable", viewer_blocked and viewer_status is not None
            and runtime_cmd_seen, TESTS,
        ),
        (
            13, "ACL with semnav run: an operator can",
            f"operator goal -> {goal_after_operator}; prompt set ok "
            f"{None if operator_prompts is None else operator_prompts[0]}, applied "
            f"{classes_after_operator == changed}; teleop cmd_vel delivered {seen_by_viewer.has(0.321)}",
            "goal, prompts and cmd_vel accepted", operator_ok, TESTS,
        ),
    ]  # fmt: skip
