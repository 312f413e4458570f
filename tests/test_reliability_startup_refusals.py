"""Reliability, round 2 (issue 12): the faults a probe of bad inputs found, each shown to be handled.

Node-level faults start the nodes themselves (the ``spawn`` fixture); the launcher's run
its own launcher processes, each in a domain of its own (:func:`domain`).
"""

from __future__ import annotations

import csv
import json
import math
import os
import re
import signal
import subprocess
import sys
import time

import pytest
from cbharl_msgs.msg import FieldState, LearningStats, TrialResult
from cbharl_msgs.srv import ResetTrial
from std_srvs.srv import Trigger
from conftest import other_domain, wait_for_line
from launched import LaunchedGraph
from rosprobe import RETRIEVAL, Probe, learner_argv, node_argv, program_lines, simulator_argv, spin_all, stop
from test_casebase import GOOD as GOOD_CASE
from test_retrieval_node import ask, state_at_case

from cbharl_agents import checkpoint
from cbharl_agents.learner import LearnerConfig
from cbharl_bringup.results import CSV_FIELDS
from cbharl_framework.ros import graph
from cbharl_sim.ros.simulator_node import SIM_TIME_REFUSAL
from cbharl_framework.ros.writers import ADVICE
from cbharl_sim.seeding import MAX_SEED


@pytest.fixture
def probe():
    p = Probe("round2_probe")
    yield p
    p.close()


def one_line(result: subprocess.CompletedProcess) -> str:
    """The one line a program that refused to start printed (and nothing else: no traceback)."""
    lines = program_lines(result.stdout + result.stderr)
    assert len(lines) == 1, lines
    return lines[0]


pytestmark = [pytest.mark.graph, pytest.mark.timeout(300)]

RESPAWN_TRIALS = 20  # the respawn run: alpha changed after 5 trials, a learner killed after 10


# ------------------------------------------------------------------ item 7: service requests
def test_a_reset_request_the_simulator_cannot_honour_is_refused_with_the_reason_and_it_keeps_running(spawn, probe):
    sim = spawn(*simulator_argv("mode:=realtime", "rate_hz:=50.0", "markers_hz:=0.0"))
    states = probe.record(FieldState, graph.FIELD_STATE, graph.FIELD_STATE_QOS)
    probe.spin_until(lambda: len(states) >= 3, 60, "the first field states")
    answer = probe.call(ResetTrial, "/simulator/reset_trial", ResetTrial.Request(use_seed=True, seed=MAX_SEED + 1))
    assert not answer.success and f"run seed {MAX_SEED + 1} is out of range 0..{MAX_SEED}" in answer.message
    seen = len(states)
    probe.spin_until(lambda: len(states) >= seen + 20, 60, "states after the refused request")
    trial = states[-1][1].trial
    assert probe.call(ResetTrial, "/simulator/reset_trial", ResetTrial.Request(use_seed=True, seed=MAX_SEED)).success
    probe.spin_until(lambda: states[-1][1].trial > trial, 60, "the trial the good request started")
    assert sim.poll() is None


def test_requests_after_max_trials_are_played_are_refused_with_the_reason(spawn, probe):
    # No tick comes once max_trials are played: a reset, pause or resume answered success:true did nothing.
    sim = spawn(*simulator_argv("mode:=realtime", "rate_hz:=400.0", "markers_hz:=0.0", "max_trials:=1"))
    states = probe.record(FieldState, graph.FIELD_STATE, graph.FIELD_STATE_QOS)
    probe.spin_until(lambda: any(msg.done for _, msg in states), 120, "the end of the only trial")
    refusal = "refused: max_trials (1) trials are played; raise max_trials first for another trial"
    assert probe.call(ResetTrial, "/simulator/reset_trial", ResetTrial.Request()).message == refusal
    for service in ("/simulator/resume", "/simulator/pause"):
        answer = probe.call(Trigger, service, Trigger.Request())
        assert not answer.success and answer.message == refusal, (service, answer)
    assert sim.poll() is None


