"""The case file: the shipped 34 cases, the symmetry expansion to 136, and clear errors for bad files."""

from __future__ import annotations

import dataclasses
import math
import os

import numpy as np
import pytest

from cbharl_cbr import case_schema, casebase
from cbharl_cbr.casebase import CaseFileError, load_case_base, load_case_file
from cbharl_cbr.cases import CaseBase
from cbharl_cbr.symmetry import expand, half_turn, mirror_y
from cbharl_sim.config import FIELD
from cbharl_sim.vocabulary import MIRRORED_ACTION, Action

pytestmark = pytest.mark.unit

SIDED = {int(a) for a in MIRRORED_ACTION}


@pytest.fixture(scope="module")
def shipped() -> CaseBase:
    return load_case_file(casebase.default_case_file())


@pytest.fixture(scope="module")
def expanded(shipped) -> CaseBase:
    return expand(shipped)


def assert_same(a: CaseBase, b: CaseBase) -> None:
    for f in dataclasses.fields(CaseBase):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and np.array_equal(x, y), f.name
        else:
            assert x == y, f.name


def problem_key(base: CaseBase, i: int) -> tuple:
    """P and the attack direction of case ``i``, the roles in either order (retrieval assigns them)."""
    r = lambda p: tuple(np.round(p, 6))  # noqa: E731
    return (int(base.attack_direction[i]), r(base.ball[i]), frozenset(map(r, base.roles[i])), r(base.opponents[i].ravel()))


# ------------------------------------------------------------ the shipped file
def test_shipped_file_has_34_cases_all_attacking_plus_x(shipped):
    assert len(shipped) == 34
    assert np.all(shipped.attack_direction == 1)
    assert all("@" not in case_id for case_id in shipped.ids)


def test_expansion_gives_136_distinct_cases(expanded):
    assert len(expanded) == 136
    assert len(set(expanded.ids)) == 136
    assert len({problem_key(expanded, i) for i in range(136)}) == 136


def test_each_attack_direction_has_68_cases(expanded):
    for direction in (1, -1):
        assert np.count_nonzero(expanded.attack_direction == direction) == 68


def test_ids_name_the_images(shipped, expanded):
    first = shipped.ids[0]
    for suffix in ("", "@mirror_y", "@half_turn", "@half_turn+mirror_y"):
        assert first + suffix in expanded.ids
    i = expanded.index(first + "@half_turn+mirror_y")
    assert expanded.attack_direction[i] == -1
    assert expanded.descriptions[i].startswith(shipped.descriptions[0])


def test_each_transform_twice_is_the_identity_and_they_commute(shipped):
    assert_same(mirror_y(mirror_y(shipped)), shipped)
    assert_same(half_turn(half_turn(shipped)), shipped)
    assert_same(half_turn(mirror_y(shipped)), mirror_y(half_turn(shipped)))


def test_half_turn_with_y_mirror_is_the_x_mirror(shipped):
    both = half_turn(mirror_y(shipped))
    flip_x = np.array([-1.0, 1.0])
    for name in ("ball", "roles", "opponents", "ball_path"):
        np.testing.assert_array_equal(getattr(both, name), getattr(shipped, name) * flip_x)
    np.testing.assert_array_equal(both.attack_direction, -shipped.attack_direction)
    np.testing.assert_array_equal(both.ball_scope, shipped.ball_scope)
    np.testing.assert_array_equal(both.opponent_scope, shipped.opponent_scope)


def test_sided_actions_swap_under_mirror_y_and_not_under_half_turn(shipped):
    mirrored, turned = mirror_y(shipped), half_turn(shipped)
    swap = {int(a): int(b) for a, b in MIRRORED_ACTION.items()}
    n_sided = 0
    for original, mirror, turn in zip(shipped.sequences, mirrored.sequences, turned.sequences):
        assert turn == original
        for seq, mirror_seq in zip(original, mirror):
            assert mirror_seq == tuple(swap.get(a, a) for a in seq)
            n_sided += sum(a in SIDED for a in seq)
    assert n_sided > 0  # the shipped plays do dodge
    assert mirrored.sequences != shipped.sequences


