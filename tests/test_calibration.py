"""The simulator is frozen at its calibration (domain notes, "Reproduce what, exactly").

``docs/calibration.json`` records the calibration on the paper's CBR row
(``tools/calibrate.py``): the tuned parameters and the hash of the case file it
ran with. A change of a calibrated default or of the case base is a
re-calibration, to be run and recorded, not an edit.
"""

from __future__ import annotations

import hashlib
import json
import pathlib

from cbharl_cbr.casebase import default_case_file
from cbharl_sim.config import SimConfig

RECORD = pathlib.Path(__file__).resolve().parents[1] / "docs" / "calibration.json"


def test_the_simulator_defaults_are_the_recorded_calibration():
    record = json.loads(RECORD.read_text())
    defaults = SimConfig()
    changed = {
        name: (getattr(defaults, name), value)
        for name, value in record["tuned_parameters"].items()
        if getattr(defaults, name) != value
    }
    assert not changed, f"calibrated defaults differ from {RECORD.name} (default, recorded): {changed}"
    assert record["within_tolerance_on_check_seed"]
    assert record["check_seed"] != record["tune_seed"]


def test_the_case_base_is_the_one_the_calibration_ran_with():
    record = json.loads(RECORD.read_text())
    assert hashlib.sha256(default_case_file().read_bytes()).hexdigest() == record["case_file_sha256"]