# ------------------------------------------------------------------ item 4: use_sim_time on the simulator
def test_use_sim_time_on_the_simulator_is_refused_at_start_with_one_line(tmp_path):
    params = tmp_path / "sim.yaml"
    params.write_text("/**:\n  ros__parameters:\n    use_sim_time: true\n")
    for argv in (simulator_argv("use_sim_time:=true"), [*simulator_argv(), "--params-file", str(params)]):
        result = subprocess.run(argv, capture_output=True, text=True, timeout=60)
        assert result.returncode == 2 and one_line(result) == f"simulator: {SIM_TIME_REFUSAL}"


def test_use_sim_time_set_on_a_running_simulator_is_rejected_and_the_state_stream_goes_on(spawn, probe):
    sim = spawn(*simulator_argv("mode:=realtime", "rate_hz:=50.0", "markers_hz:=0.0"))
    states = probe.record(FieldState, graph.FIELD_STATE, graph.FIELD_STATE_QOS)
    probe.spin_until(lambda: len(states) >= 3, 60, "the first field states")
    refused = probe.set_parameter("/simulator", "use_sim_time", True)
    assert not refused.successful and refused.reason == SIM_TIME_REFUSAL
    assert probe.get_parameter("/simulator", "use_sim_time") is False
    seen = len(states)
    probe.spin_until(lambda: len(states) >= seen + 20, 60, "states after the refused change")
    assert sim.poll() is None


# ------------------------------------------------------------------ the launcher's runs
def domain(k: int) -> int:
    """The k-th domain of this file's launcher runs: away from the test's own and test_learner_graph's."""
    return other_domain(10 + k)


LAUNCH_TIMEOUT = 240.0  # [s] for a launcher run to end (a busy two-core machine)


class Launch(LaunchedGraph):
    """A launcher process of this file, in domain ``dom``."""

    def __init__(self, out, *args: str, dom: int) -> None:
        super().__init__(out, "--seed", "4", *args, env=dict(os.environ, ROS_DOMAIN_ID=str(dom)))

    def wait(self, timeout: float = LAUNCH_TIMEOUT) -> int:
        code = super().wait(timeout)
        if code is None:
            pytest.fail(f"the launcher did not end within {timeout:g} s; its output:\n{self.output}")
        return code


@pytest.fixture
def launch():
    runs: list[Launch] = []

    def start(out, *args: str, dom: int) -> Launch:
        runs.append(Launch(out, *args, dom=dom))
        return runs[-1]

    yield start
    for run in runs:
        run.end()


def rows_of(out) -> list[dict]:
    return list(csv.DictReader((out / "trials.csv").open()))


STATS_COLUMNS = [name for name in CSV_FIELDS if name.endswith(("_attacker1", "_attacker2"))
                 and not name.startswith(("return_", "decisions_"))]  # fmt: skip


def complete_or_explained(row: dict) -> bool:
    """Every learner-statistics cell filled, or the row's notes say whose are missing and why."""
    for robot in ("attacker1", "attacker2"):
        empty = [name for name in STATS_COLUMNS if name.endswith(robot) and row[name] == ""]
        if empty and f"no statistics from {robot}: " not in row["notes"]:
            return False
    return True


def test_the_first_trials_have_their_learner_statistics(launch, tmp_path):
    run = launch(tmp_path / "q", "--algorithm", "q", "--trials", "15", dom=domain(1))
    assert run.wait() == 0, run.output
    rows = rows_of(tmp_path / "q")
    assert len(rows) == 15
    assert all(row[name] != "" for row in rows for name in STATS_COLUMNS), [row["trial"] for row in rows if "" in row.values()]


