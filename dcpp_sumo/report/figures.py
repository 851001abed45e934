"""The report's pictures (matplotlib, Agg): extra delay by strategy, time-space diagrams of the
blocked lane, sensitivity small multiples, the executed path over the candidates, the city map.
Each function writes one PNG and returns its path (None when there is nothing to draw)."""

from __future__ import annotations

import functools
import json
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from dcpp_sumo.report import exposure, plotting, statistics
from dcpp_sumo.report.data import Collected, RunRef, strategies_in
from dcpp_sumo.report.tables import STRATEGY_ORDER
from dcpp_sumo.run import folder as runs
from dcpp_sumo.study import strategies as registry

_plt = plotting.pyplot


FIGURE_DPI = 110
"""Resolution of the report's figures [dots per inch]."""


def save_figure(fig, out: Path) -> Path:
    """Write a report figure to ``out`` (PNG at the report's resolution); its path."""
    from dcpp_sumo.report.plotting import save_png

    return save_png(fig, out, FIGURE_DPI)


def delay_boxplot(data: Collected, strategies: Sequence[str], out: Path) -> Path | None:
    """Box plots of the extra delay [s] of every vehicle near the obstacle (its route passes
    near it, or it was seen on its edge), per strategy against its baseline."""
    d = data.delays
    groups = [
        (s, d.loc[d["strategy"] == s, "extra_delay_s"].to_numpy())
        for s in strategies
        if s != "baseline" and (d["strategy"] == s).any()
    ]
    if not groups:
        return None
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
    box = ax.boxplot(
        [g for _, g in groups],
        tick_labels=[s for s, _ in groups],
        patch_artist=True,
        showfliers=True,
    )
    for patch, (s, _) in zip(box["boxes"], groups, strict=True):
        patch.set_facecolor(registry.colour(s))
        patch.set_alpha(0.6)
    ax.axhline(0.0, color="black", linewidth=0.8)
    ax.set_ylabel("extra delay vs baseline [s]")
    ax.set_title(f"Vehicles near the obstacle: extra delay ({len(d)} vehicle-runs)")
    return save_figure(fig, out)


def _time_space_panels(refs: Sequence[RunRef]) -> list[tuple]:
    """(strategy, the samples on the obstacle's lane, the obstacle, the lane) per run."""
    panels = []
    for ref in refs:
        path = ref.folder / runs.EDGE_SAMPLES
        if not path.is_file() or not runs.is_complete(ref.folder):
            continue
        manifest = runs.read_json(ref.folder / runs.MANIFEST)
        obstacles = manifest["scenario"].get("obstacle", [])
        if not obstacles:
            continue
        lane = obstacles[0]["lane"]
        samples = pd.read_parquet(path)
        ego = runs.ego_id(ref.folder)
        panels.append((ref.strategy, samples[samples["lane"] == lane], obstacles[0], lane, ego))
    return panels


_TIME_SPACE: dict[int, tuple] = {}
"""Time-space figures by their number of panels, kept and drawn again for every case: making
a figure (its axes and ticks) costs half as much as drawing it (a report draws one per case)."""


def _time_space_figure(count: int) -> tuple:
    """The figure, its axes and per panel (scatter, ego line, obstacle line) for ``count``
    panels, made once (a fixed layout: constrained layout costs more than the drawing)."""
    if count in _TIME_SPACE:
        return _TIME_SPACE[count]
    plt = _plt()
    width = 3.9 * count + 1.3  # [in]: the panels, the axis label and the colour bar
    fig, axes = plt.subplots(1, count, figsize=(width, 3.8), sharey=True, squeeze=False)
    fig.subplots_adjust(left=0.75 / width, right=1 - 1.0 / width, bottom=0.13, top=0.9,
                        wspace=0.06)  # fmt: skip
    artists = []
    for ax in axes[0]:
        scatter = ax.scatter(np.empty(0), np.empty(0), c=np.empty(0), s=2, cmap="RdYlGn",
                             vmin=0, vmax=14)  # fmt: skip
        (ego,) = ax.plot([], [], color="magenta", linewidth=2, label="ego")
        (obstacle,) = ax.plot([], [], color="black", linewidth=3, label="obstacle")
        ax.set_xlabel("time [s]")
        artists.append((scatter, ego, obstacle))
    axes[0][-1].legend(loc="lower right", fontsize=7)
    bar = fig.add_axes((1 - 0.8 / width, 0.18, 0.12 / width, 0.64))
    fig.colorbar(artists[0][0], cax=bar, label="speed [m/s]")
    _TIME_SPACE[count] = (fig, axes[0], artists)
    return _TIME_SPACE[count]


