"""The experiment engine: the same numbers as the lockstep play loop, any workers; statistics; files."""

from __future__ import annotations

import dataclasses
import json
import time

import numpy as np
import pytest
from PIL import Image

from cbharl_agents import experiment as ex
from cbharl_agents.experiment_cli import main as cli_main
from cbharl_agents.teams import make_team, play
from cbharl_cbr.casebase import load_case_base
from cbharl_cbr.retrieval import Retriever
from cbharl_sim.config import SimConfig
from cbharl_sim.soccer import SoccerBatch
from cbharl_sim.vocabulary import Outcome

pytestmark = pytest.mark.unit

TINY = ex.ExperimentConfig(sessions=3, trials=50, evaluation_trials=4, cbr_trials=7, seed=11, window=7, algorithms="q,haql,cbhaql")


@pytest.fixture(scope="module")
def retriever():
    return Retriever(load_case_base())


def _arrays(raw: dict) -> dict[str, np.ndarray]:
    out = {}
    for a, phases in raw["learning"].items():
        for phase, rec in phases.items():
            out.update({f"{a}/{phase}/{k}": v for k, v in rec.items()})
    for b, rec in raw["baselines"].items():
        out.update({f"{b}/{k}": v for k, v in rec.items()})
    return out


def _assert_same(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for key in a:
        assert np.array_equal(a[key], b[key]), key


def _learner_state(learner) -> list[np.ndarray]:
    """Everything a learner carries from one decision to the next: tables, draws, bookkeeping."""
    t = learner.tables
    return [np.nan_to_num(x, nan=-1e300) for x in learner.arrays()]


def _play_recorded(batch: SoccerBatch, team, trials: int) -> dict[str, np.ndarray]:
    """teams.play, with each trial's outcome, ticks and decisions as the engine records them."""
    ticks, decisions = np.zeros((batch.n_fields, trials), np.int64), np.zeros((batch.n_fields, trials), np.int64)
    played = np.zeros(batch.n_fields, dtype=np.int64)

    def record(fields):
        ticks[fields, played[fields]] = batch.s.step[fields]
        decisions[fields, played[fields]] = batch.s.decisions[fields].sum(axis=1)
        played[fields] += 1

    return {"outcome": play(batch, team, trials, record), "ticks": ticks, "decisions": decisions}


@pytest.mark.parametrize("algorithms", ["q,haql,cbhaql", "q_lambda,haq_lambda,cbhaq_lambda",
                                        "sarsa_lambda,hasarsa_lambda,cbhasarsa_lambda"])  # fmt: skip
def test_engine_equals_lockstep_play_bit_for_bit(retriever, algorithms):
    """Compiled decisions, Python decisions and teams.play give the same trials, Q-tables, draws and bookkeeping
    (the eligibility traces of the lambda learners included)."""
    config = dataclasses.replace(TINY, algorithms=algorithms)
    sessions = [0, 1, 2]
    compiled = ex.run_learning(config, sessions, retriever=retriever, compiled=True)
    python = ex.run_learning(config, sessions, retriever=retriever, compiled=False)
    for phase in ("train", *ex.READINGS):
        for k in ("outcome", "ticks", "decisions"):
            assert np.array_equal(getattr(compiled["records"][phase], k), getattr(python["records"][phase], k)), (phase, k)
    for a, b in zip(compiled["learners"], python["learners"]):
        assert all(np.array_equal(x, y) for x, y in zip(_learner_state(a), _learner_state(b)))
    # The run uses up blocks of exploration draws, so their refills are compared too.
    decisions = sum(compiled["records"][phase].decisions.sum(axis=1) for phase in ("train", "trained"))
    assert decisions.min() > 2 * compiled["learners"][0].tables.draw_block
    for k, algorithm in enumerate(config.algorithm_list()):
        batch = SoccerBatch(SimConfig(), config.seed, sessions)
        team = make_team(algorithm, config.seed, sessions, retriever=retriever)
        references = {"train": _play_recorded(batch, team, config.trials)}
        team.learning = False
        for reading in ex.READINGS:
            team.policy = ex.READING_POLICY[reading]
            references[reading] = _play_recorded(batch, team, config.evaluation_trials)
        rows = slice(k * len(sessions), (k + 1) * len(sessions))
        for phase, reference in references.items():
            for key, values in reference.items():
                assert np.array_equal(getattr(compiled["records"][phase], key)[rows], values), (algorithm, phase, key)
        for robot in range(2):
            ours, theirs = _learner_state(compiled["learners"][robot]), _learner_state(team.learners[robot])
            assert all(np.array_equal(x[rows], y) for x, y in zip(ours, theirs)), algorithm
    if algorithms != TINY.algorithms:
        return  # the baselines do not learn: once is enough
    baselines = {"cbr": make_team("cbr", TINY.seed, sessions, retriever=retriever), "rule": ex.RuleTeam()}
    for name, team in baselines.items():
        engine = ex.run_baseline(name, TINY, sessions, [3, 3, 3], retriever=retriever)
        reference = _play_recorded(SoccerBatch(SimConfig(), TINY.seed, sessions), team, 3)
        for key, values in reference.items():
            assert np.array_equal(getattr(engine, key), values), (name, key)


def test_same_seed_same_results_any_workers():
    one = _arrays(ex.run_sessions(dataclasses.replace(TINY, workers=1), progress=False))
    _assert_same(one, _arrays(ex.run_sessions(dataclasses.replace(TINY, workers=1), progress=False)))
    _assert_same(one, _arrays(ex.run_sessions(dataclasses.replace(TINY, workers=2), progress=False)))
    other = _arrays(ex.run_sessions(dataclasses.replace(TINY, workers=1, seed=12), progress=False))
    assert not np.array_equal(one["q/train/ticks"], other["q/train/ticks"])
    # Every field played every trial of every phase, and no more.
    assert all((v >= 0).all() for k, v in one.items() if k.split("/")[0] in ex.LEARNING)
    assert (one["cbr/outcome"] >= 0).sum() == TINY.cbr_trials


def test_small_preset_writes_every_file(tmp_path, capsys):
    started = time.perf_counter()
    assert cli_main(["--preset", "small", "--results-dir", str(tmp_path), "--no-progress", "--workers", "2"]) == 0
    elapsed = time.perf_counter() - started
    out = tmp_path / "experiment-small"
    meta = json.loads((out / "experiment.json").read_text())
    for name in meta["files"]:
        assert (out / name).stat().st_size > 0, name
    for name in ex.FIGURES:
        with Image.open(out / name) as image:
            assert image.format == "PNG"
            image.verify()
    assert meta["config"] == dataclasses.asdict(dataclasses.replace(ex.PRESETS["small"], workers=2))
    assert meta["seeds"]["run_seed"] == ex.PRESETS["small"].seed
    assert meta["git_commit"].split("+")[0]
    # The recorded wall time is the run's: within the call, and what the summary printed.
    assert 0 < meta["wall_seconds"] <= elapsed
    assert {"numpy", "scipy", "numba", "matplotlib"} <= set(meta["packages"])
    with np.load(out / "outcomes.npz") as npz:
        small = ex.PRESETS["small"]
        assert npz["cbhaql_train_outcome"].shape == (small.sessions, small.trials)
        assert npz["q_greedy_outcome"].shape == (small.sessions, small.evaluation_trials)
        assert (npz["cbr_outcome"] >= 0).sum() == small.cbr_trials
    table = (out / "table4.md").read_text()
    assert "Reading A: greedy on Q" in table and "Reading B: as trained" in table and "Reading C: equation 4 without" in table
    assert "(35)" in table and "CB-HAQL wrong cases" in table
    csv = (out / "table4.csv").read_text().splitlines()
    assert len(csv) == 1 + len(ex.READINGS) * (len(small.algorithm_list()) + len(ex.BASELINES)) and csv[0].startswith("reading,approach,trials,goal")
    printed = capsys.readouterr().out
    assert "Table 4, reading A" in printed and "horizon" in printed and f"Wall time {meta['wall_seconds']:.1f} s" in printed
    assert "states visited" in printed and set(meta["visits"]) == set(small.algorithm_list())
    assert all(0 < v["visited_states"] <= v["states"] and v["updates_per_visited_pair"] > 0 for v in meta["visits"].values())
    assert "CB-HAQL with wrong cases reaches HAQL's level" in printed
    assert printed.count("[HOLDS]") + printed.count("[FAILS]") == len(meta["claims"])


def test_windowed_ttest_finds_a_known_difference():
    rng = np.random.default_rng(3)
    sessions, trials, window = 25, 500, 50
    p_better = np.where(np.arange(trials) < 200, 0.45, 0.3)  # better for the first 200 trials, then equal
    better = rng.random((sessions, trials)) < p_better
    worse = rng.random((sessions, trials)) < 0.3
    res = ex.window_ttests(better, worse, window, alpha=0.05, alternative="greater")
    assert list(res["start"]) == list(range(0, trials, window)) and len(res["p"]) == trials // window
    assert res["significant"][:4].all()
    first, last = ex.first_run(res["significant"])
    assert first == 0 and res["end"][last] >= 200
    assert res["significant"][4:].sum() <= 2


def test_windowed_ttest_false_positive_rate_on_equal_curves():
    rng = np.random.default_rng(4)
    sessions, window, repetitions = 25, 50, 600  # each window is an independent test
    a = rng.random((sessions, window * repetitions)) < 0.3
    b = rng.random((sessions, window * repetitions)) < 0.3
    res = ex.window_ttests(a, b, window, alpha=0.05, alternative="greater")
    assert 0.02 <= res["significant"].mean() <= 0.085
    both_zero = ex.window_ttests(np.zeros((5, 20), bool), np.zeros((5, 20), bool), 10, 0.05)
    assert not both_zero["significant"].any()  # no variance: no test, not significant


def _synthetic_raw(config: ex.ExperimentConfig, goal_rates: dict[str, float], out_rates: dict[str, float], seed=0) -> dict:
    rng = np.random.default_rng(seed)

    def outcomes(shape, goal, out):
        u = rng.random(shape)
        return np.where(u < goal, Outcome.GOAL, np.where(u < goal + out, Outcome.OUT, Outcome.BLOCK)).astype(np.int8)

    S = config.sessions
    learning = {
        a: {"train": {"outcome": outcomes((S, config.trials), goal_rates[a], out_rates[a])}}
        | {reading: {"outcome": outcomes((S, config.evaluation_trials), goal_rates[a], out_rates[a])} for reading in ex.READINGS}
        for a in ex.LEARNING if a in goal_rates
    }
    baselines = {b: {"outcome": outcomes((S, 20), goal_rates.get(b, 0.1), 0.3)} for b in ex.BASELINES}
    return {"learning": learning, "baselines": baselines}


def test_claims_are_computed_from_the_data():
    config = ex.ExperimentConfig(sessions=10, trials=200, evaluation_trials=100)

    def verdicts(goals, outs):
        raw = _synthetic_raw(config, goals, outs)
        table = ex.table4(raw, config)
        claims = ex.check_claims(raw, config, table, ex.curve_tests(raw, config), ex.difference_tests(raw, config))
        learned = "CB-HAQL with wrong cases learns what HAQL and Q-learning learn"  # read on the greedy reading only
        return {c["claim"].split(" [")[0]: c["holds"] for c in claims
                if c["reading"] in (ex.PRIMARY_READING, "train") or c["claim"].startswith(learned)}  # fmt: skip

    paper_like = verdicts({"q": 0.02, "haql": 0.16, "cbhaql": 0.4, "cbhaql_wrong": 0.16, "cbr": 0.35},
                          {"q": 0.74, "haql": 0.6, "cbhaql": 0.17, "cbhaql_wrong": 0.6})  # fmt: skip
    assert paper_like["CB-HAQL > HAQL > Q-learning in goals"]
    assert paper_like["Q-learning has the most balls out"]
    assert paper_like["CB-HAQL at least as good as CBR alone in goals"]
    assert not paper_like["CB-HAQL better than HAQL early and comparable late"]  # better throughout: not comparable late
    assert paper_like["CB-HAQL with wrong cases reaches HAQL's level"]
    assert paper_like["CB-HAQL with wrong cases learns what HAQL and Q-learning learn"]
    reversed_ = verdicts({"q": 0.4, "haql": 0.16, "cbhaql": 0.02, "cbhaql_wrong": 0.01, "cbr": 0.35},
                         {"q": 0.1, "haql": 0.6, "cbhaql": 0.7, "cbhaql_wrong": 0.7})  # fmt: skip
    assert not any(reversed_.values())


def test_config_checks_and_presets():
    assert ex.PRESETS["paper"] == ex.ExperimentConfig()
    paper = ex.ExperimentConfig()
    assert (paper.sessions, paper.trials, paper.evaluation_trials, paper.cbr_trials) == (25, 1000, 100, 500)
    assert paper.algorithm_list() == ("q", "haql", "cbhaql", "cbhaql_wrong") and paper.alpha == 0.05 and paper.window == 50
    with pytest.raises(ValueError, match="algorithms"):
        ex.ExperimentConfig(algorithms="q,sarsa")
    with pytest.raises(ValueError, match="sessions"):
        ex.ExperimentConfig(sessions=1)
    assert ex.baseline_trials_per_session(500, 25) == [20] * 25
    assert ex.baseline_trials_per_session(7, 3) == [3, 2, 2]
    # Any plan covers each (algorithm, session) once.
    every = dataclasses.replace(paper, algorithms=",".join(ex.LEARNING))  # the lambda learners too (make extensions)
    for config in (paper, every):
        for workers in (1, 2, 5):
            jobs = ex.plan_jobs(config, workers)
            covered = sorted((a, s) for j in jobs if j.algorithms != ex.BASELINES for a in j.algorithms for s in j.sessions)
            assert covered == sorted((a, s) for a in config.algorithm_list() for s in range(25))
            for job in jobs:  # one case base a job (its tracker; job_case_file refuses two)
                ex.job_case_file(config, [a for a in job.algorithms if a in ex.CASE_LEARNING])
            # The learners on the shipped case base share their jobs: one tracker call a tick serves them all.
            shipped = [j.algorithms for j in jobs if "cbhaql" in j.algorithms]
            assert len(shipped) == max(1, workers // 2)
            assert all(set(a) == {"cbhaql"} | ({"cbhaq_lambda", "cbhasarsa_lambda"} if config is every else set()) for a in shipped)
    # Sessions left to play (the others read from the session cache): each planned once, learners with the same ones together.
    left = {a: () for a in every.algorithm_list()} | {"q": (0, 3), "q_lambda": (0, 3), "cbhaq_lambda": (1,), "haql": tuple(range(25))}
    jobs = ex.plan_jobs(every, 2, left)
    covered = sorted((a, s) for j in jobs if j.algorithms != ex.BASELINES for a in j.algorithms for s in j.sessions)
    assert covered == sorted((a, s) for a, sessions in left.items() for s in sessions)
    assert {j.algorithms for j in jobs} == {("q", "q_lambda"), ("haql",), ("cbhaq_lambda",), ex.BASELINES}
    # The learners without cases: large jobs first, the last ones of a session each (the workers end together).
    assert [len(j.sessions) for j in jobs if j.algorithms == ("haql",)] == [7, 5, 4, 3, 2, 1, 1, 1, 1]


def test_cb_haql_on_the_wrong_case_base_runs_on_its_own_cases(retriever):
    """cbhaql_wrong is CB-HAQL with the shipped wrong cases: same streams, other suggestions, other play."""
    config = dataclasses.replace(TINY, algorithms="cbhaql,cbhaql_wrong")
    raw = ex.run_sessions(dataclasses.replace(config, workers=1), progress=False)
    right, wrong = raw["learning"]["cbhaql"]["train"], raw["learning"]["cbhaql_wrong"]["train"]
    assert (wrong["outcome"] >= 0).all() and not np.array_equal(right["ticks"], wrong["ticks"])
    shipped = ex.run_learning(config, [0, 1, 2], ("cbhaql_wrong",), retriever=Retriever(load_case_base(ex.wrong_case_file(config))))
    assert np.array_equal(shipped["records"]["train"].ticks, wrong["ticks"])
