"""The learner's decision protocol in-process: fake messages, a fake clock, a fake port (no ROS)."""

from __future__ import annotations

import dataclasses
import types

import pytest

from cbharl_agents.agent import LearnerNodeSettings, TrialStats
from cbharl_agents.learner_protocol import WARNING_THROTTLE, LearnerProtocol
from cbharl_cbr.tracker import NO_SUGGESTION
from cbharl_sim.vocabulary import ACTION_NONE, Action, Outcome

pytestmark = pytest.mark.unit

ROBOT = 0


class FakeAgent:
    """Records decisions; a decision's action is its suggestion, or WAIT without one."""

    def __init__(self, needs_cases: bool = True) -> None:
        self.robot = ROBOT
        self.needs_cases = needs_cases
        self.decisions: list[tuple[object, int]] = []
        self.ends: list[object] = []
        self.abandoned = 0
        self.stats = TrialStats()
        self.trials = 0

    @property
    def in_trial(self) -> bool:
        return self.stats.decisions > 0

    def decide(self, obs, suggestion: int = NO_SUGGESTION) -> int:
        self.decisions.append((obs, suggestion))
        self.stats.decisions += 1
        return int(Action.WAIT) if suggestion == NO_SUGGESTION else suggestion

    def end_trial(self, obs) -> TrialStats:
        self.ends.append(obs)
        stats, self.stats = self.stats, TrialStats()
        self.trials += 1
        return stats

    def abandon_trial(self) -> None:
        self.abandoned += 1
        self.stats = TrialStats()


class FakePort:
    def __init__(self) -> None:
        self.commands: list[tuple[int, int, int]] = []  # (trial, step, action)
        self.ended: list[tuple[int, TrialStats]] = []
        self.asked: list[object] = []
        self.cancelled: list[object] = []
        self.timer: float | None = None  # delay of the armed timer
        self.warnings: list[str] = []
        self.infos: list[str] = []
        self.service_there = True
        self.publisher_there = True

    def observe(self, msg):
        return None if getattr(msg, "malformed", False) else ("obs", msg.trial, msg.step)

    def command(self, msg, action: int) -> None:
        self.commands.append((msg.trial, msg.step, action))

    def trial_ended(self, msg, stats: TrialStats) -> None:
        self.ended.append((msg.trial, stats))

    def suggestions_ready(self) -> bool:
        return self.publisher_there

    def ask(self, msg):
        if not self.service_there:
            return None
        token = object()
        self.asked.append((token, msg))
        return token

    def cancel(self, token) -> None:
        self.cancelled.append(token)

    def arm_timer(self, delay: float) -> None:
        self.timer = delay

    def disarm_timer(self) -> None:
        self.timer = None

    def warn(self, text: str) -> None:
        self.warnings.append(text)

    def info(self, text: str) -> None:
        self.infos.append(text)


class Clock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def state(trial: int, step: int, deciding: bool = True, decision_step: int | None = None, done: bool = False):
    robot = types.SimpleNamespace(must_decide=deciding, decision_step=step if decision_step is None else decision_step)
    other = types.SimpleNamespace(must_decide=False, decision_step=0)
    return types.SimpleNamespace(trial=trial, step=step, done=done, robots=[robot, other, other, other],
                                 outcome=int(Outcome.GOAL) if done else 0)  # fmt: skip


def suggestion(trial: int, decision_step: int, action: int, found: bool = True, robot: int = ROBOT):
    return types.SimpleNamespace(trial=trial, step=decision_step, robot_id=[robot], decision_step=[decision_step],
                                 found=[found], action=[action])  # fmt: skip


def make(mode: str = "lockstep", needs_cases: bool = True, **settings):
    st = dataclasses.replace(LearnerNodeSettings(), mode=mode, **settings)
    agent, port, clock = FakeAgent(needs_cases), FakePort(), Clock()
    return LearnerProtocol(agent, lambda: st, port, clock), agent, port, clock


