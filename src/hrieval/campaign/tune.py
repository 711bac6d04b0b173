"""Tune a planner's parameters for a scene with Optuna: each trial a small batch of stored runs.

- **Search space** (:data:`SEARCH_SPACE`): per numeric planner parameter a range, log-scaled where the
  parameter spans decades (``range`` 0.05–3 rad, log; ``goal_bias`` 0–0.5; ``border_fraction`` 0.1–1;
  ``max_nearest_neighbors`` 3–30, integer; ...); only the chosen planner's parameters are searched.
- **Trial:** the scenario restricted to the planner with the suggested parameters, labelled
  ``<planner>[trial=<n>,<param>=<value>,...]``, run as an ordinary campaign into the same result database
  (``runs`` per query), so ``report``, ``export`` and ``recommend`` see every trial (recommend pools the trials'
  campaigns of one scene, see :mod:`hrieval.report.recommend`).
- **Objective value** of a trial over its runs: ``time`` is the median planning time T over *all* runs (a run
  without a solution keeps its measured T, ≥ the time limit when it timed out, so failing is slow); any other
  metric is the mean over the solved runs, minimised or maximised by its polarity (clearances maximised); a
  trial without a solved run gets the worst value (±inf).
- **Samplers:** TPE (one objective, Bergstra et al. 2011) or NSGA-II (several, Deb et al. 2002), seeded with
  ``seed`` + the number of trials already in the study, so a resumed study does not redraw the first trials.
- **Resume:** the study lives in Optuna's RDB storage, an SQLite file next to the result database
  (``<db>.optuna.sqlite3``), named from a hash of everything that defines it (scenario, planner, objectives,
  space, runs, seed). A killed ``tune`` re-run with the same arguments continues: finished trials are kept,
  a trial killed while running is marked failed and its parameters are tried again first (its runs already
  stored are skipped by the campaign's own resume).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hrieval.campaign.scenario import PlannerSpec, Scenario, load_scenario
from hrieval.errors import CampaignError, MissingDependencyError
from hrieval.store.provenance import config_hash


@dataclass(frozen=True)
class SearchParam:
    """One searched parameter."""

    name: str
    low: float
    high: float
    log: bool = False
    """Sample log10-uniformly (the parameter spans decades)."""
    integer: bool = False


#: parameter name -> its search range (used for every planner that has the parameter).
SEARCH_SPACE: Mapping[str, SearchParam] = {
    p.name: p
    for p in (
        SearchParam("range", 0.05, 3.0, log=True),
        SearchParam("goal_bias", 0.0, 0.5),
        SearchParam("border_fraction", 0.1, 1.0),
        SearchParam("failed_expansion_score_factor", 0.1, 1.0),
        SearchParam("min_valid_path_fraction", 0.1, 1.0),
        SearchParam("max_nearest_neighbors", 3, 30, integer=True),
        SearchParam("rewire_factor", 1.0, 2.0),
        SearchParam("stretch_factor", 1.5, 5.0),
        SearchParam("sparse_delta_fraction", 0.05, 0.5),
    )
}


@dataclass(frozen=True)
class TrialResult:
    number: int
    params: Mapping[str, float | int]
    values: tuple[float, ...]
    """One value per objective (s for time, m for clearances)."""
    label: str = ""
    """Planner label of the trial's runs (empty for a toy study)."""


@dataclass(frozen=True)
class StudyResult:
    study_name: str
    storage: Path
    objectives: tuple[str, ...]
    directions: tuple[str, ...]
    """``minimize`` / ``maximize`` per objective."""
    trials: tuple[TrialResult, ...]
    """Every completed trial, by number."""
    best: tuple[TrialResult, ...]
    """The best trial (one objective) or the Pareto front (several)."""
    ran: int
    """Trials run by this call (the rest were in the storage already)."""


def _optuna():
    try:
        import optuna
    except ImportError as exc:  # pragma: no cover - optuna is a test dependency
        raise MissingDependencyError("tuning needs Optuna: pip install 'hrieval[tune]'") from exc
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


