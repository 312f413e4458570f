"""Checkpoints of one robot's learning, and the atomic, provenance-stamped files of a run.

A checkpoint holds everything that makes a resumed run equal an uninterrupted one
(domain notes, "Seeds"): the robot's Q-tables, the state of its exploration draws
(:meth:`~cbharl_agents.learner.QTables.draw_state`), the semi-MDP bookkeeping of its
:class:`~cbharl_agents.learner.RobotLearner` (pending state and action, the trial's
return when that decision was made, last TD error, the trial's eligibility traces of
SARSA(lambda) and Q(lambda)), the number of trials learned, and what the
run was: algorithm, learner config, seed, session, robot, git commit. A caller may add
its own JSON-able ``extra`` (the learner node keeps the decision it last answered).

File format (version 1)::

    {"format": "cbharl-checkpoint", "version": 1, "sha256": "<hex>", "payload_bytes": N}\\n
    <payload: N bytes, a numpy .npz archive (no pickles)>

The header is one JSON line; the sha256 covers the whole payload, and the payload
holds every array plus a ``meta`` entry (the JSON above), so any flipped byte,
truncation or appended garbage is detected before anything is used. :func:`load`
refuses a corrupt file, or one made for another algorithm, seed, session, robot,
learner config or table shape, with a one-line :class:`CheckpointError`; it never
returns a partly checked checkpoint.

Files are written atomically (:func:`cbharl_framework.files.atomic_write`: a temporary file in the
same folder, flushed and fsync'ed, then ``os.replace``), so a reader or a crash sees
the old file or the new one, never half of one (tested: a writer SIGKILLed 20 times
mid-save). A kill leaves the temporary file behind; :func:`remove_stale_temporaries`
clears it before the next writer starts.

Pure Python + numpy.
"""

from __future__ import annotations

import dataclasses
import datetime
import hashlib
import io
import json
import os
import pathlib
from typing import Any, Mapping

import numpy as np

from cbharl_agents.learner import LearnerConfig, RobotLearner
from cbharl_framework.files import atomic_write, git_commit
from cbharl_framework.inputs import InputFileError, read_input
from cbharl_framework.settings import SettingError, build
from cbharl_sim.vocabulary import N_ACTIONS, OUTCOME_REWARD

FORMAT = "cbharl-checkpoint"
VERSION = 4  # 2: the kept heuristic values and the update counts; 3: return_at_decision for the reward summed; 4: traces
#: The most trials a checkpoint may say it learned (the simulator's max_trials allows no more).
MAX_TRIALS = 10_000_000
_MAX_HEADER = 4096  # bytes: a longer first line is not a checkpoint header


class CheckpointError(ValueError):
    """A checkpoint file that cannot be used; the message (one line) says which and why."""


# ---------------------------------------------------------------- checkpoints
@dataclasses.dataclass
class Checkpoint:
    """A loaded, checked checkpoint."""

    meta: dict  # algorithm, seed, session, robot, config, trials, git_commit, created, extra
    config: LearnerConfig  # the learner config in force when it was written
    q: np.ndarray  # (tables, states, actions)
    h: np.ndarray  # kept heuristic values, NaN where none (QTables.h)
    updates: np.ndarray  # updates per (state, action) (QTables.updates)
    draw_state: dict  # QTables.draw_state()
    pending_state: np.ndarray  # (tables,)
    pending_action: np.ndarray
    return_at_decision: np.ndarray
    last_td: np.ndarray
    trace: np.ndarray  # the trial's eligibility traces (RobotLearner.trace), and the pairs that have one
    trace_pairs: np.ndarray
    trace_count: np.ndarray

    @property
    def trials(self) -> int:
        return int(self.meta["trials"])

    @property
    def extra(self) -> dict:
        return self.meta.get("extra", {})

    def restore(self, learner: RobotLearner) -> None:
        """Put the tables, draws and bookkeeping into ``learner`` (of the same shape)."""
        if learner.tables.q.shape != self.q.shape:
            raise CheckpointError(f"checkpoint tables have shape {self.q.shape}, the learner's {learner.tables.q.shape}")
        draws = learner.tables.draw_state()["draws"]
        if draws.shape != self.draw_state["draws"].shape:
            raise CheckpointError(f"checkpoint draws have shape {self.draw_state['draws'].shape}, the learner's {draws.shape}")
        learner.tables.q[...] = self.q
        learner.tables.h[...] = self.h
        learner.tables.updates[...] = self.updates
        learner.tables.set_draw_state(self.draw_state)
        learner.pending_state[:] = self.pending_state
        learner.pending_action[:] = self.pending_action
        learner.return_at_decision[:] = self.return_at_decision
        learner.last_td[:] = self.last_td
        learner.trace[...] = self.trace
        learner.trace_pairs[...] = self.trace_pairs
        learner.trace_count[:] = self.trace_count


