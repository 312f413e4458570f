"""Ctrl-C inside a node's callback (``cbharl_framework.ros.run``): a callback that changes what a node saves runs whole.

A learner stopped by Ctrl-C in the middle of a decision (its Q update and random draw made, its
bookkeeping not yet) used to save that half-made decision in its final checkpoint, and the
respawned learner made the decision again: a run resumed from a checkpoint then differed from the
uninterrupted one (seen once in ``test_learner_graph.py``'s resume test). The learner node's
callbacks run under :func:`run.interrupts_deferred`; the graph test checks the whole node.
"""

from __future__ import annotations

import os
import signal

import pytest
from cbharl_framework.ros import run

pytestmark = pytest.mark.graph


@pytest.fixture
def ctrl_c_handler():
    """The nodes' SIGINT handler, as run_nodes installs it; the test's own restored after."""
    previous = signal.signal(signal.SIGINT, run.interrupt_once)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def ctrl_c_then(steps: list[str], name: str):
    def callback(*_args):
        steps.append(f"{name}: before")
        os.kill(os.getpid(), signal.SIGINT)
        for _ in range(1000):  # Python runs the handler between two of these
            pass
        steps.append(f"{name}: after")
        return name

    return callback


def test_a_ctrl_c_in_a_deferred_callback_raises_when_it_has_finished(ctrl_c_handler):
    steps: list[str] = []
    with pytest.raises(KeyboardInterrupt):
        run.interrupts_deferred(ctrl_c_then(steps, "decide"))("message", "info")
    assert steps == ["decide: before", "decide: after"]
    assert signal.getsignal(signal.SIGINT) == signal.SIG_IGN  # a second Ctrl-C is ignored, as without deferral


def test_without_deferral_the_ctrl_c_cuts_the_callback(ctrl_c_handler):
    steps: list[str] = []
    with pytest.raises(KeyboardInterrupt):
        ctrl_c_then(steps, "decide")()
    assert steps == ["decide: before"]


def test_a_deferred_callback_inside_another_raises_only_when_the_outer_one_ends(ctrl_c_handler):
    steps: list[str] = []
    inner = run.interrupts_deferred(ctrl_c_then(steps, "inner"))

    def outer():
        assert inner() == "inner"  # no KeyboardInterrupt yet
        steps.append("outer: after")

    with pytest.raises(KeyboardInterrupt):
        run.interrupts_deferred(outer)()
    assert steps == ["inner: before", "inner: after", "outer: after"]


def test_a_deferred_callback_keeps_its_signature_and_result():
    """rclpy passes a subscription's message info only to a callback of two parameters: the wrapper shows the callback's."""
    import inspect

    def on_state(msg, info):
        return msg, info

    wrapped = run.interrupts_deferred(on_state)
    assert list(inspect.signature(wrapped).parameters) == ["msg", "info"]
    assert wrapped(1, 2) == (1, 2)


class InterruptedAgent:
    """A learner's agent that is Ctrl-C'ed right after its decision is made (update and draw done)."""

    def __init__(self, agent) -> None:
        self.agent = agent

    def __getattr__(self, name):
        return getattr(self.agent, name)

    def decide(self, obs, suggestion):
        action = self.agent.decide(obs, suggestion)
        os.kill(os.getpid(), signal.SIGINT)
        for _ in range(1000):
            pass
        return action


@pytest.mark.parametrize("deferred", [True, False])
def test_a_learner_ctrl_c_ed_mid_decision_keeps_it_whole_for_its_checkpoint(ctrl_c_handler, deferred):
    """What the checkpoint saves (``answered``) names the decision the agent made, so a resumed learner
    re-sends that command instead of deciding again; without the deferral it does not."""
    from test_learner_protocol import make, state

    protocol, agent, port, _ = make(needs_cases=False)
    protocol.agent = InterruptedAgent(agent)
    on_state = run.interrupts_deferred(protocol.on_state) if deferred else protocol.on_state
    with pytest.raises(KeyboardInterrupt):
        on_state(state(0, 0))
    assert len(agent.decisions) == 1
    assert (protocol.answered == (0, 0)) == deferred
    assert (port.commands == [(0, 0, protocol.answered_action)]) == deferred
