"""Map pictures: the paper's Fig. 1 style (nominal ODD green, extended ODD yellow, beyond red).

:func:`plot_odd_map` draws the ODD classes of a map, :func:`plot_candidates` the candidate
paths of one assistance request over them (the paper's simulation figures). The only
matplotlib importer besides the report package; matplotlib is imported lazily and always with
the non-interactive Agg backend.
"""

from __future__ import annotations

import itertools
import logging
import textwrap
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from shapely.geometry import MultiPolygon, Polygon, box

from dcpp_sumo.fileio import atomic_path
from dcpp_sumo.network.segments import SegmentMap
from dcpp_sumo.terminal import modifications_text

if TYPE_CHECKING:
    from dcpp_sumo.dcpp.candidates import CandidateSet

log = logging.getLogger(__name__)

NOMINAL, EXTENDED, OUTSIDE = "nominal", "extended", "outside"
COLOURS = {NOMINAL: "#3cb44b", EXTENDED: "#ffd21f", OUTSIDE: "#e6194b"}
ONCOMING_HATCH = "#9a7b00"
"""Hatching of the oncoming lanes in candidate pictures."""
LABELS = {
    NOMINAL: "nominal ODD (drivable)",
    EXTENDED: "extended ODD O+ (drivable with assistance)",
    OUTSIDE: "beyond the ODD",
}
ORDER = (OUTSIDE, EXTENDED, NOMINAL)  # drawn bottom to top
RECOMMENDED_COLOUR = "#006d2c"  # dark green: stands out on the light green nominal ODD
CANDIDATE_COLOURS = ("#1f4e9c", "#9b30d9", "#e6550d", "#00a6b4", "#8c564b", "#f032e6")
OBSTACLE_COLOUR = "#262626"
SCENE_MARGIN = 15.0
"""Default view of :func:`plot_candidates`: paths and obstacles plus this margin [m]."""


def _rings(polygon: Polygon | MultiPolygon) -> list[np.ndarray]:
    parts = polygon.geoms if isinstance(polygon, MultiPolygon) else [polygon]
    return [np.asarray(p.exterior.coords)[:, :2] for p in parts if not p.is_empty]


def _scale_length(width_m: float) -> float:
    """A round scale-bar length [m] of about a fifth of the view width."""
    target = width_m / 5.0
    magnitude = 10 ** np.floor(np.log10(max(target, 1e-3)))
    return float(max(m * magnitude for m in (1, 2, 5) if m * magnitude <= target))


