"""The dashboard's service ``/hrieval/campaigns``: the stored campaigns and the reports the server shows.

The service has the shape of ``std_srvs/Trigger``: the request is empty, the response is
``{"success": true, "message": <JSON text>}`` where the JSON is a :func:`campaigns_listing`::

    {"version": 1, "generated": "2026-11-02T10:00:00Z",
     "campaigns": [{"name": "E1", "title": "E1 static evaluation", "sources": ["report", "store"],
                    "kind": "static", "runs": 200, "solved": 198, "planners": ["PRM", "RRT"],
                    "experiments": ["E1"], "updated": "2026-11-01T17:03:11Z",
                    "report_url": "/reports/E1/index.html",
                    "figures": [{"title": "clearance.png", "url": "/reports/E1/clearance.png"}],
                    "tables": [{"title": "table1.csv", "url": "/reports/E1/table1.csv"}],
                    "recommendation": {"objective": "tpix", "scenes": [{"experiment": "E1", ...}], ...}}],
     "app_sessions": [{"session_key": "s-1", "participant": "P07", "started_at": 1000.0, "ended_at": 1010.0,
                       "repetitions": 4, "counts": {"left": 2, "right": 2}}],
     "errors": []}

(``docs/topics.md`` has every field.) Reports are found by walking ``report_dir`` (three levels at most):
every directory holding an ``index.html`` is one report, named by its path below ``report_dir`` without a
trailing ``report`` component (``E1/report/index.html`` -> ``E1``); the figures and tables are the image and
table files inside it. The server exposes ``report_dir`` under :data:`REPORTS_URL` (see
:func:`hrieval.server.app.serve`).

Campaigns also come from the result database when ``db_path`` exists, read through :mod:`hrieval.store`
(read-only, :meth:`~hrieval.store.ResultStore.campaign_summaries`): name, kind, runs, solved runs, planner
labels, experiments. A file the store refuses (not SQLite, another application's, damaged, newer) gives an
``errors`` line, never a failed call; an empty SQLite file gives no campaigns.

**Recommendation on the card.** With a :data:`Recommender` (``hrieval serve`` gives one), each static
campaign's card also gets ``"recommendation": {"objective", ..., "scenes": [...]}``: the scenes of
``hrieval recommend DB`` whose pooled runs include the campaign. The seam: the server is below the report
layer (``errors -> store/metrics/robot/server -> scene/report -> ... -> cli``) and must not import it, so the
CLI, above both, injects the report's function as a plain callable; the listing caches its result until
the database's runs change (:class:`RecommendationCache`). Without a recommender the cards have no
``recommendation`` (a library ``serve()`` call, the tests of the page).
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import html
import json
import os
import re
import threading
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, Final
from urllib.parse import quote

from hrieval.errors import HrievalError, StoreError
from hrieval.store import open_store
from hrieval.store.app import read_app_sessions

CAMPAIGNS_SERVICE: Final = "/hrieval/campaigns"
"""Name of the service (type ``std_srvs/Trigger``)."""
REPORTS_URL: Final = "/reports"
"""URL prefix under which the server exposes ``report_dir``."""
LISTING_VERSION: Final = 1
"""Version of the listing JSON (bumped when a field changes meaning; new fields do not bump it)."""

Recommender = Callable[[Path], Mapping[str, Any]]
"""``recommender(db_path)`` -> the ranking of every scene of the database, JSON-ready: ``{"objective",
"weights", "resamples", "seed", "alpha", "scenes": [{"campaigns": [names], "experiment", "advice",
"ranking": [...]}]}``; raises :class:`~hrieval.errors.HrievalError` when there is nothing to rank. The server
sits below the report layer and cannot compute it: ``hrieval serve`` passes
:func:`hrieval.report.recommend.recommendation_card` (the same numbers ``hrieval recommend DB --json`` prints)."""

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
    figures, tables, newest = _report_files(root, here)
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


def _report_files(root: Path, here: Path) -> tuple[list[dict[str, str]], list[dict[str, str]], float]:
    """The figures and tables of the report in ``here`` (at most :data:`_MAX_FILES` each, in name order,
    hidden files left out) and the newest modification time of its files (0.0 when none is readable)."""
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
    return figures, tables, newest


def _empty(db_path: Path) -> bool:
    """A 0-byte file: an SQLite database with nothing stored yet (the store refuses to read one)."""
    try:
        return Path(db_path).stat().st_size == 0
    except OSError as exc:
        raise StoreError(f"cannot read result database {db_path}: {exc.strerror or exc}") from exc


def list_store_campaigns(db_path: Path) -> list[dict[str, Any]]:
    """The campaigns of a result database with their counts (:meth:`ResultStore.campaign_summaries`), read-only.

    Raises :class:`StoreError` when the file cannot be read or is not a result database; an empty (0-byte)
    file gives ``[]``.
    """
    if _empty(db_path):
        return []
    with open_store(db_path, readonly=True) as store:
        summaries = store.campaign_summaries()
    return [
        {
            "name": s.campaign.name,
            "kind": s.campaign.kind,
            "runs": s.runs,
            "solved": s.solved,
            "planners": list(s.planners),
            "experiments": list(s.experiments),
            "updated": s.campaign.updated_at,
            "_mark": (s.campaign.id, s.runs, s.last_run_id),
        }
        for s in summaries
    ]


def list_app_sessions(db_path: Path, *, limit: int = 50) -> list[dict[str, Any]]:
    """The newest ``limit`` app sessions of a result database (:func:`hrieval.store.app.read_app_sessions`)
    with their repetition counts per exercise, newest first; ``[]`` for a file without app sessions."""
    if _empty(db_path):
        return []
    sessions = sorted(read_app_sessions(db_path), key=lambda s: s.started_at, reverse=True)[: int(limit)]
    return [
        {
            "session_key": s.session_key,
            "participant": s.participant,
            "started_at": s.started_at,
            "ended_at": s.ended_at,
            "repetitions": len(s.repetitions),
            "counts": dict(sorted(s.counts().items())),
        }  # fmt: skip
        for s in sessions
    ]


class RecommendationCache:
    """The result of a :data:`Recommender` for one database, recomputed only when its runs changed.

    The mark is every campaign's (id, runs, newest run id) from :meth:`ResultStore.campaign_summaries`; calls
    from the service's thread pool are serialised, so a refresh storm computes once.
    """

    def __init__(self, recommender: Recommender) -> None:
        self._recommender = recommender
        self._lock = threading.Lock()
        self._key: tuple[Any, ...] | None = None
        self._value: tuple[Mapping[str, Any] | None, str] = (None, "")

    def get(self, db_path: Path, mark: tuple[Any, ...]) -> tuple[Mapping[str, Any] | None, str]:
        """(the recommendation, "") or (None, the one-line reason it is not available)."""
        key = (str(Path(db_path).resolve()), mark)
        with self._lock:
            if key != self._key:
                try:
                    self._value = (self._recommender(Path(db_path)), "")
                except HrievalError as exc:
                    self._value = (None, str(exc))
                self._key = key
            return self._value


def _attach_recommendations(
    by_name: dict[str, dict[str, Any]], recommendation: Mapping[str, Any], stored: list[dict[str, Any]]
) -> None:
    """Give each store campaign's card the scenes of the recommendation that pooled its runs."""
    static = {s["name"] for s in stored if s["kind"] == "static"}
    for scene in recommendation.get("scenes", ()):
        for name in scene.get("campaigns", ()):
            entry = by_name.get(name)
            if entry is None or name not in static:
                continue
            card = entry.setdefault(
                "recommendation",
                {k: recommendation.get(k) for k in ("objective", "weights", "resamples", "seed", "alpha")}
                | {"scenes": []},
            )
            card["scenes"].append(scene)


