"""Writing the report: ``report.html`` (one self-contained file, images embedded), ``report.md``
with PNGs beside it, and every table as CSV and parquet under ``tables/``."""

from __future__ import annotations

import base64
import html
import logging
import math
import multiprocessing
import os
import re
import shutil
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from dcpp_sumo import __version__
from dcpp_sumo.errors import InputError
from dcpp_sumo.fileio import Kind, atomic_dir
from dcpp_sumo.report import exposure, figures, staffing, statistics, tables
from dcpp_sumo.report.data import Collected, RunRef, collect, strategies_in

log = logging.getLogger(__name__)

FORMATS = ("html", "md")
CSS = """
body { font-family: sans-serif; max-width: 1100px; margin: 2em auto; color: #222; }
table { border-collapse: collapse; margin: 0.5em 0 1.5em; font-size: 13px; }
th, td { border: 1px solid #ccc; padding: 3px 7px; text-align: right; }
th { background: #f0f0f0; } td:first-child, th:first-child { text-align: left; }
td.bad { background: #d62728; color: white; font-weight: bold; }
p.headline { font-size: 1.15em; background: #f6f8fa; padding: 0.8em;
             border-left: 4px solid #2ca02c; }
div.wide { overflow-x: auto; }
img { max-width: 100%; border: 1px solid #ddd; margin: 0.5em 0; }
"""
ALWAYS_RED = frozenset({"teleports", "traffic.teleports"})
"""Columns whose non-zero values are shown in red (they must be 0)."""
MORE_THAN_BASELINE = {
    "collisions": "collisions_vs_baseline",
    "ego_collisions": "ego_collisions_vs_baseline",
    "traffic.collisions": "vs_baseline.collisions",
    "traffic.ego_collisions": "vs_baseline.ego_collisions",
}
"""A count → the column of its difference to the baseline of the same cases: both are red
where the difference is above 0 (more than the baseline)."""
RED_ABOVE_ZERO = frozenset({*MORE_THAN_BASELINE.values(), "cases_more_collisions"})


@dataclass(frozen=True)
class Section:
    title: str
    text: str = ""
    table: pd.DataFrame | None = None
    table_name: str = ""
    figure: Path | None = None
    links: tuple[tuple[str, str], ...] = ()  # (column, href pattern with {value}) for HTML
    md_links: tuple[tuple[str, str], ...] = ()  # the same for markdown
    table_id: str = ""
    write_table: bool = True  # written under tables/ (a case page's is not)
    animation: Path | None = None  # a GIF shown instead of ``figure`` in HTML (linked in md)


def _cell(value) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return "" if math.isnan(value) else f"{value:,.2f}".rstrip("0").rstrip(".")
    if value is None:
        return ""
    return str(value)


def _positive(value) -> bool:
    return (
        isinstance(value, int | float)
        and not isinstance(value, bool)
        and value == value
        and (value > 0)
    )


def red(column: str, value, row: dict) -> bool:
    """Whether a cell is shown in red: teleports at all; collisions where they are more than
    the baseline's of the same cases (the count and its difference)."""
    if column in ALWAYS_RED:
        return _positive(value) or (isinstance(value, int | float) and value < 0)
    if column in RED_ABOVE_ZERO:
        return _positive(value)
    if column in MORE_THAN_BASELINE:
        return _positive(row.get(MORE_THAN_BASELINE[column]))
    return False


