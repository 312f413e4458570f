"""The whole graph through the launcher: nodes as processes, names, Ctrl-C, namespaces, lockstep equivalence.

Seven launcher runs go at once (their graphs are latency-bound, so together they take
about as long as the slowest), each under its own namespace but one, in the test's
ROS domain: that they do not disturb each other is itself part of the test.

* ``main``: CB-HAQL, no namespace: 20 trials, the names and types on the graph, then
  SIGINT to the launcher: everything stops within 10 s.
* ``eq_<algorithm>``: 50 lockstep trials of q, haql, cbhaql and cbr, which must equal
  ``teams.make_team`` + ``teams.play`` in-process (outcomes; final Q-tables from the
  learners' checkpoints), with zero retrieval timeouts.
* ``eq_resume``: CB-HAQL with ``--respawn``; learner attacker1 is stopped (SIGINT: it
  saves its checkpoint) after 15 trials and restarted by the launcher with
  ``resume``: the run still equals the uninterrupted in-process one.
* ``dies``: a learner is killed (SIGKILL): the launcher stops the graph and exits 1
  naming it.
"""

from __future__ import annotations

import csv
import functools
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from cbharl_msgs.msg import TrialResult
from rosprobe import Probe

from cbharl_agents import checkpoint, teams
from cbharl_agents.learner import LearnerConfig
from cbharl_cbr.casebase import load_case_base
from cbharl_cbr.retrieval import RetrievalConfig, Retriever
from cbharl_sim.config import SimConfig
from cbharl_sim.ros import graph
from cbharl_sim.soccer import SoccerBatch
from cbharl_sim.vocabulary import Outcome

pytestmark = pytest.mark.timeout(240)

SEED = 3
EQ_TRIALS = 50
ALGORITHMS = ("q", "haql", "cbhaql", "cbr")
MAIN_TRIALS = 20
RESUME_AFTER = 15  # trials before learner attacker1 of eq_resume is stopped
DIE_AFTER = 5
DEADLINE = 300.0  # [s] for all runs together (two cores, seven graphs)


class Run:
    """One launcher process; its output lines are collected by a thread."""

    def __init__(self, name: str, out, *args: str) -> None:
        self.name = name
        self.out = out
        self.namespace = next((args[i + 1] for i, a in enumerate(args) if a == "--namespace"), "")
        argv = [sys.executable, "-m", "cbharl_agents.ros.launch", "--no-progress", "--seed", str(SEED), "--out", str(out), *args]
        self.proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
        self.lines: list[str] = []
        self.thread = threading.Thread(target=lambda: self.lines.extend(iter(self.proc.stdout.readline, "")), daemon=True)
        self.thread.start()
        self.results: list = []
        self.snapshot: dict | None = None
        self.sigint_at: float | None = None
        self.exit_at: float | None = None
        self.acted = False

    def name_of(self, topic: str) -> str:
        return f"/{self.namespace}{topic}" if self.namespace else topic

    def pids(self) -> dict[str, list[int]]:
        """Every node process the launcher reported starting, by node name."""
        found: dict[str, list[int]] = {}
        for line in list(self.lines):
            match = re.search(r"started (\S+) \(pid (\d+)\)", line)
            if match:
                found.setdefault(match.group(1), []).append(int(match.group(2)))
        return found

    @property
    def output(self) -> str:
        return "".join(self.lines)


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:
        with open(f"/proc/{pid}/stat") as stat:
            return stat.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def snapshot(probe: Probe) -> dict:
    node = probe.node
    return {
        "topics": {name: types for name, types in node.get_topic_names_and_types()},
        "services": {name: types for name, types in node.get_service_names_and_types()},
        "nodes": {(ns.rstrip("/") + "/" + name) for name, ns in node.get_node_names_and_namespaces()},
        "field_state_publishers": node.count_publishers(graph.FIELD_STATE),
    }


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("graphs")
    started = time.monotonic()
    all_runs = {"main": Run("main", base / "main", "--algorithm", "cbhaql", "--trials", "1000")}
    for algorithm in ALGORITHMS:
        all_runs[algorithm] = Run(algorithm, base / algorithm, "--algorithm", algorithm, "--trials", str(EQ_TRIALS),
                                  "--namespace", f"eq_{algorithm}")  # fmt: skip
    all_runs["resume"] = Run("resume", base / "resume", "--algorithm", "cbhaql", "--trials", str(EQ_TRIALS),
                             "--namespace", "eq_resume", "--respawn")  # fmt: skip
    all_runs["dies"] = Run("dies", base / "dies", "--algorithm", "q", "--trials", "1000", "--namespace", "dies")
    probe = Probe("learner_graph_probe")
    try:
        for run in all_runs.values():
            run.results = probe.record(TrialResult, run.name_of(graph.TRIAL_RESULT), graph.TRIAL_RESULT_QOS)
        deadline = time.monotonic() + DEADLINE
        while any(run.proc.poll() is None for run in all_runs.values()):
            if time.monotonic() > deadline:
                break
            probe.spin_for(0.05)
            now = time.monotonic()
            for run in all_runs.values():
                if run.proc.poll() is not None:
                    run.exit_at = run.exit_at or now
                    continue
                if run.snapshot is None and len(run.results) >= 10:
                    run.snapshot = snapshot(probe)
                if run.name == "main" and len(run.results) >= MAIN_TRIALS and not run.acted:
                    run.snapshot = snapshot(probe)
                    run.acted, run.sigint_at = True, now
                    os.kill(run.proc.pid, signal.SIGINT)
                if run.name == "resume" and len(run.results) >= RESUME_AFTER and not run.acted:
                    run.acted = True
                    os.kill(run.pids()["learner_attacker1"][-1], signal.SIGINT)
                if run.name == "dies" and len(run.results) >= DIE_AFTER and not run.acted:
                    run.acted = True
                    os.kill(run.pids()["learner_attacker2"][-1], signal.SIGKILL)
        for run in all_runs.values():
            run.exit_at = run.exit_at or time.monotonic()
        print(f"all launcher runs took {time.monotonic() - started:.1f} s")
        yield all_runs
    finally:
        probe.close()
        for run in all_runs.values():  # whatever happened: no process outlives the tests
            if run.proc.poll() is None:
                os.killpg(run.proc.pid, signal.SIGKILL)
                run.proc.wait()
            for pids in run.pids().values():
                for pid in pids:
                    if alive(pid):
                        os.killpg(pid, signal.SIGKILL)
            run.thread.join(timeout=5)


