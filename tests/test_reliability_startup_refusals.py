"""Start-up refusals: a bad start-up input (parameter, params file, command line, environment, output folder) stops
a node or the launcher with one line naming it (exit 2), never a traceback; a params file no section of which applies
to a node is said."""

from __future__ import annotations

import contextlib
import os
import re
import subprocess
import sys

import pytest
from conftest import other_domain, wait_for_line
from rosprobe import LEARNER, RETRIEVAL, node_argv, program_lines, simulator_argv

from cbharl_sim.ros.simulator_node import SIM_TIME_REFUSAL

pytestmark = [pytest.mark.graph, pytest.mark.timeout(300)]


def one_line(result: subprocess.CompletedProcess) -> str:
    """The one line a program that refused to start printed (and nothing else: no traceback)."""
    lines = program_lines(result.stdout + result.stderr)
    assert len(lines) == 1, lines
    return lines[0]


@contextlib.contextmanager
def read_only_folder(where):
    """A read-only tmpfs on ``where`` (root writes through permissions; a read-only mount refuses root too)."""
    where.mkdir(parents=True, exist_ok=True)
    subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=1m", "tmpfs", str(where)], check=True)
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], check=True)


LAUNCHER = [sys.executable, "-m", "cbharl_bringup.ros.launch", "--algorithm", "q", "--trials", "2", "--quiet"]
NODES = {"simulator": simulator_argv(), "retrieval": node_argv(RETRIEVAL), "learner": node_argv(LEARNER, "algorithm:=q")}


def test_use_sim_time_on_the_simulator_is_refused_at_start_with_one_line(tmp_path):
    params = tmp_path / "sim.yaml"
    params.write_text("/**:\n  ros__parameters:\n    use_sim_time: true\n")
    for argv in (simulator_argv("use_sim_time:=true"), [*simulator_argv(), "--params-file", str(params)]):
        result = subprocess.run(argv, capture_output=True, text=True, timeout=60)
        assert result.returncode == 2 and one_line(result) == f"simulator: {SIM_TIME_REFUSAL}"


def test_a_bad_start_up_input_stops_a_node_with_one_line(tmp_path):
    malformed = tmp_path / "malformed.yaml"
    malformed.write_text("a: [\n")
    deep, long_int, scalar, sequence = (tmp_path / f"{name}.yaml" for name in ("deep", "long_int", "scalar", "sequence"))
    deep.write_text("/**:\n  ros__parameters:\n    x: " + "[" * 100_000 + "]" * 100_000 + "\n")
    long_int.write_text("/**:\n  ros__parameters:\n    rate_hz: " + "1" * 5000 + "\n")
    scalar.write_text("42\n")
    sequence.write_text("- 1\n- 2\n")
    no_parameters = tmp_path / "no_parameters.yaml"
    no_parameters.write_text("/simulator:\n  rate_hz: 5.0\n")
    cases = [
        # Probe of issue 12, round 4: a section without ros__parameters (rcl logged a line of its own first),
        # a wrongly typed value of a parameter rclpy declares itself.
        ([*simulator_argv(), "--params-file", str(no_parameters)],
         f"simulator: --params-file {no_parameters}: /simulator/rate_hz = 5.0 is not allowed: expected a mapping holding ros__parameters"),
        (simulator_argv("use_sim_time:=1"), "simulator: "),
        (simulator_argv("rate_hx:=5.0"), "simulator: rate_hx is not a parameter of /simulator (given at start-up, in -p or a "
                                         "params file); did you mean 'rate_hz'?"),
        ([*simulator_argv(), "--params-file", str(tmp_path / "missing.yaml")],
         f"simulator: --params-file {tmp_path / 'missing.yaml'}: cannot read it (No such file or directory)"),
        ([*simulator_argv(), "--params-file", str(malformed)],
         f"simulator: --params-file {malformed}: not valid YAML at line 2, column 1"),
        ([*simulator_argv(), "--params-file", str(tmp_path)], f"simulator: --params-file {tmp_path}: is a directory"),
        # Probe of issue 12, round 3: YAML that parses into nothing usable, or into no mapping of nodes.
        ([*simulator_argv(), "--params-file", str(deep)], f"simulator: --params-file {deep}: too large at line 3, column "),
        ([*simulator_argv(), "--params-file", str(long_int)], f"simulator: --params-file {long_int}: not valid YAML at line 3, column 14: Exceeds the limit"),
        ([*simulator_argv(), "--params-file", str(scalar)],
         f"simulator: --params-file {scalar}: the top level must be a mapping of node names to their ros__parameters, got a int"),
        ([*simulator_argv(), "--params-file", str(sequence)],
         f"simulator: --params-file {sequence}: the top level must be a mapping of node names to their ros__parameters, got a list"),
    ]  # fmt: skip
    for argv, expected in cases:
        result = subprocess.run(argv, capture_output=True, text=True, timeout=60)
        # (A node that starts before its undeclared parameter is found has logged its start-up line.)
        refusals = [line for line in (result.stdout + result.stderr).strip().splitlines() if not line.startswith("[INFO]")]
        assert result.returncode == 2 and len(refusals) == 1 and refusals[0].startswith(expected), (result.returncode, result.stderr)


