"""The CBR retrieval service: the team's active case (:class:`~cbharl_cbr.tracker.TeamCaseTracker`) on the graph.

Serves ``/retrieve_case`` (``cbharl_msgs/srv/RetrieveCase``) over the case base of
parameter ``case_file`` (empty: the installed file, ``casebase.default_case_file()``),
with the thresholds of :class:`~cbharl_cbr.retrieval.RetrievalConfig` as parameters.
One tracker, ``B = 1``: both attackers of the field share the team's active case.

Each request is one robot asking in the state it decides in. The answer is
``tracker.suggest(obs, mask of the asking robot)``, exactly what the in-process
:class:`~cbharl_agents.heuristics.CaseHeuristic` asks, so the graph and the experiment
engine see the same suggestions (the tracker makes them independent of the order in
which the two robots of a tick ask). The answer carries:

* ``found``: the answer comes from a case: the case active when the robot asked, or
  the one retrieved for it. ``case_id``, ``similarity``, ``cost``, ``role_of_robot``,
  the per-role ``sequences`` and ``adapted_positions`` describe that case, also when
  this answer used up its last action (the case then ends: the next decision retrieves
  anew). Otherwise ``reason`` says why there is none (the tracker's reason, or the
  malformed state);
* ``has_action``/``action``: the asking robot's suggested action now, or
  ``ACTION_NONE`` (its role's sequence is used up, or no case).

Trials: a request of another trial than the previous request first ends the previous
trial's case (``tracker.end_trial``, as the in-process team does when a trial ends); a
simulator restart (the trial counter going back) is just another trial.

Asking twice is safe: a request equal to the robot's previous one (same robot, same
state message, as a learner sends when it re-asks after a lost answer) gets the same
answer again without advancing the case.

The same answers without a round trip: the node also subscribes ``/field_state`` and,
for each state in which attackers must decide, publishes their answers on
``/case_suggestion`` (``cbharl_msgs/msg/CaseSuggestion``: per deciding robot its
decision step, ``found`` and ``action``), which the learners join with the state. Each
robot's decision (trial, decision step) is answered once, at the first state that shows
it, exactly as if that robot had asked the service in that state (robot attacker1
first; the tracker makes the order irrelevant); the state published again while a
lockstep simulator waits gets the same answers again, and a later state of the same
decision (realtime: the robot stands still) none. Both paths share the per-robot
memory of the last question: a learner that falls back to the service with the state
already answered on the topic gets the topic's answer, and the other way round.

A malformed state gets ``found = false`` with the reason; it never stops the node.
A case file that does not load stops the node at start with one line.
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np
from cbharl_msgs.msg import ActionSequence, CaseSuggestion, FieldState
from cbharl_msgs.srv import RetrieveCase
from geometry_msgs.msg import Point
from rclpy.node import Node

from cbharl_cbr import casebase
from cbharl_cbr.retrieval import RetrievalConfig, RetrievalNodeSettings, Retriever
from cbharl_cbr.tracker import NO_SUGGESTION, ActiveCase, TeamCaseTracker
from cbharl_framework.ros import graph
from cbharl_sim.ros.convert import MalformedState, observation_from_msg
from cbharl_framework.ros.params import ParameterBinding
from cbharl_framework.ros.run import Component, run_nodes
from cbharl_framework.settings import SettingError
from cbharl_sim.vocabulary import ACTION_NONE, N_ATTACKERS, ROBOT_NAMES


LARGE_CASE_FILE = 2**20  # [bytes] a case file larger than this is announced before it loads (the shipped one: 20 kB)


@dataclasses.dataclass(frozen=True)
class _Answer:
    """One robot's answer: the case it came from (None: no case), why there is none, its suggested action."""

    case: ActiveCase | None
    reason: str
    action: int  # NO_SUGGESTION: none


class CaseBaseError(RuntimeError):
    """The case file could not be loaded; the message is one line."""