def test_a_state_then_its_suggestion_decides_once_with_the_suggestion():
    p, agent, port, clock = make()
    p.on_state(state(0, 0))
    assert port.commands == [] and p.question is not None
    clock.now += 0.001
    p.on_suggestion(suggestion(0, 0, int(Action.GET_BALL)))
    assert port.commands == [(0, 0, int(Action.GET_BALL))]
    assert agent.stats.retrieval_requests == 1 and agent.stats.cases_found == 1 and agent.stats.retrieval_answers == 1
    assert agent.stats.retrieval_seconds == pytest.approx(0.001)
    p.on_state(state(0, 0))  # republished: nothing more
    p.on_suggestion(suggestion(0, 0, int(Action.GET_BALL)))  # republished: nothing more
    assert len(port.commands) == 1 and len(agent.decisions) == 1


def test_a_suggestion_that_comes_before_its_state_is_kept_for_it():
    p, agent, port, _ = make()
    p.on_suggestion(suggestion(0, 0, int(Action.SUPPORT)))
    p.on_suggestion(suggestion(0, 0, int(Action.PASS), robot=1))  # the other robot's: ignored
    p.on_state(state(0, 0))
    assert port.commands == [(0, 0, int(Action.SUPPORT))] and p.question is None


def test_no_suggestion_means_h_0_and_counts_no_case():
    p, agent, port, _ = make()
    p.on_state(state(0, 0))
    p.on_suggestion(suggestion(0, 0, ACTION_NONE, found=False))
    assert agent.decisions[-1][1] == NO_SUGGESTION and agent.stats.cases_found == 0


def test_algorithms_without_cases_decide_at_once():
    p, agent, port, _ = make(needs_cases=False)
    p.on_state(state(0, 0))
    assert port.commands == [(0, 0, int(Action.WAIT))] and agent.stats.retrieval_requests == 0


def test_a_command_is_sent_again_after_command_resend_period_while_the_state_shows_the_decision():
    p, agent, port, clock = make(needs_cases=False, command_resend_period=0.5)
    p.on_state(state(0, 0))
    clock.now += 0.4
    p.on_state(state(0, 0))
    assert len(port.commands) == 1
    clock.now += 0.1
    p.on_state(state(0, 0))
    assert port.commands == [(0, 0, int(Action.WAIT))] * 2 and len(agent.decisions) == 1
    p.on_state(state(0, 0))  # just re-sent: not again
    assert len(port.commands) == 2


def test_lockstep_asks_the_service_after_retry_period_and_again_and_takes_its_answer():
    p, agent, port, clock = make(retry_period=1.0)
    p.on_state(state(0, 7))
    clock.now += 0.9
    p.on_timer()
    assert port.asked == [] and port.commands == []
    clock.now += 0.1
    p.on_timer()
    assert len(port.asked) == 1 and agent.stats.retrieval_retries == 1 and p.window.retries == 1
    assert len(port.warnings) == 1 and "asking /retrieve_case" in port.warnings[0]
    first = port.asked[0][0]
    clock.now += 1.0
    p.on_timer()  # again: the first question is given up
    assert len(port.asked) == 2 and port.cancelled == [first] and agent.stats.retrieval_retries == 2
    assert len(port.warnings) == 1  # throttled
    answer = types.SimpleNamespace(found=True, has_action=True, action=int(Action.KICK_TO_GOAL))
    p.on_service_answer(first, answer)  # the superseded question's answer: dropped
    assert port.commands == []
    p.on_service_answer(port.asked[1][0], answer)
    assert port.commands == [(0, 7, int(Action.KICK_TO_GOAL))] and agent.stats.retrieval_timeouts == 0
    p.on_suggestion(suggestion(0, 7, int(Action.PASS)))  # the topic's answer after all: the decision is made
    assert len(port.commands) == 1


