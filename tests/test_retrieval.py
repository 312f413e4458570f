"""Case retrieval, the team's active-case tracker and the CBR-alone team (pure core, fast)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cbharl_cbr.cases import CaseBase
from cbharl_cbr.policy import cbr_actions
from cbharl_cbr.retrieval import Reason, RetrievalConfig, Retriever, retrieve
from cbharl_cbr.tracker import NO_SUGGESTION, TeamCaseTracker
from cbharl_sim.config import FIELD, SimConfig
from cbharl_sim.scripted import scripted_actions
from cbharl_framework.settings import SettingError
from cbharl_sim.soccer import Observation, SoccerBatch
from cbharl_sim.vocabulary import Action

pytestmark = pytest.mark.unit

A = Action
DEFENDER_HOME = (1.4, 0.5)
GOALIE_HOME = (2.45, 0.0)


def case(
    ball=(0.0, 0.0),
    roles=((-0.2, 0.0), (0.5, 0.8)),
    opponents=(DEFENDER_HOME, GOALIE_HOME),
    ball_scope=(0.6, 0.5),
    opponent_scope=((0.5, 0.5), (0.4, 0.6)),
    path=((0.0, 0.0), (1.0, -0.5), (2.7, 0.0)),
    direction=1,
    sequences=((A.GET_BALL, A.KICK_TO_GOAL), (A.SUPPORT,)),
    case_id="",
) -> dict:
    return dict(
        ball=ball, roles=roles, opponents=opponents, ball_scope=ball_scope, opponent_scope=opponent_scope,
        path=path, direction=direction, sequences=sequences, case_id=case_id,
    )  # fmt: skip


def case_base(*cases: dict) -> CaseBase:
    """A CaseBase of the given cases, ball paths padded with their last waypoint."""
    width = max(len(c["path"]) for c in cases)
    paths = [list(c["path"]) + [c["path"][-1]] * (width - len(c["path"])) for c in cases]
    return CaseBase(
        ids=tuple(c["case_id"] or f"case_{i}" for i, c in enumerate(cases)),
        descriptions=tuple("test case" for _ in cases),
        attack_direction=np.array([c["direction"] for c in cases]),
        ball=np.array([c["ball"] for c in cases], dtype=float),
        roles=np.array([c["roles"] for c in cases], dtype=float),
        opponents=np.array([c["opponents"] for c in cases], dtype=float),
        ball_scope=np.array([c["ball_scope"] for c in cases], dtype=float),
        opponent_scope=np.array([c["opponent_scope"] for c in cases], dtype=float),
        ball_path=np.array(paths, dtype=float),
        ball_path_length=np.array([len(c["path"]) for c in cases]),
        sequences=tuple(tuple(tuple(int(a) for a in seq) for seq in c["sequences"]) for c in cases),
    )


def state(ball, attackers, opponents=(DEFENDER_HOME, GOALIE_HOME), direction=1, trial=0, step=0, holder=-1) -> dict:
    return dict(
        ball=ball, attackers=attackers, opponents=opponents, direction=direction, trial=trial, step=step, holder=holder
    )


def observe(*states: dict) -> Observation:
    """An observation of one field per state."""
    n = len(states)
    zeros2, zeros = np.zeros((n, 2), dtype=np.int64), np.zeros(n, dtype=np.int64)
    return Observation(
        ball=np.array([s["ball"] for s in states], dtype=float), ball_vel=np.zeros((n, 2)),
        pos=np.array([list(s["attackers"]) + list(s["opponents"]) for s in states], dtype=float),
        heading=np.zeros((n, 4)), holder=np.array([s["holder"] for s in states]), action=zeros2,
        must_decide=np.ones((n, 2), dtype=bool), decision_step=zeros2,
        attack_direction=np.array([s["direction"] for s in states]), trial=np.array([s["trial"] for s in states]),
        step=np.array([s["step"] for s in states]), outcome=zeros, trial_return=np.zeros(n),
        done=np.zeros(n, dtype=bool),
    )  # fmt: skip


def at_case_problem(c: dict, **changes) -> dict:
    """The state equal to case ``c``'s P: attackers at its role positions, opponents at its opponents'."""
    problem = dict(ball=c["ball"], attackers=c["roles"], opponents=c["opponents"], direction=c["direction"])
    return state(**{**problem, **changes})


def mirror_x(c: dict) -> dict:
    """Case ``c`` for the team attacking -x (x-mirror with the goals swapped)."""
    flip = lambda points: tuple((-x, y) for x, y in points)  # noqa: E731
    return {
        **c, "ball": (-c["ball"][0], c["ball"][1]), "roles": flip(c["roles"]), "opponents": flip(c["opponents"]),
        "path": flip(c["path"]), "direction": -c["direction"],
    }  # fmt: skip


# ------------------------------------------------------------------ retrieval
def test_state_equal_to_a_case_retrieves_it_at_maximum_similarity():
    cases = [case(ball=(-1.5, 1.0), roles=((-1.7, 1.0), (-1.0, 0.0))), case()]
    result = retrieve(case_base(*cases), RetrievalConfig(), observe(at_case_problem(cases[1])))
    assert result.found.tolist() == [True]
    assert result.case_index[0] == 1
    assert result.similarity[0] == pytest.approx(3.0)
    assert result.cost[0] == pytest.approx(0.0)
    assert result.role_of_robot[0].tolist() == [0, 1]
    np.testing.assert_allclose(result.adapted_positions[0], cases[1]["roles"])
    assert result.reason[0] == Reason.FOUND and result.reason_text[0] == ""


def test_adapted_positions_move_with_the_ball():
    c = case()
    shift = np.array([0.2, -0.1])
    roles = np.array(c["roles"]) + shift
    result = retrieve(case_base(c), RetrievalConfig(), observe(at_case_problem(c, ball=tuple(shift), attackers=roles)))
    assert result.found[0]
    np.testing.assert_allclose(result.adapted_positions[0], roles)
    assert result.cost[0] == pytest.approx(0.0, abs=1e-12)
    e = (0.2 / 0.6) ** 2 + (0.1 / 0.5) ** 2
    assert result.similarity[0] == pytest.approx(math.exp(-e) + 2.0)


def test_a_state_outside_every_scope_retrieves_nothing():
    cases = case_base(case(), case(ball=(-1.5, 1.0), roles=((-1.7, 1.0), (-1.0, 0.0))))
    elsewhere = state(ball=(1.0, -1.2), attackers=((0.8, -1.2), (0.0, 0.0)))
    result = retrieve(cases, RetrievalConfig(), observe(elsewhere))
    assert not result.found[0] and result.case_index[0] == -1
    assert result.reason[0] == Reason.BALL_OUTSIDE_SCOPE
    assert result.reason_text[0] == "ball outside every case's scope"
    assert math.isnan(result.similarity[0]) and math.isnan(result.cost[0])
    assert result.role_of_robot[0].tolist() == [-1, -1]


def test_an_opponent_on_the_ball_path_makes_the_case_inapplicable():
    straight = case(path=((0.0, 0.0), (1.2, 0.0), (2.7, 0.0)))
    around = case(path=((0.0, 0.0), (1.0, -0.6), (2.7, 0.0)))
    # The defender on the straight path, still inside its scope around (1.4, 0.5).
    blocking = at_case_problem(straight, opponents=((1.3, 0.1), GOALIE_HOME))
    only_straight = retrieve(case_base(straight), RetrievalConfig(), observe(blocking))
    assert only_straight.reason[0] == Reason.BALL_PATH_BLOCKED
    assert only_straight.reason_text[0] == "ball path blocked"
    both = retrieve(case_base(straight, around), RetrievalConfig(), observe(blocking))
    assert both.case_index[0] == 1


def test_the_goalie_blocks_a_path_only_outside_its_penalty_area():
    c = case(opponent_scope=((0.5, 0.5), (0.9, 0.9)))
    on_path_inside = at_case_problem(c, opponents=(DEFENDER_HOME, (2.3, -0.05)))
    on_path_outside = at_case_problem(c, opponents=(DEFENDER_HOME, (1.9, -0.15)))
    assert 2.3 >= FIELD.half_length - FIELD.penalty_depth > 1.9
    result = retrieve(case_base(c), RetrievalConfig(), observe(on_path_inside, on_path_outside))
    assert result.found.tolist() == [True, False]
    assert result.reason[1] == Reason.BALL_PATH_BLOCKED


def test_an_opponent_nearer_the_ball_than_both_attackers_makes_every_case_inapplicable():
    c = case(ball=(0.9, 0.4), roles=((0.5, 0.4), (0.3, -0.5)), path=((0.9, 0.4), (2.7, 0.0)))
    # The defender 0.35 m from the ball and off the path; the nearer attacker 0.4 m.
    near = at_case_problem(c, opponents=((0.9, 0.75), GOALIE_HOME))
    result = retrieve(case_base(c), RetrievalConfig(), observe(near))
    assert result.reason[0] == Reason.OPPONENT_THREATENS_BALL
    assert result.reason_text[0] == "an opponent threatens the ball"
    attacker_closer = at_case_problem(c, attackers=((0.7, 0.4), (0.3, -0.5)), opponents=((0.9, 0.75), GOALIE_HOME))
    assert retrieve(case_base(c), RetrievalConfig(), observe(attacker_closer)).found[0]


def test_the_cheapest_assignment_swaps_roles_when_the_attackers_stand_in_each_others_places():
    c = case()
    swapped = at_case_problem(c, attackers=(c["roles"][1], c["roles"][0]))
    result = retrieve(case_base(c), RetrievalConfig(), observe(swapped))
    assert result.found[0]
    assert result.role_of_robot[0].tolist() == [1, 0]
    assert result.cost[0] == pytest.approx(0.0)
    np.testing.assert_allclose(result.adapted_positions[0], c["roles"])  # per role, not per robot


def test_attack_direction_filters_cases():
    c = case()
    minus = mirror_x(c)
    only_minus = case_base(minus)
    result = retrieve(only_minus, RetrievalConfig(), observe(at_case_problem(c)))
    assert result.reason[0] == Reason.NO_CASE_FOR_DIRECTION
    assert result.reason_text[0] == "no case for this attack direction"
    both = case_base(c, minus)
    result = retrieve(both, RetrievalConfig(), observe(at_case_problem(c), at_case_problem(minus)))
    assert result.case_index.tolist() == [0, 1]
    assert result.similarity == pytest.approx([3.0, 3.0])
    # The -x case's P seen by a team attacking +x: never the -x case.
    result = retrieve(both, RetrievalConfig(), observe(at_case_problem(minus, direction=1)))
    assert result.case_index[0] != 1


def test_similarity_and_cost_thresholds_give_their_reasons():
    c = case()
    far_opponents = at_case_problem(
        c, ball=(0.3, 0.0), attackers=((0.1, 0.0), (0.8, 0.8)), opponents=((1.4, -0.5), (2.45, 0.62))
    )
    result = retrieve(case_base(c), RetrievalConfig(), observe(far_opponents))
    assert result.reason[0] == Reason.SIMILARITY_BELOW_THRESHOLD
    far_attackers = at_case_problem(c, attackers=((-1.5, -1.0), (0.5, 0.8)))
    result = retrieve(case_base(c), RetrievalConfig(), observe(far_attackers))
    assert result.reason[0] == Reason.COST_ABOVE_THRESHOLD
    assert result.reason_text[0] == "adaptation cost above threshold"


def test_ranking_by_similarity_then_cost_then_index():
    base = case()
    wider = case(opponent_scope=((0.6, 0.6), (0.4, 0.6)))  # same P, wider defender scope: higher Sim off-centre
    problem = at_case_problem(base, opponents=((1.5, 0.5), GOALIE_HOME))
    result = retrieve(case_base(base, wider), RetrievalConfig(), observe(problem))
    assert result.case_index[0] == 1
    cheaper = case(roles=((-0.2, 0.0), (0.6, 0.8)))
    problem = at_case_problem(base, attackers=((-0.2, 0.0), (0.6, 0.8)))
    assert retrieve(case_base(base, cheaper), RetrievalConfig(), observe(problem)).case_index[0] == 1
    assert retrieve(case_base(base, base), RetrievalConfig(), observe(at_case_problem(base))).case_index[0] == 0


def test_malformed_observations_give_a_reason_not_a_crash():
    c = case()
    nan_ball = at_case_problem(c, ball=(math.nan, 0.0))
    inf_robot = at_case_problem(c, opponents=((math.inf, 0.5), GOALIE_HOME))
    bad_direction = at_case_problem(c, direction=0)
    fine = at_case_problem(c)
    result = retrieve(case_base(c), RetrievalConfig(), observe(nan_ball, inf_robot, bad_direction, fine))
    assert result.found.tolist() == [False, False, False, True]
    assert result.reason[:3].tolist() == [Reason.MALFORMED_OBSERVATION] * 3
    assert "non-finite" in result.reason_text[0] and "non-finite" in result.reason_text[1]
    assert "attack direction" in result.reason_text[2]
    with pytest.raises(ValueError, match="ball \\(B, 2\\)"):
        obs = observe(fine)
        obs.ball = np.zeros(3)
        retrieve(case_base(c), RetrievalConfig(), obs)


def test_config_ranges_and_case_base_checks():
    with pytest.raises(SettingError, match="similarity_threshold"):
        Retriever(case_base(case()), RetrievalConfig(similarity_threshold=4.0))
    with pytest.raises(ValueError, match="'broken'.*scope"):
        Retriever(case_base(case(), case(ball_scope=(0.0, 0.5), case_id="broken")))


def reference_retrieval(cb: CaseBase, config: RetrievalConfig, ball, pos, direction) -> tuple:
    """Retrieval for one field, written case by case, as the documentation states it."""

    def dist(a, b, tau):
        e = ((a[0] - b[0]) / tau[0]) ** 2 + ((a[1] - b[1]) / tau[1]) ** 2
        return math.exp(-e) if e <= 1 else 0.0

    def segment_distance(p, a, b):
        ab, ap = b - a, p - a
        t = 0.0 if not ab.any() else min(1.0, max(0.0, float(ap @ ab) / float(ab @ ab)))
        return float(np.hypot(*(ap - t * ab)))

    to_ball = [float(np.hypot(*(pos[r] - ball))) for r in range(4)]
    threatened = any(to_ball[o] <= config.threat_radius and to_ball[o] < min(to_ball[:2]) for o in (2, 3))
    goalie_in_area = (
        pos[3][0] * direction >= FIELD.half_length - FIELD.penalty_depth and abs(pos[3][1]) <= FIELD.penalty_half_width
    )
    furthest, candidates = -1, []
    for i in range(len(cb)):
        if cb.attack_direction[i] != direction or dist(ball, cb.ball[i], cb.ball_scope[i]) == 0:
            continue
        sim = dist(ball, cb.ball[i], cb.ball_scope[i])
        sim += sum(dist(pos[2 + o], cb.opponents[i, o], cb.opponent_scope[i, o]) for o in (0, 1))
        adapted = cb.roles[i] + (ball - cb.ball[i])
        costs = [sum(float(np.hypot(*(pos[r] - adapted[roles[r]]))) for r in (0, 1)) for roles in ((0, 1), (1, 0))]
        cost = min(costs)
        waypoints = cb.ball_path[i, : cb.ball_path_length[i]] + (ball - cb.ball[i])
        pieces = list(zip(waypoints[:-1], waypoints[1:])) or [(waypoints[0], waypoints[0])]
        counted = (2,) if goalie_in_area else (2, 3)
        free = all(segment_distance(pos[o], a, b) >= config.corridor_half_width for o in counted for a, b in pieces)
        stages = [sim >= config.similarity_threshold, cost <= config.cost_threshold, free, not threatened]
        passed = next((k for k, ok in enumerate(stages) if not ok), 4)
        furthest = max(furthest, passed)
        if passed == 4:
            candidates.append((-sim, cost, i, costs[1] < costs[0]))
    if candidates:
        neg_sim, cost, i, swapped = min(candidates)
        return i, -neg_sim, cost, [1, 0] if swapped else [0, 1], Reason.FOUND
    if furthest >= 0:
        failed = (Reason.SIMILARITY_BELOW_THRESHOLD, Reason.COST_ABOVE_THRESHOLD, Reason.BALL_PATH_BLOCKED)
        return -1, None, None, [-1, -1], (*failed, Reason.OPPONENT_THREATENS_BALL)[furthest]
    has_direction = direction in cb.attack_direction
    return -1, None, None, [-1, -1], Reason.BALL_OUTSIDE_SCOPE if has_direction else Reason.NO_CASE_FOR_DIRECTION


def test_vectorised_retrieval_equals_the_case_by_case_definition():
    rng = np.random.default_rng(5)
    cases = []
    for _ in range(30):
        ball = rng.uniform([-2.0, -1.2], [2.0, 1.2])
        waypoints = [ball] + [rng.uniform([-2.5, -1.5], [2.5, 1.5]) for _ in range(rng.integers(0, 3))]
        cases.append(
            case(
                ball=ball, roles=(ball + rng.normal(0, 0.3, 2), ball + rng.normal(0, 0.8, 2)),
                opponents=(rng.uniform([1.0, -0.9], [1.75, 0.9]), rng.uniform([2.1, -0.6], [2.6, 0.6])),
                ball_scope=rng.uniform(0.5, 1.5, 2), opponent_scope=rng.uniform(0.4, 1.2, (2, 2)),
                path=waypoints, direction=int(rng.choice([1, -1])),
            )
        )  # fmt: skip
    cb = case_base(*cases)
    config = RetrievalConfig(cost_threshold=2.5)
    states = [
        state(
            ball=rng.uniform([-2.5, -1.6], [2.5, 1.6]), attackers=rng.uniform([-2.5, -1.6], [2.5, 1.6], (2, 2)),
            opponents=(rng.uniform([1.0, -0.9], [1.75, 0.9]), rng.uniform([1.8, -0.7], [2.7, 0.7])),
            direction=int(rng.choice([1, -1])),
        )
        for _ in range(400)
    ]  # fmt: skip
    obs = observe(*states)
    result = Retriever(cb, config).retrieve(obs)
    reasons = set()
    for f in range(len(states)):
        expected = reference_retrieval(cb, config, obs.ball[f], obs.pos[f], int(obs.attack_direction[f]))
        index, sim, cost, roles, reason = expected
        reasons.add(reason)
        assert (result.case_index[f], result.reason[f], result.role_of_robot[f].tolist()) == (index, reason, roles), f
        if index >= 0:
            assert (result.similarity[f], result.cost[f]) == (pytest.approx(sim), pytest.approx(cost))
    # The random states exercise every stage (both directions have cases; no observation is malformed).
    assert reasons == set(Reason) - {Reason.MALFORMED_OBSERVATION, Reason.NO_CASE_FOR_DIRECTION}
    # Asking for some fields gives the same rows as asking for all.
    some = Retriever(cb, config).retrieve(obs, [7, 3, 3])
    assert some.fields.tolist() == [7, 3, 3]
    assert some.case_index.tolist() == result.case_index[[7, 3, 3]].tolist()
    assert some.reason_text == tuple(result.reason_text[i] for i in (7, 3, 3))


# -------------------------------------------------------------------- tracker
class CountingRetriever(Retriever):
    """A retriever that counts its queries per field."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.queries = []

    def retrieve(self, obs, fields=None):
        self.queries.append(np.asarray(fields).tolist())
        return super().retrieve(obs, fields)


