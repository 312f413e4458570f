"""Case retrieval: similarity, adaptation cost and applicability of every case.

Ros's retrieval (paper, section 4; domain notes, "Cases"), for ``B`` fields
against the ``N`` cases of a :class:`~cbharl_cbr.cases.CaseBase`. A case is retrieved for a field when it
passes every stage below, in this order; when none does, the result names the
furthest stage any case reached (:class:`Reason`).

1. Attack direction: the case's equals the field's.
2. Ball scope: the ball lies inside the case's ball ellipse.
3. Similarity: ``Sim = dist(ball) + dist(defender) + dist(goalie)`` with
   ``dist(a, b) = exp(-[((ax - bx) / tau_x)^2 + ((ay - by) / tau_y)^2])`` inside
   the ellipse of radii ``(tau_x, tau_y)`` (the case's scope) and 0 outside, so
   ``0 <= Sim <= 3``; needs ``Sim >= similarity_threshold``.
4. Adaptation: the case moves with the ball, ``adaptPos_role = case role
   position + (problem ball - case ball)``; ``cost`` is the sum of the Euclidean
   distances from each attacker to the adapted position of its role, for the
   cheaper of the two assignments of attackers to roles (attacker 1 to role 0 on
   a tie); needs ``cost <= cost_threshold``.
5. Free path: no opponent within ``corridor_half_width`` of the case's ball
   path (its real waypoints, translated like the roles). The goalie counts only
   while it stands outside its penalty area: inside it is where the case expects
   it, and the kick the path ends in (KICK_TO_GOAL) aims at the post it covers
   least, around it, so a straight path into the goal through the goalie is
   not a blocked path. (With the simulator's rules the goalie never leaves its
   area, so in practice only the defender blocks paths.)
6. Opponent threat: no opponent within ``threat_radius`` of the ball and closer
   to it than both attackers (it would reach the ball first). This does not
   depend on the case, so it is computed once per field.

Ranking among the cases that pass: highest similarity, then lowest cost, then
lowest case index.

A field whose observation is malformed (a non-finite ball or robot position,
an attack direction other than +1/-1) gets "not found" with a reason; arrays of
the wrong shape are a caller's bug and raise ``ValueError``.

Performance: the stages run in compiled code (:func:`retrieve_one`, one field
against every case, in the order above; a case out of the ball's scope costs
a few operations), on per-case constants packed once at construction
(:class:`Retriever`); a query is one compiled call whatever the number of
fields and cases, so the experiment engine's many small queries pay no numpy
per-call overhead.

Pure Python + numpy + numba.
"""

from __future__ import annotations

import collections
import dataclasses
import enum

import numpy as np

from cbharl_cbr.cases import N_ROLES, CaseBase
from cbharl_framework.compiled import njit
from cbharl_sim.config import FIELD
from cbharl_framework.settings import setting, validate
from cbharl_sim.vocabulary import Robot


@dataclasses.dataclass(frozen=True)
class RetrievalConfig:
    """The retrieval thresholds. None is published (domain notes): these are ours.

    ``similarity_threshold`` 1.0: a third of the maximum 3. The ball term alone
    is at most 1 (exactly at the case's ball) and at least exp(-1) = 0.37 at
    the edge of its scope, so 1.0 asks for the ball near the case's ball *and*
    at least one opponent inside its scope, or the ball almost exactly on the
    case's; a case is then never retrieved on the ball's position alone.

    ``cost_threshold`` 1.5 m: the two attackers together walk at most 1.5 m to
    their adapted positions, about 5 s at the 0.3 m/s walking speed, i.e. the
    attackers are already roughly where the case wants them, and the ball (and
    the opponents) have little time to move away from the case's picture.

    ``corridor_half_width`` 0.25 m: a robot disc (0.12 m) plus the ball
    (0.042 m) touch at 0.16 m; the remaining 0.09 m was the lateral spread of
    a kick (0.12 rad direction noise, the first kick model) over the ~0.75 m a
    case path segment spans; the AIBO kick of calibration 2 (0.17 rad) spreads
    0.13 m there, and the setting was left as calibrated.

    ``threat_radius`` 0.5 m: an opponent (0.2 m/s) within 0.5 m reaches the
    ball, 0.16 m away at contact, in under 2 s, about the time an attacker needs
    to take the ball and turn with it to kick.
    """

    similarity_threshold: float = setting(
        1.0, "A case is a candidate only if its similarity Sim (0..3) is at least this", low=0.0, high=3.0
    )
    cost_threshold: float = setting(
        1.5, "A case is a candidate only if its adaptation cost (both attackers' walks) is at most this [m]",
        low=0.0, high=20.0,
    )
    corridor_half_width: float = setting(
        0.25, "Free path: an opponent closer than this to the case's translated ball path blocks it [m]",
        low=0.0, high=2.0,
    )
    threat_radius: float = setting(
        0.5, "An opponent this close to the ball [m], and closer than both attackers, makes every case inapplicable",
        low=0.0, high=5.0,
    )


