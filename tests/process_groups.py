"""Ending the process groups a test started (each process in its own session, ``start_new_session=True``)."""

from __future__ import annotations

import os
import signal
import subprocess


def stop_groups(processes: list[subprocess.Popen], first: int, grace: float) -> None:
    """Send ``first`` to every running process's group, wait up to ``grace`` s for each, then SIGKILL the group."""
    for process in processes:
        if process.poll() is None:
            os.killpg(process.pid, first)
    for process in processes:
        try:
            process.wait(timeout=grace)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