LONG = case(sequences=((A.GET_BALL, A.DRIBBLE_TO_GOAL, A.KICK_TO_GOAL), (A.SUPPORT,)))
ROBOT0, ROBOT1, BOTH = [[True, False]], [[False, True]], [[True, True]]


def test_tracker_follows_each_role_for_exactly_its_sequence_then_retrieves_anew():
    retriever = CountingRetriever(case_base(LONG))
    tracker = TeamCaseTracker(retriever, 1)
    at = lambda step, holder=-1: observe(at_case_problem(LONG, step=step, holder=holder))  # noqa: E731
    assert tracker.suggest(at(1), BOTH).tolist() == [[A.GET_BALL, A.SUPPORT]]
    assert tracker.active_case(0).case_id == "case_0"
    assert tracker.suggest(at(2), ROBOT1).tolist() == [[NO_SUGGESTION, NO_SUGGESTION]]  # role 1 is used up
    assert tracker.suggest(at(3, holder=0), ROBOT0).tolist() == [[A.DRIBBLE_TO_GOAL, NO_SUGGESTION]]
    assert tracker.active_case(0).next_action == (2, 1)
    assert tracker.suggest(at(4, holder=0), ROBOT0).tolist() == [[A.KICK_TO_GOAL, NO_SUGGESTION]]
    assert retriever.queries == [[0]]
    assert tracker.active_case(0) is None and "ended" in tracker.reason(0)
    answered_from = tracker.last_case(0)  # what a service reports for that last answer
    assert (answered_from.case_id, answered_from.active, answered_from.next_action) == ("case_0", False, (3, 1))
    assert tracker.suggest(at(5), ROBOT1).tolist() == [[NO_SUGGESTION, A.SUPPORT]]  # a new case
    assert retriever.queries == [[0], [0]]


