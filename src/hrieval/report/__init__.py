"""Report stage of hrieval: Table 1, statistics, figures like the paper's and one self-contained HTML page.

- :func:`write_report`: ``report/index.html`` + PNG and SVG figures + ``table1.txt`` for a campaign.
- :func:`format_table1`: Table 1 as text for the terminal.
- :func:`analyse`: the numbers behind both, as typed values.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from hrieval.errors import StoreError
from hrieval.report.analysis import CampaignReport, ExperimentResult, PlannerData, Table1Row, analyse
from hrieval.report.tables import TPIX_NOTE, format_table1


@dataclass(frozen=True)
class ReportPaths:
    out_dir: Path
    html: Path
    """The self-contained page (figures embedded)."""
    table1: Path
    """Table 1 as text."""
    figures: dict[str, tuple[Path, Path]]
    """Figure name -> (PNG, SVG)."""
    dynamic: tuple[Path, ...] = ()
    """For a dynamic or live campaign: the dynamic report's files (Fig. 10-style TPIx per iteration, update
    rates, safety table, summary JSON; :func:`hrieval.report.dynamic.write_dynamic_report`)."""


def preload(*, figures: bool = True) -> None:
    """Import what analysing and drawing a report uses: ``scipy.stats``, and with ``figures`` matplotlib's Agg
    canvas and font list (which matplotlib builds on its first use in a new ``HOME``). Seconds a caller can
    spend while it waits for something else: ``hrieval bench`` does it while the campaign's workers start and
    warm up, and waits for it before the first timed run."""
    import scipy.stats  # noqa: F401

    if figures:
        import matplotlib.backends.backend_agg  # noqa: F401
        import matplotlib.figure  # noqa: F401
        import matplotlib.font_manager  # noqa: F401  (reads, or on a first use builds, the font list)


def write_report(
    db_path: str | Path,
    out_dir: str | Path = "report",
    *,
    campaign: int | str | None = None,
    analysed: CampaignReport | None = None,
) -> ReportPaths:
    """Write the report of a campaign of ``db_path`` (default: the one updated last) into ``out_dir``.

    Every campaign gets Table 1, the statistics, the figures and the HTML page over its stored runs; a
    dynamic or live campaign (the live loop's plans) also gets the dynamic report, read back from the store.
    ``analysed``: the campaign's :func:`analyse` result when the caller has it already (it is not analysed again).
    """
    from hrieval.report.figures import save_figures
    from hrieval.report.html import render_html

    report = analyse(db_path, campaign=campaign) if analysed is None else analysed
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
        figures = save_figures(report, out)
        table1 = out / "table1.txt"
        table1.write_text(format_table1(report) + "\n", encoding="utf-8")
        dynamic: tuple[Path, ...] = ()
        if report.campaign.kind != "static":
            from hrieval.report.dynamic import write_dynamic_report
            from hrieval.report.live_runs import read_runs

            runs = read_runs(db_path, campaign=report.campaign.id)
            dynamic = tuple(Path(f) for f in write_dynamic_report(runs, out_dir=out).files)
        page = out / "index.html"
        page.write_text(render_html(report, figures, dynamic), encoding="utf-8")
    except OSError as exc:
        raise StoreError(f"cannot write the report into {out}: {exc}") from exc
    return ReportPaths(out, page, table1, figures, dynamic)


__all__ = [
    "TPIX_NOTE",
    "CampaignReport",
    "ExperimentResult",
    "PlannerData",
    "ReportPaths",
    "Table1Row",
    "analyse",
    "format_table1",
    "preload",
    "write_report",
]