def test_a_params_file_no_section_of_which_applies_to_the_node_is_said(spawn, tmp_path):
    """rcl ignores it without a word (a typo: /simulater); the node warns and runs (one file may serve several nodes)."""
    typo = tmp_path / "typo.yaml"
    typo.write_text("/simulater:\n  ros__parameters:\n    rate_hz: 5.0\n")
    sim = spawn(*simulator_argv(), "--params-file", str(typo))
    wait_for_line(sim, re.compile(rf"WARN.*--params-file {re.escape(str(typo))}: no section applies to node /simulator "
                                  r"\(sections: /simulater\); its values are not used here"), 120)  # fmt: skip
    assert sim.poll() is None


@pytest.mark.parametrize("kind", ["malformed_params", "unknown_parameter", "use_sim_time", "no_such_node"])
def test_a_params_file_a_node_refuses_stops_the_launcher_with_that_line(launch, tmp_path, kind):
    params = tmp_path / "extra.yaml"
    option, text, expected = {
        "malformed_params": ("--learner-params", "a: [\n", f"cbharl-launch: --learner-params {params}: not valid YAML"),
        # Both learners refuse it; whichever says so first is the one quoted.
        "unknown_parameter": ("--learner-params", "/**:\n  ros__parameters:\n    alpah: 0.5\n",
                              re.compile(r"cbharl-launch: learner: alpah is not a parameter of /attacker[12]/learner")),
        "use_sim_time": ("--sim-params", "/**:\n  ros__parameters:\n    use_sim_time: true\n", f"cbharl-launch: simulator: {SIM_TIME_REFUSAL}"),
        # rcl ignored a section for a node that does not exist without a word.
        "no_such_node": ("--learner-params", "/attacker3/learner:\n  ros__parameters:\n    alpha: 0.9\n",
                         f"cbharl-launch: --learner-params {params}: section /attacker3/learner applies to none of the nodes"),
    }[kind]  # fmt: skip
    params.write_text(text)
    run = launch(tmp_path / "out", "--algorithm", "q", "--trials", "5", "--quiet", option, str(params), dom=other_domain(16))
    assert run.wait() == 2
    lines = program_lines(run.output)
    matches = expected.match(lines[0]) if isinstance(expected, re.Pattern) else lines[0].startswith(expected)
    assert len(lines) == 1 and matches, run.output


def test_launcher_command_line_mistakes_are_one_line(tmp_path):
    cases = [
        (["--namespace", "1bad"], "cbharl-launch: --namespace '1bad' is not a ROS namespace"),
        (["--algorithm", "q", "--case-file", str(tmp_path / "x.yaml")], "cbharl-launch: --case-file is for the retrieval service"),
        (["--sim-params", str(tmp_path / "missing.yaml")], f"cbharl-launch: --sim-params {tmp_path / 'missing.yaml'}: cannot read it"),
        (["--out", "/proc/cannot/be/made"], "cbharl-launch: --out /proc/cannot/be/made: cannot create it"),
        (["--trials", "0"], "cbharl-launch: argument --trials: 0 is not allowed: expected an integer >= 1 and <= 10000000"),
    ]
    for args, expected in cases:
        result = subprocess.run([sys.executable, "-m", "cbharl_bringup.ros.launch", *args], capture_output=True, text=True, timeout=60)
        assert result.returncode == 2 and one_line(result).startswith(expected), (args, result.stderr)


@pytest.mark.parametrize("variable", ["domain_233", "domain_abc", "read_only_home"])
def test_the_launcher_and_every_node_check_the_environment_before_rclpy(tmp_path, variable):
    """Fast DDS's coloured port error and exit 1 (233), rcl tracebacks (abc, a HOME whose log folder cannot be made):
    now one line naming the variable, exit 2."""
    home = tmp_path / "home"
    with read_only_folder(home):
        env = dict(os.environ)
        env.pop("ROS_LOG_DIR", None), env.pop("ROS_HOME", None)
        if variable == "read_only_home":
            env["HOME"], expected = str(home), (f"ROS's log folder (from HOME): {home}/.ros/log cannot be made (Read-only file "
                                                "system); set ROS_LOG_DIR (or ROS_HOME) to a folder that can be written")  # fmt: skip
        else:
            value = variable.removeprefix("domain_")
            env["ROS_DOMAIN_ID"], expected = value, f"ROS_DOMAIN_ID = '{value}' is not allowed: expected an integer 0 to 232, or unset"
        for program, argv in {"cbharl-launch": [*LAUNCHER, "--out", str(tmp_path / "out")], **NODES}.items():
            result = subprocess.run(argv, capture_output=True, text=True, timeout=120, env=env)
            lines = (result.stdout + result.stderr).strip().splitlines()
            assert result.returncode == 2 and lines == [f"{program}: {expected}"], (program, result.returncode, lines)


def test_a_read_only_checkpoint_folder_is_refused_before_the_run_starts(tmp_path):
    """It was found only at a respawn, as 'no checkpoint was saved yet' (the save failures only in the learner's log)."""
    out = tmp_path / "out"
    with read_only_folder(out / "checkpoints"):
        result = subprocess.run([*LAUNCHER, "--respawn", "--out", str(out)], capture_output=True, text=True, timeout=120)
    lines = (result.stdout + result.stderr).strip().splitlines()
    assert result.returncode == 2 and lines == [f"cbharl-launch: --out: {out}/checkpoints cannot be written (Read-only file system)"], lines