@dataclasses.dataclass(frozen=True)
class RetrievalNodeSettings:
    """Parameters of node ``retrieval`` besides the thresholds (:class:`RetrievalConfig`)."""

    case_file: str = setting("", "Case file to load; empty: the installed one (casebase.default_case_file())", read_only=True)


class Reason(enum.IntEnum):
    """Why no case was retrieved: the furthest stage any case reached (``FOUND`` if one passed)."""

    FOUND = 0
    MALFORMED_OBSERVATION = 1
    NO_CASE_FOR_DIRECTION = 2
    BALL_OUTSIDE_SCOPE = 3
    SIMILARITY_BELOW_THRESHOLD = 4
    COST_ABOVE_THRESHOLD = 5
    BALL_PATH_BLOCKED = 6
    OPPONENT_THREATENS_BALL = 7


REASON_TEXT = {
    Reason.FOUND: "",
    Reason.MALFORMED_OBSERVATION: "malformed observation",
    Reason.NO_CASE_FOR_DIRECTION: "no case for this attack direction",
    Reason.BALL_OUTSIDE_SCOPE: "ball outside every case's scope",
    Reason.SIMILARITY_BELOW_THRESHOLD: "similarity below threshold",
    Reason.COST_ABOVE_THRESHOLD: "adaptation cost above threshold",
    Reason.BALL_PATH_BLOCKED: "ball path blocked",
    Reason.OPPONENT_THREATENS_BALL: "an opponent threatens the ball",
}
_TEXT_BY_CODE = tuple(REASON_TEXT[Reason(code)] for code in range(len(Reason)))

# The stages in order; a field's result is the Reason of the furthest stage reached.
_REASON_BY_STAGE = np.array(
    [
        Reason.MALFORMED_OBSERVATION,
        Reason.NO_CASE_FOR_DIRECTION,  # reached with a well-formed observation
        Reason.BALL_OUTSIDE_SCOPE,  # reached with a case of the field's direction
        Reason.SIMILARITY_BELOW_THRESHOLD,  # reached with the ball in a case's scope
        Reason.COST_ABOVE_THRESHOLD,
        Reason.BALL_PATH_BLOCKED,
        Reason.OPPONENT_THREATENS_BALL,
        Reason.FOUND,
    ]
)
_STAGE_MALFORMED, _STAGE_NO_DIRECTION, _STAGE_NO_SCOPE, _STAGE_IN_SCOPE = 0, 1, 2, 3
_N_JUDGED_STAGES = 4  # similarity, cost, free path, threat: a pair in scope reaches stage 3 + passes

# Rows of the per-direction tables: a well-formed field's row is its attack direction + 1.
_ROW_MINUS_X, _ROW_MALFORMED, _ROW_PLUS_X = 0, 1, 2

# A goalie inside its penalty area is put this far away for the free-path test: it never blocks.
_FAR_AWAY = 1e6


