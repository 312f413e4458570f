"""Recordings of the ROS graph as MCAP files in the layout ``ros2 bag`` writes (rosbag2_storage_mcap).

The file's profile is ``ros2``; each message type is a Schema named ``pkg/msg/Type`` with
encoding ``ros2msg`` whose data is the type's full definition as rosbag2 writes it (the
``.msg`` text, then each type it uses, depth first, after a line of 80 ``=`` and ``MSG:
pkg/Type``); each topic is a Channel with message encoding ``cdr`` and the metadata
``offered_qos_profiles`` (YAML, the publishers' QoS as Jazzy's rosbag2 writes them) and
``topic_type_hash``; the messages are the CDR bytes the middleware delivered. A Metadata
record ``rosbag2`` holds ``ROS_DISTRO``. Readers: ``ros2 bag info FILE.mcap``, Foxglove,
the ``mcap`` CLI, the ``rosbags`` and ``mcap-ros2-support`` libraries.

What a crash loses: messages are grouped in chunks of ``chunk_size`` bytes (uncompressed,
as rosbag2 writes them) held in memory until full, or until ``flush_period`` has passed;
each complete chunk is written with a provisional end (a DataEnd record, a footer without
summary, the end magic) in the same system call, so that the file on disk is a complete
MCAP after every chunk, readable by every reader (they scan it, as there is no summary
yet). A killed recorder thus loses at most the chunk it was filling: at most
``chunk_size`` bytes, or ``flush_period`` seconds, of messages. The next chunk overwrites
the provisional end; a normal close writes the summary (statistics, indexes) instead.

Pure Python: no rclpy (:mod:`cbharl_sim.ros.recorder_node` is the node).
"""

from __future__ import annotations

import dataclasses
import os
import pathlib
import re
import struct
import time

import yaml

from cbharl_framework.settings import setting

ROS_DISTRO = "jazzy"
PROFILE = "ros2"
SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"
LIBRARY = "cbharl recorder"
MAGIC = b"\x89MCAP0\r\n"
#: A DataEnd record (opcode 0x0F, no CRC) and a Footer (opcode 0x02) pointing at no summary: the end
#: of a file that readers then scan record by record.
PROVISIONAL_END = struct.pack("<BQI", 0x0F, 4, 0) + struct.pack("<BQQQI", 0x02, 20, 0, 0, 0) + MAGIC
#: rosbag2's separator between the definitions of a type and of each type it uses.
DEFINITION_SEPARATOR = "=" * 80 + "\n"
_PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32", "uint32",
               "int64", "uint64", "string", "wstring"}  # fmt: skip
#: A field's type at the start of a line ("geometry_msgs/Point ball", "RobotState[] robots"), as rosbag2 finds them.
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")


@dataclasses.dataclass(frozen=True)
class RecorderSettings:
    """How the recorder node writes the graph's topics to an MCAP file (ROS parameters of node ``recorder``)."""

    path: str = setting("", "The MCAP file to write (empty: cbharl-<UTC date and time>.mcap in the working folder)",
                        read_only=True)  # fmt: skip
    overwrite: bool = setting(False, "Replace the file if it exists (else refuse to start)", read_only=True)
    chunk_size: int = setting(
        64 * 1024, "Bytes of messages per chunk: a crash loses at most the chunk being filled [bytes]",
        low=1024, high=64 * 1024 * 1024, read_only=True,
    )
    flush_period: float = setting(
        1.0, "Write the chunk being filled at least this often, full or not: a crash loses at most this long of messages [s]",
        low=0.05, high=3600.0, read_only=True,
    )
    discovery_period: float = setting(
        0.5, "Look for new topics this often (the graph's own are subscribed at start) [s]", low=0.05, high=60.0,
        read_only=True,
    )


class RecordingError(OSError):
    """The recording cannot be written (an unwritable path, a full disk); the message names the file and why."""


def default_path(now: float | None = None) -> str:
    return time.strftime("cbharl-%Y%m%dT%H%M%SZ.mcap", time.gmtime(now))