def test_lockstep_waits_for_a_service_that_is_not_there_and_says_so():
    p, agent, port, clock = make(retry_period=0.3)
    port.service_there = False
    p.on_state(state(0, 0))
    for _ in range(10):
        clock.now += 0.3
        p.on_timer()
    assert port.commands == [] and agent.stats.retrieval_retries == 10 and agent.stats.retrieval_timeouts == 0
    assert "the service is not available; waiting for it" in port.warnings[0]
    p.on_suggestion(suggestion(0, 0, int(Action.GET_BALL)))  # a new retrieval node answers the republished state
    assert port.commands == [(0, 0, int(Action.GET_BALL))]


def test_a_service_that_goes_away_is_said_even_right_after_a_retry_warning():
    p, agent, port, clock = make(retry_period=0.3)
    p.on_state(state(0, 0))
    clock.now += 0.3
    p.on_timer()  # no suggestion: asks the service (warned)
    port.service_there = False
    clock.now += 0.3
    p.on_timer()  # within the warnings' throttle period, but a different news
    assert "asking" in port.warnings[0] and "the service is not available; waiting for it" in port.warnings[1]


def test_realtime_decides_without_a_case_after_retrieval_timeout_and_drops_the_late_answer():
    p, agent, port, clock = make("realtime", retrieval_timeout=0.05)
    p.on_state(state(0, 3))
    assert port.timer == pytest.approx(0.05)
    clock.now += 0.04
    p.on_timer()  # early: armed again for the rest
    assert port.commands == [] and port.timer == pytest.approx(0.01)
    clock.now += 0.01
    p.on_timer()
    assert port.commands == [(0, 3, int(Action.WAIT))] and agent.decisions[-1][1] == NO_SUGGESTION
    assert agent.stats.retrieval_timeouts == 1 and p.window.without_case == 1
    assert "no answer within 0.05 s: deciding without a case" in port.warnings[-1]
    p.on_suggestion(suggestion(0, 3, int(Action.PASS)))  # late: dropped
    assert len(port.commands) == 1 and len(agent.decisions) == 1
    # Throttled warnings; the first suggestion in time afterwards is said.
    for step in (10, 20):
        clock.now += 1.0
        p.on_state(state(0, step))
        clock.now += 0.05
        p.on_timer()
    assert len(port.warnings) == 1 and agent.stats.retrieval_timeouts == 3
    p.on_state(state(0, 30))
    p.on_suggestion(suggestion(0, 30, int(Action.DRIBBLE_TO_GOAL)))
    assert port.commands[-1] == (0, 30, int(Action.DRIBBLE_TO_GOAL)) and port.timer is None
    assert port.infos == ["/retrieve_case answers again: deciding with cases"]
    clock.now += WARNING_THROTTLE
    p.on_state(state(0, 40))
    clock.now += 0.05
    p.on_timer()
    assert len(port.warnings) == 2


def test_realtime_without_a_retrieval_node_decides_at_once():
    p, agent, port, _ = make("realtime")
    port.publisher_there = False
    p.on_state(state(0, 0))
    assert port.commands == [(0, 0, int(Action.WAIT))] and port.timer is None
    assert agent.stats.retrieval_timeouts == 1 and agent.stats.retrieval_requests == 1
    assert "the service is not available" in port.warnings[0]


def test_realtime_a_decision_is_made_once_across_the_states_that_show_it():
    p, agent, port, clock = make("realtime")
    p.on_state(state(0, 5))
    p.on_state(state(0, 6, decision_step=5))  # the robot stands still: the same decision
    p.on_suggestion(suggestion(0, 5, int(Action.GET_BALL)))
    p.on_state(state(0, 7, decision_step=5))
    assert port.commands == [(0, 5, int(Action.GET_BALL))]


