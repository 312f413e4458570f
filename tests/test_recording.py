"""Recording the graph to MCAP (cbharl_sim.recording, the recorder node, cbharl-launch --record), read back independently.

The recordings are read with the ``rosbags`` library: its own MCAP parser, its own CDR
decoder, and the message types it parses from the schemas in the file (so the full
definitions the recorder writes must be right for any message to decode). Each is
compared, message by message, with what a subscriber of the test received in the same run:

* a CB-HAQL run of ``cbharl-launch --record`` (every node in one process): every message of
  the graph's topics the subscriber received, its CDR bytes and its decoded fields, equal
  and in order; the recording from the run's first state on, with every trial the launcher
  counted; the ros2 bag layout (profile, schema and message encodings, the rosbag2 metadata
  record, the QoS metadata) and FieldState's schema: the installed .msg texts in rosbag2's order;
* a recorder of its own, SIGKILLed mid-run: its file is still read whole, and what it
  holds is, per topic, one run of the messages the subscriber received, up to the kill;
* a recorder whose writes fail mid-run (a file size limit, as a full disk): one line,
  exit 2, and the file still holds every chunk written before; a path it cannot create,
  an existing file, a device with no space: one line, exit 2, before anything is written.

The test's subscriber and a recorder of its own process match the simulator's publishers
(volatile: no history for a late reader) whenever discovery gets there, at times after its
first messages: so the runs are long (``ENDLESS`` trials) and stopped once the messages the
test needs have come, and each subscriber's messages are compared from its first on. A
recorder in the graph's process (``cbharl-launch --record --compose``) matches at once and
holds everything from the run's first state; that is checked against the launcher's own
trials.csv.
"""

from __future__ import annotations

import csv
import dataclasses
import os
import pathlib
import resource
import signal
import subprocess
import sys
import time

import pytest
from cbharl_msgs.msg import FieldState, TrialResult
from rclpy.serialization import deserialize_message
from rosbags.highlevel import AnyReader
from rosbags.interfaces import MessageDefinitionFormat
from std_srvs.srv import Trigger

from cbharl_sim.recording import DEFINITION_SEPARATOR, PROVISIONAL_END
from cbharl_framework.ros import graph
from cbharl_sim.ros.topics import message_class, tap_qos
from process_groups import stop_groups
from rosprobe import Probe

pytestmark = [pytest.mark.graph, pytest.mark.timeout(480)]

RECORDER = "cbharl_sim.ros.recorder_node"
#: The topics whose every message both the recorder and the test's subscriber must get (reliable; /clock is best effort).
COMPARED = [graph.FIELD_STATE, graph.TRIAL_RESULT, graph.CASE_SUGGESTION, "/attacker1/command", "/attacker2/command",
            "/attacker1/learning_stats", "/attacker2/learning_stats"]  # fmt: skip
TIMEOUT = 360.0
ENDLESS = "100000"  # trials: more than any test waits for; the test stops the run (Ctrl-C)
TRIALS = 12  # whole trials the subscriber sees in the launcher's recorded run


def start_launcher(tmp: pathlib.Path, *options: str) -> subprocess.Popen:
    """A CB-HAQL lockstep run of every node in one process, output in ``tmp/out``, what it says in ``tmp/launcher.log``."""
    argv = [sys.executable, "-m", "cbharl_bringup.ros.launch", "--algorithm", "cbhaql", "--mode", "lockstep", "--seed", "3",
            "--compose", "--executor", "events", "--no-progress", "--quiet", "--out", str(tmp / "out"), *options]  # fmt: skip
    with (tmp / "launcher.log").open("w") as log:
        return subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)


class Subscriber:
    """The test's own subscriber of every compared topic: the CDR bytes it received, per topic, in order."""

    def __init__(self) -> None:
        self.probe = Probe("recording_test")
        self.received: dict[str, list[bytes]] = {topic: [] for topic in COMPARED}
        types = {(name if name.startswith("/") else "/" + name): kind for name, kind, _ in graph.graph_topics()}
        qos = {(name if name.startswith("/") else "/" + name): q for name, _, q in graph.graph_topics()}
        for topic in COMPARED:
            self.probe.node.create_subscription(message_class(types[topic]), topic, self.received[topic].append,
                                                tap_qos(qos[topic].reliability, qos[topic].durability), raw=True)  # fmt: skip
        self.types = types

    def spin_while(self, running, timeout: float = TIMEOUT) -> None:
        self.probe.spin_until(lambda: not running(), timeout, "the run to end")
        self.probe.spin_for(1.0)  # the last messages in flight

    def whole_trials(self) -> int:
        """Trials whose every state came to this subscriber: those after the trial of its first state."""
        states, results = self.received[graph.FIELD_STATE], self.received[graph.TRIAL_RESULT]
        if not states or not results:
            return 0
        return deserialize_message(results[-1], TrialResult).trial - deserialize_message(states[0], FieldState).trial

    def spin_until_quiet(self, quiet: float = 2.0) -> None:
        """Spin until no message has come for ``quiet`` seconds (a paused graph's last messages are in)."""
        while True:
            before = sum(len(messages) for messages in self.received.values())
            self.probe.spin_for(quiet)
            if sum(len(messages) for messages in self.received.values()) == before:
                return


