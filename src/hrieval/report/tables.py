"""Table 1 (paper §5.1) and the statistics tables of a campaign, as text for the terminal."""

from __future__ import annotations

import math
from pathlib import Path

from hrieval.report.analysis import OVERALL, TPIX_METRICS, CampaignReport, ExperimentResult, Table1Row, analyse

#: The V columns are ratios in [0, 1] (mean / largest mean), marked "(rel.)"; the paper heads them "(%)".
TABLE1_HEADER = (
    "Planner",
    "Time(rel.)",
    "Length(rel.)",
    "Clearance(rel.)",
    "Smoothness(rel.)",
    "TPIx",
    "T mean (ms)",
    "Person(rel.)",
    "person min (cm)",
    "success",
)

TPIX_NOTE = (
    "TPIx = Eq. 5 on the percentage values V = mean / largest mean among the planners of an experiment "
    "(time T, length, clearance, smoothness; polarity 1, 1, 0, 1), printed as ratios in [0, 1] (rel.); clearance is "
    "the exact distance (coal, robot meshes + phone vs every shape). A column whose largest mean is 0 is all 1.00. "
    "Person(rel.) is the same value for the exact clearance to the person alone and person min the mean of the "
    "runs' minimum person clearance; neither enters TPIx. The paper's printed TPIx column cannot be recomputed "
    "from its own percentage columns (KPIECE: 0.25 from its row, 0.40 printed); we implement Eq. 5 as printed."
)


def _pct(x: float) -> str:
    return "-" if not math.isfinite(x) else f"{x:.2f}"


def _cm(x: float) -> str:
    return "-" if not math.isfinite(x) else f"{100 * x:.1f}"


def success_text(row: Table1Row) -> str:
    s = row.success
    if s.n == 0:
        return "-"
    return f"{100 * s.rate:.0f}% [{100 * s.low:.0f}, {100 * s.high:.0f}] of {s.n}"


def table1_rows(result: ExperimentResult) -> list[tuple[str, ...]]:
    """Table 1's rows for one experiment (or overall), as strings."""
    return [
        (
            r.planner,
            *(_pct(r.v[m]) for m in TPIX_METRICS),
            f"{r.tpix:.2f}",
            f"{1e3 * r.means['time']:.1f}",
            _pct(r.person.get("v", math.nan)),
            _cm(r.person.get("min", math.nan)),
            success_text(r),
        )
        for r in result.table1
    ]


def _grid(header: tuple[str, ...], rows: list[tuple[str, ...]]) -> str:
    widths = [max(len(header[i]), *(len(r[i]) for r in rows)) if rows else len(header[i]) for i in range(len(header))]

    def line(cells: tuple[str, ...]) -> str:
        return "  ".join(
            c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(cells, widths, strict=True))
        )

    return "\n".join([line(header), "  ".join("-" * w for w in widths), *(line(r) for r in rows)])


def format_table1(
    source: str | Path | CampaignReport, *, campaign: int | str | None = None, per_experiment: bool = True
) -> str:
    """Table 1 of a campaign as plain text: overall, then (``per_experiment``) one block per experiment.

    ``source`` is a result database path or an :func:`~hrieval.report.analysis.analyse` result.
    """
    report = source if isinstance(source, CampaignReport) else analyse(source, campaign=campaign)
    c = report.campaign
    runs = max((p.runs for e in report.experiments for p in e.planners.values()), default=0)
    title = (
        f"Table 1 — {c.name} ({c.config_hash}): {len(report.experiments)} experiment(s), "
        f"{report.runs} runs, up to {runs} runs per planner and experiment; means over solved runs"
    )
    blocks = [title, ""]
    results = [report.overall, *report.experiments] if per_experiment else [report.overall]
    for result in results:
        heading = (
            "Overall (mean of the experiments' V and TPIx)"
            if result.name == OVERALL
            else (f"Experiment {result.name}" + (f" (posture {result.posture})" if result.posture else ""))
        )
        blocks.append(heading)
        blocks.append(_grid(TABLE1_HEADER, table1_rows(result)))
        if result.excluded:
            blocks.append(f"no solved run, no TPIx: {', '.join(result.excluded)}")
        blocks.append("")
    blocks.append(TPIX_NOTE)
    return "\n".join(blocks)