def campaigns_listing(
    *, db_path: Path | None, report_dir: Path | None, recommendations: RecommendationCache | None = None
) -> dict[str, Any]:
    """The listing JSON (module docstring): reports merged with the database's campaigns by name; with
    ``recommendations``, each static campaign's card also gets its ranking."""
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
        sessions = _merge_store(Path(db_path), by_name, errors, recommendations)
    return {
        "version": LISTING_VERSION,
        "generated": _iso(_dt.datetime.now(_dt.UTC).timestamp()),
        "campaigns": sorted(by_name.values(), key=lambda c: c["updated"] or "", reverse=True),
        "app_sessions": sessions,
        "errors": errors,
    }


def _merge_store(
    db_path: Path, by_name: dict[str, dict[str, Any]], errors: list[str], recommendations: RecommendationCache | None
) -> list[dict[str, Any]]:
    """Merge the database's campaigns (and their recommendations) into ``by_name``; its app sessions.

    What cannot be read is said in ``errors``; an unreadable database gives no app sessions either.
    """
    try:
        stored = list_store_campaigns(db_path)
    except StoreError as exc:
        errors.append(str(exc))
        return []
    for found in stored:
        _merge_campaign(by_name, found)
    if recommendations is not None and any(s["kind"] == "static" and s["solved"] for s in stored):
        value, why = recommendations.get(db_path, tuple(s["_mark"] for s in stored))
        if value is not None:
            _attach_recommendations(by_name, value, stored)
        else:
            errors.append(f"recommendation: {why}")
    try:
        return list_app_sessions(db_path)
    except StoreError as exc:
        errors.append(f"app sessions: {exc}")
        return []


