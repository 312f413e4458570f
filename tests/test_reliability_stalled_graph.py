"""Issue 22 (reliability, round 3): a stalled graph, the environment checked first, unwritable folders, lost checkpoints."""

from __future__ import annotations

import contextlib
import json
import os
import pathlib
import re
import signal
import subprocess
import sys
import time

import pytest
from conftest import other_domain
from rosprobe import RETRIEVAL, LEARNER, node_argv, simulator_argv
from test_reliability_startup_refusals import launch, rows_of  # noqa: F401 - launch is a fixture

from cbharl_agents import checkpoint
from cbharl_bringup.stall import StallWatch

# The stalled-graph runs wait up to 180 s for their first checkpoints, then up to LAUNCH_TIMEOUT (240 s) for the run to end.
pytestmark = [pytest.mark.graph, pytest.mark.timeout(480)]


@contextlib.contextmanager
def read_only_folder(where):
    """A read-only tmpfs on ``where`` (root writes through permissions; a read-only mount refuses root too)."""
    where.mkdir(parents=True, exist_ok=True)
    subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=1m", "tmpfs", str(where)], check=True)
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], check=True)


LAUNCHER = [sys.executable, "-m", "cbharl_bringup.ros.launch", "--algorithm", "q", "--trials", "2", "--quiet"]
NODES = {"simulator": simulator_argv(), "retrieval": node_argv(RETRIEVAL), "learner": node_argv(LEARNER, "algorithm:=q")}


@pytest.mark.parametrize("variable", ["domain_233", "domain_abc", "read_only_home"])
def test_the_launcher_and_every_node_check_the_environment_before_rclpy(tmp_path, variable):
    """Fast DDS's coloured port error and exit 1 (233), rcl tracebacks (abc, a HOME whose log folder cannot be made):
    now one line naming the variable, exit 2."""
    home = tmp_path / "home"
    with read_only_folder(home):
        env = dict(os.environ)
        env.pop("ROS_LOG_DIR", None), env.pop("ROS_HOME", None)
        if variable == "read_only_home":
            env["HOME"], expected = str(home), (f"ROS's log folder (from HOME): {home}/.ros/log cannot be made (Read-only file "
                                                "system); set ROS_LOG_DIR (or ROS_HOME) to a folder that can be written")  # fmt: skip
        else:
            value = variable.removeprefix("domain_")
            env["ROS_DOMAIN_ID"], expected = value, f"ROS_DOMAIN_ID = '{value}' is not allowed: expected an integer 0 to 232, or unset"
        for program, argv in {"cbharl-launch": [*LAUNCHER, "--out", str(tmp_path / "out")], **NODES}.items():
            result = subprocess.run(argv, capture_output=True, text=True, timeout=120, env=env)
            lines = (result.stdout + result.stderr).strip().splitlines()
            assert result.returncode == 2 and lines == [f"{program}: {expected}"], (program, result.returncode, lines)


def test_a_read_only_checkpoint_folder_is_refused_before_the_run_starts(tmp_path):
    """It was found only at a respawn, as 'no checkpoint was saved yet' (the save failures only in the learner's log)."""
    out = tmp_path / "out"
    with read_only_folder(out / "checkpoints"):
        result = subprocess.run([*LAUNCHER, "--respawn", "--out", str(out)], capture_output=True, text=True, timeout=120)
    lines = (result.stdout + result.stderr).strip().splitlines()
    assert result.returncode == 2 and lines == [f"cbharl-launch: --out: {out}/checkpoints cannot be written (Read-only file system)"], lines


STALL_TIME = 6.0  # [s]: the test's --stall-time (the simulator stays stopped for longer)


def stop_the_simulator_once_trials_are_played(run, out) -> int:
    """SIGSTOP the simulator once the learners have saved their first checkpoint (the trials are being played); its pid."""
    deadline = time.monotonic() + 180
    while not all((out / "checkpoints" / f"attacker{r}.ckpt").exists() for r in (1, 2)):
        assert run.proc.poll() is None and time.monotonic() < deadline, run.output
        time.sleep(0.1)
    simulator = run.pids()["simulator"][0]
    os.killpg(simulator, signal.SIGSTOP)
    return simulator


