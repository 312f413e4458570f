"""The results of a run: the outcome table, the progress line, ``trials.csv`` (each trial's result joined with the
learners' statistics of it), the learning curve and ``run.json``, each written atomically (pure Python)."""

from __future__ import annotations

import collections
import csv
import dataclasses
import io
import json
import pathlib
from collections.abc import Callable

import numpy as np

from cbharl_agents.agent import LearnerNodeSettings
from cbharl_agents.curves import moving_average
from cbharl_agents.learner import LearnerConfig
from cbharl_bringup.supervision import Child, NodeSpec
from cbharl_cbr.retrieval import RetrievalConfig, RetrievalNodeSettings
from cbharl_framework.files import atomic_write
from cbharl_framework.settings import describe
from cbharl_sim.config import SimConfig, SimulatorSettings
from cbharl_sim.vocabulary import N_ATTACKERS, ROBOT_NAMES, Outcome

OUTCOMES = (Outcome.GOAL, Outcome.CLOSE, Outcome.BLOCK, Outcome.OUT, Outcome.TIMEOUT)
WINDOW = 100  # trials: the progress line's and the table's window
CURVE_WINDOW = 50  # trials: the learning curve's moving average


def outcome_name(outcome: int) -> str:
    return Outcome(outcome).name.lower()


def outcome_table(outcomes: list[int], window: int = WINDOW) -> str:
    """Percentages of each outcome over the first and the last ``window`` trials and over all."""
    columns = [(f"first {min(window, len(outcomes))}", outcomes[:window]), (f"last {min(window, len(outcomes))}", outcomes[-window:]),
               (f"all {len(outcomes)}", outcomes)]  # fmt: skip
    head = f"{'outcome':10s}" + "".join(f"{title:>12s}" for title, _ in columns)
    lines = [head, "-" * len(head)]
    for outcome in OUTCOMES:
        cells = []
        for _, part in columns:
            share = 100.0 * sum(o == outcome for o in part) / len(part) if part else 0.0
            cells.append(f"{share:11.1f}%")
        lines.append(f"{outcome_name(outcome):10s}" + "".join(cells))
    to_goal = [sum(o in (Outcome.GOAL, Outcome.CLOSE) for o in part) / len(part) * 100 if part else 0.0 for _, part in columns]
    lines.append(f"{'to-goal':10s}" + "".join(f"{v:11.1f}%" for v in to_goal))
    return "\n".join(lines)


#: The note of a trial a reset cut short (its outcome: ``reset``); its learners learned nothing from it.
CUT_SHORT_NOTE = ("cut short by a reset (/simulator/reset_trial) after {steps} steps: no outcome; "
                  "the learners dropped its last decisions without an update")
CSV_FIELDS = ["trial", "outcome", "steps", "duration", "wall_time"] + [
    f"{what}_{ROBOT_NAMES[r]}"
    for what in ("return", "decisions", "mean_abs_td", "heuristic_decisions", "suggestions_followed", "cases_found",
                 "retrieval_timeouts", "retrieval_retries", "decision_latency_ms", "retrieval_latency_ms")
    for r in range(N_ATTACKERS)
] + ["notes"]  # fmt: skip


def trials_csv(rows: list[dict]) -> str:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=CSV_FIELDS, lineterminator="\n", extrasaction="ignore")
    writer.writeheader()
    for row in rows:
        writer.writerow(row)
    return buffer.getvalue()


