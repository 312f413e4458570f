"""The launcher's own rclpy node: it watches the graph it starts.

It subscribes the trial results, each learner's statistics and ``/diagnostics`` (the stall
watch's heartbeats), holds the simulator's pause and resume clients, asks the nodes their
parameters for ``run.json``, and refuses to run beside another graph with this graph's names.
"""

from __future__ import annotations

import collections
import functools
import os
import time
from collections.abc import Callable

import rclpy
from cbharl_msgs.msg import LearningStats, TrialResult
from cbharl_msgs.srv import RetrieveCase
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.srv import GetParameters
from rclpy.node import NodeNameNonExistentError
from rclpy.parameter import parameter_value_to_python
from rclpy.signals import SignalHandlerOptions
from std_srvs.srv import Trigger

from cbharl_bringup.ros.nodes import LAUNCHER_NODE, NODES, node_names, remap_args, spec_name
from cbharl_bringup.stall import StallWatch
from cbharl_bringup.status import RunStatus
from cbharl_bringup.supervision import NodeSpec, Supervisor
from cbharl_framework.ros import graph
from cbharl_framework.ros.writers import ADVICE, WriterWatch
from cbharl_framework.settings import describe
from cbharl_sim.vocabulary import N_ATTACKERS, ROBOT_NAMES

# [s] for the nodes already in the domain to be seen, before any node is started: a Fast DDS participant
# announces itself to every peer every 3 s (leaseDuration_announcementperiod), so after 3.5 s each has been
# heard at least once, even one whose answer to this launcher's first announcements came late or was lost.
DISCOVERY_WAIT = 3.5
DISCOVERY_QUIET = 0.5  # [s] ... and then until no new one has been seen for this long (a loaded domain's announcements come in bursts)
DISCOVERY_WAIT_MAX = 6.0  # [s] ... but at most this long: a busy domain keeps announcing, the run must start
NAMES_CHECK_PERIOD = 0.25  # [s] until the first trial: another graph's nodes are looked for this often (a graph query is cheap)
PARAMETERS_TIMEOUT = 10.0  # [s] for the nodes to tell their parameters, before the first trial: else run.json has the launcher's
REQUEST_TIMEOUT = 10.0  # [s] for the simulator to answer a pause or resume request: else the run fails (a hung simulator)
SPIN_PERIOD = 0.05  # [s] one turn of the launcher's loops: callbacks, then its checks (a stop or a stall is seen this soon)
PARAMETERS_SPIN = 0.02  # [s] while the answers of several nodes come in, a shorter turn


