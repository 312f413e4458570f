"""What every part of a cbharl-launch run shares: whether it failed and why, whether it was interrupted, its warnings,
and its messages (one line each on stderr, above the progress bar while there is one)."""

from __future__ import annotations

import sys


class RunStatus:
    """The run's state as the launcher's parts see it. The first failure stops the run; each part checks ``stopped``."""

    def __init__(self, quiet: bool) -> None:
        self.quiet = quiet  # --quiet: no messages but errors
        self.failed: str | None = None  # why the run failed (one line, said at the end and kept in run.json)
        self.bad_setup = False  # a node refused its start-up input (exit 2) or another graph is there: the launcher exits 2
        self.interrupted = False  # Ctrl-C (SIGINT) or SIGTERM
        self.warnings: list[str] = []  # said again at the end, and kept in run.json
        self.bar = None  # the progress bar (tqdm) while the trials play

    @property
    def stopped(self) -> bool:
        return self.interrupted or bool(self.failed)

    def say(self, text: str) -> None:
        if not self.quiet:
            message = f"cbharl-launch: {text}"
            if self.bar is not None:
                self.bar.write(message, file=sys.stderr)
            else:
                print(message, file=sys.stderr, flush=True)
