"""The recorder node: every topic of the graph to an MCAP file that ``ros2 bag`` and Foxglove read.

    ros2 run cbharl_sim recorder --ros-args -p path:=run.mcap
    cbharl-launch --record run.mcap ...

It takes every topic as :class:`cbharl_sim.ros.topics.GraphTap` finds them (the graph's own
from the start, the others as they appear) and writes each message's CDR bytes as it came,
with the type's full definition and the publishers' QoS, in ros2 bag's MCAP layout
(:mod:`cbharl_sim.recording`, which also says what a crash loses: at most the chunk being
filled, ``chunk_size`` bytes or ``flush_period`` seconds of messages). On shutdown (Ctrl-C,
SIGTERM, the launcher's stop) it writes the summary. Parameters:
:class:`cbharl_sim.recording.RecorderSettings`.

A path it cannot create (a missing folder, no permission, an existing file without
``overwrite``) stops it at start with one line, exit 2; so does a write that fails later (a
full disk): the file then keeps every chunk written before.
"""

from __future__ import annotations

import pathlib
import sys

from rclpy.node import Node

from cbharl_sim.recording import McapRecording, RecorderSettings, RecordingError, default_path
from cbharl_framework.ros import graph
from cbharl_framework.ros.params import ParameterBinding
from cbharl_framework.ros.run import Component, run_nodes
from cbharl_sim.ros.topics import GraphTap
from cbharl_framework.settings import SettingError

PROGRAM = "recorder"


class RecorderNode(Node):
    def __init__(self, **options) -> None:
        super().__init__(graph.RECORDER_NODE, **options)  # options: rclpy's, e.g. cli_args in a container
        settings = ParameterBinding(self, RecorderSettings).value
        path = pathlib.Path(settings.path or default_path()).absolute()
        try:
            self.recording = McapRecording(path, settings.chunk_size, settings.flush_period, settings.overwrite)
        except RecordingError as err:
            raise SettingError(f"path {err}") from None
        self._unrecorded: set[str] = set()  # topics whose type has no definition installed
        self.tap = GraphTap(self, self._on_message, settings.discovery_period)
        self.create_timer(settings.flush_period, self._flush)  # a quiet graph's last messages reach the file too
        self.get_logger().info(f"recording every topic of the graph to {path} (chunks of {settings.chunk_size} bytes, "
                               f"written at least every {settings.flush_period:g} s)")  # fmt: skip

    def _on_message(self, topic: str, data: bytes, log_time: int) -> None:
        recording = self.recording
        if recording.closed or topic in self._unrecorded:
            return
        try:
            if not recording.has_channel(topic):
                recording.add_channel(self.tap.channel_info(topic))
            recording.write(topic, data, log_time)
        except LookupError as err:
            self._unrecorded.add(topic)
            self.get_logger().warn(f"not recording {topic}: {err}")
        except RecordingError as err:
            self._stop(err)

    def _flush(self) -> None:
        if not self.recording.closed:
            try:
                self.recording.flush_if_due()
            except RecordingError as err:
                self._stop(err)

    def _stop(self, err: RecordingError) -> None:
        """A write failed: keep the file as it is (every chunk before) and stop with one line, exit 2."""
        self.recording.abandon()
        print(f"{PROGRAM}: {err}; the recording stops after {self.recording.messages} messages "
              "(the file keeps every chunk written before)", file=sys.stderr, flush=True)  # fmt: skip
        raise SystemExit(2)


def close_recording(node: RecorderNode) -> None:
    """Write what the subscriptions still hold, the last chunk and the summary; a failure is one line, exit 2."""
    recording = node.recording
    if recording.closed:
        return
    node.tap.drain()
    try:
        recording.close()
    except RecordingError as err:
        print(f"{PROGRAM}: {err}; the file keeps every chunk written before", file=sys.stderr, flush=True)
        raise SystemExit(2) from None
    print(f"{PROGRAM}: wrote {recording.messages} messages to {recording.path}", file=sys.stderr, flush=True)


#: How a program runs this node (alone: :func:`main`; with others: ``cbharl_framework.ros.container``).
COMPONENT = Component(PROGRAM, RecorderNode, before_destroy=close_recording)


def main(args: list[str] | None = None) -> None:
    run_nodes(COMPONENT.program, [COMPONENT], args)


if __name__ == "__main__":
    main()
