"""The whole graph through the launcher: nodes as processes, names, Ctrl-C, namespaces, lockstep equivalence, faults.

Ten launcher runs go at once (their graphs are latency-bound, so together they take
about as long as the slowest), each under its own namespace but one. The six that play
share the test's ROS domain: that they do not disturb each other is itself part of the
test. The three that SIGKILL nodes (``dies``, ``kills``, ``sim_restart``) each have a
domain of their own: every participant of a domain must time out a killed one, and
Fast DDS 2.14 can deadlock when that check meets the removal of another participant's
endpoints (eProsima/Fast-DDS#6502; it hung this test's own process once, with all
nine graphs in one domain); fewer participants per domain make it rarer. For the same
reason this process has no ROS node in those three domains: their trial results are
recorded by a helper process (``helpers/trial_results.py``) that is SIGKILLed at the
end, not destroyed (destroying the test's own subscriptions there hung once more, under
load). Meanwhile a packet capture on every interface but loopback watches for the
graphs' UDP.

* ``main``: CB-HAQL, no namespace, started without ``ROS_AUTOMATIC_DISCOVERY_RANGE``
  (its nodes must get ``LOCALHOST``): the names and types on the graph; after 20
  trials it is paused, and once the other runs are over, SIGINT to the launcher: every
  node stops on its SIGINT (the launcher needs no SIGTERM or SIGKILL), every
  checkpoint loads.
* ``eq_<algorithm>``: ``EQ_TRIALS`` (20) lockstep trials of q, haql, cbhaql, cbr and hasarsa_lambda, which must equal
  ``teams.make_team`` + ``teams.play`` in-process (outcomes; final Q-tables from the
  learners' checkpoints), with zero retrieval timeouts.
* ``eq_composed``: CB-HAQL with ``--compose --executor events`` (every node in one
  process): the same ``EQ_TRIALS`` trials as ``eq_cbhaql``.
* ``eq_resume``: CB-HAQL with ``--respawn``; learner attacker1 is stopped (SIGINT: it
  saves its checkpoint) after 15 trials and restarted by the launcher with
  ``resume``: the run still equals the uninterrupted in-process one.
* ``dies``: a learner is killed (SIGKILL): the launcher stops the graph and exits 1
  naming it.
* ``kills``: Q-learning with ``--respawn`` and a checkpoint every trial; both learners
  are SIGKILLed, three times (right after a trial ends, when they save): every
  checkpoint on disk loads after each kill, each respawned learner resumes from its
  checkpoint and the graph goes on; then Ctrl-C. (20 kills of a process saving
  checkpoints: ``test_checkpoint.py``; 20 kills through the launcher: ``make soak``.)
* ``sim_restart``: CB-HAQL with ``--respawn``; the simulator is SIGKILLed after 10
  trials and respawned: the learners (the same processes) see the trial counter go
  back and carry on to the end.
"""

from __future__ import annotations

import csv
import faulthandler
import functools
import json
import os
import pathlib
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
import types

import numpy as np
import pytest
from cbharl_msgs.msg import TrialResult
from std_srvs.srv import Trigger
from conftest import other_domain
from launched import LaunchedGraph
from rosprobe import Probe, UdpCapture, alive, dds_ports, environ_of, udp_ports_of

from cbharl_agents import checkpoint, teams
from cbharl_agents.learner import LearnerConfig
from cbharl_cbr.casebase import load_case_base
from cbharl_cbr.retrieval import RetrievalConfig, Retriever
from cbharl_sim.config import SimConfig
from cbharl_framework.ros import graph
from cbharl_sim.soccer import SoccerBatch
from cbharl_sim.vocabulary import Outcome

pytestmark = [pytest.mark.graph, pytest.mark.timeout(420)]