def test_shipped_plays_are_sound_geometry(shipped):
    """Robots apart, the ball in play, and every ball path clear of the case's own defender."""
    contact = FIELD.robot_radius + FIELD.ball_radius
    for i, case_id in enumerate(shipped.ids):
        robots = np.concatenate([shipped.roles[i], shipped.opponents[i]])
        gaps = [math.dist(p, q) for k, p in enumerate(robots) for q in robots[k + 1 :]]
        assert min(gaps) >= 2 * FIELD.robot_radius, case_id
        assert min(math.dist(p, shipped.ball[i]) for p in robots) >= contact, case_id
        assert abs(shipped.ball[i, 0]) < FIELD.half_length and abs(shipped.ball[i, 1]) < FIELD.half_width, case_id
        path = shipped.ball_path[i, : shipped.ball_path_length[i]]
        defender = shipped.opponents[i, 0]
        clearance = min(_segment_distance(defender, a, b) for a, b in zip(path[:-1], path[1:]))
        assert clearance >= 0.25, (case_id, clearance)
        assert all(shipped.sequences[i]), case_id  # both roles have something to do
        assert "\n" not in shipped.descriptions[i]


def _segment_distance(p, a, b) -> float:
    ab = b - a
    t = np.clip(np.dot(p - a, ab) / max(np.dot(ab, ab), 1e-12), 0.0, 1.0)
    return float(np.linalg.norm(p - (a + t * ab)))


def test_default_file_is_the_source_tree_one_and_load_case_base_expands_it(shipped):
    path = casebase.default_case_file()
    assert path.name == "cases.yaml" and path.parent.name == "config" and path.is_file()
    assert_same(load_case_base(), expand(shipped))
    assert_same(load_case_base(path), expand(shipped))


def test_no_case_file_anywhere_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setattr(casebase, "__file__", str(tmp_path / "site-packages" / "cbharl_cbr" / "casebase.py"))
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path / "nowhere"))
    with pytest.raises(FileNotFoundError, match=r"cases\.yaml was not found; looked in: .*site-packages/config/cases\.yaml"):
        casebase.default_case_file()


def test_arrays_are_read_only(expanded):
    with pytest.raises(ValueError):
        expanded.ball[0, 0] = 1.0


def test_expanding_twice_is_refused(expanded):
    with pytest.raises(ValueError, match="repeats an id"):
        expand(expanded)


# --------------------------------------------------------------- bad files
GOOD = """\
cases:
  - id: wing_left
    description: "Left wing: run it up the line"
    attack_direction: 1
    ball: [0.20, 1.25]
    roles: {a: [-0.05, 1.22], b: [0.15, 0.10]}
    opponents: {defender: [1.00, 0.90], goalie: [2.45, 0.12]}
    scope: {ball: [0.40, 0.30], defender: [0.40, 0.40], goalie: [0.30, 0.40]}
    ball_path: [[0.20, 1.25], [0.68, 1.38]]
    actions:
      a: [GET_BALL, DODGE_LEFT, KICK_TO_GOAL]
      b: [SUPPORT]
"""
SECOND = GOOD.split("\n", 1)[1].replace("wing_left", "wing_second")


def test_a_small_good_file_loads(tmp_path):
    path = tmp_path / "cases.yaml"
    path.write_text(GOOD + SECOND)
    base = load_case_file(path)
    assert base.ids == ("wing_left", "wing_second")
    assert base.sequences[0] == ((Action.GET_BALL, Action.DODGE_LEFT, Action.KICK_TO_GOAL), (Action.SUPPORT,))
    assert len(expand(base)) == 8


