"""cbharl-inspect: look at the running graph without the ``ros2`` CLI (not installable from PyPI).

A small helper over rclpy's graph API, not a ros2cli clone::

    cbharl-inspect list                          topics with types, nodes, services with types
    cbharl-inspect echo /field_state -n 1        print messages as YAML (type taken from the graph)
    cbharl-inspect hz /field_state --window 5    measure the publishing rate
    cbharl-inspect call /simulator/reset_trial cbharl_msgs/srv/ResetTrial '{use_seed: true, seed: 3}'

On a machine with a system ROS 2 install, ``ros2 topic ...`` works against the same graph.
"""

from __future__ import annotations

import argparse
import array
import importlib
import os
import statistics
import sys
import time
from typing import Any

import numpy
import rclpy
import yaml
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosidl_parser.definition import FLOATING_POINT_TYPES, AbstractNestedType, BasicType, NamespacedType

from cbharl_framework import ros_env
from cbharl_framework.inputs import InputFileError, parse_yaml


class InspectError(Exception):
    """A request that cannot be served; the message is printed as is."""


def import_type(type_name: str) -> type:
    """The Python class of ``pkg/msg/Name`` or ``pkg/srv/Name``."""
    parts = type_name.split("/")
    if len(parts) != 3 or parts[1] not in ("msg", "srv"):
        raise InspectError(f"'{type_name}' is not a type name like cbharl_msgs/msg/FieldState")
    try:
        return getattr(importlib.import_module(f"{parts[0]}.{parts[1]}"), parts[2])
    except (ImportError, AttributeError) as error:
        raise InspectError(f"cannot import {type_name}: {error}") from None


def message_to_data(value: Any) -> Any:
    """A message (or field value) as plain Python data for YAML, fields in declaration order.

    (rosidl_runtime_py, which has message_to_yaml, is not among the PyPI wheels.)
    """
    if hasattr(value, "get_fields_and_field_types"):
        return {name: message_to_data(getattr(value, name)) for name in value.get_fields_and_field_types()}
    if isinstance(value, (list, tuple)):
        return [message_to_data(item) for item in value]
    if isinstance(value, (array.array, numpy.ndarray)):  # numeric sequences and fixed arrays
        return value.tolist()
    if isinstance(value, bytes):
        return list(value)
    return value


def to_yaml(message: Any) -> str:
    return yaml.safe_dump(message_to_data(message), sort_keys=False, default_flow_style=False)


def _class_of(slot: NamespacedType) -> type:
    return import_type("/".join([*slot.namespaces, slot.name]))


def build_message(message_type: type, values: Any) -> Any:
    """A ``message_type`` with fields from a mapping (nested mappings and lists for nested messages)."""
    if not isinstance(values, dict):
        raise InspectError(f"{message_type.__name__} needs a mapping of fields, got {values!r}")
    # check_fields: the generated setters assert types and ranges; unchecked, a wrong
    # type would abort the process in the C conversion when the message is sent.
    message = message_type(check_fields=True)
    slots = dict(zip(message.get_fields_and_field_types(), message_type.SLOT_TYPES))
    for name, value in values.items():
        if name not in slots:
            raise InspectError(f"{message_type.__name__} has no field '{name}'; fields: {', '.join(slots)}")
        slot = slots[name]
        if isinstance(slot, NamespacedType):
            value = build_message(_class_of(slot), value)
        elif isinstance(slot, AbstractNestedType) and isinstance(slot.value_type, NamespacedType):
            if not isinstance(value, list):
                raise InspectError(f"field '{name}' of {message_type.__name__} needs a list, got {value!r}")
            value = [build_message(_class_of(slot.value_type), item) for item in value]
        elif isinstance(slot, BasicType) and slot.typename in FLOATING_POINT_TYPES and type(value) is int:
            value = float(value)  # YAML reads `x: 1` as an int; a float field takes it as 1.0
        try:
            setattr(message, name, value)
        except (AssertionError, TypeError, ValueError) as error:
            raise InspectError(f"field '{name}' of {message_type.__name__}: bad value {value!r} ({error})") from None
    return message


def _wait_for_topic_type(node: Node, topic: str, timeout: float) -> str:
    deadline = time.monotonic() + timeout
    while True:
        types = dict(node.get_topic_names_and_types()).get(topic)
        if types:
            if len(types) > 1:
                raise InspectError(f"{topic} has several types: {', '.join(types)}")
            return types[0]
        if time.monotonic() > deadline:
            raise InspectError(f"no publisher of {topic} found within {timeout:g} s")
        rclpy.spin_once(node, timeout_sec=0.05)


