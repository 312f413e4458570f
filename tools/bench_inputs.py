"""Benchmark of the bounded YAML reader (cbharl_framework.inputs): the time and memory an input at the caps costs.

    python tools/bench_inputs.py

Each file is read in a fresh interpreter (its peak RSS is the load's, not an earlier one's), through
the loader a user's file goes through: ``casebase.load_case_file`` for case files,
``params_files.params_file_sections`` for a params file. The baseline is the shipped case file (20 kB),
measured in the same run; every figure is also given as a ratio to it. The files:

* a flat list ``[0,0,...]`` of 64 MiB (the byte cap): refused at its 100,001st item;
* one scalar of 64 MiB: one value, read whole, then refused by the case checks;
* a case file of 20 MiB on one line (flow style, 60,000 cases of 64 values): refused at the value cap;
* one of 10 MiB (30,000 cases, 1.9 million values): within every bound, it loads (about the most a
  case file can cost);
* a params file of 2,000,001 values in lists of 100,000 (under the per-list cap): refused at the value cap.

The files are written to a temporary folder and removed.
"""

from __future__ import annotations

import json
import pathlib
import subprocess
import sys
import tempfile

_ROOT = pathlib.Path(__file__).resolve().parents[1]
_PATH = [str(_ROOT / "src" / name) for name in ("cbharl_sim", "cbharl_cbr")]
sys.path[:0] = _PATH  # the source tree, when the packages are not importable (no workspace)
MIB = 2**20

_MEASURE = """
import json, resource, sys, time
sys.path[:0] = {path!r}
from cbharl_cbr import casebase
from cbharl_framework import params_files
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
start = time.perf_counter()
try:
    if {kind!r} == "case":
        outcome = f"loaded {{len(casebase.load_case_file({file!r}))}} cases"
    else:
        outcome = f"read {{len(params_files.params_file_sections({file!r}))}} sections"
except ValueError as err:
    outcome = "refused: " + str(err).splitlines()[0].split(": ", 1)[1][:110]
seconds = time.perf_counter() - start
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({{"seconds": seconds, "peak_mb": peak / 1024, "added_mb": (peak - before) / 1024, "outcome": outcome}}))
"""


def one_line_cases(target_bytes: int) -> tuple[str, int]:
    """A case file in flow style on one line, of about ``target_bytes``; and its number of cases."""
    case = ("{{id: c{i}, description: one line, attack_direction: 1, ball: [0.2, 1.25], roles: {{a: [-0.05, 1.22], "
            "b: [0.15, 0.1]}}, opponents: {{defender: [1.0, 0.9], goalie: [2.45, 0.12]}}, scope: {{ball: [0.4, 0.3], "
            "defender: [0.4, 0.4], goalie: [0.3, 0.4]}}, ball_path: [[0.2, 1.25], [0.68, 1.38]], "
            "actions: {{a: [GET_BALL, DODGE_LEFT, KICK_TO_GOAL], b: [SUPPORT]}}}}")  # fmt: skip
    count = target_bytes // len(case.format(i=10_000))
    return "{cases: [" + ", ".join(case.format(i=i) for i in range(count)) + "]}\n", count


def measure(kind: str, path: pathlib.Path) -> dict:
    code = _MEASURE.format(path=_PATH, kind=kind, file=str(path))
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return json.loads(result.stdout)


def main() -> int:
    from cbharl_cbr.casebase import default_case_file

    with tempfile.TemporaryDirectory() as folder:
        tmp = pathlib.Path(folder)
        files = {"baseline: the shipped case file": ("case", default_case_file())}
        flat = tmp / "flat.yaml"
        flat.write_bytes(b"[" + b"0," * (32 * MIB - 2) + b"0]\n")
        files["flat list [0,0,...], 64 MiB"] = ("case", flat)
        scalar = tmp / "scalar.yaml"
        scalar.write_bytes(b"cases: " + b"x" * (64 * MIB - 8) + b"\n")
        files["one scalar, 64 MiB"] = ("case", scalar)
        for mib in (20, 10):
            text, count = one_line_cases(mib * MIB)
            one_line = tmp / f"one_line_{mib}.yaml"
            one_line.write_text(text)
            files[f"case file on one line, {mib} MiB ({count:,} cases)"] = ("case", one_line)
        lists = tmp / "params.yaml"
        lists.write_text("/**:\n  ros__parameters:\n" + "".join(f"    p{k}: [" + "0," * 99_999 + "0]\n" for k in range(21)))
        files["params file, 21 lists of 100,000 values"] = ("params", lists)
        rows = {}
        for title, (kind, path) in files.items():
            rows[title] = measure(kind, path) | {"mib": path.stat().st_size / MIB}
    base = rows["baseline: the shipped case file"]
    print(f"{'input':48s} {'size':>9s} {'time':>9s} {'x base':>7s} {'peak RSS':>9s} {'added':>9s}  outcome")
    for title, row in rows.items():
        print(f"{title:48s} {row['mib']:6.2f} MiB {row['seconds']:7.3f} s {row['seconds'] / base['seconds']:7.1f} "
              f"{row['peak_mb']:6.0f} MB {row['added_mb']:6.0f} MB  {row['outcome']}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
