"""Open the Zenoh session from the JSON5 file named in config.yaml, and build keys.

Keys follow the zenoh-bridge-ros2dds convention: the ROS 2 topic name without its leading slash,
with an optional namespace prefix (`panther` + `/cmd_vel` -> `panther/cmd_vel`), so a ROS 2 robot
plugs in through the bridge with no code. The session is always closed by its owner (`with
open_session(...) as session:` or `close()` in `finally`): an open session makes Python hang at exit.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import zenoh

from semnav.config.schema import ZenohConfig, ZenohKeys

#: Added to `transport_max_message_bytes` for zenoh's rx limit: its framing and the key expression.
TRANSPORT_MARGIN_BYTES = 64 * 1024
REPO_ROOT = Path(__file__).resolve().parents[1]


def key(keys: ZenohKeys, topic: str) -> str:
    """The Zenoh key of a ROS 2 topic: leading/trailing slashes dropped, namespace prefixed.

    >>> key(ZenohKeys(namespace="/panther/"), "/cmd_vel")
    'panther/cmd_vel'
    """
    parts = [p for p in (keys.namespace.strip("/"), topic.strip("/")) if p]
    if not parts or not parts[-1]:
        raise ValueError(f"empty topic {topic!r}")
    k = "/".join(parts)
    try:
        zenoh.KeyExpr(k)  # refuses '//', '*' in odd places, '$', '?' and '#'
    except Exception as exc:
        raise ValueError(f"{k!r} is not a valid zenoh key: {exc}") from None
    return k


def keys_for(keys: ZenohKeys, *names: str) -> dict[str, str]:
    """{field name: namespaced key} for the named fields of `keys` (e.g. "lidar", "cmd_vel")."""
    return {n: key(keys, getattr(keys, n)) for n in names}


def resolve_session_path(cfg: ZenohConfig, base_dir: str | Path | None = None) -> Path:
    """`cfg.session_config` as a path: absolute as is, else relative to `base_dir` (the directory of
    the config file in use), else to the repository root (where the default config.yaml lives)."""
    p = Path(cfg.session_config).expanduser()
    if p.is_absolute():
        return p
    return (Path(base_dir) if base_dir is not None else REPO_ROOT) / p


def session_config(
    cfg: ZenohConfig,
    base_dir: str | Path | None = None,
    *,
    listen: Sequence[str] | None = None,
    connect: Sequence[str] | None = None,
    multicast_scouting: bool | None = None,
    extra: dict[str, Any] | None = None,
) -> zenoh.Config:
    """The zenoh.Config: the JSON5 file, then the overrides in `cfg`, then the arguments (last wins).

    `extra` maps config paths to JSON values, e.g. {"adminspace/enabled": False}.
    """
    path = resolve_session_path(cfg, base_dir)
    if not path.is_file():
        raise FileNotFoundError(f"zenoh session config {path} not found (zenoh.session_config)")
    try:
        conf = zenoh.Config.from_file(str(path))
    except Exception as exc:
        raise ValueError(f"invalid zenoh session config {path}: {exc}") from None
    overrides: dict[str, Any] = {
        # Above the drivers' `max_payload_bytes` (RELIABILITY #7): a sample between the two reaches
        # the sensor driver and is counted as oversize; zenoh drops a larger one with no trace.
        "transport/link/rx/max_message_size": cfg.transport_max_message_bytes + TRANSPORT_MARGIN_BYTES
    }
    for path_key, value in (
        ("listen/endpoints", cfg.listen if listen is None else list(listen)),
        ("connect/endpoints", cfg.connect if connect is None else list(connect)),
        (
            "scouting/multicast/enabled",
            cfg.multicast_scouting if multicast_scouting is None else multicast_scouting,
        ),
    ):
        if value is not None:
            overrides[path_key] = value
    overrides.update(extra or {})
    for path_key, value in overrides.items():
        try:
            conf.insert_json5(path_key, json.dumps(value))
        except Exception as exc:
            raise ValueError(f"zenoh config {path_key} = {value!r}: {exc}") from None
    return conf


def open_session(
    cfg: ZenohConfig,
    base_dir: str | Path | None = None,
    *,
    listen: Sequence[str] | None = None,
    connect: Sequence[str] | None = None,
    multicast_scouting: bool | None = None,
    extra: dict[str, Any] | None = None,
) -> zenoh.Session:
    """Open a session (use it as a context manager, or close it in `finally`)."""
    conf = session_config(
        cfg, base_dir, listen=listen, connect=connect, multicast_scouting=multicast_scouting, extra=extra
    )
    return zenoh.open(conf)


_TEXT_ENCODINGS = ("text/", "application/json", "application/yaml", "zenoh/string")


def sample_schema(sample: Any) -> str | None:
    """The type a sample declares, for `ros_codec.check_schema`; None when it declares none.

    'application/cdr;sensor_msgs/msg/Twist' -> 'sensor_msgs/msg/Twist'. A textual encoding (JSON,
    text/plain, zenoh/string) is returned whole: it cannot be a CDR message of any ROS type.
    """
    try:
        text = str(sample.encoding)
    except Exception:
        return None
    mime, sep, schema = text.partition(";")
    if mime.startswith(_TEXT_ENCODINGS):
        return text
    return (schema.strip() or None) if sep else None


def direct_callback(fn: Callable[[Any], Any]) -> zenoh.handlers.Callback:
    """`fn` as a zenoh handler that zenoh calls on its own thread, as each sample (or query) arrives.

    zenoh-python runs a plain Python callable "indirectly" by default: every sample goes into an
    unbounded channel and a Python thread of zenoh-python's calls `fn` from there. While the GIL is
    busy (the planner, the decoder), that channel grows by every sample that arrives: a 3 s flood of
    3.1 MB LiDAR clouds left hundreds of them queued, resident memory grew by 100-500 MB and odometry
    waited behind the clouds (issue 21). Called directly, nothing is queued in between: our callbacks
    are O(1) (copy, hand to a latest-value slot), the link waits for them instead, and what a
    flooding publisher cannot send is dropped by its own congestion control (RELIABILITY #8).
    """
    return zenoh.handlers.Callback(fn, indirect=False)


def cdr_encoding(typename: str) -> zenoh.Encoding:
    """The encoding our publishers set: CDR with the ROS type as schema (the bridge sends none)."""
    return zenoh.Encoding.APPLICATION_CDR.with_schema(typename)