def test_learning_statistics_sent_before_a_subscription_matched_still_reach_it():
    """The launcher's subscription may match a learner's publisher after its first statistics went out."""
    sender, late = Probe("round2_stats_sender"), None
    try:
        publisher = sender.node.create_publisher(LearningStats, "/round2/learning_stats", graph.LEARNING_STATS_QOS)
        for trial in range(3):
            publisher.publish(LearningStats(trial=trial))
        late = Probe("round2_stats_late")
        received = late.record(LearningStats, "/round2/learning_stats", graph.LEARNING_STATS_QOS)
        spin_all([sender, late], 0.0)
        deadline = 30.0
        while len(received) < 3 and deadline > 0:
            spin_all([sender, late], 0.1)
            deadline -= 0.1
        assert [m.trial for _, m in received] == [0, 1, 2]
    finally:
        for probe_ in (sender, late):
            if probe_ is not None:
                probe_.close()


def test_a_respawned_learner_resumes_with_the_config_changed_at_runtime_and_no_row_is_left_unexplained(launch, tmp_path):
    """--respawn alone (no --checkpoint-every): checkpoints every trial; alpha set at runtime survives the respawn."""
    out, dom = tmp_path / "respawn", domain(2)
    probe = Probe("round2_respawn", dom)
    try:
        results = probe.record(TrialResult, graph.TRIAL_RESULT, graph.TRIAL_RESULT_QOS)
        run = launch(out, "--algorithm", "q", "--trials", str(RESPAWN_TRIALS), "--respawn", dom=dom)
        probe.spin_until(lambda: len(results) >= 5, LAUNCH_TIMEOUT, "5 trials")
        assert probe.set_parameter("/attacker1/learner", "alpha", 0.3).successful
        probe.spin_until(lambda: len(results) >= 10, LAUNCH_TIMEOUT, "10 trials")
        victim = run.pids()["learner_attacker1"][-1]
        os.kill(victim, signal.SIGKILL)
        assert run.wait() == 0, run.output
    finally:
        probe.close()
    assert re.search(rf"learner_attacker1 \(pid {victim}\) exited with code -9; it resumes from its checkpoint after \d+ trials",
                     run.output), run.output  # fmt: skip
    for robot, alpha in ((0, 0.3), (1, LearnerConfig().alpha)):
        final = checkpoint.load(out / "checkpoints" / f"attacker{robot + 1}.ckpt", algorithm="q", seed=4, session=0, robot=robot)
        assert final.config.alpha == alpha
        # A trial that ended between the learner's last save and its death is not in its table: then the launcher says so.
        assert final.trials == RESPAWN_TRIALS or (robot == 0 and final.trials == RESPAWN_TRIALS - 1 and f"learner_attacker1's table holds "
                                      f"{RESPAWN_TRIALS - 1} of the {RESPAWN_TRIALS} trials played" in run.output), (robot, final.trials, run.output)  # fmt: skip
    rows = rows_of(out)
    assert len(rows) == RESPAWN_TRIALS and all(complete_or_explained(row) for row in rows), [r for r in rows if not complete_or_explained(r)]
    assert json.loads((out / "run.json").read_text())["nodes"]["learner_attacker1"]["resumes"][0]["resumed_from"] >= 9


def test_a_learner_respawned_without_a_checkpoint_is_said_to_have_lost_its_learning(launch, tmp_path):
    out, dom = tmp_path / "fresh", domain(3)
    probe = Probe("round2_fresh", dom)
    try:
        results = probe.record(TrialResult, graph.TRIAL_RESULT, graph.TRIAL_RESULT_QOS)
        run = launch(out, "--algorithm", "q", "--trials", "18", "--respawn", "--checkpoint-every", "0", dom=dom)
        probe.spin_until(lambda: len(results) >= 8, LAUNCH_TIMEOUT, "8 trials")
        os.kill(run.pids()["learner_attacker1"][-1], signal.SIGKILL)
        assert run.wait() == 0, run.output
    finally:
        probe.close()
    said = re.findall(r"learner_attacker1 is respawned WITHOUT its learning: no checkpoint was saved yet \(attacker1.ckpt; "
                      r"--checkpoint-every 0\); it starts from a fresh table, losing the (\d+) trials it had learned", run.output)  # fmt: skip
    assert len(said) == 2 and int(said[0]) >= 7, run.output  # at the respawn and again at the end
    warnings = json.loads((out / "run.json").read_text())["warnings"]
    assert len(warnings) == 2 and re.match(r"learner_attacker1's table holds \d+ of the 18 trials played", warnings[1]), warnings


