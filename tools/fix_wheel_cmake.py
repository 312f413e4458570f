"""Point the ROS 2 wheels' exported CMake files at this interpreter's include dirs.

The ros-jazzy-* wheels were built in a manylinux image whose CPython lived in
/opt/python/cp311-cp311, and their exported targets (the
``*__rosidl_generator_pyExport.cmake`` files under ``<venv>/share/*/cmake/``) still
name its include directories. CMake refuses imported targets whose include
directories do not exist, so building any interface package fails until they are
rewritten to the Python and numpy headers of the venv this script runs in.

Idempotent (a second run changes nothing), touches only files inside the venv,
and fails naming the file if any build-machine path is left afterwards.

Usage: <venv>/bin/python tools/fix_wheel_cmake.py
"""

from __future__ import annotations

import pathlib
import sys
import sysconfig

BUILD_PREFIX = "/opt/python/cp311-cp311"


def replacements() -> dict[str, str]:
    """Build-machine include dir -> the same dir for this interpreter."""
    import numpy  # the venv's numpy: its headers are the ones the extensions compile against

    python_include = pathlib.Path(sysconfig.get_paths()["include"])
    if not (python_include / "Python.h").is_file():
        raise SystemExit(
            f"fix_wheel_cmake: no Python.h in {python_include}; install the headers of "
            f"{sys.base_prefix} (for a Debian python3.11: apt-get install python3.11-dev)"
        )
    version = f"python{sys.version_info.major}.{sys.version_info.minor}"
    return {
        f"{BUILD_PREFIX}/include/{version}": str(python_include),
        f"{BUILD_PREFIX}/lib/{version}/site-packages/numpy/_core/include": numpy.get_include(),
    }


def cmake_files(prefix: pathlib.Path) -> list[pathlib.Path]:
    """The wheels' exported CMake files, all resolved inside ``prefix``."""
    files = []
    for path in sorted(prefix.glob("share/*/cmake/*.cmake")):
        real = path.resolve()
        if not real.is_relative_to(prefix):
            raise SystemExit(f"fix_wheel_cmake: {path} resolves to {real}, outside the venv {prefix}; not touching it")
        files.append(real)
    return files


def main() -> int:
    if sys.prefix == sys.base_prefix:
        raise SystemExit(f"fix_wheel_cmake: run me with a venv's python, not {sys.executable}")
    prefix = pathlib.Path(sys.prefix).resolve()
    subs = replacements()
    fixed = 0
    for path in cmake_files(prefix):
        text = path.read_text()
        if BUILD_PREFIX not in text:
            continue
        new = text
        for old, real in subs.items():
            new = new.replace(old, real)
        if BUILD_PREFIX in new:
            line = next(line for line in new.splitlines() if BUILD_PREFIX in line)
            raise SystemExit(f"fix_wheel_cmake: {path} names an unknown build-machine path:\n  {line.strip()}")
        path.write_text(new)
        fixed += 1
    print(f"fix_wheel_cmake: rewrote {fixed} CMake file(s) under {prefix}/share")
    return 0


if __name__ == "__main__":
    sys.exit(main())
