"""A learner's decision protocol, without ROS: which state to decide in, when, with which suggestion.

The learner node (:mod:`cbharl_agents.ros.learner_node`) turns each message and timer into
one call of :class:`LearnerProtocol` and does what the protocol asks through its
:class:`Port` (publish a command, ask the retrieval service, arm a timer, log, publish a
trial's statistics). Time comes from a clock given at construction, so tests drive the
whole protocol in-process with fake messages and a fake clock.

The protocol, for one attacker (``agent``, a :class:`~cbharl_agents.agent.RobotAgent`):

* **states** (:meth:`LearnerProtocol.on_state`): the robot decides once per (trial,
  decision step), in the first state that shows the decision; re-published states are
  ignored. A trial's terminal state (``done``) makes the terminal update exactly once per
  trial and hands its statistics to :meth:`Port.trial_ended`; one without an outcome (a reset cut the
  trial short) drops the trial's last decision without an update, says so, and hands its statistics on
  too (the trial is not learned). A new trial counter is a new
  trial; a state of another trial while a decision is pending (its end never seen: the
  simulator restarted, the counter went back or moved on) drops that decision without an
  update, with a warning; a counter that goes back between trials is warned about too. A
  terminal state of another trial than the current one is ignored (a lockstep simulator
  sends the last trial's end again while it waits).
* **lost commands**: a state that still shows the decision answered, ``command_resend_period``
  after the command was sent, makes it send the same command again.
* **the team's suggestion** (``cbhaql``, ``cbr``): the retrieval node publishes, for each
  deciding state, the suggestion of each deciding robot (:meth:`LearnerProtocol.on_suggestion`);
  it is joined with the state by (trial, decision step), whichever comes first. The
  retrieval service remains the fallback (:meth:`LearnerProtocol.on_service_answer`):

  - ``lockstep``: the command waits for the suggestion (the simulator waits anyway), so a
    lockstep run is deterministic. Without one after ``retry_period`` the protocol asks
    ``/retrieve_case`` (which answers a repeated state with its first answer) and again
    every ``retry_period``, with a throttled warning saying whether the service is there;
  - ``realtime``: no suggestion within ``retrieval_timeout``, or no retrieval node on the
    graph (then at once), means no case for that decision (CB-HAQL: H = 0; CBR: the
    scripted default), with a throttled warning; a late suggestion is dropped. The first
    suggestion after such decisions is logged: cases are used again.

Pure Python: no rclpy.
"""

from __future__ import annotations

import collections
import dataclasses
import math
from typing import Callable, Protocol

from cbharl_agents.agent import LearnerNodeSettings, RobotAgent, TrialStats
from cbharl_cbr.tracker import NO_SUGGESTION
from cbharl_sim.vocabulary import ACTION_NONE, Outcome

WARNING_THROTTLE = 5.0  # [s] between two warnings of one kind about the suggestions
SUGGESTIONS_KEPT = 8  # suggestions that came before their state, kept until it comes


class Port(Protocol):
    """What the protocol asks of its node."""

    def observe(self, msg):
        """The observation of state ``msg`` (B = 1), or None for a malformed one (the node says so)."""

    def command(self, msg, action: int) -> None:
        """Publish the robot's command ``action`` for the (trial, step) of ``msg``."""

    def trial_ended(self, msg, stats: TrialStats) -> None:
        """The terminal update of the trial of ``msg`` is made: publish ``stats`` (and save a checkpoint if due)."""

    def suggestions_ready(self) -> bool:
        """Whether a retrieval node publishes suggestions (realtime: none means decide at once)."""

    def ask(self, msg):
        """Ask the retrieval service about state ``msg``; a token for :meth:`cancel`, None if the service is not there."""

    def cancel(self, token) -> None:
        """Forget the question ``token`` (its answer, if it comes, is not wanted)."""

    def arm_timer(self, delay: float) -> None:
        """Call :meth:`LearnerProtocol.on_timer` once, ``delay`` seconds from now (replacing an armed one)."""

    def disarm_timer(self) -> None:
        """Cancel the armed timer, if any."""

    def warn(self, text: str) -> None: ...

    def info(self, text: str) -> None: ...


@dataclasses.dataclass
class Window:
    """What the node reports on /diagnostics for the last period."""

    decisions: int = 0
    longest_wait: float = 0.0  # [s] state received -> command sent, the longest of the window
    without_case: int = 0  # realtime: decided without the team's suggestion
    retries: int = 0  # lockstep: questions asked of the service after retry_period


@dataclasses.dataclass
class Question:
    """A decision waiting for the team's suggestion."""

    decision: tuple[int, int]  # (trial, decision step)
    msg: object
    obs: object
    received: float  # clock time the state arrived
    retry_at: float = math.inf  # lockstep: clock time of the next question to the service
    deadline: float = math.inf  # realtime: clock time at which it is decided without a case
    token: object = None  # the question in flight to the service, if any


