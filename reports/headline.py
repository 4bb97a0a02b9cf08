"""The report's headline figure: speed against agreement with the reference's closed
loop, one marker per solver (colour the family, shape the role)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.transforms import Bbox

from reports.figures import save

FAMILY_COLOURS = {"interior-point": "C0", "barrier-pmp": "C3", "sqp": "C2"}
ROLE_MARKERS = {"reference": "*", "peer": "s", "ours": "o", "plugin": "D"}


def _spread_labels(ax: Axes, texts: list[Any], step_pt: float = 7.0,
                   marker_pt: float = 5.0) -> None:  # fmt: skip
    """Move each label up or down in steps of ``step_pt`` points until it overlaps no
    earlier label, no marker (a square of ``marker_pt`` points about each labelled point)
    and not the legend, and stays inside the axes (greedy; a label with no such place keeps
    its own); a moved label keeps a thin line to its marker."""
    renderer = ax.figure.canvas.get_renderer()  # type: ignore[attr-defined]
    half = marker_pt * ax.figure.dpi / 72.0
    frame = ax.get_window_extent(renderer)
    placed: list[Any] = []
    legend = ax.get_legend()
    if legend is not None:
        placed.append(legend.get_window_extent(renderer))
    for text in texts:
        px, py = ax.transData.transform(text.xy)
        placed.append(Bbox.from_extents(px - half, py - half, px + half, py + half))
    for text in texts:
        x0, y0 = text.get_position()
        for attempt in range(40):
            box = text.get_window_extent(renderer).expanded(1.02, 1.15)
            inside = frame.y0 <= box.y0 and box.y1 <= frame.y1
            if inside and not any(box.overlaps(other) for other in placed):
                break
            shift = step_pt * (attempt // 2 + 1) * (-1 if attempt % 2 == 0 else 1)
            text.set_position((x0, y0 + shift))
        else:
            text.set_position((x0, y0))
        placed.append(text.get_window_extent(renderer))
        if abs(text.get_position()[1] - y0) > step_pt:
            text.arrow_patch = None
            ax.annotate("", text.xy, xytext=text.get_position(), textcoords="offset points",
                        arrowprops={"arrowstyle": "-", "color": "0.6", "lw": 0.5,
                                    "shrinkA": 0, "shrinkB": 2})  # fmt: skip


def headline(points: list[dict[str, Any]], floor: float, out: Path,
             matching: float | None = None) -> Path:  # fmt: skip
    """Speed against agreement with the reference's closed loop, one marker per solver:
    median step time (ms) against the relative path-RMS gap to the reference solver's
    closed loop, both log scales; colour the family, shape the role; gaps below ``floor``
    (the reference's 0 among them) on the floor, a dashed line at ``matching`` (the gap
    below which a closed loop counts as the reference's) where given. Each label gives the
    solver's path RMS (median, mm; ``path_rms_mm`` of the point), the path accuracy itself,
    which the gap is not: a solver may follow the path closer than the reference and agree
    less."""
    fig, ax = plt.subplots(figsize=(6.2, 5.2))
    texts = [text for i, p in enumerate(sorted(points, key=lambda q: (q["gap"], q["median_ms"])))
             if (text := _draw_point(ax, i, p, floor)) is not None]  # fmt: skip
    _headline_axes(ax, points, floor)
    if matching is not None:
        ax.axhline(matching, color="0.45", lw=0.8, ls="--")
        ax.annotate(f"below: matches the reference (gap < {matching:.0e})", (1.0, matching),
                    xycoords=("axes fraction", "data"), xytext=(-3, 2),
                    textcoords="offset points", ha="right", va="bottom", fontsize=6,
                    color="0.35")  # fmt: skip
    ax.margins(x=0.3, y=0.25)
    fig.tight_layout()
    fig.canvas.draw()
    _spread_labels(ax, texts)
    return save(fig, out / "headline.png")


def _draw_point(ax: Axes, i: int, p: dict[str, Any], floor: float) -> Any | None:
    """Draw point ``p`` (the ``i``-th by gap) and return its label, None for a point with
    no finite positive time or finite gap."""
    x, gap = p["median_ms"], p["gap"]
    if not (np.isfinite(x) and x > 0 and np.isfinite(gap)):
        return None
    y = max(gap, floor)
    colour = FAMILY_COLOURS.get(p["family"], "C7")
    success = p.get("success", math.nan)
    partial = math.isfinite(success) and success < 1.0  # hollow: some runs not a success
    # the reference and the peers drawn over the suite's own solvers: at the floor
    # the markers of a dozen solvers overlap, and the reference must stay visible
    ax.scatter(x, y, s=110 if p["role"] == "reference" else 40,
               zorder={"reference": 5, "peer": 4}.get(p["role"], 3),
               marker=ROLE_MARKERS.get(p["role"], "o"),
               facecolors="none" if partial else colour,
               edgecolors=colour if partial else "k",
               linewidths=1.4 if partial else 0.5)  # fmt: skip
    offset = (5, 3 if i % 2 else -8)
    rms = p.get("path_rms_mm", math.nan)
    label = p["label"] + (f", {rms:.2f} mm" if math.isfinite(rms) else "")
    label += f" ({success:.0%} success)" if partial else ""
    return ax.annotate(label, (x, y), xytext=offset, textcoords="offset points",
                       fontsize=6.5, color="0.1")  # fmt: skip


def _headline_axes(ax: Axes, points: list[dict[str, Any]], floor: float) -> None:
    """The headline's floor line, log axes, labels, title and legend."""
    ax.axhline(floor, color="0.6", lw=0.8, ls=":")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("median step time (ms, log scale): faster to the left")
    ax.set_ylabel(
        "agreement with the reference's closed loop:\n"
        "relative path-RMS gap (log scale), lower agrees more",
        fontsize=9,
    )
    ax.set_title(
        "Speed against agreement with the reference's closed loop\n"
        "(label: solver, its path RMS after convergence)",
        fontsize=10,
    )
    for family, colour in FAMILY_COLOURS.items():
        ax.scatter([], [], color=colour, marker="o", s=25, label=family)
    for kind, marker in ROLE_MARKERS.items():
        if kind == "plugin" and not any(p["role"] == kind for p in points):
            continue
        ax.scatter([], [], color="w", edgecolors="k", marker=marker, s=25, label=kind)
    if any(0.0 <= p.get("success", math.nan) < 1.0 for p in points):
        ax.scatter([], [], facecolors="none", edgecolors="0.3", linewidths=1.4, marker="o",
                   s=25, label="hollow: not every run a success")  # fmt: skip
    ax.legend(fontsize=6.5, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=4,
              frameon=False, title="colour: family, shape: role", title_fontsize=6.5)  # fmt: skip
    ax.annotate(f"dotted: gap below {floor:.0e} (the reference itself: 0)", (0.01, 0.01),
                xycoords="axes fraction", fontsize=6.5, color="0.4")  # fmt: skip
