"""The app/dashboard package files, the /hrieval/campaigns service and the /reports mount (no browser)."""

from __future__ import annotations

import json
import re
import sqlite3
import subprocess
import urllib.error
import urllib.request
from pathlib import Path

import pytest

from _node_util import node_skip_reason
from hrieval.errors import ServerError
from hrieval.report.recommend import RecommendError, recommend, recommendation_card
from hrieval.server.app import serve, static_dir
from hrieval.server.bridge import BridgeServer
from hrieval.server.dashboard import (
    CAMPAIGNS_SERVICE,
    RecommendationCache,
    campaigns_listing,
    list_reports,
    list_store_campaigns,
)
from test_recommend import make_db

STATIC = static_dir()


def _get(url: str) -> tuple[int, bytes, str]:
    try:
        with urllib.request.urlopen(url, timeout=5) as r:
            return r.status, r.read(), r.headers.get("Content-Type", "")
    except urllib.error.HTTPError as exc:
        return exc.code, exc.read(), ""


def _report(root: Path, rel: str, title: str) -> Path:
    d = root / rel
    (d / "figures").mkdir(parents=True)
    (d / "index.html").write_text(f"<html><head><title> {title} &amp; more</title></head></html>", encoding="utf-8")
    (d / "figures" / "tpix.png").write_bytes(b"\x89PNG\r\n\x1a\n")
    (d / "table1.csv").write_text("planner,tpix\nPRM,0.94\n", encoding="utf-8")
    (d / ".hidden.png").write_bytes(b"x")
    return d


# --- package files -------------------------------------------------------------------------------------


def test_static_dir_has_the_pages_and_the_shared_client():
    for rel in ("index.html", "app/index.html", "js/rosbridge.js", "js/metrics.js", "app/sw.js", "css/base.css"):
        assert (STATIC / rel).is_file(), rel


def test_every_local_reference_of_the_pages_exists():
    for page in ("index.html", "app/index.html"):
        text = (STATIC / page).read_text(encoding="utf-8")
        assert 'name="viewport"' in text
        refs = re.findall(r'(?:src|href)="(/[^"?#]*)"', text)
        assert refs, page
        for ref in refs:
            if ref in ("/", "/app"):
                continue
            assert (STATIC / ref.lstrip("/")).is_file(), f"{page} refers to missing {ref}"
    for module in (STATIC / "js").glob("*.js"):
        for ref in re.findall(r'from "(/[^"]+)"', module.read_text(encoding="utf-8")):
            assert (STATIC / ref.lstrip("/")).is_file(), f"{module.name} imports missing {ref}"


def test_manifest_icons_and_service_worker_shell():
    from PIL import Image

    manifest = json.loads((STATIC / "app/manifest.webmanifest").read_text(encoding="utf-8"))
    assert manifest["start_url"] == manifest["scope"] == "/app/"
    assert manifest["display"] == "standalone"
    sizes = set()
    for icon in manifest["icons"]:
        path = STATIC / icon["src"].lstrip("/")
        with Image.open(path) as img:
            assert f"{img.width}x{img.height}" == icon["sizes"]
        sizes.add(icon["sizes"])
    assert {"192x192", "512x512"} <= sizes
    sw = (STATIC / "app/sw.js").read_text(encoding="utf-8")
    shell = re.findall(r'^\s+"(/[^"]*)",$', sw, re.MULTILINE)
    assert "/app/" in shell and "/js/rosbridge.js" in shell
    for path in shell:
        target = STATIC / path.lstrip("/")
        assert (target / "index.html" if path.endswith("/") else target).is_file(), path
    # every module the app imports is cached, or it would not start offline
    app_js = (STATIC / "app/app.js").read_text(encoding="utf-8")
    for ref in re.findall(r'from "(/[^"]+)"', app_js):
        assert ref in shell, ref


def test_no_external_resources():
    """No CDN, no internet: nothing is loaded from an absolute http(s) URL."""
    loads = re.compile(r"""(?:src=|href=|url\(|from |import\(|fetch\(|"src": )\s*["']?(?:https?:)?//""")
    for path in STATIC.rglob("*"):
        if path.suffix in (".html", ".js", ".css", ".webmanifest"):
            assert not loads.search(path.read_text(encoding="utf-8")), path


# --- campaigns listing ---------------------------------------------------------------------------------


def test_list_reports_names_titles_figures_and_tables(tmp_path):
    _report(tmp_path, "E1", "E1 static")
    _report(tmp_path, "E2/report", "E2 static")
    (tmp_path / "notes").mkdir()
    reports = {r["name"]: r for r in list_reports(tmp_path)}
    assert set(reports) == {"E1", "E2"}
    e2 = reports["E2"]
    assert e2["title"] == "E2 static & more"
    assert e2["report_url"] == "/reports/E2/report/index.html"
    assert e2["figures"] == [{"title": "figures/tpix.png", "url": "/reports/E2/report/figures/tpix.png"}]
    assert e2["tables"] == [{"title": "table1.csv", "url": "/reports/E2/report/table1.csv"}]
    assert e2["updated"].endswith("Z")


