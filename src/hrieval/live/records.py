"""Where the live loop's records go: one :class:`LivePlanRecord` per plan into a :class:`RecordSink`.

The record (:class:`LivePlanRecord`, flattened to the paper's long-format metrics by
:meth:`LivePlanRecord.metric_rows`) is defined in :mod:`hrieval.report.live_runs`, beside reading it back,
and importable from here.

Storage goes through :class:`RecordSink`: :class:`hrieval.live.storage.StoreSink` writes every plan to the
project's result database (:mod:`hrieval.store`, like a static run, one transaction per plan);
:class:`MemorySink` keeps records in memory (tests, summaries).
"""

from __future__ import annotations

from typing import Any, Protocol

from hrieval.report.live_runs import LivePlanRecord, read_metrics


class RecordSink(Protocol):
    def begin_run(self, run_id: str, info: dict[str, Any]) -> None: ...

    def write(self, record: LivePlanRecord) -> None: ...

    def end_run(self, run_id: str, summary: dict[str, Any], *, state: str = "finished") -> None:
        """The run ended: ``state`` finished, interrupted (Ctrl-C, stop) or failed (an exception)."""
        ...

    def close(self) -> None: ...


class MemorySink:
    """Records kept in a list."""

    def __init__(self) -> None:
        self.records: list[LivePlanRecord] = []
        self.runs: dict[str, dict[str, Any]] = {}

    def begin_run(self, run_id: str, info: dict[str, Any]) -> None:
        self.runs[run_id] = dict(info)

    def write(self, record: LivePlanRecord) -> None:
        self.records.append(record)

    def event(self, run_id: str, event: dict[str, Any]) -> None:
        self.runs.setdefault(run_id, {}).setdefault("events", []).append(dict(event))

    def end_run(self, run_id: str, summary: dict[str, Any], *, state: str = "finished") -> None:
        self.runs.setdefault(run_id, {}).update(summary=summary, state=state)

    def close(self) -> None:
        pass


__all__ = ["LivePlanRecord", "MemorySink", "RecordSink", "read_metrics"]
