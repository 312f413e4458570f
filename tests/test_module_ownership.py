"""Modules own their data: no module of the packages or tools reads, writes or imports another module's underscore names.

A name starting with one underscore is its module's own (PEP 8); another module
that reads it (``batch._cursor``, ``encoder._encode``, ``from x import _y``),
writes it (``sub._callback_type = ...``) or imports a private module
(``from rclpy._rclpy_pybind11 import ...``) depends on an internal that may
change without notice. Within a module, anything it defines itself (functions,
classes, its own attributes ``self._x``) is its own. Underscore names that are
public API of the standard library (``os._exit``, a namedtuple's ``_fields`` ...)
are allowed, and each other exception is listed with its reason.
"""

from __future__ import annotations

import ast
import pathlib

import pytest

pytestmark = pytest.mark.unit

ROOT = pathlib.Path(__file__).resolve().parents[1]
SOURCES = sorted([*ROOT.glob("src/*/*/**/*.py"), *ROOT.glob("tools/*.py")])
#: Underscore names that are documented public API of Python's standard library.
STANDARD_API = {"_exit", "_fields", "_replace", "_asdict", "_make", "_field_defaults"}
#: Reads of a library's internals with no public equivalent, each with its reason (keep this short).
ALLOWED = {
    # rclpy (Jazzy) has no public API for the parameter values given at start-up (-p, --params-file), which
    # the start-up refusals quote, nor for the set of declared names as a plain set.
    "src/cbharl_framework/cbharl_framework/ros/params.py": {"self._node._parameter_overrides"},
    "src/cbharl_framework/cbharl_framework/ros/run.py": {
        "node._parameters", "node._parameter_overrides",
        # rcl's errors for bad --ros-args are raised as this class, which rclpy exports nowhere else.
        "import rclpy._rclpy_pybind11",
        # rclpy 7.1.6's EventsExecutor cannot call a callback that takes (message, info); a subscription's kind of
        # callback is fixed at creation, so drop_message_info changes it, read and write, for that executor.
        "sub._callback_type",
    },
    # The fuzzer quotes rcl's errors for bad --ros-args, as run.py refuses them.
    "tools/fuzz_commands.py": {"import rclpy._rclpy_pybind11"},
}


def own_names(tree: ast.AST) -> set[str]:
    """The underscore names a module defines: functions, classes, assignments, its attributes, arguments.

    An attribute is the module's own where it assigns it on ``self`` or ``cls`` (its classes' attributes);
    an assignment to another object's underscore attribute is a write of someone else's internal.
    """
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            names.add(node.id)
        elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store):
            if isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"):
                names.add(node.attr)
        elif isinstance(node, ast.arg):
            names.add(node.arg)
    return {n for n in names if n.startswith("_")}


def _private(module: str | None) -> bool:
    """Whether a dotted module path goes through a private module (``rclpy._rclpy_pybind11``)."""
    return any(part.startswith("_") and not part.startswith("__") for part in (module or "").split("."))


def foreign_reads(path: pathlib.Path) -> list[str]:
    tree = ast.parse(path.read_text(), str(path))
    mine = own_names(tree)
    allowed = ALLOWED.get(str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else "", ())
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if _private(node.module) and f"import {node.module}" not in allowed:
                found.append(f"{node.lineno}: from {node.module} import ...")
            found += [f"{node.lineno}: from {node.module} import {a.name}" for a in node.names
                      if a.name.startswith("_") and not a.name.startswith("__")]  # fmt: skip
        elif isinstance(node, ast.Import):
            found += [f"{node.lineno}: import {a.name}" for a in node.names
                      if _private(a.name) and f"import {a.name}" not in allowed]  # fmt: skip
        elif isinstance(node, ast.Attribute):
            name = node.attr
            if not name.startswith("_") or name.startswith("__") or name in mine or name in STANDARD_API:
                continue
            if ast.unparse(node) not in allowed:
                found.append(f"{node.lineno}: {ast.unparse(node)}")
    return found


def test_the_scan_finds_reads_writes_and_imports_of_another_modules_internals(tmp_path):
    sample = tmp_path / "sample.py"
    sample.write_text("from m import _hidden\nfrom rclpy._impl import Thing\nimport os._private\n\n"
                      "class A:\n    def __init__(self):\n        self._own = 1\n\n"
                      "def f(batch, a, sub):\n    sub._kind = 2\n    return batch._cursor, a._own, os._exit\n")  # fmt: skip
    assert foreign_reads(sample) == [
        "1: from m import _hidden", "2: from rclpy._impl import ...", "3: import os._private", "10: sub._kind",
        "11: batch._cursor",
    ]  # fmt: skip


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_module_reads_another_modules_underscore_names(path):
    assert not foreign_reads(path), f"{path.relative_to(ROOT)} reads other modules' internals: {foreign_reads(path)}"
