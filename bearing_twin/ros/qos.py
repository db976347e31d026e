"""rclpy QoS profiles as the rosbag2 v9 dicts of a bag's ``offered_qos_profiles``."""

from __future__ import annotations

from typing import Any

from ..bag.rosbag2 import qos_profile


def _ns(duration: Any) -> int:
    ns = getattr(duration, 'nanoseconds', None)
    return int(ns) if ns is not None else 0


def qos_dict(profile: Any) -> dict:
    """Return an rclpy QoSProfile as a rosbag2 v9 profile dict (policies by rmw name)."""
    return qos_profile(
        history=profile.history.name.lower(), depth=int(profile.depth),
        reliability=profile.reliability.name.lower(),
        durability=profile.durability.name.lower(), deadline_ns=_ns(profile.deadline),
        lifespan_ns=_ns(profile.lifespan), liveliness=profile.liveliness.name.lower(),
        lease_ns=_ns(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions))


def offered_qos(node: Any, topic: str, own: dict | None = None) -> list[dict]:
    """
    Return the QoS profiles offered on ``topic``, as ``ros2 bag record`` records them.

    Those of the ``own`` publisher (topic -> rclpy publisher) if there is one, else those of
    the publishers in the ROS graph.
    """
    pub = (own or {}).get(topic)
    if pub is not None:
        return [qos_dict(pub.qos_profile)]
    return [qos_dict(info.qos_profile) for info in node.get_publishers_info_by_topic(topic)]