def _merge_campaign(by_name: dict[str, dict[str, Any]], found: dict[str, Any]) -> None:
    """Add a store campaign to the card of its name (a new card when no report has it)."""
    entry = by_name.get(found["name"])
    if entry is None:
        entry = by_name[found["name"]] = {
            "name": found["name"], "title": found["name"], "sources": [], "runs": None,
            "planners": [], "updated": None, "report_url": None, "figures": [], "tables": [],
        }  # fmt: skip
    if "store" in entry["sources"]:  # two campaigns of one name (another config): counts add up
        entry["runs"] += found["runs"]
        entry["solved"] += found["solved"]
        entry["planners"] = sorted({*entry["planners"], *found["planners"]})
        entry["experiments"] = list(dict.fromkeys([*entry["experiments"], *found["experiments"]]))
    else:
        entry["sources"].append("store")
        entry.update({k: found[k] for k in ("kind", "runs", "solved", "planners", "experiments")})
    entry["updated"] = max(filter(None, (entry["updated"], found["updated"])), default=None)


def register_dashboard_services(
    bridge: Any, *, db_path: Path | None, report_dir: Path | None, recommender: Recommender | None = None
) -> None:
    """Advertise :data:`CAMPAIGNS_SERVICE` on a running :class:`~hrieval.server.bridge.BridgeServer`.

    Every call reads ``report_dir`` and ``db_path`` again, so new campaigns show up without a restart; the
    ``recommender``'s result is kept until the database's runs change (:class:`RecommendationCache`), and
    computed once in a background thread right away, so that the page's first call does not wait for it.
    """
    cache = RecommendationCache(recommender) if recommender is not None else None

    def handle(_args: dict[str, Any]) -> dict[str, Any]:
        listing = campaigns_listing(db_path=db_path, report_dir=report_dir, recommendations=cache)
        return {"success": True, "message": json.dumps(listing)}

    bridge.advertise_service(CAMPAIGNS_SERVICE, "std_srvs/Trigger", handle)
    if cache is not None and db_path is not None:
        # The first ranking imports SciPy and reads every run (a second or two): do it before a page asks.
        threading.Thread(target=_warm, args=(handle,), name="hrieval-dashboard-warm", daemon=True).start()


def _warm(handle: Callable[[dict[str, Any]], Any]) -> None:
    with contextlib.suppress(Exception):  # whatever fails here fails again, reported, in the page's own call
        handle({})
