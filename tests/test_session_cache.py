"""The session cache: a run reads the learning sessions an earlier run played from the same settings, and what it reads
is what it would have played, bit for bit; any setting a field plays from, changed, makes it play again."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from cbharl_agents.experiment import PRESETS, run_experiment
from cbharl_agents.learner import LearnerConfig
from cbharl_agents.session_cache import FOLDER, SessionCache
from cbharl_cbr.retrieval import RetrievalConfig
from cbharl_sim.config import SimConfig

pytestmark = pytest.mark.unit

SMALL = dataclasses.replace(PRESETS["small"], sessions=3, trials=30, evaluation_trials=10, cbr_trials=12, workers=1)


def run(tmp_path, name, cache=True, **changes):
    """One small experiment into ``tmp_path`` (``changes``: config fields, or ``learner_config``/``sim_config``/...)."""
    configs = {k: changes.pop(k) for k in ("sim_config", "learner_config", "retrieval_config") if k in changes}
    config = dataclasses.replace(SMALL, **changes)
    return run_experiment(config, name=name, results_dir=tmp_path, progress=False,
                          cache=SessionCache(tmp_path / FOLDER) if cache else None, **configs)  # fmt: skip


def read_sessions(result) -> dict[str, int]:
    """Sessions read from the cache, per algorithm."""
    return {job["algorithms"][0]: job["sessions"] for job in result["raw"]["jobs"] if job["cached"]}


def assert_same_play(a, b) -> None:
    """The learners' per-trial arrays, their visit statistics and Table 4 of two runs: equal, bit for bit."""
    assert a["raw"]["learning"].keys() == b["raw"]["learning"].keys()
    for algorithm, phases in a["raw"]["learning"].items():
        for phase, record in phases.items():
            for key, values in record.items():
                np.testing.assert_array_equal(values, b["raw"]["learning"][algorithm][phase][key], err_msg=f"{algorithm} {phase} {key}")
    assert a["raw"]["visits"] == b["raw"]["visits"]
    assert json.dumps(a["table4"], sort_keys=True) == json.dumps(b["table4"], sort_keys=True)


def test_a_second_run_reads_every_session_and_equals_the_first(tmp_path, capsys):
    first = run(tmp_path, "first", algorithms="q,cbhaql")
    assert read_sessions(first) == {}
    assert len(list((tmp_path / FOLDER).rglob("*.npz"))) == 2 * SMALL.sessions
    second = run(tmp_path, "second", algorithms="q,cbhaql")
    assert read_sessions(second) == {"q": SMALL.sessions, "cbhaql": SMALL.sessions}
    assert_same_play(first, second)
    assert f"{2 * SMALL.sessions} of {2 * SMALL.sessions} learning sessions read from the session cache" in second["summary"]
    assert "read from the session cache" not in first["summary"]


def test_other_learners_beside_read_ones_play_as_without_the_cache(tmp_path):
    """make extensions after make experiment: the shared learners read, the new ones played, the whole as if uncached."""
    run(tmp_path, "experiment", algorithms="q,haql,cbhaql")
    mixed = run(tmp_path, "extensions", algorithms="q,q_lambda,cbhaql,cbhasarsa_lambda")
    assert read_sessions(mixed) == {"q": SMALL.sessions, "cbhaql": SMALL.sessions}
    assert_same_play(mixed, run(tmp_path, "uncached", cache=False, algorithms="q,q_lambda,cbhaql,cbhasarsa_lambda"))


def test_a_run_of_more_sessions_plays_only_the_new_ones(tmp_path):
    run(tmp_path, "three", algorithms="haql")
    four = run(tmp_path, "four", algorithms="haql", sessions=SMALL.sessions + 1)
    assert read_sessions(four) == {"haql": SMALL.sessions}
    played = [job for job in four["raw"]["jobs"] if not job["cached"] and list(job["algorithms"]) == ["haql"]]
    assert sum(job["sessions"] for job in played) == 1
    assert_same_play(four, run(tmp_path, "uncached", cache=False, algorithms="haql", sessions=SMALL.sessions + 1))


@pytest.mark.parametrize("change", [
    {"seed": SMALL.seed + 1},
    {"trials": SMALL.trials + 1},
    {"evaluation_trials": SMALL.evaluation_trials + 1},
    {"learner_config": LearnerConfig(alpha=0.5)},
    {"sim_config": SimConfig(time_limit=50.0)},
    {"retrieval_config": RetrievalConfig(cost_threshold=1.0)},
], ids=["seed", "trials", "evaluation_trials", "learner_config", "sim_config", "retrieval_config"])  # fmt: skip
def test_a_changed_setting_a_field_plays_from_is_played_again(tmp_path, change):
    run(tmp_path, "before", algorithms="q,cbhaql")
    after = run(tmp_path, "after", algorithms="q,cbhaql", **change)
    assert read_sessions(after) == {}
    assert_same_play(after, run(tmp_path, "uncached", cache=False, algorithms="q,cbhaql", **change))


