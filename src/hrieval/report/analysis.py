"""The numbers of a campaign report: per experiment and overall, per planner, per metric.

Conventions (stated in the report too):

- Path metrics and the planning time are summarised over the **solved** runs (exact solutions); the
  success rate (with its Wilson interval) says how many runs that is.
- Table 1 (paper §5.1): per experiment, each metric's percentage value V is the planner's mean divided by
  the largest mean among the planners on that experiment (:func:`hrieval.metrics.percentage_values`), and
  TPIx is Eq. 5 on the four metrics time (T), length, clearance (mean) and smoothness
  (:func:`hrieval.metrics.tpix`). Clearance is the exact distance (robot meshes + phone vs every shape, coal);
  the clearance to the person alone has its own column (its percentage value, the means of its mean and
  minimum) and is not part of TPIx. A column whose largest mean is 0 (below the metric's tolerance) is all
  1.0 (:func:`hrieval.metrics.percentage_values`). The overall row of a planner averages its per-experiment V
  and TPIx (Eq. 5 is linear in V, so both readings agree). A planner without a solved run on an experiment has no TPIx
  there.
- Significance: Kruskal–Wallis over the planners of an experiment, and pairwise two-sided Mann–Whitney U
  with Cliff's delta as the effect size, p-values Holm-adjusted over the pairs of one metric.
"""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import dataclass, field
from itertools import combinations
from pathlib import Path
from typing import Any

import numpy as np

from hrieval.errors import StoreError
from hrieval.metrics import (
    Comparison,
    KruskalResult,
    SuccessRate,
    Summary,
    compare,
    kruskal,
    percentage_values,
    success_rate,
    summarize,
    tpix,
)
from hrieval.store.db import CampaignInfo, ExperimentInfo, open_store
from hrieval.store.records import CLEARANCE_PARTS

#: metric name -> (runs column, label with unit)
METRICS: dict[str, tuple[str, str]] = {
    "time": ("time_total", "planning time T (s)"),
    "ppt": ("time_plan", "ppt, plan (s)"),
    "it": ("time_interpolate", "it, interpolate (s)"),
    "st": ("time_simplify", "st, simplify (s)"),
    "pt": ("time_process", "pt, process (s)"),
    "length": ("length", "path length (rad)"),
    "smoothness": ("smoothness", "smoothness"),
    "clearance": ("clearance_mean", "mean exact clearance (m)"),
    "clearance_min": ("clearance_min", "minimum exact clearance (m)"),
    "tcp_length": ("tcp_length", "tool0 path length (m)"),
    "clearance_person": ("clearance_person", "mean clearance to the person (m)"),
    "clearance_person_min": ("clearance_person_min", "minimum clearance to the person (m)"),
    "clearance_static": ("clearance_static", "mean clearance to the static scene (m)"),
    "clearance_static_min": ("clearance_static_min", "minimum clearance to the static scene (m)"),
    "clearance_bound": ("clearance_bound", "mean clearance bound of the planner (m)"),
    "clearance_bound_min": ("clearance_bound_min", "minimum clearance bound of the planner (m)"),
}
#: Metrics read from the long table (a run row's ``clearance_parts``), not from a ``runs`` column.
PART_METRICS = frozenset(CLEARANCE_PARTS)
#: The four metrics of Table 1 and TPIx, in the paper's column order.
TPIX_METRICS = ("time", "length", "clearance", "smoothness")
OVERALL = "overall"


@dataclass(frozen=True)
class PlannerData:
    """One planner on one experiment (or overall): its runs' values."""

    planner: str
    values: dict[str, np.ndarray]
    """metric -> (n_solved,) float64 over the solved runs."""
    runs: int
    solved: int
    correct: int
    status_counts: dict[str, int]
    roadmap_time: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    """'fresh' / 'reused' -> {'ppt', 'construction', 'query'} -> (n,) seconds, over the solved runs that
    built / reused a roadmap (multi-query reuse); construction and query as the planner reports them (NaN
    where it does not)."""

    @property
    def success(self) -> SuccessRate:
        return success_rate(self.solved, self.runs)

    def summary(self, metric: str) -> Summary:
        return summarize(self.values.get(metric, np.zeros(0)))


@dataclass(frozen=True)
class Table1Row:
    planner: str
    v: dict[str, float]
    """metric -> percentage value V in [0, 1] (Table 1's columns)."""
    tpix: float
    means: dict[str, float]
    success: SuccessRate
    experiments: int = 1
    """Experiments averaged into this row."""
    person: dict[str, float] = field(default_factory=dict)
    """Clearance to the person alone: ``"v"`` its percentage value (mean / largest mean, higher is farther),
    ``"mean"`` and ``"min"`` the means over the solved runs of the mean and minimum person clearance (m);
    NaN when the runs have none (a database from before the exact clearances)."""


