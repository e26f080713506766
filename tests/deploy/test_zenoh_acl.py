"""The shipped Zenoh ACL on loopback: an unauthorised peer's goal is not delivered, an authorised one's is.

A router runs deploy/zenoh/acl.json5 (only its listen port and credentials file are replaced), and
real zenoh client sessions built from deploy/zenoh/client.json5 connect to it with different users:
`semnav` (the runtime: subscribes to goal_pose/cmd_vel, serves semnav/prompts and semnav/status),
`operator` (allowed to command), `bridge` (allowed to publish sensors) and `viewer` (authenticated,
but not named in any command rule).
"""

from __future__ import annotations

import contextlib
import json
import shutil
import subprocess
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import json5
import pytest

zenoh = pytest.importorskip("zenoh")

from semnav.soak.acl import DEPLOY, USERS, client_config, router_config  # noqa: E402
from semnav.soak.procs import free_port  # noqa: E402


def test_shipped_router_config_denies_by_default_with_scouting_off() -> None:
    cfg = json5.loads((DEPLOY / "acl.json5").read_text())
    assert cfg["access_control"]["enabled"] is True
    assert cfg["access_control"]["default_permission"] == "deny"
    assert cfg["scouting"]["multicast"]["enabled"] is False and cfg["scouting"]["gossip"]["enabled"] is False
    client = json5.loads((DEPLOY / "client.json5").read_text())
    assert client["mode"] == "client" and client["scouting"]["multicast"]["enabled"] is False


class Inbox:
    def __init__(self) -> None:
        self.items: list[tuple[str, bytes]] = []
        self.lock = threading.Lock()

    def __call__(self, sample: Any) -> None:
        with self.lock:
            self.items.append((str(sample.key_expr), sample.payload.to_bytes()))

    def has(self, key: str, payload: bytes) -> bool:
        with self.lock:
            return (key, payload) in self.items

    def wait_for(self, key: str, payload: bytes, timeout_s: float = 3.0) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.has(key, payload):
                return True
            time.sleep(0.02)
        return False


def replies(session: Any, selector: str, payload: bytes | None = None, timeout_s: float = 1.0) -> list[bytes]:
    kwargs: dict[str, Any] = {"timeout": timeout_s}
    if payload is not None:
        kwargs["payload"] = payload
    out = []
    for reply in session.get(selector, **kwargs):
        if reply.ok is not None:
            out.append(reply.ok.payload.to_bytes())
    return out


@contextlib.contextmanager
def start_network(tmp_path: Path, acl: bool = True) -> Iterator[dict[str, Any]]:
    credentials = tmp_path / "credentials.txt"
    credentials.write_text("".join(f"{u}:{p}\n" for u, p in USERS.items()))
    port = free_port()
    sessions: list[Any] = []
    undeclare: list[Any] = []
    try:
        router = zenoh.open(router_config(port, credentials, acl))
        sessions.append(router)
        clients = {}
        for user, password in USERS.items():
            clients[user] = zenoh.open(client_config(port, user, password))
            sessions.append(clients[user])
        inbox = Inbox()
        runtime = clients["semnav"]
        undeclare += [runtime.declare_subscriber(k, inbox) for k in ("goal_pose", "cmd_vel", "ouster/points")]
        set_requests: list[bytes] = []

        def on_prompts(query: Any) -> None:
            if query.payload is not None:
                set_requests.append(query.payload.to_bytes())
            query.reply("semnav/prompts", json.dumps({"ok": True}))

        def on_status(query: Any) -> None:
            query.reply("semnav/status", json.dumps({"state": "driving"}))

        undeclare.append(runtime.declare_queryable("semnav/prompts", on_prompts))
        undeclare.append(runtime.declare_queryable("semnav/status", on_status))
        time.sleep(0.5)  # declarations reach the router
        yield {"port": port, "clients": clients, "inbox": inbox, "set_requests": set_requests}
    finally:
        for entity in undeclare:
            entity.undeclare()
        for s in reversed(sessions):
            s.close()


@pytest.fixture
def network(tmp_path: Path) -> Iterator[dict[str, Any]]:
    with start_network(tmp_path) as net:
        yield net


