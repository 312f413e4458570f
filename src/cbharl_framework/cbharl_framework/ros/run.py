"""One ``main()`` for every node of the project, the ros2/demos way.

:func:`run_node` applies the ROS environment defaults (DDS on loopback unless the
user chose otherwise), starts rclpy, builds the node, spins it until Ctrl-C or an
external shutdown, and then destroys it and shuts rclpy down. A node that cannot
start stops the program with one line naming the program, never a traceback: a
bad start-up parameter, ``--ros-args`` (an unreadable params file, a bad
namespace) or input of its kind (e.g. a case file) exits with code 2, any other
refusal with code 1, Ctrl-C during start-up with code 130 (rclpy's signal handlers are
installed only once the node is made: until then Ctrl-C is Python's KeyboardInterrupt
alone, so the context stays valid and a log line being sent to /rosout when it lands
goes out whole, instead of rcl's "publisher's context is invalid"; Python's handler is set
explicitly, as rclpy's would be, for a process that inherited SIGINT ignored, e.g. from
``nohup make test &``). A parameter given at
start-up (``-p`` or a params file) that the node does not declare is a bad start-up
parameter: it would otherwise be ignored without a word.

:func:`run_nodes` does the same for several nodes in one process, on one executor
(:mod:`cbharl_framework.ros.container`): each node is built with its own ``--ros-args``
(rclpy's ``cli_args``), a refusal names that node's program, every node's
``before_destroy`` runs even if another's fails, and the nodes must share one
executor. Each node module declares its :class:`Component` for it.

The executor is a setting of every node (:class:`cbharl_framework.node_settings.NodeSettings`,
parameter ``executor``, read-only), declared here once the node is made: ``single``
spins rclpy's SingleThreadedExecutor; ``events`` rclpy's experimental C++
EventsExecutor. Both spin in ``spin_once`` calls with a timeout until the context shuts
down, never in ``spin()``: the EventsExecutor's busy-waits while nothing happens (a whole
core for an idle node); and the SingleThreadedExecutor's can wait forever after a SIGTERM.
rclpy's signal thread first wakes the executors, then shuts the contexts down in rcl,
which wakes nothing (the Python ``on_shutdown`` callbacks, the executor's wake among them,
are not called). An executor that woke, found the context still valid and went back to
waiting without a timeout waited on: a retrieval service with no timer, sent SIGTERM in CI,
said nothing for 90 s. With a timeout the spin sees the shut-down context within
:data:`SPIN_TIMEOUT`. The
EventsExecutor does not take guard conditions: a node posts work with
``executor.create_task`` instead (the simulator does); and in this rclpy (7.1.6) it
fails (``SystemError: null argument to internal routine``) on a message for a
subscription callback of two arguments (message and message info): under ``events``
such a callback gets the message alone and an empty info, so the nodes' check for a
second publisher on their topics (:class:`cbharl_framework.ros.writers.WriterWatch`, which
reads the info's sequence numbers) sees nothing.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import os
import re
import signal
import sys
from typing import Callable

import rclpy
from rclpy.exceptions import (InvalidNamespaceException, InvalidNodeNameException, InvalidParameterTypeException,
                              InvalidTopicNameException)
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.subscription import Subscription
from rclpy.signals import SignalHandlerOptions, install_signal_handlers

from cbharl_framework import ros_env
from cbharl_framework.node_settings import NodeSettings
from cbharl_framework.params_files import ParamsFileError, applies, params_file_sections
from cbharl_framework.ros.params import ParameterBinding, exit_on_setting_error
from cbharl_framework.settings import SettingError

try:
    from rclpy._rclpy_pybind11 import RCLError
except ImportError:  # pragma: no cover - rclpy's private module moved
    RCLError = RuntimeError

#: What rclpy raises for bad ``--ros-args``: at init (a params file) or when the node is made (a remapped name).
#: InvalidParameterTypeException: a start-up value of a parameter rclpy declares itself (use_sim_time:=1) of the wrong type.
_ROS_ARGS_ERRORS = (RCLError, InvalidNamespaceException, InvalidNodeNameException, InvalidTopicNameException,
                    InvalidParameterTypeException)


def ros_error_line(err: BaseException) -> str:
    """rclpy's error text in one line, without the C source locations (``, at /project/src/parser.c:271``)."""
    text = " ".join(str(err).split())
    return re.sub(r",? at \S+\.c:\d+", "", text).removeprefix("failed to initialize rcl: ")


def params_files(argv: list[str]) -> list[str]:
    """The ``--params-file`` paths of ``argv``'s ``--ros-args``."""
    ros_args = argv[argv.index("--ros-args") + 1 :] if "--ros-args" in argv else []
    return [path for option, path in zip(ros_args, ros_args[1:]) if option == "--params-file"]