def edit(old: str, new: str, text: str = GOOD) -> str:
    assert old in text, old
    return text.replace(old, new)


# (file text, fragments the one error message must hold besides the file's name)
BAD_FILES = {
    "yaml_syntax": (edit("[[0.20, 1.25], [0.68", "[[0.20, 1.25, [0.68"), ["line 10", "YAML does not parse", "flow sequence from line 9"]),
    "duplicate_key": (edit("    ball: [0.20, 1.25]\n", "    ball: [0.20, 1.25]\n    ball: [0.30, 1.25]\n"),
                      ["line 6", "'ball' is given twice"]),
    "top_level_list": ("- id: x\n", ["top level must be a mapping with a 'cases' list"]),
    "empty_file": ("", ["top level must be a mapping with a 'cases' list"]),
    "cases_not_a_list": ("cases: {id: x}\n", ["'cases' must be a list"]),
    "no_cases": ("cases: []\n", ["at least one case"]),
    "unknown_top_level_key": (GOOD + "version: 2\n", ["unknown top-level key 'version'"]),
    "case_not_a_mapping": ("cases:\n  - [1, 2]\n", ["case at index 0", "expected a mapping"]),
    "missing_field": (edit("    ball: [0.20, 1.25]\n", ""), ["case 'wing_left'", "field ball:", "missing"]),
    "missing_id": (edit("  - id: wing_left\n    description", "  - description"), ["case at index 0", "field id:", "missing"]),
    "missing_subfield": (edit(", goalie: [0.30, 0.40]}", "}"), ["case 'wing_left'", "field scope.goalie:", "missing"]),
    "unknown_field": (edit("    ball: [0.20, 1.25]\n", "    ball: [0.20, 1.25]\n    bal: [0.2, 1.2]\n"),
                      ["case 'wing_left'", "field bal:", "unknown field 'bal'", "did you mean 'ball'"]),
    "unknown_subfield": (edit("{a: [-0.05, 1.22], b:", "{a: [-0.05, 1.22], c: [0, 0], b:"),
                         ["case 'wing_left'", "field roles.c:", "unknown field 'c'"]),
    "string_for_position": (edit("ball: [0.20, 1.25]", "ball: left"), ["case 'wing_left'", "field ball:", "expected a position", "'left'"]),
    "position_of_3_numbers": (edit("b: [0.15, 0.10]", "b: [0.15, 0.10, 0.0]"), ["field roles.b:", "2 numbers", "got 3"]),
    "string_in_position": (edit("b: [0.15, 0.10]", "b: [0.15, y]"), ["field roles.b[1]:", "expected a number"]),
    "sequence_not_a_list": (edit("b: [SUPPORT]", "b: SUPPORT"), ["field actions.b:", "expected a list of action names"]),
    "unknown_action": (edit("DODGE_LEFT, KICK_TO_GOAL", "DODGE_LEFT, KIK"),
                       ["case 'wing_left'", "field actions.a[2]:", "unknown action 'KIK'", "known: WAIT, GET_BALL"]),
    "both_sequences_empty": (edit("[GET_BALL, DODGE_LEFT, KICK_TO_GOAL]", "[]", edit("[SUPPORT]", "[]")),
                             ["case 'wing_left'", "field actions:", "both roles' action sequences are empty"]),
    "ball_off_the_carpet": (edit("ball: [0.20, 1.25]", "ball: [0.20, 2.25]"),
                            ["field ball:", "off the carpet", "|x| <= 3.0 m, |y| <= 2.0 m"]),
    "robot_off_the_carpet": (edit("defender: [1.00, 0.90]", "defender: [3.50, 0.90]"),
                             ["field opponents.defender:", "off the carpet", "|x| <= 3.0 m"]),
    "waypoint_off_the_carpet": (edit("[0.68, 1.38]]", "[0.68, 1.38], [3.1, 0.0]]"), ["field ball_path[2]:", "off the carpet"]),
    "zero_scope_radius": (edit("goalie: [0.30, 0.40]", "goalie: [0.30, 0]"), ["field scope.goalie[1]:", "must be > 0", "got 0"]),
    "negative_scope_radius": (edit("ball: [0.40, 0.30]", "ball: [-0.40, 0.30]"), ["field scope.ball[0]:", "must be > 0"]),
    "tiny_scope_radius": (edit("ball: [0.40, 0.30]", "ball: [1.0e-200, 0.30]"), ["field scope.ball[0]:", "must be >= 0.01 m", "1e-200"]),
    # Issue 22: a case of huge radii applied everywhere; YAML 1.2 reads 1e308 as a number (1.1: a string).
    "huge_scope_radius": (edit("ball: [0.40, 0.30]", "ball: [0.40, 1.0e+308]"), ["field scope.ball[1]:", "<= 6 m", "1e+308"]),
    "huge_scope_radius_without_point": (edit("goalie: [0.30, 0.40]", "goalie: [1e308, 0.40]"),
                                        ["field scope.goalie[0]:", "<= 6 m (the carpet's length), got 1e+308"]),
    # YAML 1.1 read 1:20 as 80 (base 60) and said the position was off the carpet; 1.2 reads a string.
    "sexagesimal": (edit("b: [0.15, 0.10]", "b: [1:20, 0.10]"), ["field roles.b[0]:", "expected a number, got '1:20'"]),
    "nested_too_deeply": ("cases:\n- " + "[" * 100 + "]" * 100 + "\n", ["line 2, column 65:", "too large", "nested more than 64"]),
    "alias": (edit("    ball_path: [[0.20, 1.25], [0.68, 1.38]]", "    ball_path: [&p [0.20, 1.25], [0.68, 1.38], *p]"),
              ["line 9, column 48", "alias *p is not allowed"]),
    "duplicate_id": (GOOD + SECOND.replace("wing_second", "wing_left"), ["case 'wing_left'", "field id:", "duplicate id", "line 2"]),
    "bad_id": (edit("id: wing_left", "id: wing@left"), ["case at index 0", "field id:", "'@' is reserved"]),
    "attack_direction_0": (edit("attack_direction: 1", "attack_direction: 0"), ["field attack_direction:", "must be 1", "or -1", "got 0"]),
    "attack_direction_float": (edit("attack_direction: 1", "attack_direction: 1.0"), ["field attack_direction:", "got 1.0"]),
    "path_not_from_the_ball": (edit("[[0.20, 1.25], [0.68", "[[0.30, 1.25], [0.68"),
                               ["field ball_path[0]:", "first waypoint must be the ball [0.2, 1.25]", "got [0.3, 1.25]"]),
    "path_of_one_waypoint": (edit("[[0.20, 1.25], [0.68, 1.38]]", "[[0.20, 1.25]]"), ["field ball_path:", "at least 2 waypoints", "got 1"]),
    "description_empty": (edit('"Left wing: run it up the line"', '""'), ["field description:", "non-empty text"]),
    "own_mirror_image": (
        edit("ball: [0.20, 1.25]", "ball: [0.20, 0.00]")
        .replace("[[0.20, 1.25]", "[[0.20, 0.00]")
        .replace("defender: [1.00, 0.90], goalie: [2.45, 0.12]", "defender: [1.00, 0.00], goalie: [2.45, 0.00]")
        .replace("a: [-0.05, 1.22], b: [0.15, 0.10]", "a: [-0.05, 0.50], b: [-0.05, -0.50]"),
        ["case 'wing_left'", "field roles:", "its own y-mirror image"],
    ),
}