def time_space(refs: Sequence[RunRef], out: Path) -> Path | None:
    """One time-space diagram of the obstacle's lane per strategy (one combination): every
    vehicle's position against time coloured by speed, the ego in magenta, the obstacle (not
    in the baseline) in black."""
    panels = _time_space_panels(refs)
    if not panels:
        return None
    fig, axes, artists = _time_space_figure(len(panels))
    for ax, (scatter, ego_line, obstacle_line), panel in zip(axes, artists, panels, strict=True):
        strategy, s, obstacle, _, ego_id = panel
        others, ego = s[s["vehicle"] != ego_id], s[s["vehicle"] == ego_id]
        scatter.set_offsets(np.column_stack([others["time"], others["pos"]]).reshape(-1, 2))
        scatter.set_array(others["speed"].to_numpy(dtype=float))
        ego_line.set_data(ego["time"].to_numpy(), ego["pos"].to_numpy())
        obstacle_line.set_data([], [])
        if strategy != "baseline":
            end = obstacle["begin"] + obstacle["duration"] if obstacle["duration"] > 0 else None
            stop = end or (s["time"].max() if len(s) else obstacle["begin"])
            obstacle_line.set_data([obstacle["begin"], stop], [obstacle["pos"]] * 2)
        ax.relim()
        ax.update_datalim(scatter.get_offsets())
        ax.autoscale_view()
        ax.set_title(strategy)
    axes[0].set_ylabel(f"position on {panels[0][3]} [m]")
    fig.savefig(out, dpi=110, format="png")
    return out


def sensitivity_plot(key: str, frame: pd.DataFrame, out: Path) -> Path | None:
    """Small multiples: per strategy, the mean time-loss difference (95 % CI) by value."""
    frame = frame[frame["strategy"] != "baseline"]
    strategies = strategies_in(frame, STRATEGY_ORDER)
    if not strategies:
        return None
    plt = _plt()
    fig, axes = plt.subplots(
        1,
        len(strategies),
        figsize=(3.4 * len(strategies), 3.2),
        sharey=True,
        squeeze=False,
        layout="constrained",
    )
    values = list(dict.fromkeys(frame[key]))
    labels = [
        Path(v).stem if isinstance(v, str) and v.endswith(".toml") else str(v) for v in values
    ]
    for ax, strategy in zip(axes[0], strategies, strict=True):
        g = frame[frame["strategy"] == strategy].set_index(key).reindex(values)
        x = np.arange(len(values))
        err = np.vstack(
            [g["diff_vs_baseline_s"] - g["ci_low_s"], g["ci_high_s"] - g["diff_vs_baseline_s"]]
        )
        ax.errorbar(
            x,
            g["diff_vs_baseline_s"],
            yerr=np.nan_to_num(err),
            fmt="o-",
            color=registry.colour(strategy),
            capsize=3,
        )
        ax.set_xticks(x, labels, rotation=20)
        ax.set_title(strategy)
        ax.set_xlabel(key)
    axes[0][0].set_ylabel("time loss vs baseline [s]")
    fig.suptitle(f"bars: {MEAN_CI}", fontsize=8)
    return save_figure(fig, out)


