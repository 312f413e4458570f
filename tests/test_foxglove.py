"""The live view: cbharl-launch --foxglove serves the field to a real Foxglove WebSocket client.

The test's client (the ``websockets`` package) speaks the Foxglove WebSocket protocol itself:
it offers the subprotocol names ``foxglove.websocket.v1`` and ``foxglove.sdk.v1`` (foxglove-sdk
0.30 accepts only the second, the same protocol under its new name), reads the server's
``serverInfo`` and ``advertise`` messages, subscribes, and decodes the binary message data:
``/field_scene`` (foxglove.SceneUpdate) with protobuf, from the schema the server advertises,
and ``/field_state`` as the CDR bytes of the graph's own message. Each scene frame must show
exactly the state of its (trial, step) that the test's own subscriber of ``/field_state``
received in the same run: the robots' positions and headings, the ball. The server listens on
127.0.0.1 only.

The test's subscriber matches the simulator's publisher (volatile) whenever discovery gets
there, possibly after the bridge (in the graph's process) has shown states it never got: so
the client connects only once the subscriber has its first state (the bridge takes
``/field_state`` from a client's subscription on), and the frames are judged once the
subscriber has a state later than any of theirs.
"""

from __future__ import annotations

import asyncio
import base64
import json
import math
import signal
import socket
import struct
import subprocess
import sys
import threading
import time

import psutil
import pytest
from cbharl_msgs.msg import FieldState
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from rclpy.serialization import deserialize_message
from websockets.asyncio.client import connect

from cbharl_sim.live_view import SCENE_TOPIC
from cbharl_framework.ros import graph
from cbharl_sim.vocabulary import ROBOT_NAMES
from process_groups import stop_groups
from rosprobe import Probe

pytestmark = [pytest.mark.graph, pytest.mark.timeout(480)]

TIMEOUT = 360.0
SUBPROTOCOLS = ["foxglove.websocket.v1", "foxglove.sdk.v1"]
FRAMES = 8  # scene frames to check


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def protobuf_class(channel: dict):
    """The message class of an advertised protobuf channel, from its schema (a base64 FileDescriptorSet)."""
    files = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(channel["schema"]))
    pool = descriptor_pool.DescriptorPool()
    for file in files.file:
        pool.Add(file)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(channel["schemaName"]))


async def watch(port: int, deadline: float) -> tuple[str, dict, list, list[bytes]]:
    """Connect, subscribe /field_scene and /field_state; (subprotocol, channels by topic, FRAMES scene frames, states)."""
    async with connect(f"ws://127.0.0.1:{port}", subprotocols=SUBPROTOCOLS, max_size=None) as ws:
        channels: dict[str, dict] = {}
        subscribed: dict[int, str] = {}
        frames, states = [], []
        while len(frames) < FRAMES or not states:
            message = await asyncio.wait_for(ws.recv(), max(deadline - time.monotonic(), 0.1))
            if isinstance(message, str):
                op = json.loads(message)
                for channel in op.get("channels", []) if op["op"] == "advertise" else []:
                    channels[channel["topic"]] = channel
                    if channel["topic"] in (SCENE_TOPIC, graph.FIELD_STATE):
                        subscription = len(subscribed) + 1
                        subscribed[subscription] = channel["topic"]
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": subscription, "channelId": channel["id"]}]}))
                continue
            opcode, subscription, _log_time = struct.unpack_from("<BIQ", message)
            assert opcode == 0x01, f"binary opcode {opcode}, expected 1 (message data)"
            payload = message[13:]
            if subscribed[subscription] == SCENE_TOPIC:
                frames.append(protobuf_class(channels[SCENE_TOPIC]).FromString(payload))
            else:
                states.append(payload)
        return ws.subprotocol, channels, frames, states


def frame_key(frame) -> tuple[int, int]:
    """(trial, step) of the state a scene frame shows."""
    meta = {kv.key: kv.value for kv in next(entity for entity in frame.entities if entity.id == "robots").metadata}
    return int(meta["trial"]), int(meta["step"])