@functools.lru_cache(maxsize=None)
def in_process(algorithm: str):
    """Outcomes and final Q-tables of the in-process team: same sim config, seed and session."""
    retriever = Retriever(load_case_base(), RetrievalConfig()) if algorithm in ("cbhaql", "cbr") else None
    team = teams.make_team(algorithm, SEED, [0], retriever=retriever)
    outcomes = teams.play(SoccerBatch(SimConfig(), SEED, [0]), team, EQ_TRIALS)[0].tolist()
    tables = [learner.tables.q[0].copy() for learner in team.learners] if algorithm != "cbr" else None
    return outcomes, tables


def graph_run(run: Run, algorithm: str):
    assert run.proc.returncode == 0, f"launcher {run.name} failed:\n{run.output}"
    rows = list(csv.DictReader((run.out / "trials.csv").open()))
    outcomes = [int(Outcome[row["outcome"].upper()]) for row in rows]
    for row in rows:
        assert row["retrieval_timeouts_attacker1"] in ("0", "") and row["retrieval_timeouts_attacker2"] in ("0", "")
    tables = None
    if algorithm != "cbr":
        tables = []
        for robot in (0, 1):
            ckpt = checkpoint.load(run.out / "checkpoints" / f"attacker{robot + 1}.ckpt", algorithm=algorithm, seed=SEED,
                                   session=0, robot=robot, config=LearnerConfig())  # fmt: skip
            assert ckpt.trials == EQ_TRIALS
            tables.append(ckpt.q[0])
    return rows, outcomes, tables


def assert_equal_to_in_process(run: Run, algorithm: str) -> list[dict]:
    rows, outcomes, tables = graph_run(run, algorithm)
    expected_outcomes, expected_tables = in_process(algorithm)
    assert outcomes == expected_outcomes
    if algorithm != "cbr":
        for robot in (0, 1):
            assert np.array_equal(tables[robot], expected_tables[robot]), f"Q-table of attacker{robot + 1} differs"
    assert len(set(expected_outcomes)) > 1  # not a degenerate run
    return rows


