"""Map pictures: the paper's Fig. 1 style (nominal ODD green, extended ODD yellow, beyond red).

The only matplotlib importer besides the report package; matplotlib is imported lazily and
always with the non-interactive Agg backend.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from shapely.geometry import MultiPolygon, Polygon, box

from dcpp_sumo.fileio import atomic_path
from dcpp_sumo.network.segments import SegmentMap

log = logging.getLogger(__name__)

NOMINAL, EXTENDED, OUTSIDE = "nominal", "extended", "outside"
COLOURS = {NOMINAL: "#3cb44b", EXTENDED: "#ffd21f", OUTSIDE: "#e6194b"}
LABELS = {
    NOMINAL: "nominal ODD (drivable)",
    EXTENDED: "extended ODD O+ (drivable with assistance)",
    OUTSIDE: "beyond the ODD",
}
ORDER = (OUTSIDE, EXTENDED, NOMINAL)  # drawn bottom to top


def _rings(polygon: Polygon | MultiPolygon) -> list[np.ndarray]:
    parts = polygon.geoms if isinstance(polygon, MultiPolygon) else [polygon]
    return [np.asarray(p.exterior.coords)[:, :2] for p in parts if not p.is_empty]


def _scale_length(width_m: float) -> float:
    """A round scale-bar length [m] of about a fifth of the view width."""
    target = width_m / 5.0
    magnitude = 10 ** np.floor(np.log10(max(target, 1e-3)))
    return float(max(m * magnitude for m in (1, 2, 5) if m * magnitude <= target))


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
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection
    from matplotlib.patches import Patch
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    view = box(*bbox) if bbox else None
    x0, y0, x1, y1 = bbox or segment_map.bounds
    aspect = max((y1 - y0) / max(x1 - x0, 1e-6), 0.15)
    fig, ax = plt.subplots(figsize=(10, min(max(10 * aspect + 1.0, 3.5), 12)))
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
                facecolors=COLOURS[cls],
                edgecolors="#333333",
                linewidths=0.15,
                alpha=0.9,
            )
        )
    margin = 0.02 * max(x1 - x0, y1 - y0)
    ax.set_xlim(x0 - margin, x1 + margin)
    ax.set_ylim(y0 - margin, y1 + margin)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title or Path(segment_map.source).name)
    handles = [
        Patch(facecolor=COLOURS[c], edgecolor="#333333", label=LABELS[c]) for c in ORDER[::-1]
    ]
    fig.legend(handles=handles, loc="lower center", ncol=3, fontsize=8, frameon=False)
    length = _scale_length(x1 - x0)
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
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    out = Path(out)
    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")
    plt.close(fig)
    log.info("wrote %s", out)
    return out