SEED = 3
EQ_TRIALS = 20
ALGORITHMS = ("q", "haql", "cbhaql", "cbr", "hasarsa_lambda")  # the last: one of the lambda learners (traces, SARSA's order)
MAIN_TRIALS = 20
RESUME_AFTER = 10  # trials before learner attacker1 of eq_resume is stopped
DIE_AFTER = 5
KILL_ROUNDS = 3  # each kills both learners
TRIALS_BETWEEN_KILLS = 2  # the respawned learners must have played (and saved) before the next round
SIM_RESTART_TRIALS = 20
SIM_KILL_AFTER = 10
# [s] for all runs together (two cores, ten graphs: 70-90 s with warm caches; in a fresh
# clone, where 37 node processes start at once, more than 170 s was seen): well inside the
# module's timeout, so that a hang fails with what each launcher was doing.
DEADLINE = 360.0
CLOSE_TIMEOUT = 30.0  # [s] for the test's own ROS nodes to close (see Fast-DDS#6502 above) before the run is ended
SHARED_DOMAIN = int(os.environ["ROS_DOMAIN_ID"])


def own_domain(k: int) -> int:
    """The k-th domain (k >= 1) after the test's."""
    return other_domain(k)


class Run(LaunchedGraph):
    """One launcher run of this module, in ``domain``, and what the module records of it."""

    def __init__(self, name: str, out, *args: str, env: dict | None = None, domain: int = SHARED_DOMAIN) -> None:
        super().__init__(out, "--seed", str(SEED), *args, env=dict(os.environ if env is None else env) | {"ROS_DOMAIN_ID": str(domain)})
        self.name = name
        self.domain = domain
        self.namespace = next((args[i + 1] for i, a in enumerate(args) if a == "--namespace"), "")
        self.results: list = []
        self.snapshot: dict | None = None
        self.sigint_at: float | None = None
        self.exit_at: float | None = None
        self.acted = False
        self.environ: dict[str, dict] = {}  # node name -> its environment
        self.kills: list[dict] = []  # kills: robot, pid, what its checkpoint on disk was afterwards
        self.kill_at: float | None = None
        self.paused_at: float | None = None

    def name_of(self, topic: str) -> str:
        return f"/{self.namespace}{topic}" if self.namespace else topic

    def state(self) -> str:
        """What it was doing, for a failure message: results so far, its output and its nodes' logs (last lines)."""
        return (f"launcher {self.name} ({len(self.results)} results, running: {self.proc.poll() is None}); its output ends:\n"
                + "".join(self.lines[-8:]) + self.log_tails())  # fmt: skip


def load_checkpoint(run: Run, robot: int, algorithm: str):
    return checkpoint.load(run.out / "checkpoints" / f"attacker{robot + 1}.ckpt", algorithm=algorithm, seed=SEED, session=0,
                           robot=robot, config=LearnerConfig())  # fmt: skip


def snapshot(probe: Probe) -> dict:
    node = probe.node
    return {
        "topics": {name: types for name, types in node.get_topic_names_and_types()},
        "services": {name: types for name, types in node.get_service_names_and_types()},
        "nodes": {(ns.rstrip("/") + "/" + name) for name, ns in node.get_node_names_and_namespaces()},
        "field_state_publishers": node.count_publishers(graph.FIELD_STATE),
        "namespaced_field_state_publishers": node.count_publishers(f"/eq_cbhaql{graph.FIELD_STATE}"),
    }


def kill_learners(run: Run, rng: np.random.Generator, now: float) -> None:
    """The ``kills`` run: SIGKILL both learners soon after a trial ends, KILL_ROUNDS times; then Ctrl-C."""
    rounds = len(run.kills) // 2
    pids = run.pids()
    respawned = all(len(pids.get(f"learner_attacker{r + 1}", [])) == 1 + rounds for r in (0, 1))
    if not respawned or len(run.results) < (run.kills[-1]["results"] if run.kills else 0) + TRIALS_BETWEEN_KILLS:
        return
    if rounds == KILL_ROUNDS:
        run.acted, run.sigint_at = True, now
        os.kill(run.proc.pid, signal.SIGINT)
        return
    if run.kill_at is None:
        run.kill_at = now + rng.uniform(0.0, 0.05)  # somewhere in the learners' terminal updates and saves
        return
    if now < run.kill_at:
        return
    run.kill_at = None
    for robot in (0, 1):
        pid = pids[f"learner_attacker{robot + 1}"][-1]
        os.kill(pid, signal.SIGKILL)
        while alive(pid):
            time.sleep(0.005)
        try:
            on_disk = load_checkpoint(run, robot, "q").trials
        except checkpoint.CheckpointError as err:
            on_disk = str(err)
        run.kills.append({"robot": robot, "pid": pid, "results": len(run.results), "checkpoint": on_disk})


