"""The report's figures, like the paper's: Fig. 6 (mean clearance), Fig. 7 (relative performance), Fig. 8
(mean smoothness), plus the minimum clearance to the person, TPIx per experiment and box plots of planning time
and path length.

Drawn on :class:`matplotlib.figure.Figure` objects with the Agg canvas, never through ``pyplot``, so the
caller's matplotlib backend and global state are untouched. Each figure is saved as PNG and SVG.
"""

from __future__ import annotations

import re
import zlib
from collections.abc import Callable
from pathlib import Path

import numpy as np

from hrieval.report.analysis import METRICS, OVERALL, TPIX_METRICS, CampaignReport, ExperimentResult

#: name -> (title, what it shows)
FIGURES: dict[str, tuple[str, str]] = {
    "fig6_clearance": (
        "Mean clearance per planner and experiment",
        "like the paper's Fig. 6, exact distance (robot meshes + phone vs every shape); bars: mean over the solved "
        "runs, whiskers: 95 % interval of the mean",
    ),
    "fig6_person_clearance": (
        "Minimum clearance to the person per planner and experiment",
        "the closest approach of the robot and phone to the person along each path (exact, waypoints and segment "
        "samples); bars: mean over the solved runs, whiskers: 95 % interval of the mean",
    ),
    "fig7_relative": (
        "Relative performance of the planners",
        "like the paper's Fig. 7: percentage values V of Table 1 (mean / largest mean of the experiment)",
    ),
    "fig8_smoothness": ("Mean smoothness per planner and experiment", "like the paper's Fig. 8 (lower is smoother)"),
    "tpix": ("TPIx per planner and experiment", "Eq. 5, higher is better; 'overall' is the mean over the experiments"),
    "box_time": ("Planning time T", "box plots over the solved runs (log scale); T = ppt + it + st + pt"),
    "box_length": ("Path length", "box plots over the solved runs, joint space (rad)"),
}
#: Figures drawn only when the campaign has what they show (name -> title, what it shows).
OPTIONAL_FIGURES: dict[str, tuple[str, str]] = {
    "sweep": (
        "Metrics against the swept planner parameters",
        "median over the solved runs of each config of a sweep (labels like RRTConnect[range=0.1]), one line per "
        "experiment",
    ),
}
CAPTIONS: dict[str, tuple[str, str]] = {**FIGURES, **OPTIONAL_FIGURES}

_PALETTE = (
    "#4C72B0",
    "#DD8452",
    "#55A868",
    "#C44E52",
    "#8172B3",
    "#937860",
    "#DA8BC3",
    "#8C8C8C",
    "#CCB974",
    "#64B5CD",
    "#1B3A6B",
    "#8C4A14",
    "#2E6B3A",
    "#7A1F2B",
    "#4B3F72",
    "#B8860B",
)

#: One colour per planner name, the same in every report and figure (the paper's five first). A name not
#: listed gets a colour from a hash of its name, so it too keeps its colour from report to report.
PLANNER_COLORS: dict[str, str] = dict(
    zip(
        (
            "RRT",
            "KPIECE1",
            "SPARS",
            "PRM",
            "RRTConnect",
            "BKPIECE1",
            "LBKPIECE1",
            "RRTstar",
            "InformedRRTstar",
            "SORRTstar",
            "BITstar",
            "FMT",
            "BFMT",
            "PRMstar",
            "AORRTC",
        ),
        _PALETTE,
        strict=False,
    )
)


def planner_color(name: str) -> str:
    """The colour of planner ``name`` (case-insensitive), independent of which other planners are shown."""
    for known, color in PLANNER_COLORS.items():
        if known.lower() == name.lower():
            return color
    return _PALETTE[zlib.crc32(name.encode()) % len(_PALETTE)]


def _colors(planners: tuple[str, ...]) -> dict[str, str]:
    return {p: planner_color(p) for p in planners}


