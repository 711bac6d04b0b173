"""Report of the dynamic campaign: the paper's Fig. 10 (TPIx per iteration per planner per experiment),
the scene update rate per input, the metric computation time and the safety figures.

TPIx of iteration i (Eq. 5, :func:`hrieval.metrics.tpix`): over the planners whose i-th plan of that
experiment and input was solved, with their planning time T, joint-space length, smoothness and mean
clearance as the metric values ("percent" normalisation). ``tpix_sep`` is the clearly named variant
:func:`hrieval.metrics.tpix_with_separation` with the plan's minimum ground-truth person–robot separation
as a fifth metric (executed plans only). A planner with no solved i-th plan has no value there.

The safety table (``dynamic_safety.md`` / ``.csv``) reports, per run, the smallest ground-truth separation,
the loop's stops, and ground-truth *contact*: the executed plans whose separation reached 0 and the deepest
overlap (``penetration_max_m``) — a person reaching in later than the stopping distance allows touches the
robot, and that is counted, not hidden — plus how many goals the reach search moved and by how much.
"""

from __future__ import annotations

import csv
import json
import math
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hrieval.metrics import tpix, tpix_with_separation


@dataclass(frozen=True)
class DynamicReport:
    files: tuple[str, ...]
    tpix: dict[str, dict[str, dict[str, list[float | None]]]] = field(default_factory=dict)
    tpix_sep: dict[str, dict[str, dict[str, list[float | None]]]] = field(default_factory=dict)
    update_rates: dict[str, dict[str, float]] = field(default_factory=dict)


def _plan_values(rec) -> dict[str, float] | None:
    if rec.status != "EXACT" or not rec.metrics:
        return None
    return {
        "time": rec.times_s["T"],
        "length": rec.metrics["length"],
        "smoothness": rec.metrics["smoothness"],
        "clearance": rec.metrics["clearance"],
    }


def tpix_per_iteration(runs) -> tuple[dict, dict]:
    """input → experiment → planner → [TPIx of iteration i] (and the separation variant)."""
    by: dict[tuple[str, str], dict[str, list]] = defaultdict(dict)
    for run in runs:
        by[(run.input, run.experiment)][run.planner] = list(run.records)
    out: dict = defaultdict(dict)
    out_sep: dict = defaultdict(dict)
    for (inp, exp), planners in sorted(by.items()):
        n = max(len(v) for v in planners.values())
        series: dict[str, list[float | None]] = {p: [None] * n for p in planners}
        series_sep: dict[str, list[float | None]] = {p: [None] * n for p in planners}
        for i in range(n):
            table, table_sep = _iteration_tables(planners, i)
            if len(table) >= 2:
                for p, x in tpix(table).items():
                    series[p][i] = x
            if len(table_sep) >= 2:
                for p, x in tpix_with_separation(table_sep).items():
                    series_sep[p][i] = x
        out[inp][exp] = series
        out_sep[inp][exp] = series_sep
    return dict(out), dict(out_sep)


def _iteration_tables(planners: dict[str, list], i: int) -> tuple[dict, dict]:
    """planner → metric values of its ``i``-th plan (solved ones only), and the same with the plan's
    ground-truth separation (only the plans that recorded a finite one)."""
    table, table_sep = {}, {}
    for p, recs in planners.items():
        if i < len(recs) and (v := _plan_values(recs[i])) is not None:
            table[p] = v
            s = recs[i].safety
            if s is not None and math.isfinite(s.min_separation_true_m):
                table_sep[p] = {**v, "min_separation": max(0.0, s.min_separation_true_m)}
    return table, table_sep