def test_the_tracker_keeps_the_case_while_the_state_changes_and_reports_it():
    tracker = TeamCaseTracker(Retriever(case_base(LONG)), 1)
    swapped = at_case_problem(LONG, attackers=(LONG["roles"][1], LONG["roles"][0]))
    assert tracker.suggest(observe(swapped), ROBOT1).tolist() == [[NO_SUGGESTION, A.GET_BALL]]
    active = tracker.active_case(0)
    assert (active.case_index, active.role_of_robot) == (0, (1, 0))
    assert (active.similarity, active.cost) == (pytest.approx(3.0), pytest.approx(0.0))
    assert active.sequences == ((A.GET_BALL, A.DRIBBLE_TO_GOAL, A.KICK_TO_GOAL), (A.SUPPORT,))
    np.testing.assert_allclose(active.adapted_positions, LONG["roles"])
    # Far from the case now: an active case is followed whatever the state.
    elsewhere = state(ball=(-2.0, -1.5), attackers=((-2.2, -1.5), (0.0, 0.0)), holder=1, step=9)
    assert tracker.suggest(observe(elsewhere), ROBOT1).tolist() == [[NO_SUGGESTION, A.DRIBBLE_TO_GOAL]]


def test_a_case_step_the_robot_may_not_choose_ends_its_sequence():
    """DRIBBLE_TO_GOAL needs the ball: offered to a robot without it, it ends that robot's role (H = 0)."""
    tracker = TeamCaseTracker(Retriever(case_base(LONG)), 1)
    at = lambda step, holder: observe(at_case_problem(LONG, step=step, holder=holder))  # noqa: E731
    assert tracker.suggest(at(1, -1), BOTH).tolist() == [[A.GET_BALL, A.SUPPORT]]
    assert tracker.suggest(at(2, 1), ROBOT0).tolist() == [[NO_SUGGESTION, NO_SUGGESTION]]  # the teammate has the ball
    assert tracker.last_case(0).next_action == (3, 1)  # the rest of role 0 (the kick too) is dropped
    assert tracker.active_case(0) is None and "ended" in tracker.reason(0)


