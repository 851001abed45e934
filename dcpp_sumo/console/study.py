"""``dcpp-sumo console --study STUDY.toml --participant ID`` (:func:`run_study`): a
participant's sittings (``study.participants``: the practice, then the scenarios in the order
of the participant's row of the Latin square) played one after another on one page, with a
pause page between them; it resumes at the first unfinished sitting (``docs/study.md``).

A sitting cut short (Ctrl-C, the page closed) is not finished: its folder is kept beside as
``<folder>.interrupted`` (``-2``, ``-3``, … when that exists) and the sitting is played again
next time.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from dcpp_sumo.console import protocol
from dcpp_sumo.console.live import Options
from dcpp_sumo.console.runner import ConsoleHost, Serving, for_people, interrupts
from dcpp_sumo.errors import InputError
from dcpp_sumo.study import participants as p
from dcpp_sumo.study.scenario import load_scenario


def _set_aside(folder: Path) -> Path:
    """Move a sitting's folder that was cut short out of the way; where it went."""
    target, n = folder.with_name(folder.name + ".interrupted"), 1
    while target.exists():
        n += 1
        target = folder.with_name(f"{folder.name}.interrupted-{n}")
    folder.rename(target)
    return target


def _wait_for_continue(host: ConsoleHost, text: str) -> bool:
    """Show the pause page (``text``: the ``pause`` message) until a page answers
    ``continue``; False when the study is stopped meanwhile (Ctrl-C)."""
    hub = host.hub
    hub.pause(text)
    while not hub.stopping.is_set():
        item = hub.wait(0.2)
        if item is None:
            continue
        if item.message["type"] == "continue":
            return True
        hub.notice(protocol.encode("refused", request=item.message.get("request"),
                                   reason="the next scenario has not begun"),
                   item.connection)  # fmt: skip
    return False


def _play(host: ConsoleHost, study: p.Study, participant: str, todo: Sequence[p.Sitting],
          plan: Sequence[p.Sitting], options: Options, strategy: str | None,
          command: Sequence[str]) -> None:  # fmt: skip
    """Each sitting of ``todo`` after its pause page, until one is cut short."""
    for sitting in todo:
        scenario = p.sitting_scenario(study, for_people(load_scenario(sitting.scenario),
                                                        study.seats))  # fmt: skip
        pause = protocol.encode(
            "pause", participant=participant, position=sitting.position,
            sittings=len(plan), practice=sitting.practice, scenario=scenario.name,
            description=scenario.description,
        )  # fmt: skip
        if not _wait_for_continue(host, pause):
            break

        def prepare(tmp: Path, s: p.Sitting = sitting) -> None:
            p.write_study_json(tmp, s)

        summary, why = host.sitting(scenario, sitting.folder, strategy or study.strategy,
                                    options, command, prepare)  # fmt: skip
        if why:
            kept = _set_aside(sitting.folder)
            host.say(f"console: sitting {sitting.position} cut short ({why}): kept in "
                     f"{kept}/; it is played again next time")  # fmt: skip
            break
        host.say(f"console: sitting {sitting.position} ({scenario.name}): "
                 f"{summary['status']}; wrote {sitting.folder}/")  # fmt: skip


def run_study(study_file: Path, participant: str, out: Path | None, options: Options,
              serving: Serving, strategy: str | None = None,
              command: Sequence[str] = ()) -> int:  # fmt: skip
    """Play ``participant``'s unfinished sittings of the study; the exit code (0 when the
    participant has finished, 130 when stopped with Ctrl-C)."""
    study = p.load_study(study_file)
    if out is not None:
        study = replace(study, output=out)
    plan = p.study_plan(study, participant)
    first = p.next_unfinished(plan)
    if first is None:
        print(f"console: {participant} has finished {study.name} ({len(plan)} sittings)")
        return 0
    todo = plan[plan.index(first) :]
    paced = replace(options, speed=study.speed)  # the study's pace
    host = ConsoleHost(study.seats, serving)
    host.say(f"console: study {study.name}, participant {participant}: sitting "
             f"{first.position + 1} of {len(plan)} next ({', '.join(first.order)})")  # fmt: skip
    host.say(f"console: open {host.url}")
    try:
        with interrupts(host.hub, host.say):
            _play(host, study, participant, todo, plan, paced, strategy, command)
    except InputError:
        host.close(protocol.encode("end", status="failed", message="the study stopped"))
        raise
    left = p.next_unfinished(plan)
    done = left is None
    host.close(protocol.encode(
        "end", status="finished" if done else "paused",
        message="Thank you: the study is over." if done
        else "The study is paused; it resumes at the next unfinished scenario.",
    ))  # fmt: skip
    if not done:
        host.say(f"console: {participant} resumes at sitting {left.position} next time")
    return 130 if not done and host.hub.stopping.is_set() else 0