@pytest.fixture(scope="module")
def capture():
    """A capture of every UDP datagram on every interface but loopback, for the whole module."""
    udp = UdpCapture()
    udp.graph_ports = set()  # filled by ``runs``: the UDP ports every graph process held
    yield udp
    udp.close()


@pytest.fixture(scope="module")
def runs(tmp_path_factory, capture):
    base = tmp_path_factory.mktemp("graphs")
    started = time.monotonic()
    rng = np.random.default_rng(SEED)
    no_range = {k: v for k, v in os.environ.items() if k != "ROS_AUTOMATIC_DISCOVERY_RANGE"}  # the launcher's default applies
    all_runs = {"main": Run("main", base / "main", "--algorithm", "cbhaql", "--trials", "1000", env=no_range)}
    for algorithm in ALGORITHMS:
        all_runs[algorithm] = Run(algorithm, base / algorithm, "--algorithm", algorithm, "--trials", str(EQ_TRIALS),
                                  "--namespace", f"eq_{algorithm}")  # fmt: skip
    all_runs["composed"] = Run("composed", base / "composed", "--algorithm", "cbhaql", "--trials", str(EQ_TRIALS),
                               "--namespace", "eq_composed", "--compose", "--executor", "events")  # fmt: skip
    all_runs["resume"] = Run("resume", base / "resume", "--algorithm", "cbhaql", "--trials", str(EQ_TRIALS),
                             "--namespace", "eq_resume", "--respawn")  # fmt: skip
    all_runs["dies"] = Run("dies", base / "dies", "--algorithm", "q", "--trials", "1000", "--namespace", "dies",
                           domain=own_domain(1))  # fmt: skip
    all_runs["kills"] = Run("kills", base / "kills", "--algorithm", "q", "--trials", "100000", "--namespace", "kills",
                            "--respawn", "--max-respawns", str(KILL_ROUNDS), "--checkpoint-every", "1", domain=own_domain(2))  # fmt: skip
    all_runs["sim_restart"] = Run("sim_restart", base / "sim_restart", "--algorithm", "cbhaql", "--trials", str(SIM_RESTART_TRIALS),
                                  "--namespace", "sim_restart", "--respawn", domain=own_domain(3))  # fmt: skip
    probe = Probe("learner_graph_probe", SHARED_DOMAIN)
    recorders: list[subprocess.Popen] = []
    try:
        for run in all_runs.values():
            if run.domain == SHARED_DOMAIN:
                run.results = probe.record(TrialResult, run.name_of(graph.TRIAL_RESULT), graph.TRIAL_RESULT_QOS)
            else:
                recorders.append(record_elsewhere(run))
        deadline = time.monotonic() + DEADLINE
        ports_checked = 0.0
        while any(run.proc.poll() is None for run in all_runs.values()):
            if time.monotonic() > deadline:
                hung = [run.state() + "\n" + native_stacks(run) for run in all_runs.values() if run.proc.poll() is None]
                pytest.fail(f"{len(hung)} launcher runs did not end within {DEADLINE:g} s:\n\n" + "\n\n".join(hung))
            probe.spin_for(0.05)
            now = time.monotonic()
            if now - ports_checked > 1.0:
                ports_checked = now
                graph_pids = [run.proc.pid for run in all_runs.values()]
                graph_pids += [pid for run in all_runs.values() for pids in run.pids().values() for pid in pids]
                capture.graph_ports |= udp_ports_of(graph_pids)
            for run in all_runs.values():
                if run.proc.poll() is not None:
                    run.exit_at = run.exit_at or now
                    continue
                # (Once the shared domain's un-namespaced simulator is known to publish /field_state.)
                main_seen = run.domain != SHARED_DOMAIN or probe.node.count_publishers(graph.FIELD_STATE) >= 1
                if run.snapshot is None and len(run.results) >= 10 and main_seen and run.domain == SHARED_DOMAIN:
                    run.snapshot = snapshot(probe)
                    run.environ = {name: environ_of(pids[-1]) for name, pids in run.pids().items() if alive(pids[-1])}
                if run.name == "main" and len(run.results) >= MAIN_TRIALS and run.paused_at is None:
                    run.snapshot = snapshot(probe)
                    assert probe.call(Trigger, "/simulator/pause", Trigger.Request(), timeout=60).success  # it waits, idle, for the others
                    run.paused_at = now
                others_over = all(other.proc.poll() is not None for other in all_runs.values() if other is not run)
                if run.name == "main" and run.paused_at is not None and others_over and not run.acted:
                    run.acted, run.sigint_at = True, now
                    os.kill(run.proc.pid, signal.SIGINT)
                if run.name == "resume" and len(run.results) >= RESUME_AFTER and not run.acted:
                    run.acted = True
                    os.kill(run.pids()["learner_attacker1"][-1], signal.SIGINT)
                if run.name == "dies" and len(run.results) >= DIE_AFTER and not run.acted:
                    run.acted = True
                    os.kill(run.pids()["learner_attacker2"][-1], signal.SIGKILL)
                if run.name == "kills" and not run.acted:
                    kill_learners(run, rng, now)
                if run.name == "sim_restart" and len(run.results) >= SIM_KILL_AFTER and not run.acted:
                    run.acted = True
                    os.kill(run.pids()["simulator"][-1], signal.SIGKILL)
        for run in all_runs.values():
            run.exit_at = run.exit_at or time.monotonic()
        stopped = {run.name: f"{run.exit_at - run.sigint_at:.1f} s" for run in all_runs.values() if run.sigint_at}
        print(f"all launcher runs took {time.monotonic() - started:.1f} s: "
              + ", ".join(f"{run.name} {run.exit_at - started:.0f} s" for run in all_runs.values()) + f"; Ctrl-C to exit: {stopped}")  # fmt: skip
        yield all_runs
    finally:
        for recorder in recorders:
            os.killpg(recorder.pid, signal.SIGKILL)
            recorder.wait()
        for run in all_runs.values():  # whatever happened: no process outlives the tests
            run.end()
        # A middleware deadlock would hang here holding the GIL, where no pytest timeout can fire:
        # then dump every thread's stack (into the run's folder) and end the test run.
        with (base / "close-hang.txt").open("w") as dump:
            faulthandler.dump_traceback_later(CLOSE_TIMEOUT, exit=True, file=dump)
            probe.close()
            faulthandler.cancel_dump_traceback_later()


