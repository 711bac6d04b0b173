"""The table of a problem-set campaign (MotionBenchMaker): per problem set's scenario and planner, how many
problems were valid in our model, solved, and free against the exact geometry, with the planning-time median;
and the list of the invalid ones with the reason (never dropped).

A problem's experiment carries its identity in the stored scene (``scene["problem"]``: set, index, request
file and sha256 of scene and request; :func:`hrieval.campaign.problems.problem_set_scenario`), so the table is
read back from any result database. Definitions per run:

- **valid**: the start and the goal pass our collision model (status neither INVALID_START nor INVALID_GOAL);
- **exact-valid**: valid, or invalid in our model only: the invalid state is clear of the world in the exact
  geometry (``extra["exact_start_m"]`` / ``extra["exact_goal_m"]`` > 0, coal on the collision meshes) — the
  problems a conservative model loses to its margins;
- **solved**: an exact solution (EXACT) whose path passed the checker at every waypoint (``correct``);
- **exact-free**: solved, and no contact in the exact geometry (coal on the collision meshes and the scene's
  primitives, every moving link) at 200 states evenly spaced along the final path (``extra["exact_free"]``,
  :func:`hrieval.campaign.problems.exact_notes`);
- **plan median**: of the solved runs' planning time pt (ms), and of T = ppt + it + st + pt.
"""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass
from pathlib import Path

from hrieval.errors import StoreError
from hrieval.store.db import open_store

_INVALID = ("INVALID_START", "INVALID_GOAL")


@dataclass(frozen=True)
class ProblemRow:
    """One (problem set's scenario, planner) line; ``scenario`` "all" sums the others."""

    scenario: str
    planner: str
    runs: int
    valid: int
    exact_valid: int
    solved: int
    exact_free: int
    plan_median_ms: float
    plan_mean_ms: float
    total_median_ms: float


@dataclass(frozen=True)
class ProblemTable:
    campaign: str
    rows: tuple[ProblemRow, ...]
    invalid: tuple[tuple[str, str, str, float], ...]
    """(experiment, planner, reason, exact distance of the invalid state in m or NaN) of every run whose start
    or goal is invalid in our model."""
    unsolved: tuple[tuple[str, str, str, str], ...]
    """(experiment, planner, status, reason) of every valid run without an exact solution."""


def _median(values: list[float]) -> float:
    return statistics.median(values) * 1e3 if values else math.nan


def _row(scenario: str, planner: str, runs: list[dict]) -> ProblemRow:
    solved = [r for r in runs if r["status_name"] == "EXACT" and r["correct"]]
    free = [r for r in solved if (r.get("extra") or {}).get("exact_free")]
    plan = [r["time_plan"] for r in solved]
    return ProblemRow(
        scenario=scenario,
        planner=planner,
        runs=len(runs),
        valid=sum(r["status_name"] not in _INVALID for r in runs),
        exact_valid=sum(r["status_name"] not in _INVALID or _exact_clear(r) for r in runs),
        solved=len(solved),
        exact_free=len(free),
        plan_median_ms=_median(plan),
        plan_mean_ms=statistics.fmean(plan) * 1e3 if plan else math.nan,
        total_median_ms=_median([r["time_total"] for r in solved]),
    )


def _exact_distance(run: dict) -> float:
    """The exact distance of a run's invalid start or goal to the world (m), NaN when not measured."""
    extra = run.get("extra") or {}
    d = extra.get("exact_start_m", extra.get("exact_goal_m"))
    return math.nan if d is None else float(d)


def _exact_clear(run: dict) -> bool:
    return _exact_distance(run) > 0.0


def _exact_note(d: float) -> str:
    if math.isnan(d):
        return ""
    return f"; exact geometry: {'clear by' if d > 0 else 'in contact,'} {d * 1e3:.1f} mm"


