"""The report's pictures (matplotlib, Agg): extra delay by strategy, time-space diagrams of the
blocked lane, sensitivity small multiples, the executed path over the candidates, the city map.
Each function writes one PNG and returns its path (None when there is nothing to draw)."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from dcpp_sumo import plotting, runs
from dcpp_sumo.report.data import EGO_ID, Collected, RunRef, strategies_in
from dcpp_sumo.report.tables import STRATEGY_ORDER

STRATEGY_COLOURS = {
    "baseline": "#7f7f7f",
    "human": "#1f77b4",
    "wait": "#d62728",
    "nominal_reroute": "#9467bd",
    "dcpp": "#2ca02c",
}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, out: Path) -> Path:
    plt = _plt()
    fig.savefig(out, dpi=110, format="png")
    plt.close(fig)
    return out


def delay_boxplot(data: Collected, strategies: Sequence[str], out: Path) -> Path | None:
    """Box plots of the extra delay [s] of every exposed vehicle (seen on an obstacle's edge),
    per strategy against its baseline."""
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
        patch.set_facecolor(STRATEGY_COLOURS.get(s, "#bcbd22"))
        patch.set_alpha(0.6)
    ax.axhline(0.0, color="black", linewidth=0.8)
    ax.set_ylabel("extra delay vs baseline [s]")
    ax.set_title(f"Vehicles on the obstacle's edge: extra delay ({len(d)} vehicle-runs)")
    return _save(fig, out)


def time_space(refs: Sequence[RunRef], out: Path) -> Path | None:
    """One time-space diagram of the obstacle's lane per strategy (one combination)."""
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
        panels.append((ref.strategy, samples[samples["lane"] == lane], obstacles[0], lane))
    if not panels:
        return None
    plt = _plt()
    fig, axes = plt.subplots(
        1,
        len(panels),
        figsize=(4.2 * len(panels), 4),
        sharey=True,
        squeeze=False,
        layout="constrained",
    )
    scatter = None
    for ax, (strategy, s, obstacle, _) in zip(axes[0], panels, strict=True):
        others = s[s["vehicle"] != EGO_ID]
        scatter = ax.scatter(
            others["time"], others["pos"], c=others["speed"], s=2, cmap="RdYlGn", vmin=0, vmax=14
        )
        ego = s[s["vehicle"] == EGO_ID]
        ax.plot(ego["time"], ego["pos"], color="magenta", linewidth=2, label="ego")
        if strategy != "baseline":
            end = obstacle["begin"] + obstacle["duration"] if obstacle["duration"] > 0 else None
            ax.hlines(
                obstacle["pos"],
                obstacle["begin"],
                end or s["time"].max(),
                color="black",
                linewidth=3,
                label="obstacle",
            )
        ax.set_title(strategy)
        ax.set_xlabel("time [s]")
        ax.legend(loc="lower right", fontsize=7)
    axes[0][0].set_ylabel(f"position on {panels[0][3]} [m]")
    if scatter is not None:
        fig.colorbar(scatter, ax=axes[0].tolist(), label="speed [m/s]", shrink=0.8)
    return _save(fig, out)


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
            color=STRATEGY_COLOURS.get(strategy, "#bcbd22"),
            capsize=3,
        )
        ax.set_xticks(x, labels, rotation=20)
        ax.set_title(strategy)
        ax.set_xlabel(key)
    axes[0][0].set_ylabel("time loss vs baseline [s]")
    return _save(fig, out)


def scene(ref: RunRef, out: Path) -> Path | None:
    """The executed path of a dcpp run over the candidates of its last round."""
    from dcpp_sumo import odd
    from dcpp_sumo.network.segments import load_segment_map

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
    segment_map = load_segment_map(scenario["network"]["net"], scenario["network"]["additional"])
    profile = odd.load_profile(scenario["odd"]["profile"])
    candidates = json.loads(rounds[-1].read_text())
    return plotting.plot_executed_path(
        segment_map,
        odd.classify(segment_map, profile),
        candidates,
        driven[["x", "y"]].to_numpy(),
        out,
        title=f"{scenario['name']}: the executed path over the candidates ({profile.name} ODD)",
    )


def city_map(data: Collected, out: Path) -> Path | None:
    """The network with each obstacle location coloured by the traffic time loss it caused
    under ``wait`` and under ``dcpp`` (a sweep with placements)."""
    from dcpp_sumo.network.segments import load_segment_map

    t = data.table
    if "placement.lane" not in t.columns or "vs_baseline.time_loss_diff_s" not in t.columns:
        return None
    panels = {}
    for strategy in ("wait", "dcpp"):
        g = t[t["strategy"] == strategy].groupby("placement.lane")["vs_baseline.time_loss_diff_s"]
        if len(g):
            panels[strategy] = g.mean().to_dict()
    if not panels:
        return None
    first = next(r for r in data.refs if runs.is_complete(r.folder))
    scenario = runs.read_json(first.folder / runs.MANIFEST)["scenario"]
    segment_map = load_segment_map(scenario["network"]["net"], scenario["network"]["additional"])
    points = {}
    for lane in {lane for panel in panels.values() for lane in panel}:
        if lane in segment_map.segments:
            p = segment_map[lane].centerline.interpolate(0.5, normalized=True)
            points[lane] = (p.x, p.y)
    return plotting.plot_network_values(
        segment_map, panels, points, out, "traffic time loss vs baseline [s]"
    )