def pyplot():
    """``matplotlib.pyplot``, imported on first use with the non-interactive Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def draw_segments(
    ax,
    segment_map: SegmentMap,
    classes: Mapping[str, str],
    view: Polygon | None,
    alpha: float = 0.9,
    edge_alpha: float | None = None,
    edge_width: float = 0.15,
) -> None:
    """Every segment (inside ``view``) filled with the colour of its ODD class."""
    from matplotlib.collections import PolyCollection
    from matplotlib.colors import to_rgba

    edge = to_rgba("#333333", alpha if edge_alpha is None else edge_alpha)
    for cls in ORDER:
        rings = [
            ring
            for seg in segment_map
            if classes.get(seg.id, OUTSIDE) == cls
            and (view is None or seg.polygon.intersects(view))
            for ring in _rings(seg.polygon)
        ]
        ax.add_collection(
            PolyCollection(
                rings,
                facecolors=to_rgba(COLOURS[cls], alpha),
                edgecolors=edge,
                linewidths=edge_width,
            )
        )


def _solid_lines(segment_map: SegmentMap, view: Polygon) -> list[np.ndarray]:
    """The lines a passenger car may not cross (the left bound of such lanes) inside ``view``."""
    return [
        np.asarray(segment_map[a].left.coords)[:, :2]
        for a, nb in segment_map.left.items()
        if not nb.can_change and segment_map[a].left.intersects(view)
    ]


def _class_handles(alpha: float | None = None) -> list:
    from matplotlib.patches import Patch

    return [
        Patch(facecolor=COLOURS[c], edgecolor="#333333", alpha=alpha, label=LABELS[c])
        for c in ORDER[::-1]
    ]


def _frame(ax, x0: float, y0: float, x1: float, y1: float, title: str, margin: float) -> None:
    """Limits (plus ``margin`` [m]), equal aspect, axis labels and title."""
    ax.set_xlim(x0 - margin, x1 + margin)
    ax.set_ylim(y0 - margin, y1 + margin)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title)


def _scale_bar(ax, width_m: float) -> None:
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    length = _scale_length(width_m)
    ax.add_artist(
        AnchoredSizeBar(
            ax.transData,
            length,
            f"{length:g} m",
            "lower left",
            pad=0.5,
            frameon=True,
            size_vertical=length / 50,
        )
    )


PNG_COMPRESSION = 1
"""zlib level of the PNGs written: level 1 encodes several times faster than Pillow's default
(6) for files about a third larger (the report draws two figures per case)."""


def save_png(fig, out: str | Path, dpi: int) -> Path:
    """Write the figure as a PNG atomically and close it."""
    plt = pyplot()
    out = Path(out)
    try:
        with atomic_path(out) as tmp:
            fig.savefig(tmp, dpi=dpi, format="png", pil_kwargs={"compress_level": PNG_COMPRESSION})
    finally:
        plt.close(fig)
    log.info("wrote %s", out)
    return out


def plot_odd_map(
    segment_map: SegmentMap,
    classes: Mapping[str, str],
    out: str | Path,
    bbox: tuple[float, float, float, float] | None = None,
    title: str | None = None,
    dpi: int = 150,
) -> Path:
    """Draw every segment coloured by its ODD class and write a PNG.

    Parameters
    ----------
    classes
        Segment id → ``"nominal"``, ``"extended"`` or ``"outside"``.
    bbox
        (x0, y0, x1, y1) view in net XY [m]; the whole map when None.
    """
    plt = pyplot()
    view = box(*bbox) if bbox else None
    x0, y0, x1, y1 = bbox or segment_map.bounds
    aspect = max((y1 - y0) / max(x1 - x0, 1e-6), 0.15)
    fig, ax = plt.subplots(figsize=(10, min(max(10 * aspect + 1.0, 3.5), 12)))
    draw_segments(ax, segment_map, classes, view)
    _frame(ax, x0, y0, x1, y1, title or Path(segment_map.source).name, 0.02 * max(x1 - x0, y1 - y0))
    fig.legend(handles=_class_handles(), loc="lower center", ncol=3, fontsize=8, frameon=False)
    _scale_bar(ax, x1 - x0)
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    return save_png(fig, out, dpi)


def _candidate_bounds(result: CandidateSet, margin: float) -> tuple[float, float, float, float]:
    points = [c.path.poses[:, :2] for c in result.candidates]
    points += [np.asarray(o.polygon.exterior.coords)[:, :2] for o in result.obstacles]
    xy = np.vstack(points)
    (x0, y0), (x1, y1) = xy.min(axis=0), xy.max(axis=0)
    return x0 - margin, y0 - margin, x1 + margin, y1 + margin


def oncoming_lanes(segment_map: SegmentMap, paths: Iterable[np.ndarray]) -> list[str]:
    """The lanes some of the ``paths`` (pose arrays) drive against, sorted: their centre on an
    oncoming lane (:func:`dcpp_sumo.dcpp.oncoming.oncoming_poses`). :func:`plot_candidates`
    hatches them: in the ODD map they are nominal, but driving them against their direction
    is the O+ parameter ``opposite_lane``."""
    from dcpp_sumo.dcpp.oncoming import oncoming_poses

    found: set[str] = set()
    for poses in paths:
        found.update(oncoming_poses(segment_map, poses))
    return sorted(found)


def plot_candidates(
    segment_map: SegmentMap,
    classes: Mapping[str, str],
    result: CandidateSet,
    out: str | Path,
    bbox: tuple[float, float, float, float] | None = None,
    title: str | None = None,
    dpi: int = 150,
) -> Path:
    """Draw the candidate paths of one request over the ODD map and write a PNG.

    The map (segments by ODD class as in :func:`plot_odd_map`, lighter, and the solid lines),
    the obstacles, every candidate path of the vehicle's centre (the recommended one dark green
    and thicker), the ego's footprint at the start and at the end of the recommended path
    (dashed), arrows in the driving direction along reverse stretches, and a side panel with
    each candidate's rank, cost, length and ODD modifications.

    Parameters
    ----------
    classes
        Segment id → ``"nominal"``, ``"extended"`` or ``"outside"``.
    result
        The result of :func:`dcpp_sumo.dcpp.candidates.find_path_candidates`.
    bbox
        (x0, y0, x1, y1) view in net XY [m]; default: the paths and obstacles plus
        :data:`SCENE_MARGIN`.
    """
    plt = pyplot()
    x0, y0, x1, y1 = bbox or _candidate_bounds(result, SCENE_MARGIN)
    view = box(x0, y0, x1, y1)
    fig, ax, side = _candidate_figure(plt, (y1 - y0) / max(x1 - x0, 1e-6))
    oncoming = oncoming_lanes(segment_map, [c.path.poses for c in result.candidates])
    solid = _draw_scene(ax, segment_map, classes, result, view, oncoming)
    _draw_ego(ax, result)
    colours = _candidate_colours(result)
    reversing = _draw_paths(ax, result, colours)
    _frame(ax, x0, y0, x1, y1, "", 0.0)
    width, height = fig.get_size_inches()
    fig.text(
        _LEFT / width,
        1.0 - 0.12 / height,
        title or Path(segment_map.source).name,
        ha="left",
        va="top",
        fontsize=12,
    )
    _scale_bar(ax, x1 - x0)
    _candidate_legend(fig, result, bool(oncoming), bool(solid), reversing)
    _side_panel(side, result, colours)
    return save_png(fig, out, dpi)


def _draw_scene(ax, segment_map: SegmentMap, classes: Mapping[str, str], result: CandidateSet,
                view: Polygon, oncoming: list[str]) -> list:  # fmt: skip
    """The map by ODD class (the ``oncoming`` lanes extended and hatched), the solid lines
    (returned) and the obstacles."""
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Polygon as PolygonPatch

    shown = {**classes, **dict.fromkeys(oncoming, EXTENDED)}  # driving them is O+
    draw_segments(ax, segment_map, shown, view, alpha=0.45, edge_alpha=0.6, edge_width=0.4)
    for sid in oncoming:
        for ring in _rings(segment_map[sid].polygon):
            patch = PolygonPatch(ring, closed=True, fill=False, hatch="//", linewidth=0,
                                 edgecolor=ONCOMING_HATCH, zorder=1.5)  # fmt: skip
            ax.add_patch(patch)
    solid = _solid_lines(segment_map, view)
    ax.add_collection(LineCollection(solid, colors="#111111", linewidths=1.6, zorder=3))
    for o in result.obstacles:
        ax.add_patch(
            PolygonPatch(
                np.asarray(o.polygon.exterior.coords)[:, :2],
                closed=True,
                facecolor=OBSTACLE_COLOUR,
                edgecolor="black",
                linewidth=0.8,
                hatch="xx",
                zorder=4,
            )
        )
    return solid


def _draw_ego(ax, result: CandidateSet) -> None:
    """The ego's footprint at the start (with an arrow in its heading) and, dashed, at the end
    of the recommended path."""
    from matplotlib.patches import Polygon as PolygonPatch

    from dcpp_sumo.dcpp.candidates import footprints

    best = result.recommended.path.poses
    start, end = footprints(best[[0, -1], :3], result.vehicle)
    ax.add_patch(
        PolygonPatch(
            np.asarray(start.exterior.coords),
            closed=True,
            facecolor="white",
            edgecolor="black",
            linewidth=1.2,
            zorder=4.5,  # under the paths, which start at its centre
        )
    )
    ax.add_patch(
        PolygonPatch(
            np.asarray(end.exterior.coords),
            closed=True,
            fill=False,
            edgecolor=RECOMMENDED_COLOUR,
            linestyle="--",
            linewidth=1.2,
            zorder=8,
        )
    )
    reach = result.vehicle.length * 0.35
    c, s = np.cos(best[0, 2]), np.sin(best[0, 2])
    ax.annotate(
        "",
        xy=(best[0, 0] + reach * c, best[0, 1] + reach * s),
        xytext=(best[0, 0] + 0.2 * reach * c, best[0, 1] + 0.2 * reach * s),
        arrowprops={"arrowstyle": "-|>", "color": "black", "linewidth": 1.0},
        zorder=9,
    )


def _draw_paths(ax, result: CandidateSet, colours: Mapping[int, str]) -> bool:
    """Every candidate path (the recommended one on top, thicker), arrows in the driving
    direction along reverse stretches; True when some path reverses."""
    import matplotlib.patheffects as pe

    reversing = False
    for cand in sorted(result.candidates, key=lambda c: c.recommended):  # recommended on top
        poses = cand.path.poses
        width = 3.0 if cand.recommended else 1.8
        ax.plot(
            poses[:, 0],
            poses[:, 1],
            color=colours[cand.rank],
            linewidth=width,
            solid_capstyle="round",
            path_effects=[pe.Stroke(linewidth=width + 1.6, foreground="white"), pe.Normal()],
            zorder=6 if cand.recommended else 5,
        )
        back = np.flatnonzero(poses[:, 3] < 0)[::4]  # poses ≤ 0.5 m apart: an arrow per ~1.6 m
        if len(back):
            reversing = True
            p = poses[back]
            ax.quiver(
                p[:, 0],
                p[:, 1],
                -np.cos(p[:, 2]),
                -np.sin(p[:, 2]),
                color=colours[cand.rank],
                angles="xy",
                scale_units="inches",
                scale=6.0,
                width=0.004,
                headwidth=4,
                headlength=4,
                headaxislength=3.5,
                zorder=7,
            )
    return reversing


def _candidate_legend(fig, result: CandidateSet, oncoming: bool, solid: bool,
                      reversing: bool) -> None:  # fmt: skip
    """The legend under the map: what is drawn (oncoming lanes, solid lines and reversing
    arrows only when there are any)."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles = [
        *_class_handles(alpha=0.45),
        Patch(facecolor=OBSTACLE_COLOUR, edgecolor="black", hatch="xx", label="obstacle"),
        Patch(facecolor="white", edgecolor="black", label="ego at the start"),
        Patch(fill=False, edgecolor=RECOMMENDED_COLOUR, linestyle="--", label="ego at the end"),
        Line2D([], [], color=RECOMMENDED_COLOUR, linewidth=3.0, label="recommended path"),
    ]
    if len(result.candidates) > 1:
        handles.append(
            Line2D([], [], color=CANDIDATE_COLOURS[0], linewidth=1.8, label="other candidates")
        )
    if oncoming:
        handles.append(Patch(facecolor=COLOURS[EXTENDED], edgecolor=ONCOMING_HATCH, hatch="//",
                             alpha=0.45, label="oncoming lane (O+ opposite_lane)"))  # fmt: skip
    if solid:
        handles.append(Line2D([], [], color="#111111", linewidth=1.6, label="solid line"))
    if reversing:
        handles.append(
            Line2D(
                [],
                [],
                color="#555555",
                marker=r"$\leftarrow$",
                markersize=10,
                linestyle="None",
                label="reversing (driving direction)",
            )
        )
    fig.legend(
        handles=handles,
        loc="lower center",
        ncol=4 if fig.get_figwidth() >= 10.5 else 3,
        fontsize=8,
        frameon=False,
    )


