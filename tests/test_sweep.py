"""cbharl_agents.sweep: a sweep on a real Dask scheduler and two worker processes equals cbharl-experiment per cell."""

from __future__ import annotations

import dataclasses
import io
import json
import os
import pathlib
import signal
import threading
import time

import numpy as np
import pytest

import dask_cluster
from cbharl_agents import experiment, sweep

pytestmark = [pytest.mark.unit, pytest.mark.timeout(180)]  # a generous deadline on a busy machine

SWEEP = """\
name: test
experiment:
  preset: small
  sessions: 3
  trials: 20
  evaluation_trials: 6
  cbr_trials: 7
  window: 10
  algorithms: q,haql,cbhaql
grid:
  learner.xi: [0.5, 2.0]
  retrieval.cost_threshold: [1.5]
"""


@pytest.fixture
def loopback_cluster():
    """``dask scheduler`` and two ``dask worker`` processes on 127.0.0.1, started and stopped here."""
    with dask_cluster.loopback_cluster(2, deadline=90) as address:
        yield address


def _kill_a_busy_worker(address: str, killed: list, stop: threading.Event) -> None:
    """SIGKILL the first worker process seen running a task (its nanny starts a new one); note what it ran."""
    from distributed import Client

    with Client(address) as client:
        while not stop.is_set():
            busy = {worker: keys for worker, keys in client.processing().items() if keys}
            if busy:
                worker, keys = next(iter(busy.items()))
                pid = client.run(os.getpid, workers=[worker])[worker]
                os.kill(pid, signal.SIGKILL)
                killed.append({"pid": pid, "keys": list(keys)})
                return
            time.sleep(0.05)


def test_a_task_whose_worker_is_killed_is_run_again_and_the_sweep_says_so(tmp_path, loopback_cluster, capsys):
    path = tmp_path / "sweep.yaml"
    path.write_text(SWEEP.replace("trials: 20", "trials: 40").replace("[0.5, 2.0]", "[0.5]"))
    spec = sweep.load_sweep(path)
    killed, stop, lines = [], threading.Event(), []
    killer = threading.Thread(target=_kill_a_busy_worker, args=(loopback_cluster, killed, stop), daemon=True)
    killer.start()
    try:
        result = sweep.run_sweep(spec, tmp_path / "results", scheduler=loopback_cluster, progress=True, log=lines.append)
    finally:
        stop.set()
        killer.join(timeout=30)
    assert killed, "no worker was seen running a task"
    assert set(killed[0]["keys"]) & set(result["retried"]), (killed, result["retried"])  # what it ran was run again
    err = capsys.readouterr().err
    assert any(f"task {key} ran" in err and "Dask re-ran it" in err for key in result["retried"]), err[-2000:]
    record = json.loads((result["out_dir"] / "sweep.json").read_text())
    assert record["retried_tasks"] == result["retried"]
    cell = spec.cells[0]
    tasks = json.loads((result["out_dir"] / "cells" / cell.name / "experiment.json").read_text())["tasks"]
    assert max(task["attempts"] for task in tasks) >= 2
    # Run again elsewhere, the task's numbers are those of the in-process experiment.
    reference = experiment.run_experiment(dataclasses.replace(cell.config, workers=1), name=cell.name,
                                          results_dir=tmp_path / "reference", learner_config=cell.learner_config,
                                          retrieval_config=cell.retrieval_config, progress=False)  # fmt: skip
    mine, theirs = result["out_dir"] / "cells" / cell.name, pathlib.Path(reference["out_dir"])
    with np.load(mine / "outcomes.npz") as a, np.load(theirs / "outcomes.npz") as b:
        assert all(np.array_equal(a[k], b[k]) for k in b.files)