def test_the_launcher_runs_the_graph_and_ctrl_c_stops_everything(runs):
    run = runs["main"]
    assert len(run.results) >= MAIN_TRIALS, run.output
    assert run.proc.returncode == 130, run.output
    assert run.exit_at - run.sigint_at < 10.0
    pids = run.pids()
    assert set(pids) == {"simulator", "retrieval", "learner_attacker1", "learner_attacker2"}
    assert not [name for name, ps in pids.items() if any(alive(p) for p in ps)], "a node outlived the launcher"
    shot = run.snapshot
    expected_topics = {
        "/field_state": "cbharl_msgs/msg/FieldState",
        "/trial_result": "cbharl_msgs/msg/TrialResult",
        "/attacker1/command": "cbharl_msgs/msg/RobotCommand",
        "/attacker2/command": "cbharl_msgs/msg/RobotCommand",
        "/attacker1/learning_stats": "cbharl_msgs/msg/LearningStats",
        "/attacker2/learning_stats": "cbharl_msgs/msg/LearningStats",
        "/clock": "rosgraph_msgs/msg/Clock",
    }
    for name, type_name in expected_topics.items():
        assert shot["topics"].get(name) == [type_name], name
    assert shot["services"].get("/retrieve_case") == ["cbharl_msgs/srv/RetrieveCase"]
    assert shot["services"].get("/simulator/reset_trial") == ["cbharl_msgs/srv/ResetTrial"]
    assert {"/simulator", "/retrieval", "/attacker1/learner", "/attacker2/learner"} <= shot["nodes"]
    # Interrupted, it still wrote what it had.
    report = json.loads((run.out / "run.json").read_text())
    assert report["interrupted"] and report["trials_played"] >= MAIN_TRIALS and report["git_commit"]
    assert report["config"]["learner"]["alpha"] == 0.9 and report["seed"] == SEED
    assert len(list(csv.DictReader((run.out / "trials.csv").open()))) == report["trials_played"]
    assert {p.name for p in (run.out / "checkpoints").iterdir()} == {"attacker1.ckpt", "attacker2.ckpt"}
    assert (run.out / "learning_curve.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_namespaced_graph_keeps_to_its_namespace(runs):
    run = runs["cbhaql"]
    shot = run.snapshot
    assert shot is not None, run.output
    ns = "/eq_cbhaql"
    for name, type_name in {
        f"{ns}/field_state": "cbharl_msgs/msg/FieldState",
        f"{ns}/trial_result": "cbharl_msgs/msg/TrialResult",
        f"{ns}/clock": "rosgraph_msgs/msg/Clock",
        f"{ns}/attacker1/command": "cbharl_msgs/msg/RobotCommand",
        f"{ns}/attacker2/learning_stats": "cbharl_msgs/msg/LearningStats",
    }.items():
        assert shot["topics"].get(name) == [type_name], name
    assert shot["services"].get(f"{ns}/retrieve_case") == ["cbharl_msgs/srv/RetrieveCase"]
    assert shot["services"].get(f"{ns}/simulator/reset_trial") == ["cbharl_msgs/srv/ResetTrial"]
    assert {f"{ns}/simulator", f"{ns}/retrieval", f"{ns}/attacker1/learner", f"{ns}/attacker2/learner"} <= shot["nodes"]
    assert shot["field_state_publishers"] <= 1  # only the un-namespaced graph's simulator publishes /field_state


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_lockstep_graph_equals_the_in_process_team(runs, algorithm):
    rows = assert_equal_to_in_process(runs[algorithm], algorithm)
    assert len(rows) == EQ_TRIALS
    if algorithm in ("cbhaql", "cbr"):
        assert sum(int(row["cases_found_attacker1"] or 0) for row in rows) > 0  # the service did answer from cases


def test_a_learner_resumed_from_its_checkpoint_changes_nothing(runs):
    run = runs["resume"]
    assert "learner_attacker1" in run.output and "respawning it" in run.output, run.output
    assert len(run.pids()["learner_attacker1"]) == 2
    assert_equal_to_in_process(run, "cbhaql")
    report = json.loads((run.out / "run.json").read_text())
    assert report["nodes"]["learner_attacker1"]["respawns"] == 1


def test_a_node_that_dies_stops_the_launcher_naming_it(runs):
    run = runs["dies"]
    assert run.proc.returncode == 1, run.output
    last = run.output.strip().splitlines()
    assert any("learner_attacker2" in line and "exited with code" in line for line in last), run.output
    assert not [name for name, ps in run.pids().items() if any(alive(p) for p in ps)]
