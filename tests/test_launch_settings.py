"""The launcher's options are the fields of LaunchSettings (node settings taken as declared), and run.json records the values in force.

* The parser has exactly one option per field, with the field's default and range; an
  option that sets a node's setting has that setting's default and range (a default
  re-declared in the launcher cannot come back); a bad value stops it with one line.
* A short run with a ``--sim-params`` file, a ``--learner-params`` file for one
  learner and a seed of its own: ``run.json`` holds what the nodes ran with.
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys

import pytest

from cbharl_agents.agent import LearnerNodeSettings
from cbharl_agents.learner import LearnerConfig
from cbharl_bringup import settings as launch_settings
from cbharl_bringup.ros.launch import Launcher
from cbharl_cbr.retrieval import RetrievalNodeSettings
from cbharl_sim.config import SimConfig, SimulatorSettings
from cbharl_framework.settings import describe, option_name

pytestmark = pytest.mark.graph

# Launcher option -> the node settings it sets (every one of them must declare it alike).
NODE_OPTIONS = {
    "algorithm": [LearnerNodeSettings],
    "mode": [SimulatorSettings, LearnerNodeSettings],
    "rate_hz": [SimulatorSettings],
    "markers_hz": [SimulatorSettings],
    "seed": [SimulatorSettings, LearnerNodeSettings],
    "session": [SimulatorSettings, LearnerNodeSettings],
    "checkpoint_every": [LearnerNodeSettings],
    "case_file": [RetrievalNodeSettings],
}
UNSET_BY_RULE = {"markers_hz", "checkpoint_every"}  # unset: the launcher's rule (mode, --respawn) picks the node's value


def spec_of(cls: type, name: str):
    return next(spec for spec in describe(cls) if spec.name == name)


def test_the_parser_has_exactly_the_settings_fields_as_options():
    parser = launch_settings.parser()
    actions = {action.dest: action for action in parser._actions if action.dest != "help"}
    specs = {spec.name: spec for spec in describe(launch_settings.LaunchSettings)}
    assert set(actions) == set(specs)
    for name, spec in specs.items():
        action = actions[name]
        assert action.option_strings == [option_name(spec)], name
        assert action.default == (list(spec.default) if spec.type is tuple else spec.default), name
    assert launch_settings.parse_args([]) == launch_settings.LaunchSettings()


@pytest.mark.parametrize("name", sorted(NODE_OPTIONS))
def test_an_option_that_sets_a_node_setting_has_its_default_and_range(name):
    ours = spec_of(launch_settings.LaunchSettings, name)
    for cls in NODE_OPTIONS[name]:
        theirs = spec_of(cls, name)
        assert (ours.type, ours.low, ours.high) == (theirs.type, theirs.low, theirs.high), cls.__name__
        assert set(ours.choices or ()) == set(theirs.choices or ()), cls.__name__
        assert ours.default == (None if name in UNSET_BY_RULE else theirs.default), cls.__name__


def test_unset_options_stand_for_the_node_defaults_or_the_documented_rule(tmp_path):
    lockstep = launch_settings.resolved(launch_settings.parse_args(["--out", str(tmp_path)]))
    assert lockstep.markers_hz == 0.0 and lockstep.checkpoint_every == LearnerNodeSettings().checkpoint_every
    realtime = launch_settings.resolved(launch_settings.parse_args(["--mode", "realtime", "--respawn"]))
    assert realtime.markers_hz == SimulatorSettings().markers_hz and realtime.checkpoint_every == launch_settings.RESPAWN_CHECKPOINT_EVERY
    assert realtime.out.endswith("results/cbhaql-seed0")
    # The launcher sets only what its options say: no simulator setting of its own (republish_period was one).
    params = Launcher(lockstep).specs()[0].params
    assert set(params) == {"executor", "mode", "seed", "session", "max_trials", "rate_hz", "markers_hz"}
    composed = Launcher(launch_settings.resolved(launch_settings.parse_args(["--compose", "--out", str(tmp_path)]))).specs()[0].params
    assert set(composed) - set(params) == {"start_paused"} and composed["start_paused"] is True


@pytest.mark.parametrize(
    "args, expected",
    [
        (["--seed", "-1"], "argument --seed: -1 is not allowed: expected an integer >= 0 and <= 9223372036854775807"),
        (["--trials", "0"], "argument --trials: 0 is not allowed: expected an integer >= 1 and <= 10000000"),
        (["--rate-hz", "nan"], "argument --rate-hz: nan is not allowed: expected a number >= 0.1 and <= 1000"),
        (["--mode", "fast"], "argument --mode: fast is not allowed: expected one of 'realtime', 'lockstep'"),
        (["--checkpoint-every", "1.5"], "argument --checkpoint-every: 1.5 is not allowed: expected an integer >= 0"),
        (["--compose", "--respawn"], "--compose runs every node in one process, so none can be respawned alone"),
    ],
)
def test_a_bad_value_stops_the_launcher_with_one_line(capsys, args, expected):
    with pytest.raises(SystemExit) as stop:
        launch_settings.parse_args(args)
    err = capsys.readouterr().err
    assert stop.value.code == 2 and len(err.splitlines()) == 1 and err.startswith(f"cbharl-launch: {expected}"), err


def test_run_json_records_the_values_the_nodes_ran_with(tmp_path):
    sim_params = tmp_path / "sim.yaml"
    sim_params.write_text("/**:\n  ros__parameters:\n    time_limit: 30.0\n    command_timeout: 2.0\n")
    learner_params = tmp_path / "learner.yaml"
    learner_params.write_text("/**/attacker2/learner:\n  ros__parameters:\n    alpha: 0.5\n")
    out = tmp_path / "out"
    argv = [sys.executable, "-m", "cbharl_bringup.ros.launch", "--algorithm", "q", "--trials", "2", "--seed", "7", "--quiet",
            "--namespace", f"settings{os.getpid()}", "--out", str(out), "--sim-params", str(sim_params),
            "--learner-params", str(learner_params)]  # fmt: skip
    result = subprocess.run(argv, capture_output=True, text=True, timeout=240)
    assert result.returncode == 0, result.stdout + result.stderr
    report = json.loads((out / "run.json").read_text())
    config = report["config"]
    assert set(config["source"].values()) == {"node"}, config["source"]
    assert config["simulator"] == dataclasses.asdict(dataclasses.replace(SimConfig(), time_limit=30.0))
    assert config["simulator_settings"] == dataclasses.asdict(SimulatorSettings(
        seed=7, command_timeout=2.0, max_trials=2, markers_hz=0.0))  # fmt: skip
    assert config["learner_settings"]["seed"] == 7 and config["learner_settings"]["algorithm"] == "q"
    assert config["learner"] == dataclasses.asdict(LearnerConfig())  # attacker1's: the file is for attacker2
    assert report["nodes"]["learner_attacker2"]["parameters"]["alpha"] == 0.5
    assert report["nodes"]["learner_attacker2"]["parameters"]["seed"] == 7
    assert config["retrieval"] is None and report["seed"] == 7
    assert report["launch"] == dataclasses.asdict(launch_settings.LaunchSettings(
        algorithm="q", trials=2, seed=7, quiet=True, no_progress=True, namespace=f"settings{os.getpid()}", out=str(out),
        sim_params=(str(sim_params),), learner_params=(str(learner_params),), markers_hz=0.0, checkpoint_every=0,
    )) | {"sim_params": [str(sim_params)], "learner_params": [str(learner_params)], "retrieval_params": []}  # fmt: skip


def test_the_experiment_cli_makes_its_options_with_the_same_machinery(capsys):
    from cbharl_agents.experiment import ExperimentConfig
    from cbharl_agents.experiment_cli import _parser

    parser = _parser()
    actions = {action.dest: action for action in parser._actions}
    for spec in describe(ExperimentConfig):
        assert actions[spec.name].option_strings == [option_name(spec)] and actions[spec.name].default is None  # the preset's
    with pytest.raises(SystemExit):
        parser.parse_args(["--alternative", "sideways"])
    assert "argument --alternative: sideways is not allowed: expected one of 'one-sided', 'two-sided'" in capsys.readouterr().err