def test_a_stalled_graph_is_reported_naming_the_simulator_and_stopped_with_everything_saved(launch, tmp_path):  # noqa: F811
    """The simulator SIGSTOPped after the first trials: the run used to wait without a word until Ctrl-C."""
    out = tmp_path / "out"
    run = launch(out, "--algorithm", "q", "--trials", "400", "--checkpoint-every", "1", "--stall-time", str(STALL_TIME),
                 dom=other_domain(19))  # fmt: skip
    simulator = stop_the_simulator_once_trials_are_played(run, out)
    try:
        code = run.wait()
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(simulator, signal.SIGCONT)
    failure = [line for line in run.lines if "the graph is stalled" in line]
    assert code == 1 and failure, run.output
    assert re.match(r"cbharl-launch: the graph is stalled \(--stall-time 6 s, not paused\): simulator went quiet \(nothing from it "
                    r"on /diagnostics for \d+ s\); no progress for \d+ s; stopping the run \(--respawn would restart it\)$",
                    failure[-1]), failure  # fmt: skip
    assert len(failure) == 1, failure  # said once
    report = json.loads((out / "run.json").read_text())
    assert report["failed"].startswith("the graph is stalled") and 0 < report["trials_played"] < 400
    assert len(rows_of(out)) == report["trials_played"]
    for robot in (0, 1):  # each learner's final checkpoint holds what it learned
        saved = checkpoint.load(out / "checkpoints" / f"attacker{robot + 1}.ckpt", algorithm="q", seed=4, session=0, robot=robot)
        assert saved.trials == report["trials_played"], (saved.trials, report["trials_played"])


def test_a_stalled_simulator_is_respawned_under_respawn_and_the_run_ends(launch, tmp_path):  # noqa: F811
    out = tmp_path / "out"
    trials = 100
    run = launch(out, "--algorithm", "q", "--trials", str(trials), "--respawn", "--stall-time", str(STALL_TIME), dom=other_domain(20))
    simulator = stop_the_simulator_once_trials_are_played(run, out)
    code = run.wait()
    with contextlib.suppress(ProcessLookupError):
        os.killpg(simulator, signal.SIGCONT)
    assert code == 0, run.output
    assert re.search(rf"the graph is stalled .*simulator went quiet .*; killing simulator \(pid {simulator}\) to respawn it",
                     run.output), run.output  # fmt: skip
    assert re.search(r"simulator \(pid \d+\) exited with code -9; the simulator is respawned after \d+ trials", run.output), run.output
    report = json.loads((out / "run.json").read_text())
    assert report["trials_played"] == trials and report["nodes"]["simulator"]["respawns"] >= 1
    # Every respawn was the stall watch's (a new simulator Fast DDS leaves deaf to a learner is respawned again).
    kills = re.findall(r"; killing (\w+) \(pid \d+\) to respawn it", run.output)
    assert sorted(kills) == sorted(name for name, node in report["nodes"].items() for _ in range(node["respawns"])), run.output


def shared_memory_ports(pid: int) -> list[pathlib.Path]:
    """The Fast DDS shared-memory ports process ``pid`` listens on: the files whose ``_el`` lock it holds open."""
    locks = [os.readlink(fd) for fd in pathlib.Path(f"/proc/{pid}/fd").iterdir()]
    return sorted(pathlib.Path(lock.removesuffix("_el")) for lock in locks if re.search(r"/fastrtps_port\d+_el$", lock))


