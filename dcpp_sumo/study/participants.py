"""User studies with the operator console: the ``STUDY.toml`` format, each participant's
plan of sittings (a practice scenario first, then the scenarios in a counterbalanced order)
and where a participant's study resumes. Pure: no SUMO, no server (the console plays the
sittings). Format, Latin square and resume: ``docs/study.md``.

::

    name = "ra-pilot"
    output = "runs/ra-pilot"                 # relative to this file
    practice = "scenarios/practice.toml"
    scenarios = ["scenarios/a.toml", "scenarios/b.toml", "scenarios/c.toml"]
    seats = ["participant"]                  # the console's seats in every sitting
    speed = 1.0                              # wall-clock pacing (1: real time)
    human_timeout_s = 90.0                   # optional: a request unanswered this long [s]
    strategy = "dcpp"
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from dcpp_sumo import validate
from dcpp_sumo.errors import InputError
from dcpp_sumo.fileio import read_input_text, write_json
from dcpp_sumo.run import folder as runs
from dcpp_sumo.run import strategies as registry
from dcpp_sumo.study.fleet import SEAT_NAME

if TYPE_CHECKING:
    from dcpp_sumo.study.scenario import Scenario

STUDY_KEYS = ("name", "output", "practice", "scenarios", "seats", "speed", "human_timeout_s",
              "strategy")  # fmt: skip
STUDY_JSON = "study.json"
"""The file of a sitting in its run folder: participant, position, order, practice."""
PARTICIPANT = re.compile(r"[A-Za-z0-9_-]{0,38}?(\d{1,6})")
"""A participant id ends in the participant's number (``P07``: 7), which picks the order."""
MAX_SCENARIOS = 26
MAX_SPEED = 1000.0


@dataclass(frozen=True)
class Study:
    """A validated ``STUDY.toml``: ``name``, the ``output`` folder, the ``practice`` scenario
    file, the ``scenarios`` (files, in the square's base order), the console's ``seats``,
    ``speed`` (wall-clock pacing), ``human_timeout_s`` [s] (None: the scenarios' own) and the
    ``strategy`` every sitting runs."""

    source: Path
    name: str
    output: Path
    practice: Path
    scenarios: tuple[Path, ...]
    seats: tuple[str, ...] = ("participant",)
    speed: float = 1.0
    human_timeout_s: float | None = None
    strategy: str = "dcpp"


@dataclass(frozen=True)
class Sitting:
    """One scenario of a participant's plan: the ``scenario`` file, its run ``folder``
    (``OUTPUT/<participant>/<position>_<scenario stem>``), ``practice`` (position 0: left out
    of ``operator fit``), ``position`` (0, then 1…n in the order played) and the participant's
    whole ``order`` (the scenario stems, practice first)."""

    participant: str
    scenario: Path
    folder: Path
    practice: bool
    position: int
    order: tuple[str, ...]

    def record(self) -> dict[str, Any]:
        """``study.json``'s content."""
        return {"schema": 1, "participant": self.participant, "position": self.position,
                "practice": self.practice, "scenario": self.scenario.stem,
                "order": list(self.order)}  # fmt: skip


def _file(value: Any, base: Path, source: Path, key: str) -> Path:
    path = (base / Path(validate.string(value, source, key)).expanduser()).resolve()
    if not path.is_file():
        raise validate.fail(source, key, f"file not found: {path}")
    return path


def load_study(path: str | Path) -> Study:
    """Read and validate a ``STUDY.toml`` (raises ``InputError("<file>: <key>: <reason>")``)."""
    path = Path(path).resolve()
    data = validate.read_toml(path)
    validate.check_keys(data, STUDY_KEYS, path, "")
    base = path.parent
    name = validate.string(data.get("name", path.stem), path, "name")
    out = validate.required(data, "output", path, "", "the folder the runs go to")
    output = (base / Path(validate.string(out, path, "output")).expanduser()).resolve()
    practice = _file(validate.required(data, "practice", path, "", "a scenario file"), base,
                     path, "practice")  # fmt: skip
    listed = validate.array(validate.required(data, "scenarios", path, "", "scenario files"),
                            path, "scenarios")  # fmt: skip
    if not 1 <= len(listed) <= MAX_SCENARIOS:
        raise validate.fail(path, "scenarios", f"give 1 to {MAX_SCENARIOS} scenario files")
    scenarios = tuple(_file(v, base, path, f"scenarios[{i}]") for i, v in enumerate(listed))
    stems = [practice.stem, *(s.stem for s in scenarios)]
    for i, stem in enumerate(stems[1:]):
        if stem in stems[: i + 1]:
            reason = f"{stem!r}: another scenario (or the practice) has that file name"
            raise validate.fail(path, f"scenarios[{i}]", reason)
    seats = validate.names(data.get("seats", ["participant"]), path, "seats", what="seat name")
    for i, seat in enumerate(seats):
        if not SEAT_NAME.fullmatch(seat):
            raise validate.fail(path, f"seats[{i}]", f"{seat!r}: 1 to 40 letters, digits, _ . -")
    if not seats:
        raise validate.fail(path, "seats", "empty (name at least one seat)")
    timeout = data.get("human_timeout_s")
    return Study(
        path, name, output, practice, scenarios, seats,
        validate.number(data.get("speed", 1.0), path, "speed", positive=True, at_most=MAX_SPEED),
        None if timeout is None else validate.number(timeout, path, "human_timeout_s",
                                                     positive=True),
        validate.choice(data.get("strategy", "dcpp"), registry.names(), path, "strategy",
                        "strategy"),
    )  # fmt: skip