def read_recording(path: pathlib.Path):
    """(per topic: [(raw bytes, decoded message)], the connections) as rosbags reads the file."""
    messages: dict[str, list] = {}
    with AnyReader([path]) as reader:
        for connection, _, raw in reader.messages():
            messages.setdefault(connection.topic, []).append((bytes(raw), reader.deserialize(raw, connection.msgtype)))
        return messages, {c.topic: c for c in reader.connections}


def plain(value):
    """A message (rclpy's or rosbags') as nested dicts and lists of numbers and strings, to compare the two."""
    if hasattr(value, "get_fields_and_field_types"):  # rclpy
        return {name: plain(getattr(value, name)) for name in value.get_fields_and_field_types()}
    if dataclasses.is_dataclass(value):  # rosbags: its fields, not __msgtype__ nor the constants (ROS fields are lower case)
        return {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)
                if f.name != "__msgtype__" and not f.name.isupper()}  # fmt: skip
    if isinstance(value, (list, tuple)) or hasattr(value, "tolist"):
        items = value.tolist() if hasattr(value, "tolist") else list(value)
        return [plain(item) for item in items]
    return value


def aligned(cdr: bytes) -> bytes:
    """CDR bytes padded with zeros to a 4-byte multiple, as the middleware may send them: a message delivered inside
    one process comes without the padding, the same message between processes with it."""
    return cdr + b"\0" * (-len(cdr) % 4)


def assert_same_messages(recorded: list, received: list[bytes], type_name: str, topic: str) -> None:
    cls = message_class(type_name)
    recorded_raw, received_raw = [aligned(raw) for raw, _ in recorded], [aligned(raw) for raw in received]
    first = next((k for k, (a, b) in enumerate(zip(recorded_raw, received_raw)) if a != b), min(len(recorded_raw), len(received)))
    assert recorded_raw == received_raw, (f"{topic}: the recording ({len(recorded_raw)} messages) and the subscriber "
                                          f"({len(received)}) differ from message {first} on")  # fmt: skip
    for k, ((_, decoded), raw) in enumerate(zip(recorded, received)):
        assert plain(decoded) == plain(deserialize_message(raw, cls)), f"{topic} message {k}: decoded fields differ"


def overlap(recorded: list, received: list[bytes], topic: str) -> tuple[int, int]:
    """``(k, j)``: ``recorded[k:]`` is ``received[j:]``'s first messages, ``k`` or ``j`` 0.

    A recording cut by a kill and a subscriber's messages are two runs of one stream, each from
    where its subscription matched: the later one starts inside the other (``k`` 0: the recorder
    matched no earlier than the subscriber; ``j`` 0: the subscriber matched later, after ``k``
    recorded messages). The first alignment found, ``(0, 0)`` if they started together.
    """
    recorded_raw, received_raw = [aligned(raw) for raw, _ in recorded], [aligned(raw) for raw in received]
    for j in range(len(received_raw)):
        if received_raw[j : j + len(recorded_raw)] == recorded_raw:
            return 0, j
    for k in range(1, len(recorded_raw)):
        if recorded_raw[k:] == received_raw[: len(recorded_raw) - k]:
            return k, 0
    raise AssertionError(f"{topic}: the recording ({len(recorded_raw)} messages) is no run of the subscriber's "
                         f"({len(received_raw)}), nor do they start inside it")  # fmt: skip


def installed_msg(type_name: str) -> str:
    from ament_index_python.packages import get_package_share_directory

    package, name = type_name.split("/")
    return (pathlib.Path(get_package_share_directory(package)) / "msg" / f"{name}.msg").read_text()


