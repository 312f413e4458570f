"""Reading input files a user hands the project (case files, states, checkpoints, params and sweep files): bounded.

A hostile or mistaken input must not hang or exhaust the reader. :func:`read_input`
reads only a regular file (a FIFO or a device would block or never end) of at most
``max_bytes``. :func:`parse_yaml` (text or bytes, e.g. a command-line value) and
:func:`read_yaml` (a file) are the one way the project reads YAML it is handed, and
the bounds are theirs, whoever calls: libyaml's parser (PyYAML's ``CParser``, linear in
the text) hands its events to a builder here that makes the values itself and refuses,
at the first event past a bound of :class:`YamlBounds`, more than ``nodes`` values in
all, ``items`` in one sequence or mapping, or ``depth`` levels of nesting; aliases
(``*name``: ten levels of nested aliases in 830 bytes expand to gigabytes), merge keys
(``<<``), a key given twice and tags other than YAML's own are refused too. So what a
document costs is bounded by what it may build (``tools/bench_inputs.py`` measures a
file at each bound), not by its bytes alone: a flat list of 6 MiB took 2 GB and two
minutes with PyYAML's own loader before its error.

Two schemas: :data:`YAML_1_1` (PyYAML's safe loader's reading: rcl's params files and
the other inputs) and :data:`YAML_1_2` (the 1.2 core schema, for case files: ``1e308``
is a number and ``1:20`` a string, where YAML 1.1 reads a string and a base-60 integer).
Every error is a :class:`YamlError` (an :class:`InputFileError`), one line naming the
file, the line and column, and what is wrong. Read with ``lines=True``, mappings and
sequences keep the lines of their entries, so that a checker can name the line of a
field (:func:`line_of`).

Pure Python + PyYAML.
"""

from __future__ import annotations

import dataclasses
import os
import re
import stat
from typing import Any

import yaml

MAX_INPUT_BYTES = 64 * 2**20  # the shipped case file is 20 kB, a checkpoint about 1 MB
YAML_1_1, YAML_1_2 = "1.1", "1.2"


@dataclasses.dataclass(frozen=True)
class YamlBounds:
    """What one YAML document may build. The shipped case file holds 1,600 values, 34 cases and 4 levels;
    the bounds leave room for case bases of 40,000 cases (45 values each) and refuse the rest early."""

    nodes: int = 2_000_000  # values in all (every scalar, sequence and mapping)
    items: int = 100_000  # items of one sequence, or entries of one mapping
    depth: int = 64  # levels of nesting


BOUNDS = YamlBounds()


class InputFileError(ValueError):
    """An input file that cannot be read; the message (one line) names it and says why."""


class YamlError(InputFileError):
    """A YAML text that is not valid or goes past a bound. ``problem``, ``line`` and ``column`` (from 1, 0 if
    unknown) and ``context`` (e.g. ``while parsing a flow sequence``, at ``context_line``) let a reader word
    its own message; ``kind``: ``syntax`` (it does not parse), ``content`` (it parses into something refused: an
    alias, a key given twice, a tag) or ``bound`` (it goes past a bound of :class:`YamlBounds`)."""

    def __init__(self, name: str, problem: str, line: int = 0, column: int = 0, context: str = "", context_line: int = 0,
                 kind: str = "syntax") -> None:  # fmt: skip
        self.name, self.problem, self.line, self.column = name, problem, line, column
        self.context, self.context_line, self.kind = context, context_line, kind
        at = f" at line {line}, column {column}" if line else ""
        super().__init__(f"{name}: {'too large' if kind == 'bound' else 'not valid YAML'}{at}: {problem}")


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


class LinedDict(dict):
    """A YAML mapping that remembers its line (``line``) and the line of each key (``lines``), from 1."""

    def __init__(self, line: int) -> None:
        super().__init__()
        self.line, self.lines = line, {}


class LinedList(list):
    """A YAML sequence that remembers its line (``line``) and the line of each item (``lines``), from 1."""

    def __init__(self, line: int) -> None:
        super().__init__()
        self.line, self.lines = line, []


def line_of(doc: Any, field: str) -> int:
    """The line of ``field`` (keys joined by ``.``, indices in brackets: ``a.b[2]``) inside ``doc``, a document read
    with ``lines=True``, followed as deep as the document holds it (the line of the deepest part found)."""
    line = getattr(doc, "line", 0)
    for part in re.findall(r"[^.\[\]]+|\[\d+\]", field):
        if isinstance(doc, LinedDict) and part in doc:
            line, doc = doc.lines[part], doc[part]
        elif isinstance(doc, LinedList) and part.startswith("[") and int(part[1:-1]) < len(doc):
            line, doc = doc.lines[int(part[1:-1])], doc[int(part[1:-1])]
        else:
            break
    return line


# ------------------------------------------------------------------ scalars
_TAG = "tag:yaml.org,2002:"
_SEQ, _MAP, _MERGE, _INT, _FLOAT = (_TAG + kind for kind in ("seq", "map", "merge", "int", "float"))


class _Core12Resolver(yaml.resolver.BaseResolver):
    """YAML 1.2's core schema: ints in decimal, 0o and 0x; floats with or without a point; true/false; null."""


