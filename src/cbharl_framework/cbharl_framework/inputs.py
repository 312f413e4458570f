"""Reading input files a user hands the project (case files, states, checkpoints): bounded.

A hostile or mistaken input must not hang or exhaust the reader. :func:`read_input`
reads only a regular file (a FIFO or a device would block or never end) of at most
``max_bytes``; :class:`YamlLoader` is PyYAML's safe loader without aliases, so
what a YAML file holds is at most as large as the file (ten levels of nested
aliases in 830 bytes expand to gigabytes). Errors are :class:`InputFileError`, one
line naming the file. :func:`read_yaml` (a file) and :func:`parse_yaml` (text, e.g. a
command-line value) are the one way the project reads YAML it is handed.

Pure Python + PyYAML.
"""

from __future__ import annotations

import os
import stat
from typing import Any

import yaml

MAX_INPUT_BYTES = 64 * 2**20  # the shipped case file is 20 kB, a checkpoint about 1 MB


class InputFileError(ValueError):
    """An input file that cannot be read; the message (one line) names it and says why."""


def read_input(path: str | os.PathLike, max_bytes: int = MAX_INPUT_BYTES) -> bytes:
    """The bytes of the regular file ``path``, refused if it is something else or larger than ``max_bytes``."""
    name = os.fspath(path)
    try:
        # O_NONBLOCK: opening a FIFO must not wait for a writer; fstat then refuses it.
        fd = os.open(name, os.O_RDONLY | os.O_NONBLOCK)
    except OSError as err:
        raise InputFileError(f"{name}: cannot read it ({err.strerror or err})") from None
    mode = os.fstat(fd).st_mode
    if not stat.S_ISREG(mode):
        os.close(fd)
        kind = "a directory" if stat.S_ISDIR(mode) else "a FIFO" if stat.S_ISFIFO(mode) else "not a regular file"
        raise InputFileError(f"{name}: is {kind}; expected a regular file")
    os.set_blocking(fd, True)
    with os.fdopen(fd, "rb") as handle:
        try:
            data = handle.read(max_bytes + 1)
        except OSError as err:
            raise InputFileError(f"{name}: cannot read it ({err.strerror or err})") from None
    if len(data) > max_bytes:
        raise InputFileError(f"{name}: larger than {max_bytes // 2**20} MiB, the most an input file may hold")
    return data


class YamlLoader(yaml.SafeLoader):
    """Safe YAML that refuses aliases (``*name``, also in merge keys ``<<: *name``): no value is larger than its text."""

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise yaml.composer.ComposerError(
                None, None, f"alias *{event.anchor} is not allowed here (write the value out)", event.start_mark
            )
        return super().compose_node(parent, index)


def parse_yaml(text: str, name: str, loader: type[yaml.SafeLoader] = YamlLoader) -> Any:
    """The YAML document ``text`` (from ``name``) parsed by ``loader`` (a :class:`YamlLoader`); :class:`InputFileError` if it is not YAML."""
    try:
        return yaml.load(text, Loader=loader)  # noqa: S506 (a SafeLoader subclass)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = " ".join(str(getattr(err, "problem", None) or err).split())[:200]
        raise InputFileError(f"{name}: not valid YAML{at}: {problem}") from None
    except RecursionError:
        raise InputFileError(f"{name}: not valid YAML: nested too deeply") from None
    except ValueError as err:  # a value PyYAML cannot make, e.g. an integer of more than 4300 digits
        raise InputFileError(f"{name}: not valid YAML: {' '.join(str(err).split())[:200]}") from None


def read_yaml(path: str | os.PathLike, name: str | None = None, max_bytes: int = MAX_INPUT_BYTES) -> Any:
    """The YAML document in the regular file ``path`` (:func:`read_input`, :func:`parse_yaml`); ``name``: the file's name in errors of its text."""
    name = os.fspath(path) if name is None else name
    try:
        text = read_input(path, max_bytes).decode("utf-8")
    except UnicodeDecodeError as err:
        raise InputFileError(f"{name}: not UTF-8 text (byte {err.start})") from None
    return parse_yaml(text, name)