def other_graph_refusal(dom: int) -> str:
    """The launcher's one line when another graph is in its domain: it names the nodes of that graph it has
    discovered by then or, if discovery has brought their topics and services before their names, those."""
    name = r"(?:/launcher|/simulator|/attacker1/learner|/attacker2/learner)"
    endpoint = r"(?:a simulator publishing /trial_result|a simulator serving /simulator/pause|a learner publishing /attacker[12]/learning_stats)"
    seen = rf"(?:nodes named {name}(?:, {name})*|{endpoint}(?:, {endpoint})* \(nodes this launcher did not start\))"
    return (rf"cbharl-launch: ROS_DOMAIN_ID {dom} already has {seen}: another graph runs there \(or one killed less than 20 s "
            r"ago\); start this one with --namespace NS, or with another ROS_DOMAIN_ID\n")  # fmt: skip


def test_a_second_graph_in_the_same_domain_is_refused_naming_the_nodes(launch, tmp_path):
    dom = domain(4)
    probe = Probe("round2_second", dom)
    try:
        results = probe.record(TrialResult, graph.TRIAL_RESULT, graph.TRIAL_RESULT_QOS)
        first = launch(tmp_path / "first", "--algorithm", "q", "--trials", "100000", dom=dom)
        probe.spin_until(lambda: len(results) >= 3, LAUNCH_TIMEOUT, "the first graph's trials")
        second = launch(tmp_path / "second", "--algorithm", "q", "--trials", "10", "--quiet", dom=dom)
        assert second.wait() == 2, second.output
        assert len(second.lines) == 1 and re.fullmatch(other_graph_refusal(dom), second.lines[0]), second.lines
        seen = len(results)
        probe.spin_until(lambda: len(results) >= seen + 3, LAUNCH_TIMEOUT, "the first graph going on")
        assert first.proc.poll() is None
        os.killpg(first.proc.pid, signal.SIGINT)
        assert first.wait() == 130, first.output
    finally:
        probe.close()


def test_a_simulator_known_only_by_its_topics_is_refused_and_never_paused(launch, tmp_path):
    """Discovery can bring another graph's endpoints before its node names (seen under load): a node of
    another name that publishes this graph's results and serves its pause is another simulator."""
    dom = domain(8)
    impostor = Probe("round2_impostor", dom)
    try:
        impostor.node.create_publisher(TrialResult, graph.TRIAL_RESULT, graph.TRIAL_RESULT_QOS)
        paused = []
        impostor.node.create_service(Trigger, "/simulator/pause", lambda request, response: paused.append(1) or response)
        run = launch(tmp_path / "out", "--algorithm", "q", "--trials", "5", "--quiet", dom=dom)
        impostor.spin_until(lambda: run.proc.poll() is not None, LAUNCH_TIMEOUT, "the launcher to end")
        assert run.wait() == 2 and len(run.lines) == 1 and re.fullmatch(
            rf"cbharl-launch: ROS_DOMAIN_ID {dom} already has a simulator publishing /trial_result, a simulator serving "
            r"/simulator/pause \(nodes this launcher did not start\): another graph runs there .*\n", run.lines[0]), run.output  # fmt: skip
        assert not paused
        assert not (tmp_path / "out" / "logs" / "simulator.log").exists()  # refused before it started a node
    finally:
        impostor.close()