MEAN_CI = f"{statistics.METHODS[statistics.METHOD]} 95 % CI (coverage: docs/statistics.md)"
"""How the figures name the interval of a mean."""
STAFFING_PANELS = (
    ("p95_wait_s", "p95_wait_low_s", "p95_wait_high_s", "95th percentile wait [s]"),
    ("time_loss_vs_baseline_s", "time_loss_low_s", "time_loss_high_s",
     "traffic time loss vs baseline [s]"),
    ("blocked_s_per_av_h", "blocked_low_s", "blocked_high_s",
     "AV blocked time [s per AV-hour]"),
    ("utilisation", "utilisation_low", "utilisation_high", "operator utilisation"),
)  # fmt: skip
"""The staffing figure's panels: column, its interval's columns, the axis label."""


def staffing_curves(frame: pd.DataFrame, keys: Sequence[str], target_s: float,
                    out: Path) -> Path | None:  # fmt: skip
    """Four panels against operators per 100 automated vehicles in service, one line per
    fleet (95 % intervals as bars): the 95th percentile wait (the target wait dashed), the
    traffic's time loss against the baseline, the automated vehicles' blocked time, the
    operators' utilisation."""
    from dcpp_sumo.report import staffing

    groups = staffing.fleets(frame, keys)
    if not groups:
        return None
    plt = _plt()
    fig, axes = plt.subplots(2, 2, figsize=(9.6, 6.6), layout="constrained")
    colours = plt.get_cmap("viridis")(np.linspace(0.0, 0.85, len(groups)))
    for ax, (col, lo, hi, name) in zip(axes.flat, STAFFING_PANELS, strict=True):
        for colour, (values, g) in zip(colours, groups, strict=True):
            x, y = g["operators_per_100"].to_numpy(float), g[col].to_numpy(float)
            err = np.vstack([y - g[lo].to_numpy(float), g[hi].to_numpy(float) - y])
            ax.errorbar(x, y, yerr=np.clip(np.nan_to_num(err), 0, None), fmt="o-",
                        color=colour, capsize=3, label=staffing.label(keys, values))  # fmt: skip
            for xi, yi, n in zip(x, y, g["operators"], strict=True):
                ax.annotate(str(int(n)), (xi, yi), textcoords="offset points", xytext=(4, 4),
                            fontsize=7, color=colour)  # fmt: skip
        ax.set_ylabel(name)
        ax.set_xlabel("operators per 100 automated vehicles in service")
        ax.grid(alpha=0.3)
    axes[0][0].axhline(target_s, color="0.3", linestyle="--", linewidth=1)
    axes[0][0].annotate(f"{target_s:g} s", (0.99, target_s), xycoords=("axes fraction", "data"),
                        ha="right", va="bottom", fontsize=8, color="0.3")  # fmt: skip
    axes[1][1].set_ylim(0.0, 1.0)
    axes[0][0].legend(fontsize=7, loc="upper right", title="fleet (labels: operators)",
                      title_fontsize=7)  # fmt: skip
    fig.suptitle("bars: p95 wait, percentile cluster bootstrap of nominal 95 % (coverage not "
                 f"measured); the means, {MEAN_CI}", fontsize=8)  # fmt: skip
    return save_figure(fig, out)


@functools.lru_cache(maxsize=4)
def segment_map_for(net: str, additional: tuple[str, ...]):
    """The segment map of a run's net (a few kept: the cases of a sweep share them)."""
    from dcpp_sumo.network.segments import load_segment_map

    return load_segment_map(net, list(additional))


@functools.lru_cache(maxsize=8)
def odd_classes(net: str, additional: tuple[str, ...], profile_path: str):
    """The profile and the ODD class of every segment (one computation per net and profile:
    every case of a sweep shares them)."""
    from dcpp_sumo.dcpp import odd

    profile = odd.load_profile(profile_path)
    return profile, odd.classify(segment_map_for(net, additional), profile)