def test_unauthorised_goal_is_not_delivered_authorised_is(network: dict[str, Any]) -> None:
    c, inbox = network["clients"], network["inbox"]
    attempts = [
        ("viewer", "goal_pose", b"goal from viewer"),
        ("viewer", "cmd_vel", b"cmd from viewer"),
        ("viewer", "ouster/points", b"spoofed cloud"),
        ("bridge", "goal_pose", b"goal from bridge"),
        ("operator", "goal_pose", b"goal from operator"),
        ("operator", "cmd_vel", b"teleop from operator"),
        ("bridge", "ouster/points", b"cloud from bridge"),
    ]
    for user, key, payload in attempts:
        c[user].put(key, payload)
    # The allowed ones arrive; by then the denied ones, sent first on the same links, would have too.
    assert inbox.wait_for("goal_pose", b"goal from operator")
    assert inbox.wait_for("cmd_vel", b"teleop from operator")
    assert inbox.wait_for("ouster/points", b"cloud from bridge")
    time.sleep(0.3)
    delivered = {(user, key): inbox.has(key, payload) for user, key, payload in attempts}
    print(f"\nACL on loopback (router deploy/zenoh/acl.json5, port {network['port']}):")
    for (user, key), ok in delivered.items():
        print(f"  put {key:<14} from {user:<9} -> {'DELIVERED' if ok else 'not delivered'}")
    assert delivered == {
        ("viewer", "goal_pose"): False,
        ("viewer", "cmd_vel"): False,
        ("viewer", "ouster/points"): False,
        ("bridge", "goal_pose"): False,
        ("operator", "goal_pose"): True,
        ("operator", "cmd_vel"): True,
        ("bridge", "ouster/points"): True,
    }


def test_prompt_sets_need_an_operator_status_reads_do_not(network: dict[str, Any]) -> None:
    c = network["clients"]
    request = json.dumps({"classes": [{"name": "grass", "cost": 0.0}]}).encode()
    viewer_set = replies(c["viewer"], "semnav/prompts", request)
    operator_set = replies(c["operator"], "semnav/prompts", request)
    viewer_status = replies(c["viewer"], "semnav/status")
    print(
        f"\n  get semnav/prompts with payload from viewer   -> {len(viewer_set)} replies"
        f"\n  get semnav/prompts with payload from operator -> {len(operator_set)} replies"
        f"\n  get semnav/status from viewer                 -> {len(viewer_status)} replies"
    )
    assert viewer_set == [] and operator_set == [b'{"ok": true}']
    assert network["set_requests"] == [request]  # the runtime saw the operator's set only
    assert viewer_status == [b'{"state": "driving"}']


def test_wrong_or_missing_credentials_are_refused(network: dict[str, Any]) -> None:
    with pytest.raises(zenoh.ZError):
        zenoh.open(client_config(network["port"], "operator", "guess")).close()
    cfg = json5.loads((DEPLOY / "client.json5").read_text())
    cfg["connect"]["endpoints"] = [f"tcp/127.0.0.1:{network['port']}"]
    del cfg["transport"]["auth"]
    with pytest.raises(zenoh.ZError):
        zenoh.open(zenoh.Config.from_json5(json.dumps(cfg))).close()


def test_control_without_acl_the_same_goal_is_delivered(tmp_path: Path) -> None:
    """The control experiment: it is the ACL, not the set-up, that stops the viewer's goal."""
    with start_network(tmp_path, acl=False) as net:
        net["clients"]["viewer"].put("goal_pose", b"goal from viewer")
        assert net["inbox"].wait_for("goal_pose", b"goal from viewer")


# ---- the mutual-TLS variant ---------------------------------------------------------------------
OPENSSL = shutil.which("openssl")
CERT_NAMES = ["router", "semnav-runtime", "operator-laptop-1", "viewer-laptop"]


