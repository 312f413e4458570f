"""The retrieval service goes away and comes back: CB-HAQL learners decide without cases meanwhile, then with them again.

* realtime: the service first hangs (SIGSTOP: still on the graph, never answers),
  then stops (its process ends), then a new one starts. Meanwhile every decision is
  made without a case (H = 0: plain Q-learning): while the service hangs, after
  waiting ``retrieval_timeout`` for its answer (as each learner measures it, from the
  state's arrival to its command, and reports on /diagnostics; how much longer a
  loaded machine makes that wait is a measurement, not asserted here); the learners
  warn (throttled), and once the service is back both use cases again.
* lockstep: the service stops; the learners retry and say so, the simulator waits,
  and the run goes on when a new service starts.
"""

from __future__ import annotations

import os
import re
import signal

import pytest
from cbharl_msgs.msg import FieldState, LearningStats, TrialResult
from diagnostic_msgs.msg import DiagnosticArray
from rosprobe import RETRIEVAL, Probe, diagnostic_values, learner_argv, node_argv, simulator_argv, stop

from cbharl_agents.agent import LearnerNodeSettings
from cbharl_agents.ros.learner_node import WARNING_THROTTLE
from cbharl_framework.ros import graph
from cbharl_sim.vocabulary import ROBOT_NAMES

pytestmark = pytest.mark.graph

SEED = 4
RETRIEVAL_TIMEOUT = LearnerNodeSettings().retrieval_timeout  # [s] the learners' default, 0.05
DEADLINE = 120.0  # [s] for each awaited event (a loaded two-core machine)
#: rcutils' default log line, "[WARN] [<seconds>.<nanoseconds>] [<logger>]: <message>", of the throttled warning.
WARNING_STAMP = re.compile(r"\[WARN\] \[(\d+\.\d+)\] \[[^\]]*\]: [^\n]*deciding without a case")


@pytest.fixture
def probe():
    p = Probe("cbr_outage_probe")
    yield p
    p.close()


def learners(spawn, mode: str, *params: str) -> list:
    return [spawn(*learner_argv(name, "algorithm:=cbhaql", f"mode:={mode}", f"seed:={SEED}", *params)) for name in ROBOT_NAMES[:2]]


def record_stats(probe: Probe) -> list[list]:
    """Each learner's LearningStats."""
    return [probe.record(LearningStats, f"/{name}/{graph.LEARNING_STATS}", graph.LEARNING_STATS_QOS) for name in ROBOT_NAMES[:2]]


def trials_after(stats: list, trial: int) -> list:
    """Both robots' statistics of every trial after ``trial``, that both robots have finished."""
    by_robot = [{m.trial: m for _, m in per_robot if m.trial > trial} for per_robot in stats]
    return [(by_robot[0][t], by_robot[1][t]) for t in sorted(by_robot[0].keys() & by_robot[1].keys())]