def test_two_graphs_started_together_in_one_domain_do_not_both_run(launch, tmp_path):
    """Endless runs: if both ran, neither would end by itself (and a start skewed by load cannot let one finish first)."""
    dom = domain(5)
    probe = Probe("round2_together", dom)
    try:
        results = probe.record(TrialResult, graph.TRIAL_RESULT, graph.TRIAL_RESULT_QOS)
        runs = [launch(tmp_path / f"g{k}", "--algorithm", "q", "--trials", "100000", "--seed", str(k), "--quiet", dom=dom)
                for k in (1, 2)]  # fmt: skip
        probe.spin_until(lambda: any(run.proc.poll() is not None for run in runs), LAUNCH_TIMEOUT, "one of the two to refuse")
        refused = next(run for run in runs if run.proc.poll() is not None)
        other = runs[1 - runs.index(refused)]
        # The other one refused too, or it runs its graph: then its trials come, and it stops on Ctrl-C.
        probe.spin_until(lambda: other.proc.poll() is not None or results, LAUNCH_TIMEOUT, "the other to refuse or to play")
        if other.proc.poll() is None:
            os.killpg(other.proc.pid, signal.SIGINT)
            assert other.wait() == 130, other.output
            ran = [other]
        else:
            ran = []
    finally:
        probe.close()
    for run in runs:
        if run not in ran:
            assert run.wait() == 2 and len(run.lines) == 1 and re.fullmatch(other_graph_refusal(dom), run.lines[0]), run.output


def test_a_simulator_or_learner_that_sees_another_simulator_on_its_topics_says_so(spawn):
    argv = simulator_argv("mode:=realtime", "rate_hz:=400.0", "markers_hz:=0.0")
    sims = [spawn(*argv), spawn(*argv)]
    learner = spawn(*learner_argv("attacker1", "algorithm:=q", "mode:=realtime"))
    for sim in sims:
        wait_for_line(sim, re.compile(rf"ERROR.*another simulator publishes /trial_result: {re.escape(ADVICE)}"), 120)
    wait_for_line(learner, re.compile(rf"ERROR.*two simulators publish /field_state: {re.escape(ADVICE)}"), 120)
    assert all(proc.poll() is None for proc in [*sims, learner])


def test_a_learner_that_sees_another_learner_of_its_robot_says_so(spawn):
    sim = spawn(*simulator_argv("mode:=realtime", "rate_hz:=400.0", "markers_hz:=0.0"))
    learners = [spawn(*learner_argv("attacker1", "algorithm:=q", "mode:=realtime")) for _ in range(2)]
    for learner in learners:
        wait_for_line(learner, re.compile(rf"ERROR.*another learner of attacker1 publishes /attacker1/learning_stats: {re.escape(ADVICE)}"),
                      120)  # fmt: skip
    assert all(proc.poll() is None for proc in [sim, *learners])


