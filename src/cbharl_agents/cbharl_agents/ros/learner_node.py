"""A learner node: one attacker's Q-learning, HAQL, CB-HAQL or CBR player on the graph.

Run one per attacker, in the robot's namespace (``--ros-args -r __ns:=/attacker1``;
the robot is the namespace's last part). It subscribes ``/field_state``; when its
robot must decide (once per (trial, decision step)) it makes its
:class:`~cbharl_agents.agent.RobotAgent` decision and publishes the command on its
relative ``command`` topic, answering the (trial, step) of that state. On a trial's
terminal state (``done``) it makes the terminal update, exactly once per trial, and
publishes the trial's statistics on its relative ``learning_stats`` topic
(``cbharl_msgs/msg/LearningStats``).

``cbhaql`` and ``cbr`` ask ``/retrieve_case`` first, without blocking the executor
(``call_async`` and a done callback):

* ``lockstep``: the command waits for the answer (the simulator waits for the
  command anyway), so a lockstep run is deterministic and equals the in-process
  team. An answer missing after ``retry_period`` is asked for again; the service
  answers a repeated question with its first answer, so a lost request or answer
  (or a service that appeared late) changes nothing.
* ``realtime``: an answer later than ``retrieval_timeout`` means no case for that
  decision (CB-HAQL: H = 0; CBR: the scripted default); the late answer is dropped
  and counted in ``retrieval_timeouts``. The service has still moved the case on by
  that action, so realtime runs are not reproducible (they are for watching).

A new trial counter is a new trial; a state of another trial while a decision is
pending (its terminal state was never seen, e.g. the simulator restarted and its
trial went back to 0) drops that decision without an update, with a warning.

Parameters: :class:`~cbharl_agents.agent.LearnerNodeSettings` (algorithm, seed,
session, mode, retrieval_timeout, retry_period, checkpoint_dir, checkpoint_every,
resume) and :class:`~cbharl_agents.learner.LearnerConfig`. Checkpoints
(:mod:`cbharl_agents.checkpoint`, ``<checkpoint_dir>/<robot>.ckpt``) are saved
every ``checkpoint_every`` trials and at shutdown (``cbr`` learns nothing and saves
none), and loaded at start with ``resume``; a bad one stops the node with one line.
"""

from __future__ import annotations

import dataclasses
import os
import pathlib
import time

import rclpy
from cbharl_msgs.msg import FieldState, LearningStats, RobotCommand
from cbharl_msgs.srv import RetrieveCase
from rcl_interfaces.srv import GetParameters
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from cbharl_agents import checkpoint
from cbharl_agents.agent import LearnerNodeSettings, RobotAgent
from cbharl_agents.checkpoint import CheckpointError
from cbharl_agents.learner import LearnerConfig
from cbharl_cbr.tracker import NO_SUGGESTION
from cbharl_sim import ros_env
from cbharl_sim.ros import graph
from cbharl_sim.ros.convert import MalformedState, observation_from_msg
from cbharl_sim.ros.params import ParameterBinding, exit_on_setting_error
from cbharl_sim.ros.scripted_attacker_node import robot_index
from cbharl_sim.settings import SettingError
from cbharl_sim.vocabulary import ROBOT_NAMES, Outcome

WATCHDOG_PERIOD = 0.1  # [s] lockstep: how often an unanswered question is checked for retry_period


@dataclasses.dataclass
class _Question:
    """A decision waiting for the retrieval service."""

    decision: tuple[int, int]  # (trial, decision step)
    msg: FieldState
    obs: object
    request: RetrieveCase.Request
    received: float  # monotonic time the state arrived
    sent: float = 0.0  # monotonic time of the last send; 0: not sent yet (no service)
    future: object = None
    timer: object = None  # realtime: the timeout timer


