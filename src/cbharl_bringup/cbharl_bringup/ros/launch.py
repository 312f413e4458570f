"""cbharl-launch: the whole graph (simulator, retrieval service, two learners) as separate processes, or in one.

    cbharl-launch --algorithm cbhaql --trials 300 [--mode lockstep|realtime] [--seed 0] [--out DIR]
                  [--namespace NS] [--respawn | --compose] [--checkpoint-every K] [--sim-params FILE] [--no-progress]
    python -m cbharl_bringup.ros.launch ...

Every option is a field of :class:`~cbharl_bringup.settings.LaunchSettings` (``--help`` lists
them with their ranges); one that sets a node's setting takes that setting's default and range.

A plain Python launcher (``ros2 launch`` is not installable from PyPI). It

1. applies the ROS environment defaults (:mod:`cbharl_framework.ros_env`) and starts every
   node with the workspace environment, in its own session, with its output in
   ``<out>/logs/<node>.log`` (its pids in ``<out>/logs/pids.json``) and its parameters in a params file ``<out>/params/<node>.yaml``;
2. starts the simulator (``max_trials`` = ``--trials``) and, for cbhaql and cbr, the
   retrieval service; waits until its own ``/trial_result`` subscription is matched to
   the simulator and the service answers, so that no trial result is missed (in
   lockstep nothing moves before the attackers answer); then starts one learner per
   attacker in its namespace;
3. shows a live progress line (trial, moving-average goal rate, outcome counts);
4. stops after ``--trials`` trials (once both learners reported the last one) or on
   Ctrl-C, as ``ros2 launch`` does: SIGINT to every node, SIGTERM to those left after
   5 s, SIGKILL after 5 more. The learners save their final checkpoints on the way out.
   A node that dies before makes the launcher stop the graph and exit 1 naming it,
   or, with ``--respawn``, start it again (a learner resumes from its checkpoint; a
   simulator plays the trials left);
5. writes ``<out>/``: ``trials.csv`` (per trial: outcome, steps, duration, returns,
   decisions, the learners' statistics), ``checkpoints/attacker{1,2}.ckpt`` (the final
   Q-tables), ``learning_curve.png`` (moving averages of goal/close/block/out) and
   ``run.json`` (the launcher's settings, the configs the nodes run with, seed, git
   commit, command line, nodes, figures), each atomically, and prints the outcome
   table (first and last 100 trials). The configs are what each node said, before the
   first trial, its parameters are (``~/get_parameters``): the launcher's values and
   those of the extra params files (``--sim-params`` ...) as the node merged them.

``--compose`` starts every node in one process instead (``cbharl_framework.ros.container``, each
node with its own ``--ros-args``): the same nodes, topics, services and trials; the simulator
starts paused (``start_paused``) and is resumed once every node is seen. A node then cannot be
respawned alone, so ``--respawn`` is refused with it. ``--namespace NS``: :mod:`cbharl_bringup.ros.nodes`.

The parts, each doing one job: the command line (:mod:`cbharl_bringup.settings`), the node
table and names (:mod:`cbharl_bringup.ros.nodes`), the processes (:mod:`cbharl_bringup.supervision`),
respawns (:mod:`cbharl_bringup.respawn`), the stall watch (:mod:`cbharl_bringup.stall`), the
graph monitor (:mod:`cbharl_bringup.ros.monitor`) and the results (:mod:`cbharl_bringup.results`);
:class:`Launcher` here puts them in order.
"""

from __future__ import annotations

import datetime
import pathlib
import signal
import sys
import time

from cbharl_bringup import results
from cbharl_bringup.respawn import Respawner
from cbharl_bringup.ros.nodes import CONTAINER, graph_namespace, heartbeat_sources, node_specs, remap_args
from cbharl_bringup.settings import LaunchSettings, parse_args, resolved
from cbharl_bringup.stall import StallWatch
from cbharl_bringup.status import RunStatus
from cbharl_bringup.supervision import NodeSpec, Supervisor
from cbharl_framework.files import git_commit
from cbharl_framework.ros import container

