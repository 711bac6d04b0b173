"""The dashboard's service ``/hrieval/campaigns``: the stored campaigns and the reports the server shows.

The service has the shape of ``std_srvs/Trigger``: the request is empty, the response is
``{"success": true, "message": <JSON text>}`` where the JSON is a :func:`campaigns_listing`::

    {"version": 1, "generated": "2026-11-02T10:00:00Z",
     "campaigns": [{"name": "E1", "title": "E1 static evaluation", "sources": ["report", "store"],
                    "runs": 200, "planners": ["PRM", "RRT"], "updated": "2026-11-01T17:03:11Z",
                    "report_url": "/reports/E1/index.html",
                    "figures": [{"title": "clearance.png", "url": "/reports/E1/clearance.png"}],
                    "tables": [{"title": "table1.csv", "url": "/reports/E1/table1.csv"}]}],
     "app_sessions": [{"session_key": "s-1", "participant": "P07", "started_at": 1000.0, "ended_at": 1010.0,
                       "repetitions": 4, "counts": {"left": 2, "right": 2}}],
     "errors": []}

Reports are found by walking ``report_dir`` (three levels at most): every directory holding an
``index.html`` is one report, named by its path below ``report_dir`` without a trailing ``report``
component (``E1/report/index.html`` -> ``E1``); the figures and tables are the image and table files
inside it. The server exposes ``report_dir`` under :data:`REPORTS_URL` (see :func:`hrieval.server.app.serve`).

Campaign names also come from the result database when ``db_path`` exists, read-only and defensively:
any table whose name starts with ``campaign`` and has a ``name`` column. A database of another schema,
or none, gives no names and an ``errors`` entry, never a failed call.
"""

from __future__ import annotations

import datetime as _dt
import html
import json
import os
import re
import sqlite3
from pathlib import Path
from typing import Any, Final
from urllib.parse import quote

CAMPAIGNS_SERVICE: Final = "/hrieval/campaigns"
"""Name of the service (type ``std_srvs/Trigger``)."""
REPORTS_URL: Final = "/reports"
"""URL prefix under which the server exposes ``report_dir``."""
LISTING_VERSION: Final = 1
"""Version of the listing JSON (bumped when a field changes meaning)."""

_FIGURES: Final = (".png", ".svg", ".jpg", ".jpeg", ".webp", ".gif")
_TABLES: Final = (".csv", ".html", ".htm", ".tex", ".md", ".parquet", ".json", ".db", ".log")
_MAX_DEPTH: Final = 3
_MAX_FILES: Final = 24
_TITLE = re.compile(rb"<title[^>]*>(.*?)</title>", re.IGNORECASE | re.DOTALL)