def space_for(planner: str) -> tuple[SearchParam, ...]:
    """The searched parameters of ``planner`` (its numeric parameters that :data:`SEARCH_SPACE` covers)."""
    from hrieval.planning.configs import CONFIGS, resolve_planner

    cls = CONFIGS[resolve_planner(planner)]
    names = [f.name for f in dataclasses.fields(cls)]
    space = tuple(SEARCH_SPACE[n] for n in names if n in SEARCH_SPACE)
    if not space:
        raise CampaignError(
            f"planner {cls.planner} has no tunable parameter; tunable: {', '.join(sorted(SEARCH_SPACE))}"
        )
    return space


def run_study(
    evaluate: Callable[[str, dict[str, Any]], tuple[float, ...]],
    *,
    space: Sequence[SearchParam],
    trials: int,
    directions: Sequence[str],
    storage: str | Path,
    study_name: str,
    seed: int = 0,
    objectives: Sequence[str] = (),
    labels: Callable[[int, dict[str, Any]], str] | None = None,
) -> StudyResult:
    """Run an Optuna study until it holds ``trials`` completed trials; resumable (see the module docstring).

    Args:
        evaluate: (trial label, params) -> one value per direction.
        space: the searched parameters.
        trials: completed trials wanted in the study (not: trials to add).
        directions: ``minimize`` / ``maximize`` per objective.
        storage: the SQLite file of the study.
        study_name: the study's name in the file.
        seed: sampler seed (offset by the trials already stored).
    """
    optuna = _optuna()
    if trials < 1:
        raise CampaignError(f"trials is {trials}; expected >= 1")
    storage = Path(storage)
    study = _open_study(optuna, f"sqlite:///{storage.resolve()}", study_name, directions=directions, seed=seed)
    done = _completed(optuna, study)
    ran = 0
    while len(done) < trials:
        trial = study.ask()
        params = _suggest(trial, space)
        label = trial.user_attrs.get("label") or (labels(trial.number, params) if labels else str(trial.number))
        trial.set_user_attr("label", label)
        values = evaluate(label, params)
        study.tell(trial, list(values))
        ran += 1
        done = _completed(optuna, study)
    results = tuple(_result(t) for t in sorted(done, key=lambda t: t.number))
    best = (_result(study.best_trial),) if len(directions) == 1 else tuple(_result(t) for t in study.best_trials)
    return StudyResult(study_name, storage, tuple(objectives), tuple(directions), results, best, ran)


def _open_study(optuna, url: str, study_name: str, *, directions: Sequence[str], seed: int):
    """The study in ``url`` (created if new), its sampler seeded with ``seed`` + the trials already stored; a
    trial killed while running is marked failed and its parameters queued to be tried again first."""
    probe = optuna.load_study(study_name=study_name, storage=url) if _has_study(optuna, url, study_name) else None
    stored = len(probe.trials) if probe is not None else 0
    if len(directions) == 1:
        sampler = optuna.samplers.TPESampler(seed=seed + stored)
    else:
        sampler = optuna.samplers.NSGAIISampler(seed=seed + stored)
    study = optuna.create_study(
        study_name=study_name, storage=url, sampler=sampler, directions=list(directions), load_if_exists=True
    )
    for stale in [t for t in study.trials if t.state == optuna.trial.TrialState.RUNNING]:
        # killed while running: mark failed, try the same parameters again first (their stored runs are kept)
        study._storage.set_trial_state_values(stale._trial_id, optuna.trial.TrialState.FAIL)  # noqa: SLF001
        study.enqueue_trial(stale.params, user_attrs=dict(stale.user_attrs), skip_if_exists=False)
    return study


def _completed(optuna, study) -> list:
    return [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]


def _suggest(trial, space: Sequence[SearchParam]) -> dict[str, Any]:
    """The trial's value of every searched parameter."""
    params: dict[str, Any] = {}
    for p in space:
        if p.integer:
            params[p.name] = trial.suggest_int(p.name, int(p.low), int(p.high), log=p.log)
        else:
            params[p.name] = trial.suggest_float(p.name, p.low, p.high, log=p.log)
    return params


def _has_study(optuna, url: str, name: str) -> bool:
    return any(s.study_name == name for s in optuna.get_all_study_summaries(storage=url))


def _result(t) -> TrialResult:
    return TrialResult(t.number, dict(t.params), tuple(float(v) for v in t.values), t.user_attrs.get("label", ""))


