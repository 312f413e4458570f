"""A learner node: one attacker's player on the graph (any algorithm of ``cbharl_agents.algorithms.GRAPH``).

Run one per attacker, in the robot's namespace (``--ros-args -r __ns:=/attacker1``;
the robot is the namespace's last part). It subscribes ``/field_state`` and, for the
algorithms that need cases (``algorithms.GRAPH_CASES``: cbhaql, its lambda variants and
cbr), ``/case_suggestion`` (the retrieval node's suggestion for each deciding state); it publishes its robot's commands on its relative ``command`` topic
and each trial's statistics (``cbharl_msgs/msg/LearningStats``) on its relative
``learning_stats`` topic.

When and how it decides is :class:`~cbharl_agents.learner_protocol.LearnerProtocol`
(pure, tested in-process with fake messages and a fake clock): this node only turns
messages, timers and service answers into its calls and does what it asks (publish,
ask ``/retrieve_case`` as the fallback of a lockstep decision whose suggestion did not
come within ``retry_period``, arm the realtime ``retrieval_timeout`` timer, log).

Parameters: :class:`~cbharl_agents.agent.LearnerNodeSettings` (algorithm, seed,
session, mode, retrieval_timeout, retry_period, command_resend_period,
checkpoint_dir, checkpoint_every, resume) and :class:`~cbharl_agents.learner.LearnerConfig`.
Checkpoints (:mod:`cbharl_agents.checkpoint`, ``<checkpoint_dir>/<robot>.ckpt``) are
saved every ``checkpoint_every`` trials and at shutdown (``cbr`` learns nothing and saves
none), and loaded at start with ``resume``; a bad one stops the node with one line.
A temporary file left by a writer killed mid-save is removed at start.

``mode`` must equal the simulator's (asked of ``<graph>/simulator/get_parameters`` once
it is there): a mismatch stops the node with exit code 2 (the node shuts its context
down; no callback raises).

Every ``DIAGNOSTICS_PERIOD`` it publishes a status ``<node>: decisions`` on
``/diagnostics``, for that period: decisions, the longest wait from a state to its
command, decisions made without the team's suggestion, questions asked of the service;
WARN when the suggestions did not come.
"""

from __future__ import annotations

import dataclasses
import pathlib
import time

from cbharl_msgs.msg import CaseSuggestion, FieldState, LearningStats, RobotCommand
from cbharl_msgs.srv import RetrieveCase
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.srv import GetParameters
from rclpy.node import Node
from rclpy.parameter import Parameter

from cbharl_agents import checkpoint
from cbharl_agents.agent import LearnerNodeSettings, RobotAgent
from cbharl_agents.checkpoint import CheckpointError
from cbharl_agents.learner import LearnerConfig
from cbharl_agents.learner_protocol import WARNING_THROTTLE, LearnerProtocol
from cbharl_framework.ros import graph
from cbharl_sim.ros.convert import MalformedState, observation_from_msg
from cbharl_framework.ros.params import ParameterBinding
from cbharl_framework.ros.run import Component, interrupts_deferred, run_nodes
from cbharl_sim.ros.scripted_attacker_node import robot_index
from cbharl_framework.ros.writers import ADVICE, WriterWatch
from cbharl_sim.vocabulary import ROBOT_NAMES

WATCHDOG_PERIOD = 0.1  # [s] lockstep: how often an unanswered question is checked for retry_period
DIAGNOSTICS_PERIOD = 1.0  # [s]


