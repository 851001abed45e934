"""Study plans: the STUDY.toml format, the balanced Latin square, each participant's sittings,
study.json and where a study resumes."""

from __future__ import annotations

import itertools
from collections import Counter
from pathlib import Path

import pytest

from dcpp_sumo.errors import InputError
from dcpp_sumo.study.participants import (
    balanced_latin_square,
    load_study,
    next_unfinished,
    participant_number,
    read_study_json,
    study_plan,
    write_study_json,
)


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 6])
def test_the_square_is_latin_and_balanced_for_carry_over(n):
    rows = balanced_latin_square(n)
    assert len(rows) == (2 * n if n % 2 else n)
    for row in rows:
        assert sorted(row) == list(range(n))
    for pos in range(n):  # every condition equally often in every position
        assert Counter(row[pos] for row in rows) == Counter({c: len(rows) // n for c in range(n)})
    pairs = Counter(p for row in rows for p in itertools.pairwise(row))
    expected = {(a, b) for a in range(n) for b in range(n) if a != b}
    assert set(pairs) == expected  # every condition directly after every other ...
    assert len(set(pairs.values())) <= 1  # ... equally often


def _study(tmp_path: Path, **changes) -> Path:
    for stem in ("practice", "a", "b", "c"):
        (tmp_path / f"{stem}.toml").write_text("# a scenario\n")
    doc = {"name": '"pilot"', "output": '"out"', "practice": '"practice.toml"',
           "scenarios": '["a.toml", "b.toml", "c.toml"]', "speed": "2.0"}  # fmt: skip
    doc.update(changes)
    path = tmp_path / "study.toml"
    path.write_text("".join(f"{k} = {v}\n" for k, v in doc.items() if v is not None))
    return path


def test_a_plan_plays_the_practice_first_then_the_row_of_the_participant(tmp_path):
    study = load_study(_study(tmp_path))
    assert study.output == (tmp_path / "out").resolve() and study.speed == 2.0
    assert study.seats == ("participant",) and study.strategy == "dcpp"
    orders = {}
    for number in range(1, 8):
        plan = study_plan(study, f"P{number:02d}")
        assert plan[0].practice and plan[0].position == 0 and plan[0].scenario.stem == "practice"
        assert not any(s.practice for s in plan[1:])
        assert [s.position for s in plan] == [0, 1, 2, 3]
        assert [s.folder.name for s in plan] == [f"{i}_{s.scenario.stem}"
                                                 for i, s in enumerate(plan)]  # fmt: skip
        assert all(s.folder.parent == study.output / f"P{number:02d}" for s in plan)
        orders[number] = [s.scenario.stem for s in plan[1:]]
    # three scenarios: six rows (the square and its mirror), participant n uses row n - 1
    square = balanced_latin_square(3)
    for number, order in orders.items():
        assert order == [("a", "b", "c")[i] for i in square[(number - 1) % 6]]
    assert orders[1] != orders[2] and orders[7] == orders[1]
    assert participant_number("P007") == 7 and participant_number("12") == 12


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"colour": '"red"'}, "colour: unknown key"),
        ({"practice": None}, "practice: missing"),
        ({"practice": '"nope.toml"'}, "practice: file not found"),
        ({"scenarios": "[]"}, "scenarios: give 1 to 26 scenario files"),
        ({"scenarios": '["a.toml", "a.toml"]'}, "scenarios[1]: 'a': another scenario"),
        ({"scenarios": '["practice.toml"]'}, "scenarios[0]: 'practice': another scenario"),
        ({"speed": "0"}, "speed: must be > 0, got 0"),
        ({"speed": '"fast"'}, "speed: expected a number, got 'fast'"),
        ({"seats": '["a b"]'}, "seats[0]: 'a b': 1 to 40 letters"),
        ({"seats": "[]"}, "seats: empty"),
        ({"human_timeout_s": "-1"}, "human_timeout_s: must be > 0, got -1"),
        ({"strategy": '"fly"'}, "strategy: unknown strategy 'fly'"),
        ({"output": None}, "output: missing"),
    ],
)
def test_bad_study_files_name_file_key_and_reason(tmp_path, changes, message):
    path = _study(tmp_path, **changes)
    with pytest.raises(InputError) as info:
        load_study(path)
    assert str(info.value).startswith(f"{path}: {message}"), str(info.value)


@pytest.mark.parametrize("participant", ["alice", "P-", "", "P 1", "x" * 50 + "1", 7])
def test_a_participant_id_must_end_in_a_number(tmp_path, participant):
    study = load_study(_study(tmp_path))
    with pytest.raises(InputError, match="ends in the participant's number"):
        study_plan(study, participant)


def test_study_json_and_resume_at_the_first_unfinished_sitting(tmp_path):
    study = load_study(_study(tmp_path))
    plan = study_plan(study, "P02")
    assert next_unfinished(plan) == plan[0]
    for sitting in plan[:2]:  # practice and the first scenario are complete
        sitting.folder.mkdir(parents=True)
        write_study_json(sitting.folder, sitting)
        (sitting.folder / "summary.json").write_text("{}")
    plan[2].folder.mkdir(parents=True)  # killed mid-scenario: a folder without a summary
    write_study_json(plan[2].folder, plan[2])
    assert next_unfinished(plan) == plan[2]
    record = read_study_json(plan[1].folder)
    assert record["participant"] == "P02" and record["position"] == 1
    assert record["practice"] is False and record["order"] == [s.scenario.stem for s in plan]
    assert read_study_json(plan[0].folder)["practice"] is True
    assert read_study_json(tmp_path) is None  # not a sitting
    for sitting in plan[2:]:
        sitting.folder.mkdir(parents=True, exist_ok=True)
        (sitting.folder / "summary.json").write_text("{}")
    assert next_unfinished(plan) is None
    (plan[0].folder / "study.json").write_text("{not json")
    with pytest.raises(InputError, match="not valid JSON"):
        read_study_json(plan[0].folder)


def test_a_sitting_gives_the_study_s_seats_and_timeout_to_a_human_scenario(tmp_path):
    from dcpp_sumo.run.setup import control_centre
    from dcpp_sumo.study.participants import sitting_scenario
    from dcpp_sumo.study.scenario import load_scenario, parse_scenario
    from tests.conftest import ROOT

    study = load_study(_study(tmp_path, seats='["ann", "ben"]', human_timeout_s="45.0"))
    base = load_scenario(ROOT / "scenarios" / "two_way_single.toml")
    doc = base.resolved()
    doc["operator"]["policy"] = "human"
    human = sitting_scenario(study, parse_scenario(doc, base.source))
    centre = control_centre(human)
    assert (centre.seats, centre.timeout, centre.count) == (("ann", "ben"), 45.0, 0)
    again = parse_scenario(human.resolved(), base.source)  # the manifest keeps them
    assert again.fleet.operators == human.fleet.operators
    (tmp_path / "plain").mkdir()
    plain = load_study(_study(tmp_path / "plain"))  # no timeout; base's operator simulated
    assert sitting_scenario(plain, base) is base
