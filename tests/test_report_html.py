"""The report folder: one self-contained HTML page, PNG and SVG figures, Table 1 as text."""

from __future__ import annotations

import re

import pytest

from _store_util import make_db
from hrieval.errors import StoreError
from hrieval.report import write_report
from hrieval.report.figures import FIGURES
from hrieval.store import open_store


def test_write_report_makes_a_self_contained_page_and_figures(tmp_path):
    db = make_db(tmp_path / "r.db", runs=3)
    paths = write_report(db, tmp_path / "report")
    assert set(paths.figures) == set(FIGURES) >= {"fig6_clearance", "fig7_relative", "fig8_smoothness", "box_time"}
    for png, svg in paths.figures.values():
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert b"<svg" in svg.read_bytes()[:2000]
    page = paths.html.read_text()
    assert page.startswith("<!DOCTYPE html>")
    # no external resources: every image is embedded, nothing is fetched
    assert not re.search(r"""(src|href)\s*=\s*['"]?(https?:)?//""", page)
    assert "<script" not in page and "<link" not in page
    assert page.count("data:image/png;base64,") == len(FIGURES)
    for needle in ("Table 1", "TPIx", "Wilson", "Mann–Whitney", "Cliff", "Provenance", "testhost", "TIMEOUT"):
        assert needle in page
    assert "Time(rel.)" in paths.table1.read_text()


def test_write_report_uses_the_analysis_it_is_given(tmp_path, monkeypatch):
    """``hrieval bench`` prints Table 1 and writes the report from one analysis: the report does not analyse
    the campaign again, and its page is the one it writes when it analyses the campaign itself."""
    import hrieval.report
    from hrieval.report.analysis import analyse

    db = make_db(tmp_path / "r.db", runs=3)
    analysed = analyse(db)
    own = write_report(db, tmp_path / "own").html.read_text()

    def again(*args, **kwargs):
        raise AssertionError("analysed twice")

    monkeypatch.setattr(hrieval.report, "analyse", again)
    given = write_report(db, tmp_path / "given", analysed=analysed).html.read_text()
    assert given == own


def test_report_of_an_empty_database_says_what_to_do(tmp_path):
    db = tmp_path / "empty.db"
    open_store(db).close()
    with pytest.raises(StoreError, match="hrieval bench"):
        write_report(db, tmp_path / "report")


def test_the_report_warns_when_runs_were_timed_on_an_overloaded_machine(tmp_path):
    """Every run records the 1-minute load average and the usable cores; load > cores puts a warning on top."""
    import json

    from hrieval.report.analysis import analyse
    from hrieval.report.html import load_warning

    db = make_db(tmp_path / "r.db", runs=3)
    assert load_warning(analyse(db)) == ""  # no run recorded a load: no warning
    with open_store(db) as store:
        ids = [r[0] for r in store.conn.execute("SELECT id FROM runs ORDER BY id")]
        for k, run_id in enumerate(ids):
            load = 5.25 if k < 4 else 0.5
            store.conn.execute(
                "UPDATE runs SET extra = ? WHERE id = ?", (json.dumps({"load_avg_1m": load, "cpus": 2}), run_id)
            )
        store.conn.commit()
    warning = load_warning(analyse(db))
    assert warning.startswith(f"Machine overloaded: 4 of {len(ids)} runs were timed while the 1-minute load average")
    assert "up to 5.2 on 2 cores" in warning and "--budget-states" in warning
    page = write_report(db, tmp_path / "report").html.read_text()
    assert "id='load-warning'" in page and "Machine overloaded: 4 of" in page