def _qos_for_publishers(node: Node, topic: str, depth: int) -> QoSProfile:
    """A profile that matches every current publisher: best effort or transient local only if they all are."""
    infos = node.get_publishers_info_by_topic(topic)
    reliable = all(info.qos_profile.reliability == ReliabilityPolicy.RELIABLE for info in infos)
    latched = bool(infos) and all(info.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for info in infos)
    return QoSProfile(
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def _spin_until(node: Node, done, deadline: float | None) -> bool:
    """Spin until ``done()``; False if ``deadline`` (monotonic) passed first."""
    while not done():
        if deadline is not None and time.monotonic() > deadline:
            return False
        rclpy.spin_once(node, timeout_sec=0.05)
    return True


def cmd_list(node: Node, args: argparse.Namespace) -> int:
    # Discovery is asynchronous: give the other participants time to announce themselves.
    end = time.monotonic() + args.wait
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    own = node.get_fully_qualified_name()
    print("topics:")
    for name, types in sorted(node.get_topic_names_and_types()):
        print(f"  {name} [{', '.join(types)}]")
    print("nodes:")
    for name, namespace in sorted(node.get_node_names_and_namespaces(), key=lambda n: (n[1], n[0])):
        full = namespace.rstrip("/") + "/" + name
        if full != own:
            print(f"  {full}")
    print("services:")
    for name, types in sorted(node.get_service_names_and_types()):
        if not name.startswith(own + "/"):
            print(f"  {name} [{', '.join(types)}]")
    return 0


def cmd_echo(node: Node, args: argparse.Namespace) -> int:
    type_name = _wait_for_topic_type(node, args.topic, args.timeout)
    received = []

    def on_message(message: Any) -> None:
        if args.count and len(received) >= args.count:
            return
        received.append(message)
        print(("---\n" if len(received) > 1 else "") + to_yaml(message), end="", flush=True)

    qos = _qos_for_publishers(node, args.topic, depth=max(10, args.count))
    node.create_subscription(import_type(type_name), args.topic, on_message, qos)
    # Without -n: stream until interrupted.
    deadline = time.monotonic() + args.timeout if args.count else None
    if not _spin_until(node, lambda: args.count and len(received) >= args.count, deadline):
        raise InspectError(f"received {len(received)} of {args.count} messages on {args.topic} in {args.timeout:g} s")
    return 0


def cmd_hz(node: Node, args: argparse.Namespace) -> int:
    type_name = _wait_for_topic_type(node, args.topic, args.timeout)
    stamps: list[float] = []
    qos = _qos_for_publishers(node, args.topic, depth=100)
    node.create_subscription(import_type(type_name), args.topic, lambda _: stamps.append(time.monotonic()), qos)
    _spin_until(node, lambda: False, time.monotonic() + args.window)
    if len(stamps) < 2:
        raise InspectError(f"{len(stamps)} message(s) on {args.topic} in {args.window:g} s: no rate to measure")
    gaps = [b - a for a, b in zip(stamps, stamps[1:])]
    rate = len(gaps) / (stamps[-1] - stamps[0])
    print(
        f"{args.topic}: average rate {rate:.3f} Hz over {len(stamps)} messages in {args.window:g} s\n"
        f"  interval min {min(gaps):.4f} s, max {max(gaps):.4f} s, std dev {statistics.pstdev(gaps):.4f} s"
    )
    return 0


def cmd_call(node: Node, args: argparse.Namespace) -> int:
    service_type = import_type(args.type)
    if not hasattr(service_type, "Request"):
        raise InspectError(f"{args.type} is not a service type")
    try:
        values = parse_yaml(args.values, "request") or {}
    except InputFileError as error:
        raise InspectError(str(error)) from None
    request = build_message(service_type.Request, values)
    client = node.create_client(service_type, args.service)
    if not client.wait_for_service(timeout_sec=args.timeout):
        raise InspectError(f"service {args.service} not available within {args.timeout:g} s")
    future = client.call_async(request)
    rclpy.spin_until_future_complete(node, future, timeout_sec=args.timeout)
    if not future.done():
        raise InspectError(f"no response from {args.service} within {args.timeout:g} s")
    print(to_yaml(future.result()), end="")
    return 0


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="cbharl-inspect", description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)

    listing = commands.add_parser("list", help="topics with types, nodes, services with types")
    listing.add_argument("--wait", type=float, default=1.0, help="seconds to wait for discovery (default 1)")
    listing.set_defaults(func=cmd_list)

    echo = commands.add_parser("echo", help="print messages of a topic as YAML")
    echo.add_argument("topic")
    echo.add_argument("-n", "--count", type=int, default=0, help="stop after N messages (default: until Ctrl-C)")
    echo.add_argument("--timeout", type=float, default=10.0, help="seconds to wait for the topic and the N messages")
    echo.set_defaults(func=cmd_echo)

    hz = commands.add_parser("hz", help="measure the rate of a topic")
    hz.add_argument("topic")
    hz.add_argument("--window", type=float, default=5.0, help="seconds to measure over (default 5)")
    hz.add_argument("--timeout", type=float, default=10.0, help="seconds to wait for the topic to appear")
    hz.set_defaults(func=cmd_hz)

    call = commands.add_parser("call", help="call a service with a YAML request")
    call.add_argument("service")
    call.add_argument("type", help="service type, for example cbharl_msgs/srv/ResetTrial")
    call.add_argument("values", nargs="?", default="{}", help="request fields as YAML (default: {})")
    call.add_argument("--timeout", type=float, default=10.0, help="seconds to wait for the service and its answer")
    call.set_defaults(func=cmd_call)
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    ros_env.apply_defaults(os.environ)
    rclpy.init()
    node = None
    status = 1
    try:
        # Hidden name (leading '_'), no rosout and no parameter services: it should not clutter what it lists.
        node = rclpy.create_node(f"_cbharl_inspect_{os.getpid()}", enable_rosout=False, start_parameter_services=False)
        status = args.func(node, args)
    except InspectError as error:
        print(f"cbharl-inspect: {error}", file=sys.stderr)
    except (KeyboardInterrupt, ExternalShutdownException):
        status = 0
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return status


if __name__ == "__main__":
    sys.exit(main())
