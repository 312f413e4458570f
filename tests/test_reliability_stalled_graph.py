"""A stalled graph (a node that goes quiet, a simulator that stops ticking or stops receiving a learner's commands):
reported naming the node to blame and stopped with everything saved, or, under ``--respawn``, that node restarted and
the run ends. (The stall watch's verdicts alone, without a graph: ``test_stall_watch.py``.)"""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal

import pytest
from conftest import other_domain

from cbharl_agents import checkpoint
from cbharl_framework.files import atomic_write_text

# The stalled-graph runs wait up to 180 s for their first checkpoints, then up to LAUNCH_TIMEOUT (240 s) for the run to end.
pytestmark = [pytest.mark.graph, pytest.mark.timeout(480)]

STALL_TIME = 6.0  # [s]: the test's --stall-time (the simulator stays stopped for longer)


def stop_the_simulator_once_trials_are_played(run, out) -> int:
    """SIGSTOP the simulator once the learners have saved their first checkpoint (the trials are being played); its pid."""
    run.wait_until(lambda: all((out / "checkpoints" / f"attacker{r}.ckpt").exists() for r in (1, 2)), 180)
    simulator = run.pids()["simulator"][0]
    os.killpg(simulator, signal.SIGSTOP)
    return simulator


def test_a_stalled_graph_is_reported_naming_the_simulator_and_stopped_with_everything_saved(launch, tmp_path):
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
    assert len(run.rows()) == report["trials_played"]
    for robot in (0, 1):  # each learner's final checkpoint holds what it learned
        saved = checkpoint.load(out / "checkpoints" / f"attacker{robot + 1}.ckpt", algorithm="q", seed=4, session=0, robot=robot)
        assert saved.trials == report["trials_played"], (saved.trials, report["trials_played"])


def test_a_stalled_simulator_is_respawned_under_respawn_and_the_run_ends(launch, tmp_path):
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


def command_writer_profile(ownership: str) -> str:
    """A Fast DDS XML profile (rmw_fastrtps looks a writer's up by its topic's name) giving attacker1's command writer
    ``ownership``: EXCLUSIVE is incompatible with the simulator's (SHARED, DDS's default) reader, so that a learner
    started with it is discovered and heard on /diagnostics, but its commands never reach the simulator."""
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">\n'
            f'  <data_writer profile_name="/attacker1/command"><qos><ownership><kind>{ownership}</kind></ownership></qos>'
            f"</data_writer>\n</profiles>\n")  # fmt: skip


def test_a_simulator_that_does_not_receive_a_restarted_learners_commands_is_respawned_and_the_run_ends(launch, tmp_path):
    """The fault the test above met in CI (a respawned simulator that Fast DDS's shared-memory transport left deaf to one
    learner) made on purpose, the same way every time: attacker1's learner killed, and restarted with a command writer the
    simulator's reader does not match (:func:`command_writer_profile`). Each new learner used to be blamed in turn and the
    run failed; now the simulator is respawned. (Unlinking the simulator's shared-memory ports made the fault only some of
    the time: in CI once the restarted learner's commands still arrived.) Then the respawned simulator waits for a
    learner started before it, which is blamed and restarted hearing again (the profile back to SHARED), and the run ends."""
    out = tmp_path / "out"
    profile = tmp_path / "fastdds.xml"
    write_profile = lambda ownership: atomic_write_text(profile, command_writer_profile(ownership))  # a process starting reads it whole
    write_profile("SHARED")
    trials = 20
    run = launch(out, "--algorithm", "q", "--trials", str(trials), "--respawn", "--stall-time", str(STALL_TIME), dom=other_domain(9),
                 env={"FASTRTPS_DEFAULT_PROFILES_FILE": str(profile)})  # fmt: skip
    run.wait_until(lambda: all((out / "checkpoints" / f"attacker{r}.ckpt").exists() for r in (1, 2)), 180)
    pids = run.pids()
    simulator = pids["simulator"][0]
    write_profile("EXCLUSIVE")  # read by the processes started from now on
    os.killpg(pids["learner_attacker1"][0], signal.SIGKILL)
    blamed = re.compile(rf"the simulator has waited \d+ s for attacker1's command, since before learner_attacker1 was restarted \d+ s "
                        rf"ago: the simulator does not receive its commands; killing simulator \(pid {simulator}\) to respawn it")  # fmt: skip
    run.wait_until(lambda: blamed.search(run.output), 180)
    write_profile("SHARED")
    assert run.wait() == 0, run.output
    report = json.loads((out / "run.json").read_text())
    assert report["trials_played"] == trials and report["nodes"]["simulator"]["respawns"] >= 1, run.output
    assert report["nodes"]["learner_attacker1"]["respawns"] >= 2, run.output  # killed, then blamed by the new simulator
