"""Test-side helpers shared by graph tests: node command lines, a recording ROS node, processes, a packet capture."""

from __future__ import annotations

import dataclasses
import errno
import os
import pathlib
import re
import select
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from typing import Callable

import rclpy
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python

SIMULATOR = "cbharl_sim.ros.simulator_node"
RETRIEVAL = "cbharl_cbr.ros.retrieval_node"
LEARNER = "cbharl_agents.ros.learner_node"


#: A line Fast DDS itself prints, e.g. "2026-12-20 08:07:07.882 [RTPS_TRANSPORT_SHM Error] Failed init_port ...": on a
#: loaded machine its shared-memory port lock times out while a participant is created (eProsima/Fast-DDS#6117) and it
#: says so, then goes on. Not the program's output: one-line checks leave it out.
_FAST_DDS_LINE = re.compile(r"^(\x1b\[[0-9;]*m)*\d{4}-\d\d-\d\d \d\d:\d\d:\d\d\.\d+ (\x1b\[[0-9;]*m)*\[(\x1b\[[0-9;]*m)*RTPS_")


def program_lines(text: str) -> list[str]:
    """The lines of a program's output, without the middleware's own log lines (:data:`_FAST_DDS_LINE`)."""
    return [line for line in text.strip().splitlines() if not _FAST_DDS_LINE.match(line)]


def node_argv(module: str, *params: str, namespace: str | None = None) -> list[str]:
    """The command line of a node process of ``module`` with ``name:=value`` parameters."""
    argv = [sys.executable, "-m", module, "--ros-args"]
    for param in params:
        argv += ["-p", param]
    if namespace:
        argv += ["-r", f"__ns:={namespace}"]
    return argv


def simulator_argv(*params: str, namespace: str | None = None) -> list[str]:
    return node_argv(SIMULATOR, *params, namespace=namespace)


def learner_argv(robot: str, *params: str) -> list[str]:
    """A learner node for attacker ``robot`` (its namespace, ``/attacker1``, names the robot)."""
    return node_argv(LEARNER, *params, namespace=f"/{robot}")


class Probe:
    """One rclpy node in the test process, in its own context (so that several, in several domains, can coexist)."""

    def __init__(self, name: str = "test_probe", domain_id: int | None = None) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node: Node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def record(self, msg_type, topic: str, qos) -> list:
        """Subscribe ``topic``; the returned list fills with (arrival time, message)."""
        received: list = []
        self.node.create_subscription(msg_type, topic, lambda m: received.append((time.monotonic(), m)), qos)
        return received

    def spin_until(self, done: Callable[[], bool], timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while not done():
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")
            self.executor.spin_once(timeout_sec=0.02)

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)

    def call(self, srv_type, name: str, request, timeout: float = 60.0, resend_every: float | None = None):
        """Call service ``name``; its answer within ``timeout``.

        ``resend_every``: for a read-only service, ask again after this long without an
        answer (Fast DDS may drop the answer to a call made just after discovery, before
        the server's reply writer has matched the client).
        """
        client = self.node.create_client(srv_type, name)
        if not client.wait_for_service(timeout_sec=timeout):
            raise AssertionError(f"service {name} did not appear within {timeout:g} s")
        deadline = time.monotonic() + timeout
        future = client.call_async(request)
        while resend_every is not None and not future.done() and time.monotonic() + resend_every < deadline:
            sent = time.monotonic()
            while not future.done() and time.monotonic() - sent < resend_every:
                self.executor.spin_once(timeout_sec=0.02)
            if not future.done():
                client.remove_pending_request(future)
                future = client.call_async(request)
        self.spin_until(future.done, max(deadline - time.monotonic(), 0.0), f"the answer of {name}")
        return future.result()

    def set_parameter(self, node: str, name: str, value):
        """Set parameter ``name`` of node ``node`` (e.g. ``/simulator``); the SetParametersResult."""
        request = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
        return self.call(SetParameters, f"{node}/set_parameters", request).results[0]

    def get_parameter(self, node: str, name: str):
        answer = self.call(GetParameters, f"{node}/get_parameters", GetParameters.Request(names=[name]), resend_every=2.0)
        return parameter_value_to_python(answer.values[0])

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def spin_all(probes, seconds: float) -> None:
    """Spin several probes (each its own context) in turn for ``seconds``."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        for probe in probes:
            probe.executor.spin_once(timeout_sec=0.002)


def diagnostic_values(array, name_ends: str) -> dict[str, str]:
    """The key-value pairs of the status of ``array`` (a DiagnosticArray) whose name ends with ``name_ends``."""
    for status in array.status:
        if status.name.endswith(name_ends):
            return {kv.key: kv.value for kv in status.values}
    return {}


# ------------------------------------------------------------------ processes
def alive(pid: int) -> bool:
    """Whether process ``pid`` runs (a zombie does not)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:
        with open(f"/proc/{pid}/stat") as stat:
            return stat.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def environ_of(pid: int) -> dict[str, str]:
    """The environment process ``pid`` was started with."""
    raw = pathlib.Path(f"/proc/{pid}/environ").read_bytes()
    return dict(entry.split("=", 1) for entry in raw.decode(errors="replace").split("\0") if "=" in entry)


def stop(proc: subprocess.Popen, sig: int = signal.SIGINT, timeout: float = 60.0) -> str:
    """Send ``sig`` to a process of the ``spawn`` fixture, wait for it, and return everything it printed."""
    if proc.poll() is None:
        os.killpg(proc.pid, sig)
    try:
        output, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        output, _ = proc.communicate()
    return output