@dataclass(frozen=True)
class PairTest:
    metric: str
    a: str
    b: str
    comparison: Comparison
    p_holm: float


@dataclass(frozen=True)
class Significance:
    metric: str
    kruskal: KruskalResult | None
    pairs: tuple[PairTest, ...]


@dataclass(frozen=True)
class ExperimentResult:
    name: str
    posture: str
    planners: dict[str, PlannerData]
    table1: tuple[Table1Row, ...]
    significance: tuple[Significance, ...]
    excluded: tuple[str, ...] = ()
    """Planners without a solved run here (no TPIx)."""


@dataclass(frozen=True)
class CampaignReport:
    """Everything a report shows, computed once from the database."""

    campaign: CampaignInfo
    experiments: tuple[ExperimentResult, ...]
    overall: ExperimentResult
    """All experiments pooled (statistics) and Table 1 averaged over experiments."""
    planners: tuple[str, ...]
    sessions: list[dict]
    experiment_info: tuple[ExperimentInfo, ...]
    failures: list[tuple[str, str, str, int, str, str]]
    """(experiment, query, planner, run, status, reason) of every unsolved run."""
    db_path: Path

    @property
    def runs(self) -> int:
        return sum(p.runs for p in self.overall.planners.values())


def _planner_data(name: str, rows: list[dict]) -> PlannerData:
    solved = [r for r in rows if r["solved"]]
    values = {m: np.array([_value(r, m, col) for r in solved], dtype=np.float64) for m, (col, _) in METRICS.items()}
    statuses: dict[str, int] = defaultdict(int)
    for r in rows:
        statuses[r["status_name"]] += 1
    roadmap = {}
    for kind in ("fresh", "reused"):
        sel = [r for r in solved if r["roadmap"] == kind]
        if sel:
            roadmap[kind] = {
                "ppt": np.array([r["time_plan"] for r in sel], dtype=np.float64),
                "construction": np.array([_num(r["extra"].get("last_construction_time_s")) for r in sel]),
                "query": np.array([_num(r["extra"].get("last_query_time_s")) for r in sel]),
            }
    return PlannerData(
        planner=name,
        values=values,
        runs=len(rows),
        solved=len(solved),
        correct=sum(1 for r in solved if r["correct"]),
        status_counts=dict(statuses),
        roadmap_time=roadmap,
    )


def _value(row: dict, metric: str, col: str) -> float:
    x = row.get("clearance_parts", {}).get(metric) if metric in PART_METRICS else row[col]
    return np.nan if x is None else float(x)


def _num(x: object) -> float:
    return float(x) if isinstance(x, int | float) and not isinstance(x, bool) else math.nan


def _table1(planners: dict[str, PlannerData]) -> tuple[tuple[Table1Row, ...], tuple[str, ...]]:
    means = {}
    excluded = []
    for name, pd in planners.items():
        if pd.solved == 0:
            excluded.append(name)
            continue
        row = {m: float(np.nanmean(pd.values[m])) for m in TPIX_METRICS}
        if not all(math.isfinite(v) for v in row.values()):
            excluded.append(name)
            continue
        means[name] = row
    if not means:
        return (), tuple(excluded)
    v = percentage_values(means)
    index = tpix(means)
    person = _person(planners, list(means))
    rows = tuple(
        Table1Row(name, v[name], index[name], means[name], planners[name].success, person=person[name])
        for name in planners
        if name in means
    )
    return rows, tuple(excluded)


def _person(planners: dict[str, PlannerData], names: list[str]) -> dict[str, dict[str, float]]:
    """Per planner: percentage value, mean and min of the person clearance (NaN where not stored)."""
    out = {}
    for name in names:
        pd = planners[name]
        mean = pd.values["clearance_person"]
        low = pd.values["clearance_person_min"]
        out[name] = {
            "mean": float(np.nanmean(mean)) if np.isfinite(mean).any() else math.nan,
            "min": float(np.nanmean(low)) if np.isfinite(low).any() else math.nan,
        }
    finite = {n: {"clearance_person": d["mean"]} for n, d in out.items() if math.isfinite(d["mean"])}
    v = percentage_values(finite) if finite else {}
    for name, d in out.items():
        d["v"] = v[name]["clearance_person"] if name in v else math.nan
    return out


def _holm(p: list[float]) -> list[float]:
    """Holm–Bonferroni adjusted p-values, in the input order."""
    order = sorted(range(len(p)), key=lambda i: p[i])
    adjusted = [0.0] * len(p)
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (len(p) - rank) * p[i]))
        adjusted[i] = running
    return adjusted