@dataclasses.dataclass
class Retrieval:
    """The result for ``n`` fields; row ``i`` is observation field ``fields[i]``."""

    fields: np.ndarray  # (n,) int: the observation's field of each row
    found: np.ndarray  # (n,) bool
    case_index: np.ndarray  # (n,) int: index in the case base, -1 if not found
    similarity: np.ndarray  # (n,) Sim of the retrieved case, NaN if not found
    cost: np.ndarray  # (n,) adaptation cost [m], NaN if not found
    role_of_robot: np.ndarray  # (n, 2) int: role index of attacker1 and attacker2, -1 if not found
    adapted_positions: np.ndarray  # (n, 2, 2) per role, the adapted position [m], NaN if not found
    reason: np.ndarray  # (n,) int Reason, FOUND if found
    reason_text: tuple[str, ...]  # per row, why not found ("" if found)


# Columns of the per-case table, one row per case. Points are (x, y) column pairs.
_C_OBJECTS = 0  # ball x, y, defender x, y, goalie x, y
_C_INV_SCOPE = 6  # 1/tau_x, 1/tau_y around each of them
_C_ROLE_OFFSETS = 12  # role 0 x, y, role 1 x, y, relative to the case's ball
_C_PATH = 16  # then the ball path's segments (see Retriever.__init__)

# Columns of a field's report: what a field that retrieves the case reports.
_R_CASE, _R_SIMILARITY, _R_COST, _R_ROLE_OF_ATTACKER1, _R_ROLE_OF_ATTACKER2 = 0, 1, 2, 3, 4
_R_ROLES = slice(3, 5)
_R_ADAPTED = slice(5, 9)
_N_REPORT = 9
_NOT_FOUND_REPORT = np.array([-1, np.nan, np.nan, -1, -1] + [np.nan] * 4)

# The goalie is inside its penalty area (in the attack frame) beyond this x, within this |y|.
_PENALTY_LINE_X = FIELD.half_length - FIELD.penalty_depth
_PENALTY_HALF_WIDTH = FIELD.penalty_half_width

_FOUND = int(Reason.FOUND)
_ATTACKER1, _ATTACKER2 = int(Robot.ATTACKER1), int(Robot.ATTACKER2)
_DEFENDER, _GOALIE = int(Robot.DEFENDER), int(Robot.GOALIE)