# ------------------------------------------------------------------ packet capture
ETH_P_ALL = 0x0003
PACKET_OUTGOING = 4
IFF_UP, IFF_LOOPBACK = 0x1, 0x8
CANARY_GROUP, CANARY_PORT = "239.255.77.77", 9  # an admin-scoped group and the discard port: no DDS there


@dataclasses.dataclass(frozen=True)
class Datagram:
    interface: str
    outgoing: bool
    source: str
    source_port: int
    destination: str
    destination_port: int
    payload: bytes  # its first bytes

    @property
    def rtps(self) -> bool:
        return self.payload.startswith(b"RTPS")

    def __str__(self) -> str:
        way = "out" if self.outgoing else "in"
        return f"{self.interface} {way} {self.source}:{self.source_port} -> {self.destination}:{self.destination_port} {self.payload[:8]!r}"


def _interface_flags(name: str) -> int:
    return int(pathlib.Path(f"/sys/class/net/{name}/flags").read_text(), 16)


def non_loopback_interfaces() -> list[str]:
    return [name for _, name in socket.if_nameindex() if not _interface_flags(name) & IFF_LOOPBACK]


def udp_datagram(interface: str, frame: bytes, pkttype: int) -> Datagram | None:
    """The UDP datagram in an Ethernet frame (IPv4 or IPv6, possibly VLAN-tagged), or None."""
    offset, ethertype = 14, struct.unpack_from("!H", frame, 12)[0] if len(frame) >= 14 else 0
    while ethertype in (0x8100, 0x88A8) and len(frame) >= offset + 4:
        ethertype = struct.unpack_from("!H", frame, offset + 2)[0]
        offset += 4
    if ethertype == 0x0800 and len(frame) >= offset + 20:
        header = (frame[offset] & 0x0F) * 4
        fragment = struct.unpack_from("!H", frame, offset + 6)[0] & 0x1FFF
        if frame[offset + 9] != socket.IPPROTO_UDP or fragment:
            return None
        source = socket.inet_ntop(socket.AF_INET, frame[offset + 12 : offset + 16])
        destination = socket.inet_ntop(socket.AF_INET, frame[offset + 16 : offset + 20])
    elif ethertype == 0x86DD and len(frame) >= offset + 40:
        header = 40
        if frame[offset + 6] != socket.IPPROTO_UDP:
            return None
        source = socket.inet_ntop(socket.AF_INET6, frame[offset + 8 : offset + 24])
        destination = socket.inet_ntop(socket.AF_INET6, frame[offset + 24 : offset + 40])
    else:
        return None
    udp = offset + header
    if len(frame) < udp + 8:
        return None
    source_port, destination_port = struct.unpack_from("!HH", frame, udp)
    return Datagram(interface, pkttype == PACKET_OUTGOING, source, source_port, destination, destination_port, frame[udp + 8 : udp + 40])


class UdpCapture:
    """Every UDP datagram in or out of each non-loopback interface while it runs (raw AF_PACKET sockets: root).

    Opening the sockets fails loudly (PermissionError) rather than capturing nothing.
    """

    def __init__(self) -> None:
        self.interfaces = non_loopback_interfaces()
        self.datagrams: list[Datagram] = []
        self._sockets = []
        for name in self.interfaces:
            sock = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(ETH_P_ALL))
            sock.bind((name, ETH_P_ALL))
            self._sockets.append(sock)
        self._stop = threading.Event()
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                ready, _, _ = select.select(self._sockets, [], [], 0.1)
                for sock in ready:
                    try:
                        frame, address = sock.recvfrom(65535)
                    except OSError as err:
                        if err.errno == errno.ENETDOWN:  # an interface that is down says so once
                            continue
                        raise
                    datagram = udp_datagram(address[0], frame, address[2])
                    if datagram is not None:
                        self.datagrams.append(datagram)
        except BaseException as err:  # noqa: BLE001 - handed to close(), which raises it
            self._error = err

    def send_canary(self, payload: bytes) -> list[str]:
        """Send one UDP datagram out of every interface that is up; the interfaces it went out of."""
        sent = []
        for name in self.interfaces:
            if not _interface_flags(name) & IFF_UP:
                continue
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_BINDTODEVICE, name.encode())
                sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 1)  # never routed off the link
                sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 0)
                try:
                    sock.sendto(payload, (CANARY_GROUP, CANARY_PORT))
                except OSError:
                    continue  # no IPv4 route out of it
            sent.append(name)
        return sent

    def close(self) -> None:
        """Stop capturing; raises what stopped the capture early, if anything did."""
        self._stop.set()
        self._thread.join(timeout=5)
        for sock in self._sockets:
            sock.close()
        if self._error is not None:
            raise RuntimeError(f"the packet capture failed: {self._error!r}") from self._error


def udp_ports_of(pids) -> set[int]:
    """The local ports of the UDP sockets (IPv4 and IPv6) the processes ``pids`` hold."""
    inodes = set()
    for pid in pids:
        try:
            for fd in os.scandir(f"/proc/{pid}/fd"):
                target = os.readlink(fd.path)
                if target.startswith("socket:["):
                    inodes.add(target[8:-1])
        except OSError:
            continue  # it ended meanwhile
    ports = set()
    for table in ("/proc/net/udp", "/proc/net/udp6"):
        for line in pathlib.Path(table).read_text().splitlines()[1:]:
            fields = line.split()
            if fields[9] in inodes:
                ports.add(int(fields[1].rsplit(":", 1)[1], 16))
    return ports


def dds_ports(domain: int) -> range:
    """The UDP ports Fast DDS uses for ``domain`` (port base 7400, domain gain 250)."""
    return range(7400 + 250 * domain, 7400 + 250 * (domain + 1))