for _tag, _pattern, _first in (
    ("bool", r"(?:true|True|TRUE|false|False|FALSE)\Z", "tTfF"),
    ("int", r"[-+]?[0-9]+\Z|0o[0-7]+\Z|0x[0-9a-fA-F]+\Z", "-+0123456789"),
    ("float", r"[-+]?(\.[0-9]+|[0-9]+(\.[0-9]*)?)([eE][-+]?[0-9]+)?\Z|[-+]?\.(inf|Inf|INF)\Z|\.(nan|NaN|NAN)\Z",
     "-+0123456789."),
    ("null", r"~\Z|null\Z|Null\Z|NULL\Z|\Z", ["~", "n", "N", ""]),
):
    _Core12Resolver.add_implicit_resolver(_TAG + _tag, re.compile(_pattern), list(_first))


def _int12(text: str) -> int:
    if text.startswith(("0o", "0x")):
        return int(text[2:], 8 if text[1] == "o" else 16)
    return int(text, 10)


def _float12(text: str) -> float:
    return float(text.replace(".", "", 1) if text.lstrip("-+").lower() in (".inf", ".nan") else text)  # -.inf -> -inf


_CORE12 = {_TAG + "str": str, _TAG + "int": _int12, _TAG + "float": _float12, _TAG + "null": lambda _: None,
           _TAG + "bool": lambda text: text.lower() == "true"}  # fmt: skip
_SAFE11 = yaml.constructor.SafeConstructor()
_SCALARS11 = {_TAG + kind for kind in ("str", "int", "float", "bool", "null", "binary", "timestamp")}


_PLAIN_INT = re.compile(r"-?(0|[1-9][0-9]*)\Z")  # read alike by YAML 1.1 and Python: no _, no base 8 or 60
_PLAIN_FLOAT = re.compile(r"-?[0-9]+\.[0-9]*([eE][-+][0-9]+)?\Z")


def _scalar_1_1(tag: str, event) -> Any:
    # The common numbers directly (PyYAML's constructors are half the time of a list of numbers); the rest by PyYAML.
    if tag == _FLOAT and _PLAIN_FLOAT.match(event.value):
        return float(event.value)
    if tag == _INT and _PLAIN_INT.match(event.value):
        return int(event.value)
    if tag not in _SCALARS11:
        raise ValueError(f"the tag {tag} is not allowed here (YAML's own scalars: str, int, float, bool, null, binary, timestamp)")
    construct = yaml.constructor.SafeConstructor.yaml_constructors[tag]
    return construct(_SAFE11, yaml.ScalarNode(tag, event.value, event.start_mark, event.end_mark, event.style))


def _scalar_1_2(tag: str, event) -> Any:
    construct = _CORE12.get(tag)
    if construct is None:
        raise ValueError(f"the tag {tag} is not allowed here (YAML 1.2's core schema: str, int, float, bool, null)")
    return construct(event.value)


_SCHEMAS = {YAML_1_1: (yaml.resolver.Resolver(), _scalar_1_1), YAML_1_2: (_Core12Resolver(), _scalar_1_2)}


# ------------------------------------------------------------------ the builder
class _Frame:
    """A sequence or mapping being built: its value, the key waiting for its value (mappings), its mark."""

    __slots__ = ("value", "is_map", "key", "has_key", "mark")

    def __init__(self, value, is_map: bool, mark) -> None:
        self.value, self.is_map, self.key, self.has_key, self.mark = value, is_map, None, False, mark


def _parser(data: bytes):
    if getattr(yaml, "__with_libyaml__", False):
        from yaml.cyaml import CParser  # libyaml's parser, as PyYAML exports it

        return CParser(data)

    class _Parser(yaml.reader.Reader, yaml.scanner.Scanner, yaml.parser.Parser):
        def __init__(self, stream) -> None:
            yaml.reader.Reader.__init__(self, stream)
            yaml.scanner.Scanner.__init__(self)
            yaml.parser.Parser.__init__(self)

    return _Parser(data)


