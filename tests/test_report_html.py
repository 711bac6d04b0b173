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


def test_report_of_an_empty_database_says_what_to_do(tmp_path):
    db = tmp_path / "empty.db"
    open_store(db).close()
    with pytest.raises(StoreError, match="hrieval bench"):
        write_report(db, tmp_path / "report")
