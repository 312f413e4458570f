"""``cbharl-experiment``: the paper's experiment in one command (see :mod:`cbharl_agents.experiment`).

    cbharl-experiment [--preset paper|small] [--name NAME] [--results-dir DIR]
                      [--sessions N] [--trials N] ... [--workers N] [--no-progress] [--no-cache]

Every setting of :class:`~cbharl_agents.experiment.ExperimentConfig` is an
option (its description and range are the option's help); a preset gives the
starting values, options override them. Writes ``DIR/experiment-NAME/`` (NAME
defaults to the preset) and prints the summary: Table 4 beside the paper's, the
t-test horizon, the paper's claims checked on the data, the wall time. The learning sessions
played are kept in ``DIR/session-cache`` and read back by any later run that would play them
the same (:mod:`cbharl_agents.session_cache`), unless ``--no-cache``.

Pure Python: no rclpy.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys

from cbharl_framework.settings import SettingError, add_options, build, describe


def _parser() -> argparse.ArgumentParser:
    from cbharl_agents.experiment import PRESETS, ExperimentConfig

    parser = argparse.ArgumentParser(
        prog="cbharl-experiment",
        description="Run the paper's experiment (Q-learning, HAQL, CB-HAQL; CBR and baselines), write its files and "
        "print Table 4 beside the paper's.",
    )
    parser.add_argument("--preset", choices=sorted(PRESETS), default="paper", help="starting configuration (default: paper)")
    parser.add_argument("--name", help="output name: results go to RESULTS_DIR/experiment-NAME (default: the preset)")
    parser.add_argument("--results-dir", default="results", help="where the experiment's directory goes (default: results)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    parser.add_argument("--no-cache", action="store_true", help="play every learning session, none read from "
                        "RESULTS_DIR/session-cache (where the played ones are kept: cbharl_agents.session_cache)")  # fmt: skip
    add_options(parser.add_argument_group("settings (override the preset)"), ExperimentConfig, unset=True, label="paper")
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    from cbharl_agents.experiment import PRESETS, ExperimentConfig, run_experiment
    from cbharl_agents.session_cache import session_cache

    values = dataclasses.asdict(PRESETS[args.preset])
    given = {spec.name: getattr(args, spec.name) for spec in describe(ExperimentConfig)}
    values.update({name: value for name, value in given.items() if value is not None})
    try:
        config = build(ExperimentConfig, values, "cbharl-experiment: ")
    except (SettingError, ValueError) as error:
        parser.error(str(error))
    result = run_experiment(config, name=args.name or args.preset, results_dir=args.results_dir, progress=not args.no_progress,
                            cache=session_cache(args.results_dir, not args.no_cache))  # fmt: skip
    print(result["summary"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
