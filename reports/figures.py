"""Figures of a study (matplotlib, Agg): the paper's Fig. 1-4 per scenario, path error,
solve-time distributions and J1 against J2. Each function returns a saved PNG path."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.ticker import NullFormatter

from benchmarks.harness.scores import input_labels, radius_text, scenario_radius_m
from benchmarks.policies.kinds import SOLVING_POLICIES
from formulations.scenario import Scenario

Traces = Callable[[str], pd.DataFrame | None]
DT_BUDGET_MS = 100.0


def logistic_betas(table: pd.DataFrame, scenario: str | None = None) -> list[float]:
    """The logistic slopes the runs of ``table`` (of ``scenario``, if given) used, ascending:
    the figures show the weightings the study ran, not a fixed list."""
    sel = table[table.policy == "logistic"]
    if scenario is not None:
        sel = sel[sel.scenario == scenario]
    return sorted({float(b) for b in sel.beta.dropna()})


def legend(ax: Axes, **kwargs: object) -> None:
    """A legend only when something is labelled (a study may lack a weighting)."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(**kwargs)


def save(fig: Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90, bbox_inches="tight")
    plt.close(fig)
    return path


def _logistic(table: pd.DataFrame, scenario: str, beta: float) -> pd.DataFrame:
    sel = table[(table.scenario == scenario) & (table.policy == "logistic")]
    return sel[np.isclose(sel.beta.astype(float), beta)]


def path_points(scenario: Scenario, s_end: float = 14.0, n: int = 400) -> np.ndarray:
    """(2, n) points of the scenario's path for s from its start to ``s_end`` (m)."""
    s = np.linspace(scenario.path.s_min, s_end, n)
    return np.asarray(scenario.path.geometry(s.reshape(1, -1))[0])


def trajectories(table: pd.DataFrame, traces: Traces, sc: Scenario, out: Path) -> Path:
    """Paper Fig. 1: (x, y) against the path for each beta, one panel per solver."""
    scenario = sc.name
    solvers = sorted(table.solver_label.unique())
    cols = min(4, len(solvers))
    rows = int(np.ceil(len(solvers) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 2.6 * rows), squeeze=False)
    p = path_points(sc)
    for ax, solver in zip(axes.ravel(), solvers, strict=False):
        ax.plot(p[0], p[1], "k--", lw=1, label="path")
        for beta in logistic_betas(table, scenario):
            for _, row in (
                _logistic(table, scenario, beta).query("solver_label == @solver").iterrows()
            ):
                tr = traces(row["hash"])
                if tr is not None:
                    ax.plot(tr.x, tr.y, lw=1.2, label=f"beta={beta:g}")
        ax.set_title(solver, fontsize=9)
        ax.set_xlim(-0.5, 4.5)
        ax.set_ylim(-1.5, 1.5)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    for ax in axes.ravel()[len(solvers) :]:
        ax.axis("off")
    legend(axes[0, 0], fontsize=7)
    fig.suptitle(f"Fig. 1 ({scenario}): trajectories over the first 4 m, logistic weight")
    fig.tight_layout()
    return save(fig, out / f"fig1_trajectories_{scenario}.png")


def _per_solver_lines(ax: Axes, rows: pd.DataFrame, traces: Traces, column: str) -> None:
    for _, row in rows.iterrows():
        tr = traces(row["hash"])
        if tr is not None:
            ax.plot(tr.t, tr[column], lw=1, label=row["solver_label"])


def surge(table: pd.DataFrame, traces: Traces, sc: Scenario, out: Path) -> Path:
    """Paper Fig. 2: surge velocity (beta = 1) against the desired 1 m/s."""
    scenario = sc.name
    fig, ax = plt.subplots(figsize=(7, 3))
    _per_solver_lines(ax, _logistic(table, scenario, 1.0), traces, "u")
    ax.axhline(sc.surge_ref, color="k", ls="--", lw=1, label="u_r")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("u (m/s)")
    legend(ax, fontsize=7, ncol=3)
    ax.set_title(f"Fig. 2 ({scenario}): surge velocity, logistic beta = 1")
    return save(fig, out / f"fig2_surge_{scenario}.png")