# figure layout of plot_candidates [inches]
_MAP_W, _MAP_H_MAX, _MAP_H_MIN, _MAP_W_MIN = 9.0, 8.0, 3.0, 4.5
_SIDE_W, _LEFT, _GAP, _RIGHT, _TOP, _BOTTOM = 4.2, 0.8, 0.35, 0.15, 0.6, 1.35
_LINE = 0.19  # one line of side-panel text


def _candidate_figure(plt, aspect: float):
    """A figure with the map axes (``aspect`` = height / width of the view) and the side panel.

    The map gets 9 in of width (at most 8 in of height, at least 3), the side panel 4.2 in
    beside it, the legend the strip below.
    """
    map_w = _MAP_W
    map_h = map_w * aspect
    if map_h > _MAP_H_MAX:
        map_h = _MAP_H_MAX
        map_w = max(map_h / aspect, _MAP_W_MIN)
    map_h = max(map_h, _MAP_H_MIN)
    width = _LEFT + map_w + _GAP + _SIDE_W + _RIGHT
    height = _BOTTOM + map_h + _TOP
    fig = plt.figure(figsize=(width, height))
    ax = fig.add_axes((_LEFT / width, _BOTTOM / height, map_w / width, map_h / height))
    side = fig.add_axes(
        ((_LEFT + map_w + _GAP) / width, _BOTTOM / height, _SIDE_W / width, map_h / height)
    )
    return fig, ax, side