def load_plotting() -> None:
    """Import matplotlib (Agg): half a CPU second, better spent at start than on the way out (Ctrl-C must be quick)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.figure  # noqa: F401


def learning_curve_png(outcomes: list[int], title: str) -> bytes:
    """The moving averages of goal, close, block and out over the trials, as PNG bytes."""
    load_plotting()
    from matplotlib.figure import Figure

    window = CURVE_WINDOW
    figure = Figure(figsize=(8, 4.5), dpi=100)
    axes = figure.add_subplot()
    trials = np.arange(1, len(outcomes) + 1)
    array = np.asarray(outcomes)
    colours = {Outcome.GOAL: "tab:green", Outcome.CLOSE: "tab:olive", Outcome.BLOCK: "tab:blue", Outcome.OUT: "tab:red"}
    for outcome, colour in colours.items():
        axes.plot(trials, 100 * moving_average(array == outcome, window), color=colour, label=outcome_name(outcome))
    axes.set_xlabel("trial")
    axes.set_ylabel(f"% of the last {window} trials")
    axes.set_xlim(1, max(2, len(outcomes)))
    axes.grid(alpha=0.3)
    axes.legend(loc="upper center", ncol=4, frameon=False)
    axes.set_ylim(0, 105)
    axes.set_title(title)
    figure.tight_layout()
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png")
    return buffer.getvalue()


class TrialLog:
    """What the launcher hears of the trials: each result (a row) and each learner's statistics, in arrival order."""

    def __init__(self, trials: int) -> None:
        self.rows: list[dict] = []  # one per trial result
        self.outcomes: list[int] = []
        self.stats_trial: list[int | None] = [None] * N_ATTACKERS  # trial of each learner's last statistics
        self.stats: list[list] = [[] for _ in range(N_ATTACKERS)]  # each learner's LearningStats messages
        self.respawned_at: list[list[int]] = [[] for _ in range(N_ATTACKERS)]  # per learner: results played at each respawn
        self.sim_restarted_at: list[int] = []  # results played at each respawn of the simulator
        self.sim_trials = trials  # max_trials of the running simulator
        self.sim_done = False  # it played them all

    def add_result(self, msg, wall_time: float) -> None:
        """A ``TrialResult``; ``wall_time``: seconds since the trials began."""
        if msg.trial + 1 >= self.sim_trials:
            self.sim_done = True  # the simulator played its max_trials
        cut_short = msg.outcome == Outcome.NONE  # a reset ended it (the simulator's ~/reset_trial)
        row = {"trial": msg.trial, "outcome": "reset" if cut_short else outcome_name(msg.outcome), "steps": msg.steps,
               "duration": round(msg.duration, 4), "wall_time": round(wall_time, 4)}  # fmt: skip
        for r in range(N_ATTACKERS):
            row[f"return_{ROBOT_NAMES[r]}"] = msg.returns[r] if r < len(msg.returns) else ""
            row[f"decisions_{ROBOT_NAMES[r]}"] = msg.decisions[r] if r < len(msg.decisions) else ""
        self.rows.append(row)
        self.outcomes.append(int(msg.outcome))

    def add_stats(self, robot: int, msg) -> None:
        """A ``LearningStats`` of robot ``robot``'s learner (one of another robot's is not its own)."""
        if int(msg.robot_id) == robot:
            self.stats_trial[robot] = int(msg.trial)
            self.stats[robot].append(msg)

    def last_stats_in(self) -> bool:
        """Whether every learner's statistics of the last trial have come."""
        last = self.rows[-1]["trial"]
        return all(t == last for t in self.stats_trial)

    def learned(self, robot: int) -> int:
        """Trials robot ``robot``'s learner reported learning, by its last statistics (0: none yet)."""
        return int(self.stats[robot][-1].trials_learned) if self.stats[robot] else 0

    def learner_restarted(self, robot: int) -> None:
        self.respawned_at[robot].append(len(self.rows))

    def simulator_restarted(self, trials: int) -> None:
        """A new simulator plays ``trials`` more."""
        self.sim_trials, self.sim_done = trials, False
        self.sim_restarted_at.append(len(self.rows))

    def progress_text(self) -> str:
        recent = self.outcomes[-WINDOW:]
        goal = 100.0 * sum(o == Outcome.GOAL for o in recent) / len(recent) if recent else 0.0
        counts = collections.Counter(self.outcomes)
        return f"goal {goal:4.1f}% (last {len(recent)}) | " + " ".join(f"{outcome_name(o)} {counts[o]}" for o in OUTCOMES)

    def joined_rows(self, interrupted: bool) -> list[dict]:
        """The trial rows with each learner's statistics of that trial.

        A learner's statistics and the simulator's result come on separate topics, in
        either order; the k-th statistics of trial t go with the k-th result of trial t
        (a restarted simulator plays trial numbers again).
        """
        rows = [dict(row, notes=CUT_SHORT_NOTE.format(steps=row["steps"]) if row["outcome"] == "reset" else "") for row in self.rows]
        for index in self.sim_restarted_at:
            if index < len(rows):
                rows[index]["notes"] = "the simulator was respawned before this trial: its trial numbers start again at 0"
        for r in range(N_ATTACKERS):
            name = ROBOT_NAMES[r]
            by_key = {}
            seen: collections.Counter = collections.Counter()
            for msg in self.stats[r]:
                by_key[(msg.trial, seen[msg.trial])] = msg
                seen[msg.trial] += 1
            seen.clear()
            for index, row in enumerate(rows):
                msg = by_key.get((row["trial"], seen[row["trial"]]))
                seen[row["trial"]] += 1
                if msg is None:
                    row["notes"] = "; ".join(filter(None, [row["notes"], self.missing_stats_reason(r, index, interrupted)]))
                    continue
                row[f"mean_abs_td_{name}"] = round(msg.mean_abs_td_error, 6)
                row[f"heuristic_decisions_{name}"] = msg.heuristic_decisions
                row[f"suggestions_followed_{name}"] = msg.suggestions_followed
                row[f"cases_found_{name}"] = msg.cases_found
                row[f"retrieval_timeouts_{name}"] = msg.retrieval_timeouts
                row[f"retrieval_retries_{name}"] = msg.retrieval_retries
                row[f"decision_latency_ms_{name}"] = round(1e3 * msg.mean_decision_latency, 4)
                row[f"retrieval_latency_ms_{name}"] = round(1e3 * msg.mean_retrieval_latency, 4)
        return rows

    def missing_stats_reason(self, robot: int, index: int, interrupted: bool) -> str:
        """Why row ``index`` has no statistics of ``robot``'s learner (written in the row's ``notes``)."""
        name = ROBOT_NAMES[robot]
        if any(index - 1 <= at <= index + 1 for at in self.respawned_at[robot]):
            return f"no statistics from {name}: its learner was restarted during this trial"
        if interrupted and index == len(self.rows) - 1:
            return f"no statistics from {name}: the run was interrupted"
        return f"no statistics from {name}: its learner's statistics of this trial never arrived"