def inputs(table: pd.DataFrame, traces: Traces, sc: Scenario, out: Path) -> Path:
    """Paper Fig. 3: the inputs and the path speed against their bounds (beta = 1)."""
    scenario = sc.name
    fig, axes = plt.subplots(2, 2, figsize=(10, 5), sharex=True)
    rows = _logistic(table, scenario, 1.0)
    labels = input_labels(sc)  # the vehicle's inputs, v_s last; spare panels left blank
    for ax in axes.ravel()[len(labels) :]:
        ax.set_axis_off()
    for ax, (col, label, lo, hi) in zip(axes.ravel(), labels, strict=False):
        _per_solver_lines(ax, rows, traces, col)
        for bound in (lo, hi):
            ax.axhline(bound, color="r", ls=":", lw=1)
        ax.set_ylabel(label)
    for ax in axes[1]:
        ax.set_xlabel("t (s)")
        ax.set_xlim(0, 5)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    if handles:  # beside the panels: inside one it would cover its neighbour's axis label
        fig.legend(handles, labels, loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=7)
    fig.suptitle(f"Fig. 3 ({scenario}): inputs (first 5 s) and bounds (dotted), beta = 1")
    fig.tight_layout()
    return save(fig, out / f"fig3_inputs_{scenario}.png")


def weights(table: pd.DataFrame, traces: Traces, scenario: str, out: Path) -> Path:
    """Paper Fig. 4: the logistic weight alpha over time, one panel per beta."""
    betas = logistic_betas(table, scenario) or [1.0]
    fig, axes = plt.subplots(1, len(betas), figsize=(4 * len(betas), 3), sharey=True,
                             squeeze=False)  # fmt: skip
    axes = axes[0]
    for ax, beta in zip(axes, betas, strict=True):
        _per_solver_lines(ax, _logistic(table, scenario, beta), traces, "alpha")
        ax.set_title(f"beta = {beta:g}", fontsize=9)
        ax.set_xlabel("t (s)")
    axes[0].set_ylabel("alpha")
    legend(axes[0], fontsize=6)
    fig.suptitle(f"Fig. 4 ({scenario}): weight alpha of the logistic policy")
    return save(fig, out / f"fig4_alpha_{scenario}.png")


def path_error(table: pd.DataFrame, traces: Traces, scenario: str, out: Path) -> Path:
    """Path error e(t) on a log scale (beta = 1) with the 5 cm convergence radius."""
    fig, ax = plt.subplots(figsize=(7, 3))
    _per_solver_lines(ax, _logistic(table, scenario, 1.0), traces, "path_error")
    ax.axhline(0.05, color="k", ls="--", lw=1, label="5 cm")
    ax.set_yscale("log")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("path error (m)")
    legend(ax, fontsize=7, ncol=3)
    ax.set_title(f"Path error ({scenario}), logistic beta = 1")
    return save(fig, out / f"path_error_{scenario}.png")


def solve_times(table: pd.DataFrame, traces: Traces, out: Path) -> Path:
    """Warm-started solve time per step, every run of each solver, with the 100 ms budget."""
    data, labels = [], []
    for solver in sorted(table.solver_label.unique()):
        times: list[np.ndarray] = []
        for h in table[table.solver_label == solver].hash:
            tr = traces(h)
            if tr is not None:
                times.append(tr.solve_time_s.to_numpy()[1:-1] * 1e3)
        if times:
            data.append(np.concatenate(times))
            labels.append(solver)
    fig, ax = plt.subplots(figsize=(max(6, 1.1 * len(labels)), 3.5))
    if data:
        ax.boxplot(data, whis=(5, 95), showfliers=True, flierprops={"markersize": 2})
        ax.set_xticks(range(1, len(labels) + 1), labels, rotation=30, ha="right", fontsize=8)
    ax.axhline(DT_BUDGET_MS, color="r", ls="--", lw=1, label="real-time budget dt = 100 ms")
    ax.set_yscale("log")
    ax.set_ylabel("solve time per step (ms)")
    legend(ax, fontsize=7)
    ax.set_title("Solve time per warm-started step (whiskers 5-95 %)")
    return save(fig, out / "solve_times.png")


def objectives(table: pd.DataFrame, traces: Traces, out: Path) -> Path:
    """Mean predicted J1 against J2 over each run's steps, by weighting and scenario."""
    fig, ax = plt.subplots(figsize=(6, 4))
    markers = {"paper": "o", "paper-ff": "s"}
    for _, row in table.iterrows():
        tr = traces(row["hash"])
        if tr is None or "predicted_J1" not in tr:
            continue
        j1, j2 = np.nanmean(tr.predicted_J1), np.nanmean(tr.predicted_J2)
        w = row["weighting"]
        ax.scatter(j1, j2, marker=markers.get(row["scenario"], "^"), s=18,
                   c=f"C{sorted(set(table.weighting)).index(w) % 10}", label=w)  # fmt: skip
    handles, names = ax.get_legend_handles_labels()
    unique = dict(zip(names, handles, strict=False))
    if unique:
        ax.legend(unique.values(), unique.keys(), fontsize=7)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("mean predicted J1 (path convergence)")
    ax.set_ylabel("mean predicted J2 (speed assignment)")
    ax.set_title("J1 against J2 per run (o paper, s paper-ff)")
    return save(fig, out / "j1_j2.png")