def html_table(frame: pd.DataFrame, table_id: str, links: Sequence[tuple[str, str]] = ()) -> str:
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in frame.columns)
    hrefs = dict(links)
    body = []
    for row in frame.to_dict("records"):
        cells = []
        for column, value in row.items():
            cls = ' class="bad"' if red(column, value, row) else ""
            text = html.escape(_cell(value))
            if column in hrefs and text:
                href = html.escape(hrefs[column].format(value=value), quote=True)
                text = f'<a href="{href}">{text}</a>'
            cells.append(f"<td{cls}>{text}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    rows = "".join(body)
    return (
        f'<div class="wide"><table id="{table_id}"><thead><tr>{head}</tr></thead>'
        f"<tbody>{rows}</tbody></table></div>"
    )


MD_SPECIAL = re.compile(r"([\\`*_\[\]<>|])")
"""Characters that change the meaning of inline markdown (ids may hold any of them)."""


MD_PROSE = re.compile(r"([\\`*\[\]<>|]|(?<![A-Za-z0-9])_|_(?![A-Za-z0-9]))")
"""The same in prose and headers, but for an underscore inside a word (``p95_wait_s``), which
CommonMark leaves alone."""


def md_escape(text: object, special: re.Pattern = MD_SPECIAL) -> str:
    """``text`` on one line with markdown's inline specials backslash-escaped (a value from
    the runs, ``<script>`` or ``|``, stays text in every markdown viewer)."""
    return special.sub(r"\\\1", " ".join(str(text).splitlines()))


def _md_text(text: object) -> str:
    """:func:`md_escape` for prose, titles and headers (:data:`MD_PROSE`)."""
    return md_escape(text, MD_PROSE)


def _md_table(frame: pd.DataFrame, links: Sequence[tuple[str, str]] = ()) -> str:
    hrefs = dict(links)
    lines = [
        "| " + " | ".join(_md_text(c) for c in frame.columns) + " |",
        "|" + "---|" * len(frame.columns),
    ]
    for row in frame.to_dict("records"):
        cells = []
        for column, value in row.items():
            text = md_escape(_cell(value))
            if column in hrefs and text:
                text = f"[{text}]({hrefs[column].format(value=value)})"
            cells.append(text)
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


@dataclass(frozen=True)
class Options:
    """What a report is made with besides its runs."""

    baseline: str = "baseline"
    near_radius: float = exposure.NEAR_RADIUS
    ci_half_width: float = tables.CI_HALF_WIDTH


CASES_DIR = "cases"


def case_name(case: int) -> str:
    """A case page's name without suffix: ``case-007``."""
    return f"case-{case:03d}"


def _impact_text(options: Options) -> str:
    return (
        "Time loss of every vehicle but the ego and the obstacles (SUMO's tripinfo), matched "
        "per vehicle id with the baseline run of the same case; mean over the runs with a "
        f"{statistics.METHODS[statistics.METHOD]} 95 % confidence interval (ci_method; "
        "ci_coverage: the coverage benchmarks/bench_interval_coverage.py measured for it at "
        "that many runs and that sample skewness, docs/statistics.md; ci_reach_runs: the runs "
        "at which it covered 95 % there). Near: the vehicles whose route passes within "
        f"{options.near_radius:g} m of the obstacle (or that were seen on its edge); far: the "
        "rest, whose difference is the noise of the simulation. Noise floor: the 95th "
        "percentile of what as many far vehicles drawn at random lose together, scaled for a "
        "correlation fitted on grid_town (mean over runs, draw by draw); within_noise: the "
        "near difference is no larger (one "
        "verdict per strategy, unadjusted). runs_needed: paired runs for a 95 % CI half-width "
        f"of {options.ci_half_width:g} s, the smallest n with t(0.975, n − 1) · s / √n ≤ "
        f"{options.ci_half_width:g}, s the standard deviation of the runs' differences, and "
        "at least the runs at which the interval covered 95 % at the sample's skewness "
        "(inf: none of the benchmark's up to 50). Affected: extra delay above 5 s. "
        "Throughput: vehicles on the obstacles' edges per hour of blockage."
    )


SAFETY_TEXT = (
    "SUMO's drivers collide at some junctions whatever the ego does: collisions counts every "
    "record of SUMO's collision output (the ego's included), collisions_vs_baseline the runs' "
    "collisions less those of the baseline run of the same case (red: more than the baseline), "
    "cases_more_collisions the cases where the strategy had more. ego_collisions: the ego's "
    "own contacts (SUMO's and the geometric check's, docs/runs.md). SSM conflicts: minimum TTC "
    "below 3 s during the blockage."
)


def _staffing_text() -> str:
    return (
        "A sweep over operators.count: one curve per fleet (a strategy that asks the control "
        "centre and the other swept values), one point per staffing (labels: operators on "
        "duty), against operators per 100 automated vehicles in service (their mean number in "
        "the network). Waits for an operator are pooled over the replicates' requests (a "
        "request never assigned counts with its wait until it was withdrawn or the run ended); "
        f"within_{staffing.WAIT_TARGET:g}s: the share of the requests an operator took within "
        f"{staffing.WAIT_TARGET:g} s. Their intervals are percentile intervals of nominal "
        "95 % over bootstrap resamples of whole runs (their coverage not measured); the time "
        "loss against the baseline of the same case, the automated vehicles' blocked time per "
        "hour in service and the operators' utilisation are means over the runs with "
        f"{statistics.METHODS[statistics.METHOD]} 95 % intervals (mean_ci_method; their "
        "coverage: docs/statistics.md)."
    )


def _staffing_section(data: Collected, folder: Path) -> tuple[list[str], list[Section]]:
    """The staffing curves, their table and headline sentences (nothing without them)."""
    if not staffing.applies(data):
        return [], []
    frame, draws = staffing.curves(data)
    keys = ["strategy", *staffing.fleet_keys(data)]
    figure = figures.staffing_curves(frame, keys, staffing.WAIT_TARGET, folder / "staffing.png")
    section = Section("Staffing", _staffing_text(), staffing.table(frame, keys), "staffing",
                      figure, table_id="staffing")  # fmt: skip
    return staffing.sentences(frame, draws, keys), [section]


def _sections(data: Collected, folder: Path, options: Options,
              rendered: dict | None = None) -> tuple[list[str], list[Section]]:  # fmt: skip
    summary = tables.by_strategy(data, options.ci_half_width)
    safety = tables.safety(data)
    strategies = strategies_in(data.table, tables.STRATEGY_ORDER)
    sections = [
        Section(
            "Traffic impact by strategy",
            _impact_text(options),
            summary,
            "by_strategy",
            figures.delay_boxplot(data, strategies, folder / "extra_delay.png"),
            table_id="headline",
        ),
        Section("Collisions caused", SAFETY_TEXT, safety, "safety"),
    ]
    pages = data.kind == "sweep"
    case_table = tables.cases(data, options.baseline, options.ci_half_width)
    if pages and not case_table.empty:
        sections.append(
            Section(
                "Cases",
                "One row per case and strategy (means over a case's replicates); the case "
                "number links to the case's page (its runs, time-space diagram and executed "
                "path). Red: more collisions than the baseline of the case. "
                + tables.verdicts_text(case_table),
                case_table,
                "cases",
                links=(("case", f"{CASES_DIR}/case-{{value:03d}}.html"),),
                md_links=(("case", f"{CASES_DIR}/case-{{value:03d}}.md"),),
            )
        )
    sections += [
        Section(
            "The ego",
            "Times in simulation seconds (planning: wall clock). Resolution: "
            "from blocked to autonomous again.",
            tables.ego_table(data),
            "ego",
        ),
        Section("ODD modifications used", "", tables.odd_usage(data), "odd_modifications"),
    ]
    sections += _showcase_sections(data, folder, rendered or {})
    city = figures.city_map(data, folder / "city_map.png")
    if city is not None:
        sections.append(
            Section(
                "Obstacle locations",
                "Mean time-loss difference against the baseline of the vehicles near the "
                "obstacle at each location (blue: less than the baseline, red: more); crosses: "
                "locations where a DCPP run did not resolve; labels: the case numbers.",
                figure=city,
            )
        )
    for key, frame in tables.sensitivity(data).items():
        name = "sensitivity_" + key.replace(".", "_")
        sections.append(
            Section(
                f"Sensitivity to {key}",
                "",
                frame,
                name,
                figures.sensitivity_plot(key, frame, folder / f"{name}.png"),
            )
        )
    sections.append(Section("Runs", _runs_text(data), data.table, "runs"))
    text = tables.headline_sentences(summary, safety, options.near_radius, options.ci_half_width,
                                     case_table if pages else None)  # fmt: skip
    staffing_text, staffing_sections = _staffing_section(data, folder)
    return staffing_text + text, staffing_sections + sections


def _figure(rendered: dict[str, Path | None], name: str, draw, out: Path) -> Path | None:
    """A figure drawn for a case page already (copied), or drawn now."""
    if name in rendered:
        if rendered[name] is None:
            return None
        shutil.copyfile(rendered[name], out)
        return out
    return draw(out)


def _showcase_sections(data: Collected, folder: Path, rendered: dict) -> list[Section]:
    first = _showcase(data)
    if not first:
        return []
    done = rendered.get(min(r.combination for r in first), {})
    pages = " Every case has its own: see Cases." if data.kind == "sweep" else ""
    text = "One case, every strategy: vehicles on the obstacle's lane coloured by speed."
    out = [
        Section(
            "Time-space diagram of the blocked lane",
            text + pages,
            figure=_figure(
                done,
                "time_space",
                lambda p: figures.time_space(first, p),
                folder / "time_space.png",
            ),
        )
    ]
    dcpp = next((r for r in first if r.strategy == "dcpp"), None)
    picture = (
        _figure(done, "scene", lambda p: figures.scene(dcpp, p), folder / "scene.png")
        if dcpp is not None
        else None
    )
    if picture is not None:
        out.append(
            Section(
                "The executed path",
                "The path the ego drove (red) over the candidates it was offered.",
                figure=picture,
            )
        )
    from dcpp_sumo.report import animation

    made = animation.animate(first, folder / "animation.gif", folder / "animation_still.png")
    if made is not None:
        gif, still = made
        text = (
            "The blockage from above, wait beside dcpp at the same simulated times: the ego "
            "and its path so far in the strategy's colour, the obstacle black, the other "
            f"vehicles grey (every {animation.FRAME_STEP:g} s, {animation.SPEED_UP:g} × real "
            "time; the still is its middle frame)."
        )
        out.append(Section("The blockage over time", text, figure=still, animation=gif))
    return out


def _runs_text(data: Collected) -> str:
    text = f"{len(data.table)} runs read from {data.source}."
    if data.skipped:
        names = ", ".join(ref.run_id for ref, _ in data.skipped)
        text += (f" {len(data.skipped)} of them could not be read and count as failed "
                 f"(status \"failed\", error \"unreadable: ...\"): {names}.")  # fmt: skip
    return text


def _first_replicate(refs: Sequence[RunRef]) -> list[RunRef]:
    """The runs of a case's first combination (its first replicate)."""
    first = min(r.combination for r in refs)
    return [r for r in refs if r.combination == first]


def _showcase(data: Collected):
    """The runs of one combination for the time-space diagram: the first whose dcpp run was
    resolved, else the first."""
    by_combination: dict[int, list] = {}
    for ref in data.refs:
        by_combination.setdefault(ref.combination, []).append(ref)
    if not by_combination:
        return None
    status = dict(zip(data.table["run_id"], data.table["status"], strict=False))
    for refs in by_combination.values():
        if any(r.strategy == "dcpp" and status.get(r.run_id) == "resolved" for r in refs):
            return refs
    return next(iter(by_combination.values()))


# --- case pages ------------------------------------------------------------------------------

CASE_COLUMNS = (
    "strategy", "replicate", "seed", "status", "vs_baseline.time_loss_diff_s", "near.vehicles",
    "near.diff_s", "far.vehicles", "far.diff_s", "noise_floor_s", "within_noise",
    "traffic.collisions", "vs_baseline.collisions", "traffic.ego_collisions",
    "vs_baseline.ego_collisions", "ego.resolution_s", "odd_parameters", "run_id",
)  # fmt: skip
"""The columns of a case page's table of runs (those present)."""


def draw_case(job: tuple[Sequence[RunRef], Path]) -> dict[str, Path | None]:
    """A case's figures (its first replicate's runs) into ``folder``: the time-space diagram
    and the executed path of its ``dcpp`` run (None: nothing to draw)."""
    first, folder = job
    folder.mkdir(parents=True, exist_ok=True)
    drawn = {"time_space": figures.time_space(first, folder / "time_space.png")}
    dcpp = next((r for r in first if r.strategy == "dcpp"), None)
    drawn["scene"] = figures.scene(dcpp, folder / "scene.png") if dcpp is not None else None
    return drawn


PARALLEL_FROM = 8
"""Case pages are drawn in a pool of processes from this many cases on (on several CPUs)."""
CASES_PER_WORKER = 4


def _cpus() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def _draw_cases(jobs: list[tuple[Sequence[RunRef], Path]]) -> list[dict[str, Path | None]]:
    """:func:`draw_case` of every job: in spawned processes when there are many and several
    CPUs (matplotlib draws one figure at a time), else here."""
    workers = min(_cpus(), 8, len(jobs) // CASES_PER_WORKER)
    if len(jobs) < PARALLEL_FROM or workers < 2:
        return [draw_case(job) for job in jobs]
    context = multiprocessing.get_context("spawn")
    try:
        with ProcessPoolExecutor(workers, mp_context=context) as pool:
            return list(pool.map(draw_case, jobs, chunksize=max(1, len(jobs) // (4 * workers))))
    except (OSError, BrokenProcessPool) as exc:
        log.warning("case pages drawn in this process (no process pool: %s)", exc)
        return [draw_case(job) for job in jobs]


def _case_page(data: Collected, case: int, refs: Sequence[RunRef], drawn: dict) -> tuple:
    """The title, the text and the sections of one case's page (its figures drawn)."""
    t = data.table
    rows = t[t["case"] == case]
    values = ", ".join(f"{k} = {rows[k].iloc[0]}" for k in data.params if k in rows)
    columns = [c for c in CASE_COLUMNS if c in rows.columns]
    if "replicate" in columns and rows["replicate"].nunique() < 2:
        columns.remove("replicate")
    runs_text = (
        "Each run against the baseline run of its replicate (the same seed). The noise floor "
        "and within_noise_unadjusted are each run's own, not adjusted for the many runs and "
        "cases compared (the report's cases table holds the adjusted verdicts)."
    )
    table = rows[columns].reset_index(drop=True)
    table = table.rename(columns={"within_noise": "within_noise_unadjusted"})
    sections = [Section("Runs", runs_text, table, case_name(case), write_table=False)]
    more = " (the first replicate)" if rows["combination"].nunique() > 1 else ""
    if drawn["time_space"] is not None:
        text = f"Vehicles on the obstacle's lane coloured by speed{more}."
        sections.append(
            Section("Time-space diagram of the blocked lane", text, figure=drawn["time_space"])
        )
    if drawn["scene"] is not None:
        text = f"The path the ego drove (red) over the candidates it was offered{more}."
        sections.append(Section("The executed path", text, figure=drawn["scene"]))
    return f"Case {case}", values or "The only case.", sections


def _write_cases(data: Collected, tmp: Path, formats: Sequence[str], report_title: str) -> dict:
    """Every case's page (``cases/case-NNN.html`` and ``.md``); the figures drawn, by the
    first combination of their case."""
    cases = data.cases()
    jobs = [(_first_replicate(refs), tmp / CASES_DIR / case_name(c)) for c, refs in cases.items()]
    figures_of = dict(zip(cases, _draw_cases(jobs), strict=True))
    for case, refs in cases.items():
        name = case_name(case)
        title, text, sections = _case_page(data, case, refs, figures_of[case])
        title = f"{report_title}: {title}"
        if "html" in formats:
            back = "<p><a href='../report.html'>← the report</a></p>"
            _write_html(tmp / CASES_DIR / f"{name}.html", title, text, sections, back,
                        base=tmp / CASES_DIR)  # fmt: skip
        if "md" in formats:
            write_md(tmp / CASES_DIR / f"{name}.md", title, text, sections,
                      "[← the report](../report.md)", base=tmp / CASES_DIR)  # fmt: skip
    return {min(r.combination for r in cases[c]): figures_of[c] for c in cases}


# --- writing ---------------------------------------------------------------------------------


def _sentences(headline: str | Sequence[str]) -> list[str]:
    return [headline] if isinstance(headline, str) else list(headline)


def _write_html(path: Path, title: str, headline: str | Sequence[str],
                sections: Sequence[Section], nav: str = "",
                base: Path | None = None) -> None:  # fmt: skip
    headline = " ".join(_sentences(headline))
    parts = [
        f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>"
        f"{html.escape(title)}</title><style>{CSS}</style></head><body>",
        nav,
        f"<h1>{html.escape(title)}</h1>",
        f"<p class='headline'>{html.escape(headline)}</p>",
    ]
    for s in sections:
        parts.append(f"<h2>{html.escape(s.title)}</h2>")
        if s.text:
            parts.append(f"<p>{html.escape(s.text)}</p>")
        if s.animation is not None:
            data = base64.b64encode(s.animation.read_bytes()).decode()
            parts.append(f"<img class='animation' alt='{html.escape(s.title)}' "
                         f"src='data:image/gif;base64,{data}'>")  # fmt: skip
        elif s.figure is not None:
            data = base64.b64encode(s.figure.read_bytes()).decode()
            parts.append(f"<img alt='{html.escape(s.title)}' src='data:image/png;base64,{data}'>")
        if s.table is not None and s.table_name != "runs":
            parts.append(html_table(s.table, s.table_id or s.table_name, s.links))
        elif s.table is not None:
            parts.append(f"<p>The per-run table is in tables/{s.table_name}.csv and .parquet.</p>")
    parts.append(f"<p><small>dcpp_sumo {__version__}</small></p></body></html>")
    path.write_text("\n".join(parts), encoding="utf-8")


def write_md(path: Path, title: str, headline: str | Sequence[str],
              sections: Sequence[Section], nav: str = "",
              base: Path | None = None) -> None:  # fmt: skip
    """The markdown: the headline one sentence a line (one paragraph), then the sections."""
    sentences = [_md_text(t) for t in _sentences(headline)]
    parts = ([nav, ""] if nav else []) + [f"# {_md_text(title)}", "", *sentences, ""]
    for s in sections:
        parts += [f"## {_md_text(s.title)}", ""]
        if s.text:
            parts += [_md_text(s.text), ""]
        if s.figure is not None:
            link = s.figure.relative_to(base) if base is not None else s.figure.name
            parts += [f"![{_md_text(s.title)}]({Path(link).as_posix()})", ""]
        if s.animation is not None:
            link = s.animation.relative_to(base) if base is not None else s.animation.name
            parts += [f"[The animation]({Path(link).as_posix()})", ""]
        if s.table is not None and s.table_name != "runs":
            parts += [_md_table(s.table, s.md_links), ""]
        elif s.table is not None:
            parts += [f"The per-run table: `tables/{s.table_name}.csv` and `.parquet`.", ""]
    path.write_text("\n".join(parts), encoding="utf-8")


def _write_tables(tmp: Path, sections: Sequence[Section], data: Collected) -> None:
    (tmp / "tables").mkdir()
    for s in sections:
        if s.table is not None and s.write_table:
            s.table.to_csv(tmp / "tables" / f"{s.table_name}.csv", index=False)
            s.table.astype(
                {c: str for c in s.table.columns if s.table[c].dtype == object}
            ).to_parquet(tmp / "tables" / f"{s.table_name}.parquet", index=False)
    data.delays.to_parquet(tmp / "tables" / "extra_delays.parquet", index=False)


REPORT = Kind("report", legacy=(("tables/extra_delays.parquet",),))
"""A report folder (``--force`` replaces only one of these)."""


def _check_options(formats: Sequence[str], options: Options) -> None:
    unknown = [f for f in formats if f not in FORMATS]
    if unknown or not formats:
        raise InputError(f"--format: {','.join(formats)}: expected html and/or md")
    for name, value in (("--near-radius", options.near_radius),
                        ("--ci-half-width", options.ci_half_width)):  # fmt: skip
        if not isinstance(value, int | float) or not math.isfinite(value) or value <= 0:
            raise InputError(f"{name}: must be a number > 0 [m or s], got {value!r}")


def build_report(
    folder: Path,
    out: Path,
    formats: Sequence[str] = FORMATS,
    baseline: str = "baseline",
    force: bool = False,
    near_radius: float = exposure.NEAR_RADIUS,
    ci_half_width: float = tables.CI_HALF_WIDTH,
) -> Path:
    """Read the runs under ``folder`` and write the report into ``out`` (atomically): the
    report, its tables and figures and, for a sweep, a page per case under ``cases/``."""
    options = Options(baseline, near_radius, ci_half_width)
    _check_options(formats, options)
    if out.exists() and not force:
        raise InputError(f"{out}: exists already (choose another --out or use --force)")
    data = collect(folder, baseline, near_radius)
    title = f"Traffic impact: {Path(folder).resolve().name}"
    with atomic_dir(out, replace=force, kind=REPORT, inputs=[folder]) as tmp:
        drawn = _write_cases(data, tmp, formats, title) if data.kind == "sweep" else {}
        headline, sections = _sections(data, tmp, options, drawn)
        _write_tables(tmp, sections, data)
        if "html" in formats:
            _write_html(tmp / "report.html", title, headline, sections)
        if "md" in formats:
            write_md(tmp / "report.md", title, headline, sections)
    return out