def update_rates(runs) -> dict[str, dict[str, float]]:
    """Per input: scene updates, mean / median update time (ms), the capacity (``hz`` = 1 / mean), the
    observed rate of the loop (``observed_hz``: updates per second of scene time, summed over the runs),
    frames, drops. In a simulated-clock run computation costs no scene time, so ``observed_hz`` is the loop's
    update schedule (every control step while executing, ``idle_update_period_s`` otherwise); in a wall-clock
    run (``--realtime``) it is what the loop achieved."""
    acc: dict[str, dict[str, Any]] = defaultdict(
        lambda: {"updates": 0, "ms": [], "received": 0, "dropped": 0, "scene_s": 0.0}
    )
    for run in runs:
        a = acc[run.input]
        a["updates"] += run.scene_updates
        a["scene_s"] += float(getattr(run, "scene_time_s", 0.0) or 0.0)
        a["ms"].append((run.scene_update_ms_mean, run.scene_updates))
        a["received"] += run.frames_received
        a["dropped"] += run.frames_dropped
    out = {}
    for inp, a in acc.items():
        w = np.array([n for _, n in a["ms"]], float)
        m = np.array([x for x, _ in a["ms"]], float)
        mean = float((m * w).sum() / max(w.sum(), 1.0))
        out[inp] = {
            "updates": a["updates"],
            "mean_ms": mean,
            "median_run_ms": float(np.median(m)) if len(m) else math.nan,
            "hz": 1e3 / mean if mean > 0 else math.nan,
            "observed_hz": a["updates"] / a["scene_s"] if a["scene_s"] > 0 else math.nan,
            "scene_time_s": a["scene_s"],
            "frames_received": a["received"],
            "frames_dropped": a["dropped"],
        }
    return out


def _safety_rows(runs) -> list[dict[str, Any]]:
    """One row of safety figures per run (the columns of :func:`_safety_markdown` and the JSON table)."""
    rows = []
    for run in runs:
        ex = [r for r in run.records if r.safety is not None]
        rows.append(
            {
                "input": run.input,
                "experiment": run.experiment,
                "planner": run.planner,
                "plans": run.plans,
                "solved": run.solved,
                "executed": len(ex),
                **_ssm_figures(ex),
                "loop_stops": run.stops,
                "replans": run.replans,
                "collisions": run.collisions,
                "contact_plans": sum(1 for r in ex if r.safety.contact),
                "penetration_max_m": max((r.safety.penetration_max_m for r in ex), default=0.0),
                **_goal_and_time_figures(run),
            }
        )
    return rows


def _ssm_figures(executed: list) -> dict[str, Any]:
    """Separation and speed-and-separation-monitoring figures over a run's executed plans (ground truth,
    and the separation as measured by the plan's input)."""
    figs = [r.safety.figures for r in executed if r.safety.figures is not None]
    meas = [r.safety.measured for r in executed if r.safety.measured is not None]
    return {
        "min_separation_true_m": min((f.min_separation_m for f in figs), default=math.nan),
        "min_separation_measured_m": min((f.min_separation_m for f in meas), default=math.nan),
        "protective_distance_max_m": max((f.protective_distance_max_m for f in figs), default=math.nan),
        "time_below_protective_s": sum(f.time_below_protective_s for f in figs),
        "ssm_stops": sum(f.stops for f in figs),
    }


def _goal_and_time_figures(run) -> dict[str, Any]:
    """Moved goals (count, largest offset) and the mean metric / planning times of a run's plans."""
    return {
        "goal_moved_plans": sum(1 for r in run.records if r.goal_rule == "nearest_valid"),
        "goal_offset_deg_max": max((r.goal_offset_deg for r in run.records), default=0.0),
        "metrics_ms_mean": run.metrics_ms_mean,
        "plan_time_ms_mean": float(np.mean([r.times_s["T"] for r in run.records]) * 1e3) if run.records else math.nan,
    }


def _mm(x: float) -> str:
    return "–" if not math.isfinite(x) else f"{x * 1e3:.1f}"