def _candidate_colours(result: CandidateSet) -> dict[int, str]:
    """Rank → line colour: the recommended dark green, the others from the palette."""
    others = itertools.cycle(CANDIDATE_COLOURS)
    return {
        c.rank: RECOMMENDED_COLOUR if c.recommended else next(others) for c in result.candidates
    }


def _side_panel(ax, result: CandidateSet, colours: Mapping[int, str]) -> None:
    """One block per candidate: a colour swatch, rank, cost, length and ODD modifications."""
    ax.set_axis_off()
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_title("candidates, best first", fontsize=10, loc="left")
    height = ax.get_position().height * ax.figure.get_figheight()  # [in]
    blocks = []
    for c in result.candidates:
        head = f"#{c.rank}  cost {c.cost:.1f}  ·  {c.cost_terms['length']:.1f} m"
        if c.recommended:
            head += "  ★ recommended"
        mods = modifications_text(c.odd_modifications, "")
        notes = [f"clearance {c.min_clearance:.2f} m"]
        if c.path.direction_changes:
            notes.append(f"{c.path.direction_changes} direction change(s)")
        lines = textwrap.wrap(mods or "nominal ODD only", 52)
        blocks.append((c, head, lines, ", ".join(notes)))
    needed = sum(len(lines) + 2.6 for _, _, lines, _ in blocks) * _LINE
    scale = min(1.0, height / max(needed, 1e-6))  # shrink to fit many candidates
    line, size = _LINE * scale / height, 8.5 * max(scale, 0.6)
    y = 1.0
    for c, head, lines, notes in blocks:
        ax.plot(
            [0.0, 0.1],
            [y - 0.4 * line, y - 0.4 * line],
            color=colours[c.rank],
            linewidth=3.0 if c.recommended else 1.8,
            solid_capstyle="butt",
        )
        weight = "bold" if c.recommended else "normal"
        ax.text(0.13, y, head, fontsize=size, va="top", fontweight=weight)
        for i, text in enumerate(lines):
            ax.text(0.13, y - (i + 1) * line, text, fontsize=size - 0.5, va="top")
        y -= (len(lines) + 1) * line
        ax.text(0.13, y, notes, fontsize=size - 1, va="top", color="#444444")
        y -= 1.6 * line