def _significance(planners: dict[str, PlannerData]) -> tuple[Significance, ...]:
    out = []
    for metric in TPIX_METRICS + ("clearance_min", "clearance_person_min"):
        groups = {n: pd.values[metric][~np.isnan(pd.values[metric])] for n, pd in planners.items()}
        groups = {n: g for n, g in groups.items() if g.size}
        kw = kruskal(groups) if len(groups) >= 2 else None
        pairs = [(a, b, compare(groups[a], groups[b])) for a, b in combinations(groups, 2)]
        adjusted = _holm([c.p_value for _, _, c in pairs]) if pairs else []
        out.append(
            Significance(
                metric,
                kw,
                tuple(PairTest(metric, a, b, c, p) for (a, b, c), p in zip(pairs, adjusted, strict=True)),
            )
        )
    return tuple(out)


def _overall_table1(experiments: list[ExperimentResult], planners: tuple[str, ...], pooled: dict[str, PlannerData]):
    rows = []
    for name in planners:
        per = [r for e in experiments for r in e.table1 if r.planner == name]
        if not per:
            continue
        v = {m: float(np.mean([r.v[m] for r in per])) for m in TPIX_METRICS}
        means = {m: float(np.mean([r.means[m] for r in per])) for m in TPIX_METRICS}
        person = {k: _nanmean([r.person.get(k, math.nan) for r in per]) for k in ("v", "mean", "min")}
        rows.append(
            Table1Row(
                name, v, float(np.mean([r.tpix for r in per])), means, pooled[name].success, len(per), person=person
            )
        )
    return tuple(rows)


def _nanmean(xs: list[float]) -> float:
    a = np.asarray(xs, dtype=np.float64)
    return float(np.nanmean(a)) if np.isfinite(a).any() else math.nan


def analyse(db_path: str | Path, *, campaign: int | str | None = None) -> CampaignReport:
    """Read a campaign (default: the one updated last) and compute every table of the report."""
    with open_store(db_path, readonly=True) as store:
        info = store.campaign(campaign)
        rows = store.run_rows(info.id)
        experiments = store.experiments(info.id)
        sessions = store.sessions(info.id)
    if not rows:
        raise StoreError(f"campaign {info.name} ({info.config_hash}) in {db_path} has no recorded run yet")
    planners = _planner_order(info.scenario, rows)
    results = _experiment_results(experiments, rows, planners)
    pooled_rows: dict[str, list[dict]] = defaultdict(list)
    for r in rows:
        pooled_rows[r["planner"]].append(r)
    pooled = {p: _planner_data(p, pooled_rows[p]) for p in planners}
    overall = ExperimentResult(
        OVERALL,
        "",
        pooled,
        _overall_table1(results, planners, pooled),
        _significance(pooled),
        tuple(p for p in planners if pooled[p].solved == 0),
    )
    failures = [
        (r["experiment"], r["query"], r["planner"], r["run_index"], r["status_name"], r["reason"])
        for r in rows
        if not r["solved"]
    ]
    return CampaignReport(
        campaign=info,
        experiments=tuple(results),
        overall=overall,
        planners=planners,
        sessions=sessions,
        experiment_info=tuple(experiments),
        failures=failures,
        db_path=Path(db_path),
    )


def _planner_order(scenario: dict[str, Any], rows: list[dict[str, Any]]) -> tuple[str, ...]:
    """The planners that ran, in the scenario's order, then those it does not name in the order they ran."""
    scenario_order = [p.get("label", p.get("planner")) for p in scenario.get("planners", [])]
    seen = list(dict.fromkeys(r["planner"] for r in rows))
    return tuple([p for p in scenario_order if p in seen] + [p for p in seen if p not in scenario_order])


def _experiment_results(
    experiments: list[ExperimentInfo], rows: list[dict[str, Any]], planners: tuple[str, ...]
) -> list[ExperimentResult]:
    """One :class:`ExperimentResult` per experiment with runs, in the store's order of experiments."""
    by_exp: dict[str, dict[str, list[dict]]] = defaultdict(lambda: defaultdict(list))
    for r in rows:
        by_exp[r["experiment"]][r["planner"]].append(r)
    results = []
    for e in experiments:
        if e.name not in by_exp:
            continue
        pdata = {p: _planner_data(p, by_exp[e.name][p]) for p in planners if p in by_exp[e.name]}
        t1, excluded = _table1(pdata)
        results.append(ExperimentResult(e.name, e.posture, pdata, t1, _significance(pdata), excluded))
    return results