def test_a_sweep_on_a_loopback_cluster_equals_the_in_process_experiment_and_resumes(tmp_path, loopback_cluster):
    path = tmp_path / "sweep.yaml"
    path.write_text(SWEEP)
    spec = sweep.load_sweep(path)
    assert [c.name for c in spec.cells] == ["000_xi=0.5_cost_threshold=1.5", "001_xi=2.0_cost_threshold=1.5"]

    result = sweep.run_sweep(spec, tmp_path / "results", scheduler=loopback_cluster, progress=False, log=lambda _: None)
    out = result["out_dir"]
    assert result["ran"] == [c.name for c in spec.cells] and result["retried"] == []
    pids = set()
    for cell in spec.cells:
        reference = experiment.run_experiment(dataclasses.replace(cell.config, workers=1), name=cell.name,
                                              results_dir=tmp_path / "reference", learner_config=cell.learner_config,
                                              retrieval_config=cell.retrieval_config, progress=False)  # fmt: skip
        mine, theirs = out / "cells" / cell.name, pathlib.Path(reference["out_dir"])
        with np.load(mine / "outcomes.npz") as a, np.load(theirs / "outcomes.npz") as b:
            assert sorted(a.files) == sorted(b.files)
            for key in a.files:
                assert np.array_equal(a[key], b[key]), f"{cell.name}: {key} differs"
        for name in ("table4.csv", "table4.md", "ttests.csv"):
            assert (mine / name).read_text() == (theirs / name).read_text(), f"{cell.name}: {name} differs"
        metadata = json.loads((mine / "experiment.json").read_text())
        assert metadata["claims"] == json.loads((theirs / "experiment.json").read_text())["claims"]
        assert metadata["learner_config"]["xi"] == cell.learner_config.xi and metadata["seeds"]["run_seed"] == 2009
        pids |= {task["pid"] for task in metadata["tasks"]}
    assert len(pids) == 2 and os.getpid() not in pids  # the two worker processes did the work

    rows = (out / "sweep.csv").read_text().splitlines()
    assert len(rows) == 3 and rows[0].startswith("cell,learner.xi,retrieval.cost_threshold,q_goal_at_trial_20,")
    assert all(("HOLDS" in row or "FAILS" in row) for row in rows[1:])
    assert (out / "heatmap.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    # An interrupted sweep: one cell lacks its experiment.json; the sweep runs that one only, with the same numbers.
    before = (out / "cells" / spec.cells[1].name / "outcomes.npz").read_bytes()
    (out / "cells" / spec.cells[1].name / "experiment.json").unlink()
    again = sweep.run_sweep(spec, tmp_path / "results", scheduler=loopback_cluster, progress=False, log=lambda _: None)
    assert again["ran"] == [spec.cells[1].name] and again["retried"] == []
    with np.load(out / "cells" / spec.cells[1].name / "outcomes.npz") as a, np.load(io.BytesIO(before)) as b:
        assert all(np.array_equal(a[k], b[k]) for k in a.files)
    assert (out / "sweep.csv").read_text().splitlines() == rows


@pytest.mark.parametrize(
    "text, message",
    [
        ("grid: {learner.xi: [1.0]}\nworkers: 3\n", "sweep.yaml: 'workers' is not a key of a sweep file; known: name, experiment, grid, heatmap"),
        ("grid: {learner.zeta: [1.0]}\n", "sweep.yaml: grid: 'zeta' is not a setting of LearnerConfig; known: alpha,"),
        ("grid: {learner.xi: [1.0, -2]}\n", "sweep.yaml: grid: learner.xi[1]: xi = -2 is not allowed: expected a number >= 0 and <= 100"),
        ("grid: {planner.xi: [1.0]}\n", "sweep.yaml: grid: axis 'planner.xi' is not allowed: expected <section>.<setting>"),
        ("grid: {learner.xi: []}\n", "sweep.yaml: grid: learner.xi = [] is not allowed: expected a non-empty list of values"),
        ("grid: {experiment.wrong_case_file: [wrong, nope.yaml]}\n", "sweep.yaml: grid: experiment.wrong_case_file[1] = 'nope.yaml': cannot load case file"),
        ("experiment: {sessions: 1}\ngrid: {learner.xi: [1.0]}\n", "sweep.yaml: sessions = 1 is not allowed: expected an integer >= 2"),
        ("grid: {learner.xi: [1.0]}\nheatmap: cbr\n", "sweep.yaml: heatmap = 'cbr' is not allowed: expected one of the algorithms run"),
        ("grid: [learner.xi\n", "sweep.yaml: not valid YAML at line 2, column 1: did not find expected ',' or ']'"),
        ("experiment: &e {preset: small}\ngrid: {learner.xi: [1.0]}\nname: *e\n", "sweep.yaml: not valid YAML at line 3, column 7: alias *e is not allowed"),
        ("experiment: [3]\ngrid: {learner.xi: [1.0]}\n", "sweep.yaml: experiment = [3] is not allowed: expected a mapping"),
    ],
)
def test_a_bad_sweep_file_stops_with_one_line_naming_the_mistake(tmp_path, capsys, text, message):
    (tmp_path / "sweep.yaml").write_text(text)
    assert sweep.main([str(tmp_path / "sweep.yaml"), "--results-dir", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("cbharl-sweep: " + message), err
    assert err.count("\n") == 1
    assert not (tmp_path / "sweep-sweep").exists()


def test_a_sweep_file_that_is_not_a_regular_file_is_refused(tmp_path, capsys):
    fifo = tmp_path / "sweep.yaml"
    os.mkfifo(fifo)  # reading it would wait for a writer forever
    assert sweep.main([str(fifo), "--results-dir", str(tmp_path)]) == 2
    assert capsys.readouterr().err == f"cbharl-sweep: {fifo}: is a FIFO; expected a regular file\n"


def test_a_sweep_takes_the_lambda_learners_and_their_settings(tmp_path):
    (tmp_path / "sweep.yaml").write_text(
        "experiment: {preset: small, algorithms: 'q_lambda,cbhaq_lambda,sarsa_lambda'}\n"
        "grid: {learner.trace_lambda: [0.0, 0.9], learner.traces: [replacing, accumulating]}\n"
        "heatmap: cbhaq_lambda\n"
    )
    spec = sweep.load_sweep(tmp_path / "sweep.yaml")
    assert len(spec.cells) == 4
    assert {(c.learner_config.trace_lambda, c.learner_config.traces) for c in spec.cells} == {
        (0.0, "replacing"), (0.0, "accumulating"), (0.9, "replacing"), (0.9, "accumulating")}
    assert all(c.config.algorithm_list() == ("q_lambda", "cbhaq_lambda", "sarsa_lambda") for c in spec.cells)
    jobs = experiment.plan_jobs(spec.cells[0].config, sweep.plan_width(len(spec.cells), 2))
    assert {a for job in jobs for a in job.algorithms} >= {"q_lambda", "cbhaq_lambda", "sarsa_lambda"}
