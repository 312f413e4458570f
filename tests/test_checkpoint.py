"""Checkpoints of a robot's learning: round trip, refusals, and a resumed run equal to an uninterrupted one."""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import io
import json
import os
import subprocess
import sys
import time

import numpy as np
import pytest

from cbharl_framework import files
from cbharl_agents import checkpoint, learner as learner_core, teams
from cbharl_agents.agent import RobotAgent
from cbharl_agents.checkpoint import CheckpointError
from cbharl_agents.learner import LearnerConfig
from cbharl_sim.config import SimConfig
from cbharl_sim.soccer import SoccerBatch
from cbharl_sim.vocabulary import Outcome

pytestmark = pytest.mark.unit

SEED, SESSION = 5, 2
IDENTITY = dict(algorithm="haql", seed=SEED, session=SESSION, config=LearnerConfig())


def played_learner(robot: int = 0, trials: int = 3, config: LearnerConfig = LearnerConfig()):
    """A haql team after a few trials, and robot ``robot``'s learner with a pending decision."""
    team = teams.make_team("haql", SEED, [SESSION], learner_config=config)
    batch = SoccerBatch(SimConfig(), SEED, [SESSION])
    teams.play(batch, team, trials)
    batch.reset()
    team.act(batch.s.observation(), batch.s.must_decide.copy())  # mid-trial: a pending decision
    return team.learners[robot]


def test_round_trip_restores_tables_draws_and_bookkeeping(tmp_path):
    kept = dataclasses.replace(LearnerConfig(), heuristic_update="once")  # so that there are kept H values to restore
    identity = IDENTITY | {"config": kept}
    learner = played_learner(config=kept)
    path = tmp_path / "attacker1.ckpt"
    checkpoint.save(path, learner, trials=3, extra={"answered": [3, 0], "answered_action": 0}, **identity)
    loaded = checkpoint.load(path, robot=0, shape=learner.tables.q.shape, **identity)
    assert loaded.trials == 3 and loaded.extra == {"answered": [3, 0], "answered_action": 0}
    assert loaded.meta["git_commit"] and loaded.meta["algorithm"] == "haql"
    fresh = teams.robot_tables(kept, SEED, [SESSION], 0)
    other = type(learner)(fresh, 0)
    loaded.restore(other)
    assert np.array_equal(other.tables.q, learner.tables.q)
    assert np.array_equal(other.tables.h, learner.tables.h, equal_nan=True) and not np.isnan(learner.tables.h).all()
    assert np.array_equal(other.tables.updates, learner.tables.updates) and learner.tables.updates.sum() > 0
    assert other.pending_state[0] >= 0 and np.array_equal(other.pending_state, learner.pending_state)
    assert np.array_equal(other.pending_action, learner.pending_action)
    assert np.array_equal(other.return_at_decision, learner.return_at_decision)
    # The learning continues exactly where it was: the pending decision's update, the exploration draws.
    def decisions(robot) -> list[int]:
        actions = []
        for k in range(600):
            actions.append(int(learner_core.decide_one(robot.arrays(), robot.tables.params, 0, 7, 0b11111111, float(k),
                                                       -1, True, learner_core.POLICY_EQUATION_4)))  # fmt: skip
            robot.tables.refill_used_up(np.array([0]))
        return actions

    assert decisions(learner) == decisions(other)
    assert np.array_equal(other.tables.q, learner.tables.q)
    assert not list(tmp_path.glob("*.tmp")), "the temporary file was left behind"