def test_a_single_report_at_the_top_and_a_missing_directory(tmp_path):
    (tmp_path / "report").mkdir()
    (tmp_path / "report" / "index.html").write_text("<h1>no title</h1>", encoding="utf-8")
    (only,) = list_reports(tmp_path / "report")
    assert only["name"] == "report" and only["title"] == "report"
    assert only["report_url"] == "/reports/index.html"
    assert list_reports(tmp_path / "absent") == []


def _static_db(path: Path) -> Path:
    """Two static campaigns written through the store API: E1 (experiments E1, E2) and E9 (experiment E3)."""
    make_db(path, runs=8, experiments=("E1", "E2"), name="E1", digest="c-e1")
    return make_db(path, runs=6, experiments=("E3",), configs=("Best", "Flaky"), name="E9", digest="c-e9")


def test_store_campaigns_are_read_through_the_store_and_merged_by_name(tmp_path):
    _report(tmp_path / "reports", "E1", "E1 static")
    db_path = _static_db(tmp_path / "hrieval.db")
    stored = {c["name"]: c for c in list_store_campaigns(db_path)}
    assert sorted(stored) == ["E1", "E9"]
    listing = campaigns_listing(db_path=db_path, report_dir=tmp_path / "reports")
    by_name = {c["name"]: c for c in listing["campaigns"]}
    assert listing["version"] == 1 and listing["errors"] == []
    e1, e9 = by_name["E1"], by_name["E9"]
    assert e1["sources"] == ["report", "store"] and e1["report_url"] == "/reports/E1/index.html"
    assert e1["runs"] == 2 * 2 * 4 * 8 and e1["solved"] == e1["runs"] - 2 * 2 * 5  # Flaky's first 5 runs fail
    assert e1["planners"] == ["Best", "Flaky", "TwinA", "TwinB"] and e1["experiments"] == ["E1", "E2"]
    assert e1["kind"] == "static" and "recommendation" not in e1  # no recommender given
    assert e9["sources"] == ["store"] and e9["report_url"] is None
    assert e9["runs"] == 1 * 2 * 2 * 6 and e9["planners"] == ["Best", "Flaky"] and e9["experiments"] == ["E3"]
    assert all(not k.startswith("_") for c in listing["campaigns"] for k in c)


def test_the_campaign_card_carries_the_recommendation_of_its_scenes(tmp_path):
    db_path = _static_db(tmp_path / "hrieval.db")
    cache = RecommendationCache(recommendation_card)
    listing = campaigns_listing(db_path=db_path, report_dir=None, recommendations=cache)
    assert listing["errors"] == []
    by_name = {c["name"]: c for c in listing["campaigns"]}
    e1, e9 = by_name["E1"]["recommendation"], by_name["E9"]["recommendation"]
    assert [s["experiment"] for s in e1["scenes"]] == ["E1", "E2"]
    assert [s["experiment"] for s in e9["scenes"]] == ["E3"]
    assert e1["objective"] == "tpix" and e1["resamples"] == 2000
    # the card shows what `hrieval recommend DB` computes, scene for scene
    rec = recommend(db_path).to_dict()
    expected = {(s["campaign"], s["experiment"]): s for s in rec["scenes"]}
    for name, card in (("E1", e1), ("E9", e9)):
        for scene in card["scenes"]:
            full = expected[(name, scene["experiment"])]
            assert scene["campaigns"] == [name] and scene["advice"] == full["advice"]
            assert [t["config"] for t in scene["ranking"]] == [t["config"] for t in full["ranking"]]
            assert [t["first"] for t in scene["ranking"]] == [t["first"] for t in full["ranking"]]
    assert e9["scenes"][0]["ranking"][0]["config"] == "Best"
    json.dumps(listing)  # the service sends it as JSON text


def test_the_recommendation_is_cached_until_the_runs_change(tmp_path):
    db_path = _static_db(tmp_path / "hrieval.db")
    calls: list[Path] = []

    def counting(path: Path) -> dict:
        calls.append(path)
        return recommendation_card(path)

    cache = RecommendationCache(counting)
    first = campaigns_listing(db_path=db_path, report_dir=None, recommendations=cache)
    again = campaigns_listing(db_path=db_path, report_dir=None, recommendations=cache)
    assert len(calls) == 1 and first["campaigns"] == again["campaigns"]
    make_db(db_path, runs=1, experiments=("E4",), configs=("Best",), name="E10", digest="c-e10")
    later = campaigns_listing(db_path=db_path, report_dir=None, recommendations=cache)
    assert len(calls) == 2 and "recommendation" in {c["name"]: c for c in later["campaigns"]}["E10"]