def _identity(algorithm: str, seed: int, session: int, robot: int, config: LearnerConfig) -> dict:
    return {
        "algorithm": str(algorithm),
        "seed": int(seed),
        "session": int(session),
        "robot": int(robot),
        "config": dataclasses.asdict(config),
    }


def checkpoint_bytes(
    learner: RobotLearner,
    *,
    algorithm: str,
    seed: int,
    session: int,
    config: LearnerConfig,
    trials: int,
    extra: Mapping[str, Any] | None = None,
    commit: str | None = None,
) -> bytes:
    """The bytes of a checkpoint of ``learner`` (see the module docstring for the format)."""
    draws = learner.tables.draw_state()
    meta = _identity(algorithm, seed, session, learner.robot, config) | {
        "trials": int(trials),
        "git_commit": git_commit() if commit is None else commit,
        "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "generators": draws["generators"],  # PCG64 states: dicts of (big) ints, exact in JSON
        "extra": dict(extra or {}),
    }
    buffer = io.BytesIO()
    np.savez(
        buffer,
        meta=np.frombuffer(json.dumps(meta, sort_keys=True).encode("utf-8"), dtype=np.uint8),
        q=learner.tables.q,
        h=learner.tables.h,
        updates=learner.tables.updates,
        draws=draws["draws"],
        cursor=draws["cursor"],
        pending_state=learner.pending_state,
        pending_action=learner.pending_action,
        return_at_decision=learner.return_at_decision,
        last_td=learner.last_td,
        trace=learner.trace,
        trace_pairs=learner.trace_pairs,
        trace_count=learner.trace_count,
    )
    payload = buffer.getvalue()
    header = {"format": FORMAT, "version": VERSION, "sha256": hashlib.sha256(payload).hexdigest(), "payload_bytes": len(payload)}
    return json.dumps(header, sort_keys=True).encode("ascii") + b"\n" + payload


#: The arrays of a payload: (name, integer (else float), what its values must be).
_ARRAYS = (
    ("q", False, "finite"),
    ("h", False, "finite, or NaN where not computed yet"),
    ("updates", True, ">= 0"),
    ("draws", False, "in [0, 1)"),
    ("cursor", True, "in 0..draws per table"),
    ("pending_state", True, "-1 or a state"),
    ("pending_action", True, "an action"),
    ("return_at_decision", False, "finite"),
    ("last_td", False, "finite"),
    ("trace", False, ">= 0"),
    ("trace_pairs", True, "a (state, action) pair's index, state * actions + action"),
    ("trace_count", True, "in 0..states * actions"),
)
#: Trials a table may count without an update: each trial ends with one (both attackers decide at its start),
#: but for a trial a learner was restarted in, whose decision its checkpoint did not hold; far more than a run restarts.
TRIALS_WITHOUT_UPDATE = 1000
_META = {"algorithm": str, "seed": int, "session": int, "robot": int, "config": dict, "trials": int, "generators": list,
         "extra": dict}  # fmt: skip


def _is_int(value: Any, low: int, high: int) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and low <= value <= high


def _check_extra(extra: dict) -> None:
    """Raise ``ValueError`` for an entry of ``meta.extra`` that the learner node would use and that is not what it writes.

    The learner node writes ``{}``, or ``trial`` (an int >= 0) with ``ended`` (a bool), and
    then maybe ``answered`` ([trial, step], ints >= 0) with ``answered_action`` (an action).
    """
    def bad(key: str, expected: str) -> ValueError:
        return ValueError(f"meta.extra.{key} is {str(extra.get(key))[:40]!r}, expected {expected}")

    if "trial" in extra or "ended" in extra:
        if not _is_int(extra.get("trial"), 0, 2**32 - 1):
            raise bad("trial", "an int in 0..2**32-1 (with ended)")
        if not isinstance(extra.get("ended"), bool):
            raise bad("ended", "true or false (with trial)")
    if "answered" in extra or "answered_action" in extra:
        answered = extra.get("answered")
        if not (isinstance(answered, list) and len(answered) == 2 and all(_is_int(v, 0, 2**32 - 1) for v in answered)):
            raise bad("answered", "[trial, step], ints in 0..2**32-1 (with answered_action)")
        if not _is_int(extra.get("answered_action"), 0, N_ACTIONS - 1):
            raise bad("answered_action", f"an action 0..{N_ACTIONS - 1} (with answered)")