@pytest.mark.parametrize("kind", list(BAD_FILES))
def test_each_kind_of_bad_file_raises_a_clear_error(tmp_path, kind):
    text, fragments = BAD_FILES[kind]
    path = tmp_path / "cases.yaml"
    path.write_text(text)
    with pytest.raises(CaseFileError) as caught:
        load_case_file(path)
    message = str(caught.value)
    assert isinstance(caught.value, ValueError)
    assert len(caught.value.errors) == 1, message
    assert message.startswith(f"{path}:"), message
    for fragment in fragments:
        assert fragment in message, (fragment, message)


def test_every_mistake_is_reported_and_nothing_loads_half_way(tmp_path):
    bad = edit("DODGE_LEFT, KICK_TO_GOAL", "DODGE_LEFT, KIK", SECOND).replace("ball: [0.20, 1.25]", "ball: [9, 1.25]")
    path = tmp_path / "cases.yaml"
    path.write_text(GOOD + bad)
    with pytest.raises(CaseFileError) as caught:
        load_case_file(path)
    errors = caught.value.errors
    assert len(errors) == 2, errors
    assert "case 'wing_second' field ball:" in errors[0] and "(line 16)" in errors[0]
    assert "case 'wing_second' field actions.a[2]:" in errors[1] and "(line 22)" in errors[1]