class Retriever:
    """A case base and a retrieval config, with the per-case constants retrieval needs.

    Build once, query often: :meth:`retrieve` checks its input and makes one
    call of the compiled :func:`retrieve_fields` on :attr:`constants`.
    Raises ``ValueError`` if the case base's arrays are inconsistent.
    """

    def __init__(self, case_base: CaseBase, config: RetrievalConfig = RetrievalConfig()) -> None:
        validate(config, "retrieval config: ")
        _check_case_base(case_base)
        self.case_base = case_base
        self.config = config
        n_cases = len(case_base)
        direction = np.asarray(case_base.attack_direction)
        ball = np.asarray(case_base.ball, dtype=float)
        inv_ball_scope = 1.0 / np.asarray(case_base.ball_scope, dtype=float)

        # The case's ball x is NaN in the rows of the other direction and of a malformed observation:
        # NaN fails the scope test, so one read by the field's row does the direction filter too.
        ball_x_by_row = np.full((3, n_cases), np.nan)
        ball_x_by_row[_ROW_MINUS_X, direction == -1] = ball[direction == -1, 0]
        ball_x_by_row[_ROW_PLUS_X, direction == 1] = ball[direction == 1, 0]
        # By row, the furthest stage of a field with no case in scope.
        stage_without_pair = np.array(
            [
                _STAGE_NO_SCOPE if np.any(direction == -1) else _STAGE_NO_DIRECTION,
                _STAGE_MALFORMED,
                _STAGE_NO_SCOPE if np.any(direction == 1) else _STAGE_NO_DIRECTION,
            ],
            dtype=np.int64,
        )

        # Ball path segments relative to the case's ball, as complex numbers;
        # waypoints beyond the real ones are made to repeat the last real one,
        # so they add zero-length segments that change no distance.
        path = np.asarray(case_base.ball_path, dtype=float)
        n_waypoints = path.shape[1]
        last_real = np.asarray(case_base.ball_path_length)[:, None] - 1
        path = np.take_along_axis(path, np.minimum(np.arange(n_waypoints), last_real)[:, :, None], axis=1)
        path = path - ball[:, None, :]
        path = path[..., 0] + 1j * path[..., 1]
        starts = path[:, :-1] if n_waypoints > 1 else path
        ends = path[:, 1:] if n_waypoints > 1 else path
        along = ends - starts
        length2 = np.abs(along) ** 2
        # Re(offset * projector) is the offset's position along the segment, 0 at its start
        # and 1 at its end; a zero-length segment projects everything onto its start.
        projector = np.conj(along) * np.divide(1.0, length2, out=np.zeros_like(length2), where=length2 > 0)
        table = np.ascontiguousarray(
            np.concatenate(
                [
                    ball,
                    np.asarray(case_base.opponents, dtype=float).reshape(n_cases, 4),
                    inv_ball_scope,
                    1.0 / np.asarray(case_base.opponent_scope, dtype=float).reshape(n_cases, 4),
                    (np.asarray(case_base.roles, dtype=float) - ball[:, None, :]).reshape(n_cases, 4),
                    starts.view(float).reshape(n_cases, -1),
                    along.view(float).reshape(n_cases, -1),
                    projector.view(float).reshape(n_cases, -1),
                ],
                axis=1,
            )
        )
        self.constants = RetrievalConstants(
            ball_x_by_row=ball_x_by_row,
            ball_y=ball[:, 1].copy(),
            inv_tau_x=inv_ball_scope[:, 0].copy(),
            inv_tau_y=inv_ball_scope[:, 1].copy(),
            stage_without_pair=stage_without_pair,
            table=table,
            n_segments=starts.shape[1],
            similarity_threshold=float(config.similarity_threshold),
            cost_threshold=float(config.cost_threshold),
            corridor_half_width=float(config.corridor_half_width),
            # d <= threat_radius is d < nextafter(threat_radius): the threat test is one comparison.
            threat_limit=float(np.nextafter(config.threat_radius, np.inf)),
        )

    def __len__(self) -> int:
        return len(self.constants.ball_y)

    def retrieve(self, obs, fields=None) -> Retrieval:
        """Retrieve for ``fields`` of ``obs`` (indices; default all), one result row each.

        ``obs`` is a :class:`cbharl_sim.soccer.Observation` (only ``ball``,
        ``pos`` and ``attack_direction`` are read).
        """
        ball, pos, direction, rows = _inputs(obs, fields)
        n_fields = len(rows)
        stage = np.empty(n_fields, dtype=np.int64)
        report = np.empty((n_fields, _N_REPORT))
        retrieve_fields(self.constants, ball, pos, direction, stage, report)
        reason = _REASON_BY_STAGE[stage]
        reason_text = tuple(_TEXT_BY_CODE[code] for code in reason.tolist())
        malformed = stage == _STAGE_MALFORMED
        if malformed.any():
            finite = np.isfinite(ball).all(axis=1) & np.isfinite(pos).all(axis=(1, 2))
            known_direction = np.abs(direction) == 1
            details = zip(reason_text, malformed.tolist(), finite.tolist(), known_direction.tolist())
            reason_text = tuple(_malformed_text(fin, known) if bad else text for text, bad, fin, known in details)
        return Retrieval(
            fields=rows,
            found=reason == _FOUND,
            case_index=report[:, _R_CASE].astype(np.int64),
            similarity=report[:, _R_SIMILARITY],
            cost=report[:, _R_COST],
            role_of_robot=report[:, _R_ROLES].astype(np.int64),
            adapted_positions=report[:, _R_ADAPTED].reshape(n_fields, N_ROLES, 2),
            reason=reason,
            reason_text=reason_text,
        )


#: What retrieval reads of a :class:`Retriever`, for numba (:attr:`Retriever.constants`).
RetrievalConstants = collections.namedtuple(
    "RetrievalConstants",
    "ball_x_by_row ball_y inv_tau_x inv_tau_y stage_without_pair table n_segments "
    "similarity_threshold cost_threshold corridor_half_width threat_limit",
)


