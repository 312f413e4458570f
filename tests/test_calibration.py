"""The simulator is frozen at its calibration (domain notes, "Reproduce what, exactly").

``docs/calibration.json`` records the last calibration on the paper's CBR row
(``tools/calibrate.py``; calibration 4, rules v5): the tuned parameters, the rows
it measured and the hash of the case file it ran with. A change of a calibrated
default, of the rules or of the case base is a re-calibration, to be run and
recorded, not an edit: the check row is measured again here and must come out
exactly as recorded.
"""

from __future__ import annotations

import hashlib
import json
import pathlib
import sys

import numpy as np
import pytest

from cbharl_cbr.casebase import default_case_file
from cbharl_sim.config import SimConfig
from cbharl_framework.settings import describe

ROOT = pathlib.Path(__file__).resolve().parents[1]
RECORD = ROOT / "docs" / "calibration.json"
sys.path.insert(0, str(ROOT / "tools"))
import calibrate  # noqa: E402

pytestmark = pytest.mark.unit


@pytest.fixture(scope="module")
def record() -> dict:
    return json.loads(RECORD.read_text())


def test_the_simulator_defaults_are_the_recorded_calibration(record):
    defaults = SimConfig()
    assert set(record["tuned_parameters"]) == set(calibrate.TUNED)
    changed = {
        name: (getattr(defaults, name), value)
        for name, value in record["tuned_parameters"].items()
        if getattr(defaults, name) != value
    }
    assert not changed, f"calibrated defaults differ from {RECORD.name} (default, recorded): {changed}"
    # The settings that say they are calibrated are the ones the calibration moves, no more, no fewer.
    marked = {spec.name for spec in describe(SimConfig) if spec.description.endswith("(calibrated)")}
    assert marked == set(calibrate.TUNED), (sorted(marked - set(calibrate.TUNED)), sorted(set(calibrate.TUNED) - marked))


def test_the_case_base_is_the_one_the_calibration_ran_with(record):
    assert hashlib.sha256(default_case_file().read_bytes()).hexdigest() == record["case_file_sha256"]


def test_the_check_row_measured_now_is_the_recorded_one_and_within_the_target(record):
    """The rules, cases and defaults of this tree give the recorded rows on the check seeds, bit for bit."""
    rows = {str(seed): calibrate.cbr_row(SimConfig(), seed, calibrate.TRIALS) for seed in record["check_seed"]}
    assert rows.keys() == record["check_rows"].keys()
    for seed, recorded in record["check_rows"].items():
        assert rows[seed] == pytest.approx(recorded, abs=1e-9), seed
    row = calibrate.pooled(list(rows.values()))
    assert row == pytest.approx(record["check_row"], abs=1e-9)
    assert record["check_trials"] == calibrate.TRIALS * len(rows)
    assert not set(record["check_seed"]) & set(record["tune_seed"])  # held out
    assert record["paper_cbr_row"] == calibrate.PAPER_CBR
    gap = calibrate.outcome_gap(row)
    assert gap <= calibrate.TOLERANCE and row["timeout"] <= calibrate.MAX_TIMEOUT
    # What the record concludes follows from these rows and today's limits.
    assert record["check_outcome_gap"] == pytest.approx(gap, abs=1e-9)
    assert record["check_distance"] == pytest.approx(calibrate.distance(row), abs=1e-9)
    assert record["outcomes_within_tolerance_on_check_seed"] == (gap <= calibrate.TOLERANCE)
    assert record["timeouts_within_limit_on_check_seed"] == (row["timeout"] <= calibrate.MAX_TIMEOUT)
    assert record["within_tolerance_on_check_seed"] == (calibrate.distance(row) <= calibrate.TOLERANCE
                                                        and row["timeout"] <= calibrate.MAX_TIMEOUT)  # fmt: skip


def test_no_search_looked_at_the_check_seeds(record):
    """Calibration 4 is checked on seeds that no earlier search tuned or checked on."""
    earlier = set()
    for search in record["history"]:
        earlier |= set(search.get("tune_seed") or []) | set(np.atleast_1d(search.get("check_seed") or []).tolist())
    earlier |= {1, 2, 3, 4, 5}  # calibrations 1-3 (their history entries predate the seeds' record)
    assert not set(record["check_seed"]) & earlier
