"""The showcase case as a short animation: the scene from above, ``wait`` beside ``dcpp``.

Each panel draws the ODD map of the obstacle's surroundings, the obstacle, the vehicles around
it as they move (from the run's ``fcd.parquet``) and the ego's path so far (``ego.parquet``),
the ego and its path in the strategy's colour. Both panels show the same simulated times: from
:data:`BEFORE` s before the dcpp ego was blocked to :data:`AFTER` s after it was back in its
lane (at most :data:`LONGEST` s), one frame every :data:`FRAME_STEP` s, played
:data:`SPEED_UP` times faster than real time. Written as a GIF (Pillow) and, for report.md, one
still frame (PNG) in the middle of the manoeuvre.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from dcpp_sumo.events import EventKind
from dcpp_sumo.report.data import RunRef
from dcpp_sumo.run import folder as runs

STRATEGIES = ("wait", "dcpp")
COLOURS = {"wait": "#d95f02", "dcpp": "#1b9e77"}
"""The ego and its path, per panel."""
BEFORE = 10.0
AFTER = 20.0
LONGEST = 180.0
FRAME_STEP = 1.0
"""Simulated seconds per frame."""
SPEED_UP = 10.0
"""The animation plays this many times faster than real time."""
VIEW = 45.0
"""Half the side of the view around the obstacle [m]."""
DPI = 80


def _window(dcpp: RunRef) -> tuple[float, float] | None:
    """[s] From before the dcpp ego was blocked to after it was handed back (events.csv)."""
    events = runs.read_event_timeline(dcpp.folder)
    blocked = next((e.time for e in events if e.kind == EventKind.BLOCKED), None)
    if blocked is None:
        return None
    start = blocked - BEFORE
    resumed = next((e.time for e in events if e.kind == EventKind.RESUMED and e.time > start),
                   None)  # fmt: skip
    end = resumed + AFTER if resumed is not None else start + LONGEST
    return max(start, 0.0), min(end, start + LONGEST)


def _rectangles(frame) -> np.ndarray:
    """The vehicles' footprints (N, 4, 2) [m] from centre, yaw, length and width."""
    c, s = np.cos(frame["yaw"].to_numpy()), np.sin(frame["yaw"].to_numpy())
    hl, hw = frame["length"].to_numpy() / 2.0, frame["width"].to_numpy() / 2.0
    x, y = frame["x"].to_numpy(), frame["y"].to_numpy()
    corners = []
    for a, b in ((1, 1), (-1, 1), (-1, -1), (1, -1)):
        corners.append(np.column_stack([x + a * hl * c - b * hw * s, y + a * hl * s + b * hw * c]))
    return np.stack(corners, axis=1)


def animate(refs: Sequence[RunRef], out_gif: Path, out_still: Path) -> tuple[Path, Path] | None:
    """The animation of one case's wait and dcpp runs; None when either lacks what it needs
    (a resolved dcpp blockage, both runs' ``fcd.parquet``)."""
    import pandas as pd
    from matplotlib.collections import PolyCollection
    from PIL import Image

    from dcpp_sumo.report import figures, plotting

    by = {r.strategy: r for r in refs if r.strategy in STRATEGIES}
    if set(by) != set(STRATEGIES) or not all((r.folder / runs.FCD).is_file() for r in by.values()):
        return None
    window = _window(by["dcpp"])
    if window is None:
        return None
    fcd = {s: pd.read_parquet(r.folder / runs.FCD) for s, r in by.items()}
    ego_paths = {s: runs.read_trajectory(r.folder) for s, r in by.items()}
    scenario = runs.read_json(by["dcpp"].folder / runs.MANIFEST)["scenario"]
    ego_id = scenario["ego"].get("id", "ego")
    obstacle_ids = {o["id"] for o in scenario.get("obstacle", [])}
    net, additional = scenario["network"]["net"], tuple(scenario["network"]["additional"])
    segment_map = figures.segment_map_for(net, additional)
    _, classes = figures.odd_classes(net, additional, scenario["odd"]["profile"])
    first = fcd["dcpp"]
    parked = first[first["vehicle"].isin(obstacle_ids)]
    if parked.empty:
        return None
    cx, cy = float(parked["x"].iloc[-1]), float(parked["y"].iloc[-1])
    view = (cx - VIEW, cy - VIEW * 0.3, cx + VIEW, cy + VIEW * 0.3)
    plt = plotting.pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 2.4), dpi=DPI)
    fig.subplots_adjust(left=0.02, right=0.98, bottom=0.04, top=0.86, wspace=0.04)
    moving, paths, clocks = {}, {}, None
    from shapely.geometry import box

    for ax, strategy in zip(axes, STRATEGIES, strict=True):
        plotting.draw_segments(ax, segment_map, classes, box(*view), alpha=0.4)
        ax.set_xlim(view[0], view[2])
        ax.set_ylim(view[1], view[3])
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(f"{strategy}", color=COLOURS[strategy], fontsize=11, fontweight="bold")
        moving[strategy] = ax.add_collection(PolyCollection([], zorder=5, linewidths=0.5))
        (paths[strategy],) = ax.plot([], [], color=COLOURS[strategy], linewidth=2.0, zorder=4)
    clocks = fig.suptitle("", fontsize=10)
    times = np.arange(window[0], window[1] + 1e-9, FRAME_STEP)
    frames, still = [], None
    middle = len(times) // 2
    for i, t in enumerate(times):
        for strategy in STRATEGIES:
            table = fcd[strategy]
            near = table["time"].to_numpy()
            at = near[np.argmin(np.abs(near - t))] if len(near) else t
            frame = table[table["time"] == at]
            colours = [
                COLOURS[strategy] if v == ego_id else "#111111" if v in obstacle_ids else "#9e9e9e"
                for v in frame["vehicle"]
            ]
            moving[strategy].set_verts(list(_rectangles(frame)))
            moving[strategy].set_facecolors(colours)
            moving[strategy].set_edgecolors("black")
            ego = ego_paths[strategy]
            so_far = ego[(ego["time"] >= window[0]) & (ego["time"] <= t)]
            paths[strategy].set_data(so_far["x"].to_numpy(), so_far["y"].to_numpy())
        clocks.set_text(f"{scenario['name']}: t = {t:.0f} s (×{SPEED_UP:g} real time)")
        fig.canvas.draw()
        rgb = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
        frames.append(Image.fromarray(rgb).quantize(colors=64, method=Image.Quantize.MEDIANCUT))
        if i == middle:
            still = Image.fromarray(rgb)
    plt.close(fig)
    if len(frames) < 2 or still is None:
        return None
    duration = round(1000.0 * FRAME_STEP / SPEED_UP)
    frames[0].save(out_gif, save_all=True, append_images=frames[1:], duration=duration, loop=0,
                   optimize=False)  # fmt: skip
    still.save(out_still, compress_level=plotting.PNG_COMPRESSION)
    return out_gif, out_still