@njit
def retrieve_fields(k, ball, pos, direction, stage, report):
    """:func:`retrieve_one` for every row of ``ball`` (n, 2), ``pos`` (n, 4, 2), ``direction`` (n,)."""
    for f in range(len(direction)):
        stage[f] = retrieve_one(k, ball[f, 0], ball[f, 1], pos[f], direction[f], report[f])


@njit
def retrieve_one(k, ball_x, ball_y, pos, direction, report):
    """The furthest stage one field reaches (``_STAGE_*``; its case if found), written to ``report`` (9,).

    ``pos`` (4, 2) are the robots' positions, ``direction`` the attack
    direction (+1/-1; anything else is a malformed observation). ``report``
    gets the case index, Sim, cost, the roles of attacker 1 and 2 and the
    adapted positions of the found case, else ``_NOT_FOUND_REPORT``.
    """
    report[:] = _NOT_FOUND_REPORT
    finite = np.isfinite(ball_x) and np.isfinite(ball_y)
    for j in range(4):
        finite = finite and np.isfinite(pos[j, 0]) and np.isfinite(pos[j, 1])
    if not finite or (direction != 1 and direction != -1):
        return _STAGE_MALFORMED
    row = direction + 1
    # Per field: each robot's offset from the ball and distance to it; the opponents the free path
    # tests (the goalie far away inside its penalty area); stage 6, which does not depend on the case.
    from_x = np.empty(4)
    from_y = np.empty(4)
    to_ball = np.empty(4)
    for j in range(4):
        from_x[j] = pos[j, 0] - ball_x
        from_y[j] = pos[j, 1] - ball_y
        to_ball[j] = np.hypot(from_x[j], from_y[j])
    goalie_in_area = (pos[_GOALIE, 0] * direction >= _PENALTY_LINE_X) and (abs(pos[_GOALIE, 1]) <= _PENALTY_HALF_WIDTH)
    path_x = np.array([from_x[_DEFENDER], _FAR_AWAY if goalie_in_area else from_x[_GOALIE]])
    path_y = np.array([from_y[_DEFENDER], _FAR_AWAY if goalie_in_area else from_y[_GOALIE]])
    limit = min(min(to_ball[_ATTACKER1], to_ball[_ATTACKER2]), k.threat_limit)
    no_threat = min(to_ball[_DEFENDER], to_ball[_GOALIE]) >= limit
    objects = np.array([ball_x, ball_y, pos[_DEFENDER, 0], pos[_DEFENDER, 1], pos[_GOALIE, 0], pos[_GOALIE, 1]])
    n_seg = k.n_segments
    c_along, c_projector = _C_PATH + 2 * n_seg, _C_PATH + 4 * n_seg

    best_stage, best_similarity, best_cost = -1, 0.0, 0.0
    for c in range(len(k.ball_y)):
        # Stages 1-2: the attack direction (NaN in the other rows) and the ball's scope.
        e_x = (ball_x - k.ball_x_by_row[row, c]) * k.inv_tau_x[c]
        e_y = (ball_y - k.ball_y[c]) * k.inv_tau_y[c]
        if not e_x * e_x + e_y * e_y <= 1.0:
            continue
        t = k.table[c]
        # Stage 3: similarity, the Gaussian terms of ball, defender and goalie.
        similarity = 0.0
        for o in range(3):
            d_x = (objects[2 * o] - t[_C_OBJECTS + 2 * o]) * t[_C_INV_SCOPE + 2 * o]
            d_y = (objects[2 * o + 1] - t[_C_OBJECTS + 2 * o + 1]) * t[_C_INV_SCOPE + 2 * o + 1]
            e = d_x * d_x + d_y * d_y
            similarity += np.exp(-e) if e <= 1.0 else 0.0
        # Stage 4: adaptation, the cheaper assignment of attackers to roles (attacker 1 to role 0 on a tie).
        adapted_x0, adapted_y0 = t[_C_ROLE_OFFSETS] + ball_x, t[_C_ROLE_OFFSETS + 1] + ball_y
        adapted_x1, adapted_y1 = t[_C_ROLE_OFFSETS + 2] + ball_x, t[_C_ROLE_OFFSETS + 3] + ball_y
        cost_kept = np.hypot(pos[0, 0] - adapted_x0, pos[0, 1] - adapted_y0) + np.hypot(
            pos[1, 0] - adapted_x1, pos[1, 1] - adapted_y1)
        cost_swapped = np.hypot(pos[0, 0] - adapted_x1, pos[0, 1] - adapted_y1) + np.hypot(
            pos[1, 0] - adapted_x0, pos[1, 1] - adapted_y0)
        swapped = cost_swapped < cost_kept
        cost = cost_swapped if swapped else cost_kept
        # Stage 5: free path, each opponent's distance to the nearest point of each segment.
        clearance = np.inf
        for s in range(n_seg):
            start_x, start_y = t[_C_PATH + 2 * s], t[_C_PATH + 2 * s + 1]
            along_x, along_y = t[c_along + 2 * s], t[c_along + 2 * s + 1]
            proj_x, proj_y = t[c_projector + 2 * s], t[c_projector + 2 * s + 1]
            for o in range(2):
                off_x, off_y = path_x[o] - start_x, path_y[o] - start_y
                u = min(max(off_x * proj_x - off_y * proj_y, 0.0), 1.0)  # the offset's position along the segment
                clearance = min(clearance, np.hypot(off_x - u * along_x, off_y - u * along_y))
        # How many of stages 3-6 the case passes in a row.
        stage = 0
        if similarity >= k.similarity_threshold:
            stage = 1
            if cost <= k.cost_threshold:
                stage = 2
                if clearance >= k.corridor_half_width:
                    stage = 3
                    if no_threat:
                        stage = 4
        # Ranking: furthest stage, highest Sim, lowest cost, lowest case index (the first seen).
        if stage > best_stage or (stage == best_stage and (similarity > best_similarity or (
                similarity == best_similarity and cost < best_cost))):
            best_stage, best_similarity, best_cost = stage, similarity, cost
            report[_R_CASE] = c
            report[_R_SIMILARITY] = similarity
            report[_R_COST] = cost
            report[_R_ROLE_OF_ATTACKER1] = 1.0 if swapped else 0.0
            report[_R_ROLE_OF_ATTACKER2] = 0.0 if swapped else 1.0
            report[5], report[6], report[7], report[8] = adapted_x0, adapted_y0, adapted_x1, adapted_y1  # _R_ADAPTED
    if best_stage < 0:
        return k.stage_without_pair[row]
    if best_stage < _N_JUDGED_STAGES:
        report[:] = _NOT_FOUND_REPORT
    return best_stage + _STAGE_IN_SCOPE