@pytest.fixture(scope="module")
def launcher_recording(tmp_path_factory):
    """(the recording, the test's subscriber, the launcher's output folder) of a ``cbharl-launch --record`` run
    stopped once the subscriber has seen TRIALS whole trials: paused, its last messages in, then Ctrl-C. (A run of a
    fixed length can end, on an idle machine, before the subscriber has matched and received anything.)"""
    tmp = tmp_path_factory.mktemp("recording")
    subscriber = Subscriber()
    proc = start_launcher(tmp, "--trials", ENDLESS, "--record", str(tmp / "run.mcap"))
    try:
        subscriber.probe.spin_until(lambda: subscriber.whole_trials() >= TRIALS or proc.poll() is not None, TIMEOUT,
                                    f"{TRIALS} whole trials at the test's subscriber")  # fmt: skip
        assert proc.poll() is None, f"the launcher ended before the subscriber saw the trials: {(tmp / 'launcher.log').read_text()}"
        assert subscriber.probe.call(Trigger, "/simulator/pause", Trigger.Request(), resend_every=2.0).success
        subscriber.spin_until_quiet()
        stop_groups([proc], signal.SIGINT, TIMEOUT)
        subscriber.spin_while(lambda: proc.poll() is None)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        subscriber.probe.close()
    assert proc.returncode == 130, (tmp / "launcher.log").read_text()  # interrupted, everything written
    return tmp / "run.mcap", subscriber, tmp / "out"


def test_a_launcher_recording_holds_every_message_the_graph_sent(launcher_recording):
    path, subscriber, out = launcher_recording
    recorded, _ = read_recording(path)
    for topic in COMPARED:
        received = subscriber.received[topic]
        assert received, f"the subscriber got nothing on {topic}"
        # The subscriber's messages are the recording's last ones (before it matched, only the recorder got them).
        assert_same_messages(recorded.get(topic, [])[-len(received) :], received, subscriber.types[topic], topic)
    assert subscriber.whole_trials() >= TRIALS
    states = [state for _, state in recorded[graph.FIELD_STATE]]
    assert (states[0].trial, states[0].step) == (0, 0), "the recording starts with the run's first state"
    trials = [(int(row["trial"]), int(row["steps"])) for row in csv.DictReader((out / "trials.csv").open())]
    assert [(result.trial, result.steps) for _, result in recorded[graph.TRIAL_RESULT]] == trials, "every trial played"
    ends = {(state.trial, state.step) for state in states if state.done}
    assert all(trial in ends for trial in trials), "every trial's last state is recorded"
    assert recorded[graph.CLOCK] and recorded["/rosout"], "the other topics of the graph are recorded too"


def test_a_recording_has_ros2_bags_mcap_layout(launcher_recording):
    path, _, _ = launcher_recording
    _, connections = read_recording(path)  # rosbags refuses a profile other than ros2
    for topic, connection in connections.items():
        assert connection.ext.serialization_format == "cdr", topic
        assert connection.msgdef.format == MessageDefinitionFormat.MSG, f"{topic}: schema encoding is not ros2msg"
        assert connection.ext.offered_qos_profiles, f"{topic}: no offered_qos_profiles"
    field_state = connections[graph.FIELD_STATE]
    assert field_state.ext.offered_qos_profiles[0].reliability.name == "RELIABLE"
    assert connections[graph.TRIAL_RESULT].ext.offered_qos_profiles[0].durability.name == "TRANSIENT_LOCAL"
    # rosbag2's full text: the type, then each type it uses, depth first, in sorted order, each once.
    order = ["cbharl_msgs/FieldState", "cbharl_msgs/RobotState", "geometry_msgs/Point", "geometry_msgs/Vector3",
             "std_msgs/Header", "builtin_interfaces/Time"]  # fmt: skip
    expected = installed_msg(order[0]) + "".join(f"\n{DEFINITION_SEPARATOR}MSG: {name}\n{installed_msg(name)}" for name in order[1:])
    assert field_state.msgdef.data == expected
    from mcap.reader import make_reader

    with path.open("rb") as stream:
        reader = make_reader(stream)
        assert reader.get_header().profile == "ros2"
        assert [(m.name, m.metadata) for m in reader.iter_metadata()] == [("rosbag2", {"ROS_DISTRO": "jazzy"})]
        assert reader.get_summary().statistics.message_count > 0, "a closed recording has its summary"
        hashes = {c.topic: c.metadata["topic_type_hash"] for c in reader.get_summary().channels.values()}
    assert hashes[graph.FIELD_STATE].startswith("RIHS01_")


def recorder_argv(path: pathlib.Path, *params: str) -> list[str]:
    argv = [sys.executable, "-m", RECORDER, "--ros-args", "-p", f"path:={path}"]
    for param in params:
        argv += ["-p", param]
    return argv