def record_elsewhere(run: Run) -> subprocess.Popen:
    """Record ``run``'s trial results (in its own domain) in a helper process; they fill ``run.results``."""
    helper = pathlib.Path(__file__).parent / "helpers" / "trial_results.py"
    recorder = subprocess.Popen([sys.executable, str(helper), run.name_of(graph.TRIAL_RESULT)], stdout=subprocess.PIPE,
                                text=True, start_new_session=True, env=dict(os.environ, ROS_DOMAIN_ID=str(run.domain)))  # fmt: skip
    run.results = []

    def read() -> None:
        for line in recorder.stdout:
            if line.startswith("{"):
                run.results.append((time.monotonic(), types.SimpleNamespace(**json.loads(line))))

    threading.Thread(target=read, daemon=True).start()
    return recorder


def native_stacks(run: Run) -> str:
    """For a hung run: where each of its live node processes is (gdb's backtrace of every thread, if gdb is there).

    The whole dump goes to ``<out>/stacks.txt``; returned: per process, the innermost frames of its threads
    that are not waiting idle, enough to tell an executor blocked on a lock from one waiting for work.
    """
    if shutil.which("gdb") is None:
        return "(no gdb: no stacks)"
    summary, dump = [], []
    for name, pids in run.pids().items():
        for pid in (p for p in pids if alive(p)):
            try:
                trace = subprocess.run(["gdb", "-p", str(pid), "-batch", "-ex", "thread apply all bt 12"],
                                       capture_output=True, text=True, timeout=60).stdout  # fmt: skip
            except subprocess.TimeoutExpired:
                trace = "(gdb timed out)"
            dump.append(f"=== {name} (pid {pid})\n{trace}")
            frames = re.findall(r"^#[0-3] +(?:0x[0-9a-f]+ in )?(\S+) \(", trace, flags=re.M)
            summary.append(f"{name} (pid {pid}): " + ", ".join(sorted(set(frames) - {"??"}))[:600])
    (run.out / "stacks.txt").write_text("\n".join(dump))
    return f"stacks of its nodes in {run.out / 'stacks.txt'}:\n" + "\n".join(summary)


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
            ckpt = load_checkpoint(run, robot, algorithm)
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
    assert "sent SIGTERM" not in run.output and "sent SIGKILL" not in run.output, run.output  # each node stopped on SIGINT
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
    assert all(load_checkpoint(run, robot, "cbhaql").trials >= MAIN_TRIALS - 1 for robot in (0, 1))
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
    assert shot["field_state_publishers"] == 1  # only the un-namespaced graph's simulator publishes /field_state
    assert shot["namespaced_field_state_publishers"] == 1


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_lockstep_graph_equals_the_in_process_team(runs, algorithm):
    rows = assert_equal_to_in_process(runs[algorithm], algorithm)
    assert len(rows) == EQ_TRIALS
    if algorithm in ("cbhaql", "cbr"):
        assert sum(int(row["cases_found_attacker1"] or 0) for row in rows) > 0  # the service did answer from cases


