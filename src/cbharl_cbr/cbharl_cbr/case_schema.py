"""The checks of a case file: its YAML document into checked case records, every mistake one line.

A case file (``config/cases.yaml``; its header documents the format) is read
by :func:`cbharl_framework.inputs.read_yaml` with YAML 1.2's core schema and
lines kept, then checked against :data:`SCHEMA`, the fields of a case.
:func:`read_cases` gives the checked records, one mapping a case with exactly
:data:`SCHEMA`'s fields (positions and radii as float pairs, actions as
``int(Action)``).

Any mistake raises :class:`CaseFileError`, whose message names the file, the
case (by id, or by index when the id is missing or unusable), the field and its
line, e.g. ``cases.yaml: case 'wing_left' field actions.a[2]: unknown action
'KIK' (known: WAIT, GET_BALL, ...) (line 57)``. Every case is checked (all the
mistakes are reported together, at most :data:`MAX_ERRORS`) before any record
is returned, so a bad file never loads half-way.

Pure Python + PyYAML.
"""

from __future__ import annotations

import difflib
import math
import os
import re
from typing import Any, Callable, Iterable

from cbharl_cbr.cases import OPPONENTS, ROLE_NAMES
from cbharl_sim.config import FIELD
from cbharl_framework.inputs import YAML_1_2, InputFileError, YamlError, line_of, read_yaml
from cbharl_sim.vocabulary import Action

_ID = re.compile(r"[A-Za-z][A-Za-z0-9_]*\Z")
#: Positions must lie on the carpet (robots may stand beyond the lines).
CARPET = (FIELD.carpet_half_length, FIELD.carpet_half_width)
_WAYPOINT_TOLERANCE = 1e-6  # [m]: "the first waypoint is the ball"
#: The smallest scope radius: a centimetre is already far below the robots' noise, and
#: retrieval divides by the radius squared (a radius of 1e-200 m would overflow to inf).
MIN_SCOPE_RADIUS = 0.01  # [m]
#: The largest: the carpet's length. A case of larger radii would apply wherever its robots stand (1e308 loaded
#: silently), which no hand-written case means.
MAX_SCOPE_RADIUS = 2 * max(CARPET)  # [m]
_SHOW_WIDTH = 60  # characters of a value quoted in an error message
#: The most mistakes one load reports: a file of 64 MiB could otherwise hold millions, each a line of message.
MAX_ERRORS = 50


class CaseFileError(ValueError):
    """A case file that cannot be loaded; ``errors`` lists every mistake found (one per message line)."""

    def __init__(self, errors: Iterable[str]) -> None:
        self.errors = tuple(errors)
        super().__init__("\n".join(self.errors))


class _Bad(Exception):
    """One mistake in one field: ``field`` relative to the value being checked."""

    def __init__(self, message: str, field: str = "") -> None:
        super().__init__(message)
        self.message, self.field = message, field


class _TooMany(Exception):
    """:data:`MAX_ERRORS` mistakes are reported: the check stops."""


def _key(key: Any) -> str:
    """A mapping key of the file as it is named in a message: cut at ``_SHOW_WIDTH`` characters."""
    text = str(key)[: _SHOW_WIDTH + 1]
    return text if len(text) <= _SHOW_WIDTH else text[: _SHOW_WIDTH - 3] + "..."


class _Full(Exception):
    """The text of :func:`_show` has reached its width."""


def _show(value: Any) -> str:
    """``value`` in YAML flow style, cut at ``_SHOW_WIDTH`` characters: built only as far as it is shown."""
    if isinstance(value, str):
        text = repr(value[:_SHOW_WIDTH])
        return text if len(value) <= _SHOW_WIDTH and len(text) <= _SHOW_WIDTH else text[: _SHOW_WIDTH - 3] + "..."
    parts: list[str] = []
    size = 0

    def emit(text: str) -> None:
        nonlocal size
        parts.append(text[: _SHOW_WIDTH + 1 - size])
        size += len(parts[-1])
        if size > _SHOW_WIDTH:
            raise _Full

    def walk(item: Any) -> None:
        if isinstance(item, dict):
            emit("{")
            for i, (key, sub) in enumerate(item.items()):
                emit(", " if i else "")
                walk(key)
                emit(": ")
                walk(sub)
            emit("}")
        elif isinstance(item, list):
            emit("[")
            for i, sub in enumerate(item):
                emit(", " if i else "")
                walk(sub)
            emit("]")
        elif isinstance(item, bool):
            emit("true" if item else "false")
        elif item is None:
            emit("null")
        else:
            emit(str(item[: _SHOW_WIDTH + 1]) if isinstance(item, str) else repr(item))

    try:
        walk(value)
    except _Full:
        return "".join(parts)[: _SHOW_WIDTH - 3] + "..."
    return "".join(parts)


