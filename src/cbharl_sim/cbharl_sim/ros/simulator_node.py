"""The simulator node: one field of the rules core (:mod:`cbharl_sim.soccer`) on the ROS graph.

Publishes ``/field_state`` (every tick in realtime; at decisions and trial ends in
lockstep), ``/trial_result``, ``/clock`` (simulated time, also the stamp of every
message), ``/field_markers`` and ``/diagnostics``; subscribes each attacker's
``<robot>/command``; serves ``~/reset_trial``, ``~/pause`` and ``~/resume``.

The world owns the tick: service calls and parameter changes are queued and
applied at the start of the next tick (or, while lockstep waits for commands, at
once by the same code path). Parameters: :class:`cbharl_sim.config.SimulatorSettings`
and :class:`cbharl_sim.config.SimConfig`, with descriptions and ranges.

Modes
    ``realtime``: a wall timer ticks at ``rate_hz`` and never waits; a robot that
    must decide stands still (no action) until its command arrives, so a dead
    learner's robot stands still while the field plays on. ``lockstep``: ticks run as fast as
    possible until a robot must decide, then wait for its command for that
    (trial, step); the pending state is published again every
    ``republish_period``, after the last trial's terminal state, so a learner that
    (re)starts meanwhile receives it, and can still end the trial its checkpoint
    was made in (a trial's end waits for nobody). With
    the same seed and commands, lockstep gives exactly the core's trajectory.
    In lockstep ``/clock`` jumps from one published state to the next.

Faults it reports on ``/diagnostics`` (``DIAGNOSTICS_PERIOD``), besides warning
(throttled) in its log:

* commands: every command received is accepted, ignored as a repeat (the same
  action again for a decision already accepted: a learner re-sends a command it
  fears was lost) or rejected with its reason, counted per kind;
* a robot that must decide and has sent no command for ``command_timeout``
  (its learner died or hangs): realtime plays on with the robot standing
  still, lockstep waits; either way the status turns WARN naming the robot;
* realtime tick timing: the interval between ticks, and how many came later
  than ``LATE_TICK_FACTOR`` periods after the previous one (WARN above
  ``LATE_TICK_SHARE`` of them); over the last ``TIMING_WINDOW`` seconds, the
  interval's p50 / p99 / max and the p99 of its jitter (|interval - period|).
"""

from __future__ import annotations

import collections
import functools
import time

import numpy as np
from cbharl_msgs.msg import FieldState, RobotCommand, TrialResult
from cbharl_msgs.srv import ResetTrial
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from cbharl_sim import availability
from cbharl_sim.config import SimConfig, SimulatorSettings
from cbharl_framework.ros import graph
from cbharl_sim.ros.convert import field_state_msg, time_msg, trial_result_msg
from cbharl_sim.ros.markers import marker_array
from cbharl_framework.ros.params import ParameterBinding
from cbharl_framework.ros.run import Component, run_nodes
from cbharl_framework.ros.writers import ADVICE, WriterWatch
from cbharl_sim.seeding import check_run_seed
from cbharl_framework.settings import SettingError
from cbharl_sim.soccer import SoccerBatch
from cbharl_sim.vocabulary import N_ACTIONS, N_ATTACKERS, ROBOT_NAMES

#: Ticks one lockstep callback may run before it yields to other callbacks.
TICKS_PER_CALLBACK = 200
HOUSEKEEPING_PERIOD = 0.05  # [s] lockstep: queued requests and re-publishing while waiting
DIAGNOSTICS_PERIOD = 1.0  # [s]
LATE_TICK_FACTOR = 2.0  # realtime: a tick more than this many periods after the previous one is late
LATE_TICK_SHARE = 0.001  # realtime: more late ticks than this share of all turns the timing status WARN
TIMING_WINDOW = 60.0  # [s] realtime: the tick intervals the timing status's percentiles are taken over
#: The simulator is the clock: with use_sim_time its timers would wait on the /clock only it advances.
SIM_TIME_REFUSAL = "use_sim_time = True is not allowed: expected false (the simulator publishes /clock; its timers would wait on it)"


