"""Writing the report: ``report.html`` (one self-contained file, images embedded), ``report.md``
with PNGs beside it, and every table as CSV and parquet under ``tables/``."""

from __future__ import annotations

import base64
import html
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from dcpp_sumo import __version__
from dcpp_sumo.errors import InputError
from dcpp_sumo.fileio import atomic_dir
from dcpp_sumo.report import figures, tables
from dcpp_sumo.report.data import Collected, collect, strategies_in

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
RED_COLUMNS = ("collisions", "traffic.collisions", "teleports", "traffic.teleports")
"""Columns whose non-zero values are shown in red (they must be 0)."""


@dataclass(frozen=True)
class Section:
    title: str
    text: str = ""
    table: pd.DataFrame | None = None
    table_name: str = ""
    figure: Path | None = None


def _cell(value) -> str:
    if isinstance(value, float):
        return "" if math.isnan(value) else f"{value:,.2f}".rstrip("0").rstrip(".")
    return str(value)


def _html_table(frame: pd.DataFrame, table_id: str) -> str:
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in frame.columns)
    body = []
    for row in frame.itertuples(index=False):
        cells = []
        for column, value in zip(frame.columns, row, strict=True):
            bad = (
                column in RED_COLUMNS
                and isinstance(value, int | float)
                and value
                and value == value
            )
            cls = ' class="bad"' if bad else ""
            cells.append(f"<td{cls}>{html.escape(_cell(value))}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    rows = "".join(body)
    return (
        f'<div class="wide"><table id="{table_id}"><thead><tr>{head}</tr></thead>'
        f"<tbody>{rows}</tbody></table></div>"
    )


MD_SPECIAL = re.compile(r"([\\`*_\[\]<>|])")
"""Characters that change the meaning of inline markdown (ids may hold any of them)."""


def _md_escape(text: str) -> str:
    """``text`` with markdown's inline specials backslash-escaped."""
    return MD_SPECIAL.sub(r"\\\1", text)


def _md_table(frame: pd.DataFrame) -> str:
    lines = [
        "| " + " | ".join(str(c) for c in frame.columns) + " |",
        "|" + "---|" * len(frame.columns),
    ]
    for row in frame.itertuples(index=False):
        lines.append("| " + " | ".join(_md_escape(_cell(v)) for v in row) + " |")
    return "\n".join(lines)


def _sections(data: Collected, folder: Path) -> tuple[str, list[Section]]:
    summary = tables.by_strategy(data)
    strategies = strategies_in(data.table, tables.STRATEGY_ORDER)
    sections = [
        Section(
            "Traffic impact by strategy",
            "Time loss of every vehicle but the ego and the obstacles (SUMO's tripinfo), "
            "matched per vehicle id with the baseline run of the same case; mean over the "
            "runs with a bootstrap 95 % confidence interval. Affected: extra delay above "
            "5 s. Throughput: vehicles on the obstacles' edges per hour of blockage. SSM "
            f"conflicts: minimum TTC below {3.0:g} s during the blockage.",
            summary,
            "by_strategy",
            figures.delay_boxplot(data, strategies, folder / "extra_delay.png"),
        ),
        Section(
            "The ego",
            "Times in simulation seconds (planning: wall clock). Resolution: "
            "from blocked to autonomous again.",
            tables.ego_table(data),
            "ego",
        ),
        Section("ODD modifications used", "", tables.odd_usage(data), "odd_modifications"),
    ]
    first = _showcase(data)
    if first:
        sections.append(
            Section(
                "Time-space diagram of the blocked lane",
                "One case, every strategy: vehicles on the obstacle's lane coloured by speed.",
                figure=figures.time_space(first, folder / "time_space.png"),
            )
        )
        dcpp = next((r for r in first if r.strategy == "dcpp"), None)
        if dcpp is not None:
            picture = figures.scene(dcpp, folder / "scene.png")
            if picture is not None:
                sections.append(
                    Section(
                        "The executed path",
                        "The path the ego drove (red) over the candidates it was offered.",
                        figure=picture,
                    )
                )
    city = figures.city_map(data, folder / "city_map.png")
    if city is not None:
        sections.append(
            Section(
                "Obstacle locations",
                "Mean traffic time loss against the "
                "baseline caused by the blockage at each location.",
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
    return tables.headline(summary), sections


def _runs_text(data: Collected) -> str:
    text = f"{len(data.table)} runs read from {data.source}."
    if data.skipped:
        names = ", ".join(ref.run_id for ref, _ in data.skipped)
        text += (f" {len(data.skipped)} of them could not be read and count as failed "
                 f"(status \"failed\", error \"unreadable: ...\"): {names}.")  # fmt: skip
    return text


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


def _write_html(path: Path, title: str, headline: str, sections: Sequence[Section]) -> None:
    parts = [
        f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>"
        f"{html.escape(title)}</title><style>{CSS}</style></head><body>",
        f"<h1>{html.escape(title)}</h1>",
        f"<p class='headline'>{html.escape(headline)}</p>",
    ]
    for i, s in enumerate(sections):
        parts.append(f"<h2>{html.escape(s.title)}</h2>")
        if s.text:
            parts.append(f"<p>{html.escape(s.text)}</p>")
        if s.figure is not None:
            data = base64.b64encode(s.figure.read_bytes()).decode()
            parts.append(f"<img alt='{html.escape(s.title)}' src='data:image/png;base64,{data}'>")
        if s.table is not None and s.table_name != "runs":
            parts.append(_html_table(s.table, "headline" if i == 0 else s.table_name))
        elif s.table is not None:
            parts.append(f"<p>The per-run table is in tables/{s.table_name}.csv and .parquet.</p>")
    parts.append(f"<p><small>dcpp_sumo {__version__}</small></p></body></html>")
    path.write_text("\n".join(parts), encoding="utf-8")


def _write_md(path: Path, title: str, headline: str, sections: Sequence[Section]) -> None:
    parts = [f"# {title}", "", headline, ""]
    for s in sections:
        parts += [f"## {s.title}", ""]
        if s.text:
            parts += [s.text, ""]
        if s.figure is not None:
            parts += [f"![{s.title}]({s.figure.name})", ""]
        if s.table is not None and s.table_name != "runs":
            parts += [_md_table(s.table), ""]
        elif s.table is not None:
            parts += [f"The per-run table: `tables/{s.table_name}.csv` and `.parquet`.", ""]
    path.write_text("\n".join(parts), encoding="utf-8")


def build_report(
    folder: Path,
    out: Path,
    formats: Sequence[str] = FORMATS,
    baseline: str = "baseline",
    force: bool = False,
) -> Path:
    """Read the runs under ``folder`` and write the report into ``out`` (atomically)."""
    unknown = [f for f in formats if f not in FORMATS]
    if unknown or not formats:
        raise InputError(f"--format: {','.join(formats)}: expected html and/or md")
    if out.exists() and not force:
        raise InputError(f"{out}: exists already (choose another --out or use --force)")
    data = collect(folder, baseline)
    title = f"Traffic impact: {Path(folder).resolve().name}"
    with atomic_dir(out, replace=force) as tmp:
        headline, sections = _sections(data, tmp)
        (tmp / "tables").mkdir()
        for s in sections:
            if s.table is not None:
                s.table.to_csv(tmp / "tables" / f"{s.table_name}.csv", index=False)
                s.table.astype(
                    {c: str for c in s.table.columns if s.table[c].dtype == object}
                ).to_parquet(tmp / "tables" / f"{s.table_name}.parquet", index=False)
        data.delays.to_parquet(tmp / "tables" / "extra_delays.parquet", index=False)
        if "html" in formats:
            _write_html(tmp / "report.html", title, headline, sections)
        if "md" in formats:
            _write_md(tmp / "report.md", title, headline, sections)
    return out