def test_settings_a_field_does_not_play_from_still_read_it(tmp_path):
    run(tmp_path, "before", algorithms="q")
    after = run(tmp_path, "after", algorithms="q", cbr_trials=SMALL.cbr_trials + 3, window=5, alpha=0.01, workers=2)
    assert read_sessions(after) == {"q": SMALL.sessions}


def test_another_case_file_plays_the_case_learner_again_not_the_others(tmp_path):
    from cbharl_cbr.casebase import WRONG_CASE_FILE_NAME, default_case_file

    run(tmp_path, "before", algorithms="q,cbhaql_wrong")
    other = tmp_path / "other-wrong-cases.yaml"
    other.write_text(default_case_file(WRONG_CASE_FILE_NAME).read_text() + "\n# the same cases, another file content\n")
    after = run(tmp_path, "after", algorithms="q,cbhaql_wrong", wrong_case_file=str(other))
    assert read_sessions(after) == {"q": SMALL.sessions}


def truncated(entry, other):
    entry.write_bytes(entry.read_bytes()[:100])


def garbage(entry, other):
    entry.write_bytes(b"\x00not an npz\xff" * 40)


def another_sessions(entry, other):
    entry.write_bytes(other.read_bytes())  # a whole entry, of session 0


def a_short_record(entry, other):
    with np.load(entry) as archive:
        arrays = {name: archive[name] for name in archive.files}
    arrays["train_outcome"] = arrays["train_outcome"][:-1]
    np.savez(entry, **arrays)


@pytest.mark.parametrize("damage", [truncated, garbage, another_sessions, a_short_record], ids=lambda f: f.__name__)
def test_a_damaged_entry_is_played_again_rewritten_and_named(tmp_path, capsys, damage):
    first = run(tmp_path, "first", algorithms="q")
    entry = sorted((tmp_path / FOLDER).rglob("q-s1-*.npz"))[0]
    damage(entry, sorted((tmp_path / FOLDER).rglob("q-s0-*.npz"))[0])
    capsys.readouterr()
    second = run(tmp_path, "second", algorithms="q")
    assert f"session cache: {entry}: unreadable" in capsys.readouterr().err
    assert read_sessions(second) == {"q": SMALL.sessions - 1}
    assert_same_play(first, second)
    assert read_sessions(run(tmp_path, "third", algorithms="q")) == {"q": SMALL.sessions}  # rewritten whole


def test_the_folder_keeps_the_current_sources_entries_only(tmp_path):
    stale = tmp_path / FOLDER / "0123456789abcdef"
    stale.mkdir(parents=True)
    (stale / "q-s0-0.npz").write_bytes(b"from other sources")
    run(tmp_path, "now", algorithms="q")
    assert [p.name for p in (tmp_path / FOLDER).iterdir()] == [SessionCache(tmp_path).sources]


def test_without_a_cache_nothing_is_read_or_kept(tmp_path):
    run(tmp_path, "first", algorithms="q")
    assert read_sessions(run(tmp_path, "second", cache=False, algorithms="q")) == {}
    fresh = tmp_path / "fresh"
    run(fresh, "alone", cache=False, algorithms="q")
    assert (fresh / "experiment-alone" / "experiment.json").exists() and not (fresh / FOLDER).exists()


def test_a_run_stopped_half_way_keeps_the_sessions_of_the_jobs_that_ended(tmp_path, monkeypatch):
    from cbharl_agents import workers

    played = []

    def stopped_at_the_second_job(task):
        if played:
            raise KeyboardInterrupt  # Ctrl-C while the second job plays
        played.append(task.job)
        return run_task(task)

    run_task = workers.run_task
    monkeypatch.setattr(workers, "run_task", stopped_at_the_second_job)
    with pytest.raises(KeyboardInterrupt):
        run(tmp_path, "stopped", algorithms="q,cbhaql")
    assert [job.algorithms for job in played] == [("cbhaql",)]  # one worker: the case learner's job first
    monkeypatch.setattr(workers, "run_task", run_task)
    resumed = run(tmp_path, "resumed", algorithms="q,cbhaql")
    assert read_sessions(resumed) == {"cbhaql": SMALL.sessions}
    assert_same_play(resumed, run(tmp_path, "uncached", cache=False, algorithms="q,cbhaql"))
