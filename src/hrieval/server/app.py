"""The phone app and the dashboard served by the bridge: where their files are, and a server with both.

``/app`` is the phone app (paper §3.2), ``/`` the live dashboard, ``/reports/...`` the stored reports;
the topics they use are in ``docs/topics.md``. Usage::

    with serve(port=9090, report_dir="report", db_path="hrieval.db") as bridge:
        print(bridge.page_url("/app"))      # the CLI prints; this module never does
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from hrieval.server.bridge import BridgeServer
from hrieval.server.dashboard import REPORTS_URL, Recommender, register_dashboard_services


def static_dir() -> Path:
    """The directory of the app and dashboard files shipped in the package (``server/static``)."""
    return Path(__file__).resolve().parent / "static"


@contextlib.contextmanager
def serve(
    *,
    host: str = "127.0.0.1",
    port: int = 9090,
    db_path: str | Path | None = None,
    report_dir: str | Path | None = None,
    recommender: Recommender | None = None,
    **bridge_fields: Any,
) -> Iterator[BridgeServer]:
    """A started bridge serving the app, the dashboard and ``report_dir`` (at ``/reports``), with the
    ``/hrieval/campaigns`` service; stopped, with its port freed, on exit.

    ``bridge_fields`` are further :class:`~hrieval.server.config.BridgeConfig` fields (``token``,
    ``require_token``, ``allowed_origins`` ...). ``report_dir`` is created when missing, since a mounted
    directory must exist when the server starts. ``recommender`` ranks the planners of ``db_path`` for the
    campaign cards (:data:`hrieval.server.dashboard.Recommender`; ``hrieval serve`` passes
    :func:`hrieval.report.recommend.recommendation_card`).
    """
    mounts: tuple[tuple[str, Path], ...] = ()
    reports = Path(report_dir) if report_dir is not None else None
    if reports is not None:
        reports.mkdir(parents=True, exist_ok=True)
        mounts = ((REPORTS_URL, reports),)
    bridge = BridgeServer(host=host, port=port, static_dir=static_dir(), static_mounts=mounts, **bridge_fields)
    with bridge:
        register_dashboard_services(
            bridge, db_path=Path(db_path) if db_path is not None else None, report_dir=reports, recommender=recommender
        )
        yield bridge