# ------------------------------------------------------------------ run.json
def config_in_force(in_force: dict, specs: dict[str, NodeSpec], name: str, cls: type) -> dict:
    """The values of settings class ``cls`` that node ``name`` runs with: what it said (``in_force``: node -> class name
    -> values), else what the launcher gave it (``specs``: the running node's spec)."""
    said = in_force.get(name)
    if said is not None:
        return said[cls.__name__]
    fields = {s.name for s in describe(cls)}
    return dataclasses.asdict(cls()) | {k: v for k, v in specs[name].params.items() if k in fields}


def run_config(args, in_force: dict, specs: dict[str, NodeSpec]) -> dict:
    """run.json's ``config``: what the nodes run with (they said so at start: defaults, the launcher's params files, the
    extra ones); the learners': the first one's (each node's own values are under ``nodes.<name>.parameters``)."""
    learner = next(spec.name for spec in specs.values() if spec.kind.learner and spec.robot == 0)
    case = "retrieval" in specs

    def of(name: str, cls: type) -> dict:
        return config_in_force(in_force, specs, name, cls)

    return {
        "simulator": of("simulator", SimConfig),
        "simulator_settings": of("simulator", SimulatorSettings),
        "learner": of(learner, LearnerConfig),
        "learner_settings": of(learner, LearnerNodeSettings),
        "retrieval": of("retrieval", RetrievalConfig) if case else None,
        "retrieval_settings": of("retrieval", RetrievalNodeSettings) if case else None,
        "source": {name: "node" if name in in_force else "launcher (the node did not say)" for name in specs},
        "extra_params_files": {"simulator": args.sim_params, "learner": args.learner_params, "retrieval": args.retrieval_params},
    }


