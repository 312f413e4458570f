"""The ROS environment every process of the project runs in: the one place for its defaults.

Two parts:

* :func:`apply_defaults` keeps DDS on this machine unless the user chose otherwise
  (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``). Every entry point calls it before
  ``rclpy.init()``; rcl reads the variable when the context is created.
* :func:`check_environment` refuses, in one line, an environment rcl or Fast DDS would stop on with a
  traceback or a coloured port error: a ``ROS_DOMAIN_ID`` that is not an integer 0 to
  :data:`MAX_DOMAIN_ID`, and a log folder (``ROS_LOG_DIR``, else ``ROS_HOME/log``, else
  ``~/.ros/log``) that cannot be written, e.g. under a read-only ``HOME``. The launcher and every
  node call it before ``rclpy.init()``.
* :func:`workspace_environ` returns the environment for a child process that must
  import rclpy and ``cbharl_msgs`` and find the workspace's ``share/``: the defaults
  plus what ``ros2_ws/install/local_setup.bash`` would set, computed by evaluating
  colcon's ``.dsv`` hook files (the shell-neutral form of the same hooks). The
  variables matter at process start: the dynamic loader reads ``LD_LIBRARY_PATH``
  once, and the interface's typesupport libraries are found through it, so a
  running process cannot fix its own environment; it can only start children right.

The venv's own libraries need nothing here: the ros-wheels-bootstrapper ``.pth``
re-executes every interpreter of the venv once with them on ``LD_LIBRARY_PATH``
and marks the environment as done, and children inherit both.

Run as a script, this module is the workspace wrapper (``tools/wsrun``)::

    python src/cbharl_framework/cbharl_framework/ros_env.py COMMAND [ARG...]

It runs COMMAND in :func:`workspace_environ`, with the workspace's executables on
``PATH``. Pure Python: no rclpy.
"""

from __future__ import annotations

import graphlib
import os
import pathlib
import sys
import tempfile
from typing import Mapping, MutableMapping

#: Defaults applied unless the variable is already set (to any value).
#: RMW_IMPLEMENTATION is not among them: rmw_fastrtps_cpp is Jazzy's default and
#: the only middleware in the venv.
DEFAULTS = {
    # Fast DDS otherwise discovers peers by multicast on every interface.
    "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
}


#: The largest ROS_DOMAIN_ID Fast DDS can open ports for on Linux (7400 + 250 * domain + offsets < 65536).
MAX_DOMAIN_ID = 232


class EnvironmentProblem(ValueError):
    """An environment the ROS processes cannot start in; the message (one line) names the variable, its value and what is allowed."""


def log_folder(environ: Mapping[str, str]) -> pathlib.Path:
    """The folder rcl's logging writes to: ``ROS_LOG_DIR``, else ``ROS_HOME/log``, else ``~/.ros/log`` (as rcl_logging)."""
    if environ.get("ROS_LOG_DIR"):
        return pathlib.Path(os.path.expanduser(environ["ROS_LOG_DIR"]))
    if environ.get("ROS_HOME"):
        return pathlib.Path(os.path.expanduser(environ["ROS_HOME"])) / "log"
    return pathlib.Path(environ.get("HOME") or os.path.expanduser("~")) / ".ros" / "log"


def check_environment(environ: Mapping[str, str]) -> None:
    """Raise :class:`EnvironmentProblem` for a ``ROS_DOMAIN_ID`` or a log folder that rcl would fail on.

    The log folder is made if it is missing (rcl would make it) and tried with :func:`unwritable`.
    """
    domain = environ.get("ROS_DOMAIN_ID", "")
    if domain.strip() and not (domain.strip().isdecimal() and int(domain) <= MAX_DOMAIN_ID):
        shown = repr(domain[:20] + ("..." if len(domain) > 20 else ""))
        raise EnvironmentProblem(f"ROS_DOMAIN_ID = {shown} is not allowed: expected an integer 0 to {MAX_DOMAIN_ID}, or unset")
    folder = log_folder(environ)
    source = "ROS_LOG_DIR" if environ.get("ROS_LOG_DIR") else "ROS_HOME" if environ.get("ROS_HOME") else "HOME"
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        problem = f"{folder} cannot be made ({err.strerror or err})"
    else:
        problem = unwritable(folder)
    if problem:
        raise EnvironmentProblem(f"ROS's log folder (from {source}): {problem}; set ROS_LOG_DIR (or ROS_HOME) to a "
                                 "folder that can be written")  # fmt: skip


def unwritable(folder: str | os.PathLike) -> str:
    """"" if a file can be made in ``folder``, else one phrase saying what stops it. Tried, not read from the
    permissions: root writes through them, and a read-only mount refuses root too."""
    try:
        with tempfile.TemporaryFile(dir=folder):
            return ""
    except OSError as err:
        return f"{folder} cannot be written ({err.strerror or err})"


class WorkspaceError(RuntimeError):
    """The workspace is missing or not built; the message says what to run."""


def apply_defaults(environ: MutableMapping[str, str]) -> MutableMapping[str, str]:
    """Set every :data:`DEFAULTS` variable that ``environ`` lacks; return ``environ``."""
    for name, value in DEFAULTS.items():
        environ.setdefault(name, value)
    return environ


