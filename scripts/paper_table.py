"""Our Table 1 beside the paper's, cell by cell, for one or more stored campaigns.

    python scripts/paper_table.py paper_static.db paper_moveit.db [ablation.db ...] > table.md

Each argument is a result database (``hrieval bench … --db FILE``); its last campaign is read, or
``FILE:CAMPAIGN`` names one. For each campaign the overall Table 1 (mean over the experiments of the
percentage values V and of TPIx, as the paper's table) is printed as a Markdown table with the paper's
value beside ours in every cell, then the means behind it (T in ms, length in the campaign's distance,
clearance in m, smoothness). The paper's row for RRTConnect does not exist (it is MoveIt's default, not one
of the paper's four planners).
"""

from __future__ import annotations

import sys

from hrieval.report.analysis import TPIX_METRICS, analyse

#: Table 1 of Hernández et al. 2024 (Time, Length, Clearance, Smoothness percentage values, TPIx).
PAPER_TABLE1: dict[str, tuple[float, float, float, float, float]] = {
    "KPIECE1": (1.00, 1.00, 1.00, 1.00, 0.40),
    "PRM": (0.04, 0.09, 0.84, 0.00, 0.94),
    "RRT": (0.10, 0.12, 0.87, 0.09, 0.91),
    "SPARS": (0.17, 0.16, 0.86, 0.24, 0.86),
}
COLUMNS = ("Time", "Length", "Clearance", "Smoothness")


def _cell(ours: float, paper: float | None) -> str:
    return f"{ours:.2f}" if paper is None else f"{ours:.2f} ({paper:.2f})"


def campaign_table(source: str) -> str:
    path, _, campaign = source.partition(":")
    report = analyse(path, campaign=campaign or None)
    c = report.campaign
    pipeline = c.scenario.get("pipeline", {})
    planners = {p.get("label", p.get("planner")): p for p in c.scenario.get("planners", [])}
    lines = [
        f"### {c.name} ({c.config_hash}) — {report.runs} runs, time limit {c.scenario.get('time_limit')} s, "
        f"distance {pipeline.get('distance')}, simplify {pipeline.get('simplify')}",
        "",
        "Overall Table 1, ours (paper's in brackets); ranks by TPIx: "
        + ", ".join(r.planner for r in sorted(report.overall.table1, key=lambda r: -r.tpix)),
        "",
        "| Planner | " + " | ".join(f"{c}(rel.)" for c in COLUMNS) + " | TPIx | success |",
        "|---|" + "---|" * (len(COLUMNS) + 2),
    ]
    for r in report.overall.table1:
        paper = PAPER_TABLE1.get(r.planner)
        cells = [_cell(r.v[m], paper[i] if paper else None) for i, m in enumerate(TPIX_METRICS)]
        termination = planners.get(r.planner, {}).get("termination")
        name = r.planner + (f" [{termination}]" if termination else "")
        s = r.success
        lines.append(
            f"| {name} | "
            + " | ".join(cells)
            + f" | {_cell(r.tpix, paper[4] if paper else None)} | {100 * s.rate:.0f} % of {s.n} |"
        )
    lines += [
        "",
        "Means over solved runs, averaged over the experiments:",
        "",
        "| Planner | T (ms) | length | clearance (m) | smoothness |",
        "|---|---|---|---|---|",
    ]
    for r in report.overall.table1:
        m = r.means
        lines.append(
            f"| {r.planner} | {1e3 * m['time']:.1f} | {m['length']:.3f} | {m['clearance']:.4f} | "
            f"{m['smoothness']:.4f} |"
        )
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    if not argv:
        print(__doc__, file=sys.stderr)
        return 2
    print("\n\n".join(campaign_table(a) for a in argv))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
