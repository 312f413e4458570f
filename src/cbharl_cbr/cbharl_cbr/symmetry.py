"""The symmetric images of a case base (paper, section 6: 136 cases, 34 hand-written).

Each case gives four: itself, :func:`mirror_y` of it, :func:`half_turn` of
it and of its mirror image, with ids ``<id>``, ``<id>@mirror_y``,
``<id>@half_turn`` and ``<id>@half_turn+mirror_y`` (:func:`expand`).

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

Pure Python + numpy.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from cbharl_cbr.cases import CaseBase, concatenate, read_only
from cbharl_sim.vocabulary import MIRRORED_ACTION

#: The transforms of the symmetry expansion, in the order their names appear in an id.
TRANSFORMS = ("half_turn", "mirror_y")
_NOTES = {"half_turn": "half-turned: attacking -x", "mirror_y": "y-mirrored: left and right swapped"}
_SIDES = {int(a): int(b) for a, b in MIRRORED_ACTION.items()}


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
    turn = lambda a: read_only(np.asarray(a, dtype=float) * sign)  # noqa: E731
    return dataclasses.replace(
        base,
        ids=tuple(ids),
        descriptions=tuple(descriptions),
        attack_direction=read_only(np.asarray(base.attack_direction, dtype=np.int64) * direction),
        ball=turn(base.ball),
        roles=turn(base.roles),
        opponents=turn(base.opponents),
        ball_path=turn(base.ball_path),
        sequences=tuple(tuple(tuple(actions.get(a, a) for a in seq) for seq in per_role) for per_role in base.sequences),
    )


def mirror_y(base: CaseBase) -> CaseBase:
    """The y-mirror image: ``(x, y) -> (x, -y)``, DODGE_LEFT <-> DODGE_RIGHT, attack direction kept."""
    return _toggle(base, "mirror_y", np.array([1.0, -1.0]), 1, _SIDES)


def half_turn(base: CaseBase) -> CaseBase:
    """The half-turned image: ``(x, y) -> (-x, -y)``, attack direction negated, actions unchanged."""
    return _toggle(base, "half_turn", np.array([-1.0, -1.0]), -1, {})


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


__all__ = ["TRANSFORMS", "expand", "half_turn", "mirror_y"]