def test_a_recommender_that_cannot_rank_gives_an_error_line_not_a_failed_call(tmp_path):
    db_path = _static_db(tmp_path / "hrieval.db")

    def refuses(_path: Path) -> dict:
        raise RecommendError("nothing to rank")

    listing = campaigns_listing(db_path=db_path, report_dir=None, recommendations=RecommendationCache(refuses))
    assert listing["errors"] == ["recommendation: nothing to rank"]
    assert len(listing["campaigns"]) == 2 and all("recommendation" not in c for c in listing["campaigns"])


def test_an_unreadable_or_foreign_database_is_reported_not_raised(tmp_path):
    bad = tmp_path / "bad.db"
    bad.write_bytes(b"this is not sqlite at all, just some bytes" * 10)
    listing = campaigns_listing(db_path=bad, report_dir=None)
    assert listing["campaigns"] == [] and listing["app_sessions"] == []
    assert len(listing["errors"]) == 1 and "bad.db is not an SQLite database" in listing["errors"][0]
    other = tmp_path / "other.db"
    with sqlite3.connect(other) as db:
        db.execute("CREATE TABLE campaigns (id INTEGER PRIMARY KEY, name TEXT)")  # looks like ours, is not
        db.execute("INSERT INTO campaigns VALUES (1, 'E1')")
    foreign = campaigns_listing(db_path=other, report_dir=None)
    assert foreign["campaigns"] == [] and len(foreign["errors"]) == 1
    assert "not an hrieval result database" in foreign["errors"][0]
    empty = tmp_path / "empty.db"
    sqlite3.connect(empty).close()  # a 0-byte SQLite file: nothing stored yet
    assert campaigns_listing(db_path=empty, report_dir=None) | {"generated": None} == {
        "version": 1, "generated": None, "campaigns": [], "app_sessions": [], "errors": [],
    }  # fmt: skip
    assert campaigns_listing(db_path=tmp_path / "absent.db", report_dir=None)["errors"] == []


# --- the server: service and /reports mount ------------------------------------------------------------


def test_serve_answers_the_campaigns_service_and_serves_reports(tmp_path):
    _report(tmp_path / "reports", "E1", "E1 static")
    (tmp_path / "secret.txt").write_text("outside", encoding="utf-8")
    with serve(port=0, report_dir=tmp_path / "reports", db_path=None) as bridge:
        values = bridge.call_service(CAMPAIGNS_SERVICE)
        assert values["success"] is True
        (entry,) = json.loads(values["message"])["campaigns"]
        base = f"http://127.0.0.1:{bridge.port}"
        status, body, ctype = _get(base + entry["report_url"])
        assert status == 200 and b"E1 static" in body and ctype.startswith("text/html")
        assert _get(base + entry["figures"][0]["url"])[0] == 200
        assert _get(base + "/reports/E1/.hidden.png")[0] == 404
        assert _get(base + "/reports/%2e%2e/secret.txt")[0] == 404
        assert _get(base + "/reports/../secret.txt")[0] == 404
        status, body, _ = _get(base + "/app")
        assert status == 200 and b"Connect to the robot" in body
        status, body, _ = _get(base + "/")
        assert status == 200 and b"live dashboard" in body
        port = bridge.port
    with BridgeServer(port=port):  # the port was freed
        pass


def test_pages_need_the_token_when_required(tmp_path):
    with serve(port=0, report_dir=tmp_path / "r", require_token=True, token="s3cret") as bridge:
        base = f"http://127.0.0.1:{bridge.port}"
        assert _get(base + "/app")[0] == 401
        assert _get(base + "/reports/")[0] == 401
        assert _get(base + "/app?token=s3cret")[0] == 200
        assert bridge.page_url("/app").endswith("/app?token=s3cret")


def test_a_bad_mount_is_refused(tmp_path):
    with pytest.raises(ServerError, match="not a directory"):
        BridgeServer(port=0, static_mounts=(("/reports", tmp_path / "absent"),))
    with pytest.raises(ServerError, match="URL path"):
        BridgeServer(port=0, static_mounts={"reports": tmp_path})


# --- the pages' shared JS modules, under node (no browser) ---------------------------------------------


@pytest.mark.skipif(node_skip_reason() is not None, reason=node_skip_reason() or "")
def test_js_modules_under_node():
    script = Path(__file__).parent / "node" / "pages_unit.test.mjs"
    proc = subprocess.run(["node", "--test", str(script)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-2000:]