MODULE = "cbharl_bringup.ros.launch"  # python -m MODULE: the command line run.json records
# [s] after the last trial result, for the learners' last statistics: they come within a tick of it, but a loaded
# machine delays them; a run does not wait for ever for a learner that died on its last trial.
STATS_TIMEOUT = 10.0
# [s] once every node is seen, the simulator stays paused this long more: a publisher sees a subscription later than the
# subscription sees the publisher, and the first messages must not go out before both ends match.
DISCOVERY_SETTLE = 0.5
PROGRESS_REFRESH = 0.5  # [s] the progress line is redrawn at most this often: a lockstep run ends trials far faster


class Launcher:
    """One run of the graph: ``run()`` starts it, plays ``args.trials`` trials, stops it and writes the outputs."""

    def __init__(self, args: LaunchSettings) -> None:
        self.args = args = resolved(args)
        self.ns = graph_namespace(args.namespace)
        self.out = pathlib.Path(args.out)
        self.status = RunStatus(args.quiet)
        self.trials = results.TrialLog(args.trials)
        self.processes = Supervisor(self.out, remap_args(self.ns), self.status)
        self.respawner = Respawner(args, self.processes, self.trials, self.status, self.give_startup_time)
        self.monitor = None  # the graph monitor (an rclpy node), once the environment is checked
        self.stall: StallWatch | None = None  # from the resume on
        self.in_force: dict[str, dict[str, dict]] = {}  # node -> settings class name -> the values it runs with (it said)
        self.started = time.monotonic()  # of the trials (the resume)
        self.ended: float | None = None
        self.curve: bytes | None = None  # learning_curve.png, drawn while the nodes stop

    def specs(self) -> list[NodeSpec]:
        return node_specs(self.args)

    def on_signal(self, signum, _frame) -> None:
        self.status.interrupted = True

    def on_result(self, msg) -> None:
        self.trials.add_result(msg, time.monotonic() - self.started)
        if self.status.bar is not None:
            self.status.bar.update(1)
            self.status.bar.set_postfix_str(self.trials.progress_text(), refresh=False)

    # -------------------------------------------------------------- start-up
    def wait_until(self, done, what: str, watch: list[str]) -> bool:
        """Spin until ``done()``; False (the run failed, saying why) if a node of ``watch`` ends first or start_timeout passes."""
        timeout = self.args.start_timeout
        deadline = time.monotonic() + timeout
        while not done():
            if self.status.stopped:
                return False
            ended = self.processes.ended_while_starting(watch)
            if ended is not None:
                name, code = ended
                if not self.processes.refused(name, code):
                    tail = self.processes.log_tail(name)
                    self.status.failed = f"{name} exited with code {code} while starting" + (f"; its log ends with:\n{tail}" if tail else "")
                return False
            if time.monotonic() > deadline:
                self.status.failed = f"timed out after {timeout:g} s waiting for {what}"
                return False
            self.monitor.spin()
        self.monitor.check_other_graph(force=True)  # what start-up does next may reach another graph's nodes
        return not self.status.failed

    def start_tools(self, specs: dict[str, NodeSpec]) -> bool:
        """Start the nodes of --record and --foxglove, each in its process, and wait until they take this graph's
        topics: they then get every message from the first. (With --compose they are in the container.)"""
        tools = [spec for spec in specs.values() if spec.kind.tool]
        if self.args.compose or not tools:
            return True
        for spec in tools:
            self.processes.start(spec)
        return self.wait_until(lambda: self.monitor.take_topics(tools), " and ".join(spec.name for spec in tools),
                               [spec.name for spec in tools])  # fmt: skip

    def start_graph(self, specs: dict[str, NodeSpec]) -> bool:
        """Start every node, in the order the mode needs, until each is seen and the simulator is paused or waits."""
        a, monitor, start = self.args, self.monitor, self.processes.start
        learners = [name for name, spec in specs.items() if spec.kind.learner]
        service = [name for name, spec in specs.items() if spec.kind.cases]
        simulator_up = (monitor.simulator_up, "the simulator")
        service_up = (monitor.service.service_is_ready, "the retrieval service")
        learners_up = (monitor.learners_up, "the learners")
        pause_up = (monitor.pause.service_is_ready, "the simulator")
        service_wait = [(service_up, service)] if service else []
        if a.compose:
            # Every node at once, in one process; the simulator starts paused until every node is seen.
            start(NodeSpec(CONTAINER.node, CONTAINER, "", {}), list(specs.values()), container.NODE_OPTION)
            resume_up = (monitor.resume.service_is_ready, "the simulator")
            return self.wait_all([(simulator_up, ["simulator"]), *service_wait, (resume_up, ["simulator"]), (learners_up, learners)])
        if a.mode == "lockstep":
            # Nothing moves before the attackers answer: the simulator (and the service) first, then the learners.
            for name in ["simulator", *service]:
                start(specs[name])
            # Paused until this node hears the learners: their first statistics must not go out before
            # the subscriptions match (transient local keeps them for a match that comes later).
            if not self.wait_all([(simulator_up, ["simulator", *service]), *service_wait, (pause_up, ["simulator"])]):
                return False
            if not monitor.call(monitor.pause):
                return False
            for name in learners:
                start(specs[name])
            return self.wait_all([(learners_up, [*service, *learners])])
        # Realtime ticks from the start: the learners (and the service) first, then the simulator.
        for name in [*service, *learners]:
            start(specs[name])
        if not self.wait_all([*service_wait, (learners_up, [*service, *learners])]):
            return False
        # The simulator ticks as soon as it runs: pause it until its results reach this node for sure
        # (a subscription sees the publisher before the publisher sees the subscription).
        start(specs["simulator"])
        if not self.wait_all([(pause_up, ["simulator"])]) or not monitor.call(monitor.pause):
            return False
        return self.wait_all([(simulator_up, ["simulator"])])

    def wait_all(self, steps: list) -> bool:
        """Each ((done, what), watch) of ``steps`` in turn (:meth:`wait_until`); False at the first that fails."""
        return all(self.wait_until(done, what, watch) for (done, what), watch in steps)

    # -------------------------------------------------------------- the stall watch
    def watch_for_stalls(self, specs: list[NodeSpec]) -> None:
        """From the resume on: hear the simulator and the learners, and know when the graph progresses."""
        heartbeats = heartbeat_sources(specs)
        learners = {spec.robot: spec.name for spec in specs if spec.kind.learner}
        self.stall = StallWatch(self.args.stall_time, time.monotonic(), list(heartbeats.values()), learners)
        self.monitor.watch_for_stalls(self.stall, heartbeats)

    def give_startup_time(self, child: str) -> None:
        """The nodes of a (re)started ``child`` may start up unheard (loading their compiled kernels) before a stall counts."""
        if self.stall is not None:
            for node, host in self.processes.host.items():
                if host == child and node in self.stall.heard_at:
                    self.stall.restarted(node, time.monotonic(), self.args.start_timeout)

    def check_stall(self) -> None:
        """A stalled graph: restart the node to blame (--respawn, while it has respawns left) or fail the run naming it."""
        if self.stall is None or self.trials.sim_done or self.status.failed:
            return
        now = time.monotonic()
        stall = self.stall.verdict(now, "retrieval" if "retrieval" in self.processes.host else None)
        if stall is None:
            return
        child = self.processes.child_of(stall.node)
        if self.respawner.allowed(child) and child.proc.poll() is None:
            self.status.warnings.append(stall.report)
            self.status.say(f"{stall.report}; killing {child.spec.name} (pid {child.proc.pid}) to respawn it")
            self.processes.kill(child.spec.name)  # the respawner's check respawns it (a stopped process too)
            self.stall.killed(stall.node, now, self.args.start_timeout)
        else:
            self.status.failed = stall.report + ("; it has no respawns left" if self.args.respawn else "; stopping the run (--respawn would restart it)")

    # -------------------------------------------------------------- the run
    def play(self) -> int:
        a, monitor = self.args, self.monitor
        specs = {spec.name: spec for spec in self.specs()}
        if not self.start_tools(specs) or not self.start_graph(specs):
            return 1
        # Every node is seen (the simulator paused): its parameters for run.json, then play.
        monitor.spin_for(DISCOVERY_SETTLE)
        self.in_force = monitor.ask_parameters(list(specs.values()))
        monitor.resumed = True
        self.watch_for_stalls(list(specs.values()))
        if not monitor.call(monitor.resume):
            return 1
        # Done with waiting for the service: a client left here would get a copy of every answer.
        monitor.node.destroy_client(monitor.service)
        self.started = time.monotonic()
        if not a.no_progress:
            from tqdm import tqdm

            self.status.bar = tqdm(total=a.trials, unit="trial", desc=f"{a.algorithm} {a.mode}", dynamic_ncols=True,
                                   mininterval=PROGRESS_REFRESH, file=sys.stderr)  # fmt: skip
        last_result = None
        while not self.status.interrupted:
            monitor.spin()
            self.respawner.check()
            monitor.check_other_graph()
            self.check_stall()
            if self.status.failed:
                return 1
            if len(self.trials.outcomes) >= a.trials or self.trials.sim_done:
                last_result = last_result or time.monotonic()
                if self.trials.last_stats_in():
                    break
                if time.monotonic() - last_result > STATS_TIMEOUT:
                    self.status.say(f"the learners' statistics of the last trial did not come within {STATS_TIMEOUT:g} s")
                    break
        self.ended = time.monotonic()
        return 0

    def run(self) -> int:
        refusal = self.processes.prepare()
        if refusal is not None:
            print(f"cbharl-launch: {refusal}", file=sys.stderr)
            return 2
        signal.signal(signal.SIGINT, self.on_signal)
        signal.signal(signal.SIGTERM, self.on_signal)
        from cbharl_bringup.ros.monitor import GraphMonitor  # the workspace's messages, once its environment is checked

        self.monitor = GraphMonitor(self.ns, self.args.algorithm, self.processes, self.status, self.on_result, self.trials.add_stats)
        self.monitor.await_discovery()
        self.monitor.check_other_graph(force=True)
        results.load_plotting()
        self.commit = git_commit()
        self.wall_start = datetime.datetime.now(datetime.timezone.utc)
        code = 1
        try:
            if not self.status.failed:
                code = self.play()
        except OSError as err:  # a params file of a node that cannot be written (a full disk)
            self.status.failed = f"cannot write {err.filename or 'a file'} ({err.strerror or err})"
        finally:
            self.processes.stop(while_waiting=self.draw_learning_curve)
            if self.status.bar is not None:
                self.status.bar.close()
                self.status.bar = None
            self.monitor.close()
        if not self.status.bad_setup:
            self.respawner.check_final_checkpoints()
        unwritten = self.write_outputs()
        for line in [*self.status.warnings, *unwritten]:
            print(f"cbharl-launch: {line}", file=sys.stderr)
        if self.status.failed:
            print(f"cbharl-launch: {self.status.failed}", file=sys.stderr)
            return 2 if self.status.bad_setup else 1
        if unwritten:
            return 1
        if self.status.interrupted:
            print("cbharl-launch: interrupted; stopped the graph", file=sys.stderr)
            return 130
        return code

    # -------------------------------------------------------------- outputs
    def draw_learning_curve(self) -> None:
        if self.trials.outcomes:
            a = self.args
            title = f"{a.algorithm}, seed {a.seed}, session {a.session}, {a.mode}: {len(self.trials.outcomes)} trials"
            self.curve = results.learning_curve_png(self.trials.outcomes, title)

    def write_outputs(self) -> list[str]:
        """Write every output file that can be written; one line for each that could not (a full disk: run.json says which)."""
        wall = (self.ended or time.monotonic()) - self.started
        children = self.processes.children
        specs = {spec.name: spec for spec in self.specs()} | {m.name: m for child in children.values() for m in child.members}

        def record(unwritten: list[str], files: dict) -> dict:
            return results.run_record(
                self.args, command=[sys.executable, "-m", MODULE, *sys.argv[1:]], namespace=self.ns, trials=self.trials,
                commit=self.commit, started=self.wall_start, wall=wall, status=self.status, unwritten=unwritten,
                config=results.run_config(self.args, self.in_force, specs), nodes=results.nodes_record(children, self.in_force),
                files=files)  # fmt: skip

        show = not self.args.quiet and not self.status.bad_setup
        rows = self.trials.joined_rows(self.status.interrupted)
        return results.write_outputs(self.out, rows, self.curve, record,
                                     (lambda run: results.summary(run, self.trials.outcomes, wall)) if show else None)  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    try:
        return Launcher(parse_args(argv)).run()
    except KeyboardInterrupt:  # before the launcher's own handler is in place
        print("cbharl-launch: interrupted while starting", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
