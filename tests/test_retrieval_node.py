"""The retrieval service as its own process: answers like the in-process tracker, survives bad requests."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from cbharl_msgs.srv import RetrieveCase
from rosprobe import Probe, program_lines

from cbharl_cbr.casebase import load_case_base
from cbharl_cbr.retrieval import RetrievalConfig, Retriever
from cbharl_cbr.tracker import TeamCaseTracker
from cbharl_sim.config import SimConfig
from cbharl_framework.ros import graph
from cbharl_sim.ros.convert import field_state_msg, observation_from_msg, time_msg
from cbharl_sim.soccer import SoccerBatch
from cbharl_sim.vocabulary import ACTION_NONE

pytestmark = pytest.mark.graph

NODE = [sys.executable, "-m", "cbharl_cbr.ros.retrieval_node"]


@pytest.fixture
def probe():
    p = Probe("retrieval_probe")
    yield p
    p.close()


def state_at_case(index: int, trial: int = 0, step: int = 0):
    """A FieldState with the ball, attackers (by role) and opponents where case ``index`` has them."""
    cases = load_case_base()
    batch = SoccerBatch(SimConfig(), 0, [0])
    batch.reset()
    s = batch.s
    s.ball[0] = cases.ball[index]
    s.pos[0, :2] = cases.roles[index]
    s.pos[0, 2:] = cases.opponents[index]
    s.trial[0], s.step[0] = trial, step
    s.decision_step[0] = step
    return field_state_msg(s, 0, 0.05, time_msg(step * 0.05))


def ask(probe: Probe, msg, robot: int) -> RetrieveCase.Response:
    """The service's answer to ``msg`` for ``robot``.

    A question changes the service's case tracker, so it is not asked twice; but Fast DDS can
    drop the answer to a call made just after discovery. So the first call of each probe is
    a question the service refuses without a change (robot 255), asked again until answered.
    """
    if not getattr(probe, "retrieval_answers_reach_it", False):
        refused = probe.call(RetrieveCase, graph.RETRIEVE_CASE, RetrieveCase.Request(state=msg, robot_id=255), timeout=60,
                             resend_every=2.0)  # fmt: skip
        assert not refused.found, refused
        probe.retrieval_answers_reach_it = True
    return probe.call(RetrieveCase, graph.RETRIEVE_CASE, RetrieveCase.Request(state=msg, robot_id=robot), timeout=60)


def test_the_service_answers_as_the_in_process_tracker(spawn, probe):
    node = spawn(*NODE)
    tracker = TeamCaseTracker(Retriever(load_case_base(), RetrievalConfig()), 1)
    questions = [(state_at_case(0), 0), (state_at_case(0), 1), (state_at_case(0, step=40), 0),
                 (state_at_case(0, step=40), 0),  # the same question again: the same answer
                 (state_at_case(5, step=90), 1), (state_at_case(5, trial=1), 0), (state_at_case(7, trial=1, step=3), 1)]  # fmt: skip
    answers = [ask(probe, msg, robot) for msg, robot in questions]
    found_any, last_trial = False, None
    for (msg, robot), answer in zip(questions[:3] + questions[4:], answers[:3] + answers[4:]):
        obs = observation_from_msg(msg)
        if last_trial is not None and obs.trial[0] != last_trial:
            tracker.end_trial([0])  # as the in-process team does when a trial ends
        last_trial = obs.trial[0]
        mask = np.zeros((1, 2), dtype=bool)
        mask[0, robot] = True
        before = tracker.active_case(0)
        action = int(tracker.suggest(obs, mask)[0, robot])
        case = tracker.active_case(0) or (before if action >= 0 else None)
        assert answer.has_action == (action >= 0)
        assert answer.action == (action if action >= 0 else ACTION_NONE)
        assert answer.found == (case is not None)
        if case is not None:
            found_any = True
            assert answer.case_id == case.case_id and answer.similarity == pytest.approx(case.similarity)
            assert list(answer.role_of_robot) == list(case.role_of_robot) and answer.cost == pytest.approx(case.cost)
            assert [list(seq.actions) for seq in answer.sequences] == [list(seq) for seq in case.sequences]
            assert len(answer.adapted_positions) == 2
        else:
            assert answer.reason
    assert found_any, "no question was answered from a case"
    assert answers[3] == answers[2]
    assert node.poll() is None


def test_malformed_requests_get_a_reason_and_the_node_keeps_serving(spawn, probe):
    node = spawn(*NODE)
    msg = state_at_case(0)
    msg.robots = msg.robots[:3]
    answer = ask(probe, msg, 0)
    assert not answer.found and not answer.has_action and "malformed" in answer.reason and "robots" in answer.reason
    bad = state_at_case(0)
    bad.ball.x = float("nan")
    answer = ask(probe, bad, 1)
    assert not answer.found and "ball.x" in answer.reason
    answer = ask(probe, state_at_case(0), 7)
    assert not answer.found and "robot_id 7" in answer.reason
    assert ask(probe, state_at_case(0), 0).found  # still serving
    assert node.poll() is None


def test_a_bad_case_file_stops_the_node_with_one_line(tmp_path):
    bad = tmp_path / "cases.yaml"
    bad.write_text("cases:\n  - id: 3\n    nonsense: [\n")
    for case_file in (bad, tmp_path / "missing.yaml"):
        result = subprocess.run([*NODE, "--ros-args", "-p", f"case_file:={case_file}"], capture_output=True, text=True,
                                timeout=60)  # fmt: skip
        assert result.returncode == 2, result.stderr
        lines = program_lines(result.stderr)
        assert len(lines) == 1 and lines[0].startswith("retrieval: cannot load case file") and str(case_file) in lines[0]


def test_the_node_publishes_each_deciding_states_suggestions_once_and_shares_them_with_the_service(spawn, probe):
    from cbharl_msgs.msg import CaseSuggestion, FieldState

    spawn(*NODE)
    suggestions = probe.record(CaseSuggestion, graph.CASE_SUGGESTION, graph.CASE_SUGGESTION_QOS)
    states = probe.node.create_publisher(FieldState, graph.FIELD_STATE, graph.FIELD_STATE_QOS)
    probe.spin_until(lambda: states.get_subscription_count() > 0 and probe.node.count_publishers(graph.CASE_SUGGESTION) > 0,
                     20, "the retrieval node")  # fmt: skip
    probe.spin_for(0.5)  # discovery both ways
    tracker = TeamCaseTracker(Retriever(load_case_base(), RetrievalConfig()), 1)

    def expected(msg, robots):
        obs, out = observation_from_msg(msg), []
        for robot in robots:
            mask = np.zeros((1, 2), dtype=bool)
            mask[0, robot] = True
            before = tracker.active_case(0)
            action = int(tracker.suggest(obs, mask)[0, robot])
            found = (tracker.active_case(0) or (before if action >= 0 else None)) is not None
            out.append((robot, found, action if action >= 0 else ACTION_NONE))
        return out

    both = state_at_case(0)  # both attackers decide at step 0
    states.publish(both)
    probe.spin_until(lambda: len(suggestions) >= 1, 10, "the first suggestions")
    msg = suggestions[0][1]
    want = expected(both, (0, 1))
    assert (msg.trial, msg.step) == (0, 0)
    assert list(zip(msg.robot_id, msg.found, msg.action)) == want and list(msg.decision_step) == [0, 0]
    assert any(found for _, found, _ in want)

    states.publish(both)  # republished (lockstep waits): the same answers, the case not moved on
    probe.spin_until(lambda: len(suggestions) >= 2, 10, "the republished state's suggestions")
    assert suggestions[1][1] == msg
    # The service asked in the same state gets the topic's answer, without moving the case on either.
    answer = ask(probe, both, 1)
    assert (answer.has_action, answer.action if answer.has_action else ACTION_NONE) == (want[1][2] != ACTION_NONE, want[1][2])

    later = state_at_case(0, step=40)
    later.robots[1].must_decide = False
    states.publish(later)
    probe.spin_until(lambda: len(suggestions) >= 3, 10, "attacker1's next suggestion")
    assert list(zip(suggestions[2][1].robot_id, suggestions[2][1].found, suggestions[2][1].action)) == expected(later, (0,))
    standing = state_at_case(0, step=41)  # realtime: attacker1 still decides in its decision of step 40
    standing.robots[0].decision_step = 40
    standing.robots[1].must_decide = False
    states.publish(standing)
    probe.spin_for(0.5)
    assert len(suggestions) == 3  # nothing new: that decision is answered