class LearnerNode(Node):
    def __init__(self) -> None:
        super().__init__("learner")
        self._settings = ParameterBinding(self, LearnerNodeSettings)
        self._config = ParameterBinding(self, LearnerConfig, self._on_config)
        st = self._settings.value
        self._robot = robot_index(self.get_namespace())
        self._name = ROBOT_NAMES[self._robot]
        self._lockstep = st.mode == "lockstep"
        self._agent = RobotAgent(st.algorithm, self._robot, self._config.value, st.seed, st.session)
        self._agent.warm_up()
        self._commit = checkpoint.git_commit()
        self._checkpoint_path = (
            pathlib.Path(st.checkpoint_dir) / f"{self._name}.ckpt" if st.checkpoint_dir and self._agent.learner else None
        )
        self._trial: int | None = None  # trial of the last state seen
        self._ended = False  # the terminal update of self._trial is done
        self._answered: tuple[int, int] | None = None  # (trial, decision step) last commanded
        self._answered_action = -1
        self._resent_restored = True  # nothing restored to re-send
        self._question: _Question | None = None
        if st.resume:
            self._resume()

        self._command_pub = self.create_publisher(RobotCommand, graph.COMMAND, graph.COMMAND_QOS)
        self._stats_pub = self.create_publisher(LearningStats, graph.LEARNING_STATS, graph.LEARNING_STATS_QOS)
        self.create_subscription(FieldState, graph.FIELD_STATE, self._on_state, graph.FIELD_STATE_QOS)
        self._client = None
        if self._agent.needs_cases:
            self._client = self.create_client(RetrieveCase, graph.RETRIEVE_CASE)
            if self._lockstep:
                self.create_timer(WATCHDOG_PERIOD, self._watchdog)
        # The simulator of this graph: <graph namespace>/simulator, to check its mode.
        parent = self.get_namespace().rstrip("/").rsplit("/", 1)[0]
        self._sim_params = self.create_client(GetParameters, f"{parent}/simulator/get_parameters")
        self._mode_checked = False
        self.get_logger().info(
            f"learner {self._name}: {st.algorithm}, {st.mode}, seed {st.seed}, session {st.session}"
            + (f", resumed after {self._agent.trials} trials" if st.resume else "")
            + (f", checkpoints in {self._checkpoint_path}" if self._checkpoint_path else "")
        )

    # ------------------------------------------------------------ checkpoints
    def _resume(self) -> None:
        st = self._settings.value
        if self._agent.learner is None:
            self.get_logger().info(f"{st.algorithm} learns nothing: resume has nothing to load")
            return
        if self._checkpoint_path is None:
            raise CheckpointError("resume is true but checkpoint_dir is empty")
        ckpt = checkpoint.load(
            self._checkpoint_path, algorithm=st.algorithm, seed=st.seed, session=st.session, robot=self._robot,
            config=self._config.value, shape=self._agent.learner.tables.q.shape,
        )  # fmt: skip
        ckpt.restore(self._agent.learner)
        self._agent.trials = ckpt.trials
        answered = ckpt.extra.get("answered")
        if answered is not None:
            self._answered = (int(answered[0]), int(answered[1]))
            self._answered_action = int(ckpt.extra["answered_action"])
            self._resent_restored = False
        if "trial" in ckpt.extra:
            self._trial = int(ckpt.extra["trial"])
            self._ended = bool(ckpt.extra["ended"])

    def save_checkpoint(self) -> None:
        if self._checkpoint_path is None:
            return
        st = self._settings.value
        extra = {"trial": self._trial, "ended": self._ended}
        if self._answered is not None:
            extra |= {"answered": list(self._answered), "answered_action": self._answered_action}
        if self._trial is None:
            extra = {}
        checkpoint.save(
            self._checkpoint_path, self._agent.learner, algorithm=st.algorithm, seed=st.seed, session=st.session,
            config=self._config.value, trials=self._agent.trials, extra=extra, commit=self._commit,
        )  # fmt: skip

    def _on_config(self, config: LearnerConfig) -> None:
        if self._agent.learner is not None:
            self._agent.learner.tables.config = config
        self._agent.config = config

    # ------------------------------------------------------------ states
    def _on_state(self, msg: FieldState) -> None:
        # Cheap checks on the message first: most states are not this robot's decision.
        received = time.monotonic()
        if not self._mode_checked:
            self._check_simulator_mode()
        trial = int(msg.trial)
        if trial != self._trial:
            self._new_trial(trial)
        r = self._robot
        if msg.done:
            if not self._ended:
                obs = self._observe(msg)
                if obs is not None:
                    self._end_trial(msg, obs)
            return
        if len(msg.robots) <= r or not msg.robots[r].must_decide:
            return
        decision = (trial, int(msg.robots[r].decision_step))
        if decision == self._answered:
            if not self._resent_restored:  # restored from a checkpoint: the command may not have arrived
                self._resent_restored = True
                self._publish(msg, self._answered_action)
            return
        if self._question is not None and self._question.decision == decision:
            return  # asked already; waiting for the answer
        if self._agent.needs_cases:
            # Ask first, then check and convert the state while the service works on it.
            self._ask(msg, decision, received)
            obs = self._observe(msg)
            if obs is None:
                self._drop_question()
            elif self._question is not None:
                self._question.obs = obs
        else:
            obs = self._observe(msg)
            if obs is not None:
                self._decide(msg, obs, decision, NO_SUGGESTION, received)

    def _observe(self, msg: FieldState):
        try:
            return observation_from_msg(msg)
        except MalformedState as err:
            self.get_logger().warn(f"ignoring a malformed field state: {err}", throttle_duration_sec=1.0)
            return None

    def _new_trial(self, trial: int) -> None:
        if self._trial is not None and not self._ended and self._agent.in_trial:
            went = "went back" if trial < self._trial else "moved on"
            self.get_logger().warn(
                f"trial {self._trial} ended unseen (the trial counter {went} to {trial}; the simulator restarted?): "
                "its last decision is dropped without an update"
            )
            self._agent.abandon_trial()
        self._drop_question()
        self._trial = trial
        self._ended = False

    def _end_trial(self, msg: FieldState, obs) -> None:
        self._drop_question()
        self._ended = True
        stats = self._agent.end_trial(obs)
        out = LearningStats(
            robot_id=self._robot, algorithm=self._agent.algorithm, trial=msg.trial, outcome=stats.outcome,
            trial_return=stats.trial_return, decisions=stats.decisions, updates=stats.updates,
            mean_abs_td_error=stats.mean_abs_td_error, heuristic_decisions=stats.heuristic_decisions,
            suggestions_followed=stats.suggestions_followed, retrieval_requests=stats.retrieval_requests,
            cases_found=stats.cases_found, retrieval_timeouts=stats.retrieval_timeouts,
            retrieval_retries=stats.retrieval_retries, exploration=self._agent.exploration,
            mean_decision_latency=stats.decision_seconds / stats.decisions if stats.decisions else 0.0,
            mean_retrieval_latency=stats.retrieval_seconds / stats.retrieval_answers if stats.retrieval_answers else 0.0,
            trials_learned=self._agent.trials,
        )  # fmt: skip
        out.header.stamp = msg.header.stamp
        out.header.frame_id = msg.header.frame_id
        every = self._settings.value.checkpoint_every
        if every and self._agent.trials % every == 0:
            self.save_checkpoint()
        self._stats_pub.publish(out)
        if stats.outcome == Outcome.NONE:
            self.get_logger().warn(f"trial {msg.trial} ended without an outcome")

    # ------------------------------------------------------------ deciding
    def _decide(self, msg: FieldState, obs, decision: tuple[int, int], suggestion: int, received: float) -> None:
        action = self._agent.decide(obs, suggestion)
        self._answered = decision
        self._answered_action = action
        self._resent_restored = True
        self._publish(msg, action)
        self._agent.stats.decision_seconds += time.monotonic() - received

    def _publish(self, msg: FieldState, action: int) -> None:
        self._command_pub.publish(RobotCommand(robot_id=self._robot, action=int(action), trial=msg.trial, step=msg.step))

    def _ask(self, msg: FieldState, decision: tuple[int, int], received: float) -> None:
        self._drop_question()
        q = _Question(decision, msg, None, RetrieveCase.Request(state=msg, robot_id=self._robot), received)
        self._question = q
        self._agent.stats.retrieval_requests += 1
        if not self._lockstep:
            q.timer = self.create_timer(self._settings.value.retrieval_timeout, self._on_timeout)
        self._send(q)

    def _send(self, q: _Question) -> None:
        if not self._client.service_is_ready():
            return  # lockstep: the watchdog sends it once the service is there; realtime: times out
        if q.future is not None:
            self._client.remove_pending_request(q.future)
        q.sent = time.monotonic()
        q.future = self._client.call_async(q.request)
        q.future.add_done_callback(lambda future, q=q: self._on_answer(q, future))

    def _on_answer(self, q: _Question, future) -> None:
        if q is not self._question or future is not q.future:
            return  # late (realtime timeout), stale, or a superseded re-ask
        response = future.result()
        if response is None:
            return
        self._drop_question()
        stats = self._agent.stats
        stats.retrieval_seconds += time.monotonic() - q.sent
        stats.retrieval_answers += 1
        stats.cases_found += int(response.found)
        self._decide(q.msg, q.obs, q.decision, int(response.action) if response.has_action else NO_SUGGESTION, q.received)

    def _on_timeout(self) -> None:
        q = self._question
        if q is None:
            return
        self._agent.stats.retrieval_timeouts += 1
        self._drop_question()
        self._decide(q.msg, q.obs, q.decision, NO_SUGGESTION, q.received)

    def _watchdog(self) -> None:
        q = self._question
        if q is None:
            return
        if q.sent == 0.0:
            self._send(q)
        elif time.monotonic() - q.sent >= self._settings.value.retry_period:
            self._agent.stats.retrieval_retries += 1
            self.get_logger().warn(
                f"no answer from {graph.RETRIEVE_CASE} for trial {q.decision[0]} step {q.decision[1]} "
                f"after {self._settings.value.retry_period:g} s: asking again", throttle_duration_sec=5.0,
            )  # fmt: skip
            self._send(q)

    def _drop_question(self) -> None:
        q = self._question
        if q is None:
            return
        self._question = None
        if q.timer is not None:
            self.destroy_timer(q.timer)
        if q.future is not None and not q.future.done():
            self._client.remove_pending_request(q.future)

    # ------------------------------------------------------------ the simulator's mode
    def _check_simulator_mode(self) -> None:
        if not self._sim_params.service_is_ready():
            return  # not there (yet): checked again with the next state
        self._mode_checked = True
        future = self._sim_params.call_async(GetParameters.Request(names=["mode"]))
        future.add_done_callback(self._on_simulator_mode)

    def _on_simulator_mode(self, future) -> None:
        result = future.result()
        if result is None or not result.values:
            return
        mode = result.values[0].string_value
        if mode and mode != self._settings.value.mode:
            self.get_logger().error(
                f"learner {self._name}: mode is {self._settings.value.mode!r} but the simulator runs {mode!r}; "
                "start both with the same mode"
            )
            raise SystemExit(2)


def main(args: list[str] | None = None) -> None:
    ros_env.apply_defaults(os.environ)
    rclpy.init(args=args)
    try:
        node = LearnerNode()
    except SettingError as err:
        rclpy.try_shutdown()
        exit_on_setting_error("learner", err)
    except (ValueError, CheckpointError) as err:  # no attacker namespace; a bad checkpoint
        rclpy.try_shutdown()
        raise SystemExit(f"learner: {err}") from None
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        try:
            node.save_checkpoint()
        finally:
            node.destroy_node()
            rclpy.try_shutdown()


if __name__ == "__main__":
    main()
