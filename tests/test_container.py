"""Several nodes in one process (``cbharl_framework.ros.container``, ``cbharl-launch --compose``).

* The command line: every shape of mistake is one line, exit 2, before rclpy starts.
* Nodes of one container must share one executor: two that differ are refused, naming both.
* Each node reads its own ``--ros-args`` (namespace, parameters): two learners in one
  container, each in its attacker namespace, with a setting of its own.
* A refusal of one node names that node's program, as when it runs alone.
* The simulator's ``start_paused`` setting: no state until ``/simulator/resume``.
(The composed graph playing bit for bit as in-process, through the launcher: ``test_learner_graph.py``.)
"""

from __future__ import annotations

import sys

import pytest
from cbharl_framework.ros import container

pytestmark = pytest.mark.graph

SIM, RETRIEVAL, LEARNER = "cbharl_sim.ros.simulator_node", "cbharl_cbr.ros.retrieval_node", "cbharl_agents.ros.learner_node"


@pytest.mark.parametrize(
    "argv, says",
    [
        ([], "expected --node MODULE first, got nothing"),
        ([SIM], f"expected --node MODULE first, got {SIM}"),
        (["--node"], "--node needs a node module after it"),
        (["--node", "--node", SIM], "--node needs a node module after it"),
        (["--node", SIM, "-p", "seed:=1"], "its arguments must be --ros-args ..., got '-p'"),
    ],
)
def test_a_bad_command_line_is_one_line(argv, says):
    with pytest.raises(ValueError) as err:
        container.parse(argv)
    assert says in str(err.value) and "\n" not in str(err.value)


def test_each_node_gets_its_own_arguments():
    groups = container.parse(["--node", SIM, "--ros-args", "-p", "seed:=3", "--node", LEARNER, "--ros-args", "-r", "__ns:=/attacker1"])
    assert groups == [(SIM, ["--ros-args", "-p", "seed:=3"]), (LEARNER, ["--ros-args", "-r", "__ns:=/attacker1"])]


def run_container(spawn, *argv):
    return spawn(sys.executable, "-m", "cbharl_framework.ros.container", *argv)


@pytest.mark.parametrize(
    "argv, says",
    [
        (["--node", "cbharl_sim.no_such_module"], "container: --node cbharl_sim.no_such_module: cannot import it"),
        (["--node", "cbharl_sim.soccer"], "container: --node cbharl_sim.soccer: not a node module of this project"),
    ],
)
def test_a_module_that_is_not_a_node_stops_it_with_one_line(spawn, argv, says):
    proc = run_container(spawn, *argv)
    output = proc.communicate(timeout=60)[0]
    assert proc.returncode == 2 and output.strip().splitlines() == [output.strip()] and output.startswith(says), output


def test_nodes_of_one_process_share_one_executor(spawn):
    proc = run_container(spawn, "--node", SIM, "--ros-args", "-p", "executor:=events", "--node", RETRIEVAL)
    output = proc.communicate(timeout=120)[0]
    assert proc.returncode == 2, output
    last = output.strip().splitlines()[-1]
    assert last == ("container: the nodes of one process share one executor; given /simulator executor=events, "
                    "/retrieval executor=single"), output  # fmt: skip


def test_a_nodes_refusal_names_its_program(spawn):
    # A learner outside an attacker namespace refuses to start (exit 1), in a container as alone.
    proc = run_container(spawn, "--node", SIM, "--node", LEARNER)
    output = proc.communicate(timeout=120)[0]
    assert proc.returncode == 1 and output.strip().splitlines()[-1].startswith("learner: "), output


def test_each_node_reads_its_own_ros_args_and_the_simulator_starts_paused(spawn, tmp_path):
    from cbharl_msgs.msg import FieldState
    from rosprobe import Probe
    from std_srvs.srv import Trigger

    from cbharl_framework.ros import graph

    probe = Probe("container_probe")
    try:
        states = probe.record(FieldState, graph.FIELD_STATE, graph.FIELD_STATE_QOS)
        proc = run_container(
            spawn,
            "--node", SIM, "--ros-args", "-p", "mode:=lockstep", "-p", "start_paused:=true", "-p", "seed:=5",
            "--node", LEARNER, "--ros-args", "-r", "__ns:=/attacker1", "-p", "algorithm:=q", "-p", "mode:=lockstep",
            "-p", "seed:=5", "-p", f"checkpoint_dir:={tmp_path}",
            "--node", LEARNER, "--ros-args", "-r", "__ns:=/attacker2", "-p", "algorithm:=haql", "-p", "mode:=lockstep",
            "-p", "seed:=5", "-p", f"checkpoint_dir:={tmp_path}",
        )  # fmt: skip
        for robot in ("attacker1", "attacker2"):
            probe.spin_until(lambda r=robot: probe.node.count_publishers(f"/{r}/learning_stats") == 1, 120, f"learner {robot}")
        probe.spin_until(lambda: probe.node.count_services("/simulator/resume") == 1, 60, "the simulator")
        algorithms = {ns: probe.get_parameter(f"{ns}/learner", "algorithm") for ns in ("/attacker1", "/attacker2")}
        assert algorithms == {"/attacker1": "q", "/attacker2": "haql"}
        assert probe.get_parameter("/simulator", "seed") == 5
        probe.spin_for(1.0)
        assert states == [], "a simulator started paused published a state"
        assert probe.call(Trigger, "/simulator/resume", Trigger.Request()).success
        probe.spin_until(lambda: any(msg.trial >= 1 for _, msg in states), 60, "a second trial after the resume")
        assert proc.poll() is None, "the container stopped"
    finally:
        probe.close()


def test_every_node_has_its_last_word_even_if_one_fails():
    # A learner whose final save fails exits (SystemExit 1); the next node's before_destroy must still run.
    from cbharl_framework.ros.run import Component, before_destroy_all

    ran = []

    def fails(node):
        ran.append(node)
        raise SystemExit(1)

    made = [(Component("learner", object, before_destroy=fails), "first"), (Component("simulator", object), "second"),
            (Component("learner", object, before_destroy=ran.append), "third")]  # fmt: skip
    with pytest.raises(SystemExit) as stop:
        before_destroy_all(made)
    assert stop.value.code == 1 and ran == ["first", "third"]