def load_cases(case_file: str):
    """(case base, path) of ``case_file`` or of the installed default; :class:`CaseBaseError` if it does not load."""
    try:
        path = case_file or str(casebase.default_case_file())
    except Exception as err:  # noqa: BLE001 - no installed file: report it as a start-up error
        raise CaseBaseError(f"no case_file given and no installed case file: {err}") from None
    try:
        return casebase.load_case_base(path), path
    except Exception as err:  # noqa: BLE001 - whatever the loader raises, one line
        errors = [" ".join(str(e).split()) for e in getattr(err, "errors", ())] or [" ".join(str(err).split())]
        text = (errors[0] or type(err).__name__) + (f" (and {len(errors) - 1} more mistakes)" if len(errors) > 1 else "")
        raise CaseBaseError(f"cannot load case file {path}: {text}") from None


class RetrievalNode(Node):
    def __init__(self, **options) -> None:
        super().__init__(graph.RETRIEVAL_NODE, **options)  # options: rclpy's, e.g. cli_args in a container
        self._settings = ParameterBinding(self, RetrievalNodeSettings)
        self._config = ParameterBinding(self, RetrievalConfig, self._on_config)
        self._announce_large_file(self._settings.value.case_file)
        case_base, path = load_cases(self._settings.value.case_file)
        self._case_base = case_base
        self._tracker = TeamCaseTracker(Retriever(case_base, self._config.value), 1)
        self.get_logger().info("loading the retrieval kernel ...")  # numba: compiled once, then loaded from its cache
        self._tracker.warm_up()
        self._trial: int | None = None  # trial of the previous question
        # Per robot: (state, _Answer, asked through the service) of its last question, for a repeated one.
        self._last: list[tuple | None] = [None] * N_ATTACKERS
        # Per robot: ((trial, decision step), step of the state, _Answer) last answered on the topic.
        self._decided: list[tuple | None] = [None] * N_ATTACKERS
        self._mask = np.zeros((1, N_ATTACKERS), dtype=bool)
        self.create_service(RetrieveCase, graph.RETRIEVE_CASE, self._on_request)
        self._suggestion_pub = self.create_publisher(CaseSuggestion, graph.CASE_SUGGESTION, graph.CASE_SUGGESTION_QOS)
        self.create_subscription(FieldState, graph.FIELD_STATE, self._on_state, graph.FIELD_STATE_QOS)
        written = sum("@" not in case_id for case_id in case_base.ids)
        self.get_logger().info(
            f"retrieval: {len(case_base)} cases ({written} hand-written, {len(case_base)} with their symmetries) from {path}"
        )

    def _announce_large_file(self, case_file: str) -> None:
        """Say that a large case file is loading (seconds to minutes), so that a wait at start is explained."""
        try:
            size = os.path.getsize(case_file) if case_file else 0
        except OSError:
            return  # the loader says what is wrong with it
        if size > LARGE_CASE_FILE:
            self.get_logger().info(f"loading case file {case_file} ({size / 2**20:.1f} MiB)")

    def say_stopping(self) -> None:
        """Say that the node stops (a large case base takes a while to release: a SIGTERM is not ignored)."""
        self.get_logger().info(f"stopping: releasing the {len(self._case_base)} cases (seconds, for a large case base)")

    def _on_config(self, config: RetrievalConfig) -> None:
        # New thresholds, same case base and the same active case.
        self._tracker.retriever = Retriever(self._case_base, config)
        self._last = [None] * N_ATTACKERS  # (the topic's decisions stay answered: a republished state must not advance the case)

    def _on_request(self, request: RetrieveCase.Request, response: RetrieveCase.Response) -> RetrieveCase.Response:
        robot = int(request.robot_id)
        response.action = ACTION_NONE
        if robot >= N_ATTACKERS:
            response.reason = f"robot_id {robot} is not an attacker (0..{N_ATTACKERS - 1})"
            return response
        last = self._last[robot]
        if last is not None and last[0] == request.state:
            return self._fill(response, last[1])  # the same question again: the same answer
        try:
            obs = observation_from_msg(request.state)
        except MalformedState as err:
            response.reason = f"malformed state: {err}"
            self.get_logger().warn(f"{ROBOT_NAMES[robot]} asked with a malformed state: {err}", throttle_duration_sec=1.0)
            return response
        answer = self._answer(obs, robot)
        self._last[robot] = (request.state, answer, True)
        return self._fill(response, answer)

    def _on_state(self, msg: FieldState) -> None:
        """Publish the answers of the attackers that must decide in ``msg`` (each decision once; a republished state again)."""
        if msg.done or len(msg.robots) < N_ATTACKERS:
            return  # cheap checks first: most states need nothing (a malformed one is the learners' to report)
        trial, step = int(msg.trial), int(msg.step)
        out = None
        obs = None
        for robot in range(N_ATTACKERS):
            state = msg.robots[robot]
            if not state.must_decide:
                continue
            decision = (trial, int(state.decision_step))
            decided = self._decided[robot]
            if decided is not None and decided[0] == decision:
                if decided[1] != step:
                    continue  # a later state of a decision already answered (realtime): nothing new
                answer = decided[2]  # the same state again (a lockstep simulator waits): the same answer
            else:
                last = self._last[robot]
                if last is not None and last[2] and last[0] == msg:
                    answer = last[1]  # asked through the service in this very state already
                else:
                    if obs is None:
                        try:
                            obs = observation_from_msg(msg)
                        except MalformedState as err:
                            self.get_logger().warn(f"ignoring a malformed field state: {err}", throttle_duration_sec=1.0)
                            return
                    answer = self._answer(obs, robot)
                    self._last[robot] = (msg, answer, False)
                self._decided[robot] = (decision, step, answer)
            if out is None:
                out = CaseSuggestion(header=msg.header, trial=trial, step=step)
            out.robot_id.append(robot)
            out.decision_step.append(decision[1])
            out.found.append(answer.case is not None)
            out.action.append(ACTION_NONE if answer.action == NO_SUGGESTION else answer.action)
        if out is not None:
            self._suggestion_pub.publish(out)

    def _answer(self, obs, robot: int) -> _Answer:
        """``tracker.suggest(obs, mask of robot)``, as CaseHeuristic asks it in-process; a new trial first ends the case."""
        tracker = self._tracker
        trial = int(obs.trial[0])
        if self._trial is not None and trial != self._trial:
            tracker.end_trial([0])  # the previous trial ended (or the simulator restarted)
        self._trial = trial
        before = tracker.active_case(0)
        self._mask[0] = False
        self._mask[0, robot] = True
        action = int(tracker.suggest(obs, self._mask)[0, robot])
        # The case that answered: still active, or used up by this very answer.
        case = tracker.active_case(0) or (before if action != NO_SUGGESTION else None)
        return _Answer(case, "" if case is not None else tracker.reason(0) or "no case", action)

    @staticmethod
    def _fill(response: RetrieveCase.Response, answer: _Answer) -> RetrieveCase.Response:
        case = answer.case
        if case is not None:
            response.found = True
            response.case_id = case.case_id
            response.similarity = case.similarity
            response.cost = case.cost
            response.role_of_robot = [int(role) for role in case.role_of_robot]
            response.sequences = [ActionSequence(actions=[int(a) for a in seq]) for seq in case.sequences]
            response.adapted_positions = [Point(x=float(x), y=float(y), z=0.0) for x, y in case.adapted_positions]
        else:
            response.reason = answer.reason
        if answer.action != NO_SUGGESTION:
            response.has_action = True
            response.action = answer.action
        return response


#: How a program runs this node (alone: :func:`main`; with others: ``cbharl_framework.ros.container``).
COMPONENT = Component("retrieval", RetrievalNode, bad_start_errors=(SettingError, CaseBaseError),
                      before_destroy=RetrievalNode.say_stopping)


def main(args: list[str] | None = None) -> None:
    run_nodes(COMPONENT.program, [COMPONENT], args)


if __name__ == "__main__":
    main()