def plot_executed_path(
    segment_map: SegmentMap,
    classes: Mapping[str, str],
    candidates_json: Mapping[str, Any],
    executed: np.ndarray,
    out: str | Path,
    title: str | None = None,
    dpi: int = 130,
) -> Path:
    """The path the ego really drove (its centre, from ``ego.parquet``) over the candidates it
    was offered (one ``candidates/round-N.json``) and the obstacles, on the ODD map."""
    plt = pyplot()
    paths = [np.asarray(c["path"], dtype=float) for c in candidates_json["candidates"]]
    obstacles = [np.asarray(o["polygon"], dtype=float) for o in candidates_json["obstacles"]]
    points = np.vstack([p[:, :2] for p in paths] + obstacles + [executed[:, :2]])
    x0, y0 = points.min(axis=0)
    x1, y1 = points.max(axis=0)
    view = box(x0 - SCENE_MARGIN, y0 - SCENE_MARGIN, x1 + SCENE_MARGIN, y1 + SCENE_MARGIN)
    fig, ax = plt.subplots(figsize=(9, 4.8))
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.1, top=0.92)  # (a layout engine costs
    draw_segments(ax, segment_map, classes, view, alpha=0.45)  # more than the drawing)
    for line in _solid_lines(segment_map, view):
        ax.plot(line[:, 0], line[:, 1], color="white", linewidth=2.0)
    for ring in obstacles:
        ax.fill(ring[:, 0], ring[:, 1], color=OBSTACLE_COLOUR, label="obstacle")
    for c, path in zip(candidates_json["candidates"], paths, strict=True):
        colour = RECOMMENDED_COLOUR if c["recommended"] else CANDIDATE_COLOURS[c["rank"] % 6]
        label = f"candidate {c['rank']}" + (" (recommended)" if c["recommended"] else "")
        ax.plot(path[:, 0], path[:, 1], color=colour, linewidth=1.4, linestyle="--", label=label)
    ax.plot(executed[:, 0], executed[:, 1], color="#d62728", linewidth=2.6, label="executed")
    handles, labels = ax.get_legend_handles_labels()
    unique = dict(zip(labels, handles, strict=True))
    ax.legend(unique.values(), unique.keys(), loc="upper left", fontsize=8)
    _frame(ax, x0, y0, x1, y1, title or "executed path over the candidates", SCENE_MARGIN)
    _scale_bar(ax, x1 - x0 + 2 * SCENE_MARGIN)
    return save_png(fig, out, dpi)