def retrieve(case_base: CaseBase, config: RetrievalConfig, obs, fields=None) -> Retrieval:
    """Retrieve for ``fields`` of ``obs``; see :class:`Retriever`.

    Reuses the :class:`Retriever` of the previous call while the case base is
    the same object and the config is equal; code that alternates case bases
    should hold its own Retriever.
    """
    global _last_retriever
    if _last_retriever is None or _last_retriever.case_base is not case_base or _last_retriever.config != config:
        _last_retriever = Retriever(case_base, config)
    return _last_retriever.retrieve(obs, fields)


_last_retriever: Retriever | None = None


def _inputs(obs, fields) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Ball (n, 2), positions (n, 4, 2), attack direction (n,) and field indices (n,) of the asked fields."""
    ball = np.asarray(obs.ball, dtype=float)
    pos = np.asarray(obs.pos, dtype=float)
    direction = np.asarray(obs.attack_direction)
    if direction.dtype.kind not in "iu":  # +1.0 is +1; anything else not +-1 is 0, which no case has
        direction = np.where(direction == 1, 1, np.where(direction == -1, -1, 0))
    n_fields = len(ball)
    if ball.shape != (n_fields, 2) or pos.shape != (n_fields, 4, 2) or direction.shape != (n_fields,):
        raise ValueError(
            "observation arrays must be ball (B, 2), pos (B, 4, 2), attack_direction (B,); "
            f"got {ball.shape}, {pos.shape}, {direction.shape}"
        )
    if fields is None:
        rows = np.arange(n_fields)
        return _contiguous(ball, float), _contiguous(pos, float), _contiguous(direction, np.int64), rows
    rows = np.asarray(fields).reshape(-1)
    if rows.size and rows.dtype.kind not in "iu":
        raise ValueError(f"fields must be field indices, got {rows.dtype} values")
    rows = rows.astype(np.int64)
    if rows.size and (rows.min() < -n_fields or rows.max() >= n_fields):
        raise ValueError(f"fields {rows.tolist()} out of range for an observation of {n_fields} fields")
    rows = rows % n_fields if rows.size else rows
    return _contiguous(ball[rows], float), _contiguous(pos[rows], float), _contiguous(direction[rows], np.int64), rows


def _contiguous(array: np.ndarray, dtype) -> np.ndarray:
    return np.ascontiguousarray(array, dtype=dtype)  # one compiled variant of the kernel serves every caller


def _malformed_text(finite: bool, known_direction: bool) -> str:
    problems = ([] if finite else ["a non-finite ball or robot position"]) + (
        [] if known_direction else ["an attack direction other than +1 or -1"]
    )
    return REASON_TEXT[Reason.MALFORMED_OBSERVATION] + ": " + " and ".join(problems)


def _check_case_base(case_base: CaseBase) -> None:
    """Raise ``ValueError`` naming the first inconsistency retrieval would trip over."""
    n = len(case_base)
    expected = {
        "attack_direction": (n,),
        "ball": (n, 2),
        "roles": (n, N_ROLES, 2),
        "opponents": (n, 2, 2),
        "ball_scope": (n, 2),
        "opponent_scope": (n, 2, 2),
        "ball_path_length": (n,),
    }
    for name, shape in expected.items():
        actual = np.shape(getattr(case_base, name))
        if actual != shape:
            raise ValueError(f"case base: {name} has shape {actual}, expected {shape} for {n} cases")
    path_shape = np.shape(case_base.ball_path)
    if len(path_shape) != 3 or path_shape[0] != n or path_shape[1] < 1 or path_shape[2] != 2:
        raise ValueError(f"case base: ball_path has shape {path_shape}, expected ({n}, W >= 1, 2)")
    if len(case_base.sequences) != n or any(len(per_role) != N_ROLES for per_role in case_base.sequences):
        raise ValueError(f"case base: sequences must hold {N_ROLES} action sequences for each of the {n} cases")

    def first_bad(mask: np.ndarray) -> str:
        return case_base.ids[int(np.flatnonzero(mask)[0])]

    bad_direction = ~np.isin(case_base.attack_direction, (1, -1))
    if bad_direction.any():
        raise ValueError(f"case base: case {first_bad(bad_direction)!r} has an attack direction other than +1 or -1")
    scopes = np.concatenate([np.reshape(case_base.ball_scope, (n, 2)), np.reshape(case_base.opponent_scope, (n, 4))], 1)
    bad_scope = ~np.all(np.isfinite(scopes) & (scopes > 0), axis=1)
    if bad_scope.any():
        raise ValueError(f"case base: case {first_bad(bad_scope)!r} has a scope radius that is not a positive number")
    positions = np.concatenate(
        [np.reshape(getattr(case_base, name), (n, -1)) for name in ("ball", "roles", "opponents", "ball_path")], axis=1
    )
    bad_position = ~np.all(np.isfinite(positions), axis=1)
    if bad_position.any():
        raise ValueError(f"case base: case {first_bad(bad_position)!r} has a non-finite position")
    lengths = np.asarray(case_base.ball_path_length)
    bad_length = (lengths < 1) | (lengths > path_shape[1])
    if bad_length.any():
        raise ValueError(f"case base: case {first_bad(bad_length)!r} has a ball_path_length outside 1..{path_shape[1]}")
