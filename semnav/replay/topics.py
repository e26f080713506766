"""Which recorded topic is which runtime input, and how its CDR bytes become an internal message.

Topics are the Zenoh keys of `zenoh.keys` with a leading slash (zenoh-bridge-ros2dds maps the ROS 2
topic `/ouster/points` to the key `ouster/points`, and the recorder puts the slash back), under the
optional `zenoh.keys.namespace`. The decoders are those of `drivers.ros_codec`, the same the Zenoh
sensor driver uses, so a replayed message takes exactly the path a live one takes after the
transport: decode, validate, `Runtime.deliver`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from drivers import ros_codec as rc
from semnav.config.schema import RootConfig


@dataclass(frozen=True)
class InputTopic:
    name: str  # runtime input name, as `Runtime.deliver` takes it
    topic: str  # "/ouster/points"
    ros_type: str  # "sensor_msgs/msg/PointCloud2"
    decode: Callable[..., Any]  # CDR bytes -> semnav.messages object (raises MessageError)
    encode: Callable[..., bytes]  # the inverse, for recordings made in simulation


def topic_of(cfg: RootConfig, key: str) -> str:
    """The ROS 2 topic of a Zenoh key of `zenoh.keys` (with the namespace, leading slash)."""
    ns = cfg.zenoh.keys.namespace.strip("/")
    return "/" + "/".join(p for p in (ns, key.strip("/")) if p)


def input_topics(cfg: RootConfig) -> dict[str, InputTopic]:
    """Topic -> input, for every input the runtime takes.

    The camera is read from one transport, `zenoh.camera_transport`, as the live driver subscribes
    to one: a recording that holds both would otherwise deliver every frame twice.
    """
    k = cfg.zenoh.keys
    z = cfg.zenoh
    max_bytes = z.max_payload_bytes
    rows = [
        InputTopic(
            "lidar", topic_of(cfg, k.lidar), rc.POINTCLOUD2, rc.decode_pointcloud2, rc.encode_pointcloud2
        ),
        InputTopic(
            "camera",
            topic_of(cfg, k.camera_compressed),
            rc.COMPRESSED_IMAGE,
            rc.decode_compressed_image,
            rc.encode_compressed_image,
        )
        if z.camera_transport == "compressed"
        else InputTopic("camera", topic_of(cfg, k.camera), rc.IMAGE, rc.decode_image, rc.encode_image),
        InputTopic(
            "camera_info",
            topic_of(cfg, k.camera_info),
            rc.CAMERA_INFO,
            rc.decode_camera_info,
            rc.encode_camera_info,
        ),
        InputTopic("odom", topic_of(cfg, k.odom), rc.ODOMETRY, rc.decode_odometry, rc.encode_odometry),
        InputTopic("goal", topic_of(cfg, k.goal), rc.POSE_STAMPED, rc.decode_goal_pose, rc.encode_goal_pose),
        InputTopic("gps", topic_of(cfg, k.gps), rc.NAVSATFIX, rc.decode_navsatfix, rc.encode_gps_fix),
        InputTopic(
            "gps_goal", topic_of(cfg, k.gps_goal), rc.NAVSATFIX, rc.decode_gps_goal, rc.encode_navsatfix
        ),
        InputTopic(
            "gt_classes",
            topic_of(cfg, k.ground_truth_classes),
            rc.IMAGE,
            rc.decode_class_image,
            rc.encode_class_image,
        ),
    ]
    out: dict[str, InputTopic] = {}
    for row in rows:
        if row.topic in out:
            raise ValueError(
                f"zenoh.keys: topic {row.topic} is used by both {out[row.topic].name} and {row.name}"
            )
        out[row.topic] = _bounded(row, max_bytes)
    return out


def _bounded(row: InputTopic, max_bytes: int) -> InputTopic:
    """The decoder with the payload limit and the declared-type check of the live driver."""
    decode = row.decode

    def bounded(data: bytes, schema: str | None = None) -> Any:
        return decode(data, max_bytes=max_bytes, schema=schema)

    return InputTopic(row.name, row.topic, row.ros_type, bounded, row.encode)


def output_topics(cfg: RootConfig) -> dict[str, str]:
    """Output name -> topic, for what a recording holds besides the inputs."""
    k = cfg.zenoh.keys
    return {
        "cmd_vel": topic_of(cfg, k.cmd_vel),
        "plan": topic_of(cfg, k.plan),
        "cost_image": topic_of(cfg, k.cost_image),
        "status": topic_of(cfg, k.status),
    }