def test_foxglove_shows_the_field_as_the_simulator_plays_it(tmp_path):
    port = free_port()
    probe = Probe("foxglove_test")
    received: dict[tuple[int, int], list[FieldState]] = {}
    latest: list[tuple[int, int]] = []  # (trial, step) of the last state received

    def on_state(msg: FieldState) -> None:
        received.setdefault((msg.trial, msg.step), []).append(msg)
        latest[:] = [(msg.trial, msg.step)]

    probe.node.create_subscription(FieldState, graph.FIELD_STATE, on_state, graph.FIELD_STATE_QOS)
    stop = threading.Event()
    spinner = threading.Thread(target=lambda: [probe.executor.spin_once(timeout_sec=0.05) for _ in iter(stop.is_set, True)])
    spinner.start()
    log_path = tmp_path / "launcher.log"
    with log_path.open("w") as log:
        launcher = subprocess.Popen(
            [sys.executable, "-m", "cbharl_bringup.ros.launch", "--algorithm", "cbhaql", "--trials", "100000", "--compose",
             "--executor", "events", "--no-progress", "--quiet", "--out", str(tmp_path / "out"), "--foxglove", str(port)],
            stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
        )  # fmt: skip
    deadline = time.monotonic() + TIMEOUT

    def wait_for(condition, what: str) -> None:
        while not condition():
            assert launcher.poll() is None, f"the launcher ended while waiting for {what}: {log_path.read_text()}"
            assert time.monotonic() < deadline, f"timed out after {TIMEOUT:g} s waiting for {what}"
            time.sleep(0.05)

    try:
        wait_for(lambda: latest, "the test's subscriber's first state")
        while True:  # the server comes up with the graph
            try:
                subprotocol, channels, frames, states = asyncio.run(watch(port, deadline))
                break
            except OSError:
                assert launcher.poll() is None and time.monotonic() < deadline, \
                    f"the Foxglove server did not come up: {log_path.read_text()}"
                time.sleep(0.5)
        listening = [c.laddr for c in psutil.net_connections(kind="tcp") if c.status == psutil.CONN_LISTEN and c.laddr.port == port]
        last_shown = max(frame_key(frame) for frame in frames)
        wait_for(lambda: latest[0] > last_shown, "a state after the frames' at the test's subscriber")  # it has theirs
    finally:
        stop.set()
        spinner.join()
        probe.close()
        stop_groups([launcher], signal.SIGINT, 60.0)
    assert subprotocol in SUBPROTOCOLS
    assert {c.ip for c in listening} == {"127.0.0.1"}, f"the server listens on {listening}"
    assert channels[graph.FIELD_STATE]["encoding"] == "cdr" and channels[graph.FIELD_STATE]["schemaEncoding"] == "ros2msg"
    assert channels[SCENE_TOPIC]["schemaName"] == "foxglove.SceneUpdate"
    assert deserialize_message(states[0], FieldState).robots[0].name == "attacker1", "a served CDR state decodes"
    for frame in frames:
        entities = {entity.id: entity for entity in frame.entities}
        key = frame_key(frame)
        assert key in received, f"a scene of trial {key[0]}, step {key[1]}: a state the simulator never published"
        state = received[key][0]
        for r, cylinder in enumerate(entities["robots"].cylinders):
            assert (cylinder.pose.position.x, cylinder.pose.position.y) == (state.robots[r].position.x, state.robots[r].position.y)
            q = cylinder.pose.orientation
            assert abs(math.remainder(2 * math.atan2(q.z, q.w) - state.robots[r].heading, 2 * math.pi)) < 1e-9, ROBOT_NAMES[r]
        ball = entities["ball"].spheres[0].pose.position
        assert (ball.x, ball.y) == (state.ball.x, state.ball.y)
        labels = [text.text for text in entities["labels"].texts]
        assert [label.split(":")[0] for label in labels] == list(ROBOT_NAMES)
        assert entities["status"].texts[0].text.startswith(f"trial {key[0]}, step {key[1]} | case: ")
        assert len(entities["field_lines"].lines[0].points) > 8 and len(entities["goals"].cubes) == 2
        assert len(entities["home_regions"].cubes) == 2
