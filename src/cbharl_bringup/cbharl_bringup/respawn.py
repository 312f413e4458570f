"""What a node's death means for a run (pure Python): with ``--respawn`` it is started again (a learner resumes from its
checkpoint, a simulator plays the trials left), else the run fails naming it; and, at the end, whether each learner's
final checkpoint holds what it reported learning."""

from __future__ import annotations

import pathlib
from collections.abc import Callable

from cbharl_agents import algorithms, checkpoint
from cbharl_bringup.results import TrialLog
from cbharl_bringup.status import RunStatus
from cbharl_bringup.supervision import Child, Supervisor
from cbharl_framework import ros_env
from cbharl_sim.vocabulary import ROBOT_NAMES


class Respawner:
    """Reads the deaths :class:`~cbharl_bringup.supervision.Supervisor` notices; ``on_restart(name)`` is told of each
    process it starts again (the stall watch gives it time to start up)."""

    def __init__(self, args, processes: Supervisor, trials: TrialLog, status: RunStatus, on_restart: Callable[[str], None]) -> None:
        self.args, self.processes, self.trials, self.status, self.on_restart = args, processes, trials, status, on_restart
        self.out = pathlib.Path(args.out)

    def allowed(self, child: Child) -> bool:
        """Whether ``child`` may be started again (``--respawn``, and it has respawns left)."""
        return self.args.respawn and child.respawns < self.args.max_respawns

    def check(self) -> None:
        """Notice a node that died: respawn it or fail the run."""
        for name, child, code in self.processes.exits():
            if self.processes.refused(name, code):
                return
            what = f"{name} (pid {child.proc.pid}) exited with code {code}"
            if not self.allowed(child):
                tail = self.processes.log_tail(name)
                self.status.failed = f"{what} before the run ended" + (f"; its log ends with:\n{tail}" if tail else "")
                return
            child.respawns += 1
            if child.spec.kind.learner:
                what += "; " + self.prepare_learner(child)
            elif name == "simulator":
                left = self.args.trials - len(self.trials.outcomes)
                if left <= 0:
                    continue
                what += "; " + self.prepare_simulator(child, left)
            self.status.say(f"{what}; respawning it ({child.respawns} of {self.args.max_respawns})")
            self.processes.start(child.spec)
            self.on_restart(name)

    def prepare_simulator(self, child: Child, left: int) -> str:
        """Set up a dead simulator's respawn: it plays the ``left`` trials still to play."""
        child.spec.params["max_trials"] = left
        played = len(self.trials.rows)
        self.trials.simulator_restarted(left)
        warning = (f"the simulator is respawned after {played} trials: a new simulator numbers its trials "
                   "from 0 again and draws from the start of the run's random streams (the first trials' start "
                   "positions replay), with the parameters it was started with (changes made at runtime are lost)")  # fmt: skip
        self.status.warnings.append(warning)
        return warning

    def prepare_learner(self, child: Child) -> str:
        """Set up a dead learner's respawn: resume from its checkpoint, or say clearly that it cannot."""
        robot = child.spec.robot
        self.trials.learner_restarted(robot)
        learned = self.trials.learned(robot)
        if self.args.algorithm not in algorithms.GRAPH_LEARNING:
            child.spec.params["resume"] = False
            return "it learns nothing, nothing to resume"
        trials, why = self.checkpoint_trials(robot)
        child.spec.params["resume"] = trials is not None
        child.resumes.append({"after_results": len(self.trials.rows), "learned_before": learned, "resumed_from": trials})
        if trials is None:
            warning = (f"{child.spec.name} is respawned WITHOUT its learning: {why}; it starts from a fresh table, "
                       f"losing the {learned} trials it had learned")  # fmt: skip
            self.status.warnings.append(warning)
            return warning
        lost = learned - trials
        if lost > 0:
            self.status.warnings.append(f"{child.spec.name} resumed from its checkpoint after {trials} trials: the {lost} it "
                                        "learned since are lost")  # fmt: skip
        return f"it resumes from its checkpoint after {trials} trials" + (f" (it had learned {learned}: {lost} lost)" if lost > 0 else "")

    def checkpoint_trials(self, robot: int) -> tuple[int | None, str]:
        """(trials learned, "") of robot ``robot``'s checkpoint on disk, or (None, why there is none to resume from)."""
        a = self.args
        path = self.out / "checkpoints" / f"{ROBOT_NAMES[robot]}.ckpt"
        if not path.exists():
            return None, self.failed_saves(robot) or f"no checkpoint was saved yet ({path.name}; --checkpoint-every {a.checkpoint_every})"
        try:
            return checkpoint.load(path, algorithm=a.algorithm, seed=a.seed, session=a.session, robot=robot).trials, ""
        except checkpoint.CheckpointError as err:
            return None, str(err)

    def failed_saves(self, robot: int) -> str:
        """Why robot ``robot``'s learner saved no checkpoint, if it tried: its folder cannot be written, or its last
        save failure as its log says; "" if it did not try (or the log has no failure)."""
        problem = ros_env.unwritable(self.out / "checkpoints")
        if problem:
            return f"the checkpoint folder {problem}"
        name = self.learner_name(robot)
        failures = [line.strip() for line in self.processes.log_tail(name, lines=200).splitlines() if "cannot save checkpoint" in line]
        return f"its saves failed: {failures[-1]}" if failures else ""

    def learner_name(self, robot: int) -> str:
        return next(name for name, child in self.processes.children.items() if child.spec.kind.learner and child.spec.robot == robot)

    def check_final_checkpoints(self) -> None:
        """After the stop: each learner's checkpoint holds what it last reported learning, or the run says why not."""
        if self.args.algorithm not in algorithms.GRAPH_LEARNING:
            return
        lost: list[str] = []  # every learner's, in one line: a full disk costs both theirs
        learnable = sum(row["outcome"] != "reset" for row in self.trials.rows)  # a trial cut short is not learned
        learners = [(name, child.spec.robot) for name, child in self.processes.children.items() if child.spec.kind.learner]
        for name, robot in sorted(learners, key=lambda learner: learner[1]):
            trials, why = self.checkpoint_trials(robot)
            learned = self.trials.learned(robot)
            if trials is None or trials < learned:
                tail = self.processes.last_error(name)
                have = why if trials is None else f"checkpoints/{ROBOT_NAMES[robot]}.ckpt holds {trials} trials"
                lost.append(f"{name}'s final checkpoint is not saved: {have}, its learner learned {learned}"
                            + (f"; its log ends with: {tail}" if tail and tail not in have else ""))  # fmt: skip
            elif trials < learnable:
                self.status.warnings.append(f"{name}'s table holds {trials} of the {learnable} trials played to an outcome: "
                                            "the others ended while it was down, or after its last checkpoint before it died")  # fmt: skip
            elif trials > learnable:
                self.status.warnings.append(f"{name}'s table holds {trials} trials, {trials - learnable} more than the "
                                            f"{learnable} played to an outcome in trials.csv: a simulator that died ended "
                                            "them, its results lost")  # fmt: skip
        if lost:
            self.status.failed = self.status.failed or "; ".join(lost)
