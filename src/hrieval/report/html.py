"""One self-contained HTML page for a campaign: tables, figures (PNG embedded as base64), provenance.

No external resource (script, font, stylesheet, image) is referenced: the page opens offline.
"""

from __future__ import annotations

import base64
import html
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hrieval.metrics.stats import bootstrap_mean_interval
from hrieval.report.analysis import (
    METRICS,
    OVERALL,
    TPIX_METRICS,
    CampaignReport,
    ExperimentResult,
)
from hrieval.report.figures import CAPTIONS
from hrieval.report.tables import TABLE1_HEADER, TPIX_NOTE, table1_rows
from hrieval.store.db import open_store

CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; margin: 2rem auto; max-width: 72rem;
       padding: 0 1rem; color: #222; line-height: 1.45; }
h1 { font-size: 1.6rem; } h2 { margin-top: 2.2rem; border-bottom: 1px solid #ddd; } h3 { margin-top: 1.4rem; }
.scroll { overflow-x: auto; max-width: 100%; margin: .6rem 0 1rem; }
table { border-collapse: collapse; font-size: .9rem; }
th, td { border: 1px solid #ddd; padding: .25rem .55rem; text-align: right; white-space: nowrap; }
th:first-child, td:first-child { text-align: left; }
th { background: #f4f4f4; } tr:nth-child(even) td { background: #fafafa; }
.note { background: #fff8e1; border-left: 4px solid #f0b400; padding: .5rem .8rem; font-size: .9rem; }
figure { margin: 1rem 0 2rem; } figure img { max-width: 100%; } figcaption { font-size: .9rem; color: #555; }
pre { overflow-x: auto; } code { background: #f4f4f4; padding: 0 .25rem; overflow-wrap: anywhere; }
details { margin: .5rem 0; } summary { cursor: pointer; }
.small { font-size: .85rem; color: #555; }
"""


def _e(x: object) -> str:
    return html.escape(str(x))


def _num(x: float, digits: int = 4) -> str:
    if x is None or not math.isfinite(x):
        return "–"
    if x != 0 and (abs(x) < 1e-3 or abs(x) >= 1e5):
        return f"{x:.3e}"
    return f"{x:.{digits}g}"


#: Metrics stored in seconds; the page shows them in milliseconds.
TIME_METRICS = frozenset({"time", "ppt", "it", "st", "pt"})


def _fixed(x: float | None, significant: int = 4) -> str:
    """``x`` with about ``significant`` digits in positional notation (no e-notation): 0.01220, 26.40, 1278."""
    if x is None or not math.isfinite(x):
        return "–"
    if x == 0:
        return "0"
    decimals = max(0, significant - 1 - math.floor(math.log10(abs(x))))
    return f"{x:.{decimals}f}"


def _label(metric: str) -> str:
    """The metric's label as the page shows it (times in ms)."""
    label = METRICS[metric][1]
    return label.replace("(s)", "(ms)") if metric in TIME_METRICS else label


def _ms(seconds: float | None) -> str:
    return _fixed(None if seconds is None else 1e3 * seconds)


def _table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    head = "".join(f"<th>{_e(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{_e(c)}</td>" for c in row) + "</tr>" for row in rows)
    # A wide table scrolls sideways inside its own box instead of widening the page (phones, 420 px).
    return f"<div class='scroll'><table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table></div>"


def _table1(result: ExperimentResult) -> str:
    out = _table(TABLE1_HEADER, table1_rows(result))
    if result.excluded:
        out += f"<p class='small'>No solved run, no TPIx: {_e(', '.join(result.excluded))}</p>"
    return out


def _stats(result: ExperimentResult) -> str:
    rows = []
    for p, pd in result.planners.items():
        for m in METRICS:
            s = pd.summary(m)
            if s.n == 0:
                continue
            low, high = bootstrap_mean_interval(pd.values.get(m, np.zeros(0)))
            fmt = _ms if m in TIME_METRICS else _num
            rows.append((p, _label(m), s.n, *map(fmt, (s.mean, s.std, s.median, low, high, s.min, s.max))))
    return _table(("planner", "metric", "n", "mean", "std", "median", "95% CI low", "95% CI high", "min", "max"), rows)


def _success(result: ExperimentResult) -> str:
    rows = []
    for p, pd in result.planners.items():
        s = pd.success
        rate = "–" if s.n == 0 else f"{100 * s.rate:.1f} % [{100 * s.low:.1f}, {100 * s.high:.1f}]"
        statuses = ", ".join(f"{k} {v}" for k, v in sorted(pd.status_counts.items()))
        rows.append((p, pd.runs, pd.solved, rate, pd.correct, statuses))
    return _table(("planner", "runs", "solved", "success rate [95% Wilson]", "correct", "statuses"), rows)


def _significance(result: ExperimentResult) -> str:
    parts = []
    for sig in result.significance:
        label = _label(sig.metric)
        kw = sig.kruskal
        head = (
            f"Kruskal–Wallis H = {_num(kw.statistic)}, p = {_num(kw.p_value)}"
            if kw is not None
            else "fewer than 2 planners"
        )
        rows = [
            (
                t.a,
                t.b,
                _num(t.comparison.u_statistic),
                _num(t.comparison.p_value),
                _num(t.p_holm),
                f"{t.comparison.cliffs_delta:+.3f}",
                t.comparison.magnitude,
            )
            for t in sig.pairs
        ]
        parts.append(f"<h4>{_e(label)} — {_e(head)}</h4>")
        if rows:
            parts.append(_table(("a", "b", "Mann–Whitney U", "p", "p (Holm)", "Cliff's δ (a vs b)", "effect"), rows))
    return "".join(parts)


def _mean_ms(seconds) -> str:
    if seconds is None or not seconds.size or not np.isfinite(seconds).any():
        return "–"
    return _ms(float(np.nanmean(seconds)))


def _roadmaps(report: CampaignReport) -> str:
    rows = []
    for e in report.experiments:
        for p, pd in e.planners.items():
            for kind in ("fresh", "reused"):
                t = pd.roadmap_time.get(kind)
                if t is None:
                    continue
                rows.append(
                    (
                        e.name,
                        p,
                        "builds" if kind == "fresh" else "reuses",
                        t["ppt"].size,
                        _mean_ms(t["ppt"]),
                        _mean_ms(t["construction"]),
                        _mean_ms(t["query"]),
                    )
                )
    if not rows:
        return ""
    return (
        "<h2>Multi-query planners: roadmap construction vs. query</h2>"
        "<p>With roadmap reuse, the first query of a scene builds the roadmap and the others reuse it. ppt is the "
        "whole plan call; construction and query are the planner's own split of it (growing the roadmap vs. "
        "connecting the query and extracting the path).</p>"
        + _table(
            ("experiment", "planner", "roadmap", "runs", "mean ppt (ms)", "mean construction (ms)", "mean query (ms)"),
            rows,
        )
    )


def _provenance(report: CampaignReport) -> str:
    rows = []
    for s in report.sessions:
        prov = s.get("provenance", {})
        m = prov.get("machine", {})
        v = prov.get("versions", {})
        g = prov.get("git") or {}
        rows.append(
            (
                s["id"],
                s["started_at"][:19].replace("T", " "),
                (s.get("finished_at") or "")[:19].replace("T", " "),
                s["state"],
                s["runs_recorded"],
                f"{s['executor']} × {s['workers']}",
                m.get("hostname", "?"),
                f"{m.get('cpu', '?')} ({m.get('usable_cpus', '?')} usable CPUs)",
                f"hrieval {v.get('hrieval')}, ompl {v.get('ompl')}, numpy {v.get('numpy')}, python {v.get('python')}",
                (g.get("commit", "?")[:10] + (" dirty" if g.get("dirty") else "")) if g else "–",
            )
        )
    return _table(
        ("session", "started (UTC)", "finished", "state", "runs", "executor", "host", "CPU", "versions", "git"), rows
    )


def _figures(paths: dict[str, tuple[Path, Path]]) -> str:
    parts = []
    for name, (png, svg) in paths.items():
        title, caption = CAPTIONS[name]
        data = base64.b64encode(png.read_bytes()).decode("ascii")
        parts.append(
            f"<figure id='{_e(name)}'><img alt='{_e(title)}' src='data:image/png;base64,{data}'>"
            f"<figcaption><b>{_e(title)}</b> — {_e(caption)}. Files: <code>{_e(png.name)}</code>, "
            f"<code>{_e(svg.name)}</code>.</figcaption></figure>"
        )
    return "".join(parts)


def _dynamic(files: tuple[Path, ...]) -> str:
    """The dynamic report of a dynamic / live campaign: its figures embedded, its tables linked."""
    if not files:
        return ""
    parts = [
        "<h2>Dynamic evaluation (the live loop, Algorithm 1)</h2>",
        "<p>TPIx per iteration over the planners' i-th plans of an experiment and input (Eq. 5; Fig. 10 style), "
        "the scene update rate per input and the safety figures, from the plans stored in the database. Table 1 "
        "above pools each planner's plans per experiment and input.</p>",
    ]
    for f in files:
        if f.suffix == ".png":
            data = base64.b64encode(f.read_bytes()).decode("ascii")
            parts.append(
                f"<figure><img alt='{_e(f.stem)}' src='data:image/png;base64,{data}'>"
                f"<figcaption>File: <code>{_e(f.name)}</code>.</figcaption></figure>"
            )
        elif f.name == "dynamic_update_rates.md":
            parts.append(f"<pre>{_e(f.read_text(encoding='utf-8'))}</pre>")
    others = ", ".join(f"<code>{_e(f.name)}</code>" for f in files if f.suffix in (".csv", ".json", ".md"))
    parts.append(f"<p class='small'>Tables: {others}.</p>")
    return "".join(parts)


def load_warning(report: CampaignReport) -> str:
    """A warning when runs were timed on an overloaded machine: a 1-minute load average above the usable cores
    (recorded with every run, ``extra.load_avg_1m`` / ``extra.cpus``); "" when none was (or none recorded it)."""
    try:
        with open_store(report.db_path, readonly=True) as store:
            rows = store.conn.execute(
                "SELECT json_extract(extra, '$.load_avg_1m'), json_extract(extra, '$.cpus') FROM runs "
                "WHERE campaign_id = ? AND json_extract(extra, '$.load_avg_1m') IS NOT NULL",
                (report.campaign.id,),
            ).fetchall()
    except Exception:  # an old database without the column layout: no warning rather than no report
        return ""
    over = [(load, cpus) for load, cpus in rows if cpus and load > cpus]
    if not over:
        return ""
    worst = max(over, key=lambda lc: lc[0] / lc[1])
    return (
        f"Machine overloaded: {len(over)} of {len(rows)} runs were timed while the 1-minute load average exceeded "
        f"the usable cores (up to {worst[0]:.1f} on {worst[1]} cores). Their planning times (T) are inflated and a "
        "planner stopped by the clock does less work; re-run on a quieter machine, or give the runs a work budget "
        "(scenario budget: {states: N}, hrieval bench --budget-states N) for plans that do not depend on the load."
    )


def _recommendation(report: CampaignReport) -> str:
    """The recommend section: TPIx ranking per experiment with its bootstrap uncertainty (docs/decisions.md)."""
    from hrieval.errors import HrievalError
    from hrieval.report.recommend import recommend

    try:
        rec = recommend(report.db_path, campaign=report.campaign.id, resamples=2000, seed=0)
    except HrievalError as exc:
        return f"<h2>Recommendation</h2><p class='small'>not available: {_e(exc)}</p>"
    parts = [
        "<h2>Recommendation</h2>",
        "<p class='small'>Configs ranked by TPIx per experiment; <i>first</i> is the share of 2,000 bootstrap "
        "resamples of the runs (stratified by query, seed 0) in which the config ranks first, <i>rank 95 %</i> the "
        "2.5–97.5 % range of its rank; pairs not distinguishable after Holm correction are named in the advice "
        "(<code>hrieval recommend</code>, docs/decisions.md).</p>",
    ]
    for scene in rec.scenes:
        rows = [
            (
                t.rank or "-",
                t.config,
                "-" if t.excluded else f"{t.score:.3f}",
                "-" if t.excluded else f"{100 * t.first:.0f} %",
                "-" if t.excluded else f"{t.rank_low:.0f}–{t.rank_high:.0f}",
                f"{t.success.rate:.2f} [{t.success.low:.2f}, {t.success.high:.2f}]" if t.success.n else "-",
            )
            for t in scene.standings
        ]
        parts += [
            f"<h3>Experiment {_e(scene.experiment)}</h3>",
            _table(("rank", "config", "TPIx", "first", "rank 95 %", "success [95 % CI]"), rows),
            f"<p><b>Advice:</b> {_e(scene.advice)}</p>",
        ]
    return "".join(parts)


def render_html(report: CampaignReport, figures: dict[str, tuple[Path, Path]], dynamic: tuple[Path, ...] = ()) -> str:
    c = report.campaign
    sc = c.scenario
    planners = ", ".join(report.planners)
    exps = ", ".join(f"{e.name} ({e.posture})" for e in report.experiments)
    results = [report.overall, *report.experiments]
    body = [
        f"<h1>hrieval report — {_e(c.name)}</h1>",
        f"<p>{_e(sc.get('description', ''))}</p>",
        _table(
            ("campaign", "value"),
            [
                ("config hash", c.config_hash),
                ("scenario", c.source),
                ("experiments", exps),
                ("planners", planners),
                ("runs recorded", report.runs),
                ("time limit per run (s)", sc.get("time_limit")),
                ("campaign seed", c.seed),
                ("roadmap reuse", "yes" if c.reuse_roadmap else "no"),
                ("database", str(report.db_path)),
            ],
        ),
        *([f"<p class='note' id='load-warning'><b>Warning.</b> {_e(w)}</p>"] if (w := load_warning(report)) else []),
        "<h2>Table 1 — percentage values and TPIx</h2>",
        f"<p class='note'>{_e(TPIX_NOTE)} Means are over the solved runs; the success column gives their share "
        "with its 95 % Wilson interval.</p>",
    ]
    for result in results:
        title = "Overall (mean of the experiments)" if result.name == OVERALL else f"Experiment {result.name}"
        body += [f"<h3>{_e(title)}</h3>", _table1(result)]
    body.append(_recommendation(report))
    body += ["<h2>Figures</h2>", _figures(figures), _dynamic(dynamic)]
    body.append("<h2>Statistics per experiment</h2>")
    body.append(
        "<p>Mean, standard deviation, median, the 95 % interval of the mean and the range over the solved runs; "
        "times in ms. The interval is a percentile bootstrap (2,000 resamples, seed 0): it stays within the data's "
        "range, so it never goes below 0 for a time, unlike a t-interval on skewed times. Success rate with the "
        "Wilson interval.</p>"
    )
    for result in results:
        title = "All experiments pooled" if result.name == OVERALL else f"Experiment {result.name}"
        body += [
            f"<h3>{_e(title)}</h3>",
            _success(result),
            f"<details><summary>Descriptive statistics ({_e(title)})</summary>{_stats(result)}</details>",
            f"<details><summary>Significance between planners ({_e(title)})</summary>"
            "<p class='small'>Two-sided Mann–Whitney U per pair, p-values Holm-adjusted over the pairs of one metric; "
            "Cliff's δ &gt; 0 means a's values tend to be larger (magnitudes after Romano et al. 2006).</p>"
            f"{_significance(result)}</details>",
        ]
    body.append(_roadmaps(report))
    if report.failures:
        rows = report.failures[:200]
        body += [
            f"<h2>Runs without an exact solution ({len(report.failures)})</h2>",
            _table(("experiment", "query", "planner", "run", "status", "reason"), rows),
        ]
    body += [
        "<h2>Provenance and timing</h2>",
        "<p>Planning times were measured with the executor and worker count of each session below. Parallel runs "
        "share the machine's memory bandwidth, caches and turbo budget, so planning times in a parallel campaign are "
        "somewhat longer than on an idle machine; with more workers than cores they inflate by the oversubscription "
        "factor. The default is one worker per usable core.</p>",
        _provenance(report),
    ]
    metrics_note = ", ".join(f"{m}: {_label(m)}" for m in TPIX_METRICS)
    body.append(f"<p class='small'>Table 1 metrics — {_e(metrics_note)}.</p>")
    return (
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
        "<meta name='viewport' content='width=device-width, initial-scale=1'>"
        f"<title>hrieval report — {_e(c.name)}</title><style>{CSS}</style></head><body>"
        + "\n".join(body)
        + "</body></html>\n"
    )