def _check_payload(arrays: dict, meta: Any) -> LearnerConfig:
    """Raise ``ValueError`` naming the first entry of a (checksummed) payload that is missing, misshapen or out of range.

    Returns the learner config it records.
    """
    if not isinstance(meta, dict):
        raise ValueError("meta is not a mapping")
    for key, kind in _META.items():
        if not isinstance(meta.get(key), kind) or isinstance(meta.get(key), bool):
            raise ValueError(f"meta.{key} is missing or not {kind.__name__}: {str(meta.get(key))[:40]!r}")
    if not 0 <= meta["trials"] <= MAX_TRIALS:
        raise ValueError(f"meta.trials is {str(meta['trials'])[:40]}, expected 0..{MAX_TRIALS}")
    _check_extra(meta["extra"])
    missing = sorted({f.name for f in dataclasses.fields(LearnerConfig)} - set(meta["config"]))
    if missing:
        raise ValueError(f"meta.config lacks {', '.join(missing)}")
    try:
        config = build(LearnerConfig, meta["config"], "meta.config.")
    except SettingError as err:
        raise ValueError(str(err)) from None
    for name, integer, _ in _ARRAYS:
        if name not in arrays:
            raise ValueError(f"entry {name} is missing")
        # The dtype the learner writes, exactly: a float16 table would be loaded rounded, an int8 count wrapped.
        if arrays[name].dtype != (np.int64 if integer else np.float64):
            raise ValueError(f"entry {name} has dtype {arrays[name].dtype}, expected {'int64' if integer else 'float64'}")
    q, draws = arrays["q"], arrays["draws"]
    if q.ndim != 3 or 0 in q.shape:
        raise ValueError(f"entry q has shape {q.shape}, expected (tables, states, actions)")
    tables, states, actions = q.shape
    expected = {"draws": (tables, draws.shape[1] if draws.ndim == 3 else -1, 2), "cursor": (tables,), "pending_state": (tables,),
                "pending_action": (tables,), "return_at_decision": (tables,), "last_td": (tables,), "h": q.shape, "updates": q.shape,
                "trace": q.shape, "trace_pairs": (tables, states * actions), "trace_count": (tables,)}  # fmt: skip
    for name, shape in expected.items():
        if arrays[name].shape != shape:
            raise ValueError(f"entry {name} has shape {arrays[name].shape}, expected {shape} for {tables} tables")
    if len(meta["generators"]) != tables:
        raise ValueError(f"meta.generators holds {len(meta['generators'])} generator states, expected {tables}")
    bounds = {"q": None, "h": None, "updates": (0, np.inf), "return_at_decision": None, "last_td": None,
              "draws": (0.0, np.nextafter(1.0, 0.0)),
              "cursor": (0, draws.shape[1]), "pending_state": (-1, states - 1), "pending_action": (0, actions - 1),
              "trace": (0.0, np.inf), "trace_pairs": (0, states * actions - 1), "trace_count": (0, states * actions)}  # fmt: skip
    for name, _, allowed in _ARRAYS:
        values, limits = arrays[name], bounds[name]
        bad = np.isinf(values) if name == "h" else ~np.isfinite(values)
        if limits is not None:
            bad |= (values < limits[0]) | (values > limits[1])
        if bad.any():
            raise ValueError(f"entry {name} holds {values[bad].flat[0].item()!r}, expected values {allowed}")
    # |Q| can be no larger than the largest reward's discounted sum over an endless trial.
    largest = max(abs(r) for r in OUTCOME_REWARD.values()) / (1.0 - config.gamma) if config.gamma < 1 else np.inf
    beyond = np.abs(q) > largest * (1 + 1e-9)
    if beyond.any():
        raise ValueError(f"entry q holds {q[beyond].flat[0].item()!r}, expected |Q| <= {largest:g} (the largest reward "
                         f"{max(abs(r) for r in OUTCOME_REWARD.values()):g} / (1 - gamma {config.gamma:g}))")  # fmt: skip
    updated = arrays["updates"].sum(axis=(1, 2))
    if (meta["trials"] > updated + TRIALS_WITHOUT_UPDATE).any():
        raise ValueError(f"meta.trials is {meta['trials']}, but a table holds only {int(updated.min())} updates: every "
                         f"trial ends with one (but those a learner was restarted in, at most {TRIALS_WITHOUT_UPDATE})")  # fmt: skip
    for i, state in enumerate(meta["generators"]):
        try:
            np.random.PCG64().state = state
        except (TypeError, ValueError, KeyError) as err:
            raise ValueError(f"meta.generators[{i}] is not a PCG64 state ({err})") from None
    return config


