"""Campaign stage of hrieval: scenario files, and runs fanned out to executors (local pool, Dask).

- :func:`load_scenario`: a built-in scenario (``paper_static``) or a YAML / TOML file, validated.
- :func:`run_campaign`: run or resume a campaign into a result database; returns a :class:`CampaignSummary`.
"""

from hrieval.campaign.jobs import run_seed
from hrieval.campaign.runner import QUICK_RUNS, CampaignSummary, Progress, run_campaign
from hrieval.campaign.scenario import Scenario, load_scenario, loads_scenario, scenario_names

__all__ = [
    "QUICK_RUNS",
    "CampaignSummary",
    "Progress",
    "Scenario",
    "load_scenario",
    "loads_scenario",
    "run_campaign",
    "run_seed",
    "scenario_names",
]