def check_params_files(argv: list[str]) -> dict[str, list[str]]:
    """Each ``--params-file`` of ``argv`` -> its node sections; :class:`SettingError` (one line) for one that
    cannot be read or is not a params file.

    rcl would say so too, but after a line of its own log, and it reads a FIFO forever.
    """
    try:
        return {path: params_file_sections(path) for path in params_files(argv)}
    except ParamsFileError as err:
        raise SettingError(f"--params-file {err}") from None


def warn_unused_sections(sections: dict[str, list[str]], node: Node) -> None:
    """Warn (one line each) of a params file none of whose sections applies to ``node``: rcl ignores it silently.

    Not a refusal: one file may hold the sections of several nodes and be given to each
    (the launcher gives ``--learner-params`` to both learners, and checks every section
    applies to one of them).
    """
    fqn = node.get_fully_qualified_name()
    for path, keys in sections.items():
        if keys and not any(applies(key, fqn) for key in keys):
            node.get_logger().warn(f"--params-file {path}: no section applies to node {fqn} (sections: {', '.join(keys[:5])}); "
                                   f"its values are not used here (a section applies as {fqn}, /** or a pattern matching it)")  # fmt: skip


def check_overrides(node: Node) -> None:
    """Raise :class:`SettingError` if a start-up parameter of ``node`` names a parameter it does not declare."""
    declared = set(node._parameters)
    unknown = sorted(set(node._parameter_overrides) - declared)
    if unknown:
        close = difflib.get_close_matches(unknown[0], sorted(declared), n=1)
        hint = f"did you mean {close[0]!r}?" if close else "known: " + ", ".join(sorted(declared))
        raise SettingError(
            f"{unknown[0]} is not a parameter of {node.get_fully_qualified_name()} (given at start-up, in -p or a params file); {hint}"
        )


#: [s] the timeout of each ``spin_once`` (one callback, or this long idle, per call): the longest a node spins on
#: once rcl has shut its context down without waking it.
SPIN_TIMEOUT = 0.5


def make_executor(kind: str, context=None) -> Executor:
    """The executor of setting ``executor`` (:class:`NodeSettings`): ``single`` or ``events``."""
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    if kind == "single":
        return SingleThreadedExecutor(context=context)
    raise ValueError(f"unknown executor {kind!r}")


def _without_info(callback: Callable, msg) -> None:
    return callback(msg, {})


def drop_message_info(node: Node) -> None:
    """Make every subscription callback of ``node`` that takes (message, info) take the message alone (info: ``{}``)."""
    for sub in node.subscriptions:
        if sub._callback_type is Subscription.CallbackType.WithMessageInfo:
            sub.callback = functools.partial(_without_info, sub.callback)
            sub._callback_type = Subscription.CallbackType.MessageOnly


def spin(nodes: list[Node], executor: Executor, kind: str) -> None:
    """Spin ``nodes`` on ``executor`` (made by :func:`make_executor` for ``kind``) until their context shuts down."""
    for node in nodes:
        if kind == "events":
            drop_message_info(node)
        executor.add_node(node)
    # Not executor.spin(): see the module's docstring (a busy wait; a wait that a SIGTERM does not end).
    while nodes[0].context.ok():
        executor.spin_once(timeout_sec=SPIN_TIMEOUT)


