"""The case file: loading and checking the hand-written cases, and their symmetric images.

``config/cases.yaml`` holds the 34 hand-written cases, all attacking +x; its
header documents the format (metres, field frame, x towards the attacked goal).
:func:`load_case_file` reads and checks such a file into a
:class:`~cbharl_cbr.cases.CaseBase`; :func:`expand` adds the symmetric images
(paper, section 6: 136 cases, 34 hand-written); :func:`load_case_base` does both,
by default on :func:`default_case_file`.

Symmetry expansion
    Each case gives four: itself, :func:`mirror_y` of it, :func:`half_turn` of
    it and of its mirror image, with ids ``<id>``, ``<id>@mirror_y``,
    ``<id>@half_turn`` and ``<id>@half_turn+mirror_y``.

    * ``mirror_y``: ``(x, y) -> (x, -y)``; DODGE_LEFT <-> DODGE_RIGHT
      (:data:`~cbharl_sim.vocabulary.MIRRORED_ACTION`); the attack direction
      is kept.
    * ``half_turn``: ``(x, y) -> (-x, -y)``; the attack direction is negated;
      actions are unchanged, since left and right are relative to the direction
      of attack (the simulator's rules are symmetric under the half-turn).

    The half-turned cases are the attack -x cases that the domain notes call
    "the x-mirror with the goals swapped": a half-turn composed with the
    y-mirror is exactly the x-mirror ``(x, y) -> (-x, y)`` (with sides swapped,
    as under any mirror), so the set of 136 is the same either way. Each
    transform is its own inverse (applied twice it gives back the same case
    base, ids and descriptions included) and the two commute. Scopes are radii
    and do not change.

Checking
    Any mistake in a file raises :class:`CaseFileError`, whose message names the
    file, the case (by id, or by index when the id is missing or unusable), the
    field and its line, e.g. ``cases.yaml: case 'wing_left' field actions.a[2]:
    unknown action 'KIK' (known: WAIT, GET_BALL, ...) (line 57)``. Every case is
    checked (all the mistakes are reported together) before any array is built,
    so a bad file never loads half-way.

Pure Python + numpy + PyYAML (``ament_index_python``, when importable, only to
find the installed file).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import os
import pathlib
import re
from typing import Any, Callable, Iterable

import numpy as np

from cbharl_cbr.cases import OPPONENTS, ROLE_NAMES, CaseBase
from cbharl_sim.config import FIELD
from cbharl_framework.inputs import YAML_1_2, InputFileError, LinedDict, LinedList, YamlError, read_yaml
from cbharl_sim.vocabulary import MIRRORED_ACTION, Action

PACKAGE = "cbharl_cbr"
CASE_FILE_NAME = "cases.yaml"
#: The wrong case base of the paper's section 5 claim, derived from cases.yaml by tools/make_wrong_cases.py.
WRONG_CASE_FILE_NAME = "cases-wrong.yaml"

#: The transforms of the symmetry expansion, in the order their names appear in an id.
TRANSFORMS = ("half_turn", "mirror_y")
_NOTES = {"half_turn": "half-turned: attacking -x", "mirror_y": "y-mirrored: left and right swapped"}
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


# ------------------------------------------------------------------ locating
def default_case_file(name: str = CASE_FILE_NAME) -> pathlib.Path:
    """The shipped case file ``name`` (``cases.yaml``): in the package's source tree, else in its installed share directory.

    The source tree is found from this module's real path (colcon's
    ``--symlink-install`` links the build's package directory to the source);
    the share directory through ``ament_index_python``, if importable.
    Raises ``FileNotFoundError`` naming the places looked at.
    """
    package_dir = pathlib.Path(__file__).resolve().parent.parent
    source = package_dir / "config" / name
    if source.is_file() and (package_dir / "package.xml").is_file():
        return source
    looked = [str(source)]
    try:
        from ament_index_python.packages import get_package_share_directory
    except ImportError:
        looked.append("the installed share directory (ament_index_python is not importable)")
    else:
        try:
            share = pathlib.Path(get_package_share_directory(PACKAGE)) / "config" / name
        except (LookupError, ValueError) as exc:  # PackageNotFoundError is a KeyError
            looked.append(f"the installed share directory ({exc})")
        else:
            if share.is_file():
                return share
            looked.append(str(share))
    raise FileNotFoundError(f"the case file {name} was not found; looked in: {'; '.join(looked)}")


# ------------------------------------------------------------------ checking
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


def _line_of(doc: Any, field: str) -> int:
    """The line of ``field`` (``a.b[2]``) inside ``doc``, as deep as it can be followed."""
    line = getattr(doc, "line", 0)
    for part in re.findall(r"[^.\[\]]+|\[\d+\]", field):
        if isinstance(doc, LinedDict) and part in doc:
            line, doc = doc.lines[part], doc[part]
        elif isinstance(doc, LinedList) and part.startswith("[") and int(part[1:-1]) < len(doc):
            line, doc = doc.lines[int(part[1:-1])], doc[int(part[1:-1])]
        else:
            break
    return line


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
            line = _line_of(raw, field) if field else doc["cases"].lines[index]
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


# ------------------------------------------------------------------ building
def _readonly(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False
    return array


def _build(cases: list[dict]) -> CaseBase:
    width = max(len(c["ball_path"]) for c in cases)
    padded = [list(c["ball_path"]) + [c["ball_path"][-1]] * (width - len(c["ball_path"])) for c in cases]
    paths = np.array(padded, dtype=float)
    return CaseBase(
        ids=tuple(c["id"] for c in cases),
        descriptions=tuple(c["description"] for c in cases),
        attack_direction=_readonly(np.array([c["attack_direction"] for c in cases], dtype=np.int64)),
        ball=_readonly(np.array([c["ball"] for c in cases], dtype=float)),
        roles=_readonly(np.array([[c["roles"][r] for r in ROLE_NAMES] for c in cases], dtype=float)),
        opponents=_readonly(np.array([[c["opponents"][o] for o in OPPONENTS] for c in cases], dtype=float)),
        ball_scope=_readonly(np.array([c["scope"]["ball"] for c in cases], dtype=float)),
        opponent_scope=_readonly(np.array([[c["scope"][o] for o in OPPONENTS] for c in cases], dtype=float)),
        ball_path=_readonly(paths),
        ball_path_length=_readonly(np.array([len(c["ball_path"]) for c in cases], dtype=np.int64)),
        sequences=tuple(tuple(c["actions"][r] for r in ROLE_NAMES) for c in cases),
    )


def load_case_file(path: str | os.PathLike) -> CaseBase:
    """The cases of one file, as written (no symmetric images); raises :class:`CaseFileError` on any mistake."""
    return _build(_parse(_read(path), str(path)))


# ---------------------------------------------------------------- symmetries
def _split_id(case_id: str) -> tuple[str, frozenset[str]]:
    base, _, suffix = case_id.partition("@")
    return base, frozenset(suffix.split("+")) if suffix else frozenset()


def _join_id(base: str, transforms: frozenset[str]) -> str:
    return base + ("@" + "+".join(t for t in TRANSFORMS if t in transforms) if transforms else "")


def _note(transforms: frozenset[str]) -> str:
    return f" [{'; '.join(_NOTES[t] for t in TRANSFORMS if t in transforms)}]" if transforms else ""


def _toggle(base: CaseBase, transform: str, sign: np.ndarray, direction: int, actions: dict[int, int]) -> CaseBase:
    """``base`` with every position multiplied by ``sign`` (x, y), the attack direction by ``direction``,
    every action mapped through ``actions``, and ``transform`` toggled in the ids and descriptions."""
    ids, descriptions = [], []
    for case_id, description in zip(base.ids, base.descriptions):
        name, done = _split_id(case_id)
        if _note(done) and description.endswith(_note(done)):
            description = description[: -len(_note(done))]
        ids.append(_join_id(name, done ^ {transform}))
        descriptions.append(description + _note(done ^ {transform}))
    turn = lambda a: _readonly(np.asarray(a, dtype=float) * sign)  # noqa: E731
    return dataclasses.replace(
        base,
        ids=tuple(ids),
        descriptions=tuple(descriptions),
        attack_direction=_readonly(np.asarray(base.attack_direction, dtype=np.int64) * direction),
        ball=turn(base.ball),
        roles=turn(base.roles),
        opponents=turn(base.opponents),
        ball_path=turn(base.ball_path),
        sequences=tuple(tuple(tuple(actions.get(a, a) for a in seq) for seq in per_role) for per_role in base.sequences),
    )


_SIDES = {int(a): int(b) for a, b in MIRRORED_ACTION.items()}


def mirror_y(base: CaseBase) -> CaseBase:
    """The y-mirror image: ``(x, y) -> (x, -y)``, DODGE_LEFT <-> DODGE_RIGHT, attack direction kept."""
    return _toggle(base, "mirror_y", np.array([1.0, -1.0]), 1, _SIDES)


def half_turn(base: CaseBase) -> CaseBase:
    """The half-turned image: ``(x, y) -> (-x, -y)``, attack direction negated, actions unchanged."""
    return _toggle(base, "half_turn", np.array([-1.0, -1.0]), -1, {})


def concatenate(bases: Iterable[CaseBase]) -> CaseBase:
    """One case base holding the cases of ``bases`` in order (ball paths padded to the longest)."""
    bases = list(bases)
    width = max(b.ball_path.shape[1] for b in bases)

    def pad(b: CaseBase) -> np.ndarray:
        last = b.ball_path[:, -1:, :]
        return np.concatenate([b.ball_path, np.repeat(last, width - b.ball_path.shape[1], axis=1)], axis=1)

    stack = lambda name: _readonly(np.concatenate([np.asarray(getattr(b, name)) for b in bases]))  # noqa: E731
    return CaseBase(
        ids=sum((b.ids for b in bases), ()),
        descriptions=sum((b.descriptions for b in bases), ()),
        attack_direction=stack("attack_direction"),
        ball=stack("ball"),
        roles=stack("roles"),
        opponents=stack("opponents"),
        ball_scope=stack("ball_scope"),
        opponent_scope=stack("opponent_scope"),
        ball_path=_readonly(np.concatenate([pad(b) for b in bases])),
        ball_path_length=stack("ball_path_length"),
        sequences=sum((b.sequences for b in bases), ()),
    )


def expand(base: CaseBase) -> CaseBase:
    """Every case and its images: ``base``, ``mirror_y(base)``, ``half_turn(base)``, ``half_turn(mirror_y(base))``.

    For the 34 hand-written cases (attack +x) these are the 68 attack +x cases
    followed by the 68 attack -x ones. Raises ``ValueError`` if two results
    share an id (``base`` already held images).
    """
    mirrored = mirror_y(base)
    out = concatenate([base, mirrored, half_turn(base), half_turn(mirrored)])
    if len(set(out.ids)) != len(out.ids):
        raise ValueError("expand: the expansion repeats an id; expand the hand-written cases only, once")
    return out


def load_case_base(path: str | os.PathLike | None = None) -> CaseBase:
    """The case base retrieval uses: the file's cases (default :func:`default_case_file`) and their images."""
    return expand(load_case_file(default_case_file() if path is None else path))


__all__ = [
    "CASE_FILE_NAME",
    "CARPET",
    "CaseFileError",
    "SCHEMA",
    "TRANSFORMS",
    "concatenate",
    "default_case_file",
    "expand",
    "half_turn",
    "load_case_base",
    "load_case_file",
    "mirror_y",
]
