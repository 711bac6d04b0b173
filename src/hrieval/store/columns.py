"""A campaign's runs and their long-table metrics as columns: what vectorised statistics read.

:func:`read_metric_table` gives one row per run — experiment, query, planner label, planner config id,
solved — and one ``(runs, metrics)`` float64 matrix of the stored metrics (NaN where a run has none; an
unsolved run usually has only its times). It reads only those columns, in two queries fetched at once:
``run_rows`` reads every column of a run (the JSON ``extra`` is parsed, and the columns stored after the path
BLOBs make SQLite walk their overflow pages), and ``metrics_long`` is a four-table view read row by row;
for ``hrieval recommend`` over the 1,500 runs of ``paper_static`` that was most of its data time.
"""

from __future__ import annotations

import sqlite3
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class MetricTable:
    """The runs of one campaign (ordered by experiment, query, planner, run index) and their metrics."""

    run_id: np.ndarray
    """(R,) int64 ids of the runs."""
    experiment: tuple[str, ...]
    """Experiment name of each run."""
    query: tuple[str, ...]
    """Query name of each run."""
    planner: tuple[str, ...]
    """Planner label of each run (the scenario's, e.g. ``RRTConnect[range=0.1]``)."""
    planner_config_id: np.ndarray
    """(R,) int64 id of each run's resolved planner config (``planner_configs``)."""
    solved: np.ndarray
    """(R,) bool."""
    metrics: tuple[str, ...]
    """Metric names, sorted: the columns of ``values``."""
    values: np.ndarray
    """(R, len(metrics)) float64 metric values as stored (s, rad, m); NaN where not stored or NULL."""

    def __len__(self) -> int:
        return int(self.run_id.size)

    def column(self, metric: str) -> np.ndarray:
        """(R,) float64 values of one metric (all NaN when no run stored it)."""
        if metric not in self.metrics:
            return np.full(len(self), np.nan)
        return self.values[:, self.metrics.index(metric)]


def read_metric_table(
    conn: sqlite3.Connection, campaign_id: int, *, experiments: Sequence[str] | None = None
) -> MetricTable:
    """The runs of ``campaign_id`` (only those of ``experiments`` when given) and their metrics as columns."""
    runs, rows = _select(conn, campaign_id, experiments)
    run_id = np.array([r[0] for r in runs], dtype=np.int64)
    names, values = _metric_columns(run_id, rows)
    return MetricTable(
        run_id=run_id,
        experiment=tuple(r[1] for r in runs),
        query=tuple(r[2] for r in runs),
        planner=tuple(r[3] for r in runs),
        planner_config_id=np.array([r[4] for r in runs], dtype=np.int64),
        solved=np.array([bool(r[5]) for r in runs], dtype=bool),
        metrics=tuple(names),
        values=values,
    )


def _select(
    conn: sqlite3.Connection, campaign_id: int, experiments: Sequence[str] | None
) -> tuple[list[Any], list[Any]]:
    """The run rows (id, experiment, query, planner, planner_config_id, solved) in table order, and the
    metric rows (run_id, metric, value) of the same runs."""
    only, names_args = "", []
    if experiments is not None:
        only = f" AND e.name IN ({', '.join('?' for _ in experiments)})"
        names_args = list(experiments)
    # Every column read here is stored before the path BLOBs.
    runs = conn.execute(
        "SELECT r.id, e.name, r.query, r.planner, r.planner_config_id, r.solved FROM runs r "
        f"JOIN experiments e ON e.id = r.experiment_id WHERE r.campaign_id = ?{only} "
        "ORDER BY r.experiment_id, r.query, r.planner, r.run_index",
        [campaign_id, *names_args],
    ).fetchall()
    rows = conn.execute(  # through the metrics_by_experiment index
        "SELECT m.run_id, m.metric, m.value FROM metrics m JOIN experiments e ON e.id = m.experiment_id "
        f"WHERE e.campaign_id = ?{only}",
        [campaign_id, *names_args],
    ).fetchall()
    return runs, rows


def _metric_columns(run_id: np.ndarray, rows: list[Any]) -> tuple[list[str], np.ndarray]:
    """The sorted metric names and the (R, M) float64 table of ``rows`` placed by run (NaN: not stored)."""
    names = sorted({r[1] for r in rows})
    values = np.full((run_id.size, len(names)), np.nan)
    if rows and run_id.size:
        code = {n: j for j, n in enumerate(names)}
        m_run = np.array([r[0] for r in rows], dtype=np.int64)
        m_col = np.array([code[r[1]] for r in rows], dtype=np.intp)
        m_val = np.array([np.nan if r[2] is None else r[2] for r in rows], dtype=np.float64)
        order = np.argsort(run_id, kind="stable")
        pos = np.searchsorted(run_id, m_run, sorter=order)
        pos = np.minimum(pos, run_id.size - 1)
        found = run_id[order[pos]] == m_run  # a metric of a run outside the selection (none, by the query)
        values[order[pos[found]], m_col[found]] = m_val[found]
    return names, values
