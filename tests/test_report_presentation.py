"""What a reader of the report sees: one colour per planner, times in ms with intervals that stay >= 0, tables
that scroll inside a narrow screen instead of widening the page."""

from __future__ import annotations

import math
import re
import sqlite3

import numpy as np
import pytest

from _store_util import make_db
from hrieval.metrics.stats import bootstrap_mean_interval, summarize
from hrieval.report import write_report
from hrieval.report.figures import PLANNER_COLORS, planner_color


def test_a_planner_keeps_its_colour_whatever_else_is_in_the_report():
    def colors(planners: tuple[str, ...]) -> dict[str, str]:  # what every figure draws with
        return {p: planner_color(p) for p in planners}

    alone = colors(("PRM",))
    several = colors(("RRT", "KPIECE1", "SPARS", "PRM", "RRTConnect"))
    reordered = colors(("RRTConnect", "PRM"))
    assert alone["PRM"] == several["PRM"] == reordered["PRM"] == PLANNER_COLORS["PRM"]
    assert planner_color("rrtconnect") == PLANNER_COLORS["RRTConnect"]
    assert len(set(PLANNER_COLORS.values())) == len(PLANNER_COLORS)  # every known planner its own colour
    assert planner_color("MyPlanner") == planner_color("MyPlanner")  # unknown names: stable too


def test_bootstrap_interval_of_a_skewed_time_stays_within_the_data():
    times = np.array([0.001] * 9 + [1.0])  # one slow run: the t-interval of the mean goes below 0
    assert summarize(times).ci_low < 0
    low, high = bootstrap_mean_interval(times)
    assert 0.001 <= low <= times.mean() <= high <= 1.0
    assert bootstrap_mean_interval(times) == (low, high)  # seeded: the same page twice
    assert bootstrap_mean_interval([2.0, 2.0, 2.0]) == (2.0, 2.0)
    assert all(math.isnan(v) for v in bootstrap_mean_interval([1.0]))


def _stats_rows(page: str, label: str) -> list[list[str]]:
    rows = re.findall(r"<tr>(<td>[^<]*</td>(?:<td>[^<]*</td>)+)</tr>", page)
    cells = [re.findall(r"<td>([^<]*)</td>", r) for r in rows]
    return [c for c in cells if len(c) == 10 and c[1] == label]


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("report")
    db = make_db(tmp / "r.db", runs=4)
    with sqlite3.connect(db) as c:  # KPIECE1 on E1: seven fast runs and one of 2 s -> a skewed sample
        ids = [r[0] for r in c.execute("SELECT id FROM runs WHERE planner = 'KPIECE1' AND solved ORDER BY id")]
        c.execute("UPDATE runs SET time_total = 0.001, time_plan = 0.001 WHERE planner = 'KPIECE1' AND solved")
        c.execute("UPDATE runs SET time_total = 2.0, time_plan = 2.0 WHERE id = ?", (ids[0],))
    return write_report(db, tmp / "report").html.read_text()


def test_statistics_show_times_in_ms_without_e_notation_and_no_negative_interval(page):
    assert "planning time T (s)" not in page
    rows = _stats_rows(page, "planning time T (ms)")
    assert len(rows) >= 6  # 3 planners x (pooled, E1, E2)
    for r in rows + _stats_rows(page, "it, interpolate (ms)"):
        assert not any("e" in v for v in r[3:]), r
        assert float(r[6]) >= 0.0, r  # 95 % CI low
    kpiece = [r for r in rows if r[0] == "KPIECE1"]
    assert any(float(r[6]) < float(r[3]) < float(r[7]) for r in kpiece)
    assert all(float(r[6]) >= 1.0 for r in kpiece)  # the smallest time is 1 ms; the interval stays above it


def test_every_table_scrolls_inside_its_own_box(page):
    assert page.count("<table>") == page.count("<div class='scroll'><table>") > 10
    assert re.search(r"\.scroll \{ overflow-x: auto;", page)