def test_a_new_trial_drops_the_case():
    retriever = CountingRetriever(case_base(LONG))
    tracker = TeamCaseTracker(retriever, 1)
    assert tracker.suggest(observe(at_case_problem(LONG, trial=0, step=1)), ROBOT0).tolist() == [[A.GET_BALL, -1]]
    assert tracker.suggest(observe(at_case_problem(LONG, trial=1, step=0)), ROBOT0).tolist() == [[A.GET_BALL, -1]]
    assert retriever.queries == [[0], [0]] and tracker.active_case(0).trial == 1
    tracker.end_trial()
    assert tracker.active_case(0) is None
    assert tracker.suggest(observe(at_case_problem(LONG, trial=1, step=5)), ROBOT0).tolist() == [[A.GET_BALL, -1]]
    finished = observe(at_case_problem(LONG, trial=1, step=6))
    finished.done[:] = True
    assert tracker.suggest(finished, ROBOT0).tolist() == [[-1, -1]] and tracker.active_case(0) is None


def test_suggestions_do_not_depend_on_how_the_robots_ask():
    """Two robots asking at one tick get the same answers in one call or two, in either order."""
    # An empty sequence and one-action sequences: the cases whose ends are hardest to keep order-free.
    short = case(
        ball=(0.5, -0.8), roles=((0.3, -0.8), (0.0, 0.3)), path=((0.5, -0.8), (2.7, 0.0)),
        sequences=((A.KICK_TO_GOAL,), ()),
    )  # fmt: skip
    pair = case(
        ball=(-1.0, 0.0), roles=((-1.2, 0.0), (-0.5, 0.8)), path=((-1.0, 0.0), (0.0, 0.0)),
        sequences=((A.GET_BALL,), (A.SUPPORT, A.WAIT)),
    )  # fmt: skip
    cb = case_base(LONG, short, pair)
    nowhere = state(ball=(2.0, -1.5), attackers=((0, 0), (1, 1)))
    problems = [at_case_problem(LONG), at_case_problem(short), at_case_problem(pair), nowhere]
    rng = np.random.default_rng(1)
    trackers = {how: TeamCaseTracker(Retriever(cb), 1) for how in ("together", "first 0", "first 1")}
    trial = 0
    for step in range(300):
        if rng.random() < 0.05:
            trial += 1
        obs = observe({**problems[rng.integers(len(problems))], "trial": trial, "step": step})
        asking = rng.random(2) < 0.6
        answers = {"together": trackers["together"].suggest(obs, asking[None])[0]}
        for how, order in (("first 0", (0, 1)), ("first 1", (1, 0))):
            answer = np.full(2, NO_SUGGESTION)
            for robot in order:
                if asking[robot]:
                    alone = np.zeros((1, 2), dtype=bool)
                    alone[0, robot] = True
                    answer[robot] = trackers[how].suggest(obs, alone)[0, robot]
            answers[how] = answer
        assert answers["together"].tolist() == answers["first 0"].tolist() == answers["first 1"].tolist(), step
        # (Without a question the separate variants make no call, so they notice a new trial only later.)
        if asking.any():
            cases = [tracker.active_case(0) for tracker in trackers.values()]
            assert len({None if c is None else (c.case_index, c.next_action) for c in cases}) == 1, step


