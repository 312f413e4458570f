"""One ``main()`` for every node of the project, the ros2/demos way.

:func:`run_node` applies the ROS environment defaults (DDS on loopback unless the
user chose otherwise), starts rclpy, builds the node, spins it until Ctrl-C or an
external shutdown, and then destroys it and shuts rclpy down. A node that cannot
start stops the program with one line naming the program: a bad start-up
parameter (or input of its kind, e.g. a case file) exits with code 2, any other
refusal with code 1.
"""

from __future__ import annotations

import os
from typing import Callable

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from cbharl_sim import ros_env
from cbharl_sim.ros.params import exit_on_setting_error
from cbharl_sim.settings import SettingError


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
    ``refusal_errors`` with code 1 (one line).
    """
    ros_env.apply_defaults(os.environ)
    rclpy.init(args=args)
    try:
        node = make_node()
    except bad_start_errors as err:
        rclpy.try_shutdown()
        exit_on_setting_error(program, err)
    except refusal_errors as err:
        rclpy.try_shutdown()
        raise SystemExit(f"{program}: {err}") from None
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        try:
            if before_destroy is not None:
                before_destroy(node)
        finally:
            node.destroy_node()
            rclpy.try_shutdown()
