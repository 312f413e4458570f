"""The case base as arrays: what loading a case file produces and retrieval reads.

A case is Ros's (P, A, K) (paper, section 4; domain notes, "Cases"): P the
positions of the ball, of our two attackers by role and of the two opponents;
A one action sequence per role; K the ellipse radii (tau_x, tau_y) of the scope
around the ball and around each opponent; plus the ball path the solution moves
the ball along (for the free-path test), an id, a description and the attack
direction. Roles are ``0`` and ``1`` (named ``a`` and ``b`` in the case file,
:data:`ROLE_NAMES`); which attacker plays which role is decided at retrieval
(the cheapest assignment). :mod:`cbharl_cbr.casebase` loads the case file into
this form (checked by :mod:`cbharl_cbr.case_schema`) and adds the symmetric
images (:mod:`cbharl_cbr.symmetry`); :func:`concatenate` joins case bases.

Pure Python + numpy.
"""

from __future__ import annotations

import dataclasses
from typing import Iterable

import numpy as np

N_ROLES = 2
ROLE_NAMES = ("a", "b")  # the roles' names in the case file, by index
OPPONENTS = ("defender", "goalie")  # the order of the opponent axis (and their names in the case file)


@dataclasses.dataclass(frozen=True)
class CaseBase:
    """``N`` cases; every array's first axis is the case (arrays from :mod:`cbharl_cbr.casebase` are read-only)."""

    ids: tuple[str, ...]  # unique, e.g. "kickoff_centre" or "kickoff_centre@mirror_y"
    descriptions: tuple[str, ...]
    attack_direction: np.ndarray  # (N,) int, +1 or -1
    ball: np.ndarray  # (N, 2) P: ball position [m]
    roles: np.ndarray  # (N, 2, 2) P: position of role 0 and role 1 [m]
    opponents: np.ndarray  # (N, 2, 2) P: defender, goalie positions [m]
    ball_scope: np.ndarray  # (N, 2) K: (tau_x, tau_y) around the ball [m]
    opponent_scope: np.ndarray  # (N, 2, 2) K: (tau_x, tau_y) around the defender and the goalie [m]
    ball_path: np.ndarray  # (N, W, 2) waypoints from the ball's position on, padded with the last one
    ball_path_length: np.ndarray  # (N,) int: how many waypoints are real (>= 1; the first is the ball)
    sequences: tuple[tuple[tuple[int, ...], tuple[int, ...]], ...]  # A: per case, per role, action ids (int(Action))

    def __len__(self) -> int:
        return len(self.ids)

    def index(self, case_id: str) -> int:
        return self.ids.index(case_id)


def read_only(array: np.ndarray) -> np.ndarray:
    """``array``, made read-only in place: a loaded case base is shared by every retrieval and must not change."""
    array.flags.writeable = False
    return array


def concatenate(bases: Iterable[CaseBase]) -> CaseBase:
    """One case base holding the cases of ``bases`` in order (ball paths padded to the longest)."""
    bases = list(bases)
    width = max(b.ball_path.shape[1] for b in bases)

    def pad(b: CaseBase) -> np.ndarray:
        last = b.ball_path[:, -1:, :]
        return np.concatenate([b.ball_path, np.repeat(last, width - b.ball_path.shape[1], axis=1)], axis=1)

    stack = lambda name: read_only(np.concatenate([np.asarray(getattr(b, name)) for b in bases]))  # noqa: E731
    return CaseBase(
        ids=sum((b.ids for b in bases), ()),
        descriptions=sum((b.descriptions for b in bases), ()),
        attack_direction=stack("attack_direction"),
        ball=stack("ball"),
        roles=stack("roles"),
        opponents=stack("opponents"),
        ball_scope=stack("ball_scope"),
        opponent_scope=stack("opponent_scope"),
        ball_path=read_only(np.concatenate([pad(b) for b in bases])),
        ball_path_length=stack("ball_path_length"),
        sequences=sum((b.sequences for b in bases), ()),
    )
