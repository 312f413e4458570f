"""Two graphs in one ROS domain: a second launcher is refused naming what it found (nodes, or their topics and
services), an impostor simulator is never paused, and a node that sees another writer of its topics says so.

The launcher's runs each use a domain of their own (:func:`conftest.other_domain`).
"""

from __future__ import annotations

import os
import re
import signal

import pytest
from cbharl_msgs.msg import TrialResult
from std_srvs.srv import Trigger
from conftest import LAUNCH_TIMEOUT, other_domain, wait_for_line
from rosprobe import Probe, learner_argv, program_lines, simulator_argv

from cbharl_framework.ros import graph
from cbharl_framework.ros.writers import ADVICE

pytestmark = [pytest.mark.graph, pytest.mark.timeout(300)]


def other_graph_refusal(dom: int) -> str:
    """The launcher's one line when another graph is in its domain: it names the nodes of that graph it has
    discovered by then or, if discovery has brought their topics and services before their names, those."""
    name = r"(?:/launcher|/simulator|/attacker1/learner|/attacker2/learner)"
    endpoint = r"(?:a simulator publishing /trial_result|a simulator serving /simulator/pause|a learner publishing /attacker[12]/learning_stats)"
    seen = rf"(?:nodes named {name}(?:, {name})*|{endpoint}(?:, {endpoint})* \(nodes this launcher did not start\))"
    return (rf"cbharl-launch: ROS_DOMAIN_ID {dom} already has {seen}: another graph runs there \(or one killed less than 20 s "
            r"ago\); start this one with --namespace NS, or with another ROS_DOMAIN_ID")  # fmt: skip


def test_a_second_graph_in_the_same_domain_is_refused_naming_the_nodes(launch, tmp_path):
    dom = other_domain(14)
    probe = Probe("other_graph_second", dom)
    try:
        results = probe.record(TrialResult, graph.TRIAL_RESULT, graph.TRIAL_RESULT_QOS)
        first = launch(tmp_path / "first", "--algorithm", "q", "--trials", "100000", dom=dom)
        probe.spin_until(lambda: len(results) >= 3, LAUNCH_TIMEOUT, "the first graph's trials")
        second = launch(tmp_path / "second", "--algorithm", "q", "--trials", "10", "--quiet", dom=dom)
        assert second.wait() == 2, second.output
        lines = program_lines(second.output)  # without Fast DDS's own log lines (eProsima/Fast-DDS#6117)
        assert len(lines) == 1 and re.fullmatch(other_graph_refusal(dom), lines[0]), second.output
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
    dom = other_domain(18)
    impostor = Probe("other_graph_impostor", dom)
    try:
        impostor.node.create_publisher(TrialResult, graph.TRIAL_RESULT, graph.TRIAL_RESULT_QOS)
        paused = []
        impostor.node.create_service(Trigger, "/simulator/pause", lambda request, response: paused.append(1) or response)
        run = launch(tmp_path / "out", "--algorithm", "q", "--trials", "5", "--quiet", dom=dom)
        impostor.spin_until(lambda: run.proc.poll() is not None, LAUNCH_TIMEOUT, "the launcher to end")
        assert run.wait() == 2, run.output
        lines = program_lines(run.output)
        assert len(lines) == 1 and re.fullmatch(
            rf"cbharl-launch: ROS_DOMAIN_ID {dom} already has a simulator publishing /trial_result, a simulator serving "
            r"/simulator/pause \(nodes this launcher did not start\): another graph runs there .*", lines[0]), run.output  # fmt: skip
        assert not paused
        assert not (tmp_path / "out" / "logs" / "simulator.log").exists()  # refused before it started a node
    finally:
        impostor.close()


def test_two_graphs_started_together_in_one_domain_do_not_both_run(launch, tmp_path):
    """Endless runs: if both ran, neither would end by itself (and a start skewed by load cannot let one finish first)."""
    dom = other_domain(15)
    probe = Probe("other_graph_together", dom)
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
            assert run.wait() == 2, run.output
            lines = program_lines(run.output)
            assert len(lines) == 1 and re.fullmatch(other_graph_refusal(dom), lines[0]), run.output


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