def test_the_graph_in_one_process_equals_the_in_process_team(runs):
    run = runs["composed"]
    rows = assert_equal_to_in_process(run, "cbhaql")  # the learners' final checkpoints are written too
    assert len(rows) == EQ_TRIALS and sum(int(row["cases_found_attacker1"] or 0) for row in rows) > 0
    assert list(run.pids()) == ["container"], run.output
    nodes = json.loads((run.out / "run.json").read_text())["nodes"]
    # Four ROS nodes in one process, each telling its own parameters through its own service.
    assert {name: node["process"] for name, node in nodes.items()} == dict.fromkeys(
        ("simulator", "retrieval", "learner_attacker1", "learner_attacker2"), "container")
    assert nodes["simulator"]["parameters"]["start_paused"] is True
    assert nodes["learner_attacker2"]["parameters"]["algorithm"] == "cbhaql"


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


def test_killed_learners_leave_every_checkpoint_whole_and_each_respawn_resumes(runs):
    run = runs["kills"]
    assert len(run.kills) == 2 * KILL_ROUNDS, run.state()
    assert run.proc.returncode == 130, run.output  # stopped by Ctrl-C after the last kill
    bad = [kill for kill in run.kills if not isinstance(kill["checkpoint"], int)]
    assert not bad, f"checkpoints that did not load right after a kill: {bad}"
    for robot in (0, 1):
        on_disk = [kill["checkpoint"] for kill in run.kills if kill["robot"] == robot]
        assert on_disk == sorted(on_disk) and on_disk[0] >= 1, on_disk  # saved every trial, never went back
        # Every respawned learner said it resumed from the checkpoint and made decisions again (the graph went on).
        log = (run.out / "logs" / f"learner_attacker{robot + 1}.log").read_text()
        assert log.count("resumed after") == KILL_ROUNDS, log[-2000:]
        assert load_checkpoint(run, robot, "q").trials > on_disk[-1]
    report = json.loads((run.out / "run.json").read_text())
    assert [report["nodes"][f"learner_attacker{r}"]["respawns"] for r in (1, 2)] == [KILL_ROUNDS] * 2
    assert not [p.name for p in (run.out / "checkpoints").iterdir() if p.suffix != ".ckpt"], "a half-written file was left"
    assert not [name for name, ps in run.pids().items() if any(alive(p) for p in ps)]