def test_corrupt_or_mismatching_files_are_refused_with_one_line(tmp_path):
    learner = played_learner()
    good = tmp_path / "good.ckpt"
    checkpoint.save(good, learner, trials=3, **IDENTITY)
    data = good.read_bytes()

    def refused(content: bytes, **changes) -> str:
        path = tmp_path / "bad.ckpt"
        path.write_bytes(content)
        with pytest.raises(CheckpointError) as err:
            checkpoint.load(path, robot=changes.pop("robot", 0), **(IDENTITY | changes))
        message = str(err.value)
        assert "\n" not in message and str(path) in message
        return message

    flipped = bytearray(data)
    flipped[len(data) // 2] ^= 0x01
    assert "sha256" in refused(bytes(flipped))
    assert "truncated" in refused(data[:-100])
    assert "not a checkpoint" in refused(b"hello\nworld")
    assert "not a checkpoint" in refused(b"")
    header, payload = data.split(b"\n", 1)
    newer = json.loads(header) | {"version": 99}
    assert "version 99" in refused(json.dumps(newer).encode() + b"\n" + payload)
    assert "seed 5, this run has seed 6" in refused(data, seed=6)
    assert "algorithm 'haql', this run has algorithm 'q'" in refused(data, algorithm="q")
    assert "session" in refused(data, session=0)
    assert "robot 0, this run has robot 1" in refused(data, robot=1)
    assert "alpha" in refused(data, config=dataclasses.replace(LearnerConfig(), alpha=0.5))
    with pytest.raises(CheckpointError, match="cannot read"):
        checkpoint.load(tmp_path / "missing.ckpt", robot=0, **IDENTITY)


def resealed(data: bytes, change) -> bytes:
    """``data`` with its payload's arrays (and ``meta``, decoded) changed by ``change(arrays)``, under a valid checksum."""
    header, payload = data.split(b"\n", 1)
    with np.load(io.BytesIO(payload)) as archive:
        arrays = {name: archive[name] for name in archive.files}
    arrays["meta"] = json.loads(arrays["meta"].tobytes())
    change(arrays)
    arrays["meta"] = np.frombuffer(json.dumps(arrays["meta"]).encode(), dtype=np.uint8)
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    payload = buffer.getvalue()
    head = json.loads(header) | {"sha256": hashlib.sha256(payload).hexdigest(), "payload_bytes": len(payload)}
    return json.dumps(head).encode() + b"\n" + payload


def set_entry(name, value):
    return lambda arrays: arrays.__setitem__(name, value)


def set_meta(key, value):
    return lambda arrays: arrays["meta"].__setitem__(key, value)


# (what is wrong with a checksummed payload, the change, what the one line says)
BAD_PAYLOADS = {
    "entry_missing": (lambda arrays: arrays.pop("last_td"), "entry last_td is missing"),
    "tables_missing": (lambda arrays: arrays.pop("q"), "entry q is missing"),
    "wrong_shape": (set_entry("pending_state", np.array([-1, -1])), "entry pending_state has shape (2,), expected (1,)"),
    "tables_not_3d": (set_entry("q", np.zeros(5)), "entry q has shape (5,)"),
    "wrong_dtype": (set_entry("pending_action", np.array([0.5])), "entry pending_action has dtype float64"),
    "nan_q": (lambda arrays: arrays["q"].__setitem__((0, 3, 2), np.nan), "entry q holds nan, expected values finite"),
    "inf_reward": (set_entry("return_at_decision", np.array([np.inf])), "entry return_at_decision holds inf"),
    "action_out_of_range": (set_entry("pending_action", np.array([99])), "entry pending_action holds 99"),
    "state_out_of_range": (set_entry("pending_state", np.array([10**9])), "entry pending_state holds 1000000000"),
    "draw_of_one": (lambda arrays: arrays["draws"].__setitem__((0, 0, 0), 1.0), "entry draws holds 1.0"),
    "cursor_past_the_draws": (set_entry("cursor", np.array([10**6])), "entry cursor holds 1000000"),
    "config_nan": (lambda arrays: arrays["meta"]["config"].__setitem__("alpha", float("nan")),
                   "meta.config.alpha = nan is not allowed"),
    "config_incomplete": (lambda arrays: arrays["meta"]["config"].pop("gamma"), "meta.config lacks gamma"),
    "trials_negative": (set_meta("trials", -3), "meta.trials is -3"),
    "trials_text": (set_meta("trials", "3"), "meta.trials is missing or not int"),
    "generators_garbage": (set_meta("generators", [{"state": 1}]), "meta.generators[0] is not a PCG64 state"),
    "kept_heuristic_inf": (lambda arrays: arrays["h"].__setitem__((0, 3, 2), np.inf), "entry h holds inf"),
    "kept_heuristic_missing": (lambda arrays: arrays.pop("h"), "entry h is missing"),
    "updates_negative": (lambda arrays: arrays["updates"].__setitem__((0, 3, 2), -1), "entry updates holds -1"),
    "updates_misshapen": (set_entry("updates", np.zeros((1, 2, 8), dtype=np.int64)), "entry updates has shape (1, 2, 8)"),
    "trace_negative": (lambda arrays: arrays["trace"].__setitem__((0, 3, 2), -0.5), "entry trace holds -0.5"),
    "trace_count_beyond_the_pairs": (set_entry("trace_count", np.array([10**6])), "entry trace_count holds 1000000"),
    "traces_missing": (lambda arrays: arrays.pop("trace_pairs"), "entry trace_pairs is missing"),
    # Probe of issue 12, round 3: the learner node's entries of meta.extra, and a trial count no run reaches.
    "trials_beyond_any_run": (set_meta("trials", 10**30), "meta.trials is 1000000000000000000000000000000, expected 0..10000000"),
    "extra_trial_without_ended": (set_meta("extra", {"trial": 2}), "meta.extra.ended is 'None', expected true or false"),
    "extra_trial_null": (set_meta("extra", {"trial": None, "ended": True}), "meta.extra.trial is 'None', expected an int"),
    "extra_answered_not_a_pair": (set_meta("extra", {"trial": 2, "ended": False, "answered": 5, "answered_action": 1}),
                                  "meta.extra.answered is '5', expected [trial, step]"),
    "extra_answered_short": (set_meta("extra", {"trial": 2, "ended": False, "answered": [1], "answered_action": 1}),
                             "meta.extra.answered is '[1]', expected [trial, step]"),
    "extra_answered_action_out_of_range": (set_meta("extra", {"trial": 2, "ended": False, "answered": [2, 10], "answered_action": 999}),
                                           "meta.extra.answered_action is '999', expected an action"),
    # Issue 22: a table stored in another dtype (float16: loaded rounded), a trial counter no table's updates
    # account for, a Q value no return reaches (the bound is the config's: 100 / (1 - gamma)).
    "float16_table": (lambda arrays: arrays.__setitem__("q", arrays["q"].astype(np.float16)), "entry q has dtype float16, expected float64"),
    "int32_updates": (lambda arrays: arrays.__setitem__("updates", arrays["updates"].astype(np.int32)), "entry updates has dtype int32"),
    "counter_far_above_updates": (set_meta("trials", 5000), "meta.trials is 5000, but a table holds only"),
    "q_beyond_any_return": (lambda arrays: arrays["q"].__setitem__((0, 3, 2), 1e308),
                            f"entry q holds 1e+308, expected |Q| <= {100 / (1 - LearnerConfig().gamma):g} (the largest reward 100"),
}  # fmt: skip


@pytest.mark.parametrize("kind", list(BAD_PAYLOADS))
def test_a_checksummed_payload_with_missing_misshapen_or_non_finite_entries_is_refused_with_one_line(tmp_path, kind):
    change, expected = BAD_PAYLOADS[kind]
    learner = played_learner()
    good = tmp_path / "good.ckpt"
    checkpoint.save(good, learner, trials=3, **IDENTITY)
    path = tmp_path / "bad.ckpt"
    path.write_bytes(resealed(good.read_bytes(), change))
    with pytest.raises(CheckpointError) as err:
        checkpoint.load(path, robot=0, shape=learner.tables.q.shape, **IDENTITY)
    message = str(err.value)
    assert "\n" not in message and message.startswith(f"checkpoint {path}: corrupt payload") and expected in message, message


def test_without_a_config_a_checkpoint_resumes_with_the_config_it_was_written_with(tmp_path):
    learner = played_learner()
    path = tmp_path / "attacker1.ckpt"
    changed = dataclasses.replace(LearnerConfig(), alpha=0.3, exploration=0.1)
    checkpoint.save(path, learner, trials=3, **(IDENTITY | {"config": changed}))
    assert checkpoint.load(path, robot=0, **(IDENTITY | {"config": None})).config == changed
    with pytest.raises(CheckpointError, match="alpha, exploration differ"):
        checkpoint.load(path, robot=0, **IDENTITY)


def test_a_checkpoint_that_is_not_a_regular_file_is_refused_without_reading_it(tmp_path):
    fifo = tmp_path / "attacker1.ckpt"
    os.mkfifo(fifo)  # reading it would wait for a writer forever
    with pytest.raises(CheckpointError, match="is a FIFO; expected a regular file"):
        checkpoint.load(fifo, robot=0, **IDENTITY)


# Saves checkpoints (prepared bytes: what checkpoint.save writes) in a loop, printing how many it finished.
WRITER = """
import pathlib, sys
from cbharl_framework.files import atomic_write
payloads = [p.read_bytes() for p in sorted(pathlib.Path(sys.argv[2]).iterdir())]
saves = 0
while True:
    atomic_write(sys.argv[1], payloads[saves % len(payloads)])
    saves += 1
    print(saves, flush=True)
"""


def test_a_writer_killed_mid_save_twenty_times_leaves_a_whole_checkpoint_every_time(tmp_path):
    learner = played_learner()
    versions = tmp_path / "versions"
    for trials in range(3):
        files.atomic_write(versions / f"{trials}.ckpt", checkpoint.checkpoint_bytes(learner, trials=trials, **IDENTITY))
    path = tmp_path / "attacker1.ckpt"
    rng = np.random.default_rng(SEED)
    interrupted = kills = 0
    # At least twenty kills, and until five of them have landed inside a save (most do; on a loaded machine
    # fewer may, so it kills again rather than count on where a kill lands).
    while kills < 20 or (interrupted < 5 and kills < 200):
        kills += 1
        writer = subprocess.Popen([sys.executable, "-c", WRITER, str(path), str(versions)], stdout=subprocess.PIPE, text=True)
        first = writer.stdout.readline()  # it saved once: from now on it is nearly always inside a save
        time.sleep(rng.uniform(0.0, 0.03))
        writer.kill()
        saves = int([first, *writer.stdout.read().split()][-1])
        writer.wait()
        writer.stdout.close()
        loaded = checkpoint.load(path, robot=0, shape=learner.tables.q.shape, **IDENTITY)  # never corrupt, never half
        assert loaded.trials in ((saves - 1) % 3, saves % 3)  # the last save it finished, or the one it was making
        interrupted += len(checkpoint.remove_stale_temporaries(path))
    assert interrupted >= 5, f"only {interrupted} of {kills} kills landed inside a save: too few to test anything"
    assert [p.name for p in tmp_path.iterdir() if p.is_file()] == ["attacker1.ckpt"]


def test_atomic_write_replaces_whole_files(tmp_path):
    path = tmp_path / "sub" / "file.txt"
    files.atomic_write_text(path, "one")
    files.atomic_write_text(path, "two")
    assert path.read_text() == "two" and [p.name for p in path.parent.iterdir()] == ["file.txt"]


def play_agents(agents, batch: SoccerBatch, ticks: int | None = None, trials: int | None = None) -> list[int]:
    """Drive two RobotAgents as the learner nodes do (B = 1), for ``ticks`` ticks or until ``trials`` trials end."""
    s = batch.s
    outcomes = []
    done_ticks = 0
    while True:
        if ticks is not None and done_ticks >= ticks:
            return outcomes
        obs = s.observation()
        actions = np.full((1, 2), -1)
        for robot, agent in enumerate(agents):
            if s.must_decide[0, robot] and not s.done[0]:
                actions[0, robot] = agent.decide(obs)
        result = batch.step(actions)
        done_ticks += 1
        if result.ended[0]:
            for agent in agents:
                agent.end_trial(s.observation())
            outcomes.append(int(s.outcome[0]))
            if trials is not None and len(outcomes) >= trials:
                return outcomes
            batch.reset()


@pytest.mark.parametrize("algorithm", ["q", "haql", "haq_lambda", "sarsa_lambda"])
def test_a_resumed_run_equals_an_uninterrupted_one(tmp_path, algorithm):
    """Stop mid-trial, save both robots, restore into fresh agents, go on: the same trials and tables (the lambda
    learners' checkpoints carry the trial's eligibility traces)."""
    trials = 12

    def fresh():
        return [RobotAgent(algorithm, robot, LearnerConfig(), SEED, SESSION) for robot in (0, 1)]

    reference = fresh()
    batch = SoccerBatch(SimConfig(), SEED, [SESSION])
    batch.reset()
    expected = play_agents(reference, batch, trials=trials)

    agents = fresh()
    batch = SoccerBatch(SimConfig(), SEED, [SESSION])
    batch.reset()
    first = play_agents(agents, batch, ticks=1234)  # stops inside a trial
    assert 0 < len(first) < trials and any(a.learner.pending_state[0] >= 0 for a in agents)
    if "lambda" in algorithm:
        assert any(a.learner.trace_count[0] > 0 for a in agents)  # traces to carry
    for robot, agent in enumerate(agents):
        checkpoint.save(tmp_path / f"{robot}.ckpt", agent.learner, algorithm=algorithm, seed=SEED, session=SESSION,
                        config=LearnerConfig(), trials=agent.trials)  # fmt: skip
    world = copy.deepcopy(batch)  # the simulator keeps running meanwhile (lockstep: it waits)
    del agents, batch

    resumed = fresh()
    for robot, agent in enumerate(resumed):
        ckpt = checkpoint.load(tmp_path / f"{robot}.ckpt", algorithm=algorithm, seed=SEED, session=SESSION, robot=robot,
                               config=LearnerConfig())  # fmt: skip
        ckpt.restore(agent.learner)
        agent.trials = ckpt.trials
    rest = play_agents(resumed, world, trials=trials - len(first))
    assert first + rest == expected
    assert all(o != Outcome.NONE for o in expected)
    for robot in (0, 1):
        assert np.array_equal(resumed[robot].learner.tables.q, reference[robot].learner.tables.q)
        assert resumed[robot].trials == trials


def test_agents_equal_the_in_process_team():
    """The node's per-robot agents (B = 1) make the in-process team's decisions and updates."""
    for algorithm in ("q", "haql", "q_lambda", "hasarsa_lambda"):
        team = teams.make_team(algorithm, SEED, [SESSION])
        expected = teams.play(SoccerBatch(SimConfig(), SEED, [SESSION]), team, 8)[0].tolist()
        agents = [RobotAgent(algorithm, robot, LearnerConfig(), SEED, SESSION) for robot in (0, 1)]
        batch = SoccerBatch(SimConfig(), SEED, [SESSION])
        batch.reset()
        assert play_agents(agents, batch, trials=8) == expected
        for robot in (0, 1):
            assert np.array_equal(agents[robot].learner.tables.q, team.learners[robot].tables.q)
