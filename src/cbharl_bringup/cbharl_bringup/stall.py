"""Whether a playing graph progresses, from what the launcher hears of it; a stall names the node to blame (pure Python).

The launcher's graph monitor hands every heartbeat (``/diagnostics``) and trial result to a
:class:`StallWatch`; the launcher asks it for a :meth:`~StallWatch.verdict` and, with ``--respawn``,
restarts the node it names, else stops the run.
"""

from __future__ import annotations

import dataclasses
import math

from cbharl_sim.vocabulary import ROBOT_NAMES


@dataclasses.dataclass
class Stall:
    """A stalled graph: the node to blame (a launcher child's name) and the report (one line)."""

    node: str
    report: str


class StallWatch:
    """Whether a playing graph progresses, from what the launcher hears; :meth:`verdict` names the node to blame.

    Progress is a tick of the simulator (its ``ticks`` on ``/diagnostics``) or a trial result.
    A node that publishes ``/diagnostics`` (the simulator and the learners, every second) is heard
    while its process runs its callbacks: a stopped or hung one goes quiet. While the simulator says
    it is paused nothing is a stall, and a pause's end starts the wait again.

    The simulator waiting for a learner's command blames that learner, unless the learner was
    restarted during that very wait: then a new learner process did not help, the fault is at
    the link's other end (seen: a respawned simulator that Fast DDS's shared-memory transport left
    unable to receive one learner's messages, from any of its processes), and the simulator is blamed.
    """

    def __init__(self, stall_time: float, now: float, nodes: list[str], learners: dict[int, str]) -> None:
        self.stall_time = stall_time
        self.learners = learners  # robot -> its learner's node (a launcher child's name)
        self.progress_at = now
        self.heard_at = dict.fromkeys(nodes, now)  # node -> its last heartbeat (from the watch's start)
        self.ticks: int | None = None
        self.paused = False
        self.waiting: dict[int, float] = {}  # robot -> how long the simulator has waited for its command [s]
        self.retries: dict[int, int] = {}  # robot -> its learner's retrieval retries in its last heartbeat
        self.grace: dict[str, float] = {}  # restarted node -> until when it may start up unheard
        self.restarted_at: dict[str, float] = {}  # node -> when it was last restarted
        self.dying: set[str] = set()  # nodes killed to be restarted, not restarted yet

    def heard(self, node: str, now: float) -> None:
        self.heard_at[node] = now
        if node not in self.dying and self.grace.pop(node, None) is not None:
            self.progress_at = max(self.progress_at, now)

    def simulator_said(self, ticks: int, paused: bool, waiting: dict[int, float], now: float) -> None:
        if ticks != self.ticks or paused or self.paused:
            self.progress_at = now
        self.ticks, self.paused, self.waiting = ticks, paused, waiting

    def learner_said(self, robot: int, retries: int) -> None:
        self.retries[robot] = retries

    def progressed(self, now: float) -> None:
        self.progress_at = now

    def killed(self, node: str, now: float, startup: float) -> None:
        """``node`` is killed to be restarted: until :meth:`restarted`, what it sent before it ended does not end its grace
        (a loaded machine took seconds to end a SIGKILLed learner, and its last heartbeat made it quiet and killed again)."""
        self.restarted(node, now, startup)
        self.dying.add(node)

    def restarted(self, node: str, now: float, startup: float) -> None:
        """``node`` is being restarted: it may take ``startup`` seconds to be heard again."""
        self.dying.discard(node)
        self.grace[node] = now + startup
        self.heard_at[node] = self.progress_at = self.restarted_at[node] = now
        self.ticks = None

    def verdict(self, now: float, retrieval: str | None = None) -> Stall | None:
        """The stall, if the graph has made no progress or a node has been quiet for ``stall_time``; else None."""
        self.grace = {node: until for node, until in self.grace.items() if until > now}
        if self.paused or self.grace:
            return None
        still = now - self.progress_at
        quiet = sorted((now - at, node) for node, at in self.heard_at.items() if now - at > self.stall_time)
        head = f"the graph is stalled (--stall-time {self.stall_time:g} s, not paused): "
        if quiet:
            seconds, node = quiet[-1]
            progress = f"no progress for {still:.0f} s" if node == "simulator" or still > self.stall_time else "the simulator still ticks"
            return Stall(node, head + f"{node} went quiet (nothing from it on /diagnostics for {seconds:.0f} s); {progress}")
        if still <= self.stall_time:
            return None
        waited = max(self.waiting.items(), key=lambda item: item[1], default=None)
        if waited is None or waited[1] <= 0:
            return Stall("simulator", head + f"no progress for {still:.0f} s: the simulator answers but does not tick")
        robot, seconds = waited
        learner = self.learners[robot]
        if retrieval is not None and self.retries.get(robot, 0) > 0:
            return Stall(retrieval, head + f"no progress for {still:.0f} s: the simulator has waited {seconds:.0f} s for "
                         f"{ROBOT_NAMES[robot]}'s command, whose learner asks {retrieval} again and again without an answer "
                         f"({self.retries[robot]} retries in its last second): {retrieval} went quiet")  # fmt: skip
        if self.restarted_at.get(learner, -math.inf) < now - seconds:  # not restarted since the wait began
            return Stall(learner, head + f"no progress for {still:.0f} s: the simulator has waited {seconds:.0f} s for "
                         f"{ROBOT_NAMES[robot]}'s command: {learner} sends none")  # fmt: skip
        return Stall("simulator", head + f"no progress for {still:.0f} s: the simulator has waited {seconds:.0f} s for "
                     f"{ROBOT_NAMES[robot]}'s command, since before {learner} was restarted "
                     f"{now - self.restarted_at[learner]:.0f} s ago: the simulator does not receive its commands")  # fmt: skip