def balanced_latin_square(n: int) -> list[list[int]]:
    """A balanced Latin square (Williams design) of ``n`` conditions: every condition once in
    every position, and every condition directly after every other equally often. ``n``
    rows for even ``n``; ``2n`` (the square and its mirror) for odd ``n``."""
    first = [0] + [(j + 1) // 2 if j % 2 else n - j // 2 for j in range(1, n)]
    rows = [[(c + r) % n for c in first] for r in range(n)]
    return rows + [row[::-1] for row in rows] if n % 2 else rows


def participant_number(participant: str) -> int:
    """The number a participant id ends in (``P07`` → 7); raises ``InputError``."""
    match = PARTICIPANT.fullmatch(participant) if isinstance(participant, str) else None
    if match is None:
        raise InputError(
            f"participant: {participant!r}: an id of letters, digits, _ or - that ends in the "
            "participant's number (P07): the order is counterbalanced over participant numbers"
        )
    return int(match.group(1))


def study_plan(study: Study, participant: str) -> list[Sitting]:
    """The sittings of ``participant``: the practice first, then the scenarios in row
    ``(number − 1) mod rows`` of :func:`balanced_latin_square` (participant 1 the first row)."""
    number = participant_number(participant)
    square = balanced_latin_square(len(study.scenarios))
    row = square[(number - 1) % len(square)]
    played = [study.practice, *(study.scenarios[i] for i in row)]
    order = tuple(p.stem for p in played)
    home = study.output / participant
    return [
        Sitting(participant, scenario, home / f"{pos}_{scenario.stem}", pos == 0, pos, order)
        for pos, scenario in enumerate(played)
    ]


def write_study_json(folder: Path, sitting: Sitting) -> Path:
    """``study.json`` of ``sitting`` in the run ``folder`` (write it before the run's
    ``summary.json``: a complete folder has both)."""
    return write_json(Path(folder) / STUDY_JSON, sitting.record())


def read_study_json(folder: Path) -> dict[str, Any] | None:
    """A run folder's ``study.json`` (None: the run was no study's sitting); raises
    ``InputError`` when it is not the JSON object :func:`write_study_json` writes."""
    path = Path(folder) / STUDY_JSON
    if not path.is_file():
        return None
    try:
        data = json.loads(read_input_text(path))
    except ValueError as exc:
        raise InputError(f"{path}: not valid JSON ({exc})") from exc
    if not isinstance(data, dict) or not isinstance(data.get("practice"), bool):
        raise InputError(f"{path}: practice: expected true or false")
    return data


def next_unfinished(plan: Sequence[Sitting]) -> Sitting | None:
    """The first sitting of ``plan`` whose run folder is not complete (no ``summary.json``):
    where a participant's study resumes; None when every sitting is done."""
    return next((s for s in plan if not runs.is_complete(s.folder)), None)


def sitting_scenario(study: Study, scenario: Scenario) -> Scenario:
    """``scenario`` as a sitting of ``study`` plays it: the study's ``human_timeout_s`` (when
    given) for its seats, and the study's ``seats`` when its operator is a person
    (``policy = "human"``) and it names none."""
    from dcpp_sumo.operators.remote_operator import HUMAN

    ops = scenario.fleet.operators
    if study.human_timeout_s is not None:
        ops = replace(ops, human_timeout_s=study.human_timeout_s)
    if scenario.operator.policy == HUMAN and not ops.seats:
        ops = replace(ops, seats=study.seats)
    if ops == scenario.fleet.operators:
        return scenario
    setup = replace(scenario.fleet, operators=ops, given=scenario.fleet.given | {"operators"})
    return replace(scenario, fleet=setup)