def pareto_figure(front: pd.DataFrame, marks: pd.DataFrame, scenario: str, path: Path) -> Path:
    """J1 against J2 of the alpha sweep, one line per solver, non-dominated points filled,
    the fixed weights and the logistic choices at that state marked."""
    fig, ax = plt.subplots(figsize=(6, 4.2))
    for i, (solver, g) in enumerate(front.groupby("solver", sort=True)):
        g = g.sort_values("alpha")
        ax.plot(g.J1, g.J2, "-", color=f"C{i}", lw=1.2 + 0.8 * (i == 0), alpha=0.8,
                label=f"{solver} front")  # fmt: skip
        nd = g[g.non_dominated.astype(bool)]
        ax.scatter(nd.J1, nd.J2, s=12, color=f"C{i}")
        dom = g[~g.non_dominated.astype(bool) & np.isfinite(g.J1)]
        if len(dom):
            ax.scatter(dom.J1, dom.J2, s=30, facecolors="none", edgecolors="r",
                       label=f"{solver}: dominated")  # fmt: skip
    first = marks[marks.solver == sorted(marks.solver.unique())[0]] if len(marks) else marks
    symbols = {"fixed": "s", "logistic": "*"}
    for j, (_, m) in enumerate(first.iterrows()):
        ax.scatter(m.J1, m.J2, s=70, marker=symbols.get(m.label.split()[0], "D"),
                   color=f"C{(j + 4) % 10}", edgecolors="k", zorder=5,
                   label=f"{m.label} (alpha={m.alpha:.3f})")  # fmt: skip
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("J1 (path convergence)")
    ax.set_ylabel("J2 (speed assignment)")
    ax.set_title(f"Pareto front at one state, {scenario}")
    legend(ax, fontsize=7)
    return save(fig, path)


def scenario_gallery(table: pd.DataFrame, traces: Traces, out: Path,
                     scenarios: Mapping[str, Scenario]) -> Path:  # fmt: skip
    """One panel per scenario: the path and every solver's (x, y) under logistic beta = 1;
    ``scenarios`` gives each scenario (by name) its path."""
    names = sorted(table.scenario.unique())
    cols = min(4, len(names))
    rows = int(np.ceil(len(names) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 3.2 * rows), squeeze=False)
    for ax, scenario in zip(axes.ravel(), names, strict=False):
        sel = _logistic(table, scenario, 1.0)
        sc = scenarios[scenario]
        s_end = sc.steps * sc.dt * sc.surge_ref  # the path length at the reference speed
        for i, (_, row) in enumerate(sel.sort_values("solver_label").iterrows()):
            tr = traces(row["hash"])
            if tr is not None:
                s_end = max(s_end, float(np.nanmax(tr.s)) + 1.0)
                ax.plot(tr.x, tr.y, lw=1, color=f"C{i}", label=row["solver_label"])
                ax.plot(tr.x.iloc[0], tr.y.iloc[0], "o", color=f"C{i}", ms=3)
        p = path_points(scenarios[scenario], s_end, 800)
        ax.plot(p[0], p[1], "k--", lw=0.8, label="path")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(scenario, fontsize=9)
        legend(ax, fontsize=6)
    for ax in axes.ravel()[len(names) :]:
        ax.axis("off")
    return save(fig, out / "scenarios.png")