def install_dir() -> pathlib.Path:
    """The colcon install directory of the workspace this module belongs to.

    Found from this file's location, so it works both from the source tree
    (``<repo>/src/...`` next to ``<repo>/ros2_ws/install``, the symlink install)
    and from a copy installed into ``install/cbharl_sim/lib/...``.
    """
    here = pathlib.Path(__file__).resolve()
    for parent in here.parents:
        for candidate in (parent, parent / "ros2_ws" / "install"):
            if (candidate / ".colcon_install_layout").is_file():
                return candidate
    raise WorkspaceError(f"no built colcon workspace found above {here}: run 'make setup' first")


def _package_prefixes(install: pathlib.Path) -> list[tuple[str, pathlib.Path]]:
    """(name, prefix) of every installed package, dependencies before dependents (as colcon sources them)."""
    layout = (install / ".colcon_install_layout").read_text().strip()
    if layout != "isolated":
        raise WorkspaceError(f"{install} has the '{layout}' layout; build without --merge-install")
    deps: dict[str, set[str]] = {}
    for marker in sorted(install.glob("*/share/colcon-core/packages/*")):
        text = marker.read_text().strip()
        deps[marker.name] = set(text.split(os.pathsep)) if text else set()
    order = graphlib.TopologicalSorter({name: deps[name] & deps.keys() for name in deps}).static_order()
    return [(name, install / name) for name in order]


def _prepend(environ: MutableMapping[str, str], name: str, value: str) -> None:
    parts = [p for p in environ.get(name, "").split(os.pathsep) if p]
    if value not in parts:
        environ[name] = os.pathsep.join([value, *parts])


def _apply_dsv(environ: MutableMapping[str, str], prefix: pathlib.Path, dsv: pathlib.Path) -> None:
    """Apply one colcon .dsv file: the commands colcon writes for ament_cmake and ament_python packages."""
    done: set[pathlib.Path] = set()
    for line in dsv.read_text().splitlines():
        if not line.strip():
            continue
        command, _, rest = line.partition(";")
        if command == "source":
            # A hook comes as one file per shell plus a .dsv twin; like colcon's own
            # setup scripts, use the twin (also when the line names a shell file).
            twin = (prefix / rest).with_suffix(".dsv")
            if not twin.is_file():
                raise WorkspaceError(f"{dsv}: '{rest}' is a shell-only hook; source install/local_setup.bash instead")
            if twin not in done:
                done.add(twin)
                _apply_dsv(environ, prefix, twin)
            continue
        name, _, values = rest.partition(";")
        if command in ("prepend-non-duplicate", "prepend-non-duplicate-if-exists"):
            # Reversed so that several values of one line keep their written order.
            for value in reversed(values.split(";")):
                path = prefix / value if value else prefix  # an absolute value stays as it is
                if command.endswith("-if-exists") and not path.exists():
                    continue
                _prepend(environ, name, str(path))
        else:
            raise WorkspaceError(f"{dsv}: unknown colcon environment command '{command}'")


def workspace_environ(environ: Mapping[str, str] | None = None) -> dict[str, str]:
    """A copy of ``environ`` (default: ``os.environ``) with the defaults and the workspace applied.

    Idempotent: applying it to its own result changes nothing. Raises
    :class:`WorkspaceError` if the workspace is not built.
    """
    env = apply_defaults(dict(os.environ if environ is None else environ))
    if sys.prefix != sys.base_prefix:  # in a venv: activate it, so `python` there is this one
        env["VIRTUAL_ENV"] = sys.prefix
        _prepend(env, "PATH", os.path.join(sys.prefix, "bin"))
    # The wheels' venv is an ament prefix too (its share/ament_index lists std_msgs, ...);
    # a system install is already on AMENT_PREFIX_PATH because the user sourced it.
    if (pathlib.Path(sys.prefix) / "share" / "ament_index").is_dir():
        _prepend(env, "AMENT_PREFIX_PATH", sys.prefix)
    install = install_dir()
    packages = _package_prefixes(install)
    if not packages:
        raise WorkspaceError(f"{install} holds no package: run 'make setup'")
    for name, prefix in packages:
        _apply_dsv(env, prefix, prefix / "share" / name / "package.dsv")
        # No `ros2 run` here: the package's executables (install/<pkg>/lib/<pkg>/) go on PATH.
        executables = prefix / "lib" / name
        if executables.is_dir():
            _prepend(env, "PATH", str(executables))
    return env


def missing(environ: Mapping[str, str]) -> list[str]:
    """Names of the variables of ``environ`` that lack something :func:`workspace_environ` adds."""
    wanted = workspace_environ(environ)
    return sorted(name for name, value in wanted.items() if environ.get(name) != value)


def main(argv: list[str]) -> int:
    if not argv or argv[0] in ("-h", "--help"):
        print("usage: ros_env.py COMMAND [ARG...]  (run COMMAND in the workspace environment)", file=sys.stderr)
        return 2
    try:
        env = workspace_environ()
    except WorkspaceError as error:
        print(f"ros_env: {error}", file=sys.stderr)
        return 1
    try:
        os.execvpe(argv[0], argv, env)
    except FileNotFoundError:
        print(f"ros_env: command not found: {argv[0]}", file=sys.stderr)
        return 127


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
