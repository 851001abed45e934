"""Text for the terminal: the tables ``run``, ``demo`` and ``sweep --dry-run`` print, the
progress of running runs (:class:`RunProgress`), and the one text of an ODD modification
(the terminal, the CLI and the pictures show it alike)."""

from __future__ import annotations

import sys
import threading
from collections.abc import Iterable, Mapping
from typing import Any


def modification_label(mod: Any) -> str:
    """An ODD modification for people: ``parking 47 m``, ``solid line ×2``.

    ``mod`` has ``parameter``, ``length_m`` and ``count`` (a
    :class:`~dcpp_sumo.dcpp.routing.OddModification` or its JSON dict). The count is shown when
    there are no metres to show or when it is above one.
    """
    get = mod.get if isinstance(mod, Mapping) else lambda key: getattr(mod, key)
    name = str(get("parameter"))
    name = f"zone {name[5:]}" if name.startswith("zone:") else name.replace("_", " ")
    length, count = float(get("length_m")), int(get("count"))
    parts = [name]
    if length > 0:
        parts.append(f"{length:.0f} m")
    if count and (count > 1 or length <= 0):
        parts.append(f"×{count}")
    return " ".join(parts)


def modifications_text(mods: Iterable[Any], empty: str = "-") -> str:
    """The ODD modifications of a path for people, ``sidewalk 24 m, solid line ×2`` (each a
    :func:`modification_label`); ``empty`` when there are none."""
    return ", ".join(modification_label(m) for m in mods) or empty


def seconds(value: float | None) -> str:
    return "-" if value is None else f"{value:.1f}"


def paired_table(paired: dict) -> list[str]:
    """The per-strategy lines ``run`` and ``demo`` print (ego, traffic vs baseline, safety)."""
    head = ("strategy", "status", "ego blocked s", "ego resolved s", "traffic loss s",
            "vs baseline s", "affected", "ODD modifications", "collisions",
            "teleports")  # fmt: skip
    rows = [head]
    for name, entry in paired["strategies"].items():
        if "traffic" not in entry:
            rows.append((name, entry["status"], *["-"] * 7, entry.get("error") or ""))
            continue
        ego, traffic, diff = entry["ego"], entry["traffic"], entry.get("vs_baseline") or {}
        rows.append((
            name, entry["status"], seconds(ego["blocked_s"]), seconds(ego["resolution_s"]),
            f"{traffic['time_loss_s']:.0f}", seconds(diff.get("time_loss_diff_s")),
            str(diff.get("affected", "-")), modifications_text(ego["odd_modifications"]),
            str(traffic["collisions"]), str(traffic["teleports"]),
        ))  # fmt: skip
    widths = [max(len(str(r[i])) for r in rows) for i in range(len(head))]
    return [
        "  ".join(str(c).ljust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in rows
    ]


def rows_table(rows: list[dict]) -> list[str]:
    """``rows`` as aligned columns under their keys (the keys of every row, in order)."""
    keys = list(dict.fromkeys(k for r in rows for k in r))
    cells = [keys] + [[str(r.get(k, "")) for k in keys] for r in rows]
    widths = [max(len(c[i]) for c in cells) for i in range(len(keys))]
    return ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in cells]


class RunProgress:
    """The progress of running runs on stderr: one line kept up to date on a terminal, else a
    line each time a run passes another :data:`STEP_PERCENT` % of its simulated time."""

    STEP_PERCENT = 10

    def __init__(self, end: float, stream=None) -> None:
        self.end = end
        self.stream = stream or sys.stderr
        self.live = self.stream.isatty()
        self.state: dict[str, tuple[float, int, object]] = {}
        self.shown: dict[str, int] = {}
        self.lock = threading.Lock()

    def watch(self, strategy: str, now: float, running: int, phase) -> None:
        """A run's simulated time [s], vehicles in the network and the ego's phase."""
        with self.lock:
            self.state[strategy] = (now, running, phase)
            percent = int(100 * min(now / self.end, 1.0)) if self.end > 0 else 100
            if self.live:
                parts = [f"{s} {int(100 * min(t / self.end, 1.0))} % ({n} vehicles"
                         + (f", ego {p}" if p is not None else "") + ")"
                         for s, (t, n, p) in self.state.items()]  # fmt: skip
                self.stream.write("\r\x1b[Krun: " + " | ".join(parts))
                self.stream.flush()
            elif percent // self.STEP_PERCENT > self.shown.get(strategy, 0):
                self.shown[strategy] = percent // self.STEP_PERCENT
                ego = f", ego {phase}" if phase is not None else ""
                print(f"run: {strategy}: {percent} % (t = {now:.0f} of {self.end:.0f} s, "
                      f"{running} vehicles{ego})", file=self.stream, flush=True)  # fmt: skip

    def done(self, strategy: str) -> None:
        """A run has ended: its line goes (the terminal's line is rewritten by the others)."""
        with self.lock:
            self.state.pop(strategy, None)
            if self.live:
                self.stream.write("\r\x1b[K")
                self.stream.flush()