def scene(ref: RunRef, out: Path) -> Path | None:
    """The executed path of a dcpp run over the candidates of its last round."""
    rounds = sorted(
        (ref.folder / runs.CANDIDATES).glob("round-*.json"), key=lambda p: int(p.stem.split("-")[1])
    )
    if not rounds or not (ref.folder / runs.TRAJECTORY).is_file():
        return None
    trajectory = runs.read_trajectory(ref.folder)
    driven = trajectory[trajectory["assisted"]]
    if driven.empty:
        return None
    scenario = runs.read_json(ref.folder / runs.MANIFEST)["scenario"]
    net, additional = scenario["network"]["net"], tuple(scenario["network"]["additional"])
    profile, classes = odd_classes(net, additional, scenario["odd"]["profile"])
    candidates = json.loads(rounds[-1].read_text())
    return plotting.plot_executed_path(
        segment_map_for(net, additional),
        classes,
        candidates,
        driven[["x", "y"]].to_numpy(),
        out,
        title=f"{scenario['name']}: the executed path over the candidates ({profile.name} ODD)",
    )


CITY_MARGIN = 0.12
"""The city map shows the placements' bounding box and this share of its size around it."""
CITY_MIN_MARGIN = 80.0
"""[m] ... but at least this much."""


def _locations(data: Collected) -> tuple[str, dict[str, np.ndarray], dict[str, list[int]]]:
    """The net, the obstacle's middle at each placed lane [m, net XY] and the cases there."""
    status = dict(zip(data.table["run_id"], data.table["status"], strict=False))
    case_of = dict(zip(data.table["combination"], data.table["case"], strict=False))
    net, points, cases = "", {}, {}
    for ref in data.refs:
        lane = ref.params.get("placement.lane")
        if lane is None or status.get(ref.run_id) == "failed":
            continue
        cases.setdefault(lane, [])
        if case_of.get(ref.combination) not in cases[lane]:
            cases[lane].append(int(case_of[ref.combination]))
        if lane in points or not runs.is_complete(ref.folder):
            continue
        scenario = runs.read_json(ref.folder / runs.MANIFEST)["scenario"]
        net = net or str(scenario["network"]["net"])
        found = exposure.obstacle_points(net, scenario.get("obstacle", []))
        if found:
            points[lane] = found[0]
    return net, points, cases


def _unresolved(data: Collected) -> set[str]:
    """The placed lanes where a dcpp run did not resolve (any case or replicate there)."""
    t = data.table
    dcpp = t[t["strategy"] == "dcpp"]
    return set(dcpp.loc[dcpp["status"] != "resolved", "placement.lane"])


def city_map(data: Collected, out: Path) -> Path | None:
    """The network around the placements (their bounding box and a margin), each obstacle
    location coloured by the time-loss difference against the baseline of the vehicles near
    it under ``wait`` and under ``dcpp``; the locations where DCPP did not resolve are
    crosses; every location is labelled with its case number(s)."""
    t = data.table
    column = "near.diff_s" if "near.diff_s" in t.columns else "vs_baseline.time_loss_diff_s"
    if "placement.lane" not in t.columns or column not in t.columns:
        return None
    panels = {}
    for strategy in ("wait", "dcpp"):
        g = t[t["strategy"] == strategy].groupby("placement.lane")[column].mean()
        if len(g):
            panels[strategy] = g.to_dict()
    if not panels:
        return None
    net, points, cases = _locations(data)
    if not points:
        return None
    unresolved = _unresolved(data) if (t["strategy"] == "dcpp").any() else None
    return _draw_city(net, panels, points, cases, unresolved, out, column)


def _view(points: Mapping[str, np.ndarray]) -> tuple[float, float, float, float]:
    xy = np.vstack(list(points.values()))
    (x0, y0), (x1, y1) = xy.min(axis=0), xy.max(axis=0)
    size = max(x1 - x0, y1 - y0)
    margin = max(CITY_MIN_MARGIN, CITY_MARGIN * size)
    return x0 - margin, y0 - margin, x1 + margin, y1 + margin


