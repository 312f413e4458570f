"""Every topic of the graph as the CDR bytes the middleware delivered: what the recorder and the Foxglove bridge take.

:class:`GraphTap` subscribes with ``raw=True`` (the message is handed over serialized, never
turned into a Python object) the graph's own topics (:func:`graph.graph_topics`) at once, so
that nothing published after its node started is missed, and every other topic it discovers,
every ``discovery_period``, as ``ros2 bag record --all`` does: hidden topics (a name part
starting with ``_``) aside, and, for a node in a namespace (a graph of ``cbharl-launch
--namespace``), only the topics under it. A discovered topic's QoS follows its publishers as
rosbag2 adapts it: reliable if every publisher is, transient local if every publisher is.
"""

from __future__ import annotations

import importlib
import time
from typing import Callable

from rclpy.node import Node
from rclpy.subscription import Subscription
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from cbharl_sim.recording import ChannelInfo, qos_profiles_yaml
from cbharl_framework.ros import graph

#: Messages a tapped topic may queue while its node is busy (the graph's own depths are for its own readers).
TAP_DEPTH = 1000


def message_class(type_name: str) -> type:
    """The Python class of ``pkg/msg/Type``; :class:`LookupError` (one line) if it cannot be imported."""
    parts = type_name.split("/")
    if len(parts) != 3 or parts[1] != "msg":
        raise LookupError(f"{type_name!r} is not a message type (pkg/msg/Type)")
    try:
        return getattr(importlib.import_module(f"{parts[0]}.msg"), parts[2])
    except (ImportError, AttributeError) as err:
        raise LookupError(f"cannot import message type {type_name} ({err})") from None


def _duration(duration) -> dict:
    sec, nsec = divmod(duration.nanoseconds, 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def qos_dict(qos: QoSProfile) -> dict:
    """One QoS profile as rosbag2 (Jazzy, metadata version 9) writes it in ``offered_qos_profiles``."""
    return {
        "history": qos.history.name.lower(), "depth": qos.depth, "reliability": qos.reliability.name.lower(),
        "durability": qos.durability.name.lower(), "deadline": _duration(qos.deadline), "lifespan": _duration(qos.lifespan),
        "liveliness": qos.liveliness.name.lower(), "liveliness_lease_duration": _duration(qos.liveliness_lease_duration),
        "avoid_ros_namespace_conventions": qos.avoid_ros_namespace_conventions,
    }  # fmt: skip


def tap_qos(reliability: ReliabilityPolicy, durability: DurabilityPolicy) -> QoSProfile:
    return QoSProfile(reliability=reliability, durability=durability, history=HistoryPolicy.KEEP_LAST, depth=TAP_DEPTH)


def adapted_qos(offered: list[QoSProfile]) -> QoSProfile:
    """A subscription every publisher of ``offered`` matches, that gets what each keeps for late joiners (rosbag2's rule)."""
    reliable = all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
    transient = all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
    return tap_qos(ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                   DurabilityPolicy.TRANSIENT_LOCAL if transient else DurabilityPolicy.VOLATILE)  # fmt: skip


class GraphTap:
    """Raw subscriptions to every topic of the graph (see the module's doc) on ``node``.

    ``on_message(topic, data, log_time)`` gets each message: the topic's resolved name, its CDR
    bytes, and when it came [ns since the epoch]. ``on_topic(topic, type_name)``, if given, is told
    of each topic found. ``lazy``: find the topics but subscribe none until
    :meth:`take` says so (a viewer takes only what a client watches). :meth:`channel_info`
    describes a topic as its publishers offer it. A topic whose type cannot be imported is
    skipped, with a warning.
    """

    def __init__(self, node: Node, on_message: Callable[[str, bytes, int], None], discovery_period: float,
                 on_topic: Callable[[str, str], None] | None = None, lazy: bool = False) -> None:  # fmt: skip
        self._node = node
        self._on_message = on_message
        self._on_topic = on_topic
        self._lazy = lazy
        self.types: dict[str, str] = {}  # resolved topic name -> pkg/msg/Type
        self._found: dict[str, tuple[type, QoSProfile]] = {}  # topic -> its message class and the QoS to take it with
        self._subscriptions: dict[str, Subscription] = {}
        self._skipped: set[str] = set()
        for name, type_name, qos in graph.graph_topics():
            self._find(node.resolve_topic_name(name), type_name, tap_qos(qos.reliability, qos.durability))
        self.discover()
        node.create_timer(discovery_period, self.discover)

    def _in_scope(self, topic: str) -> bool:
        namespace = self._node.get_namespace()
        hidden = any(part.startswith("_") for part in topic.split("/"))
        return not hidden and (namespace == "/" or topic.startswith(namespace.rstrip("/") + "/"))

    def _find(self, topic: str, type_name: str, qos: QoSProfile) -> None:
        try:
            cls = message_class(type_name)
        except LookupError as err:
            if topic not in self._skipped:
                self._skipped.add(topic)
                self._node.get_logger().warn(f"not taking {topic}: {err}")
            return
        self.types[topic] = type_name
        self._found[topic] = (cls, qos)
        if self._on_topic is not None:
            self._on_topic(topic, type_name)
        if not self._lazy:
            self.take(topic, True)

    def take(self, topic: str, wanted: bool) -> None:
        """Subscribe topic ``topic`` (found), or with ``wanted`` false stop taking it."""
        subscription = self._subscriptions.get(topic)
        if wanted and subscription is None:
            cls, qos = self._found[topic]
            self._subscriptions[topic] = self._node.create_subscription(
                cls, topic, lambda data, topic=topic: self._on_message(topic, data, time.time_ns()), qos, raw=True
            )
        elif not wanted and subscription is not None:
            self._node.destroy_subscription(self._subscriptions.pop(topic))

    def drain(self) -> None:
        """Hand over the messages the subscriptions still hold: after a stop, what came before it and the executor
        had not taken yet (the stop of a graph in one process comes while its last messages wait their turn).
        The middleware keeps them until the node is destroyed, after its context shut down."""
        for topic, subscription in self._subscriptions.items():
            while True:
                with subscription.handle:
                    taken = subscription.handle.take_message(subscription.msg_type, subscription.raw)
                if taken is None:
                    break
                self._on_message(topic, taken[0], time.time_ns())

    def discover(self) -> None:
        """Find (and unless lazy subscribe) every topic in scope not found yet that has a publisher."""
        for topic, types in self._node.get_topic_names_and_types():
            if topic in self.types or topic in self._skipped or not self._in_scope(topic):
                continue
            offered = [info.qos_profile for info in self._node.get_publishers_info_by_topic(topic)]
            if offered:
                self._find(topic, types[0], adapted_qos(offered))

    def channel_info(self, topic: str) -> ChannelInfo:
        """Topic ``topic`` (taken) as its publishers offer it now: type, QoS profiles, type hash."""
        publishers = self._node.get_publishers_info_by_topic(topic)
        hashes = {str(info.topic_type_hash) for info in publishers}
        return ChannelInfo(topic, self.types[topic], qos_profiles_yaml([qos_dict(info.qos_profile) for info in publishers]),
                           hashes.pop() if len(hashes) == 1 else "")  # fmt: skip