def ignore_further_ctrl_c() -> None:
    """The node is stopping: a second SIGINT (Ctrl-C pressed twice, or the launcher's after the terminal's)
    must not interrupt the stop with a traceback, nor the final save; SIGTERM and SIGKILL still end it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class _InterruptGate:
    """Whether a KeyboardInterrupt must wait (callbacks under :func:`interrupts_deferred`), and whether one waits."""

    def __init__(self) -> None:
        self.depth = 0
        self.pending = False


_GATE = _InterruptGate()


def interrupt_once(_signum, _frame) -> None:
    """SIGINT: KeyboardInterrupt the first time (rclpy's handler, once installed, chains to this one), and
    from then on nothing: a second one, even a microsecond later, would land in the handling of the first.
    Inside :func:`interrupts_deferred` the KeyboardInterrupt waits until the callback has finished."""
    ignore_further_ctrl_c()
    if _GATE.depth:
        _GATE.pending = True
        return
    raise KeyboardInterrupt


def interrupts_deferred(callback: Callable) -> Callable:
    """``callback``, run whole: a Ctrl-C that lands in it raises its KeyboardInterrupt when it returns.

    For the callbacks that change what a node saves: a learner's decision (update, choice and
    bookkeeping) interrupted half-way was saved half-made by the final checkpoint, and the resumed
    learner made it again (a second update, another random draw).
    """

    @functools.wraps(callback)
    def whole(*args, **kwargs):
        _GATE.depth += 1
        try:
            return callback(*args, **kwargs)
        finally:
            _GATE.depth -= 1
            if not _GATE.depth and _GATE.pending:
                _GATE.pending = False
                raise KeyboardInterrupt

    return whole


@dataclasses.dataclass(frozen=True)
class Component:
    """A node as a program runs it: alone in its process (:func:`run_node`) or with others in one (:func:`run_nodes`)."""

    program: str  # the name its one-line refusals start with
    make_node: Callable[..., Node]  # in a process of several nodes, called with cli_args: the node's own --ros-args
    bad_start_errors: tuple[type[BaseException], ...] = (SettingError,)  # raised by make_node: exit 2, one line
    refusal_errors: tuple[type[BaseException], ...] = ()  # raised by make_node: exit 1, one line
    before_destroy: Callable[[Node], None] | None = None  # runs after spinning, whatever ended it


def run_node(
    program: str,
    make_node: Callable[[], Node],
    args: list[str] | None = None,
    bad_start_errors: tuple[type[BaseException], ...] = (SettingError,),
    refusal_errors: tuple[type[BaseException], ...] = (),
    before_destroy: Callable[[Node], None] | None = None,
) -> None:
    """Run ``make_node()`` until shutdown; ``before_destroy(node)`` runs after spinning, whatever ended it.

    ``bad_start_errors`` raised by ``make_node`` exit with code 2 (one line),
    ``refusal_errors`` with code 1 (one line). ``args`` (default ``sys.argv``) are the process's.
    """
    run_nodes(program, [Component(program, make_node, bad_start_errors, refusal_errors, before_destroy)], args)


def run_nodes(program: str, components: list[Component], args: list[str] | None = None,
              node_args: list[list[str]] | None = None) -> None:  # fmt: skip
    """Run the nodes of ``components`` in this process, on one executor, until shutdown (as :func:`run_node`).

    ``node_args[k]``, if given, are component ``k``'s own ``--ros-args`` (its namespace, params files:
    rclpy's ``cli_args`` of one node); ``args`` are then the process's alone. A refusal names the
    component's program. Every node must use the same executor (its ``executor`` setting).
    """
    ros_env.apply_defaults(os.environ)
    made: list[tuple[Component, Node]] = []
    process = Component(program, Node)  # what a refusal of the process itself (not of one node) names
    current = components[0]
    try:
        own_args = node_args if node_args is not None else [sys.argv if args is None else args] * len(components)
        sections = []
        for current, argv in zip(components, own_args):
            sections.append(check_params_files(argv))
        current = process
        ros_env.check_environment(os.environ)
        signal.signal(signal.SIGINT, interrupt_once)
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        kinds = []
        for current, node_sections, argv in zip(components, sections, node_args or [None] * len(components)):
            node = current.make_node() if argv is None else current.make_node(cli_args=argv)
            made.append((current, node))
            kinds.append(ParameterBinding(node, NodeSettings).value.executor)
            warn_unused_sections(node_sections, node)
            check_overrides(node)
        current = process
        if len(set(kinds)) > 1:
            raise SettingError("the nodes of one process share one executor; given " + ", ".join(
                f"{node.get_fully_qualified_name()} executor={kind}" for (_, node), kind in zip(made, kinds)))
        executor = make_executor(kinds[0], made[0][1].context)
        install_signal_handlers(SignalHandlerOptions.ALL)  # Ctrl-C from now on also wakes and ends the spin
    except KeyboardInterrupt:
        rclpy.try_shutdown()
        print(f"{current.program}: interrupted while starting", file=sys.stderr)
        raise SystemExit(130) from None
    except _ROS_ARGS_ERRORS as err:
        rclpy.try_shutdown()
        exit_on_setting_error(current.program, ros_error_line(err))
    except (ros_env.EnvironmentProblem, *current.bad_start_errors) as err:
        rclpy.try_shutdown()
        exit_on_setting_error(current.program, err)
    except current.refusal_errors as err:
        rclpy.try_shutdown()
        raise SystemExit(f"{current.program}: {err}") from None
    nodes = [node for _, node in made]
    try:
        spin(nodes, executor, kinds[0])
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        # SIGINT/SIGTERM shut the context down while a callback ran (a publish on the invalid context,
        # a take on a destroyed subscription): rclpy raises then; that is the shutdown, not an error.
        if nodes[0].context.ok():
            raise
    finally:
        ignore_further_ctrl_c()
        try:
            before_destroy_all(made)
        finally:
            executor.shutdown()
            for node in nodes:
                node.destroy_node()
            rclpy.try_shutdown()


def before_destroy_all(made: list[tuple[Component, Node]]) -> None:
    """Each component's ``before_destroy``, all of them even if one raises or exits (the first is raised after):
    a learner whose final save failed exits with ``SystemExit(1)``, and the other learner must still save."""
    first: BaseException | None = None
    for component, node in made:
        if component.before_destroy is not None:
            try:
                component.before_destroy(node)
            except BaseException as err:  # noqa: BLE001 - raised again below, once every node had its turn
                first = first or err
    if first is not None:
        raise first
