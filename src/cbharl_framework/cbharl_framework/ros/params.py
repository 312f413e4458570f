"""Settings dataclasses as ROS parameters, with their descriptions and ranges.

:class:`ParameterBinding` declares every field of a settings dataclass
(:mod:`cbharl_framework.settings`) as a parameter whose descriptor carries the field's
description, range and read-only flag, checks start-up overrides and runtime
changes with the field's own check, and keeps an instance of the dataclass
current. A rejected runtime change leaves the node running with its old value.
"""

from __future__ import annotations

import dataclasses
import sys
from typing import Any, Callable, Generic, NoReturn, TypeVar

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter

from cbharl_framework.settings import SettingError, SettingSpec, describe

T = TypeVar("T")


def descriptor(spec: SettingSpec) -> ParameterDescriptor:
    """The ROS descriptor of one setting (what ``ros2 param describe`` shows)."""
    desc = ParameterDescriptor(
        description=spec.description,
        read_only=spec.read_only,
        additional_constraints=f"{spec.allowed()}",
    )
    if spec.choices is None and spec.type is float and spec.low is not None and spec.high is not None:
        desc.floating_point_range = [FloatingPointRange(from_value=float(spec.low), to_value=float(spec.high), step=0.0)]
    if spec.choices is None and spec.type is int and spec.low is not None and spec.high is not None:
        desc.integer_range = [IntegerRange(from_value=int(spec.low), to_value=int(spec.high), step=1)]
    return desc


class ParameterBinding(Generic[T]):
    """Declare the fields of settings class ``cls`` on ``node`` and keep ``value`` current.

    ``on_change(new_value)`` is called after an accepted runtime change. A bad
    start-up value raises :class:`SettingError` naming the parameter, its value
    and what is allowed.
    """

    def __init__(self, node: Node, cls: type[T], on_change: Callable[[T], None] | None = None) -> None:
        self._node = node
        self._specs = {spec.name: spec for spec in describe(cls)}
        self._on_change = on_change
        node.add_on_set_parameters_callback(self._check)
        values: dict[str, Any] = {}
        for spec in self._specs.values():
            try:
                param = node.declare_parameter(spec.name, spec.default, descriptor(spec))
            except (InvalidParameterTypeException, InvalidParameterValueException) as err:
                raise self._start_up_error(spec, err) from None
            values[spec.name] = param.value
        self.value: T = cls(**values)
        node.add_post_set_parameters_callback(self._apply)

    def _start_up_error(self, spec: SettingSpec, err: Exception) -> SettingError:
        """One line naming the parameter, its value and what is allowed (rclpy's own text is longer)."""
        override = self._node._parameter_overrides.get(spec.name)  # what the user passed
        if override is None:
            return SettingError(f"parameter {spec.name}: {err}")
        value = override.value
        if isinstance(err, InvalidParameterTypeException):
            hint = f" (write {float(value)} for a number)" if spec.type is float and isinstance(value, int) else ""
            return SettingError(f"{spec.name} = {value!r} is not allowed: expected {spec.allowed()}{hint}")
        try:
            spec.check(value)
        except SettingError as setting_err:
            return setting_err
        return SettingError(f"parameter {spec.name}: {err}")

    def _check(self, params: list[Parameter]) -> SetParametersResult:
        for param in params:
            spec = self._specs.get(param.name)
            if spec is None:
                continue
            try:
                spec.check(param.value)
            except SettingError as err:
                return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _apply(self, params: list[Parameter]) -> None:
        changed = {p.name: p.value for p in params if p.name in self._specs}
        if not changed or not hasattr(self, "value"):
            return  # declarations, or another binding's parameters
        self.value = dataclasses.replace(self.value, **changed)
        if self._on_change is not None:
            self._on_change(self.value)


def exit_on_setting_error(program: str, err: object) -> NoReturn:
    """Stop a node whose start-up parameters (or its start-up input, e.g. a case file) are bad.

    One line on stderr, exit code 2.
    """
    print(f"{program}: {err}", file=sys.stderr)
    raise SystemExit(2)