# ------------------------------------------------------------------ start-up refusals: one line, never a traceback
def test_a_bad_start_up_input_stops_a_node_with_one_line(tmp_path):
    malformed = tmp_path / "malformed.yaml"
    malformed.write_text("a: [\n")
    deep, long_int, scalar, sequence = (tmp_path / f"{name}.yaml" for name in ("deep", "long_int", "scalar", "sequence"))
    deep.write_text("/**:\n  ros__parameters:\n    x: " + "[" * 100_000 + "]" * 100_000 + "\n")
    long_int.write_text("/**:\n  ros__parameters:\n    rate_hz: " + "1" * 5000 + "\n")
    scalar.write_text("42\n")
    sequence.write_text("- 1\n- 2\n")
    no_parameters = tmp_path / "no_parameters.yaml"
    no_parameters.write_text("/simulator:\n  rate_hz: 5.0\n")
    cases = [
        # Probe of issue 12, round 4: a section without ros__parameters (rcl logged a line of its own first),
        # a wrongly typed value of a parameter rclpy declares itself.
        ([*simulator_argv(), "--params-file", str(no_parameters)],
         f"simulator: --params-file {no_parameters}: /simulator/rate_hz = 5.0 is not allowed: expected a mapping holding ros__parameters"),
        (simulator_argv("use_sim_time:=1"), "simulator: "),
        (simulator_argv("rate_hx:=5.0"), "simulator: rate_hx is not a parameter of /simulator (given at start-up, in -p or a "
                                         "params file); did you mean 'rate_hz'?"),
        ([*simulator_argv(), "--params-file", str(tmp_path / "missing.yaml")],
         f"simulator: --params-file {tmp_path / 'missing.yaml'}: cannot read it (No such file or directory)"),
        ([*simulator_argv(), "--params-file", str(malformed)],
         f"simulator: --params-file {malformed}: not valid YAML at line 2, column 1"),
        ([*simulator_argv(), "--params-file", str(tmp_path)], f"simulator: --params-file {tmp_path}: is a directory"),
        # Probe of issue 12, round 3: YAML that parses into nothing usable, or into no mapping of nodes.
        ([*simulator_argv(), "--params-file", str(deep)], f"simulator: --params-file {deep}: too large at line 3, column "),
        ([*simulator_argv(), "--params-file", str(long_int)], f"simulator: --params-file {long_int}: not valid YAML at line 3, column 14: Exceeds the limit"),
        ([*simulator_argv(), "--params-file", str(scalar)],
         f"simulator: --params-file {scalar}: the top level must be a mapping of node names to their ros__parameters, got a int"),
        ([*simulator_argv(), "--params-file", str(sequence)],
         f"simulator: --params-file {sequence}: the top level must be a mapping of node names to their ros__parameters, got a list"),
    ]  # fmt: skip
    for argv, expected in cases:
        result = subprocess.run(argv, capture_output=True, text=True, timeout=60)
        # (A node that starts before its undeclared parameter is found has logged its start-up line.)
        refusals = [line for line in (result.stdout + result.stderr).strip().splitlines() if not line.startswith("[INFO]")]
        assert result.returncode == 2 and len(refusals) == 1 and refusals[0].startswith(expected), (result.returncode, result.stderr)


def test_a_params_file_no_section_of_which_applies_to_the_node_is_said(spawn, tmp_path):
    """rcl ignores it without a word (a typo: /simulater); the node warns and runs (one file may serve several nodes)."""
    typo = tmp_path / "typo.yaml"
    typo.write_text("/simulater:\n  ros__parameters:\n    rate_hz: 5.0\n")
    sim = spawn(*simulator_argv(), "--params-file", str(typo))
    wait_for_line(sim, re.compile(rf"WARN.*--params-file {re.escape(str(typo))}: no section applies to node /simulator "
                                  r"\(sections: /simulater\); its values are not used here"), 120)  # fmt: skip
    assert sim.poll() is None


STOPPED_IN_A_CALLBACK = """
from std_msgs.msg import Empty
from rclpy.node import Node
from cbharl_framework.ros.run import run_node

class Stopped(Node):
    def __init__(self):
        super().__init__("probe12b_stopped")
        self.pub = self.create_publisher(Empty, "probe12b", 1)
        self.create_timer(0.05, self.tick)

    def tick(self):
        self.context.try_shutdown()  # what rclpy's SIGINT/SIGTERM handler does, here inside a callback
        self.pub.publish(Empty())

run_node("probe12b", Stopped, before_destroy=lambda node: print("before_destroy ran"))
"""


def test_a_context_shut_down_inside_a_callback_is_a_clean_stop():
    """rclpy raises then (a publish on the invalid context: RCLError; a take on a destroyed subscription: RuntimeError);
    a learner stopped so by SIGINT or SIGTERM printed a traceback and exited 1 (its statistics of the trial lost)."""
    result = subprocess.run([sys.executable, "-c", STOPPED_IN_A_CALLBACK], capture_output=True, text=True, timeout=90)
    assert "Traceback" not in result.stderr and result.returncode == 0, (result.returncode, result.stderr[-2000:])
    assert "before_destroy ran" in result.stdout