def load_kernel(config: SimConfig, attack_direction: int = 1) -> float:
    """Compile or load (numba's cache) every compiled function a tick and a command use, on a throwaway field; seconds taken."""
    start = time.monotonic()
    batch = SoccerBatch(config, 0, [0], attack_direction)
    batch.reset([0])
    for _ in range(10_000):
        s = batch.s
        if s.done[0]:
            break
        actions = np.full((1, N_ATTACKERS), -1, dtype=np.int64)
        for robot in range(N_ATTACKERS):
            if s.must_decide[0, robot]:
                held = availability.possession(s.ball, s.ball_vel, s.pos, s.holder, 0, robot)
                mask = availability.mask_of(held)
                actions[0, robot] = next((a for a in range(N_ACTIONS) if availability.is_available(mask, a)), -1)
        if (actions >= 0).any():
            batch.step(actions)
            break
        batch.step()
    batch.step()
    batch.step_until_decision(max_ticks=2)  # the lockstep run between decisions
    return time.monotonic() - start


class SimulatorNode(Node):
    """One field, ticked by a wall timer (realtime) or by the commands it waits for (lockstep)."""

    def __init__(self, **options) -> None:
        super().__init__(graph.SIMULATOR_NODE, **options)  # options: rclpy's, e.g. cli_args in a container
        if self.get_parameter("use_sim_time").value is True:
            raise SettingError(SIM_TIME_REFUSAL)
        self.add_on_set_parameters_callback(self._refuse_sim_time)
        self._requests: collections.deque = collections.deque()
        self._settings = ParameterBinding(self, SimulatorSettings, lambda v: self._requests.append(("settings", v)))
        self._config = ParameterBinding(self, SimConfig, lambda v: self._requests.append(("config", v)))
        st = self._settings.value
        self._lockstep = st.mode == "lockstep"
        self.get_logger().info("loading the rules kernel ...")  # numba: compiled once, then loaded from its cache
        kernel_seconds = load_kernel(self._config.value, st.attack_direction)
        self._batch = SoccerBatch(self._config.value, st.seed, [st.session], st.attack_direction)
        self._pending: list[int | None] = [None] * N_ATTACKERS
        self._needs_reset = True  # the first tick starts trial 0
        self._paused = st.start_paused
        self._ticks = 0  # physics ticks since start: the simulated clock
        self._trials_done = 0
        self._last_publish = 0.0
        self._last_end: FieldState | None = None  # the terminal state of the last trial that ended
        self._rejected: collections.Counter = collections.Counter()
        self._commands = collections.Counter()  # received, accepted, repeated
        self._waiting_since: list[float | None] = [None] * N_ATTACKERS  # monotonic time a robot began to wait
        self._last_tick_call: float | None = None  # realtime: when the tick timer last fired
        self._tick_intervals = 0
        self._late_ticks = 0
        self._longest_tick_interval = 0.0
        self._recent_intervals: collections.deque[float]  # realtime: the last TIMING_WINDOW s (set with the timers)

        self._state_pub = self.create_publisher(FieldState, graph.FIELD_STATE, graph.FIELD_STATE_QOS)
        self._result_pub = self.create_publisher(TrialResult, graph.TRIAL_RESULT, graph.TRIAL_RESULT_QOS)
        self._clock_pub = self.create_publisher(Clock, graph.CLOCK, graph.CLOCK_QOS)
        self._markers_pub = self.create_publisher(MarkerArray, graph.FIELD_MARKERS, graph.MARKERS_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, graph.DIAGNOSTICS, graph.DIAGNOSTICS_QOS)
        for robot in range(N_ATTACKERS):
            self.create_subscription(
                RobotCommand,
                f"{ROBOT_NAMES[robot]}/{graph.COMMAND}",
                functools.partial(self._on_command, robot),
                graph.COMMAND_QUEUE_QOS,
            )
        # Another simulator's results on this graph's topic: two graphs in one domain.
        self._results_seen = WriterWatch()
        self.create_subscription(TrialResult, graph.TRIAL_RESULT, self._on_own_result, graph.TRIAL_RESULT_QOS)
        self.create_service(ResetTrial, graph.RESET_TRIAL, self._on_reset)
        self.create_service(Trigger, graph.PAUSE, self._on_pause)
        self.create_service(Trigger, graph.RESUME, self._on_resume)

        # Lockstep work is posted as a task of the executor (no busy timer while waiting; the EventsExecutor
        # takes no guard conditions); the housekeeping timer makes the first pump.
        self._pump_posted = False
        self._tick_timer = None
        self._markers_timer = None
        self._start_timers(st)  # the trial clock starts here, after the kernel is loaded
        self.create_timer(DIAGNOSTICS_PERIOD, self._publish_diagnostics)
        if self._lockstep:
            self.create_timer(HOUSEKEEPING_PERIOD, self._pump)
        self.get_logger().info(
            f"simulator: {st.mode}, seed {st.seed}, session {st.session}, attack direction {st.attack_direction:+d}, "
            f"dt {self._config.value.dt} s" + (f", {st.rate_hz} Hz" if not self._lockstep else "")
            + f" (rules kernel loaded in {kernel_seconds:.1f} s)"
        )

    # ------------------------------------------------------------- timers
    def _start_timers(self, st: SimulatorSettings) -> None:
        for timer in (self._tick_timer, self._markers_timer):
            if timer is not None:
                self.destroy_timer(timer)
        self._tick_timer = None if self._lockstep else self.create_timer(1.0 / st.rate_hz, self._pump)
        self._last_tick_call = None  # a new period: timing starts again
        self._recent_intervals = collections.deque(maxlen=max(1, round(TIMING_WINDOW * st.rate_hz)))
        self._markers_timer = self.create_timer(1.0 / st.markers_hz, self._publish_markers) if st.markers_hz > 0 else None

    # ------------------------------------------------------------- inputs
    def _refuse_sim_time(self, params) -> SetParametersResult:
        if any(p.name == "use_sim_time" and p.value is True for p in params):
            return SetParametersResult(successful=False, reason=SIM_TIME_REFUSAL)
        return SetParametersResult(successful=True)

    def _on_own_result(self, _msg: TrialResult, info) -> None:
        if self._results_seen.note(info):
            self.get_logger().error(
                f"another simulator publishes {self.resolve_topic_name(graph.TRIAL_RESULT)}: {ADVICE}", throttle_duration_sec=5.0
            )

    def _on_command(self, robot: int, msg: RobotCommand) -> None:
        s = self._batch.s
        name = ROBOT_NAMES[robot]
        self._commands["received"] += 1
        if msg.robot_id != robot:
            return self._reject("robot_id", f"{name}/command carries robot_id {msg.robot_id}, expected {robot}")
        if msg.action >= N_ACTIONS:
            return self._reject("action", f"{name}: action {msg.action} is not one of 0..{N_ACTIONS - 1}")
        if self._needs_reset or msg.trial != s.trial[0]:
            return self._reject("stale", f"{name}: command for trial {msg.trial}, the current trial is {s.trial[0]}")
        if not s.must_decide[0, robot]:
            return self._reject("not_deciding", f"{name}: command at step {msg.step}, but {name} is not deciding")
        if not s.decision_step[0, robot] <= msg.step <= s.step[0]:
            return self._reject(
                "stale",
                f"{name}: command for step {msg.step}, {name} waits since step {s.decision_step[0, robot]} (now {s.step[0]})",
            )
        if self._pending[robot] is not None:
            if self._pending[robot] == msg.action:
                self._commands["repeated"] += 1  # a re-sent command: already have it
                return None
            return self._reject("duplicate", f"{name}: another command for this decision was already accepted")
        held = availability.possession(s.ball, s.ball_vel, s.pos, s.holder, 0, robot)
        if not availability.is_available(availability.mask_of(held), msg.action):
            # Chosen on a state the game has left (realtime: the ball moved on while the command travelled), or
            # plain wrong: the robot decides anew from this step, so that its commander sees a new decision
            # instead of waiting on one it thinks answered (in lockstep nothing ticked: the same step).
            self._batch.decide_again(0, robot)
            self._waiting_since[robot] = time.monotonic()
            return self._reject("unavailable", f"{name}: {availability.why_unavailable(msg.action, held)}; "
                                               f"{name} decides again from step {s.step[0]}")  # fmt: skip
        self._pending[robot] = int(msg.action)
        self._commands["accepted"] += 1
        self._waiting_since[robot] = None
        if self._lockstep:
            self._wake()

    def _reject(self, kind: str, reason: str) -> None:
        self._rejected[kind] += 1
        self.get_logger().warn(f"command rejected: {reason}", throttle_duration_sec=1.0)

    def _played_out(self) -> str | None:
        """Why a request that needs another tick cannot be honoured (max_trials are played: no tick comes), or None."""
        limit = self._settings.value.max_trials
        if limit > 0 and self._trials_done >= limit:
            return f"refused: max_trials ({limit}) trials are played; raise max_trials first for another trial"
        return None

    def _queue(self, request: tuple, message: str, response):
        """Queue ``request`` for the next tick and answer ``message``; refused if max_trials are played (no tick comes)."""
        refusal = self._played_out()
        if refusal:
            response.success, response.message = False, refusal
            return response
        self._requests.append(request)
        response.success, response.message = True, message
        if self._lockstep:
            self._wake()
        return response

    def _on_reset(self, request: ResetTrial.Request, response: ResetTrial.Response) -> ResetTrial.Response:
        if request.use_seed and self._played_out() is None:  # played out: the refusal says why, not the seed
            try:
                check_run_seed(request.seed)
            except ValueError as err:
                response.success, response.message = False, f"refused: {err}"
                return response
        seeded = f" with seed {request.seed}" if request.use_seed else ""
        return self._queue(("reset", request.seed if request.use_seed else None), "the next tick starts a new trial" + seeded,
                           response)  # fmt: skip

    def _on_pause(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        return self._queue(("pause", True), "pausing at the next tick", response)

    def _on_resume(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        return self._queue(("pause", False), "resuming at the next tick", response)

    def _wake(self) -> None:
        """Lockstep: run :meth:`_pump` soon, once however often this is called before it runs."""
        executor = self.executor
        if self._pump_posted or executor is None:
            return  # already posted; or not spinning yet: the housekeeping timer pumps
        self._pump_posted = True
        executor.create_task(self._posted_pump)

    def _posted_pump(self) -> None:
        self._pump_posted = False
        self._pump()

    def _apply_requests(self) -> None:
        while self._requests:
            kind, value = self._requests.popleft()
            if kind == "reset":
                self._end_cut_short()
                if value is not None:
                    self._batch.reseed(0, value)
                self._needs_reset = True
            elif kind == "pause":
                if self._paused and not value:  # a wait starts again on resume: the pause was not the robots' fault
                    now = time.monotonic()
                    self._waiting_since = [None if since is None else now for since in self._waiting_since]
                self._paused = value
            elif kind == "config":
                self._batch.config = value
            elif kind == "settings":
                self._start_timers(value)

    # ------------------------------------------------------------- the tick
    def _waiting(self) -> bool:
        s = self._batch.s
        deciding = s.must_decide[0] & ~s.done[0]
        return bool(any(deciding[r] and self._pending[r] is None for r in range(N_ATTACKERS)))

    def _pump(self) -> None:
        """Apply queued requests, then tick: once (realtime) or until a robot must decide (lockstep)."""
        if not self._lockstep:
            self._time_tick()
        self._apply_requests()
        if self._paused or self._finished():
            return
        if not self._lockstep:
            self._tick()
            self._report_waiting()
            return
        budget = TICKS_PER_CALLBACK
        while budget > 0:
            if self._waiting():
                if time.monotonic() - self._last_publish >= self._settings.value.republish_period:
                    if self._last_end is not None:
                        self._state_pub.publish(self._last_end)
                    self._publish_state()
                self._report_waiting()
                return
            budget -= self._tick(budget)
            if self._paused or self._finished():
                return
        self._wake()  # more to do: yield to other callbacks first

    def _time_tick(self) -> None:
        """Realtime: measure the interval since the tick timer last fired."""
        now = time.monotonic()
        if self._last_tick_call is not None:
            interval = now - self._last_tick_call
            self._tick_intervals += 1
            self._late_ticks += int(interval > LATE_TICK_FACTOR / self._settings.value.rate_hz)
            self._longest_tick_interval = max(self._longest_tick_interval, interval)
            self._recent_intervals.append(interval)
        self._last_tick_call = now

    def _recent_timing(self, period: float) -> tuple[float, float, float, float]:
        """Of the tick intervals of the last TIMING_WINDOW seconds: p50, p99, max, and the p99 of their
        jitter |interval - period| (NaN before two ticks)."""
        if not self._recent_intervals:
            return (float("nan"),) * 4
        recent = np.fromiter(self._recent_intervals, dtype=float)
        p50, p99 = np.percentile(recent, [50, 99])
        return float(p50), float(p99), float(recent.max()), float(np.percentile(np.abs(recent - period), 99))

    def _waiting_seconds(self) -> list[float]:
        """Per attacker: how long it has been deciding without a command (0: it is not)."""
        now = time.monotonic()
        if self._paused or self._finished():
            return [0.0] * N_ATTACKERS
        return [0.0 if since is None else now - since for since in self._waiting_since]

    def _report_waiting(self) -> None:
        late = [f"{ROBOT_NAMES[r]} ({w:.1f} s)" for r, w in enumerate(self._waiting_seconds())
                if w > self._settings.value.command_timeout]
        if late:
            consequence = "the simulator waits" if self._lockstep else "standing still meanwhile"
            self.get_logger().warn(f"no command from {', '.join(late)}: {consequence}", throttle_duration_sec=5.0)

    def _finished(self) -> bool:
        return self._needs_reset and self._played_out() is not None

    def _tick(self, max_ticks: int = 1) -> int:
        """One tick, or in lockstep (unless every tick is published) up to ``max_ticks`` until a robot must
        decide or the trial ends (one compiled call); a reset counts as one. The ticks made."""
        batch, s = self._batch, self._batch.s
        if self._needs_reset:
            batch.reset([0])
            self._needs_reset = False
            self._pending = [None] * N_ATTACKERS
            self._note_waiting()
            self._publish_state()
            return 1
        actions = np.full((1, N_ATTACKERS), -1, dtype=np.int64)
        for r in range(N_ATTACKERS):
            if self._pending[r] is not None:
                actions[0, r] = self._pending[r]
                self._pending[r] = None
        every_tick = not self._lockstep or self._settings.value.publish_every_tick
        ticks = batch.step_until_decision(actions, 1 if every_tick else max_ticks)
        self._ticks += ticks
        ended = bool(s.done[0])  # the trial was running before these ticks
        if every_tick or ended or s.must_decide[0].any():
            self._publish_state()
        self._note_waiting()
        if ended:
            self._result_pub.publish(
                trial_result_msg(
                    s.trial[0], s.outcome[0], s.step[0], batch.config.dt, np.full(N_ATTACKERS, s.trial_return[0]), s.decisions[0],
                    self._stamp(),
                )
            )
            self._trials_done += 1
            self._needs_reset = True
        return ticks

    def _end_cut_short(self) -> None:
        """A reset of a running trial ends it without an outcome: its terminal state (``done``, OUTCOME_NONE) and its
        result go out as for any trial, so that the learners drop its decision knowingly (they warned of a restarted
        simulator) and the run records it (``trials.csv`` lost it)."""
        s = self._batch.s
        if self._needs_reset or s.done[0]:
            return  # between trials: nothing is cut short
        s.done[0] = True  # the next tick starts the new trial (batch.reset)
        self._pending = [None] * N_ATTACKERS
        self._publish_state()
        self._result_pub.publish(
            trial_result_msg(s.trial[0], s.outcome[0], s.step[0], self._batch.config.dt, np.full(N_ATTACKERS, s.trial_return[0]),
                             s.decisions[0], self._stamp())
        )  # fmt: skip
        self._trials_done += 1
        self.get_logger().info(f"trial {s.trial[0]} is cut short at step {s.step[0]} by a reset (~/reset_trial)")

    def _note_waiting(self) -> None:
        """After a tick: start the wait of each robot that now must decide, end the others'."""
        s = self._batch.s
        now = time.monotonic()
        for r in range(N_ATTACKERS):
            waiting = bool(s.must_decide[0, r] and not s.done[0]) and self._pending[r] is None
            if not waiting:
                self._waiting_since[r] = None
            elif self._waiting_since[r] is None:
                self._waiting_since[r] = now

    # ------------------------------------------------------------- outputs
    def _stamp(self):
        return time_msg(self._ticks * self._batch.config.dt)

    def _publish_state(self) -> None:
        stamp = self._stamp()
        self._clock_pub.publish(Clock(clock=stamp))
        msg = field_state_msg(self._batch.s, 0, self._batch.config.dt, stamp)
        self._state_pub.publish(msg)
        self._last_publish = time.monotonic()
        if msg.done:
            self._last_end = msg

    def _publish_markers(self) -> None:
        regions = self._batch.home_regions(self._batch.s.attack_direction[0])
        self._markers_pub.publish(marker_array(self._batch.s, 0, regions, self._stamp()))

    def _publish_diagnostics(self) -> None:
        s = self._batch.s
        rejected = sum(self._rejected.values())
        waiting = self._waiting_seconds()
        silent = [ROBOT_NAMES[r] for r, w in enumerate(waiting) if w > self._settings.value.command_timeout]
        problems = ([f"{rejected} commands rejected"] if rejected else []) + [f"no command from {name}" for name in silent]
        commands = DiagnosticStatus(
            level=DiagnosticStatus.WARN if problems else DiagnosticStatus.OK,
            name=f"{self.get_name()}: commands",
            hardware_id="cbharl_simulator",
            message="; ".join(problems) if problems else "no command rejected",
            values=[KeyValue(key=f"rejected_{kind}", value=str(n)) for kind, n in sorted(self._rejected.items())]
            + [
                KeyValue(key="rejected_total", value=str(rejected)),
                *(KeyValue(key=f"commands_{kind}", value=str(self._commands[kind])) for kind in ("received", "accepted", "repeated")),
                *(KeyValue(key=f"waiting_{ROBOT_NAMES[r]}", value=f"{w:.3f}") for r, w in enumerate(waiting)),
                KeyValue(key="ticks", value=str(self._ticks)),
                KeyValue(key="trial", value=str(s.trial[0])),
                KeyValue(key="paused", value=str(self._paused)),
            ],
        )
        statuses = [commands]
        if not self._lockstep:
            period = 1.0 / self._settings.value.rate_hz
            late = self._late_ticks
            statuses.append(DiagnosticStatus(
                level=DiagnosticStatus.WARN if late > LATE_TICK_SHARE * self._tick_intervals else DiagnosticStatus.OK,
                name=f"{self.get_name()}: tick timing",
                hardware_id="cbharl_simulator",
                message=f"{late} of {self._tick_intervals} ticks later than {LATE_TICK_FACTOR:g} periods",
                values=[
                    KeyValue(key="period", value=f"{period:.6f}"),
                    KeyValue(key="tick_intervals", value=str(self._tick_intervals)),
                    KeyValue(key="late_ticks", value=str(late)),
                    KeyValue(key="longest_tick_interval", value=f"{self._longest_tick_interval:.6f}"),
                    *(KeyValue(key=f"recent_{name}", value=f"{value:.6f}") for name, value in zip(
                        ("interval_p50", "interval_p99", "interval_max", "jitter_p99"), self._recent_timing(period))),
                ],
            ))  # fmt: skip
        array = DiagnosticArray(status=statuses)
        array.header.stamp = self._stamp()
        self._diag_pub.publish(array)


#: How a program runs this node (alone: :func:`main`; with others: ``cbharl_framework.ros.container``).
COMPONENT = Component("simulator", SimulatorNode)


def main(args: list[str] | None = None) -> None:
    run_nodes(COMPONENT.program, [COMPONENT], args)


if __name__ == "__main__":
    main()
