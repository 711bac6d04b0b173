"""Store stage of hrieval: the SQLite result database (schema, migrations) and its exports.

- :func:`open_store` / :class:`ResultStore`: one file, WAL, one transaction per run (see :mod:`.schema`).
- :class:`RunRecord`: what a campaign worker returns for one run.
- :func:`export`: OMPL benchmark logs (Planner Arena), CSV or Parquet of the long metrics table.
"""

from hrieval.store.columns import MetricTable
from hrieval.store.db import CampaignInfo, CampaignSummary, ExperimentInfo, ResultStore, open_store
from hrieval.store.export import ExportFormat, export
from hrieval.store.records import RunKey, RunRecord
from hrieval.store.schema import SCHEMA_VERSION

__all__ = [
    "SCHEMA_VERSION",
    "CampaignInfo",
    "CampaignSummary",
    "ExperimentInfo",
    "ExportFormat",
    "MetricTable",
    "ResultStore",
    "RunKey",
    "RunRecord",
    "export",
    "open_store",
]