@pytest.mark.parametrize("inherited", ["sigint_default", "sigint_ignored"])
def test_ctrl_c_while_a_large_case_file_loads_stops_the_service_with_one_line(spawn, tmp_path, inherited):
    """Also when the node inherits SIGINT ignored (``nohup make test &``, a script's background job), and when
    Ctrl-C comes twice: the second lands while the first is being handled (once seen under load: exit -2, a
    KeyboardInterrupt traceback from inside the first one's handling)."""
    case = GOOD_CASE.split("\n", 1)[1]
    big = tmp_path / "big.yaml"
    big.write_text("cases:\n" + "".join(case.replace("wing_left", f"wing_{i}") for i in range(30_000)))
    ignoring = ["bash", "-c", "trap '' INT; exec \"$@\"", "bash"] if inherited == "sigint_ignored" else []
    node = spawn(*ignoring, *node_argv(RETRIEVAL, f"case_file:={big}"))
    wait_for_line(node, re.compile(rf"loading case file {re.escape(str(big))} \(\d+\.\d MiB\)$"), 120)
    for _ in range(3):
        os.killpg(node.pid, signal.SIGINT)
        time.sleep(0.01)
    output = stop(node)
    assert node.returncode == 130 and output.strip().splitlines() == ["retrieval: interrupted while starting"], output


@pytest.mark.parametrize("kind", ["malformed_params", "unknown_parameter", "use_sim_time", "no_such_node"])
def test_a_params_file_a_node_refuses_stops_the_launcher_with_that_line(launch, tmp_path, kind):
    params = tmp_path / "extra.yaml"
    option, text, expected = {
        "malformed_params": ("--learner-params", "a: [\n", f"cbharl-launch: --learner-params {params}: not valid YAML"),
        # Both learners refuse it; whichever says so first is the one quoted.
        "unknown_parameter": ("--learner-params", "/**:\n  ros__parameters:\n    alpah: 0.5\n",
                              re.compile(r"cbharl-launch: learner: alpah is not a parameter of /attacker[12]/learner")),
        "use_sim_time": ("--sim-params", "/**:\n  ros__parameters:\n    use_sim_time: true\n", f"cbharl-launch: simulator: {SIM_TIME_REFUSAL}"),
        # rcl ignored a section for a node that does not exist without a word.
        "no_such_node": ("--learner-params", "/attacker3/learner:\n  ros__parameters:\n    alpha: 0.9\n",
                         f"cbharl-launch: --learner-params {params}: section /attacker3/learner applies to none of the nodes"),
    }[kind]  # fmt: skip
    params.write_text(text)
    run = launch(tmp_path / "out", "--algorithm", "q", "--trials", "5", "--quiet", option, str(params), dom=domain(6))
    assert run.wait() == 2
    lines = program_lines(run.output)
    matches = expected.match(lines[0]) if isinstance(expected, re.Pattern) else lines[0].startswith(expected)
    assert len(lines) == 1 and matches, run.output


def test_launcher_command_line_mistakes_are_one_line(tmp_path):
    cases = [
        (["--namespace", "1bad"], "cbharl-launch: --namespace '1bad' is not a ROS namespace"),
        (["--algorithm", "q", "--case-file", str(tmp_path / "x.yaml")], "cbharl-launch: --case-file is for the retrieval service"),
        (["--sim-params", str(tmp_path / "missing.yaml")], f"cbharl-launch: --sim-params {tmp_path / 'missing.yaml'}: cannot read it"),
        (["--out", "/proc/cannot/be/made"], "cbharl-launch: --out /proc/cannot/be/made: cannot create it"),
        (["--trials", "0"], "cbharl-launch: argument --trials: 0 is not allowed: expected an integer >= 1 and <= 10000000"),
    ]
    for args, expected in cases:
        result = subprocess.run([sys.executable, "-m", "cbharl_bringup.ros.launch", *args], capture_output=True, text=True, timeout=60)
        assert result.returncode == 2 and one_line(result).startswith(expected), (args, result.stderr)