def test_learners_carry_on_through_a_simulator_restart(runs):
    run = runs["sim_restart"]
    assert run.proc.returncode == 0, run.output
    pids = run.pids()
    assert len(pids["simulator"]) == 2 and len(pids["learner_attacker1"]) == len(pids["learner_attacker2"]) == 1, pids
    rows = list(csv.DictReader((run.out / "trials.csv").open()))
    assert len(rows) == SIM_RESTART_TRIALS
    # The counter went back once, after the kill, and the launcher says so, in the first row of the new simulator
    # and in run.json. (As the launcher saw it: this test's own recorder, in another process, may discover the new
    # simulator only after its last trial, seen once with the other test worker busy.)
    again = [k for k in range(1, len(rows)) if int(rows[k]["trial"]) < int(rows[k - 1]["trial"])]
    noted = [k for k, row in enumerate(rows) if "the simulator was respawned before this trial" in row["notes"]]
    assert len(again) == 1 and noted == again, (again, noted)
    warnings = json.loads((run.out / "run.json").read_text())["warnings"]
    assert any(w.startswith(f"the simulator is respawned after {again[0]} trials: ") for w in warnings), warnings
    for robot in (0, 1):
        log = (run.out / "logs" / f"learner_attacker{robot + 1}.log").read_text()
        assert "went back to 0" in log, log[-2000:]
        # One trial was cut short by the restart (no terminal update); every other one was learned. Or the killed
        # simulator's last trial reached the learners but not the launcher, which had the new one play one more.
        learned = load_checkpoint(run, robot, "cbhaql").trials
        assert learned in (SIM_RESTART_TRIALS - 1, SIM_RESTART_TRIALS, SIM_RESTART_TRIALS + 1)
        if learned > SIM_RESTART_TRIALS:  # and the launcher says so
            assert f"learner_attacker{robot + 1}'s table holds {learned} trials, 1 more than the {SIM_RESTART_TRIALS}" in run.output


def test_the_launchers_nodes_keep_dds_on_loopback_by_default(runs):
    environ = runs["main"].environ
    assert set(environ) == {"simulator", "retrieval", "learner_attacker1", "learner_attacker2"}, runs["main"].output
    assert {name: env.get("ROS_AUTOMATIC_DISCOVERY_RANGE") for name, env in environ.items()} == dict.fromkeys(environ, "LOCALHOST")


def test_no_udp_datagram_of_the_graphs_leaves_loopback(runs, capture):
    nonce = f"cbharl capture check {os.getpid()} {time.monotonic()}".encode()
    sent = capture.send_canary(nonce)

    def seen() -> set[str]:
        return {d.interface for d in list(capture.datagrams) if d.payload.startswith(nonce[:32])}

    deadline = time.monotonic() + 30.0  # for the capture thread to read its own datagrams
    while seen() != set(sent) and time.monotonic() < deadline:
        time.sleep(0.05)
    capture.close()
    assert sent, f"no interface but loopback is up to check the capture with: {capture.interfaces}"
    seen = seen()
    assert seen == set(sent), f"the capture did not see its own datagram on {set(sent) - seen}"
    assert capture.graph_ports, "no UDP socket of the graphs was found"
    ports = {port for domain in {run.domain for run in runs.values()} for port in dds_ports(domain)}
    leaked = [d for d in capture.datagrams
              if d.source_port in capture.graph_ports or (d.rtps and (d.destination_port in ports or d.source_port in ports))]  # fmt: skip
    assert not leaked, "UDP of the graphs outside loopback:\n" + "\n".join(map(str, leaked[:20]))