def nodes_record(children: dict[str, Child], in_force: dict) -> dict:
    """run.json's ``nodes``: per node, the child process that runs it (itself, or the container of --compose), its
    command line, pid, exit codes, respawns (and, for a learner, what each respawn resumed from) and parameters."""
    return {
        node.name: {"process": name, "argv": child.argv, "pid": child.proc.pid, "exit_codes": child.all_exit_codes(),
                    "respawns": child.respawns,
                    "parameters": {k: v for values in in_force.get(node.name, {}).values() for k, v in values.items()}}
        | ({"resumes": child.resumes} if child.resumes else {})
        for name, child in children.items() for node in child.members
    }  # fmt: skip


def write_outputs(out: pathlib.Path, rows: list[dict], curve: bytes | None, record: Callable[[list[str], dict], dict],
                  summary: Callable[[dict], str] | None) -> list[str]:
    """Write ``trials.csv`` (``rows``), ``learning_curve.png`` (``curve``, if drawn) and ``run.json`` (``record(unwritten,
    files)``); print ``summary(run)`` and what was written, unless ``summary`` is None. Every file that can be written is:
    one line for each that could not (a full disk: run.json says which)."""
    unwritten: list[str] = []

    def write(name: str, data: bytes) -> bool:
        try:
            atomic_write(out / name, data)
            return True
        except OSError as err:
            unwritten.append(f"cannot write {out / name} ({err.strerror or err})")
            return False

    files = {"checkpoints": sorted(f"checkpoints/{p.name}" for p in (out / "checkpoints").glob("*.ckpt"))}
    if write("trials.csv", trials_csv(rows).encode()):
        files["trials"] = "trials.csv"
    if curve is not None and write("learning_curve.png", curve):
        files["learning_curve"] = "learning_curve.png"
    run = record(list(unwritten), files)
    wrote_run = write("run.json", (json.dumps(run, indent=2, default=str) + "\n").encode())
    if summary is not None:
        print(summary(run))
        written = [files.get("trials"), *files["checkpoints"], files.get("learning_curve"), "run.json" if wrote_run else None]
        print(f"wrote {out}/: " + ", ".join(name for name in written if name))
    return unwritten


def run_record(args, *, command: list[str], namespace: str, trials: TrialLog, commit: str, started, wall: float, status,
               unwritten: list[str], config: dict, nodes: dict, files: dict) -> dict:
    """run.json: the launcher's settings (``args``), what the nodes ran with (``config``, ``nodes``), seed, git commit,
    command line, figures, warnings and why it failed, if it did."""
    played = len(trials.outcomes)
    counts = collections.Counter(outcome_name(o) for o in trials.outcomes)
    return {
        "command": command,
        "algorithm": args.algorithm,
        "mode": args.mode,
        "seed": args.seed,
        "session": args.session,
        "namespace": namespace,
        "trials_requested": args.trials,
        "trials_played": played,
        "git_commit": commit,
        "started": started.isoformat(timespec="seconds"),
        "wall_time_s": round(wall, 3),
        "trials_per_minute": round(60.0 * played / wall, 1) if wall > 0 else None,
        "interrupted": status.interrupted,
        "failed": status.failed,
        "warnings": status.warnings,
        "unwritten": unwritten,
        "outcomes": {outcome_name(o): counts[outcome_name(o)] for o in OUTCOMES},
        "launch": dataclasses.asdict(args),
        "config": config,
        "nodes": nodes,
        "files": files,
    }


def summary(run: dict, outcomes: list[int], wall: float) -> str:
    """What the launcher prints at the end of a run (``run``: its run.json): its figures and the outcome table."""
    rate = f", {run['trials_per_minute']} trials/min" if run["trials_per_minute"] else ""
    text = f"\n{run['algorithm']}, seed {run['seed']}, {run['mode']}: {len(outcomes)} trials in {wall:.1f} s{rate}"
    return text + ("\n" + outcome_table(outcomes) if outcomes else "")
