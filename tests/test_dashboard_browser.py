"""The dashboard's campaign card over a real campaign, in a real browser (Debian's chromium, playwright-core).

A small real campaign (``paper_static``, E2, RRTConnect and KPIECE1, one run per series: four planned runs)
is stored by :func:`~hrieval.campaign.run_campaign`, its HTML report written next to it, and
:func:`~hrieval.server.app.serve` runs with the recommender ``hrieval serve`` injects. The listing service
must read the store (runs, planners, experiments) and carry the ranking of ``hrieval recommend``; the page
must show it on the card (best config, its bootstrap ``first`` share, the advice) exactly as ``recommend``
computed it, and the linked report must give the same advice.

Needs ``/usr/bin/chromium`` and ``npm ci --prefix tests/node`` for the browser part (skipped otherwise with
that reason). Screenshots go to a temporary folder, or to ``$HRIEVAL_SCREENSHOTS`` when set.
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pytest

from _node_util import CHROMIUM, NODE_DIR, chromium_skip_reason
from hrieval.campaign import load_scenario, run_campaign
from hrieval.report import write_report
from hrieval.report.recommend import recommend, recommendation_card
from hrieval.server.app import serve
from hrieval.server.dashboard import CAMPAIGNS_SERVICE

PLANNERS = ["KPIECE1", "RRTConnect"]


@pytest.fixture(scope="module")
def campaign(tmp_path_factory) -> tuple[Path, Path]:
    """(database of a real 4-run campaign, report folder holding its report under the campaign's name)."""
    root = tmp_path_factory.mktemp("dash")
    db = root / "hrieval.db"
    scenario = load_scenario("paper_static", check_reach=False)
    summary = run_campaign(scenario, db_path=db, runs=1, experiments=["E2"], planners=PLANNERS, workers=1)
    assert summary.runs_recorded == 4, summary
    reports = root / "reports"
    write_report(db, reports / summary.name)
    return db, reports


def test_the_listing_reads_the_real_store_and_carries_the_recommendation(campaign):
    db, reports = campaign
    with serve(port=0, db_path=db, report_dir=reports, recommender=recommendation_card) as bridge:
        listing = json.loads(bridge.call_service(CAMPAIGNS_SERVICE)["message"])
    assert listing["errors"] == []
    (card,) = listing["campaigns"]
    assert card["name"] == "paper_static" and card["sources"] == ["report", "store"]
    assert card["runs"] == 4 and card["planners"] == PLANNERS and card["experiments"] == ["E2"]
    assert card["kind"] == "static" and card["report_url"] == "/reports/paper_static/index.html"
    (scene,) = card["recommendation"]["scenes"]
    (expected,) = recommend(db).to_dict()["scenes"]
    assert scene["experiment"] == "E2" and scene["campaigns"] == ["paper_static"]
    assert scene["advice"] == expected["advice"]
    assert [(t["config"], t["first"]) for t in scene["ranking"]] == [
        (t["config"], t["first"]) for t in expected["ranking"]
    ]


@pytest.mark.skipif(chromium_skip_reason() is not None, reason=chromium_skip_reason() or "")
def test_the_card_shows_the_recommendation_in_the_browser(campaign, tmp_path):
    db, reports = campaign
    out = Path(os.environ.get("HRIEVAL_SCREENSHOTS") or tmp_path / "screenshots")
    (expected,) = recommend(db).scenes
    best = expected.best
    assert best is not None
    with serve(port=0, db_path=db, report_dir=reports, recommender=recommendation_card) as bridge:
        proc = subprocess.run(
            ["node", str(NODE_DIR / "dashboard_browser.mjs"), f"http://127.0.0.1:{bridge.port}", str(out)],
            capture_output=True,
            text=True,
            timeout=180,
            env=os.environ | {"HRIEVAL_CHROMIUM": CHROMIUM},
        )
    assert proc.returncode == 0, f"{proc.stderr[-3000:]}\n{proc.stdout[-3000:]}"
    seen = json.loads(proc.stdout.strip().splitlines()[-1])
    assert seen["problems"] == []
    (card,) = seen["cards"]
    assert card["title"] == "hrieval report — paper_static"
    assert "4 runs" in card["meta"] and "KPIECE1, RRTConnect" in card["meta"]
    assert card["links"][0] == "/reports/paper_static/index.html" and card["figures"] > 0
    assert card["recommendation_head"] == "Recommendation · TPIx"
    (scene,) = card["scenes"]
    assert scene["experiment"] == "E2" and scene["best"] == best.config
    assert f"first in {round(100 * best.first)} % of resamples" in scene["line"]
    assert scene["advice"] == expected.advice
    assert seen["cards_after_refresh"] == seen["cards"]
    assert seen["report_advice"] == [f"Advice: {expected.advice}"]  # the HTML report says the same
    assert seen["phone_overflow_px"] <= 0
    for name in ("dashboard-campaigns.png", "dashboard-campaigns-phone.png"):
        assert (out / name).stat().st_size > 10_000