def convergence_distribution(mc: pd.DataFrame, out: Path) -> Path:
    """Box plots of the Monte-Carlo convergence times, one group per scenario, one box per
    solver; runs that never converged are drawn at their duration (red crosses)."""
    scenarios = sorted(mc.scenario.unique())
    solvers = sorted(mc.solver_label.unique())
    fig, ax = plt.subplots(figsize=(max(6.0, 1.1 * len(scenarios) * len(solvers) / 2), 4))
    width = 0.8 / max(len(solvers), 1)
    for j, solver in enumerate(solvers):
        data, pos = [], []
        for i, scenario in enumerate(scenarios):
            g = mc[(mc.scenario == scenario) & (mc.solver_label == solver)]
            duration = g.duration_s if "duration_s" in g else pd.Series(np.nan, g.index)
            conv = g.convergence_time_s.fillna(duration).to_numpy(float)
            data.append(conv[np.isfinite(conv)])
            pos.append(i + (j - (len(solvers) - 1) / 2) * width)
            never = g.convergence_time_s.isna()
            if never.any():
                ax.plot([pos[-1]] * int(never.sum()), duration[never], "rx", ms=5)
        box = ax.boxplot(data, positions=pos, widths=width * 0.9, patch_artist=True,
                         manage_ticks=False)  # fmt: skip
        for patch in box["boxes"]:
            patch.set_facecolor(f"C{j}")
            patch.set_alpha(0.6)
        ax.plot([], [], "s", color=f"C{j}", label=solver)
    ax.set_xticks(range(len(scenarios)), scenarios, rotation=30, ha="right", fontsize=8)
    ax.set_ylabel("convergence time (s)")
    ax.set_title("Monte-Carlo convergence times")
    legend(ax, fontsize=7)
    return save(fig, out / "monte_carlo.png")


def value_traces(table: pd.DataFrame, traces: Traces, scenario: str, out: Path) -> Path:
    """The value V(t) = alpha J1 + (1 - alpha) J2 per weight policy (beta = 10 and the
    solving policies), one panel per solver that ran a solving policy."""
    sel = table[(table.scenario == scenario)]
    solving = sel[sel.policy.isin(SOLVING_POLICIES)]
    solvers = sorted(solving.solver_label.unique())
    fig, axes = plt.subplots(1, max(len(solvers), 1), figsize=(4.5 * max(len(solvers), 1), 3.2),
                             squeeze=False)  # fmt: skip
    for ax, solver in zip(axes.ravel(), solvers, strict=False):
        runs = sel[
            (sel.solver_label == solver)
            & (
                sel.policy.isin(SOLVING_POLICIES)
                | ((sel.policy == "logistic") & np.isclose(sel.beta.astype(float), 10.0))
            )
        ]
        for _, row in runs.sort_values("weighting").iterrows():
            tr = traces(row["hash"])
            if tr is None or "predicted_J1" not in tr:
                continue
            v = tr.alpha * tr.predicted_J1 + (1 - tr.alpha) * tr.predicted_J2
            ax.plot(tr.t, v, lw=1, label=row["weighting"])
        ax.set_yscale("log")
        ax.set_xlabel("t (s)")
        ax.set_title(solver, fontsize=9)
        legend(ax, fontsize=7)
    axes[0, 0].set_ylabel("V(t) (predicted, Euler)")
    fig.suptitle(f"Value function along the closed loop, {scenario}", fontsize=10)
    return save(fig, out / f"value_{scenario}.png")


def horizon(table: pd.DataFrame, out: Path) -> Path:
    """Median warm-started solve time against the horizon N, log-log, with fitted slopes."""
    fig, ax = plt.subplots(figsize=(6, 4))
    for solver, rows in table.groupby("solver"):
        slope = rows.loglog_slope.iloc[0]
        ax.plot(rows.N, rows.median_ms, "o-", label=f"{solver} (slope {slope:.2f})")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xticks([10, 20, 40, 80], ["10", "20", "40", "80"])
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("horizon N (stages)")
    ax.set_ylabel("median solve time per step (ms)")
    legend(ax, fontsize=7)
    ax.set_title("Solve time against the horizon (paper, logistic beta = 1)")
    return save(fig, out / "horizon.png")


ERROR_FLOOR = 1e-16
"""Errors of exactly zero are drawn here (a log axis has no zero)."""