class GraphMonitor:
    """The launcher's node in namespace ``ns``: ``on_result(msg)`` and ``on_stats(robot, msg)`` get what it hears."""

    def __init__(self, ns: str, algorithm: str, processes: Supervisor, status: RunStatus,
                 on_result: Callable[[object], None], on_stats: Callable[[int, object], None]) -> None:  # fmt: skip
        self.ns, self.algorithm, self.processes, self.status = ns, algorithm, processes, status
        self.on_result, self.on_stats = on_result, on_stats
        self.results_seen = WriterWatch()  # another simulator's results on this graph's topic
        self.stats_seen = [WriterWatch() for _ in range(N_ATTACKERS)]
        self.names_checked = 0.0
        self.resumed = False  # this graph was told to play
        self.first_trial_time: float | None = None  # of the first result after this graph was resumed
        self.stall: StallWatch | None = None  # from the resume on
        self.heartbeats: dict[str, str] = {}  # a /diagnostics status's source -> the node (spec name) it is of
        rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
        cli = ["--ros-args", *remap_args(ns)] if ns else None
        node = rclpy.create_node(LAUNCHER_NODE, namespace=ns or "/", cli_args=cli, use_global_arguments=False,
                                 start_parameter_services=False)  # fmt: skip
        self.result_sub = node.create_subscription(TrialResult, graph.TRIAL_RESULT, self.heard_result, graph.TRIAL_RESULT_QOS)
        self.stats_subs = [
            node.create_subscription(LearningStats, f"{ROBOT_NAMES[r]}/{graph.LEARNING_STATS}", functools.partial(self.heard_stats, r),
                                     graph.LEARNING_STATS_QOS)
            for r in range(N_ATTACKERS)
        ]  # fmt: skip
        node.create_subscription(DiagnosticArray, graph.DIAGNOSTICS, self.heard_diagnostics, graph.DIAGNOSTICS_QOS)
        self.service = node.create_client(RetrieveCase, graph.RETRIEVE_CASE)
        self.pause = node.create_client(Trigger, f"{graph.SIMULATOR_NODE}/{graph.PAUSE.removeprefix('~/')}")
        self.resume = node.create_client(Trigger, f"{graph.SIMULATOR_NODE}/{graph.RESUME.removeprefix('~/')}")
        # Resolved (remapped) names: the graph is asked about them, and the client of the service goes once it is up.
        self.retrieve_case_name = node.resolve_service_name(self.service.srv_name)
        self.pause_name = node.resolve_service_name(self.pause.srv_name)
        self.node = node

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.try_shutdown()

    # -------------------------------------------------------------- spinning
    def spin(self, seconds: float = SPIN_PERIOD) -> None:
        rclpy.spin_once(self.node, timeout_sec=seconds)
        self.check_other_graph()

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline and not self.status.interrupted:
            self.spin()

    def await_discovery(self) -> None:
        """Let the nodes already in this domain be seen before one of this graph starts.

        At least DISCOVERY_WAIT, then until none has appeared for DISCOVERY_QUIET (at most
        DISCOVERY_WAIT_MAX): on a machine another graph keeps busy, their announcements
        come late and in bursts, and a second graph started among them would cross-talk.
        """
        start = changed = time.monotonic()
        seen = set(self.node.get_node_names_and_namespaces())
        while not self.status.interrupted:
            now = time.monotonic()
            if now - start >= DISCOVERY_WAIT_MAX or (now - start >= DISCOVERY_WAIT and now - changed >= DISCOVERY_QUIET):
                return
            self.spin()
            names = set(self.node.get_node_names_and_namespaces())
            if names - seen:
                seen |= names
                changed = time.monotonic()

    # -------------------------------------------------------------- what is up
    def simulator_up(self) -> bool:
        return self.result_sub.get_publisher_count() > 0

    def learners_up(self) -> bool:
        return all(sub.get_publisher_count() > 0 for sub in self.stats_subs)

    def take_topics(self, specs: list[NodeSpec]) -> bool:
        """Whether nodes ``specs`` (the tools) subscribe this graph's topics (they then get every message from the first)."""
        try:
            return all(any(topic == self.result_sub.topic_name
                           for topic, _ in self.node.get_subscriber_names_and_types_by_node(spec.kind.node, spec.namespace or "/"))
                       for spec in specs)  # fmt: skip
        except NodeNameNonExistentError:  # not seen yet
            return False

    def check_other_graph(self, force: bool = False) -> None:
        """Until this graph plays: refuse to run beside another graph with this graph's names.

        Two kinds of sign, which discovery brings at different times: nodes with this graph's
        node names, and publishers or servers of this graph's topics and services that this
        launcher did not start (a simulator, a learner, a retrieval service). Its results can
        come before its node's name: they must not end the check, only this graph's own can.
        """
        now = time.monotonic()
        children = self.processes.children
        if not force and (not children or self.first_trial_time is not None or now - self.names_checked < NAMES_CHECK_PERIOD
                          or any(c.respawns for c in children.values())):  # fmt: skip
            return
        if self.status.failed:
            return
        self.names_checked = now
        present = collections.Counter((ns.rstrip("/") + "/" + name) for name, ns in self.node.get_node_names_and_namespaces())
        expected = self.processes.started_nodes + collections.Counter({f"{self.ns}/{LAUNCHER_NODE}": 1})
        taken = [name for name in node_names(self.ns, self.algorithm) if present[name] > expected[name]]
        started = set(self.processes.host)
        sim, retrieval = int("simulator" in started), int("retrieval" in started)
        endpoints = [(self.node.count_publishers, self.result_sub.topic_name, sim, "a simulator publishing"),
                     (self.node.count_services, self.pause_name, sim, "a simulator serving"),
                     (self.node.count_services, self.retrieve_case_name, retrieval, "a retrieval service serving")]  # fmt: skip
        endpoints += [(self.node.count_publishers, sub.topic_name, int(spec_name(NODES[graph.LEARNER_NODE], r) in started), "a learner publishing")
                      for r, sub in enumerate(self.stats_subs)]  # fmt: skip
        foreign = [f"{what} {name}" for count, name, ours, what in endpoints if count(name) > ours]
        if taken or foreign:
            domain = os.environ.get("ROS_DOMAIN_ID", "0")
            what = f"nodes named {', '.join(taken)}" if taken else f"{', '.join(foreign)} (nodes this launcher did not start)"
            self.status.failed, self.status.bad_setup = (
                f"ROS_DOMAIN_ID {domain} already has {what}: another graph runs there (or one "
                "killed less than 20 s ago); start this one with --namespace NS, or with another ROS_DOMAIN_ID"
            ), True  # fmt: skip

    # -------------------------------------------------------------- requests
    def call(self, client) -> bool:
        """Call a std_srvs/Trigger service and wait (up to REQUEST_TIMEOUT) for its answer; False if the run failed.

        No answer in time, or an answer ``success: false``, fails the run naming the service
        (it was taken for a success: a simulator stopped then stayed paused, and the run waited
        for ever). Not called if another graph is seen: a request goes to every server of the
        name, and another graph's simulator, paused by this launcher and then left, would stay paused.
        """
        status = self.status
        self.check_other_graph(force=True)
        if status.failed:
            return False
        future = client.call_async(Trigger.Request())
        deadline = time.monotonic() + REQUEST_TIMEOUT
        while not future.done() and time.monotonic() < deadline and not status.stopped:
            self.spin()
        name = self.node.resolve_service_name(client.srv_name)
        if not future.done() and not status.stopped:
            client.remove_pending_request(future)
            status.failed = f"{name} did not answer within {REQUEST_TIMEOUT:g} s: the simulator does not respond (stopped or hung?)"
        elif future.done() and future.result() is not None and not future.result().success and not status.failed:
            status.failed = f"{name} refused: {future.result().message}"
        return not status.stopped

    def ask_parameters(self, specs: list[NodeSpec]) -> dict[str, dict[str, dict]]:
        """Every node's settings (``~/get_parameters``) as it runs with them, for ``run.json``: node -> settings class
        name -> values.

        What a node answers is what it read: its defaults, the launcher's params file and
        every extra one (``--sim-params`` ...), as rcl merged them. A node that does not
        answer within PARAMETERS_TIMEOUT is said in a warning (run.json then has the
        launcher's values for it, without the extra files).
        """
        in_force: dict[str, dict[str, dict]] = {}
        pending = {}
        for spec in specs:
            names = [s.name for cls in spec.kind.settings for s in describe(cls)]
            client = self.node.create_client(GetParameters, f"{spec.node_name}/get_parameters")
            pending[spec.name] = [spec, client, names, None]
        deadline = time.monotonic() + PARAMETERS_TIMEOUT
        while pending and time.monotonic() < deadline and not self.status.stopped:
            for name, entry in list(pending.items()):
                spec, client, names, future = entry
                if self.processes.child_of(name).proc.poll() is not None:
                    self.node.destroy_client(client)
                    del pending[name]  # the launcher's check of its children says why
                elif future is None and client.service_is_ready():
                    entry[3] = client.call_async(GetParameters.Request(names=names))
                elif future is not None and future.done():
                    values = dict(zip(names, (parameter_value_to_python(v) for v in future.result().values)))
                    in_force[name] = {cls.__name__: {s.name: values.get(s.name) for s in describe(cls)} for cls in spec.kind.settings}
                    self.node.destroy_client(client)
                    del pending[name]
            self.spin(PARAMETERS_SPIN)
        for spec, client, _, _ in pending.values():
            if not self.status.stopped:
                self.status.warnings.append(f"{spec.name} did not tell its parameters within {PARAMETERS_TIMEOUT:g} s: run.json "
                                            "has the launcher's values for it, without its extra params files")  # fmt: skip
            self.node.destroy_client(client)
        return in_force

    # -------------------------------------------------------------- what it hears
    def heard_result(self, msg, info) -> None:
        if self.results_seen.note(info) and not self.status.failed:
            self.status.failed = f"another simulator publishes {self.result_sub.topic_name}: {ADVICE}"
        if self.first_trial_time is None and self.resumed:  # before it, results are another graph's
            self.first_trial_time = time.monotonic()
            if msg.trial > 0:
                self.status.say(f"missed the results of trials 0..{msg.trial - 1} (the simulator ran ahead of discovery)")
        self.on_result(msg)
        if self.stall is not None:
            self.stall.progressed(time.monotonic())

    def heard_stats(self, r: int, msg, info) -> None:
        if self.stats_seen[r].note(info) and not self.status.failed:
            self.status.failed = f"another learner of {ROBOT_NAMES[r]} publishes {self.stats_subs[r].topic_name}: {ADVICE}"
        self.on_stats(r, msg)

    def watch_for_stalls(self, stall: StallWatch, heartbeats: dict[str, str]) -> None:
        """From the resume on: hand ``stall`` the heartbeats of the nodes ``heartbeats`` (status source -> node)."""
        self.stall, self.heartbeats = stall, heartbeats

    def heard_diagnostics(self, msg) -> None:
        """A heartbeat of the simulator or a learner (their statuses on /diagnostics, every second), for the stall watch."""
        if self.stall is None:
            return
        now = time.monotonic()
        for status in msg.status:
            source, _, what = status.name.partition(": ")
            node = self.heartbeats.get(source)
            if node is None:
                continue
            self.stall.heard(node, now)
            values = {pair.key: pair.value for pair in status.values}
            try:
                if node == "simulator" and what == "commands":
                    waiting = {r: float(values.get(f"waiting_{ROBOT_NAMES[r]}", 0.0)) for r in range(N_ATTACKERS)}
                    self.stall.simulator_said(int(values["ticks"]), values.get("paused") == "True", waiting, now)
                elif what == "decisions":
                    self.stall.learner_said(ROBOT_NAMES.index(source.rsplit("/", 2)[-2]), int(values.get("retrieval_retries", 0)))
            except (KeyError, ValueError):
                pass  # another version's status: heard, nothing more