class LearnerNode(Node):
    def __init__(self, **options) -> None:
        super().__init__(graph.LEARNER_NODE, **options)  # options: rclpy's, e.g. cli_args in a container
        self._settings = ParameterBinding(self, LearnerNodeSettings)
        self._config = ParameterBinding(self, LearnerConfig, interrupts_deferred(self._on_config))
        st = self._settings.value
        self._robot = robot_index(self.get_namespace())
        self._name = ROBOT_NAMES[self._robot]
        self._agent = RobotAgent(st.algorithm, self._robot, self._config.value, st.seed, st.session)
        self._commit = checkpoint.git_commit()
        self._checkpoint_path = (
            pathlib.Path(st.checkpoint_dir) / f"{self._name}.ckpt" if st.checkpoint_dir and self._agent.learner else None
        )
        self.exit_code = 0  # set (and the context shut down) when the node must stop: main() exits with it
        self._timer = None  # realtime: the one-shot timer of the protocol's retrieval_timeout
        self._protocol = LearnerProtocol(self._agent, lambda: self._settings.value, self, time.monotonic, graph.RETRIEVE_CASE)
        if self._checkpoint_path is not None:
            for stale in checkpoint.remove_stale_temporaries(self._checkpoint_path):
                self.get_logger().warn(f"removed {stale}, left by a save that was interrupted")
        if st.resume:
            self._resume()
        # After the start-up inputs are checked: a refusal is the node's one line of output.
        self.get_logger().info("loading the learner's compiled kernels ...")  # numba: compiled once, then cached
        self._agent.warm_up()

        self._command_pub = self.create_publisher(RobotCommand, graph.COMMAND, graph.COMMAND_QOS)
        self._stats_pub = self.create_publisher(LearningStats, graph.LEARNING_STATS, graph.LEARNING_STATS_QOS)
        # Two graphs in one domain: the states of two simulators, or another learner of this robot.
        self._states_seen, self._own_stats_seen = WriterWatch(), WriterWatch()
        # The callbacks that change what the checkpoint saves run whole, even if Ctrl-C lands in them.
        self.create_subscription(FieldState, graph.FIELD_STATE, interrupts_deferred(self._on_state), graph.FIELD_STATE_QOS)
        self.create_subscription(LearningStats, graph.LEARNING_STATS, self._on_own_stats, graph.LEARNING_STATS_QOS)
        self._client = self._suggestions = None
        if self._agent.needs_cases:
            self._suggestions = self.create_subscription(
                CaseSuggestion, graph.CASE_SUGGESTION, interrupts_deferred(self._protocol.on_suggestion), graph.CASE_SUGGESTION_QOS
            )
            self._client = self.create_client(RetrieveCase, graph.RETRIEVE_CASE)
            if self._protocol.lockstep:
                self.create_timer(WATCHDOG_PERIOD, interrupts_deferred(self._protocol.on_timer))
        # The simulator of this graph: <graph namespace>/simulator, to check its mode.
        parent = self.get_namespace().rstrip("/").rsplit("/", 1)[0]
        self._sim_params = self.create_client(GetParameters, f"{parent}/simulator/get_parameters")
        self._mode_checked = False
        self._diag_pub = self.create_publisher(DiagnosticArray, graph.DIAGNOSTICS, graph.DIAGNOSTICS_QOS)
        self.create_timer(DIAGNOSTICS_PERIOD, self._publish_diagnostics)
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
        # The checkpoint's learner config is the run's: the one in force when it was written (a runtime change included).
        ckpt = checkpoint.load(
            self._checkpoint_path, algorithm=st.algorithm, seed=st.seed, session=st.session, robot=self._robot,
            shape=self._agent.learner.tables.q.shape,
        )  # fmt: skip
        ckpt.restore(self._agent.learner)
        changed = {f.name: getattr(ckpt.config, f.name) for f in dataclasses.fields(LearnerConfig)
                   if getattr(ckpt.config, f.name) != getattr(self._config.value, f.name)}  # fmt: skip
        if changed:
            self.get_logger().warn(
                "resuming with the learner config the checkpoint was written with: "
                + ", ".join(f"{name} {value} (start-up parameters: {getattr(self._config.value, name)})" for name, value in changed.items())
            )
            result = self.set_parameters([Parameter(name, value=value) for name, value in changed.items()])
            refused = [r.reason for r in result if not r.successful]
            if refused:
                raise CheckpointError(f"checkpoint {self._checkpoint_path}: its learner config is refused: {refused[0]}")
        self._agent.trials = ckpt.trials
        protocol = self._protocol
        answered = ckpt.extra.get("answered")
        if answered is not None:  # sent before the restart: it may not have arrived, so the first sight re-sends it
            protocol.answered = (int(answered[0]), int(answered[1]))
            protocol.answered_action = int(ckpt.extra["answered_action"])
        if "trial" in ckpt.extra:
            protocol.trial = int(ckpt.extra["trial"])
            protocol.ended = bool(ckpt.extra["ended"])

    def save_checkpoint(self, throttle: float = WARNING_THROTTLE) -> bool:
        """Save the checkpoint; False (said in the log, the last whole checkpoint kept) if it cannot be written."""
        if self._checkpoint_path is None:
            return True
        st = self._settings.value
        protocol = self._protocol
        extra = {"trial": protocol.trial, "ended": protocol.ended}
        if protocol.answered is not None:
            extra |= {"answered": list(protocol.answered), "answered_action": protocol.answered_action}
        if protocol.trial is None:
            extra = {}
        try:
            checkpoint.save(
                self._checkpoint_path, self._agent.learner, algorithm=st.algorithm, seed=st.seed, session=st.session,
                config=self._config.value, trials=self._agent.trials, extra=extra, commit=self._commit,
            )  # fmt: skip
        except OSError as err:
            text = (f"cannot save checkpoint {self._checkpoint_path} after {self._agent.trials} trials ({err.strerror or err}); "
                    "the last whole one stays")  # fmt: skip
            if throttle:  # (rclpy wants one throttle per call site)
                self.get_logger().error(text, throttle_duration_sec=throttle)
            else:
                self.get_logger().error(text)
            return False
        return True

    def save_final_checkpoint(self) -> None:
        """At shutdown: a checkpoint that cannot be written fails the process (exit 1), so that its launcher says so.

        A save that Ctrl-C interrupted between creating its temporary file and the cleanup that
        follows can leave that (empty) file behind; this node is the checkpoint's one writer, so it
        removes such files on its way out too. Then a node stopped for a reason (``exit_code``) exits with it.
        """
        saved = self.save_checkpoint(throttle=0.0)
        if self._checkpoint_path is not None:
            checkpoint.remove_stale_temporaries(self._checkpoint_path)
        if self.exit_code:
            raise SystemExit(self.exit_code)
        if not saved:
            raise SystemExit(1)

    def _on_config(self, config: LearnerConfig) -> None:
        if self._agent.learner is not None:
            self._agent.learner.tables.config = config
        self._agent.config = config
        # A checkpoint records the config in force: saved now, a learner killed before its next periodic save
        # is respawned with the change, not with the config of its last save.
        if self._settings.value.checkpoint_every:
            self.save_checkpoint()

    # ------------------------------------------------------------ messages in
    def _on_own_stats(self, _msg: LearningStats, info) -> None:
        if self._own_stats_seen.note(info):
            self.get_logger().error(
                f"another learner of {self._name} publishes {self.resolve_topic_name(graph.LEARNING_STATS)}: {ADVICE}",
                throttle_duration_sec=WARNING_THROTTLE,
            )  # fmt: skip

    def _on_state(self, msg: FieldState, info) -> None:
        if self._states_seen.note(info):
            self.get_logger().error(
                f"two simulators publish {self.resolve_topic_name(graph.FIELD_STATE)}: {ADVICE}", throttle_duration_sec=WARNING_THROTTLE
            )
        if not self._mode_checked:
            self._check_simulator_mode()
        self._protocol.on_state(msg)

    # ------------------------------------------------------------ the protocol's port (learner_protocol.Port)
    def observe(self, msg: FieldState):
        try:
            return observation_from_msg(msg)
        except MalformedState as err:
            self.get_logger().warn(f"ignoring a malformed field state: {err}", throttle_duration_sec=1.0)
            return None

    def command(self, msg: FieldState, action: int) -> None:
        self._command_pub.publish(RobotCommand(robot_id=self._robot, action=action, trial=msg.trial, step=msg.step))

    def trial_ended(self, msg: FieldState, stats) -> None:
        agent = self._agent
        out = LearningStats(
            robot_id=self._robot, algorithm=agent.algorithm, trial=msg.trial, outcome=stats.outcome,
            trial_return=stats.trial_return, decisions=stats.decisions, updates=stats.updates,
            mean_abs_td_error=stats.mean_abs_td_error, heuristic_decisions=stats.heuristic_decisions,
            suggestions_followed=stats.suggestions_followed, retrieval_requests=stats.retrieval_requests,
            cases_found=stats.cases_found, retrieval_timeouts=stats.retrieval_timeouts,
            retrieval_retries=stats.retrieval_retries, exploration=agent.exploration,
            mean_decision_latency=stats.decision_seconds / stats.decisions if stats.decisions else 0.0,
            mean_retrieval_latency=stats.retrieval_seconds / stats.retrieval_answers if stats.retrieval_answers else 0.0,
            trials_learned=agent.trials,
        )  # fmt: skip
        out.header.stamp = msg.header.stamp
        out.header.frame_id = msg.header.frame_id
        every = self._settings.value.checkpoint_every
        if every and agent.trials % every == 0:
            self.save_checkpoint()
        self._stats_pub.publish(out)

    def suggestions_ready(self) -> bool:
        return self._suggestions is not None and self._suggestions.get_publisher_count() > 0

    def ask(self, msg: FieldState):
        if self._client is None or not self._client.service_is_ready():
            return None
        future = self._client.call_async(RetrieveCase.Request(state=msg, robot_id=self._robot))
        future.add_done_callback(interrupts_deferred(self._on_answer))
        return future

    def _on_answer(self, future) -> None:
        if not future.cancelled():
            self._protocol.on_service_answer(future, future.result())

    def cancel(self, future) -> None:
        if not future.done():
            self._client.remove_pending_request(future)

    def arm_timer(self, delay: float) -> None:
        self.disarm_timer()
        self._timer = self.create_timer(delay, interrupts_deferred(self._on_timer))

    def disarm_timer(self) -> None:
        if self._timer is not None:
            self.destroy_timer(self._timer)
            self._timer = None

    def _on_timer(self) -> None:
        self.disarm_timer()  # one shot
        self._protocol.on_timer()

    def warn(self, text: str) -> None:
        self.get_logger().warn(text)

    def info(self, text: str) -> None:
        self.get_logger().info(text)

    # ------------------------------------------------------------ diagnostics
    def _publish_diagnostics(self) -> None:
        w = self._protocol.take_window()
        problems = [f"{w.without_case} decisions without the team's suggestion"] if w.without_case else []
        problems += [f"asked {graph.RETRIEVE_CASE} {w.retries} times after retry_period"] if w.retries else []
        status = DiagnosticStatus(
            level=DiagnosticStatus.WARN if problems else DiagnosticStatus.OK,
            name=f"{self.get_fully_qualified_name()}: decisions",
            hardware_id="cbharl_learner",
            message="; ".join(problems) or f"{w.decisions} decisions",
            values=[
                KeyValue(key="decisions", value=str(w.decisions)),
                KeyValue(key="longest_decision_wait", value=f"{w.longest_wait:.6f}"),
                KeyValue(key="decisions_without_case", value=str(w.without_case)),
                KeyValue(key="retrieval_retries", value=str(w.retries)),
                KeyValue(key="trials_learned", value=str(self._agent.trials)),
            ],
        )  # fmt: skip
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(array)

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
            # A callback must not raise: stop spinning (rclpy.spin ends with ExternalShutdownException) and let
            # main() exit with the code, after the final checkpoint.
            self.exit_code = 2
            self.context.try_shutdown()


#: How a program runs this node (alone: :func:`main`; with others: ``cbharl_framework.ros.container``).
#: ValueError: no attacker namespace; CheckpointError: a checkpoint that does not load.
COMPONENT = Component("learner", LearnerNode, refusal_errors=(ValueError, CheckpointError),
                      before_destroy=LearnerNode.save_final_checkpoint)  # fmt: skip


def main(args: list[str] | None = None) -> None:
    run_nodes(COMPONENT.program, [COMPONENT], args)


if __name__ == "__main__":
    main()