def _safety_markdown(rows: list[dict[str, Any]]) -> str:
    """The safety table: separations, stops, ground-truth contact (plans, deepest overlap), moved goals."""
    lines = [
        "| input | experiment | planner | plans | solved | executed | min separation (mm) | loop stops "
        "| contact plans | max penetration (mm) | goals moved | max goal offset (°) |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['input']} | {r['experiment']} | {r['planner']} | {r['plans']} | {r['solved']} | {r['executed']} "
            f"| {_mm(r['min_separation_true_m'])} | {r['loop_stops']} | {r['contact_plans']} "
            f"| {_mm(r['penetration_max_m'])} | {r['goal_moved_plans']} | {r['goal_offset_deg_max']:.1f} |"
        )
    total = sum(r["contact_plans"] for r in rows)
    deepest = max((r["penetration_max_m"] for r in rows), default=0.0)
    lines += [
        "",
        f"Ground-truth contact: {total} executed plan(s) touched the person, deepest overlap {deepest * 1e3:.1f} mm "
        "(robot collision spheres vs. the person's capsules; the spheres stand out of the links by ≤ 15 mm). "
        "Contact happens when the person moves into the robot later than its stopping distance allows: the loop "
        "stops along the path, but not before the hand arrives. It is reported, not filtered.",
        "Goals moved: plans whose reach point (Eqs. 6–7) was blocked and replaced by the nearest acceptable point "
        "on the workspace sphere (hrieval.live.reach.resolve_target); each plan's record holds both points.",
    ]
    return "\n".join(lines) + "\n"