# ------------------------------------------------------------------ message definitions
def _share_directory(package: str) -> pathlib.Path:
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    try:
        return pathlib.Path(get_package_share_directory(package))
    except PackageNotFoundError:
        raise LookupError(f"package {package} is not installed (not on AMENT_PREFIX_PATH)") from None


def _msg_text(type_name: str) -> tuple[str, str]:
    """The ``.msg`` text of ``pkg/msg/Type`` or ``pkg/Type``, and its package."""
    parts = type_name.split("/")
    if len(parts) not in (2, 3) or (len(parts) == 3 and parts[1] != "msg"):
        raise LookupError(f"type {type_name!r} is not a message type name (pkg/msg/Type)")
    package, name = parts[0], parts[-1]
    path = _share_directory(package) / "msg" / f"{name}.msg"
    try:
        return path.read_text(), package
    except OSError as err:
        raise LookupError(f"no definition of {type_name} ({path}: {err.strerror})") from None


def _dependencies(text: str, package: str) -> list[str]:
    """The non-primitive field types of a ``.msg`` text (``pkg/Type``), sorted as rosbag2's std::set sorts them."""
    found = set()
    for match in _FIELD_TYPE.finditer(text):
        kind = match.group(1)
        if kind not in _PRIMITIVES:
            found.add(kind if "/" in kind else f"{package}/{kind}")
    return sorted(found)


def message_definition(type_name: str) -> str:
    """The full definition of message type ``type_name`` (``pkg/msg/Type``) as rosbag2 writes it in a schema.

    The type's ``.msg`` text; then, depth first, for each type it uses not given before, a
    newline, the separator line, ``MSG: pkg/Type`` and that type's text (with its own
    dependencies after it). :class:`LookupError` if a definition is not installed.
    """
    seen: set[str] = set()

    def text_with_dependencies(name: str) -> str:
        text, package = _msg_text(name)
        for dependency in _dependencies(text, package):
            if dependency not in seen:
                seen.add(dependency)
                text += "\n" + DEFINITION_SEPARATOR + f"MSG: {dependency}\n" + text_with_dependencies(dependency)
        return text

    return text_with_dependencies(type_name)


def qos_profiles_yaml(profiles: list[dict]) -> str:
    """``offered_qos_profiles`` as rosbag2 (Jazzy) writes it: a YAML list, policies by name (``reliable``, ``keep_last`` ...)."""
    return yaml.safe_dump(profiles, sort_keys=False).strip() if profiles else ""


# ------------------------------------------------------------------ the file
class _TerminatedFile:
    """The stream the MCAP writer writes to: every write is followed on disk, in the same system call, by
    :data:`PROVISIONAL_END`, which the next write overwrites; so the file is a complete MCAP between writes.

    ``finishing()`` stops it before the writer writes its own end (summary and footer).
    """

    def __init__(self, path: pathlib.Path, overwrite: bool) -> None:
        self.path = path
        try:
            self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | (os.O_TRUNC if overwrite else os.O_EXCL), 0o644)
        except FileExistsError:
            raise RecordingError(f"{path} exists: expected a new file (choose another path or delete it; "
                                 "the recorder's parameter overwrite:=true replaces it)") from None
        except OSError as err:
            raise RecordingError(f"{path}: cannot create it ({err.strerror})") from None
        self._end = 0
        self._terminated = True

    def _write_at(self, data: bytes, offset: int) -> None:
        view = memoryview(data)
        while view:
            try:
                written = os.pwrite(self._fd, view, offset)
            except OSError as err:
                self._restore_end()
                raise RecordingError(f"{self.path}: cannot write it ({err.strerror})") from None
            view, offset = view[written:], offset + written

    def _restore_end(self) -> None:
        """After a failed write (a full disk): the provisional end again where it was, over what part of the
        write reached the disk, so that the file holds every chunk before. It needs no new space."""
        try:
            os.pwrite(self._fd, PROVISIONAL_END, self._end)
            os.ftruncate(self._fd, self._end + len(PROVISIONAL_END))
        except OSError:
            pass  # the write's own error is what is reported

    def write(self, data: bytes) -> int:
        self._write_at(bytes(data) + PROVISIONAL_END if self._terminated else bytes(data), self._end)
        self._end += len(data)
        return len(data)

    def tell(self) -> int:
        return self._end

    def flush(self) -> None:
        """Nothing to do: every write went to the file at once (os.pwrite, no buffer)."""

    def finishing(self) -> None:
        self._terminated = False

    def abandon(self) -> None:
        """Close the file as it is (after a failed write: complete up to the last chunk written)."""
        os.close(self._fd)

    def close(self) -> None:
        try:
            os.ftruncate(self._fd, self._end)  # a provisional end beyond the real one
            os.fsync(self._fd)
        except OSError as err:
            raise RecordingError(f"{self.path}: cannot write it ({err.strerror})") from None
        finally:
            os.close(self._fd)