def test_a_killed_recorder_leaves_a_file_that_reads_whole(tmp_path):
    subscriber = Subscriber()
    path = tmp_path / "killed.mcap"
    recorder = subprocess.Popen(recorder_argv(path, "chunk_size:=4096"), stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT,
                                start_new_session=True)  # fmt: skip
    launcher = start_launcher(tmp_path, "--trials", ENDLESS)
    states = subscriber.received[graph.FIELD_STATE]
    try:
        subscriber.probe.spin_until(lambda: (len(states) >= 200 and path.exists() and path.stat().st_size >= 40 * 4096)
                                    or launcher.poll() is not None or recorder.poll() is not None,
                                    TIMEOUT, "200 states at the subscriber, 40 chunks in the recording")  # fmt: skip
        assert recorder.poll() is None, "the recorder ended before the kill"
        assert launcher.poll() is None, f"the run ended before the kill: {(tmp_path / 'launcher.log').read_text()}"
        os.killpg(recorder.pid, signal.SIGKILL)
        recorder.wait()
        at_kill = len(states)
        subscriber.probe.spin_until(lambda: len(states) >= at_kill + 100 or launcher.poll() is not None, TIMEOUT,
                                    "100 states after the kill")  # fmt: skip
        assert launcher.poll() is None, f"the run ended: {(tmp_path / 'launcher.log').read_text()}"
    finally:
        if recorder.poll() is None:
            os.killpg(recorder.pid, signal.SIGKILL)
            recorder.wait()
        stop_groups([launcher], signal.SIGINT, TIMEOUT)
        subscriber.probe.close()
    assert path.read_bytes().endswith(PROVISIONAL_END), "the file ends where its last complete chunk does"
    recorded, _ = read_recording(path)
    for topic in COMPARED:
        topic_recorded, received = recorded.get(topic, []), subscriber.received[topic]
        k, j = overlap(topic_recorded, received, topic)
        assert topic_recorded, f"nothing of {topic} recorded before the kill"
        assert_same_messages(topic_recorded[k:], received[j : j + len(topic_recorded) - k], subscriber.types[topic], topic)
        if topic == graph.FIELD_STATE:
            assert len(topic_recorded) - k >= 20, f"only {len(topic_recorded) - k} states recorded while the subscriber took them"
            assert j + len(topic_recorded) - k < len(received), "the kill came before the end of the run"


def limit_file_size(limit: int):
    def apply() -> None:  # in the child: its writes past `limit` fail with EFBIG (Python ignores SIGXFSZ)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return apply


def test_a_recorder_whose_writes_fail_stops_with_one_line_and_keeps_its_chunks(tmp_path):
    path = tmp_path / "full.mcap"
    with (tmp_path / "recorder.log").open("w") as log:
        recorder = subprocess.Popen(recorder_argv(path, "chunk_size:=4096"), stdout=subprocess.DEVNULL, stderr=log,
                                    start_new_session=True, preexec_fn=limit_file_size(150_000))  # fmt: skip
    launcher = start_launcher(tmp_path, "--trials", ENDLESS)
    try:
        deadline = time.monotonic() + TIMEOUT
        while recorder.poll() is None:  # it stops once its file reaches the limit
            assert launcher.poll() is None, f"the run ended first: {(tmp_path / 'launcher.log').read_text()}"
            assert time.monotonic() < deadline, f"the recorder did not stop within {TIMEOUT:g} s"
            time.sleep(0.2)
    finally:
        if recorder.poll() is None:
            os.killpg(recorder.pid, signal.SIGKILL)
            recorder.wait()
        stop_groups([launcher], signal.SIGINT, TIMEOUT)
    err = (tmp_path / "recorder.log").read_text()
    lines = [line for line in err.splitlines() if line.startswith("recorder:")]
    assert recorder.returncode == 2, err
    assert len(lines) == 1 and "cannot write it (File too large)" in lines[0] and str(path) in lines[0], err
    recorded, _ = read_recording(path)
    assert len(recorded.get(graph.FIELD_STATE, [])) > 5
    assert path.stat().st_size <= 150_000


@pytest.mark.parametrize("case", ["missing folder", "existing file", "no space"])
def test_a_path_the_recorder_cannot_write_is_one_line_exit_2(tmp_path, case):
    existing = tmp_path / "kept.mcap"
    existing.write_bytes(b"saved before")
    path, params, why = {
        "missing folder": (tmp_path / "no" / "such.mcap", (), "cannot create it (No such file or directory)"),
        "existing file": (existing, (), "exists: expected a new file"),
        "no space": (pathlib.Path("/dev/full"), ("overwrite:=true",), "cannot write it (No space left on device)"),
    }[case]
    result = subprocess.run(recorder_argv(path, *params), capture_output=True, text=True, timeout=TIMEOUT)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"recorder: path {path}") and why in lines[0], result.stderr
    assert existing.read_bytes() == b"saved before"