def _iso(timestamp: float) -> str:
    return _dt.datetime.fromtimestamp(timestamp, _dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


def _url(rel: Path) -> str:
    return f"{REPORTS_URL}/{quote(rel.as_posix())}" if rel.parts else f"{REPORTS_URL}/"


def _title(index: Path) -> str:
    try:
        with index.open("rb") as f:
            head = f.read(65536)
    except OSError:
        return ""
    match = _TITLE.search(head)
    text = match.group(1).decode("utf-8", "replace") if match else ""
    return html.unescape(" ".join(text.split()))


def list_reports(report_dir: Path) -> list[dict[str, Any]]:
    """One entry per report directory under ``report_dir`` (see the module docstring), newest first."""
    root = Path(report_dir)
    if not root.is_dir():
        return []
    reports = []
    for current, dirs, files in os.walk(root):
        here = Path(current)
        rel = here.relative_to(root)
        dirs[:] = sorted(d for d in dirs if not d.startswith(".")) if len(rel.parts) < _MAX_DEPTH else []
        if "index.html" not in files:
            continue
        dirs[:] = []  # a report's subfolders (figures/, tables/) belong to it
        reports.append(_report_entry(root, here, rel))
    reports.sort(key=lambda r: r["updated"] or "", reverse=True)
    return reports


def _report_entry(root: Path, here: Path, rel: Path) -> dict[str, Any]:
    name_parts = rel.parts[:-1] if rel.parts and rel.parts[-1] == "report" else rel.parts
    name = "/".join(name_parts) or root.resolve().name
    figures: list[dict[str, str]] = []
    tables: list[dict[str, str]] = []
    newest = 0.0
    for current, dirs, files in os.walk(here):
        dirs[:] = sorted(d for d in dirs if not d.startswith("."))
        for file in sorted(files):
            if file.startswith("."):
                continue
            path = Path(current) / file
            try:
                newest = max(newest, path.stat().st_mtime)
            except OSError:
                continue
            suffix = path.suffix.lower()
            item = {"title": path.relative_to(here).as_posix(), "url": _url(path.relative_to(root))}
            if suffix in _FIGURES and len(figures) < _MAX_FILES:
                figures.append(item)
            elif suffix in _TABLES and file != "index.html" and len(tables) < _MAX_FILES:
                tables.append(item)
    return {
        "name": name,
        "title": _title(here / "index.html") or name,
        "sources": ["report"],
        "runs": None,
        "planners": [],
        "updated": _iso(newest) if newest else None,
        "report_url": _url(rel / "index.html"),
        "figures": figures,
        "tables": tables,
    }


def list_store_campaigns(db_path: Path) -> list[dict[str, Any]]:
    """Campaign names (with ``runs`` when a runs table refers to them) from a result database, read-only.

    Raises ``sqlite3.Error`` / ``OSError`` when the file cannot be read; an unknown schema gives ``[]``.
    """
    uri = f"{Path(db_path).resolve().as_uri()}?mode=ro"
    with sqlite3.connect(uri, uri=True, timeout=1.0) as db:
        tables = [r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")]
        found: dict[str, dict[str, Any]] = {}
        for table in tables:
            if not table.lower().startswith("campaign"):
                continue
            columns = {r[1] for r in db.execute(f'PRAGMA table_info("{table}")')}
            if "name" not in columns:
                continue
            stamp = next((c for c in ("updated_at", "finished_at", "created_at", "created") if c in columns), None)
            select = f'SELECT name{", " + stamp if stamp else ""}{", id" if "id" in columns else ""} FROM "{table}"'
            for row in db.execute(select):
                entry = found.setdefault(str(row[0]), {"name": str(row[0]), "runs": None, "updated": None})
                if stamp and row[1] is not None:
                    entry["updated"] = str(row[1])
                if "id" in columns:
                    entry["_id"] = row[-1]
        _count_runs(db, tables, found)
    for entry in found.values():
        entry.pop("_id", None)
    return list(found.values())


def _count_runs(db: sqlite3.Connection, tables: list[str], found: dict[str, dict[str, Any]]) -> None:
    if "runs" not in tables or not found:
        return
    columns = {r[1] for r in db.execute('PRAGMA table_info("runs")')}
    key = "campaign_id" if "campaign_id" in columns else "campaign" if "campaign" in columns else None
    if key is None:
        return
    counts = dict(db.execute(f'SELECT "{key}", COUNT(*) FROM runs GROUP BY "{key}"').fetchall())
    for entry in found.values():
        ident = entry.get("_id") if key == "campaign_id" else entry["name"]
        if ident in counts:
            entry["runs"] = int(counts[ident])


def list_app_sessions(db_path: Path, *, limit: int = 50) -> list[dict[str, Any]]:
    """The newest ``limit`` app sessions of a result database (schema v3 ``app_sessions``, see
    :mod:`hrieval.store.app`) with their repetition counts per exercise, read-only; ``[]`` when the database
    has no such table."""
    uri = f"{Path(db_path).resolve().as_uri()}?mode=ro"
    with sqlite3.connect(uri, uri=True, timeout=1.0) as db:
        tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        if not {"app_sessions", "app_repetitions"} <= tables:
            return []
        rows = db.execute(
            "SELECT id, session_key, participant, started_at, ended_at FROM app_sessions "
            "ORDER BY started_at DESC, id DESC LIMIT ?",
            (int(limit),),
        ).fetchall()
        out = []
        for sid, key, who, t0, t1 in rows:
            counts = dict(
                db.execute(
                    "SELECT exercise, COUNT(*) FROM app_repetitions WHERE app_session_id = ? GROUP BY exercise "
                    "ORDER BY exercise",
                    (sid,),
                ).fetchall()
            )
            out.append({
                "session_key": key, "participant": who, "started_at": t0, "ended_at": t1,
                "repetitions": int(sum(counts.values())), "counts": {k: int(v) for k, v in counts.items()},
            })  # fmt: skip
        return out


def campaigns_listing(*, db_path: Path | None, report_dir: Path | None) -> dict[str, Any]:
    """The listing JSON (module docstring): reports merged with the database's campaigns by name."""
    errors: list[str] = []
    by_name: dict[str, dict[str, Any]] = {}
    sessions: list[dict[str, Any]] = []
    if report_dir is not None:
        try:
            for report in list_reports(Path(report_dir)):
                by_name.setdefault(report["name"], report)
        except OSError as exc:
            errors.append(f"reports in {report_dir}: {exc}")
    if db_path is not None and Path(db_path).is_file():
        try:
            for stored in list_store_campaigns(Path(db_path)):
                entry = by_name.get(stored["name"])
                if entry is None:
                    entry = by_name[stored["name"]] = {
                        "name": stored["name"], "title": stored["name"], "sources": [], "runs": None,
                        "planners": [], "updated": None, "report_url": None, "figures": [], "tables": [],
                    }  # fmt: skip
                entry["sources"].append("store")
                entry["runs"] = stored["runs"] if stored["runs"] is not None else entry["runs"]
                entry["updated"] = entry["updated"] or stored["updated"]
        except (sqlite3.Error, OSError) as exc:
            errors.append(f"result database {db_path}: {exc}")
        try:
            sessions = list_app_sessions(Path(db_path))
        except (sqlite3.Error, OSError) as exc:
            errors.append(f"app sessions in {db_path}: {exc}")
    return {
        "version": LISTING_VERSION,
        "generated": _iso(_dt.datetime.now(_dt.UTC).timestamp()),
        "campaigns": sorted(by_name.values(), key=lambda c: c["updated"] or "", reverse=True),
        "app_sessions": sessions,
        "errors": errors,
    }


def register_dashboard_services(bridge: Any, *, db_path: Path | None, report_dir: Path | None) -> None:
    """Advertise :data:`CAMPAIGNS_SERVICE` on a running :class:`~hrieval.server.bridge.BridgeServer`.

    Every call reads ``report_dir`` and ``db_path`` again, so new campaigns show up without a restart.
    """

    def handle(_args: dict[str, Any]) -> dict[str, Any]:
        listing = campaigns_listing(db_path=db_path, report_dir=report_dir)
        return {"success": True, "message": json.dumps(listing)}

    bridge.advertise_service(CAMPAIGNS_SERVICE, "std_srvs/Trigger", handle)