def remove_stale_temporaries(path: str | os.PathLike) -> list[pathlib.Path]:
    """Delete the temporary files an interrupted :func:`save` of ``path`` left; return them.

    Only for the one writer of ``path``, before it writes: another writer's file in
    progress would go too. The names are :func:`cbharl_framework.files.atomic_write`'s.
    """
    path = pathlib.Path(path)
    stale = sorted(path.parent.glob(f".{path.name}.*.tmp"))
    for temporary in stale:
        temporary.unlink(missing_ok=True)
    return stale


def save(path: str | os.PathLike, learner: RobotLearner, **kwargs) -> None:
    """Write a checkpoint of ``learner`` to ``path`` atomically (keywords of :func:`checkpoint_bytes`)."""
    atomic_write(path, checkpoint_bytes(learner, **kwargs))


def load(
    path: str | os.PathLike,
    *,
    algorithm: str,
    seed: int,
    session: int,
    robot: int,
    config: LearnerConfig | None = None,
    shape: tuple[int, ...] | None = None,
) -> Checkpoint:
    """The checkpoint at ``path``, checked whole and against the run that wants to resume from it.

    Raises :class:`CheckpointError` (one line naming the file) if the file is missing,
    unreadable, corrupt (also a payload whose checksum is right but whose entries are
    missing, misshapen or out of range), or was made for another algorithm, seed,
    session, robot, (if given) learner config or table shape. Without ``config`` the
    checkpoint's own config is the run's (:attr:`Checkpoint.config`).
    """
    path = pathlib.Path(path)
    where = f"checkpoint {path}"
    try:
        data = read_input(path)
    except InputFileError as err:
        raise CheckpointError(f"checkpoint {err}") from None
    newline = data.find(b"\n", 0, _MAX_HEADER)
    if newline < 0:
        raise CheckpointError(f"{where}: not a checkpoint (no header line)")
    try:
        header = json.loads(data[:newline].decode("ascii"))
        ok = isinstance(header, dict) and header.get("format") == FORMAT
    except (UnicodeDecodeError, json.JSONDecodeError):
        ok = False
    if not ok:
        raise CheckpointError(f"{where}: not a checkpoint (bad header line)")
    if header.get("version") != VERSION:
        raise CheckpointError(f"{where}: format version {header.get('version')!r}, this code reads version {VERSION}")
    payload = data[newline + 1 :]
    if len(payload) != header.get("payload_bytes"):
        raise CheckpointError(
            f"{where}: corrupt (payload is {len(payload)} bytes, the header says {header.get('payload_bytes')}; truncated?)"
        )
    if hashlib.sha256(payload).hexdigest() != header.get("sha256"):
        raise CheckpointError(f"{where}: corrupt (sha256 of the payload does not match the header)")
    try:
        with np.load(io.BytesIO(payload), allow_pickle=False) as archive:
            arrays = {name: archive[name] for name in archive.files}
        meta = json.loads(arrays.pop("meta").tobytes().decode("utf-8"))
        stored_config = _check_payload(arrays, meta)
    except Exception as err:  # noqa: BLE001 - a checksummed payload that still does not parse or check
        raise CheckpointError(f"{where}: corrupt payload ({type(err).__name__}: {' '.join(str(err).split())})") from None

    wanted = _identity(algorithm, seed, session, robot, config if config is not None else stored_config)
    for key, value in wanted.items():
        if meta.get(key) != value:
            if key == "config":
                diff = sorted(k for k in value if meta.get("config", {}).get(k) != value[k])
                raise CheckpointError(f"{where}: made with another learner config ({', '.join(diff)} differ)")
            raise CheckpointError(f"{where}: made for {key} {meta.get(key)!r}, this run has {key} {value!r}")
    if shape is not None and tuple(arrays["q"].shape) != tuple(shape):
        raise CheckpointError(f"{where}: Q-tables of shape {tuple(arrays['q'].shape)}, expected {tuple(shape)}")
    return Checkpoint(
        meta=meta,
        config=stored_config,
        q=arrays["q"],
        h=arrays["h"],
        updates=arrays["updates"],
        draw_state={"generators": meta["generators"], "draws": arrays["draws"], "cursor": arrays["cursor"]},
        pending_state=arrays["pending_state"],
        pending_action=arrays["pending_action"],
        return_at_decision=arrays["return_at_decision"],
        last_td=arrays["last_td"],
        trace=arrays["trace"],
        trace_pairs=arrays["trace_pairs"],
        trace_count=arrays["trace_count"],
    )
