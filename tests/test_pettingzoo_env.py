"""cbharl_sim.pettingzoo_env: PettingZoo's own checks, rendering, and the same game as SoccerBatch."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

from cbharl_agents import encoder
from cbharl_agents import learner as learner_core
from cbharl_agents.learner import LearnerConfig, RobotLearner
from cbharl_agents.teams import make_team, play, robot_tables
from cbharl_sim import render
from cbharl_sim.config import SimConfig
from cbharl_sim.pettingzoo_env import AGENTS, OBSERVATION_SIZE, parallel_env
from cbharl_sim.soccer import SoccerBatch
from cbharl_sim.vocabulary import OUTCOME_REWARD, Action, Outcome

pytestmark = pytest.mark.unit


def random_rollout(env, rng, episodes, seed):
    """A random masked policy; per step the commands given to deciding robots and the ticks it lasted."""
    log = []
    for episode in range(episodes):
        obs, infos = env.reset(seed=seed) if episode == 0 else env.reset()
        steps = []
        while env.agents:
            actions = {a: int(rng.choice(np.flatnonzero(obs[a]["action_mask"]))) for a in env.agents}
            given = [actions[a] if infos[a]["must_decide"] else -1 for a in AGENTS]
            obs, rewards, terminations, truncations, infos = env.step(actions)
            steps.append((given, infos[AGENTS[0]]["ticks"], rewards[AGENTS[0]]))
        log.append({"steps": steps, "outcome": infos[AGENTS[0]]["outcome"], "terminated": terminations[AGENTS[0]],
                    "truncated": truncations[AGENTS[0]], "final": obs})  # fmt: skip
    return log


def test_pettingzoo_parallel_api_test_passes_without_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # "Live agent was not given ..." and the like are warnings
        parallel_api_test(parallel_env(), num_cycles=1000)


def test_pettingzoo_parallel_seed_test_passes_with_the_learner_state():
    parallel_seed_test(lambda: parallel_env(state_encoder=encoder))
    env = parallel_env(state_encoder=encoder)
    obs, _ = env.reset(seed=4)
    for agent in AGENTS:
        assert env.observation_space(agent).contains(obs[agent])
        assert obs[agent]["observation"].shape == (OBSERVATION_SIZE,)


def test_random_rollout_equals_the_same_commands_played_through_soccer_batch():
    seed, episodes = 11, 4
    env = parallel_env()
    log = random_rollout(env, np.random.default_rng(5), episodes, seed)
    assert len({episode["outcome"] for episode in log}) > 1  # the check sees more than one kind of ending

    batch = SoccerBatch(SimConfig(), seed, [0])
    for episode in log:
        batch.reset()
        total = 0.0
        for given, ticks, reward in episode["steps"]:
            assert batch.s.must_decide[0].any() and not batch.s.done[0]
            assert [bool(g >= 0) for g in given] == batch.s.must_decide[0].tolist()
            command = np.array([given])
            step_reward = 0.0
            for _ in range(ticks):
                step_reward += batch.step(command).reward[0]
                command = None
            assert step_reward == reward
            total += step_reward
        assert batch.s.done[0]
        outcome = Outcome(int(batch.s.outcome[0]))
        assert outcome.name.lower() == episode["outcome"]
        assert total == OUTCOME_REWARD[outcome]
        assert episode["terminated"] == (outcome != Outcome.TIMEOUT) and episode["truncated"] == (outcome == Outcome.TIMEOUT)
        assert np.allclose(episode["final"][AGENTS[0]]["observation"][:2], batch.s.ball[0], atol=1e-6)
        assert np.allclose(episode["final"][AGENTS[1]]["observation"][4:6], batch.s.pos[0, 1], atol=1e-6)


def test_the_half_turned_field_gives_the_same_observations():
    logs = [random_rollout(parallel_env(attack_direction=d), np.random.default_rng(2), 2, 7) for d in (1, -1)]
    for plus, minus in zip(*logs):
        assert plus["steps"] == minus["steps"] and plus["outcome"] == minus["outcome"]
        for agent in AGENTS:
            assert np.allclose(plus["final"][agent]["observation"], minus["final"][agent]["observation"], atol=1e-5)


def test_an_unavailable_action_is_refused_and_the_robot_decides_again():
    env = parallel_env()
    obs, infos = env.reset(seed=1)
    assert all(infos[a]["must_decide"] for a in AGENTS)
    unavailable = {a: int(np.flatnonzero(obs[a]["action_mask"] == 0)[0]) for a in AGENTS}
    obs, rewards, *_, infos = env.step(unavailable)
    for agent in AGENTS:
        assert infos[agent]["refused"] and infos[agent]["must_decide"] and infos[agent]["ticks"] == 1
        assert rewards[agent] == 0.0
    with pytest.raises(ValueError, match="attacker2 must decide but has no entry in actions"):
        env.step({"attacker1": int(np.flatnonzero(obs["attacker1"]["action_mask"])[0])})


def test_render_rgb_array_draws_the_field_as_the_renderer_does():
    env = parallel_env(render_mode="rgb_array")
    obs, _ = env.reset(seed=3)
    first = env.render()
    assert first.dtype == np.uint8 and first.ndim == 3 and first.shape[2] == 3 and first.shape[0] > 100
    painter = render.FieldPainter()
    painter.draw(render.snapshot(env.batch))
    assert np.array_equal(first, np.asarray(painter.image()))
    for _ in range(5):
        obs, *_ = env.step({a: int(np.flatnonzero(obs[a]["action_mask"])[-1]) for a in env.agents})
    assert not np.array_equal(first, env.render())  # the robots moved
    assert parallel_env().render() is None  # no render mode, no picture


def test_bad_arguments_stop_with_one_line_naming_them():
    with pytest.raises(ValueError, match=r"render_mode = 'human' is not allowed: expected None or one of rgb_array"):
        parallel_env(render_mode="human")
    with pytest.raises(ValueError, match=r"attack_direction = 0 is not allowed"):
        parallel_env(attack_direction=0)
    env = parallel_env()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"attacker1: action 9 is not allowed: expected an integer 0\.\.7"):
        env.step({"attacker1": 9, "attacker2": int(Action.WAIT)})


@pytest.mark.parametrize("algorithm", ["q_lambda", "sarsa_lambda"])
def test_a_lambda_learner_playing_the_env_learns_as_the_in_process_team(algorithm):
    """The learner's own decision step fed from the env (its ``state``, ``action_mask``, rewards summed since the
    trial's start, truncation = bootstrap) plays and learns as :func:`teams.play` on the same seed: the same
    outcomes and Q-tables."""
    seed, trials = 7, 6
    team = make_team(algorithm, seed, [0])
    expected = play(SoccerBatch(SimConfig(), seed, [0]), team, trials)[0].tolist()
    learners = [RobotLearner(robot_tables(LearnerConfig(), seed, [0], robot, [algorithm]), robot) for robot in (0, 1)]
    env = parallel_env(state_encoder=encoder)
    bits = lambda mask: int(np.sum(mask.astype(np.int64) << np.arange(len(mask))))  # noqa: E731
    outcomes = []
    for trial in range(trials):
        obs, infos = env.reset(seed=seed) if trial == 0 else env.reset()
        total = 0.0
        while env.agents:
            actions = {agent: 0 for agent in env.agents}
            for robot, agent in enumerate(AGENTS):
                if infos[agent]["must_decide"]:
                    lrn = learners[robot]
                    actions[agent] = int(learner_core.decide_one(
                        lrn.arrays(), lrn.tables.params, 0, int(obs[agent]["state"]), bits(obs[agent]["action_mask"]),
                        total, -1, True, learner_core.POLICY_EQUATION_4))  # fmt: skip
                    lrn.tables.refill_used_up(np.array([0]))
            obs, rewards, terminations, truncations, infos = env.step(actions)
            total += rewards[AGENTS[0]]
        for robot, agent in enumerate(AGENTS):
            lrn = learners[robot]
            learner_core.end_one(lrn.arrays(), lrn.tables.params, 0, int(obs[agent]["state"]),
                                 bits(obs[agent]["action_mask"]), total, bool(truncations[agent]), True)  # fmt: skip
        outcomes.append(int(Outcome[infos[AGENTS[0]]["outcome"].upper()]))
    assert outcomes == expected and len(set(outcomes)) > 1
    for robot in (0, 1):
        assert np.array_equal(learners[robot].tables.q, team.learners[robot].tables.q)
        assert learners[robot].tables.updates.sum() > trials  # it learned
