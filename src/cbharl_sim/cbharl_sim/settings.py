"""Declaring settings once: a dataclass field carries its description and range.

Each component's tunables live in one frozen dataclass whose fields are declared
with :func:`setting`. The experiment engine reads the dataclass directly; the ROS
nodes turn the same fields into parameters with descriptors (``cbharl_*.ros``)
through :func:`describe`, so a range is written exactly once.

Pure Python: no rclpy.
"""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Any, Iterable, Mapping


class SettingError(ValueError):
    """A setting has a value outside what it allows. The message names both."""


def setting(
    default: Any,
    description: str,
    *,
    low: float | None = None,
    high: float | None = None,
    choices: Iterable[Any] | None = None,
    read_only: bool = False,
) -> Any:
    """A dataclass field with a description and an allowed range or set of choices.

    ``low``/``high`` are inclusive bounds for numbers; ``choices`` lists allowed
    values (strings). ``read_only`` marks settings a running node cannot change.
    """
    meta = {
        "description": description,
        "low": low,
        "high": high,
        "choices": tuple(choices) if choices is not None else None,
        "read_only": read_only,
    }
    return dataclasses.field(default=default, metadata=meta)


@dataclasses.dataclass(frozen=True)
class SettingSpec:
    """What :func:`describe` tells about one field."""

    name: str
    default: Any
    type: type
    description: str
    low: float | None
    high: float | None
    choices: tuple[Any, ...] | None
    read_only: bool

    def allowed(self) -> str:
        """The allowed values, for error messages and descriptors."""
        if self.choices is not None:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if self.type is bool:
            return "true or false"
        number = "{:d}" if self.type is int else "{:g}"
        parts = []
        if self.low is not None:
            parts.append(">= " + number.format(self.low))
        if self.high is not None:
            parts.append("<= " + number.format(self.high))
        kind = "an integer" if self.type is int else "a number" if self.type is float else "a string"
        return kind + (" " + " and ".join(parts) if parts else "")

    def check(self, value: Any, where: str = "") -> Any:
        """Return ``value`` converted to the field's type, or raise :class:`SettingError`."""
        prefix = f"{where}{self.name}" if where else self.name
        bad = SettingError(f"{prefix} = {value!r} is not allowed: expected {self.allowed()}")
        if self.type is bool:
            if not isinstance(value, bool):
                raise bad
            return value
        if self.type is int:
            if isinstance(value, bool) or not isinstance(value, int):
                raise bad
        elif self.type is float:
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise bad
            value = float(value)
        elif self.type is str:
            if not isinstance(value, str):
                raise bad
        if self.choices is not None and value not in self.choices:
            raise bad
        if self.low is not None and value < self.low:
            raise bad
        if self.high is not None and value > self.high:
            raise bad
        return value


_TYPES = {"bool": bool, "int": int, "float": float, "str": str}


def describe(cls_or_obj: Any) -> list[SettingSpec]:
    """The specs of every field of a settings dataclass (class or instance)."""
    cls = cls_or_obj if isinstance(cls_or_obj, type) else type(cls_or_obj)
    specs = []
    for f in dataclasses.fields(cls):
        ftype = f.type if isinstance(f.type, type) else _TYPES[str(f.type)]
        meta = f.metadata
        specs.append(
            SettingSpec(
                name=f.name,
                default=f.default,
                type=ftype,
                description=meta.get("description", ""),
                low=meta.get("low"),
                high=meta.get("high"),
                choices=meta.get("choices"),
                read_only=meta.get("read_only", False),
            )
        )
    return specs


def validate(obj: Any, where: str = "") -> None:
    """Raise :class:`SettingError` naming the first field of ``obj`` out of range."""
    for spec in describe(obj):
        spec.check(getattr(obj, spec.name), where)


def build(cls: type, values: Mapping[str, Any], where: str = "") -> Any:
    """An instance of ``cls`` from ``values`` (defaults for the rest), every value checked."""
    specs = {s.name: s for s in describe(cls)}
    unknown = sorted(set(values) - set(specs))
    if unknown:
        raise SettingError(f"{where}{unknown[0]} is not a setting of {cls.__name__}; known: {', '.join(specs)}")
    return cls(**{name: specs[name].check(v, where) for name, v in values.items()})


def params_yaml(node_name: str, classes: Iterable[type], header: str = "") -> str:
    """A ROS params file for node ``node_name`` in any namespace holding every setting of ``classes`` at its default.

    Each value carries its description and allowed range as a comment, so the file
    documents the node; ``tools/gen_params_yaml.py`` writes the shipped files from
    this and a test keeps them current.
    """
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    lines += [f"/**/{node_name}:", "  ros__parameters:"]
    for cls in classes:
        lines.append(f"    # --- {cls.__name__} ---")
        for spec in describe(cls):
            value = spec.default
            text = ("true" if value else "false") if spec.type is bool else json.dumps(value) if spec.type is str else repr(value)
            lines.append(f"    {spec.name}: {text}  # {spec.description}; {spec.allowed()}")
    return "\n".join(lines) + "\n"
