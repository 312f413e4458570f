"""Compile (or load from numba's cache) every compiled function of the cores, as part of ``make setup``.

    tools/wsrun .venv/bin/python tools/compile_cores.py

numba compiles a function at its first call and caches the result (see
``cbharl_framework.compiled``). Without this step the first program to call one pays
for it: about 16 s for the experiment's loop, and a simulator node's first tick
waits for its kernel. This plays a few trials through each path that calls
compiled code from Python: the experiment engine (every algorithm and baseline,
one worker), ``teams.play`` with every team and the lockstep run between two
decisions (what the learner, retrieval and simulator nodes call, one field at a
time), and the PettingZoo environment. It prints one line with the time it
took; run again on unchanged sources, it only loads.
"""

from __future__ import annotations

import pathlib
import sys
import time

REPO = pathlib.Path(__file__).resolve().parents[1]
for package in ("cbharl_framework", "cbharl_sim", "cbharl_cbr", "cbharl_agents"):  # fall back to the source tree
    sys.path.append(str(REPO / "src" / package))

import numpy as np  # noqa: E402

from cbharl_agents import algorithms, experiment, teams  # noqa: E402
from cbharl_cbr.casebase import load_case_base  # noqa: E402
from cbharl_cbr.retrieval import Retriever  # noqa: E402
from cbharl_framework import compiled  # noqa: E402
from cbharl_sim.config import SimConfig  # noqa: E402
from cbharl_sim.pettingzoo_env import SoccerParallelEnv  # noqa: E402
from cbharl_sim.soccer import SoccerBatch  # noqa: E402


def main() -> int:
    start = time.perf_counter()
    config = experiment.ExperimentConfig(sessions=2, trials=3, evaluation_trials=1, cbr_trials=2, workers=1, window=2)
    experiment.run_sessions(config, progress=False)
    retriever = Retriever(load_case_base())
    for algorithm in algorithms.GRAPH:
        teams.play(SoccerBatch(SimConfig(), 0, [0]), teams.make_team(algorithm, 0, [0], retriever=retriever), 2)
    lockstep = SoccerBatch(SimConfig(), 0, [0])  # the lockstep simulator node's run between decisions
    lockstep.reset()
    lockstep.step_until_decision(max_ticks=2)
    env = SoccerParallelEnv()
    observations, infos = env.reset(seed=0)
    rng = np.random.default_rng(0)
    while env.agents:
        actions = {agent: int(rng.choice(np.flatnonzero(observations[agent]["action_mask"])))
                   for agent in env.agents if infos[agent]["must_decide"]}  # fmt: skip
        observations, _, _, _, infos = env.step(actions)
    print(f"compile_cores: the cores' compiled code is ready in {compiled.cache_dir()} ({time.perf_counter() - start:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