def plot_network_values(
    segment_map: SegmentMap,
    panels: Mapping[str, Mapping[str, float]],
    points: Mapping[str, tuple[float, float]],
    out: str | Path,
    label: str,
    dpi: int = 130,
) -> Path:
    """One map per panel (e.g. per strategy): the network in grey and a dot at each location
    (``points``: key → net XY), coloured by the panel's value there (one shared colour scale)."""
    plt = pyplot()
    from matplotlib.collections import PolyCollection

    values = [v for panel in panels.values() for v in panel.values() if v == v]
    vmin, vmax = (min(values), max(values)) if values else (0.0, 1.0)
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 5), squeeze=False,
                             layout="constrained")  # fmt: skip
    x0, y0, x1, y1 = segment_map.bounds
    scatter = None
    for ax, (name, panel) in zip(axes[0], panels.items(), strict=True):
        rings = [
            r for seg in segment_map if "driving" in seg.attributes for r in _rings(seg.polygon)
        ]
        ax.add_collection(PolyCollection(rings, facecolors="#bdbdbd", edgecolors="none"))
        keys = [k for k in panel if k in points]
        xy = np.array([points[k] for k in keys]).reshape(-1, 2)
        scatter = ax.scatter(xy[:, 0], xy[:, 1], c=[panel[k] for k in keys], cmap="viridis_r",
                             vmin=vmin, vmax=vmax, s=70, edgecolors="black", zorder=3)  # fmt: skip
        _frame(ax, x0, y0, x1, y1, name, 10.0)
    if scatter is not None:
        fig.colorbar(scatter, ax=axes[0].tolist(), label=label, shrink=0.8)
    return save_png(fig, out, dpi)