def test_tracker_batches_fields_independently():
    tracker = TeamCaseTracker(Retriever(case_base(LONG)), 3)
    obs = observe(at_case_problem(LONG), state(ball=(2.0, -1.5), attackers=((0, 0), (1, 1))), at_case_problem(LONG))
    got = tracker.suggest(obs, [[True, True], [True, True], [False, True]])
    assert got.tolist() == [[A.GET_BALL, A.SUPPORT], [-1, -1], [-1, A.SUPPORT]]
    assert tracker.active.tolist() == [True, False, True]
    assert tracker.reason(1) == "ball outside every case's scope"
    with pytest.raises(ValueError, match="bool mask"):
        tracker.suggest(obs, [[True, True]])


# --------------------------------------------------------------------- policy
def test_the_cbr_team_plays_the_case_and_falls_back_to_the_scripted_policy():
    tracker = TeamCaseTracker(Retriever(case_base(LONG)), 2)
    no_case = state(ball=(2.0, -1.0), attackers=((1.9, -1.0), (1.0, 1.0)), holder=0)
    obs = observe(at_case_problem(LONG), no_case)
    actions = cbr_actions(tracker, obs, [[True, False], [True, True]])
    scripted = scripted_actions(obs.ball, obs.holder, obs.attack_direction)
    assert actions[0].tolist() == [A.GET_BALL, -1]
    assert actions[1].tolist() == scripted[1].tolist() == [A.KICK_TO_GOAL, A.SUPPORT]
    # Role 1's SUPPORT is used up after one decision; then the scripted default.
    obs = observe(at_case_problem(LONG, step=1), no_case)
    assert cbr_actions(tracker, obs, [[False, True], [False, False]]).tolist() == [[-1, A.SUPPORT], [-1, -1]]
    obs = observe(at_case_problem(LONG, step=2), no_case)
    scripted = scripted_actions(obs.ball, obs.holder, obs.attack_direction)
    assert cbr_actions(tracker, obs, [[False, True], [False, False]])[0, 1] == scripted[0, 1] == A.GET_BALL