def short_repr(value: Any) -> str:
    """``repr(value)`` cut at 60 characters, to quote a value of an input in an error message."""
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _build(parser, name: str, bounds: YamlBounds, schema: str, lines: bool, first_document: bool) -> Any:
    resolver, scalar = _SCHEMAS[schema]
    nodes = 0
    stack: list[_Frame] = []
    root = None

    def fail(problem: str, mark, kind: str = "content"):
        raise YamlError(name, problem, mark.line + 1, mark.column + 1, kind=kind)

    def add(value, mark) -> None:
        nonlocal root
        if not stack:
            root = value
            return
        frame = stack[-1]
        if not frame.is_map:
            if len(frame.value) >= bounds.items:
                fail(f"a sequence of more than {bounds.items:,} items, the most one may hold", mark, "bound")
            frame.value.append(value)
            if lines:
                frame.value.lines.append(mark.line + 1)
        elif not frame.has_key:
            try:
                duplicate = value in frame.value
            except TypeError:
                fail(f"unusable key {short_repr(value)} (a key must be a scalar)", mark)
            if duplicate:
                raise YamlError(name, f"key {short_repr(value)} is given twice", mark.line + 1, mark.column + 1,
                                "while reading a mapping", frame.mark.line + 1, "content")  # fmt: skip
            if len(frame.value) >= bounds.items:
                fail(f"a mapping of more than {bounds.items:,} entries, the most one may hold", mark, "bound")
            frame.key, frame.has_key = value, True
            if lines:
                frame.value.lines[value] = mark.line + 1
        else:
            frame.value[frame.key] = value
            frame.key, frame.has_key = None, False

    while True:
        event = parser.get_event()
        kind = type(event)
        if kind is yaml.ScalarEvent or kind is yaml.SequenceStartEvent or kind is yaml.MappingStartEvent:
            nodes += 1
            if nodes > bounds.nodes:
                fail(f"more than {bounds.nodes:,} values, the most a document may hold", event.start_mark, "bound")
        if kind is yaml.ScalarEvent:
            tag = event.tag if event.tag not in (None, "!") else resolver.resolve(yaml.ScalarNode, event.value, event.implicit)
            if tag == _MERGE:
                fail("a merge key << is not allowed here (write the keys out)", event.start_mark)
            try:
                value = scalar(tag, event)
            except (ValueError, yaml.YAMLError) as err:  # a tag of no schema, an integer of more than 4300 digits
                fail(" ".join(str(getattr(err, "problem", None) or err).split())[:200], event.start_mark)
            add(value, event.start_mark)
        elif kind is yaml.SequenceStartEvent or kind is yaml.MappingStartEvent:
            is_map = kind is yaml.MappingStartEvent
            if event.tag not in (None, "!", _MAP if is_map else _SEQ):
                fail(f"the tag {event.tag} is not allowed here", event.start_mark)
            if len(stack) >= bounds.depth:
                fail(f"nested more than {bounds.depth} levels deep, the most an input may be", event.start_mark, "bound")
            line = event.start_mark.line + 1
            value = (LinedDict(line) if is_map else LinedList(line)) if lines else ({} if is_map else [])
            stack.append(_Frame(value, is_map, event.start_mark))
        elif kind is yaml.SequenceEndEvent or kind is yaml.MappingEndEvent:
            frame = stack.pop()
            add(frame.value, frame.mark)
        elif kind is yaml.AliasEvent:
            fail(f"alias *{event.anchor} is not allowed here (write the value out)", event.start_mark, "syntax")
        elif kind is yaml.DocumentEndEvent:
            if first_document:
                return root
            following = parser.get_event()
            if type(following) is not yaml.StreamEndEvent:
                fail("a second document; expected one", following.start_mark, "syntax")
            return root
        elif kind is yaml.StreamEndEvent:
            return None  # no document


def parse_yaml(text: str | bytes, name: str, *, schema: str = YAML_1_1, lines: bool = False, first_document: bool = False,
               bounds: YamlBounds = BOUNDS) -> Any:  # fmt: skip
    """The YAML document ``text`` (from ``name``), within ``bounds``; :class:`YamlError` if it is not YAML or too large.

    ``schema``: :data:`YAML_1_1` or :data:`YAML_1_2`; ``lines``: mappings and sequences as :class:`LinedDict` and
    :class:`LinedList`; ``first_document``: the first of several (``---``) documents, the rest not read.
    """
    data = text.encode("utf-8") if isinstance(text, str) else text
    try:
        return _build(_parser(data), name, bounds, schema, lines, first_document)
    except yaml.MarkedYAMLError as err:
        mark = err.problem_mark or err.context_mark
        line, column = (mark.line + 1, mark.column + 1) if mark else (0, 0)
        problem = " ".join(str(err.problem or err.context or err).split())[:200]
        if "maximum nesting depth" in problem:  # libyaml's own bound (1000), met while it looks ahead for a key
            raise YamlError(name, f"nested more than {bounds.depth} levels deep, the most an input may be", line, column,
                            kind="bound") from None  # fmt: skip
        context = " ".join(str(err.context).split())[:100] if err.context and err.problem else ""
        raise YamlError(name, problem, line, column, context, err.context_mark.line + 1 if context and err.context_mark else 0) from None
    except yaml.reader.ReaderError as err:  # a character YAML does not allow (a NUL, a control character)
        what = f"#x{err.character:04x}" if isinstance(err.character, int) else repr(err.character)
        raise YamlError(name, f"the character {what} at byte {err.position} is not allowed in YAML ({err.reason})") from None
    except yaml.YAMLError as err:
        raise YamlError(name, " ".join(str(err).split())[:200]) from None


def read_yaml(path: str | os.PathLike, name: str | None = None, max_bytes: int = MAX_INPUT_BYTES, **options) -> Any:
    """The YAML document in the regular file ``path`` (:func:`read_input`, :func:`parse_yaml` with ``options``);
    ``name``: the file's name in errors of its text."""
    name = os.fspath(path) if name is None else name
    data = read_input(path, max_bytes)
    try:
        data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise InputFileError(f"{name}: not UTF-8 text (byte {err.start})") from None
    return parse_yaml(data, name, **options)