class LearnerProtocol:
    """One attacker's decision protocol; see the module docstring.

    ``settings`` returns the node's current :class:`LearnerNodeSettings` (they may change
    at runtime); ``service`` is the retrieval service's name, for the log.
    """

    def __init__(self, agent: RobotAgent, settings: Callable[[], LearnerNodeSettings], port: Port,
                 clock: Callable[[], float], service: str = "/retrieve_case") -> None:  # fmt: skip
        self.agent = agent
        self.settings = settings
        self.port = port
        self.clock = clock
        self.service = service
        self.lockstep = settings().mode == "lockstep"
        self.robot = agent.robot
        # What a checkpoint keeps (the node saves and restores these).
        self.trial: int | None = None  # trial of the last state seen
        self.ended = False  # the terminal update of self.trial is done
        self.answered: tuple[int, int] | None = None  # (trial, decision step) last commanded
        self.answered_action = -1
        self.answered_sent = -math.inf  # clock time its command was last sent (-inf: not by this process)
        self.question: Question | None = None
        self.window = Window()
        self._early: collections.OrderedDict[tuple[int, int], tuple[bool, int]] = collections.OrderedDict()
        self._without_case = False  # realtime: decisions were made without a suggestion since the last one
        self._warned: dict[str, float] = {}

    # ------------------------------------------------------------ inputs
    def on_state(self, msg) -> None:
        """A FieldState (any object with its fields: trial, step, done, robots[r].must_decide, .decision_step)."""
        received = self.clock()
        trial = int(msg.trial)
        if msg.done and trial != self.trial:
            return  # the end of a trial this robot is not in: a re-publication
        if trial != self.trial:
            self._new_trial(trial)
        if msg.done:
            if not self.ended and int(msg.outcome) == Outcome.NONE:
                self._end_cut_short(msg)
            elif not self.ended:
                obs = self.port.observe(msg)
                if obs is not None:
                    self._end_trial(msg, obs)
            return
        r = self.robot
        if len(msg.robots) <= r or not msg.robots[r].must_decide:
            return
        decision = (trial, int(msg.robots[r].decision_step))
        if decision == self.answered:
            if received - self.answered_sent >= self.settings().command_resend_period:  # still waiting: lost?
                self._send_command(msg, self.answered_action)
            return
        if self.question is not None and self.question.decision == decision:
            return  # waiting for its suggestion already
        self._drop_question()
        obs = self.port.observe(msg)
        if obs is None:
            return
        if not self.agent.needs_cases:
            self._decide(msg, obs, decision, NO_SUGGESTION, received)
            return
        self.agent.stats.retrieval_requests += 1
        q = Question(decision, msg, obs, received)
        early = self._early.pop(decision, None)
        if early is not None:  # the suggestion came first
            self._answer(q, *early)
            return
        self.question = q
        if self.lockstep:
            q.retry_at = received + self.settings().retry_period
        elif not self.port.suggestions_ready():
            # Realtime and no retrieval node: waiting for one would only keep the robot standing.
            self._decide_without_case(q, "the service is not available")
        else:
            timeout = self.settings().retrieval_timeout
            q.deadline = received + timeout
            self.port.arm_timer(timeout)

    def on_suggestion(self, msg) -> None:
        """A CaseSuggestion (trial and per entry robot_id, decision_step, found, action)."""
        trial = int(msg.trial)
        for i, robot in enumerate(msg.robot_id):
            if int(robot) != self.robot:
                continue
            decision = (trial, int(msg.decision_step[i]))
            found, action = bool(msg.found[i]), int(msg.action[i])
            q = self.question
            if q is not None and q.decision == decision:
                self._answer(q, found, action)
            elif decision != self.answered and (self.trial is None or trial != self.trial or not self.ended):
                # Its state has not come yet (or it is stale: then it is never looked up, and ages out).
                self._early[decision] = (found, action)
                while len(self._early) > SUGGESTIONS_KEPT:
                    self._early.popitem(last=False)
            # else: a decision made already (realtime: decided without it; or a republished state's answer)

    def on_service_answer(self, token, response) -> None:
        """The service's answer (``found``, ``has_action``, ``action``) to the question ``token``."""
        q = self.question
        if q is None or token is not q.token or response is None:
            return  # late (realtime timeout), stale, or a superseded question
        self._answer(q, bool(response.found), int(response.action) if response.has_action else ACTION_NONE)

    def on_timer(self) -> None:
        """The armed timer (realtime) or the node's periodic watchdog (lockstep) fired."""
        q = self.question
        if q is None:
            return
        now = self.clock()
        if not self.lockstep:
            if now >= q.deadline:
                self._drop_question()
                self._decide_without_case(q, f"no answer within {self.settings().retrieval_timeout:g} s")
            elif q.deadline != math.inf:
                self.port.arm_timer(q.deadline - now)  # early (a coarse timer): wait for the rest
            return
        if now < q.retry_at:
            return
        q.retry_at = now + self.settings().retry_period
        self.agent.stats.retrieval_retries += 1
        self.window.retries += 1
        if q.token is not None:
            self.port.cancel(q.token)
        q.token = self.port.ask(q.msg)
        self._warn_throttled(
            "retry" if q.token is not None else "no service",  # each said, whichever came first
            f"no suggestion for trial {q.decision[0]} step {q.decision[1]} after {now - q.received:.1f} s: "
            + (f"asking {self.service}" if q.token is not None
               else "the service is not available; waiting for it (the simulator waits too)"),
        )  # fmt: skip

    def take_window(self) -> Window:
        """The diagnostics of the period that ends now (a new one starts)."""
        window, self.window = self.window, Window()
        return window

    # ------------------------------------------------------------ trials
    def _new_trial(self, trial: int) -> None:
        if self.trial is not None and not self.ended and self.agent.in_trial:
            went = "went back" if trial < self.trial else "moved on"
            self.port.warn(
                f"trial {self.trial} ended unseen (the trial counter {went} to {trial}; the simulator restarted?): "
                "its last decision is dropped without an update"
            )
            self.agent.abandon_trial()
        elif self.trial is not None and trial < self.trial:
            # Between trials nothing is lost, but the numbering starts again: say so whenever it happens.
            self.port.warn(f"the trial counter went back to {trial} after trial {self.trial} (the simulator restarted?)")
        self._drop_question()
        for decision in [d for d in self._early if d[0] != trial]:
            del self._early[decision]
        self.trial = trial
        self.ended = False

    def _end_cut_short(self, msg) -> None:
        """A terminal state without an outcome: a reset (``/simulator/reset_trial``) cut the trial short. No outcome
        of play to learn from: its last decision is dropped without an update, and the trial is not learned."""
        self._drop_question()
        self.ended = True
        stats = self.agent.stats
        stats.trial_return = float(msg.trial_return)
        self.agent.abandon_trial()
        self.port.info(f"trial {self.trial} was cut short by a reset of the simulator (~/reset_trial) at step {int(msg.step)}: "
                       "its last decision is dropped without an update")  # fmt: skip
        self.port.trial_ended(msg, stats)

    def _end_trial(self, msg, obs) -> None:
        self._drop_question()
        self.ended = True
        self.port.trial_ended(msg, self.agent.end_trial(obs))

    # ------------------------------------------------------------ deciding
    def _answer(self, q: Question, found: bool, action: int) -> None:
        self._drop_question()
        stats = self.agent.stats
        stats.retrieval_seconds += self.clock() - q.received
        stats.retrieval_answers += 1
        stats.cases_found += int(found)
        if self._without_case:
            self._without_case = False
            self.port.info(f"{self.service} answers again: deciding with cases")
        self._decide(q.msg, q.obs, q.decision, NO_SUGGESTION if action == ACTION_NONE else action, q.received)

    def _decide_without_case(self, q: Question, why: str) -> None:
        """Realtime: decide ``q`` with no suggestion (CB-HAQL: H = 0; CBR: the scripted default)."""
        self.question = None
        self.agent.stats.retrieval_timeouts += 1
        self.window.without_case += 1
        self._without_case = True
        self._warn_throttled("without case", f"{self.service}: {why}: deciding without a case")
        self._decide(q.msg, q.obs, q.decision, NO_SUGGESTION, q.received)

    def _decide(self, msg, obs, decision: tuple[int, int], suggestion: int, received: float) -> None:
        action = self.agent.decide(obs, suggestion)
        self.answered = decision
        self.answered_action = action
        self._send_command(msg, action)
        wait = self.clock() - received
        self.agent.stats.decision_seconds += wait
        self.window.decisions += 1
        self.window.longest_wait = max(self.window.longest_wait, wait)

    def _send_command(self, msg, action: int) -> None:
        self.port.command(msg, int(action))
        self.answered_sent = self.clock()

    def _drop_question(self) -> None:
        q = self.question
        if q is None:
            return
        self.question = None
        if q.deadline != math.inf:
            self.port.disarm_timer()
        if q.token is not None:
            self.port.cancel(q.token)

    def _warn_throttled(self, kind: str, text: str) -> None:
        now = self.clock()
        if now - self._warned.get(kind, -math.inf) >= WARNING_THROTTLE:
            self._warned[kind] = now
            self.port.warn(text)