@functools.lru_cache(maxsize=4)
def _drawn_lanes(net: str) -> list[np.ndarray]:
    """The shapes of the net's lanes that vehicles drive (normal and junction-internal)."""
    from dcpp_sumo.network.sumo_reader import read_net

    lanes = read_net(net).lanes.values()
    return [ln.shape for ln in lanes if ln.function in ("normal", "internal") and len(ln.shape) > 1]


def _network_lines(net: str, view: tuple[float, float, float, float]) -> list[np.ndarray]:
    """The lanes' shapes that reach into ``view``."""
    x0, y0, x1, y1 = view
    out = []
    for shape in _drawn_lanes(net):
        if (shape[:, 0].max() >= x0 and shape[:, 0].min() <= x1
                and shape[:, 1].max() >= y0 and shape[:, 1].min() <= y1):  # fmt: skip
            out.append(shape)
    return out


def _draw_city(net, panels, points, cases, unresolved, out: Path, column: str) -> Path:
    plt = _plt()
    from matplotlib.collections import LineCollection
    from matplotlib.colors import TwoSlopeNorm
    from matplotlib.lines import Line2D

    values = [abs(v) for panel in panels.values() for v in panel.values() if v == v]
    span = max(float(np.percentile(values, 90)) if values else 1.0, 1.0)  # outliers saturate
    norm = TwoSlopeNorm(vcenter=0.0, vmin=-span, vmax=span)
    view = _view(points)
    lines = _network_lines(net, view)
    aspect = (view[3] - view[1]) / max(view[2] - view[0], 1.0)
    inches = 4.8  # the width of one map
    size = (inches * len(panels) + 1.4, min(10.0, (inches - 0.8) * aspect + 1.0))
    fig, axes = plt.subplots(1, len(panels), squeeze=False, layout="constrained", figsize=size)
    scatter = None
    for ax, (name, panel) in zip(axes[0], panels.items(), strict=True):
        ax.add_collection(LineCollection(lines, colors="#9e9e9e", linewidths=0.8, zorder=1))
        for marker, keep in (("o", False), ("X", True)):
            keys = [k for k in panel if k in points and (k in (unresolved or ())) == keep]
            if not keys:
                continue
            xy = np.array([points[k] for k in keys])
            scatter = ax.scatter(xy[:, 0], xy[:, 1], c=[panel[k] for k in keys], cmap="RdBu_r",
                                 norm=norm, s=120 if keep else 70, marker=marker,
                                 edgecolors="black", linewidths=0.8, zorder=3)  # fmt: skip
        for lane, xy in points.items():
            label = ",".join(str(c) for c in cases.get(lane, []))
            ax.annotate(label, xy, xytext=(5, 5), textcoords="offset points", fontsize=7,
                        zorder=4)  # fmt: skip
        ax.set_xlim(view[0], view[2])
        ax.set_ylim(view[1], view[3])
        ax.set_aspect("equal")
        ax.set_title(name)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
    handles = [
        Line2D([], [], marker="o", linestyle="", color="#bbbbbb", markeredgecolor="black",
               markersize=8, label="DCPP resolved"),
        Line2D([], [], marker="X", linestyle="", color="#bbbbbb", markeredgecolor="black",
               markersize=10, label="DCPP did not resolve"),
    ]  # fmt: skip
    if unresolved is not None:
        axes[0][0].legend(handles=handles, loc="best", fontsize=8, title="labels: case numbers",
                          title_fontsize=7)  # fmt: skip
    if scatter is not None:
        who = "vehicles near the obstacle" if column == "near.diff_s" else "traffic"
        fig.colorbar(scatter, ax=axes[0].tolist(), shrink=0.8, extend="both",
                     label=f"time loss vs baseline, {who} [s]")  # fmt: skip
    return save_figure(fig, out)