def problem_table(db_path: str | Path, *, campaign: int | str | None = None) -> ProblemTable:
    """The problem-set table of a campaign of ``db_path`` (default: the one updated last).

    Raises :class:`StoreError` when the campaign has no problem-set experiment."""
    with open_store(db_path, readonly=True) as store:
        info = store.campaign(campaign)
        sets = {e.name: e.scene["problem"]["set"] for e in store.experiments(info.id) if e.scene.get("problem")}
        if not sets:
            raise StoreError(
                f"campaign {info.name} of {db_path} has no problem-set experiments (hrieval bench --problems)"
            )
        rows = [r for r in store.run_rows(info.id) if r["experiment"] in sets]
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        groups.setdefault((sets[r["experiment"]], r["planner"]), []).append(r)
        groups.setdefault(("all", r["planner"]), []).append(r)
    ordered = sorted(groups, key=lambda k: (k[0] == "all", k[0], k[1]))
    return ProblemTable(
        campaign=info.name,
        rows=tuple(_row(s, p, groups[(s, p)]) for s, p in ordered),
        invalid=tuple(
            (r["experiment"], r["planner"], r["reason"], _exact_distance(r))
            for r in rows
            if r["status_name"] in _INVALID
        ),
        unsolved=tuple(
            (r["experiment"], r["planner"], r["status_name"], r["reason"])
            for r in rows
            if r["status_name"] not in _INVALID and not (r["status_name"] == "EXACT" and r["correct"])
        ),
    )


def format_problem_table(table: ProblemTable, *, reference: dict[str, float] | None = None) -> str:
    """The table as text; ``reference`` (e.g. VAMP's published ``{"plan_median_ms": 0.039}``) adds the ratio of
    the "all" plan median to it."""
    head = (
        f"{'scenario':18} {'planner':14} {'runs':>5} {'valid':>5} {'exact-valid':>11} {'solved':>6} {'exact-free':>10} "
    )
    head += f"{'pt median':>10} {'pt mean':>9} {'T median':>9}"
    units = " " * (18 + 1 + 14 + 1 + 5 + 1 + 5 + 1 + 11 + 1 + 6 + 1 + 10) + f" {'(ms)':>10} {'(ms)':>9} {'(ms)':>9}"
    lines = [f"problem set campaign {table.campaign}", head, units]
    for r in table.rows:
        counts = f"{r.runs:5d} {r.valid:5d} {r.exact_valid:11d} {r.solved:6d} {r.exact_free:10d}"
        times = f"{r.plan_median_ms:10.2f} {r.plan_mean_ms:9.2f} {r.total_median_ms:9.2f}"
        lines.append(f"{r.scenario:18} {r.planner:14} {counts} {times}")
    if reference and "plan_median_ms" in reference:
        for r in table.rows:
            if r.scenario == "all" and math.isfinite(r.plan_median_ms):
                ratio = r.plan_median_ms / reference["plan_median_ms"]
                lines.append(f"{r.planner}: pt median {ratio:.1f} x the reference's {reference['plan_median_ms']} ms")
    exact = sum(d > 0 for *_, d in table.invalid)
    lines.append(f"{len(table.invalid)} runs with a start or goal invalid in our model ({exact} of them clear in the "
                 f"exact geometry); {len(table.unsolved)} valid runs unsolved")  # fmt: skip
    return "\n".join(lines)


def write_problem_report(table: ProblemTable, out_dir: str | Path) -> Path:
    """``problems.txt`` in ``out_dir``: the table, then every invalid and every unsolved run with its reason."""
    out = Path(out_dir)
    lines = [format_problem_table(table), "", "invalid (start or goal in collision in our model):"]
    lines += [f"  {e} {p}: {why}{_exact_note(d)}" for e, p, why, d in table.invalid] or ["  none"]
    lines += ["", "valid but unsolved:"]
    lines += [f"  {e} {p}: {status} {why}" for e, p, status, why in table.unsolved] or ["  none"]
    try:
        out.mkdir(parents=True, exist_ok=True)
        path = out / "problems.txt"
        path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    except OSError as exc:
        raise StoreError(f"cannot write the problem report into {out}: {exc}") from exc
    return path


__all__ = ["ProblemRow", "ProblemTable", "format_problem_table", "problem_table", "write_problem_report"]