def trial_label(planner: str, number: int, params: Mapping[str, Any]) -> str:
    """``RRTConnect[trial=3,range=0.421]``: values with 4 significant digits (the stored settings are exact)."""
    text = ",".join(f"{k}={v}" if isinstance(v, int) else f"{k}={v:.4g}" for k, v in params.items())
    return f"{planner}[trial={number},{text}]"


def _trial_value(metric: str, rows: list[dict], values: dict[int, dict[str, float]]) -> float:
    from hrieval.report.recommend import polarity_of

    higher = polarity_of(metric) == 0
    if metric == "time":
        return float(np.median([r["time_total"] for r in rows]))
    solved = [values.get(r["id"], {}).get(metric, math.nan) for r in rows if r["solved"]]
    solved = [x for x in solved if math.isfinite(x)]
    if not solved:
        return -math.inf if higher else math.inf
    return float(np.mean(solved))


def tune(
    scenario: str | Path | Scenario,
    *,
    planner: str,
    trials: int = 100,
    objectives: Sequence[str] = ("time",),
    runs: int = 5,
    db_path: str | Path = "hrieval.db",
    experiments: Sequence[str] | None = None,
    seed: int = 0,
    workers: int = 1,
    time_limit: float | None = None,
    progress: Callable[[TrialResult], None] | None = None,
) -> StudyResult:
    """Search ``planner``'s parameters on ``scenario`` (its ``experiments``) with Optuna; every run is stored.

    Args:
        objectives: metric names (``time``, ``clearance``, ``person-clearance``, ...); one: TPE, several: NSGA-II.
        runs: runs per query per trial.
        trials: completed trials wanted in the study (a resumed study only adds the missing ones).
    """
    from hrieval.campaign.runner import run_campaign
    from hrieval.planning.configs import planner_config, resolve_planner
    from hrieval.report.recommend import polarity_of, resolve_metric
    from hrieval.store.db import open_store

    if runs < 1:
        raise CampaignError(f"runs is {runs}; expected >= 1 run per query per trial")
    if not objectives:
        raise CampaignError("no objective given; expected e.g. time or time,person-clearance")
    base = load_scenario(scenario).select(experiments=experiments)
    ompl_name = resolve_planner(planner)
    space = space_for(ompl_name)
    known = ("time", "ppt", "length", "smoothness", "clearance", "clearance_min", "tcp_length")
    directions = tuple("maximize" if polarity_of(o.replace("-", "_")) == 0 else "minimize" for o in objectives)
    for o in objectives:
        if o not in known and o != "person-clearance" and not o.replace("-", "_").startswith("person"):
            resolve_metric(o, known)  # raises, listing the metrics a run stores
    db = Path(db_path)
    key = {
        "scenario": base.to_dict(),
        "planner": ompl_name,
        "objectives": list(objectives),
        "space": [dataclasses.asdict(p) for p in space],
        "runs": runs,
        "seed": seed,
        "time_limit": time_limit,
    }
    study_name = f"{base.name}-{ompl_name}-{config_hash(key)}"
    tuned_name = f"{base.name}-tune-{ompl_name}"

    def evaluate(label: str, params: dict[str, Any]) -> tuple[float, ...]:
        spec = PlannerSpec(label=label, config=planner_config(ompl_name, **params))
        trial_scenario = dataclasses.replace(base, name=tuned_name, planners=(spec,))
        # every trial the scenario's seed: the same run seeds for every trial (common random numbers)
        summary = run_campaign(trial_scenario, db_path=db, runs=runs, workers=workers, time_limit=time_limit)
        with open_store(db, readonly=True) as store:
            rows = store.run_rows(summary.campaign_id)
            values: dict[int, dict[str, float]] = {}
            for *_, metric, value, run_id in store.metrics_long(summary.campaign_id):
                values.setdefault(run_id, {})[metric] = math.nan if value is None else float(value)
        stored = sorted({m for v in values.values() for m in v})
        names = [resolve_metric(o, stored) for o in objectives]
        out = tuple(_trial_value(m, rows, values) for m in names)
        if progress is not None:
            progress(TrialResult(-1, params, out, label))
        return out

    return run_study(
        evaluate,
        space=space,
        trials=trials,
        directions=directions,
        storage=db.with_name(db.name + ".optuna.sqlite3"),
        study_name=study_name,
        seed=seed,
        objectives=objectives,
        labels=lambda n, p: trial_label(ompl_name, n, p),
    )