def work_precision(table: pd.DataFrame, out: Path) -> Path:
    """Median solve time against the median (solid, filled) and maximum (dashed, open)
    error over the certified set, one line per solver through its accuracy sweep; left
    the cost gap, right the first-input error."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    panels = (("cost_gap", "cost gap to the certified minimum (relative)"),
              ("first_input", "first-input error (fraction of the range)"))  # fmt: skip
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, (solver, rows) in enumerate(table.groupby("solver", sort=True)):
        rows = rows.sort_values("order")
        colour = colours[i % len(colours)]
        for ax, (key, _) in zip(axes, panels, strict=True):
            t = rows.time_median_ms
            ax.plot(np.maximum(rows[f"{key}_median"], ERROR_FLOOR), t, "o-", color=colour,
                    label=f"{solver} ({rows.accuracy_option.iloc[0]})")  # fmt: skip
            ax.plot(np.maximum(rows[f"{key}_max"], ERROR_FLOOR), t, "x--", color=colour,
                    mfc="none", alpha=0.7)  # fmt: skip
    for ax, (_, title) in zip(axes, panels, strict=True):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(title)
        ax.grid(True, which="major", alpha=0.3)
    axes[0].set_ylabel("median solve time, cold start (ms)")
    handles, labels = axes[0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, 0.0), ncol=3,
                   fontsize=7)  # fmt: skip
    fig.suptitle("Work-precision over the certified set: median (o, solid) and maximum "
                 "(x, dashed) error per accuracy setting", fontsize=10)  # fmt: skip
    return save(fig, out / "precision.png")


def _run_axes(title: str, ylabel: str, size: tuple[float, float] = (7, 3)) -> tuple[Figure, Axes]:
    fig, ax = plt.subplots(figsize=size)
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("t (s)")
    ax.set_ylabel(ylabel)
    return fig, ax


def run_figures(steps: pd.DataFrame, sc: Scenario, label: str, out: Path
                ) -> list[tuple[str, Path]]:  # fmt: skip
    """One run's figures from its trace (the steps columns): the paper's Fig. 1-4
    (trajectory against the path, surge against u_r, inputs against their bounds, alpha)
    and the path error with the scenario's convergence radius (5 cm on the Falcon); (title,
    PNG path) each."""
    made = []
    fig, ax = plt.subplots(figsize=(7, 4))
    p = path_points(sc, float(np.nanmax(steps.s)) + 1.0, 800)
    ax.plot(p[0], p[1], "k--", lw=1, label="path")
    ax.plot(steps.x, steps.y, lw=1.2, label=label)
    ax.plot(steps.x.iloc[0], steps.y.iloc[0], "o", ms=4, label="start")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set(xlabel="x (m)", ylabel="y (m)", title=f"Fig. 1: trajectory, {label}")
    legend(ax, fontsize=7)
    made.append(("Fig. 1: trajectory against the path", save(fig, out / "fig1_trajectory.png")))
    fig, ax = _run_axes(f"Fig. 2: surge velocity, {label}", "u (m/s)")
    ax.plot(steps.t, steps.u, lw=1, label="u")
    ax.axhline(sc.surge_ref, color="k", ls="--", lw=1, label="u_r")
    legend(ax, fontsize=7)
    made.append(("Fig. 2: surge velocity", save(fig, out / "fig2_surge.png")))
    fig, axes = plt.subplots(2, 2, figsize=(10, 5), sharex=True)
    labels = input_labels(sc)  # the vehicle's inputs, v_s last; spare panels left blank
    for ax in axes.ravel()[len(labels) :]:
        ax.set_axis_off()
    for ax, (col, ylabel, lo, hi) in zip(axes.ravel(), labels, strict=False):
        ax.plot(steps.t, steps[col], lw=1)
        for bound in (lo, hi):
            ax.axhline(bound, color="r", ls=":", lw=1)
        ax.set_ylabel(ylabel)
    for ax in axes[1]:
        ax.set_xlabel("t (s)")
    fig.suptitle(f"Fig. 3: inputs and bounds (dotted), {label}", fontsize=10)
    made.append(("Fig. 3: inputs and their bounds", save(fig, out / "fig3_inputs.png")))
    fig, ax = _run_axes(f"Fig. 4: weight alpha, {label}", "alpha")
    ax.plot(steps.t, steps.alpha, lw=1)
    made.append(("Fig. 4: weight alpha", save(fig, out / "fig4_alpha.png")))
    fig, ax = _run_axes(f"Path error, {label}", "path error (m)")
    ax.plot(steps.t, steps.path_error.clip(lower=1e-9), lw=1, label="path error")
    radius = scenario_radius_m(sc)
    ax.axhline(radius, color="k", ls="--", lw=1, label=radius_text(radius))
    ax.set_yscale("log")
    legend(ax, fontsize=7)
    made.append(("Path error (distance to the nearest point of the path)",
                 save(fig, out / "path_error.png")))  # fmt: skip
    return made


README_FIGURES = ("headline.png", "fig1_trajectories_paper.png")
"""The report's figures the README shows (``report DIR --figures-to docs/figures``): the
headline figure and the paper's Fig. 1 on its scenario ``paper``."""