def test_realtime_learners_decide_without_cases_within_the_timeout_and_use_cases_when_the_service_is_back(spawn, probe):
    spawn(*simulator_argv("mode:=realtime", "rate_hz:=400.0", "markers_hz:=0.0", f"seed:={SEED}"))
    service = spawn(*node_argv(RETRIEVAL))
    players = learners(spawn, "realtime")
    states = probe.record(FieldState, graph.FIELD_STATE, graph.FIELD_STATE_QOS)
    diagnostics = probe.record(DiagnosticArray, graph.DIAGNOSTICS, graph.DIAGNOSTICS_QOS)
    stats = record_stats(probe)
    probe.spin_until(lambda: states and any(m.cases_found for _, m in stats[0] + stats[1]), DEADLINE, "a trial that used cases")

    # The service hangs, then goes away.
    os.kill(service.pid, signal.SIGSTOP)
    # The probe's last state may lag the simulator's (it can have begun the next trial, which the service then still
    # answered): the trials counted as played while it hangs start one later.
    hung_trial, outage_diagnostics = states[-1][1].trial + 1, len(diagnostics)
    probe.spin_until(lambda: trials_after(stats, hung_trial), DEADLINE, "a trial played while the service hangs")
    stop(service, signal.SIGKILL)  # gone while hung: resumed first, it could answer a few states on its way out
    gone_trial = states[-1][1].trial
    probe.spin_until(lambda: trials_after(stats, gone_trial), DEADLINE, "a trial played without the service")

    without = trials_after(stats, hung_trial)  # every trial begun after the service hung and over before it came back
    assert len(without) >= 2
    for robot_stats in (m for pair in without for m in pair):
        assert robot_stats.decisions > 0 and robot_stats.cases_found == 0 and robot_stats.heuristic_decisions == 0
        # Each decision went without an answer (a question can also end with its trial, unanswered and undecided).
        assert robot_stats.retrieval_timeouts == robot_stats.decisions <= robot_stats.retrieval_requests
    # While the service hung, decisions waited for its answer until the timeout, then went on without a case (each
    # learner's longest wait of each second, as it reports it; a timer fires no earlier than its period).
    windows = [diagnostic_values(m, "learner: decisions") for _, m in diagnostics[outage_diagnostics:]]
    windows = [w for w in windows if w and int(w["decisions"])]
    assert sum(int(w["decisions_without_case"]) for w in windows) >= 10
    longest = max(float(w["longest_decision_wait"]) for w in windows)
    assert longest >= RETRIEVAL_TIMEOUT, sorted(float(w["longest_decision_wait"]) for w in windows)[-5:]
    print(f"longest decision wait during the outage: {longest:.3f} s (retrieval_timeout {RETRIEVAL_TIMEOUT:g} s)")

    spawn(*node_argv(RETRIEVAL))
    back_trial = states[-1][1].trial
    probe.spin_until(lambda: all(any(pair[r].cases_found for pair in trials_after(stats, back_trial)) for r in (0, 1)), DEADLINE,
                     "both learners to use cases again")  # fmt: skip
    for player in players:
        output = stop(player)
        # Throttled: no two warnings within WARNING_THROTTLE of each other by the log's own stamps (unthrottled,
        # every one of the hundreds of decisions without a case would warn, a few ms apart). Half the period allows
        # for a warning's stamp lagging its throttle clock on a loaded machine.
        stamps = [float(t) for t in WARNING_STAMP.findall(output)]
        assert stamps, output[-2000:]
        assert all(b - a >= WARNING_THROTTLE / 2 for a, b in zip(stamps, stamps[1:])), stamps
        assert "answers again: deciding with cases" in output


def test_lockstep_learners_retry_and_say_so_while_the_service_is_down_and_go_on_when_it_is_back(spawn, probe):
    spawn(*simulator_argv("mode:=lockstep", "republish_period:=0.2", f"seed:={SEED}"))
    service = spawn(*node_argv(RETRIEVAL))
    players = learners(spawn, "lockstep", "retry_period:=0.3")
    results = probe.record(TrialResult, graph.TRIAL_RESULT, graph.TRIAL_RESULT_QOS)
    stats = record_stats(probe)
    probe.spin_until(lambda: len(results) >= 3, DEADLINE, "three trials")

    stop(service)
    probe.spin_for(2.0)  # a trial result published before the stop, still on its way
    stalled = len(results)
    probe.spin_for(2.0)
    assert len(results) == stalled  # the simulator waits for the learners, which wait for the service

    spawn(*node_argv(RETRIEVAL))
    probe.spin_until(lambda: len(results) >= stalled + 3, DEADLINE, "three more trials once the service is back")
    outage_trial = results[stalled - 1][1].trial + 1  # the trial the outage happened in
    probe.spin_until(lambda: trials_after(stats, outage_trial - 1), DEADLINE, "both learners' statistics of that trial")
    spanning = trials_after(stats, outage_trial - 1)[0]
    assert max(m.retrieval_retries for m in spanning) >= 1 and all(m.retrieval_timeouts == 0 for m in spanning)
    probe.spin_until(lambda: any(m.cases_found for pair in trials_after(stats, outage_trial) for m in pair), DEADLINE,
                     "a trial that used cases again")  # fmt: skip
    outputs = [stop(player) for player in players]
    assert any("the service is not available; waiting for it" in output for output in outputs), outputs
