"""A learner SIGKILLed mid-trial: realtime plays on with its robot standing still, lockstep waits; a restarted one resumes.

Each node is its own process (the ``spawn`` fixture), so the test decides when the
dead learner comes back (the launcher's ``--respawn`` is tested in
``test_learner_graph.py``: 20 kills).
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess

import pytest
from cbharl_msgs.msg import FieldState, LearningStats, TrialResult
from conftest import wait_for_line
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rosprobe import Probe, diagnostic_values, learner_argv, program_lines, simulator_argv

from cbharl_agents import checkpoint
from cbharl_agents.learner import LearnerConfig
from cbharl_sim.config import SimulatorSettings
from cbharl_framework.ros import graph
from cbharl_sim.vocabulary import ACTION_NONE

pytestmark = pytest.mark.graph

COMMAND_TIMEOUT = SimulatorSettings().command_timeout  # the simulator's default

SEED = 4
DEADLINE = 120.0  # [s] for each awaited event (a loaded two-core machine)


@pytest.fixture
def probe():
    p = Probe("learner_killed_probe")
    yield p
    p.close()


def learner(robot: str, mode: str, checkpoints, *extra: str) -> list[str]:
    return learner_argv(robot, "algorithm:=q", f"mode:={mode}", f"seed:={SEED}", f"checkpoint_dir:={checkpoints}",
                        "checkpoint_every:=1", *extra)  # fmt: skip


def checkpoint_trials(checkpoints, robot: int) -> int:
    path = checkpoints / f"attacker{robot + 1}.ckpt"
    return checkpoint.load(path, algorithm="q", seed=SEED, session=0, robot=robot, config=LearnerConfig()).trials


def waiting(diagnostics, robot: str) -> float:
    """How long the last diagnostics say ``robot`` has waited for a command (0 if none came yet)."""
    return float(diagnostic_values(diagnostics[-1][1], "commands").get(f"waiting_{robot}", 0.0)) if diagnostics else 0.0


def test_realtime_plays_on_with_the_dead_learners_robot_standing_and_a_restarted_one_resumes(spawn, probe, tmp_path):
    spawn(*simulator_argv("mode:=realtime", "rate_hz:=200.0", "markers_hz:=0.0", f"seed:={SEED}"))
    first = spawn(*learner("attacker1", "realtime", tmp_path))
    spawn(*learner("attacker2", "realtime", tmp_path))
    states = probe.record(FieldState, graph.FIELD_STATE, graph.FIELD_STATE_QOS)
    stats = probe.record(LearningStats, f"/attacker1/{graph.LEARNING_STATS}", graph.LEARNING_STATS_QOS)
    diagnostics = probe.record(DiagnosticArray, graph.DIAGNOSTICS, graph.DIAGNOSTICS_QOS)
    probe.spin_until(lambda: states and stats, DEADLINE, "attacker1's first finished trial (and its checkpoint)")
    # attacker2 may still be starting (a loaded machine): the field plays on without it, so wait until it has played.
    probe.spin_until(lambda: any(m.robots[1].action != ACTION_NONE for _, m in states), DEADLINE, "attacker2's first action")

    os.killpg(first.pid, signal.SIGKILL)
    first.wait()
    saved = checkpoint_trials(tmp_path, 0)
    assert saved >= 1
    killed_at = len(states)
    probe.spin_until(lambda: waiting(diagnostics, "attacker1") > COMMAND_TIMEOUT, DEADLINE, "the simulator to report attacker1 silent")
    last = diagnostics[-1][1]
    assert last.status[0].level == DiagnosticStatus.WARN and "no command from attacker1" in last.status[0].message
    # The states that arrived after that report were published after attacker1 had been waiting COMMAND_TIMEOUT s
    # (a state would have to be that much later on its way than the report on its own).
    reported = len(states)

    def dead_states() -> list:
        return [m for _, m in states[reported:] if not m.done]

    def ticked(dead: list) -> bool:
        return len(dead) >= 2 and (dead[-1].step > dead[0].step + 50 or dead[-1].trial > dead[0].trial)

    probe.spin_until(lambda: ticked(dead_states()), DEADLINE, "50 more ticks with attacker1 dead")
    dead = dead_states()
    # The field kept ticking, attacker2 kept playing, and attacker1 stood without an action all along.
    assert all(m.robots[0].must_decide and m.robots[0].action == ACTION_NONE for m in dead)
    assert any(not m.robots[1].must_decide for _, m in states[killed_at:])

    second = spawn(*learner("attacker1", "realtime", tmp_path, "resume:=true"))
    assert f"resumed after {saved} trials," in wait_for_line(second, re.compile("resumed after"), DEADLINE)
    resumed_from = len(states)
    probe.spin_until(lambda: any(not m.done and m.robots[0].action != ACTION_NONE for _, m in states[resumed_from:]), DEADLINE,
                     "attacker1 to act again")  # fmt: skip
    probe.spin_until(lambda: waiting(diagnostics, "attacker1") < COMMAND_TIMEOUT, DEADLINE, "the simulator to stop reporting attacker1")


def test_lockstep_waits_for_a_dead_learner_and_a_restarted_one_gets_the_pending_state(spawn, probe, tmp_path):
    spawn(*simulator_argv("mode:=lockstep", "republish_period:=0.2", f"seed:={SEED}"))
    spawn(*learner("attacker1", "lockstep", tmp_path))
    first = spawn(*learner("attacker2", "lockstep", tmp_path))
    states = probe.record(FieldState, graph.FIELD_STATE, graph.FIELD_STATE_QOS)
    results = probe.record(TrialResult, graph.TRIAL_RESULT, graph.TRIAL_RESULT_QOS)
    diagnostics = probe.record(DiagnosticArray, graph.DIAGNOSTICS, graph.DIAGNOSTICS_QOS)
    probe.spin_until(lambda: states and len(results) >= 3, DEADLINE, "three trials")

    os.killpg(first.pid, signal.SIGKILL)
    first.wait()
    probe.spin_until(lambda: waiting(diagnostics, "attacker2") > COMMAND_TIMEOUT, DEADLINE, "the simulator to report attacker2 silent")
    saved = checkpoint_trials(tmp_path, 1)
    before = (len(results), len(states))
    probe.spin_for(1.0)
    probe.spin_until(lambda: len(states) >= before[1] + 3, DEADLINE, "the pending state, three times")
    # It waits: no trial ends, and what it publishes is the pending state again and again (after the last trial's
    # end, for a learner restarted from a checkpoint made before that end).
    assert len(results) == before[0]
    again = [m for _, m in states[before[1]:]]
    pending = {(m.trial, m.step, m.robots[1].must_decide, m.robots[1].decision_step) for m in again if not m.done}
    assert len(pending) == 1 and next(iter(pending))[2], pending
    assert {m.trial for m in again if m.done} <= {next(iter(pending))[0] - 1}
    assert len(again) >= 3  # again and again (every republish_period)

    second = spawn(*learner("attacker2", "lockstep", tmp_path, "resume:=true"))
    assert f"resumed after {saved} trials," in wait_for_line(second, re.compile("resumed after"), DEADLINE)
    probe.spin_until(lambda: len(results) >= before[0] + 2, DEADLINE, "two more trials after the restart")


def test_a_corrupt_checkpoint_stops_the_learner_with_one_line_and_is_not_touched(tmp_path):
    path = tmp_path / "attacker1.ckpt"
    header = {"format": checkpoint.FORMAT, "version": checkpoint.VERSION, "sha256": "00", "payload_bytes": 4}
    path.write_bytes(json.dumps(header).encode() + b"\nabcd")
    before = path.read_bytes()
    result = subprocess.run(learner("attacker1", "lockstep", tmp_path, "resume:=true"), capture_output=True, text=True, timeout=60)
    assert result.returncode == 1, result.stderr
    lines = program_lines(result.stderr)
    assert lines == [f"learner: checkpoint {path}: corrupt (sha256 of the payload does not match the header)"], lines
    assert path.read_bytes() == before


def test_a_learner_config_changed_at_runtime_is_in_its_checkpoint_at_once(spawn, probe, tmp_path):
    """Not only at the next periodic save: a learner killed before it would be respawned with the old config."""
    spawn(*simulator_argv("mode:=lockstep", f"seed:={SEED}"))
    spawn(*learner_argv("attacker1", "algorithm:=q", "mode:=lockstep", f"seed:={SEED}", f"checkpoint_dir:={tmp_path}",
                        "checkpoint_every:=1000"))  # fmt: skip
    spawn(*learner_argv("attacker2", "algorithm:=q", "mode:=lockstep", f"seed:={SEED}"))
    probe.spin_until(lambda: probe.node.count_subscribers(graph.FIELD_STATE) >= 2, 60, "the learners")
    assert probe.set_parameter("/attacker1/learner", "alpha", 0.3).successful
    path = tmp_path / "attacker1.ckpt"

    def saved_alpha() -> float | None:
        if not path.exists():
            return None
        return checkpoint.load(path, algorithm="q", seed=SEED, session=0, robot=0).config.alpha

    probe.spin_until(lambda: saved_alpha() == 0.3, 60, "the checkpoint with alpha 0.3")

