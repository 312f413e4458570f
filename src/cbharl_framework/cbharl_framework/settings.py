"""Declaring settings once: a dataclass field carries its description and range.

Each component's tunables live in one frozen dataclass whose fields are declared
with :func:`setting`. The experiment engine reads the dataclass directly; the ROS
nodes turn the same fields into parameters with descriptors (``cbharl_*.ros``)
through :func:`describe`, so a range is written exactly once; the command lines
(``cbharl-experiment``, ``cbharl-launch``) make their options from the same fields
with :func:`add_options`, and :func:`setting_of` lets one dataclass take a field of
another as it is (a launcher option that sets a node's setting).

Besides ``bool``, ``int``, ``float`` and ``str``, a field may be ``tuple[str, ...]``
(a repeatable option) or ``<type> | None`` (unset by default: the user of the
dataclass decides what unset means).

Pure Python: no rclpy.
"""

from __future__ import annotations

import argparse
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
    optional: bool = False  # None is allowed too (unset)

    def allowed(self) -> str:
        """The allowed values, for error messages and descriptors."""
        if self.choices is not None:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if self.type is bool:
            return "true or false"
        if self.type is tuple:
            return "a list of strings"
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
        if value is None and self.optional:
            return None
        if self.type is tuple:
            if not isinstance(value, (tuple, list)) or not all(isinstance(item, str) for item in value):
                raise bad
            return tuple(value)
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


_TYPES = {"bool": bool, "int": int, "float": float, "str": str, "tuple[str, ...]": tuple}


def describe(cls_or_obj: Any) -> list[SettingSpec]:
    """The specs of every field of a settings dataclass (class or instance)."""
    cls = cls_or_obj if isinstance(cls_or_obj, type) else type(cls_or_obj)
    specs = []
    for f in dataclasses.fields(cls):
        name = f.type.__name__ if isinstance(f.type, type) else str(f.type)
        optional = name.endswith(" | None")
        ftype = _TYPES[name.removesuffix(" | None")]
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
                optional=optional,
            )
        )
    return specs


def setting_of(cls: type, name: str, **changes: Any) -> Any:
    """A field declared as setting ``name`` of ``cls`` is (its default, description, range), with ``changes``.

    For a dataclass whose field sets another's (a launcher option that sets a node's
    setting): the range and default are written once, in ``cls``.
    """
    spec = next(spec for spec in describe(cls) if spec.name == name)
    values = {"default": spec.default, "description": spec.description, "low": spec.low, "high": spec.high,
              "choices": spec.choices, "read_only": spec.read_only} | changes  # fmt: skip
    return setting(values.pop("default"), values.pop("description"), **values)


def option_name(spec: SettingSpec) -> str:
    """The command-line option of a setting: ``checkpoint_every`` -> ``--checkpoint-every``."""
    return "--" + spec.name.replace("_", "-")


def _option_type(spec: SettingSpec):
    """argparse ``type=`` of one setting: the text converted and checked, else one line with the value and what is allowed."""
    kind = str if spec.type is tuple else spec.type

    def convert(text: str) -> Any:
        try:
            value = kind(text)
            return value if spec.type is tuple else spec.check(value)
        except (ValueError, SettingError):
            raise argparse.ArgumentTypeError(f"{text} is not allowed: expected {spec.allowed()}") from None

    convert.__name__ = kind.__name__
    return convert


def add_options(parser: Any, cls: type, *, unset: bool = False, label: str = "default") -> dict[str, argparse.Action]:
    """Add an option to ``parser`` (or an argument group) for every setting of ``cls``.

    ``--name-with-dashes``, dest the field's name; its help is the description, the
    allowed values and ``(label: default)``; a value is converted and checked as it is
    parsed (argparse then stops with one line naming the option, the value and what
    is allowed). A ``bool`` setting (default false) is a flag, a ``tuple[str, ...]`` one
    is repeatable. ``unset``: every option defaults to None (for callers that merge
    the given options over other values), else to the field's default. Returns the options by field name.
    """
    actions = {}
    for spec in describe(cls):
        default = None if unset else list(spec.default) if spec.type is tuple else spec.default
        shown = "" if spec.default in (None, "") or spec.type is tuple else f" ({label}: {spec.default})"
        if spec.type is bool:
            if spec.default is not False:
                raise TypeError(f"{cls.__name__}.{spec.name}: a flag must default to false")
            actions[spec.name] = parser.add_argument(option_name(spec), dest=spec.name, action="store_true", default=default,
                                                     help=spec.description.replace("%", "%%"))  # fmt: skip
            continue
        metavar = "{" + ",".join(str(c) for c in spec.choices) + "}" if spec.choices else spec.name.upper()
        actions[spec.name] = parser.add_argument(
            option_name(spec), dest=spec.name, type=_option_type(spec), default=default, metavar=metavar,
            action="append" if spec.type is tuple else "store",
            help=(f"{spec.description}; {spec.allowed()}{shown}" if spec.type is not tuple else spec.description).replace("%", "%%"),
        )  # fmt: skip
    return actions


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