def test_a_simulator_that_does_not_receive_a_restarted_learners_commands_is_respawned_and_the_run_ends(launch, tmp_path):  # noqa: F811
    """The fault the test above met (in CI; here once in 23 runs on a loaded machine) made on purpose: the simulator's shared-memory
    ports unlinked, so that every process that opens them from now on writes into a file the simulator does not read; then
    attacker1's learner killed. Each new learner was blamed in turn and the run failed; the simulator is respawned now."""
    out = tmp_path / "out"
    trials = 20
    run = launch(out, "--algorithm", "q", "--trials", str(trials), "--respawn", "--stall-time", str(STALL_TIME), dom=other_domain(9))
    deadline = time.monotonic() + 180
    while not all((out / "checkpoints" / f"attacker{r}.ckpt").exists() for r in (1, 2)):
        assert run.proc.poll() is None and time.monotonic() < deadline, run.output
        time.sleep(0.1)
    pids = run.pids()
    simulator = pids["simulator"][0]
    ports = shared_memory_ports(simulator)
    assert ports, f"the simulator (pid {simulator}) holds no Fast DDS shared-memory port"
    for port in ports:
        port.unlink()
    os.killpg(pids["learner_attacker1"][0], signal.SIGKILL)
    assert run.wait() == 0, run.output
    assert re.search(rf"the simulator has waited \d+ s for attacker1's command, since before learner_attacker1 was restarted \d+ s "
                     rf"ago: the simulator does not receive its commands; killing simulator \(pid {simulator}\) to respawn it",
                     run.output), run.output  # fmt: skip
    report = json.loads((out / "run.json").read_text())
    assert report["trials_played"] == trials and report["nodes"]["simulator"]["respawns"] >= 1, run.output


def test_a_learner_whose_restart_did_not_end_the_simulators_wait_for_it_blames_the_simulator():
    """Seen (in CI; here once in 23 runs): a simulator respawned after a SIGSTOP logged a Fast DDS shared-memory error at its
    start and then never received attacker1's commands, though attacker1 received its states; the watch blamed
    learner_attacker1 five times, each new learner unheard as the last, and the run failed. A wait that outlives a
    restart of the learner blames the other end, the simulator."""
    nodes = ["simulator", "learner_attacker1", "learner_attacker2"]
    watch = StallWatch(STALL_TIME, 0.0, nodes, {0: "learner_attacker1", 1: "learner_attacker2"})
    waiting_since = 0.0  # the simulator waits for attacker1's command from t = 0 on, and never ticks

    def heartbeats(start: int, end: int, unheard: str = "") -> None:
        for t in range(start, end):
            for node in nodes:
                if node != unheard:
                    watch.heard(node, t)
            watch.simulator_said(500, False, {0: t - waiting_since, 1: 0.0}, t)

    heartbeats(0, 7)
    assert watch.verdict(6.0) is None
    stall = watch.verdict(7.0)
    assert stall.node == "learner_attacker1" and stall.report.endswith("attacker1's command: learner_attacker1 sends none"), stall
    watch.restarted("learner_attacker1", 7.0, 60.0)
    heartbeats(7, 12, unheard="learner_attacker1")  # the new learner loads its kernels: unheard, and no verdict
    assert all(watch.verdict(t) is None for t in range(7, 12))
    heartbeats(12, 19)  # heard from t = 12: it has stall_time to be answered
    assert watch.verdict(18.0) is None
    stall = watch.verdict(19.0)
    assert stall.node == "simulator", stall
    assert stall.report == ("the graph is stalled (--stall-time 6 s, not paused): no progress for 7 s: the simulator has waited "
                            "18 s for attacker1's command, since before learner_attacker1 was restarted 12 s ago: the "
                            "simulator does not receive its commands")  # fmt: skip
    # A new simulator waits anew: a wait for attacker1 that began after the learner's restart blames the learner again.
    watch.restarted("simulator", 19.0, 60.0)
    waiting_since = 22.0
    heartbeats(22, 29)
    stall = watch.verdict(29.0)
    assert stall.node == "learner_attacker1", stall