def test_the_terminal_state_ends_the_trial_once_and_a_republished_one_is_ignored():
    p, agent, port, _ = make(needs_cases=False)
    p.on_state(state(0, 0))
    p.on_state(state(0, 40, deciding=False, done=True))
    p.on_state(state(0, 40, deciding=False, done=True))
    assert [t for t, _ in port.ended] == [0] and len(agent.ends) == 1
    p.on_state(state(1, 0))
    p.on_state(state(0, 40, deciding=False, done=True))  # the last trial's end again (lockstep waits): ignored
    assert len(agent.ends) == 1 and port.commands[-1][:2] == (1, 0)


def test_a_pending_question_is_dropped_at_its_trials_end():
    p, agent, port, clock = make()
    p.on_state(state(0, 10))
    clock.now += 1.0
    p.on_timer()
    token = port.asked[0][0]
    p.on_state(state(0, 11, deciding=False, done=True))
    assert p.question is None and port.cancelled == [token] and len(agent.ends) == 1
    p.on_service_answer(token, types.SimpleNamespace(found=True, has_action=True, action=1))
    assert port.commands == []


@pytest.mark.parametrize("new_trial, went", [(0, "went back"), (9, "moved on")])
def test_a_trial_counter_that_changes_mid_trial_drops_the_decision_without_an_update(new_trial, went):
    p, agent, port, _ = make(needs_cases=False)
    p.on_state(state(5, 0))
    p.on_state(state(new_trial, 0))
    assert agent.abandoned == 1 and not agent.ends
    assert f"trial 5 ended unseen (the trial counter {went} to {new_trial}" in port.warnings[0]
    assert port.commands[-1][:2] == (new_trial, 0)


def test_a_trial_counter_that_goes_back_between_trials_is_said():
    p, agent, port, _ = make(needs_cases=False)
    p.on_state(state(5, 0))
    p.on_state(state(5, 30, deciding=False, done=True))
    p.on_state(state(0, 0))
    assert agent.abandoned == 0 and "the trial counter went back to 0 after trial 5" in port.warnings[0]
    p.on_state(state(0, 20, deciding=False, done=True))
    p.on_state(state(1, 0))  # moving on between trials: nothing to say
    assert len(port.warnings) == 1


def test_a_suggestion_of_another_trial_is_not_used_for_this_one():
    p, agent, port, _ = make()
    p.on_suggestion(suggestion(3, 0, int(Action.PASS)))  # e.g. the simulator restarted since
    p.on_state(state(0, 0))
    assert port.commands == [] and p.question is not None
    p.on_suggestion(suggestion(0, 0, int(Action.GET_BALL)))
    assert port.commands == [(0, 0, int(Action.GET_BALL))]


def test_a_malformed_state_is_skipped():
    p, agent, port, _ = make()
    bad = state(0, 0)
    bad.malformed = True
    p.on_state(bad)
    assert p.question is None and agent.stats.retrieval_requests == 0
    p.on_state(state(0, 0))
    assert p.question is not None


def test_the_diagnostics_window_starts_again_when_taken():
    p, agent, port, clock = make(needs_cases=False)
    p.on_state(state(0, 0))
    w = p.take_window()
    assert w.decisions == 1 and p.window.decisions == 0


def test_a_trial_cut_short_by_a_reset_drops_its_decision_knowingly_and_is_reported():
    """Issue 22: the simulator's terminal state without an outcome (a reset): no "the simulator restarted?" warning,
    no update, the trial's statistics handed on (its row in trials.csv), and the next trial goes on."""
    p, agent, port, clock = make(needs_cases=False)
    p.on_state(state(5, 0))
    assert port.commands
    cut = state(5, 7, deciding=False, done=True)
    cut.outcome, cut.trial_return = 0, 0.0
    p.on_state(cut)
    p.on_state(state(6, 0))
    assert port.warnings == [] and agent.ends == [] and agent.abandoned == 1 and agent.trials == 0
    assert [trial for trial, _ in port.ended] == [5] and port.ended[0][1].outcome == 0
    assert any("trial 5 was cut short by a reset of the simulator (~/reset_trial) at step 7" in line for line in port.infos), port.infos
    assert port.commands[-1][:2] == (6, 0)
