"""Wall time of a 12-cell sweep: one process against cbharl-sweep on a LocalCluster and on a loopback cluster.

    tools/wsrun .venv/bin/python tools/bench_sweep.py [--preset small] [--trials N] [--hogs 2]
                                                      [--results-dir /tmp/bench-sweep]

The grid is xi (3) x eta (2) x exploration_meaning (2) over the preset's protocol
(default ``small``: 4 sessions x 60 trials; ``--trials`` overrides the trials).
It is run, in one go, first on the machine as it is ("idle") and then again
under ``--hogs`` CPU hogs (``python3 -c 'while 1: pass'``, started and killed
here, at this process's nice level), each time in four ways:

* ``single``: one process, :func:`~cbharl_agents.experiment.run_experiment` per cell
  with ``workers=1`` (this process has loaded the compiled engine before: the
  single process pays no start-up, the clusters' workers do);
* ``local-2``: ``cbharl-sweep``'s :func:`~cbharl_agents.sweep.run_sweep` on a
  ``LocalCluster`` of 2 workers (started and stopped inside the timing);
* ``loopback-1`` and ``loopback-2``: ``run_sweep`` on a ``dask scheduler`` with 1, then 2
  ``dask worker`` processes on 127.0.0.1 (started before the timing, fresh for each).

It prints the machine's load (``uptime``) before each phase, every time, and
the ratios the sweep is held to: local-2 / single (target <= 1.1) and
loopback-2 / loopback-1 (target <= 0.6); and checks that every cell's
``outcomes.npz`` is the same in all runs. Each run writes its own directory
(the root is removed first, so nothing is resumed).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import pathlib
import shutil
import signal
import subprocess
import sys
import time

import numpy as np

from cbharl_agents import experiment, sweep
from cbharl_framework.files import git_commit

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "tests"))
import dask_cluster  # noqa: E402  (the tests' loopback cluster: a dask scheduler and workers on 127.0.0.1)

GRID = """\
name: bench
experiment: {{preset: {preset}{trials}}}
grid:
  learner.xi: [0.5, 1.0, 2.0]
  learner.eta: [0.5, 1.0]
  learner.exploration_meaning: [random_probability, exploitation_threshold]
"""
TARGETS = {"local-2 / single": ("local-2", "single", 1.1), "loopback-2 / loopback-1": ("loopback-2", "loopback-1", 0.6)}


def uptime() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "load average " + ", ".join(f"{x:.2f}" for x in os.getloadavg())


def run_modes(spec: sweep.Sweep, root: pathlib.Path) -> dict[str, float]:
    """The four runs of the module docstring, each in ``root/<mode>``; their wall times."""
    times = {}
    start = time.perf_counter()
    for cell in spec.cells:
        experiment.run_experiment(dataclasses.replace(cell.config, workers=1), name=cell.name, results_dir=root / "single",
                                  learner_config=cell.learner_config, retrieval_config=cell.retrieval_config,
                                  progress=False)  # fmt: skip
    times["single"] = time.perf_counter() - start
    times["local-2"] = sweep.run_sweep(spec, root / "local-2", workers=2, progress=False, log=lambda _: None)["seconds"]
    for workers in (1, 2):
        with dask_cluster.loopback_cluster(workers) as address:
            result = sweep.run_sweep(spec, root / f"loopback-{workers}", scheduler=address, progress=False, log=lambda _: None)
        times[f"loopback-{workers}"] = result["seconds"]
    return times


def same_cells(spec: sweep.Sweep, root: pathlib.Path, phases: list[str]) -> bool:
    """Whether every cell's outcomes.npz holds the same arrays in every run of every phase."""
    for cell in spec.cells:
        paths = [root / phase / "single" / f"experiment-{cell.name}" / "outcomes.npz" for phase in phases]
        paths += [root / phase / mode / "sweep-bench" / "cells" / cell.name / "outcomes.npz"
                  for phase in phases for mode in ("local-2", "loopback-1", "loopback-2")]  # fmt: skip
        with np.load(paths[0]) as reference:
            for path in paths[1:]:
                with np.load(path) as other:
                    if sorted(other.files) != sorted(reference.files):
                        return False
                    if not all(np.array_equal(other[k], reference[k]) for k in reference.files):
                        return False
    return True


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="small", choices=sorted(experiment.PRESETS))
    parser.add_argument("--trials", type=int, help="training trials per session (default: the preset's)")
    parser.add_argument("--hogs", type=int, default=2, help="CPU hogs of the loaded phase (0: no loaded phase)")
    parser.add_argument("--results-dir", default="/tmp/bench-sweep")
    args = parser.parse_args(argv)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))  # a stopped benchmark still stops its hogs and clusters
    root = pathlib.Path(args.results_dir)
    shutil.rmtree(root, ignore_errors=True)
    root.mkdir(parents=True)
    (root / "bench.yaml").write_text(GRID.format(preset=args.preset, trials=f", trials: {args.trials}" if args.trials else ""))
    spec = sweep.load_sweep(root / "bench.yaml")
    assert len(spec.cells) == 12
    cell = spec.cells[0].config
    # The compiled engine loaded before any timing (the single process is timed without its start-up).
    experiment.run_experiment(dataclasses.replace(experiment.PRESETS["small"], sessions=2, trials=2, workers=1), name="warm-up",
                              results_dir=root / "warm-up", progress=False)  # fmt: skip

    print(f"12-cell sweep (xi x eta x exploration_meaning), preset {args.preset}: {cell.sessions} sessions x {cell.trials} "
          f"trials, {len(cell.algorithm_list())} algorithms + baselines per cell; {os.cpu_count()} CPUs; git {git_commit()}; "
          f"nice {os.nice(0)}", flush=True)  # fmt: skip
    phases = {"idle": 0} | ({f"under {args.hogs} CPU hogs": args.hogs} if args.hogs else {})
    results = {}
    for k, (phase, hogs) in enumerate(phases.items()):
        hog_processes = [subprocess.Popen([sys.executable, "-c", "while 1: pass"]) for _ in range(hogs)]
        try:
            if hogs:
                time.sleep(5)  # let the load average see them
            print(f"\n{phase}: before: {uptime()}", flush=True)
            results[phase] = run_modes(spec, root / f"phase{k}")
            print(f"{phase}: after:  {uptime()}")
        finally:
            for process in hog_processes:
                process.kill()
                process.wait()
        for mode, seconds in results[phase].items():
            print(f"  {mode:<12} {seconds:7.1f} s")
        for label, (a, b, target) in TARGETS.items():
            ratio = results[phase][a] / results[phase][b]
            print(f"  {label:<25} {ratio:5.2f}  (target <= {target}: {'met' if ratio <= target else 'NOT met'})")
    identical = same_cells(spec, root, [f"phase{k}" for k in range(len(phases))])
    print(f"\nevery cell's outcomes.npz identical in all {4 * len(phases)} runs: {'yes' if identical else 'NO'}")
    return 0 if identical else 1


if __name__ == "__main__":
    sys.exit(main())