def test_what_a_killed_node_sent_before_it_ended_does_not_end_its_start_up_time():
    """Seen on a loaded machine: a learner SIGKILLed for a stall took seconds to end, its last heartbeat ended the grace
    of its restart, and it was reported quiet and killed a second time before its respawn."""
    nodes = ["simulator", "learner_attacker1", "learner_attacker2"]
    watch = StallWatch(STALL_TIME, 0.0, nodes, {0: "learner_attacker1", 1: "learner_attacker2"})
    watch.killed("learner_attacker2", 0.0, 60.0)
    watch.heard("learner_attacker2", 1.0)  # a heartbeat it sent before it ended, read late
    for t in range(1, 12):
        for node in ("simulator", "learner_attacker1"):
            watch.heard(node, t)
        watch.simulator_said(t, False, {0: 0.0, 1: 0.0}, t)
        assert watch.verdict(t) is None, (t, watch.verdict(t))
    watch.restarted("learner_attacker2", 12.0, 60.0)  # respawned: its new process has its start-up time
    assert watch.verdict(30.0) is None
    watch.heard("learner_attacker2", 31.0)  # the new process is heard: its start-up is over, it is watched again
    watch.heard("simulator", 38.0), watch.heard("learner_attacker1", 38.0)
    watch.simulator_said(38, False, {0: 0.0, 1: 0.0}, 38.0)
    stall = watch.verdict(38.0)
    assert stall is not None and stall.node == "learner_attacker2" and "went quiet" in stall.report, stall


def test_a_trial_cut_short_by_a_reset_is_a_row_of_trials_csv_with_its_cause_and_no_learner_warns(launch, tmp_path):  # noqa: F811
    """It was dropped from trials.csv (the summary counted fewer trials) and the learners warned "the simulator restarted?"."""
    from cbharl_msgs.srv import ResetTrial
    from rosprobe import Probe

    out = tmp_path / "out"
    trials = 150
    run = launch(out, "--algorithm", "q", "--trials", str(trials), "--checkpoint-every", "1", dom=int(os.environ["ROS_DOMAIN_ID"]))
    deadline = time.monotonic() + 180
    while not (out / "checkpoints" / "attacker1.ckpt").exists():
        assert run.proc.poll() is None and time.monotonic() < deadline, run.output
        time.sleep(0.1)
    probe = Probe("round3_reset")
    try:
        for _ in range(3):
            assert probe.call(ResetTrial, "/simulator/reset_trial", ResetTrial.Request(), timeout=60).success
            time.sleep(0.05)
    finally:
        probe.close()
    assert run.wait() == 0, run.output
    rows = rows_of(out)
    cut = [row for row in rows if row["outcome"] == "reset"]
    assert len(rows) == trials and cut, [row["outcome"] for row in rows]
    assert all(row["notes"].startswith(f"cut short by a reset (/simulator/reset_trial) after {row['steps']} steps") for row in cut)
    logs = {r: (out / "logs" / f"learner_attacker{r}.log").read_text() for r in (1, 2)}
    for r, log in logs.items():
        assert "restarted?" not in log and "ended unseen" not in log, log[-2000:]
        assert "was cut short by a reset of the simulator" in log
        saved = checkpoint.load(out / "checkpoints" / f"attacker{r}.ckpt", algorithm="q", seed=4, session=0, robot=r - 1)
        assert saved.trials == trials - len(cut)  # a trial cut short is not learned
    assert "table holds" not in run.output, run.output


def test_sigterm_to_a_retrieval_service_that_loaded_a_large_case_base_is_said_at_once(spawn, tmp_path):
    """It took 15-35 s to stop and said nothing: now it says what it does at once (releasing the case base takes seconds)."""
    from conftest import wait_for_line
    from rosprobe import Probe
    from test_casebase import GOOD
    from test_retrieval_node import ask, state_at_case

    case = GOOD.split("\n", 1)[1]
    big = tmp_path / "big.yaml"
    big.write_text("cases:\n" + "".join(case.replace("wing_left", f"wing_{i}") for i in range(30_000)))
    node = spawn(*node_argv(RETRIEVAL, f"case_file:={big}"))
    wait_for_line(node, re.compile(r"retrieval: 120000 cases \(30000 hand-written"), 200)
    probe = Probe("round3_sigterm")
    try:
        ask(probe, state_at_case(0), 0)  # it spins: its signal handlers are in place (before, SIGTERM ends it at once)
    finally:
        probe.close()
    os.killpg(node.pid, signal.SIGTERM)
    wait_for_line(node, re.compile(r"\[retrieval\]: stopping: releasing the 120000 cases \(seconds, for a large case base\)$"), 10)
    assert node.wait(timeout=120) == 0
