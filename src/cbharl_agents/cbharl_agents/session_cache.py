"""Learning sessions kept on disk: a session played once is read back by a later run that would play it the same.

A learning field (one algorithm's session) plays what these decide, and nothing else: the
cores' sources (:func:`cbharl_framework.compiled.sources_fingerprint`, numba's cache key),
the run seed, ``trials`` and ``evaluation_trials``, the session, the algorithm, the simulator,
learner and retrieval settings, and, for a case-based learner, its case file's content. The
rest of :class:`~cbharl_agents.protocol.ExperimentConfig` never reaches a field (each field
has its own streams, seeded from the run seed and its session, and any plan of jobs gives the
same numbers): the number of sessions, the other algorithms, the workers, the baselines'
trials, the tests' settings. So ``make extensions`` reads the Q-learning, HAQL and CB-HAQL
sessions ``make experiment`` played, and a run of more sessions plays only the new ones;
what they read is what they would have played, bit for bit (``tests/test_session_cache.py``).

An entry is one ``.npz`` per field (its per-trial outcomes, ticks and decisions in each phase,
and its tables' update counts), written atomically as its job ends, with what it was played from (settings,
seed, sources, git commit) as JSON inside. The folder holds the current sources' entries only:
the first entry written for new sources removes the folders of the others. An entry that cannot
be read, or whose JSON is not its key's, is played again (and rewritten), with a warning.

Pure Python + numpy; no rclpy.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import pathlib
import shutil
import sys

import numpy as np

from cbharl_agents.protocol import RECORD_TYPES, phase_widths
from cbharl_framework.compiled import sources_fingerprint
from cbharl_framework.files import atomic_write_npz, git_commit
from cbharl_sim.vocabulary import N_ATTACKERS

#: The folder of the cache under a results directory (``make experiment``'s and ``make extensions``' default).
FOLDER = "session-cache"
#: What a record of one phase holds, per trial.
RECORD_KEYS = tuple(key for key, _ in RECORD_TYPES)


class SessionCache:
    """The played sessions under ``directory`` (one folder per version of the sources)."""

    def __init__(self, directory: str | os.PathLike) -> None:
        self.directory = pathlib.Path(directory)
        self.sources = sources_fingerprint()
        self._commit: str | None = None
        self._pruned = False

    def material(self, config, sim_config, learner_config, retrieval_config, case_file_sha256: str | None,
                 algorithm: str, session: int) -> dict:  # fmt: skip
        """Everything a field of ``algorithm`` on ``session`` plays from (see the module's doc), as JSON-able values;
        ``case_file_sha256``: its case file's (:func:`~cbharl_framework.files.sha256_of`), None for a learner without cases."""
        return {
            "sources": self.sources, "algorithm": algorithm, "session": int(session), "seed": config.seed,
            "trials": config.trials, "evaluation_trials": config.evaluation_trials,
            "sim_config": dataclasses.asdict(sim_config), "learner_config": dataclasses.asdict(learner_config),
            "retrieval_config": dataclasses.asdict(retrieval_config),
            "case_file_sha256": case_file_sha256,
        }  # fmt: skip

    def _path(self, material: dict) -> pathlib.Path:
        digest = hashlib.sha256(json.dumps(material, sort_keys=True).encode()).hexdigest()[:32]
        return self.directory / self.sources / f"{material['algorithm']}-s{material['session']}-{digest}.npz"

    def get(self, material: dict) -> dict | None:
        """The field's ``records`` (``{phase: {key: (trials,)}}``) and ``updates`` (per robot), or None if not kept."""
        path = self._path(material)
        widths = phase_widths(material["trials"], material["evaluation_trials"])
        if not path.exists():
            return None
        try:
            with np.load(path, allow_pickle=False) as archive:
                if json.loads(str(archive["material"])) != material:
                    raise ValueError("it was played from other settings")
                records = {ph: {k: archive[f"{ph}_{k}"] for k in RECORD_KEYS} for ph in widths}
                updates = [archive[f"updates_{robot}"] for robot in range(N_ATTACKERS)]
            for ph, width in widths.items():
                for k, values in records[ph].items():
                    if values.shape != (width,) or values.dtype.kind != "i":
                        raise ValueError(f"{ph}_{k} holds {values.dtype} {values.shape}, not {width} trials")
            if any(u.shape != updates[0].shape or u.ndim != 2 or u.dtype.kind != "i" for u in updates):
                raise ValueError(f"its update counts are {[(u.dtype.name, u.shape) for u in updates]}")
        except Exception as error:  # whatever is wrong with the file (damaged, foreign, partial): play it again
            print(f"session cache: {path}: unreadable ({type(error).__name__}: {error}); playing {material['algorithm']} "
                  f"session {material['session']} again", file=sys.stderr)  # fmt: skip
            return None
        return {"records": records, "updates": updates}

    def put(self, material: dict, records: dict, updates: list[np.ndarray]) -> None:
        """Keep one played field (``records`` and ``updates`` as :meth:`get` returns them)."""
        self._prune()
        if self._commit is None:
            self._commit = git_commit()
        arrays = {f"{ph}_{k}": np.asarray(rec[k]) for ph, rec in records.items() for k in RECORD_KEYS}
        arrays |= {f"updates_{robot}": np.asarray(u) for robot, u in enumerate(updates)}
        arrays |= {"material": np.array(json.dumps(material, sort_keys=True)), "git_commit": np.array(self._commit)}
        try:
            atomic_write_npz(self._path(material), arrays)
        except OSError as error:  # the run's own results do not depend on it (the write left no file behind)
            print(f"session cache: not kept: {error}", file=sys.stderr)

    def _prune(self) -> None:
        """Remove the folders of other sources (once per cache object, before its first write)."""
        if self._pruned:
            return
        self._pruned = True
        if self.directory.is_dir():
            for folder in self.directory.iterdir():
                if folder.is_dir() and folder.name != self.sources:
                    shutil.rmtree(folder, ignore_errors=True)


def session_cache(results_dir: str | os.PathLike, enabled: bool = True) -> SessionCache | None:
    """The cache of the commands writing into ``results_dir`` (``make experiment``, ``make extensions``), or None."""
    return SessionCache(pathlib.Path(results_dir) / FOLDER) if enabled else None