@dataclasses.dataclass
class ChannelInfo:
    """A topic as the recording describes it."""

    topic: str
    type_name: str  # pkg/msg/Type
    offered_qos_profiles: str  # YAML (qos_profiles_yaml)
    type_hash: str  # RIHS01_..., or "" if unknown


class McapRecording:
    """An MCAP file in ros2 bag's layout, written a chunk at a time (see the module's doc for what a crash loses).

    :class:`RecordingError` (one line naming the file) if it cannot be created or written.
    """

    def __init__(self, path: str | os.PathLike, chunk_size: int, flush_period: float, overwrite: bool = False,
                 clock=time.monotonic) -> None:  # fmt: skip
        from mcap.writer import CompressionType, Writer

        self.path = pathlib.Path(path)
        self.flush_period = flush_period
        self._clock = clock
        self._file = _TerminatedFile(self.path, overwrite)
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.NONE)
        self._writer.start(profile=PROFILE, library=LIBRARY)
        self._writer.add_metadata("rosbag2", {"ROS_DISTRO": ROS_DISTRO})
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._sequence: dict[int, int] = {}
        self._last_flush = clock()
        self.messages = 0
        self.closed = False

    def has_channel(self, topic: str) -> bool:
        return topic in self._channels

    def add_channel(self, info: ChannelInfo) -> None:
        """Describe topic ``info.topic`` (before its first message); :class:`LookupError` if its type's definition is missing."""
        schema = self._schemas.get(info.type_name)
        if schema is None:
            definition = message_definition(info.type_name)
            schema = self._schemas[info.type_name] = self._writer.register_schema(
                info.type_name, SCHEMA_ENCODING, definition.encode()
            )
        metadata = {"offered_qos_profiles": info.offered_qos_profiles, "topic_type_hash": info.type_hash}
        channel = self._channels[info.topic] = self._writer.register_channel(info.topic, MESSAGE_ENCODING, schema, metadata)
        self._sequence[channel] = 0

    def write(self, topic: str, data: bytes, log_time: int) -> None:
        """One CDR message of ``topic`` (added with :meth:`add_channel`), received at ``log_time`` [ns since the epoch]."""
        channel = self._channels[topic]
        self._sequence[channel] += 1
        self._writer.add_message(channel, log_time=log_time, data=data, publish_time=log_time, sequence=self._sequence[channel])
        self.messages += 1
        self.flush_if_due()

    def flush_if_due(self) -> None:
        """Write the chunk being filled if ``flush_period`` has passed since the last write of one."""
        now = self._clock()
        if now - self._last_flush >= self.flush_period:
            self._writer.flush()
            self._last_flush = now

    def abandon(self) -> None:
        """Stop after a failed write: the file keeps every chunk written before it, and no summary."""
        if not self.closed:
            self.closed = True
            self._file.abandon()

    def close(self) -> None:
        """Write the last chunk and the summary (statistics, indexes); the file is then complete."""
        if self.closed:
            return
        self.closed = True
        self._writer.flush()  # the last messages first, with a provisional end: safe if the summary fails
        self._file.finishing()
        try:
            self._writer.finish()
        finally:
            self._file.close()