def _number(value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise _Bad(f"expected a number, got {_show(value)}")
    return float(value)


def _pair(value: Any, what: str) -> tuple[float, float]:
    if not isinstance(value, list):
        raise _Bad(f"expected {what}, got {_show(value)}")
    if len(value) != 2:
        raise _Bad(f"expected {what} (2 numbers), got {len(value)} number{'s' * (len(value) != 1)}: {_show(value)}")
    out = []
    for i, item in enumerate(value):
        try:
            out.append(_number(item))
        except _Bad as bad:
            raise _Bad(f"{bad.message} in {what}", f"[{i}]") from None
    return out[0], out[1]


def _position(value: Any) -> tuple[float, float]:
    x, y = _pair(value, "a position [x, y] in metres")
    if abs(x) > CARPET[0] or abs(y) > CARPET[1]:
        raise _Bad(
            f"position {_show(value)} is off the carpet (|x| <= {CARPET[0]:.1f} m, |y| <= {CARPET[1]:.1f} m)"
        )
    return x, y


def _radii(value: Any) -> tuple[float, float]:
    radii = _pair(value, "scope radii [tau_x, tau_y] in metres")
    for i, r in enumerate(radii):
        if r <= 0:
            raise _Bad(f"a scope radius must be > 0, got {r:g}", f"[{i}]")
        if not MIN_SCOPE_RADIUS <= r <= MAX_SCOPE_RADIUS:
            raise _Bad(f"a scope radius must be >= {MIN_SCOPE_RADIUS:g} m and <= {MAX_SCOPE_RADIUS:g} m (the carpet's "
                       f"length), got {r:g}", f"[{i}]")  # fmt: skip
    return radii


def _direction(value: Any) -> int:
    if isinstance(value, bool) or value not in (1, -1) or not isinstance(value, int):
        raise _Bad(f"must be 1 (attack +x) or -1 (attack -x), got {_show(value)}")
    return value


def _text(value: Any) -> str:
    if not isinstance(value, str) or not value.strip():
        raise _Bad(f"expected a non-empty text, got {_show(value)}")
    if "\n" in value.strip():
        raise _Bad("must be one line")
    return value.strip()


def _case_id(value: Any) -> str:
    if not isinstance(value, str) or not _ID.match(value):
        raise _Bad(
            f"expected an id of letters, digits and '_' starting with a letter ('@' is reserved for the "
            f"symmetric images), got {_show(value)}"
        )
    return value


def _path(value: Any) -> tuple[tuple[float, float], ...]:
    if not isinstance(value, list):
        raise _Bad(f"expected a list of waypoints [[x, y], ...], got {_show(value)}")
    if len(value) < 2:
        raise _Bad(f"needs at least 2 waypoints (the ball, then where the play moves it), got {len(value)}")
    return tuple(_item(value, i, _position) for i in range(len(value)))


def _sequence(value: Any) -> tuple[int, ...]:
    if not isinstance(value, list):
        raise _Bad(f"expected a list of action names, got {_show(value)}")

    def action(name: Any) -> int:
        if not isinstance(name, str) or name not in Action.__members__:
            raise _Bad(f"unknown action {_show(name)} (known: {', '.join(Action.__members__)})")
        return int(Action[name])

    return tuple(_item(value, i, action) for i in range(len(value)))


def _item(items: list, i: int, check: Callable[[Any], Any]) -> Any:
    try:
        return check(items[i])
    except _Bad as bad:
        raise _Bad(bad.message, f"[{i}]{bad.field}") from None


#: The fields of a case: a nested mapping's keys are exactly its sub-fields.
SCHEMA: dict[str, Any] = {
    "id": _case_id,
    "description": _text,
    "attack_direction": _direction,
    "ball": _position,
    "roles": {name: _position for name in ROLE_NAMES},
    "opponents": {name: _position for name in OPPONENTS},
    "scope": {"ball": _radii, **{name: _radii for name in OPPONENTS}},
    "ball_path": _path,
    "actions": {name: _sequence for name in ROLE_NAMES},
}


def _check_fields(value: Any, schema: dict, prefix: str, report: Callable[[str, str], None]) -> dict:
    """The checked values of a mapping against ``schema``; reports each mistake, returns the fields that passed."""
    if not isinstance(value, dict):
        report(prefix.rstrip("."), f"expected a mapping of {', '.join(schema)}, got {_show(value)}")
        return {}
    out = {}
    for key in value:
        if key not in schema:
            close = difflib.get_close_matches(str(key), list(schema), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else f" (known: {', '.join(schema)})"
            report(f"{prefix}{_key(key)}", f"unknown field {_key(key)!r}{hint}")
    for key, check in schema.items():
        if key not in value:
            report(f"{prefix}{key}", "missing")
        elif isinstance(check, dict):
            sub = _check_fields(value[key], check, f"{prefix}{key}.", report)
            if len(sub) == len(check):
                out[key] = sub
        else:
            try:
                out[key] = check(value[key])
            except _Bad as bad:
                report(f"{prefix}{key}{bad.field}", bad.message)
    return out


def _mirror_image_of_itself(case: dict) -> bool:
    """True if the y-mirror gives the same P (the roles in either order)."""
    flip = lambda p: (p[0], -p[1])  # noqa: E731
    same = lambda p, q: math.dist(p, q) <= _WAYPOINT_TOLERANCE  # noqa: E731
    if not (same(case["ball"], flip(case["ball"])) and all(same(p, flip(p)) for p in case["opponents"].values())):
        return False
    a, b = (case["roles"][name] for name in ROLE_NAMES)
    return (same(a, flip(a)) and same(b, flip(b))) or (same(a, flip(b)) and same(b, flip(a)))


def _check_case(raw: Any, report: Callable[[str, str], None]) -> dict | None:
    case = _check_fields(raw, SCHEMA, "", report)
    if len(case) != len(SCHEMA):
        return None
    if math.dist(case["ball_path"][0], case["ball"]) > _WAYPOINT_TOLERANCE:
        report("ball_path[0]", f"the first waypoint must be the ball {_show(raw['ball'])}, got {_show(raw['ball_path'][0])}")
        return None
    if not any(case["actions"].values()):
        report("actions", "both roles' action sequences are empty (one of them may be)")
        return None
    if _mirror_image_of_itself(case):
        report("roles", "the case is its own y-mirror image (ball and opponents on y = 0, roles mirror images of each "
               "other), so the symmetry expansion would hold it twice: move something off the axis")
        return None
    return case


def _read(path: str | os.PathLike) -> Any:
    """The YAML document of the case file ``path`` (YAML 1.2: ``1e308`` is a number, ``1:20`` a string), lines kept."""
    try:
        return read_yaml(path, schema=YAML_1_2, lines=True)
    except YamlError as err:
        name = os.fspath(path)
        where = f" line {err.line}, column {err.column}:" if err.line else ""
        what = {"content": "invalid YAML", "bound": "too large"}.get(err.kind, "YAML does not parse")
        context = f" ({err.context} from line {err.context_line})" if err.context and err.context_line else ""
        raise CaseFileError([f"{name}:{where} {what}: {err.problem}{context}"]) from None
    except InputFileError as err:
        raise CaseFileError([str(err)]) from None


def _parse(doc: Any, name: str) -> list[dict]:
    if not isinstance(doc, dict) or "cases" not in doc:
        raise CaseFileError([f"{name}: the top level must be a mapping with a 'cases' list, got {_show(doc)}"])
    if not isinstance(doc["cases"], list):
        got = _show(doc["cases"])
        raise CaseFileError([f"{name}: 'cases' must be a list of cases, got {got} (line {doc.lines['cases']})"])
    extra = [key for key in doc if key != "cases"]
    if extra:
        raise CaseFileError([f"{name}: unknown top-level key {_key(extra[0])!r} (line {doc.lines[extra[0]]}): "
                             "the file holds one key, 'cases'"])
    if not doc["cases"]:
        raise CaseFileError([f"{name}: 'cases' is empty: a case file needs at least one case"])

    errors: list[str] = []
    cases: list[dict] = []
    first_seen: dict[str, int] = {}
    for index, raw in enumerate(doc["cases"]):
        raw_id = raw.get("id") if isinstance(raw, dict) else None
        label = f"case {_show(raw_id)}" if isinstance(raw_id, str) and _ID.match(raw_id) else f"case at index {index}"

        def report(field: str, message: str, raw=raw, index=index, label=label) -> None:
            line = line_of(raw, field) if field else doc["cases"].lines[index]
            errors.append(f"{name}: {label} field {field or '(case)'}: {message} (line {line or doc['cases'].lines[index]})")
            if len(errors) >= MAX_ERRORS:
                raise _TooMany

        try:
            case = _check_case(raw, report)
            if case is not None and case["id"] in first_seen:
                other = first_seen[case["id"]]
                report("id", f"duplicate id (also the case at index {other}, line {doc['cases'].lines[other]})")
                continue
        except _TooMany:
            errors.append(f"{name}: stopped after {MAX_ERRORS} mistakes (case at index {index} of {len(doc['cases'])})")
            break
        if case is None:
            continue
        first_seen[case["id"]] = index
        cases.append(case)
    if errors:
        raise CaseFileError(errors)
    return cases


def read_cases(path: str | os.PathLike) -> list[dict]:
    """The checked cases of the file ``path``, in the file's order; raises :class:`CaseFileError` on any mistake."""
    return _parse(_read(path), str(path))


__all__ = ["CARPET", "MAX_ERRORS", "MAX_SCOPE_RADIUS", "MIN_SCOPE_RADIUS", "SCHEMA", "CaseFileError", "read_cases"]