def alias_bomb(levels: int = 10) -> str:
    """The probe's file: ``levels`` anchors, each a list of ten aliases of the one before (10**levels leaves)."""
    lines = ["l0: &l0 [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    lines += [f"l{i}: &l{i} [" + ", ".join([f"*l{i - 1}"] * 10) + "]" for i in range(1, levels)]
    return "\n".join(lines) + f"\ncases:\n  - id: bomb\n    ball: *l{levels - 1}\n"


def test_a_file_with_aliases_is_refused_before_anything_expands(tmp_path):
    path = tmp_path / "bomb.yaml"
    path.write_text(alias_bomb())
    with pytest.raises(CaseFileError) as caught:
        load_case_file(path)
    assert caught.value.errors == (f"{path}: line 2, column 10: YAML does not parse: alias *l0 is not allowed here (write the value out)",)


def test_an_error_message_quotes_only_what_it_prints_of_a_value():
    endless: list = [1]
    endless.append(endless)  # a value without end: only the first 60 characters can be built
    shown = case_schema._show({"ball": endless})
    assert shown == "{ball: " + "[1, " * 12 + "[1..." and len(shown) == 60
    assert case_schema._show([0.2, 1.25]) == "[0.2, 1.25]" and case_schema._show("x" * 100) == "'" + "x" * 56 + "..."


def test_an_error_message_stays_small_whatever_the_file_holds(tmp_path):
    """Probe of issue 12, round 3: a huge id, a huge key, an endless list of mistakes, an integer PyYAML cannot make."""
    files = {
        "long_id": "cases:\n- id: " + "a" * 1_000_000 + "\n",
        "long_key": "cases:\n- " + "k" * 1_000_000 + ": 1\n",
        "many_mistakes": "cases:\n- {" + ", ".join(f"k{i}: {i}" for i in range(20_000)) + "}\n",
        "long_int": "cases:\n- id: " + "1" * 5000 + "\n",
    }
    for kind, text in files.items():
        path = tmp_path / f"{kind}.yaml"
        path.write_text(text)
        with pytest.raises(CaseFileError) as caught:
            load_case_file(path)
        errors = caught.value.errors
        assert len(errors) <= case_schema.MAX_ERRORS + 1 and all(len(e) < 500 for e in errors), (kind, len(errors), max(map(len, errors)))


def test_a_case_file_that_is_not_a_regular_file_is_refused_without_reading_it(tmp_path):
    fifo = tmp_path / "cases.yaml"
    os.mkfifo(fifo)  # reading it would wait for a writer forever
    for path, kind in ((fifo, "a FIFO"), (tmp_path, "a directory")):
        with pytest.raises(CaseFileError) as caught:
            load_case_file(path)
        assert caught.value.errors == (f"{path}: is {kind}; expected a regular file",)
