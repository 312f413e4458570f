"""The one YAML reader (cbharl_framework.inputs): bounded by what a document builds, whoever reads it (issue 22)."""

from __future__ import annotations

import pathlib
import re

import pytest

from cbharl_agents import sweep
from cbharl_cbr import casebase
from cbharl_framework import inputs, params_files
from cbharl_sim import render
from cbharl_framework.inputs import YAML_1_1, YAML_1_2, YamlBounds, YamlError, parse_yaml

pytestmark = pytest.mark.unit

REPO = pathlib.Path(__file__).resolve().parents[1]
SMALL = YamlBounds(nodes=50, items=10, depth=4)


@pytest.mark.parametrize("text, where, bound", [
    ("[" + "0, " * 10 + "0]", "line 1, column 32", "a sequence of more than 10 items"),
    ("{" + ", ".join(f"k{i}: 1" for i in range(11)) + "}", "line 1, column 72", "a mapping of more than 10 entries"),
    ("[[[[[0]]]]]", "line 1, column 5", "nested more than 4 levels deep"),
    ("\n".join(f"- [{i}, {i}, {i}, {i}, {i}, {i}, {i}, {i}, {i}]" for i in range(6)), "line 5, column 28", "more than 50 values"),
])  # fmt: skip
def test_a_document_past_a_bound_is_refused_at_the_first_value_past_it_naming_the_bound(text, where, bound):
    with pytest.raises(YamlError) as caught:
        parse_yaml(text, "in.yaml", bounds=SMALL)
    assert caught.value.kind == "bound" and str(caught.value).startswith(f"in.yaml: too large at {where}: {bound}"), str(caught.value)
    assert "\n" not in str(caught.value)


def flat_list(items: int) -> str:
    return "[" + "0," * items + "0]\n"


def test_every_reader_of_yaml_refuses_a_flat_list_past_the_bound(tmp_path):
    """The bound is the reader's: case files, params files, sweep files, saved states and cbharl-inspect's requests."""
    path = tmp_path / "flat.yaml"
    path.write_text(flat_list(inputs.BOUNDS.items + 10))
    # (The case file's own wording: "<file>: line L, column C: too large: ...".)
    refusal = re.compile(r"(too large at )?line 1, column \d+:( too large:)? a sequence of more than 100,000 items")
    readers = {
        "case file": (lambda: casebase.load_case_file(path), casebase.CaseFileError),
        "params file": (lambda: params_files.params_file_sections(path), params_files.ParamsFileError),
        "sweep file": (lambda: sweep.load_sweep(path), sweep.SweepError),
        "saved state": (lambda: render.load_state(str(path)), render.StateError),
        "inspector's request": (lambda: parse_yaml(path.read_text(), "request"), YamlError),
    }
    for what, (read, error) in readers.items():
        with pytest.raises(error) as caught:
            read()
        message = str(caught.value)
        assert refusal.search(message) and "\n" not in message, (what, message)


def test_no_module_reads_yaml_but_the_one_reader():
    """PyYAML's loaders build without bounds: a call of one anywhere else would bypass them."""
    loading = re.compile(r"\byaml\.(load|load_all|safe_load|safe_load_all|full_load|unsafe_load|compose|parse)\b|"
                         r"\b(SafeLoader|CSafeLoader|FullLoader|CLoader)\b")  # fmt: skip
    found = [f"{path.relative_to(REPO)}:{n}" for path in sorted((REPO / "src").rglob("*.py"))
             for n, line in enumerate(path.read_text().splitlines(), 1) if loading.search(line)]  # fmt: skip
    assert found == []


@pytest.mark.parametrize("text, problem", [
    ("a: 1\nb: 2\na: 3\n", "at line 3, column 1: key 'a' is given twice"),
    ("/**:\n  ros__parameters:\n" + "    rate_hz: 5.0\n" * 3, "at line 4, column 5: key 'rate_hz' is given twice"),
    ("base: {a: 1}\nother:\n  <<: {b: 2}\n", "at line 3, column 3: a merge key << is not allowed here"),
    ("a: &x [1]\nb: *x\n", "at line 2, column 4: alias *x is not allowed here"),
    ("a: !!python/object:os.system ls\n", "at line 1, column 4: the tag tag:yaml.org,2002:python/object:os.system is not allowed"),
    ("a: !!set {x, y}\n", "at line 1, column 4: the tag tag:yaml.org,2002:set is not allowed here"),
    ("? [1, 2]\n: 3\n", "at line 1, column 3: unusable key [1, 2] (a key must be a scalar)"),
    ("a: 1\n---\nb: 2\n", "at line 2, column 1: a second document; expected one"),
    ("a: [1, 2\n", "at line 2, column 1: did not find expected ',' or ']'"),
    ("a: [\x00]\n", "YAML: the character #x0000 at byte 4 is not allowed in YAML (control characters are not allowed)"),
])  # fmt: skip
def test_what_a_document_may_not_hold_is_refused_in_one_line_with_its_line_and_column(text, problem):
    with pytest.raises(YamlError) as caught:
        parse_yaml(text, "in.yaml")
    message = str(caught.value)
    assert message.startswith("in.yaml: not valid YAML") and problem in message and "\n" not in message, message


def test_a_params_file_with_a_key_repeated_is_refused(tmp_path):
    """Issue 22: a key repeated 100,000 times was used with its last value, without a word."""
    path = tmp_path / "repeated.yaml"
    path.write_text("/**:\n  ros__parameters:\n" + "    alpha: 0.5\n" * 100_000)
    with pytest.raises(params_files.ParamsFileError) as caught:
        params_files.params_file_sections(path)
    assert str(caught.value) == f"{path}: not valid YAML at line 4, column 5: key 'alpha' is given twice"


def test_the_two_schemas():
    """1.2 (case files): 1e308 a number, 1:20 and yes strings, 017 decimal; 1.1 (PyYAML's safe reading) as before."""
    text = "[1e308, 1.5, -.inf, 0x1f, 0o17, 017, 1:20, yes, True, null, ~, '', 2001-12-14, '3']"
    assert parse_yaml(text, "x", schema=YAML_1_1)[:9] == ["1e308", 1.5, float("-inf"), 31, "0o17", 15, 80, True, True]
    twelve = parse_yaml(text, "x", schema=YAML_1_2)
    assert twelve == [1e308, 1.5, float("-inf"), 31, 15, 17, "1:20", "yes", True, None, None, "", "2001-12-14", "3"]
    assert parse_yaml("a: [1, {b: 2}]\nc: x\n", "x", lines=True).lines == {"a": 1, "c": 2}
    assert parse_yaml("a: 1\n---\nb: [\n", "x", first_document=True) == {"a": 1}  # the rest is not read
    assert parse_yaml("", "x") is None and parse_yaml("# nothing\n", "x") is None