def _figure(width: float, height: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _grouped_bars(report: CampaignReport, metric: str, ylabel: str):
    exps = report.experiments
    planners = report.planners
    colors = _colors(planners)
    fig = _figure(max(5.0, 1.2 + 1.1 * len(exps) * max(1, len(planners)) * 0.35), 3.6)
    ax = fig.add_subplot()
    width = 0.8 / max(1, len(planners))
    x = np.arange(len(exps))
    for j, p in enumerate(planners):
        means, lo, hi = [], [], []
        for e in exps:
            pd = e.planners.get(p)
            s = pd.summary(metric) if pd is not None else None
            m = s.mean if s is not None else np.nan
            means.append(m)
            lo.append(m - s.ci_low if s is not None and np.isfinite(s.ci_low) else 0.0)
            hi.append(s.ci_high - m if s is not None and np.isfinite(s.ci_high) else 0.0)
        ax.bar(
            x + (j - (len(planners) - 1) / 2) * width,
            means,
            width,
            yerr=[lo, hi],
            capsize=2,
            label=p,
            color=colors[p],
            error_kw={"linewidth": 0.8},
        )
    ax.set_xticks(x, [e.name for e in exps])
    ax.set_ylabel(ylabel)
    ax.set_xlabel("experiment")
    ax.grid(axis="y", alpha=0.3)
    ax.legend(
        fontsize="small", ncols=min(5, len(planners)), loc="upper center", bbox_to_anchor=(0.5, 1.18), frameon=False
    )
    return fig


def fig6_clearance(report: CampaignReport):
    return _grouped_bars(report, "clearance", METRICS["clearance"][1])


def fig6_person_clearance(report: CampaignReport):
    return _grouped_bars(report, "clearance_person_min", METRICS["clearance_person_min"][1])


def fig8_smoothness(report: CampaignReport):
    return _grouped_bars(report, "smoothness", METRICS["smoothness"][1])


def fig7_relative(report: CampaignReport):
    results: list[ExperimentResult] = [*report.experiments, report.overall]
    planners = report.planners
    colors = _colors(planners)
    fig = _figure(2.2 + 2.6 * len(results), 3.4)
    axes = fig.subplots(1, len(results), sharey=True, squeeze=False)[0]
    width = 0.8 / max(1, len(planners))
    x = np.arange(len(TPIX_METRICS))
    for ax, result in zip(axes, results, strict=True):
        rows = {r.planner: r for r in result.table1}
        for j, p in enumerate(planners):
            if p not in rows:
                continue
            ax.bar(
                x + (j - (len(planners) - 1) / 2) * width,
                [rows[p].v[m] for m in TPIX_METRICS],
                width,
                label=p,
                color=colors[p],
            )
        ax.set_xticks(x, ["time", "length", "clear.", "smooth."], fontsize="small")
        ax.set_title(result.name if result.name != OVERALL else "overall", fontsize="medium")
        ax.set_ylim(0, 1.05)
        ax.grid(axis="y", alpha=0.3)
    axes[0].set_ylabel("percentage value V")
    handles, labels = axes[-1].get_legend_handles_labels()
    fig.legend(
        handles, labels, loc="outside upper center", ncols=min(6, len(planners)), fontsize="small", frameon=False
    )
    return fig


def tpix_figure(report: CampaignReport):
    results = [*report.experiments, report.overall]
    planners = report.planners
    colors = _colors(planners)
    fig = _figure(max(5.0, 1.5 + 0.45 * len(results) * max(1, len(planners))), 3.4)
    ax = fig.add_subplot()
    width = 0.8 / max(1, len(planners))
    x = np.arange(len(results))
    for j, p in enumerate(planners):
        vals = []
        for result in results:
            row = next((r for r in result.table1 if r.planner == p), None)
            vals.append(row.tpix if row is not None else np.nan)
        ax.bar(x + (j - (len(planners) - 1) / 2) * width, vals, width, label=p, color=colors[p])
    ax.set_xticks(x, [r.name for r in results])
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("TPIx")
    ax.grid(axis="y", alpha=0.3)
    ax.legend(
        fontsize="small", ncols=min(5, len(planners)), loc="upper center", bbox_to_anchor=(0.5, 1.18), frameon=False
    )
    return fig


def _boxes(report: CampaignReport, metric: str, ylabel: str, *, log: bool):
    exps = report.experiments
    planners = report.planners
    colors = _colors(planners)
    fig = _figure(2.0 + 2.4 * len(exps), 3.4)
    axes = fig.subplots(1, len(exps), sharey=True, squeeze=False)[0]
    for ax, e in zip(axes, exps, strict=True):
        names = [p for p in planners if p in e.planners and np.isfinite(e.planners[p].values[metric]).any()]
        data = [e.planners[p].values[metric][np.isfinite(e.planners[p].values[metric])] for p in names]
        if data:
            bp = ax.boxplot(data, patch_artist=True, widths=0.6, flierprops={"markersize": 3})
            for patch, p in zip(bp["boxes"], names, strict=True):
                patch.set_facecolor(colors[p])
                patch.set_alpha(0.8)
            ax.set_xticks(range(1, len(names) + 1), names, rotation=30, fontsize="small")
        ax.set_title(e.name, fontsize="medium")
        if log:
            ax.set_yscale("log")
        ax.grid(axis="y", alpha=0.3)
    axes[0].set_ylabel(ylabel)
    return fig


def box_time(report: CampaignReport):
    return _boxes(report, "time", METRICS["time"][1], log=True)


def box_length(report: CampaignReport):
    return _boxes(report, "length", METRICS["length"][1], log=False)


_SWEEP_LABEL = re.compile(r"^(?P<base>.+)\[(?P<param>\w+)=(?P<value>[-+0-9.eE]+)\]$")


def sweep_series(planners: tuple[str, ...]) -> dict[tuple[str, str], list[tuple[float, str]]]:
    """(base label, parameter) -> [(value, config label)] sorted by value, for sweeps of one parameter with >= 2
    values (labels as :mod:`hrieval.campaign.sweep` writes them)."""
    out: dict[tuple[str, str], list[tuple[float, str]]] = {}
    for label in planners:
        m = _SWEEP_LABEL.match(label)
        if m is not None:
            out.setdefault((m["base"], m["param"]), []).append((float(m["value"]), label))
    return {k: sorted(v) for k, v in out.items() if len(v) >= 2}


def sweep_figure(report: CampaignReport):
    """One row per swept (planner, parameter), one column per Table 1 metric; None without a sweep."""
    series = sweep_series(report.planners)
    if not series:
        return None
    fig = _figure(3.0 * len(TPIX_METRICS), 2.6 * len(series))
    axes = fig.subplots(len(series), len(TPIX_METRICS), squeeze=False)
    for row, ((base, param), points) in enumerate(series.items()):
        x = np.array([v for v, _ in points])
        for col, metric in enumerate(TPIX_METRICS):
            ax = axes[row][col]
            for e in report.experiments:
                y = [
                    float(np.nanmedian(e.planners[lab].values[metric]))
                    if lab in e.planners and np.isfinite(e.planners[lab].values[metric]).any()
                    else np.nan
                    for _, lab in points
                ]
                ax.plot(x, y, marker="o", label=e.name)
            if x.min() > 0 and x.max() / x.min() >= 10:
                ax.set_xscale("log")
            if metric == "time":
                ax.set_yscale("log")
            ax.set_xlabel(f"{base} {param}")
            ax.set_ylabel(METRICS[metric][1])
            ax.grid(alpha=0.3)
        axes[row][0].legend(fontsize="small", frameon=False)
    return fig


def pareto_figure(values, front, objectives, *, directions):
    """Two objectives of every trial (grey) and the Pareto front (red, joined), e.g. time vs. person clearance.

    Args:
        values: (N, 2) objective values of every trial (time in s).
        front: (K, 2) values of the Pareto-optimal trials.
        objectives: the two objective names (axis labels).
        directions: ``minimize`` / ``maximize`` per objective (in the axis labels).
    """
    v = np.asarray(values, dtype=np.float64).reshape(-1, 2)
    f = np.asarray(front, dtype=np.float64).reshape(-1, 2)
    f = f[np.argsort(f[:, 0])]
    fig = _figure(5.0, 3.8)
    ax = fig.add_subplot()
    ax.scatter(v[:, 0], v[:, 1], s=14, color="#8C8C8C", label="trials")
    ax.plot(f[:, 0], f[:, 1], marker="o", color="#C44E52", label="Pareto front")
    for i, (name, d) in enumerate(zip(objectives, directions, strict=True)):
        text = f"{name} ({'lower' if d == 'minimize' else 'higher'} is better)"
        (ax.set_xlabel if i == 0 else ax.set_ylabel)(text)
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small", frameon=False)
    return fig


BUILDERS: dict[str, Callable] = {
    "fig6_clearance": fig6_clearance,
    "fig6_person_clearance": fig6_person_clearance,
    "fig7_relative": fig7_relative,
    "fig8_smoothness": fig8_smoothness,
    "tpix": tpix_figure,
    "box_time": box_time,
    "box_length": box_length,
    "sweep": sweep_figure,
}


def save_figures(report: CampaignReport, out_dir: Path) -> dict[str, tuple[Path, Path]]:
    """Draw every figure and save it as ``<name>.png`` and ``<name>.svg``; name -> (png, svg)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {}
    for name, build in BUILDERS.items():
        fig = build(report)
        if fig is None:  # a figure that does not apply to this campaign (e.g. no sweep)
            continue
        png, svg = out_dir / f"{name}.png", out_dir / f"{name}.svg"
        fig.savefig(png, dpi=130, metadata={"Software": None})
        fig.set_layout_engine("none")  # the SVG keeps the layout the PNG's draw computed (a layout costs a draw)
        fig.savefig(svg, metadata={"Date": None})
        paths[name] = (png, svg)
    return paths
