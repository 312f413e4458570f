"""cbharl_agents.sensitivity (make sensitivity) on its tiny preset: the sweep path, the files, the tests it states."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from scipy import stats

from cbharl_agents import experiment, sensitivity
from cbharl_agents.learner import LearnerConfig
from cbharl_sim.vocabulary import Outcome

pytestmark = [pytest.mark.unit, pytest.mark.timeout(600)]  # a generous deadline on a busy machine

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    root = tmp_path_factory.mktemp("sensitivity")
    lines = []
    summary = sensitivity.run_sensitivity("tiny", root, workers=2, progress=False, log=lines.append)
    return root, summary, lines


def test_every_cell_of_the_grid_is_the_experiment_with_its_alpha_and_heuristic_update(run, tmp_path):
    root, summary, _ = run
    out = root / "sensitivity"
    assert summary["out_dir"] == out and not (root / "sensitivity.partial").exists()
    cells = sorted((out / "sweep-alpha-h" / "cells").iterdir())
    assert len(cells) == len(sensitivity.ALPHAS) * len(sensitivity.HEURISTIC_UPDATES) == 12
    grid = {(r["values"]["learner.alpha"], r["values"]["learner.heuristic_update"]) for r in summary["rows"]}
    assert grid == {(a, h) for a in sensitivity.ALPHAS for h in sensitivity.HEURISTIC_UPDATES}
    config = sensitivity.PROTOCOLS["tiny"]["alpha-h"]
    for alpha, update in ((0.02, "once"), (sensitivity.DEFAULT_ALPHA, sensitivity.DEFAULT_HEURISTIC_UPDATE)):
        (cell,) = [c for c in cells if f"alpha={alpha}_heuristic_update={update}" in c.name]
        metadata = json.loads((cell / "experiment.json").read_text())
        assert metadata["learner_config"]["alpha"] == alpha and metadata["learner_config"]["heuristic_update"] == update
        learner_config = dataclasses.replace(LearnerConfig(), alpha=alpha, heuristic_update=update)
        reference = experiment.run_experiment(dataclasses.replace(config, workers=1), name="reference", results_dir=tmp_path,
                                              learner_config=learner_config, progress=False)  # fmt: skip
        with np.load(cell / "outcomes.npz") as mine, np.load(tmp_path / "experiment-reference" / "outcomes.npz") as theirs:
            assert sorted(mine.files) == sorted(theirs.files)
            assert all(np.array_equal(mine[k], theirs[k]) for k in theirs.files), cell.name
        (row,) = [r for r in summary["rows"] if r["values"] == {"learner.alpha": alpha, "learner.heuristic_update": update}]
        table = json.loads(json.dumps(experiment.jsonable(reference["table4"][experiment.PRIMARY_READING])))
        assert row["table4"] == {a: table[a] for a in config.algorithm_list()}
        assert row["claims"] == json.loads(json.dumps(experiment.jsonable(reference["claims"])))
    # alpha reaches the learners: two cells that differ only in alpha train differently
    with np.load(cells[0] / "outcomes.npz") as a, np.load(cells[-2] / "outcomes.npz") as b:
        assert not np.array_equal(a["q_train_ticks"], b["q_train_ticks"])


def test_the_files_hold_the_table_the_claims_the_figures_and_the_provenance(run):
    root, summary, lines = run
    out = root / "sensitivity"
    for name in ("claims_heatmap.png", "goal_curves.png", "long_run_curves.png"):
        assert (out / name).read_bytes()[:8] == PNG, name
    text = (out / "sensitivity.md").read_text()
    assert lines[-1] == text
    record = json.loads((out / "sensitivity.json").read_text())
    assert record["git_commit"] and record["seed"] == 2009 and record["preset"] == "tiny" and record["wall_seconds"] > 0
    assert record["configs"]["long-run"]["trials"] == 40 and record["configs"]["alpha-h"]["sessions"] == 2
    assert record["best_alpha"] in sensitivity.ALPHAS and f"**{record['best_alpha']:g}**" in text
    for row in record["rows"]:  # a Table 4 row per cell and learner, every claim's verdict per cell
        alpha, update = row["values"]["learner.alpha"], row["values"]["learner.heuristic_update"]
        for algorithm, values in row["table4"].items():
            line = f"| {alpha:g} | {update} | {experiment.LABELS[algorithm]} | {values['goal']:.1f} +- {values['goal_se']:.1f} |"
            assert line in text, line
        verdicts = " | ".join({True: "HOLDS", False: "FAILS", None: "n/a"}[c["holds"]] for c in row["claims"])
        assert f"| {alpha:g} | {update} | {verdicts} |" in text
    assert [r["values"]["learner.alpha"] for r in record["convergence"]["runs"]] == [0.9, sensitivity.SMALLER_ALPHA]
    for run_ in record["convergence"]["runs"]:
        assert set(run_["tests"]) == {"q", "haql", "cbhaql"}
        assert all(len(t["window_goal_pct"]) == 40 // 10 for t in run_["tests"].values())


def test_converged_is_welchs_test_of_the_last_two_windows():
    rng = np.random.default_rng(3)
    # Sessions x trials of outcomes: goal rates per 100-trial window set by hand; the last two differ in variance.
    rates = np.array([[0.3, 0.1, 0.10, 0.50], [0.3, 0.2, 0.12, 0.10], [0.3, 0.3, 0.14, 0.30], [0.3, 0.4, 0.16, 0.90]])
    outcomes = np.full((4, 400), int(Outcome.OUT), dtype=np.int8)
    for s, row in enumerate(rates):
        for w, r in enumerate(row):
            goals = rng.permutation(100) < round(100 * r)
            outcomes[s, 100 * w : 100 * (w + 1)][goals] = Outcome.GOAL
    test = sensitivity.convergence(outcomes, 100)
    a, b = rates[:, 2], rates[:, 3]
    va, vb = a.var(ddof=1) / 4, b.var(ddof=1) / 4
    t = (a.mean() - b.mean()) / math.sqrt(va + vb)
    df = (va + vb) ** 2 / (va**2 / 3 + vb**2 / 3)  # Welch-Satterthwaite
    assert test["p_welch"] == pytest.approx(2 * stats.t.sf(abs(t), df), rel=1e-9)
    assert test["p_welch"] != pytest.approx(stats.ttest_ind(a, b).pvalue, rel=1e-3)  # not Student's
    assert test["window_goal_pct"] == pytest.approx(rates.mean(axis=0) * 100)
    assert test["converged"] == (test["p_welch"] > 0.05)
    # clearly different last windows: not converged; the same: converged
    outcomes[:, 300:] = Outcome.GOAL
    assert not sensitivity.convergence(outcomes, 100)["converged"]
    outcomes[:, 300:] = outcomes[:, 200:300]
    assert sensitivity.convergence(outcomes, 100)["converged"]


def test_the_best_alpha_is_the_highest_mean_goal_of_the_three_learners_at_every_decision():
    def cell(alpha, update, q, haql, cbhaql):
        rows = {"q": {"goal": q}, "haql": {"goal": haql}, "cbhaql": {"goal": cbhaql}, "cbhaql_wrong": {"goal": 99.0}}
        return {"values": {"learner.alpha": alpha, "learner.heuristic_update": update},
                "metadata": {"table4": {experiment.PRIMARY_READING: rows}}}  # fmt: skip

    cells = [cell(0.9, "every_decision", 10, 30, 20), cell(0.1, "every_decision", 25, 30, 20),
             cell(0.02, "every_decision", 40, 10, 10), cell(0.5, "once", 90, 90, 90)]  # fmt: skip
    assert sensitivity.best_alpha(cells) == 0.1