def test_the_cbr_team_plays_on_the_batched_simulator():
    kickoff = case(
        ball=(0.0, 0.0), roles=((-0.3, 0.0), (-0.3, 0.8)), ball_scope=(0.5, 0.5),
        opponent_scope=((1.0, 1.0), (0.6, 0.8)), path=((0, 0), (1.0, -1.0), (2.7, 0)),
    )  # fmt: skip
    config = RetrievalConfig(cost_threshold=20.0)  # the attackers start anywhere
    batch = SoccerBatch(SimConfig(), 3, range(2))
    tracker = TeamCaseTracker(Retriever(case_base(kickoff), config), batch.n_fields)
    batch.reset()
    played, followed_the_case = set(), False
    for _ in range(400):
        obs = batch.s.observation()
        actions = cbr_actions(tracker, obs, obs.must_decide)
        followed_the_case |= bool(tracker.active.any())
        played.update(actions[actions >= 0].tolist())
        batch.step(actions)
        ended = np.flatnonzero(batch.s.done)
        tracker.end_trial(ended)
        batch.reset(ended)
    assert followed_the_case
    assert {A.GET_BALL, A.KICK_TO_GOAL} <= played


# ------------------------------------------------------------ real case file
def test_every_case_of_the_real_case_file_is_retrieved_at_its_own_problem():
    from cbharl_cbr.casebase import load_case_base  # here: a broken loader fails this test only

    cb = load_case_base()
    at_own_problem = [
        state(ball=cb.ball[i], attackers=cb.roles[i], opponents=cb.opponents[i], direction=int(cb.attack_direction[i]))
        for i in range(len(cb))
    ]
    result = Retriever(cb).retrieve(observe(*at_own_problem))
    missed = [(cb.ids[i], result.reason_text[i]) for i in range(len(cb)) if result.case_index[i] != i]
    assert missed == []
    assert result.similarity == pytest.approx(np.full(len(cb), 3.0))