def _figure(series: dict, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hrieval.report.figures import planner_color

    inputs = sorted(series)
    exps = sorted({e for s in series.values() for e in s})
    fig, axes = plt.subplots(len(inputs), len(exps), figsize=(4.2 * len(exps), 3.0 * len(inputs)), squeeze=False)
    for r, inp in enumerate(inputs):
        for c, exp in enumerate(exps):
            ax = axes[r][c]
            drawn = False
            for planner, ys in sorted(series[inp].get(exp, {}).items()):
                y = np.array([np.nan if v is None else v for v in ys], float)
                ax.plot(
                    np.arange(1, len(y) + 1), y, marker="o", ms=2.5, lw=1.0, label=planner, color=planner_color(planner)
                )
                drawn |= bool(np.isfinite(y).any())
            if not drawn:
                msg = "no iteration with ≥ 2 solved plans"
                ax.text(0.5, 0.5, msg, ha="center", va="center", transform=ax.transAxes)
            ax.xaxis.get_major_locator().set_params(integer=True)
            ax.set_ylim(0, 1)
            ax.set_title(f"{exp} · {inp}")
            ax.set_xlabel("iteration")
            if c == 0:
                ax.set_ylabel("TPIx")
            ax.grid(alpha=0.3)
    axes[0][-1].legend(fontsize=7, loc="lower right")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _comparison_markdown(rows: Sequence[dict[str, Any]]) -> str:
    lines = [
        "| input | updates | scene time (s) | observed (Hz) | capacity (Hz) | mean (ms) | frames skipped "
        "| paper (Hz) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        paper = r.get("paper_hz")
        lines.append(
            f"| {r['input']} | {r['updates']} | {r['duration_s']:g} | {r['observed_hz']:.2f} | "
            f"{r['capacity_hz']:.2f} | {r['mean_ms']:.1f} | {r['frames_skipped']} | "
            f"{'–' if paper is None else f'{paper:g}'} |"
        )
    lines += [
        "",
        "One worker takes the newest frame of a 30 Hz sensor whenever it is free; each frame's measured "
        "processing time advances scene time (perception alone, no planning). raw_pointcloud: no crop, no "
        "voxel grid, a ray per point; pointcloud: crop + voxel grid; depth: the depth map.",
    ]
    return "\n".join(lines) + "\n"


def write_rate_comparison(rows: Sequence[dict[str, Any]], *, out_dir: str | Path) -> list[str]:
    """``dynamic_rate_comparison.csv/.md`` of the three-input comparison rows (nothing when there are none);
    returns the files written."""
    if not rows:
        return []
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fc = out / "dynamic_rate_comparison.csv"
    _write_csv(fc, [dict(r) for r in rows])
    fm = out / "dynamic_rate_comparison.md"
    fm.write_text(_comparison_markdown(rows))
    return [str(fc), str(fm)]


def _write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    if not rows:
        path.write_text("")
        return
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def write_dynamic_report(
    runs, *, out_dir: str | Path = "report", comparison: Sequence[dict[str, Any]] = ()
) -> DynamicReport:
    """Write ``dynamic_tpix.png``, ``dynamic_tpix_separation.png``, ``dynamic_update_rates.md/.csv``,
    ``dynamic_safety.csv/.md`` and ``dynamic_summary.json`` to ``out_dir``.

    ``comparison``: rows of the three-input rate comparison (raw cloud, filtered cloud, depth map;
    :func:`hrieval.perception.rates.measure_update_rates` as dicts), written to
    ``dynamic_rate_comparison.md/.csv`` and the summary when given."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    tp, tp_sep = tpix_per_iteration(runs)
    rates = update_rates(runs)
    files = []
    f1 = out / "dynamic_tpix.png"
    _figure(tp, f1, "TPIx per iteration (paper Eq. 5; Fig. 10 style)")
    f2 = out / "dynamic_tpix_separation.png"
    _figure(tp_sep, f2, "tpix_with_separation per iteration (Eq. 5 + minimum separation; our variant)")
    files += [str(f1), str(f2)]
    rate_rows = [{"input": k, **v} for k, v in sorted(rates.items())]
    f3 = out / "dynamic_update_rates.csv"
    _write_csv(f3, rate_rows)
    lines = [
        "| input | scene updates | mean update (ms) | capacity (Hz) | observed in the loop (Hz) | frames received "
        "| frames dropped |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rate_rows:
        lines.append(
            f"| {r['input']} | {r['updates']} | {r['mean_ms']:.2f} | {r['hz']:.1f} | {r['observed_hz']:.2f} "
            f"| {r['frames_received']} | {r['frames_dropped']} |"
        )
    lines.append("")
    lines.append(
        "Capacity: 1 / mean update time. Observed: updates per second of scene time while the loop ran (with the "
        "simulated clock, the loop's update schedule; computation costs no scene time)."
    )
    lines.append("Paper (§5.2): PointCloud 0.4 Hz raw, 0.7 Hz after PCL filtering; DepthMap 1.96 Hz.")
    f4 = out / "dynamic_update_rates.md"
    f4.write_text("\n".join(lines) + "\n")
    comparison = [dict(r) for r in comparison]
    files += write_rate_comparison(comparison, out_dir=out)
    safety = _safety_rows(runs)
    f5 = out / "dynamic_safety.csv"
    _write_csv(f5, safety)
    f7 = out / "dynamic_safety.md"
    f7.write_text(_safety_markdown(safety))
    metrics_ms = [r.metrics_time_s * 1e3 for run in runs for r in run.records if r.metrics]
    f6 = out / "dynamic_summary.json"
    summary = {
        "version": 1,
        "update_rates": rates,
        "rate_comparison": comparison,
        "metric_computation_ms": {
            "mean": float(np.mean(metrics_ms)) if metrics_ms else None,
            "median": float(np.median(metrics_ms)) if metrics_ms else None,
            "plans": len(metrics_ms),
            "paper_ms": 2.11,
        },
        "tpix": tp,
        "tpix_with_separation": tp_sep,
        "safety": safety,
        "runs": [r.as_dict() for r in runs],
    }
    f6.write_text(json.dumps(_finite(summary), indent=1, default=str))
    files += [str(f3), str(f4), str(f5), str(f7), str(f6)]
    return DynamicReport(tuple(files), tp, tp_sep, rates)


def _finite(obj: Any) -> Any:
    """JSON-safe copy: NaN / inf become None, tuples lists."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): _finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite(v) for v in obj]
    if isinstance(obj, np.generic):
        return _finite(obj.item())
    return obj