def test_positions_far_off_the_field_in_a_retrieval_request_are_refused_with_the_reason(spawn, probe):
    node = spawn(*node_argv(RETRIEVAL))
    far = state_at_case(0)
    far.ball.x = 1.0e6
    answer = ask(probe, far, 0)
    assert not answer.found and answer.reason == "malformed state: ball.x is 1e+06 m, off the field (|x| <= 4 m: the carpet and 1 m)"
    assert ask(probe, state_at_case(0), 0).found and node.poll() is None


def test_every_float_field_of_a_retrieval_request_is_checked(spawn, probe):
    node = spawn(*node_argv(RETRIEVAL))
    bad = {
        "robots[0].heading is 1e+300 rad": lambda s: setattr(s.robots[0], "heading", 1e300),
        "ball_velocity is (1e+308, 0, 0) m/s": lambda s: setattr(s.ball_velocity, "x", 1e308),
        "dt is nan, not a finite number": lambda s: setattr(s, "dt", math.nan),
        "dt is 0 s, expected 0.005 to 0.05 s": lambda s: setattr(s, "dt", 0.0),
        "ball.z is 1e+09 m": lambda s: setattr(s.ball, "z", 1e9),
        "robots[2].position.z is inf, not a finite number": lambda s: setattr(s.robots[2].position, "z", math.inf),
        "trial_return is 1e+200": lambda s: setattr(s, "trial_return", 1e200),
    }
    for reason, spoil in bad.items():
        state = state_at_case(0)
        spoil(state)
        answer = ask(probe, state, 0)
        assert not answer.found and answer.reason.startswith(f"malformed state: {reason}"), (reason, answer.reason)
    state = state_at_case(0)
    state.robots[0].must_decide, state.robots[0].decision_step = True, 2**32 - 1
    answer = ask(probe, state, 0)
    assert not answer.found and "robots[0].decision_step is 4294967295, expected at most step" in answer.reason, answer.reason
    assert ask(probe, state_at_case(0), 0).found and node.poll() is None


# ------------------------------------------------------------------ a full disk
@pytest.fixture
def small_disk(tmp_path):
    """A tmpfs (root) of 3 checkpoints: room for both robots' first ones and the run's other files, not for a
    save beside them (the temporary file of an atomic save needs a third)."""
    from cbharl_agents.agent import RobotAgent

    learner = RobotAgent("q", 0, LearnerConfig(), 0, 0).learner
    size = len(checkpoint.checkpoint_bytes(learner, algorithm="q", seed=0, session=0, config=LearnerConfig(), trials=0))
    where = tmp_path / "disk"
    where.mkdir()
    pages = -(-3 * size // 4096)
    subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={pages * 4096}", "tmpfs", str(where)], check=True)
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], check=True)


def test_a_full_disk_is_said_in_one_line_each_and_run_json_says_what_was_lost(launch, small_disk):
    out = small_disk / "run"
    run = launch(out, "--algorithm", "q", "--trials", "10", "--checkpoint-every", "1", "--quiet", dom=domain(7))
    assert run.wait() == 1, run.output
    failure = run.lines[-1].rstrip("\n")
    assert re.match(r"cbharl-launch: learner_attacker\d's final checkpoint is not saved: .*; its log ends with: .*cannot save "
                    r"checkpoint .*attacker\d.ckpt after 10 trials \(No space left on device\); the last whole one stays", failure), run.output  # fmt: skip
    # Issue 22: the full disk costs both learners their final checkpoints, and the line named only the first.
    assert all(f"learner_attacker{r}'s final checkpoint is not saved" in failure for r in (1, 2)), failure
    logs = "".join(log.read_text() for log in (out / "logs").glob("*.log"))
    assert "Traceback" not in logs and "Traceback" not in run.output
    report = json.loads((out / "run.json").read_text())
    assert report["failed"] == failure.removeprefix("cbharl-launch: ")
    assert report["trials_played"] == 10
