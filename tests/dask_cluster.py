"""A ``dask scheduler`` and worker processes on 127.0.0.1, as a user starts them (the sweep's test and benchmark).

Pure Python + Dask ``distributed``; the processes are this interpreter's ``distributed.cli`` modules, each in its
own session so that stopping them stops everything they started.
"""

from __future__ import annotations

import contextlib
import json
import os
import pathlib
import signal
import subprocess
import sys
import tempfile
import time

from process_groups import stop_groups

DASK_CLI = [sys.executable, "-m", "distributed.cli.dask_{}"]


def wait_for(condition, what: str, deadline: float = 120.0):
    """``condition()``'s first true value, polled until ``deadline`` seconds have passed (then AssertionError)."""
    end = time.monotonic() + deadline
    while time.monotonic() < end:
        value = condition()
        if value:
            return value
        time.sleep(0.2)
    raise AssertionError(f"timed out after {deadline:.0f} s waiting for {what}")


def _command(kind: str, *args: str) -> list[str]:
    return [*DASK_CLI[:-1], DASK_CLI[-1].format(kind), *args]


@contextlib.contextmanager
def loopback_cluster(workers: int, deadline: float = 120.0):
    """Start a scheduler and ``workers`` one-thread workers on 127.0.0.1, wait for them; yield the scheduler's address."""
    with tempfile.TemporaryDirectory(prefix="dask-loopback-") as directory:
        scheduler_file = pathlib.Path(directory) / "scheduler.json"
        quiet = dict(env=os.environ.copy(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        processes = [subprocess.Popen(_command("scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                               "--scheduler-file", str(scheduler_file)), **quiet)]  # fmt: skip
        try:
            address = wait_for(lambda: scheduler_file.exists() and json.loads(scheduler_file.read_text() or "{}").get("address"),
                               "the scheduler file", deadline)  # fmt: skip
            assert address.startswith("tcp://127.0.0.1:"), address
            for _ in range(workers):
                processes.append(subprocess.Popen(_command("worker", address, "--host", "127.0.0.1", "--nthreads", "1",
                                                           "--no-dashboard"), **quiet))  # fmt: skip
            from distributed import Client

            with Client(address) as client:
                client.wait_for_workers(workers, timeout=deadline)
            yield address
        finally:
            stop_groups(processes, signal.SIGTERM, 20.0)