def make_pki(directory: Path) -> None:
    """A throw-away CA and one EC P-256 certificate per node (CN = its identity in the ACL)."""

    def run(*args: str) -> None:
        subprocess.run([str(OPENSSL), *args], cwd=directory, check=True, capture_output=True, timeout=30)

    ec = ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes"]
    run(
        "req",
        "-x509",
        *ec,
        "-keyout",
        "ca-key.pem",
        "-out",
        "ca.pem",
        "-days",
        "2",
        "-subj",
        "/CN=test-ca",
        "-addext",
        "basicConstraints=critical,CA:TRUE",
        "-addext",
        "keyUsage=critical,keyCertSign,cRLSign",
    )
    (directory / "ext.cnf").write_text(
        "basicConstraints=CA:FALSE\nkeyUsage=critical,digitalSignature\n"
        "extendedKeyUsage=serverAuth,clientAuth\nsubjectAltName=IP:127.0.0.1,DNS:localhost\n"
    )
    for cn in CERT_NAMES:
        run("req", *ec, "-keyout", f"{cn}-key.pem", "-out", f"{cn}.csr", "-subj", f"/CN={cn}")
        run(
            "x509",
            "-req",
            "-in",
            f"{cn}.csr",
            "-CA",
            "ca.pem",
            "-CAkey",
            "ca-key.pem",
            "-CAcreateserial",
            "-out",
            f"{cn}.pem",
            "-days",
            "2",
            "-extfile",
            "ext.cnf",
        )


def mtls_router_config(port: int, pki: Path) -> Any:
    cfg = json5.loads((DEPLOY / "acl-mtls.json5").read_text())
    assert (
        cfg["access_control"]["default_permission"] == "deny"
        and cfg["transport"]["link"]["tls"]["enable_mtls"]
    )
    cfg["listen"]["endpoints"] = [f"tls/127.0.0.1:{port}"]
    tls = cfg["transport"]["link"]["tls"]
    tls.update(
        root_ca_certificate=str(pki / "ca.pem"),
        listen_certificate=str(pki / "router.pem"),
        listen_private_key=str(pki / "router-key.pem"),
    )
    return zenoh.Config.from_json5(json.dumps(cfg))


def mtls_client_config(port: int, pki: Path, cn: str | None) -> Any:
    cfg = json5.loads((DEPLOY / "client-mtls.json5").read_text())
    cfg["connect"]["endpoints"] = [f"tls/127.0.0.1:{port}"]
    tls = cfg["transport"]["link"]["tls"]
    tls["root_ca_certificate"] = str(pki / "ca.pem")
    if cn is None:  # no client certificate at all
        del tls["connect_certificate"], tls["connect_private_key"]
    else:
        tls.update(connect_certificate=str(pki / f"{cn}.pem"), connect_private_key=str(pki / f"{cn}-key.pem"))
    return zenoh.Config.from_json5(json.dumps(cfg))


def test_mtls_variant_has_the_same_rules_and_policies() -> None:
    plain = json5.loads((DEPLOY / "acl.json5").read_text())["access_control"]
    mtls = json5.loads((DEPLOY / "acl-mtls.json5").read_text())["access_control"]
    assert mtls["rules"] == plain["rules"] and mtls["policies"] == plain["policies"]
    assert [s["id"] for s in mtls["subjects"]] == [s["id"] for s in plain["subjects"]]


@pytest.mark.skipif(OPENSSL is None, reason="openssl is not installed: no certificates can be made")
def test_mtls_unauthorised_goal_is_not_delivered(tmp_path: Path) -> None:
    make_pki(tmp_path)
    port = free_port()
    sessions: list[Any] = []
    try:
        sessions.append(zenoh.open(mtls_router_config(port, tmp_path)))
        runtime, operator, viewer = (
            zenoh.open(mtls_client_config(port, tmp_path, cn))
            for cn in ("semnav-runtime", "operator-laptop-1", "viewer-laptop")
        )
        sessions += [runtime, operator, viewer]
        inbox = Inbox()
        sub = runtime.declare_subscriber("goal_pose", inbox)
        time.sleep(0.5)
        viewer.put("goal_pose", b"goal from CN=viewer-laptop")
        operator.put("goal_pose", b"goal from CN=operator-laptop-1")
        assert inbox.wait_for("goal_pose", b"goal from CN=operator-laptop-1")
        time.sleep(0.3)
        assert not inbox.has("goal_pose", b"goal from CN=viewer-laptop")
        print("\nmTLS ACL: goal from CN=operator-laptop-1 DELIVERED, from CN=viewer-laptop not delivered")
        with pytest.raises(zenoh.ZError):  # no client certificate: the handshake fails
            zenoh.open(mtls_client_config(port, tmp_path, None)).close()
        sub.undeclare()
    finally:
        for s in reversed(sessions):
            s.close()
