"""Which planner config for this scene, and how sure are we: a ranking with its bootstrap uncertainty.

For each scene (a campaign's experiment) and each planner config (a planner label) the solved runs give
per-run metric values ``x_{im}``. An **objective** is a set of metric weights ``w_m`` (``tpix`` = the paper's
four metrics, weight 1 each; ``time`` = planning time alone; ``--weights time=2,clearance=1`` = any mix).
A config's **score** is the weighted TPIx (paper Eq. 5 with weights):

.. math::

    S_c = \\frac{\\sum_m w_m \\big((1 - p_m) V_{cm} + p_m (1 - V_{cm})\\big)}{\\sum_m w_m},
    \\qquad V_{cm} = \\bar x_{cm} / \\max_{c'} \\bar x_{c'm}

with polarity ``p_m = 1`` when lower is better (times, lengths, smoothness) and 0 when higher is better
(every metric whose name holds ``clearance``, ``separation`` or ``margin``). Higher S is better; with equal
weights on the four metrics S is TPIx. The score is linear in the means, so a run's own score
``s_{ic}`` (the same formula with ``x_{im}`` for ``\\bar x_{cm}``, the normaliser kept) averages to ``S_c``:
the significance tests compare these per-run scores.

- **Constraints** (``success>=0.99``, ``clearance_min>=0.05``) remove configs before ranking: ``success``
  is the success rate (solved / runs), ``success_low`` its Wilson lower bound, any other name a metric's
  mean over the solved runs.
- **Rank uncertainty:** the solved runs are resampled with replacement within each query (a stratified
  bootstrap, ``resamples`` times, seeded), the scores recomputed (normaliser included) and the configs ranked;
  ``first`` is the fraction of resamples in which a config ranks first, ``rank_low``/``rank_high`` the 2.5 and
  97.5 % quantiles of its rank. Vectorised: the resamples of a config and query are a (B, n) array of
  multinomial counts, their means one matrix product.
- **Significance:** two-sided Mann–Whitney U on the per-run scores of every pair, Cliff's δ as effect size,
  p-values Holm-adjusted over the pairs of the scene (:mod:`hrieval.report.analysis`); a pair with adjusted
  p ≥ ``alpha`` is *not distinguishable*.
"""

from __future__ import annotations

import math
import re
from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from itertools import combinations
from pathlib import Path
from typing import Any, Literal

import numpy as np

from hrieval.errors import HrievalError, StoreError
from hrieval.metrics import SuccessRate, compare, success_rate
from hrieval.report.analysis import _holm
from hrieval.store import CampaignInfo, ExperimentInfo, MetricTable, open_store

Objective = Literal["tpix", "time", "length", "clearance", "person-clearance", "smoothness"]
OBJECTIVES: tuple[str, ...] = ("tpix", "time", "length", "clearance", "person-clearance", "smoothness")
#: Person-clearance metric names, preferred first; ``person-clearance`` maps to the first one stored.
PERSON_METRICS = (
    "clearance_person_min",
    "clearance_person",
    "person_clearance_min",
    "person_clearance",
    "person_clearance_mean",
    "min_separation",
)
_HIGHER_IS_BETTER = ("clearance", "separation", "margin")
_OPS = {">=": np.greater_equal, "<=": np.less_equal, ">": np.greater, "<": np.less}
_REQ = re.compile(r"^\s*([A-Za-z_][\w-]*)\s*(>=|<=|>|<)\s*([-+0-9.eE]+)\s*$")
_NO_METRIC = {"solved", "correct", "roadmap_fresh", "waypoints"}


class RecommendError(HrievalError):
    """An objective, weight or requirement names no stored metric, or is malformed."""


@dataclass(frozen=True)
class Requirement:
    """One constraint ``name op value``, e.g. ``success >= 0.99``."""

    name: str
    """``success`` (rate), ``success_low`` (Wilson lower bound) or a metric name (its mean over solved runs)."""
    op: str
    """``>=``, ``<=``, ``>`` or ``<``."""
    value: float

    def __str__(self) -> str:
        return f"{self.name}{self.op}{self.value:g}"


@dataclass(frozen=True)
class Standing:
    """One planner config on one scene."""

    config: str
    """Planner label (e.g. ``RRTConnect`` or ``RRTConnect[range=0.1]``)."""
    rank: int
    """1 = best score on the measured runs; 0 for an excluded config."""
    score: float
    """Weighted TPIx S on the measured runs, in [0, 1], higher is better (NaN when excluded)."""
    first: float
    """Fraction of bootstrap resamples in which this config ranks first (0 when excluded)."""
    rank_low: float
    """2.5 % quantile of the bootstrap rank."""
    rank_high: float
    """97.5 % quantile of the bootstrap rank."""
    success: SuccessRate
    """Solved / runs with its 95 % Wilson interval."""
    means: Mapping[str, float]
    """Objective metric -> mean over the solved runs (s, rad, m as stored)."""
    excluded: str = ""
    """Why the config is not ranked (a failed requirement, no solved run); empty when ranked."""


@dataclass(frozen=True)
class PairDifference:
    a: str
    b: str
    p_holm: float
    """Holm-adjusted two-sided Mann–Whitney p-value of the per-run scores."""
    cliffs_delta: float
    """Cliff's δ of a's per-run scores over b's (> 0: a scores higher)."""
    significant: bool


@dataclass(frozen=True)
class SceneRecommendation:
    campaign: str
    experiment: str
    posture: str
    standings: tuple[Standing, ...]
    """Ranked configs first (best first), then the excluded ones."""
    pairs: tuple[PairDifference, ...]
    advice: str
    campaigns: tuple[str, ...] = ()
    """Names of the campaigns whose runs were pooled into this scene (``campaign`` joins them with ``+``)."""

    @property
    def best(self) -> Standing | None:
        return self.standings[0] if self.standings and not self.standings[0].excluded else None


@dataclass(frozen=True)
class Recommendation:
    db_path: Path
    objective: str
    weights: Mapping[str, float]
    """Stored metric name -> weight (the resolved objective)."""
    polarity: Mapping[str, int]
    """Stored metric name -> 1 (lower is better) or 0 (higher is better)."""
    requirements: tuple[Requirement, ...]
    resamples: int
    seed: int
    alpha: float
    scenes: tuple[SceneRecommendation, ...]
    metrics_available: tuple[str, ...]

    def to_dict(self) -> dict:
        def num(x: float) -> float | None:
            return None if not math.isfinite(x) else round(float(x), 6)

        return {
            "db": str(self.db_path),
            "objective": self.objective,
            "weights": dict(self.weights),
            "requirements": [str(r) for r in self.requirements],
            "resamples": self.resamples,
            "seed": self.seed,
            "alpha": self.alpha,
            "scenes": [
                {
                    "campaign": s.campaign,
                    "experiment": s.experiment,
                    "advice": s.advice,
                    "ranking": [
                        {
                            "config": t.config,
                            "rank": t.rank,
                            "score": num(t.score),
                            "first": num(t.first),
                            "rank_interval": [num(t.rank_low), num(t.rank_high)],
                            "success": {
                                "rate": num(t.success.rate),
                                "low": num(t.success.low),
                                "high": num(t.success.high),
                                "n": t.success.n,
                            },
                            "means": {k: num(v) for k, v in t.means.items()},
                            "excluded": t.excluded,
                        }
                        for t in s.standings
                    ],
                    "pairs": [
                        {
                            "a": p.a,
                            "b": p.b,
                            "p_holm": num(p.p_holm),
                            "cliffs_delta": num(p.cliffs_delta),
                            "significant": p.significant,
                        }
                        for p in s.pairs
                    ],
                }
                for s in self.scenes
            ],
        }


def recommendation_card(db_path: str | Path) -> dict[str, Any]:
    """The ranking the dashboard's campaign cards show: :func:`recommend` with its defaults (the numbers of
    ``hrieval recommend DB --json``), each scene with the names of its campaigns and its configs' rank, score,
    ``first`` share and success rate (the :data:`hrieval.server.dashboard.Recommender` of ``hrieval serve``)."""
    rec = recommend(db_path)
    full = rec.to_dict()
    for scene, out in zip(rec.scenes, full["scenes"], strict=True):
        out["campaigns"] = list(scene.campaigns)
        out["posture"] = scene.posture
        out["ranking"] = [
            {k: t[k] for k in ("config", "rank", "score", "first", "rank_interval", "success", "excluded")}
            for t in out["ranking"]
        ]
        del out["pairs"]
    return {k: full[k] for k in ("objective", "weights", "resamples", "seed", "alpha", "scenes")}


def polarity_of(metric: str) -> int:
    """1 when lower is better, 0 when higher is better (names with clearance / separation / margin)."""
    return 0 if any(word in metric for word in _HIGHER_IS_BETTER) else 1


def parse_weights(text: str | Mapping[str, float] | None) -> dict[str, float]:
    """``"time=2,clearance=1"`` -> ``{"time": 2.0, "clearance": 1.0}`` (weights > 0)."""
    if text is None:
        return {}
    items: list[tuple[str, Any]]
    if isinstance(text, Mapping):
        items = list(text.items())
    else:
        items = []
        for part in (p for p in text.split(",") if p.strip()):
            name, sep, value = part.partition("=")
            if not sep:
                raise RecommendError(f"weight {part!r}: expected NAME=NUMBER, e.g. time=2,clearance=1")
            items.append((name.strip(), value.strip()))
    out: dict[str, float] = {}
    for name, raw in items:
        try:
            w = float(raw)
        except ValueError:
            raise RecommendError(f"weight of {name!r} is {raw!r}; expected a number > 0") from None
        if not (math.isfinite(w) and w > 0):
            raise RecommendError(f"weight of {name!r} is {raw!r}; expected a number > 0")
        out[name] = w
    if not out:
        raise RecommendError("no weights given; expected NAME=NUMBER[,NAME=NUMBER...], e.g. time=2,clearance=1")
    return out


def parse_requirements(items: Sequence[str] | None) -> tuple[Requirement, ...]:
    """``["success>=0.99", "clearance_min>=0.05"]`` -> requirements (each item may hold several, space-separated)."""
    out = []
    for item in items or ():
        for part in item.split():
            m = _REQ.match(part)
            if m is None:
                raise RecommendError(
                    f"requirement {part!r}: expected NAME OP NUMBER with OP one of >=, <=, >, <, e.g. success>=0.99"
                )
            try:
                value = float(m.group(3))
            except ValueError:
                raise RecommendError(f"requirement {part!r}: {m.group(3)!r} is not a number") from None
            out.append(Requirement(m.group(1).replace("-", "_"), m.group(2), value))
    return tuple(out)


def resolve_metric(name: str, available: Sequence[str]) -> str:
    """A metric name as stored for an objective/weight/requirement name (``person-clearance`` included)."""
    listing = ", ".join(sorted(available))
    if name in ("person-clearance", "person_clearance") and name not in available:
        for candidate in PERSON_METRICS:
            if candidate in available:
                return candidate
        person = sorted(m for m in available if m.startswith("person"))
        if person:
            return person[0]
        raise RecommendError(
            f"objective person-clearance: no person-clearance metric is stored (looked for "
            f"{', '.join(PERSON_METRICS)}); available metrics: {listing}"
        )
    if name not in available:
        raise RecommendError(f"unknown metric {name!r}; available metrics: {listing}")
    return name


def objective_weights(
    objective: str, weights: Mapping[str, float] | None, available: Sequence[str]
) -> dict[str, float]:
    """Stored metric -> weight for an objective name, or for explicit ``weights`` (which take precedence)."""
    if weights:
        return {resolve_metric(k, available): float(v) for k, v in weights.items()}
    if objective not in OBJECTIVES:
        raise RecommendError(f"unknown objective {objective!r}; valid objectives: {', '.join(OBJECTIVES)}")
    if objective == "tpix":
        return {resolve_metric(m, available): 1.0 for m in ("time", "length", "clearance", "smoothness")}
    return {resolve_metric(objective, available): 1.0}


@dataclass(frozen=True)
class _Config:
    label: str
    runs: int
    solved: int
    values: np.ndarray
    """(n_solved, M) objective metrics of the solved runs with every objective metric defined."""
    groups: tuple[np.ndarray, ...]
    """Row indices of ``values`` per query (the bootstrap strata)."""
    all_means: dict[str, float]
    """Every stored metric's mean over the solved runs (for requirements)."""


def _scores(means: np.ndarray, w: np.ndarray, p: np.ndarray, top: np.ndarray | None = None) -> np.ndarray:
    """Weighted TPIx of (..., C, M) means; normaliser = the max over configs (axis -2) unless ``top`` given."""
    if top is None:
        top = means.max(axis=-2, keepdims=True)
    v = np.divide(means, top, out=np.zeros_like(means), where=top > 0)
    return ((1 - p) * v + p * (1 - v)) @ w / w.sum()


def _bootstrap(configs: list[_Config], w, p, resamples: int, rng: np.random.Generator) -> np.ndarray:
    """(B, C) ranks (1 = best) over ``resamples`` stratified resamples of every config's runs.

    One (B, C, n) matrix of uniform draws per stratum resamples all configs at once, each config independently
    within each of its queries: ``floor(u * n_cq)`` picks one of config c's ``n_cq`` runs of the query. The
    draws become counts per run (one ``bincount``), and the resamples' sums one product with the (C, n, M)
    values, zero-padded past ``n_cq``.
    """
    n_cfg, n_m = len(configs), w.size
    total = np.zeros((resamples, n_cfg, n_m))
    for k in range(max(len(cfg.groups) for cfg in configs)):
        sizes = np.array([cfg.groups[k].size if k < len(cfg.groups) else 0 for cfg in configs], dtype=np.intp)
        width = int(sizes.max())
        if width == 0:
            continue
        block = np.zeros((n_cfg, width, n_m))
        for c, cfg in enumerate(configs):
            block[c, : sizes[c]] = cfg.values[cfg.groups[k]]
        u = rng.random((resamples, n_cfg, width))
        u *= sizes[None, :, None]
        pick = np.minimum(u.astype(np.intp), np.maximum(sizes - 1, 0)[None, :, None])  # u * n may round up to n
        pick += (np.arange(resamples * n_cfg, dtype=np.intp) * width).reshape(resamples, n_cfg, 1)
        # (resample, config, run) as one flat index: the counts of every resample are one bincount
        counts = np.bincount(pick.ravel(), minlength=u.size).reshape(resamples, n_cfg, width).astype(np.float64)
        counts[:, sizes == 0] = 0.0  # a config without runs of this query drew row 0 of its zeros: no weight
        total += np.matmul(counts.transpose(1, 0, 2), block).transpose(1, 0, 2)
    counts = np.array([cfg.values.shape[0] for cfg in configs], dtype=np.float64)
    scores = _scores(total / counts[None, :, None], w, p)
    order = np.argsort(-scores, axis=1, kind="stable")
    ranks = np.empty_like(order)
    np.put_along_axis(ranks, order, np.arange(1, n_cfg + 1)[None, :].repeat(resamples, 0), axis=1)
    return ranks


def _check(req: Requirement, cfg: _Config, sr: SuccessRate) -> str:
    if req.name == "success":
        value = sr.rate
    elif req.name == "success_low":
        value = sr.low
    else:
        value = cfg.all_means.get(req.name, math.nan)
    if not math.isfinite(value) or not bool(_OPS[req.op](value, req.value)):
        return f"{req.name} {value:.4g} fails {req}"
    return ""


def _fmt_pct(x: float) -> str:
    return f"{100 * x:.0f} %"


def _advice(label: str, ranked: list[Standing], pairs: list[PairDifference], excluded: list[Standing]) -> str:
    """One sentence: the best config, those it cannot be told apart from, and what was excluded."""
    if not ranked:
        why = "; ".join(f"{s.config}: {s.excluded}" for s in excluded)
        return f"no config meets the requirements ({why})" if why else "no config has a solved run"
    best = ranked[0]
    text = f"{best.config}: best {label} in {_fmt_pct(best.first)} of resamples"
    ties = [q for q in pairs if not q.significant]
    excluded_text = "; excluded: " + ", ".join(s.config for s in excluded) if excluded else ""
    if len(ranked) > 1 and len(ties) == len(pairs):
        return text + "; but no difference between the configs is significant after Holm correction" + excluded_text
    return text + _ties_text(best.config, ties) + excluded_text


def _ties_text(best: str, ties: list[PairDifference]) -> str:
    """The pairs without a significant difference: those with ``best`` first, then up to three others."""
    text = ""
    with_best = [q.b if q.a == best else q.a for q in ties if best in (q.a, q.b)]
    if with_best:
        text += f", not distinguishable from {' and '.join(with_best)}"
    others = [f"{q.a} and {q.b}" for q in ties if best not in (q.a, q.b)]
    if others:
        more = f" and {len(others) - 3} more pairs" if len(others) > 3 else ""
        text += "; " + ", ".join(others[:3]) + more + " not distinguishable"
    return text


def _scene(
    campaigns: Sequence[str],
    experiment: str,
    posture: str,
    configs: list[_Config],
    metrics: list[str],
    *,
    label: str,
    polarity: np.ndarray,
    weights: np.ndarray,
    requirements: Sequence[Requirement],
    resamples: int,
    rng: np.random.Generator,
    alpha: float,
) -> SceneRecommendation:
    """The ranking of one scene's configs: those failing a requirement excluded, the others ranked."""
    eligible, excluded = _eligible(configs, metrics, requirements)
    ranked: list[Standing] = []
    pairs: list[PairDifference] = []
    if eligible:
        ranked, pairs = _rank(eligible, metrics, polarity, weights, resamples, rng, alpha)
    return SceneRecommendation(
        "+".join(campaigns),
        experiment,
        posture,
        tuple(ranked + excluded),
        tuple(pairs),
        _advice(label, ranked, pairs, excluded),
        tuple(campaigns),
    )


def _eligible(
    configs: list[_Config], metrics: list[str], requirements: Sequence[Requirement]
) -> tuple[list[_Config], list[Standing]]:
    """The configs that meet every requirement, and a :class:`Standing` saying why for each of the others."""
    excluded: list[Standing] = []
    eligible: list[_Config] = []
    for cfg in configs:
        sr = success_rate(cfg.solved, cfg.runs)
        why = "no solved run with every objective metric" if cfg.values.shape[0] == 0 else ""
        for req in requirements:
            why = why or _check(req, cfg, sr)
        means = {m: float(cfg.values[:, j].mean()) if cfg.values.size else math.nan for j, m in enumerate(metrics)}
        if why:
            excluded.append(Standing(cfg.label, 0, math.nan, 0.0, math.nan, math.nan, sr, means, why))
        else:
            eligible.append(cfg)
    return eligible, excluded


def _rank(
    eligible: list[_Config],
    metrics: list[str],
    polarity: np.ndarray,
    weights: np.ndarray,
    resamples: int,
    rng: np.random.Generator,
    alpha: float,
) -> tuple[list[Standing], list[PairDifference]]:
    """The standings by score (with bootstrap rank intervals) and the Holm-adjusted pairwise differences."""
    point = np.stack([c.values.mean(axis=0) for c in eligible])
    top = point.max(axis=0, keepdims=True)
    score = _scores(point, weights, polarity)
    ranks = _bootstrap(eligible, weights, polarity, resamples, rng)
    per_run = {c.label: _scores(c.values, weights, polarity, top) for c in eligible}
    tests = [(a.label, b.label, compare(per_run[a.label], per_run[b.label])) for a, b in combinations(eligible, 2)]
    adjusted = _holm([t.p_value for _, _, t in tests]) if tests else []
    pairs = [PairDifference(a, b, p, t.cliffs_delta, p < alpha) for (a, b, t), p in zip(tests, adjusted, strict=True)]
    ranked: list[Standing] = []
    order = sorted(range(len(eligible)), key=lambda i: -score[i])
    for r, i in enumerate(order, start=1):
        cfg = eligible[i]
        lo, hi = np.percentile(ranks[:, i], [2.5, 97.5])
        ranked.append(
            Standing(
                cfg.label,
                r,
                float(score[i]),
                float(np.mean(ranks[:, i] == 1)),
                float(lo),
                float(hi),
                success_rate(cfg.solved, cfg.runs),
                {m: float(point[i, j]) for j, m in enumerate(metrics)},
            )
        )
    return ranked, pairs


def _solved_metrics(table: MetricTable) -> set[str]:
    """Names of the metrics with a value in some solved run (the counters in :data:`_NO_METRIC` left out)."""
    defined = np.isfinite(table.values[table.solved]).any(axis=0)
    return {m for m, ok in zip(table.metrics, defined, strict=True) if ok and m not in _NO_METRIC}


def _config(
    label: str, parts: list[tuple[MetricTable, np.ndarray, np.ndarray]], metrics: list[str], avail: list[str]
) -> _Config:
    """A planner config from its runs, ``(table, its values of avail, row indices)`` of the scene's campaigns."""
    full = np.vstack([values[rows] for _, values, rows in parts]).reshape(-1, len(avail))
    solved = np.concatenate([t.solved[rows] for t, _, rows in parts])
    queries = np.array([t.query[i] for t, _, rows in parts for i in rows], dtype=object)
    cols = [avail.index(m) for m in metrics]
    done = full[solved]
    vals = done[:, cols]
    keep = np.isfinite(vals).all(axis=1)
    kept_queries = queries[solved][keep]
    groups = tuple(np.flatnonzero(kept_queries == q) for q in dict.fromkeys(kept_queries.tolist()))
    finite = np.isfinite(done)
    n = finite.sum(axis=0)
    sums = np.where(finite, done, 0.0).sum(axis=0)
    all_means = {m: float(sums[j] / n[j]) for j, m in enumerate(avail) if n[j]}
    return _Config(label, int(solved.size), int(solved.sum()), vals[keep], groups, all_means)


def _columns(table: MetricTable, names: list[str]) -> np.ndarray:
    """(R, len(names)) values of ``names`` in this order (NaN for a metric the table lacks)."""
    out = np.full((len(table), len(names)), np.nan)
    for j, m in enumerate(names):
        if m in table.metrics:
            out[:, j] = table.values[:, table.metrics.index(m)]
    return out


def recommend(
    db_path: str | Path,
    *,
    objective: str = "tpix",
    weights: Mapping[str, float] | str | None = None,
    requirements: Sequence[str] | Sequence[Requirement] = (),
    experiments: Sequence[str] | None = None,
    campaign: int | str | None = None,
    resamples: int = 2000,
    seed: int = 0,
    alpha: float = 0.05,
) -> Recommendation:
    """Rank the planner configs of every scene (campaign × experiment) of a result database.

    Args:
        db_path: result database.
        objective: one of :data:`OBJECTIVES` (ignored when ``weights`` are given).
        weights: metric -> weight > 0, or ``"time=2,clearance=1"``; the objective becomes this mix.
        requirements: constraints, ``"success>=0.99"`` strings or :class:`Requirement`.
        experiments: only these experiment names (default all).
        campaign: only this campaign (id, name or hash; default: every static campaign of the file).
        resamples: bootstrap resamples B.
        seed: seed of the bootstrap.
        alpha: significance level of the Holm-adjusted pairwise tests.
    """
    parsed_w, reqs = _options(weights, requirements, resamples=resamples, alpha=alpha)
    path = Path(db_path)
    if not path.exists():
        raise StoreError(f"no result database {path}; run a campaign first (hrieval bench --db {path})")
    rng = np.random.default_rng(seed)
    wanted = set(experiments) if experiments else None
    loaded, avail = _load(path, campaign, wanted)
    w_map = objective_weights(objective, parsed_w, avail)
    reqs = _resolve_requirements(reqs, avail)
    metrics = list(w_map)
    w = np.array([w_map[m] for m in metrics], dtype=np.float64)
    pol = np.array([polarity_of(m) for m in metrics], dtype=np.float64)
    label = "score" if parsed_w else ("TPIx" if objective == "tpix" else objective)
    scenes = []
    for scene in _pool_scenes(loaded, avail, wanted).values():
        e = scene["exp"]
        configs = [_config(planner, parts, metrics, avail) for planner, parts in scene["runs"].items()]
        scenes.append(
            _scene(
                tuple(dict.fromkeys(scene["campaigns"])),
                e.name,
                e.posture,
                configs,
                metrics,
                label=label,
                polarity=pol,
                weights=w,
                requirements=reqs,
                resamples=resamples,
                rng=rng,
                alpha=alpha,
            )
        )
    return Recommendation(
        path,
        "weights" if parsed_w else objective,
        w_map,
        {m: polarity_of(m) for m in metrics},
        reqs,
        resamples,
        seed,
        alpha,
        tuple(scenes),
        tuple(avail),
    )


def _options(
    weights: Mapping[str, float] | str | None,
    requirements: Sequence[str] | Sequence[Requirement],
    *,
    resamples: int,
    alpha: float,
) -> tuple[dict[str, float], tuple[Requirement, ...]]:
    """The parsed weights and requirements of :func:`recommend`, after checking ``resamples`` and ``alpha``."""
    if resamples < 10:
        raise RecommendError(f"resamples is {resamples}; expected >= 10 (default 2000)")
    if not 0 < alpha < 1:
        raise RecommendError(f"alpha is {alpha}; expected a level in (0, 1), e.g. 0.05")
    parsed_w = parse_weights(weights) if weights is not None else {}
    reqs = tuple(r for r in requirements if isinstance(r, Requirement)) + parse_requirements(
        [r for r in requirements if isinstance(r, str)]
    )
    return parsed_w, reqs


_Loaded = list[tuple[CampaignInfo, list[ExperimentInfo], MetricTable]]


def _load(path: Path, campaign: int | str | None, wanted: set[str] | None) -> tuple[_Loaded, list[str]]:
    """(campaign, its experiments, its metric table) of the campaign asked for, else of every static one,
    and the sorted names of the metrics some solved run has; refuses unknown experiments and no solved run."""
    with open_store(path, readonly=True) as store:
        infos = (
            [store.campaign(campaign)] if campaign is not None else [c for c in store.campaigns() if c.kind == "static"]
        )
        loaded = []
        available: set[str] = set()
        seen_exps: set[str] = set()
        for info in infos:
            table = store.metric_table(info.id, experiments=sorted(wanted) if wanted is not None else None)
            available |= _solved_metrics(table)
            exps = store.experiments(info.id)
            seen_exps.update(e.name for e in exps)
            loaded.append((info, exps, table))
    if wanted is not None and not wanted & seen_exps:
        raise RecommendError(
            f"no experiment {', '.join(sorted(wanted))} in {path}; experiments: {', '.join(sorted(seen_exps))}"
        )
    if not available:
        raise StoreError(f"{path} holds no solved static run to recommend from; run a campaign first (hrieval bench)")
    return loaded, sorted(available)


def _resolve_requirements(reqs: tuple[Requirement, ...], avail: list[str]) -> tuple[Requirement, ...]:
    """The requirements with each metric name resolved against the stored ones (an alias to its metric)."""
    for req in reqs:
        if req.name not in ("success", "success_low"):
            req_name = resolve_metric(req.name, avail)
            if req_name != req.name:
                reqs = tuple(Requirement(req_name, q.op, q.value) if q is req else q for q in reqs)
    return reqs


def _pool_scenes(loaded: _Loaded, avail: list[str], wanted: set[str] | None) -> dict[str, dict[str, Any]]:
    """experiment config hash → the scene's campaigns, experiment and runs per planner config.

    One scene = one experiment config hash (scene, queries, time limit, robot): the campaigns that measured the
    same scene (e.g. the trials of hrieval tune, or a rerun with more planners) are pooled.
    """
    pooled: dict[str, dict[str, Any]] = {}
    for info, exps, table in loaded:
        values = _columns(table, avail)
        series: dict[tuple[str, str], list[int]] = defaultdict(list)  # (experiment, planner) -> rows
        for i, (e_name, planner) in enumerate(zip(table.experiment, table.planner, strict=True)):
            series[(e_name, planner)].append(i)
        for e in exps:
            planners = [(p, np.array(ix, dtype=np.intp)) for (en, p), ix in series.items() if en == e.name]
            if (wanted is not None and e.name not in wanted) or not planners:
                continue
            scene = pooled.setdefault(e.config_hash, {"campaigns": [], "exp": e, "runs": defaultdict(list), "ids": {}})
            scene["campaigns"].append(info.name)
            _add_planner_runs(scene, info.name, table, values, planners)
    return pooled


def _add_planner_runs(
    scene: dict[str, Any],
    campaign: str,
    table: MetricTable,
    values: np.ndarray,
    planners: list[tuple[str, np.ndarray]],
) -> None:
    """Add a campaign's runs of one scene, per planner; a label with other settings than the same label of
    another campaign becomes ``"<label> (<campaign>)"``."""
    for planner, rows in planners:
        cfg_ids = set(table.planner_config_id[rows].tolist())
        name = planner
        if scene["ids"].get(name, cfg_ids) != cfg_ids:  # same label, other settings, other campaign
            name = f"{planner} ({campaign})"
        scene["ids"].setdefault(name, cfg_ids)
        scene["runs"][name].append((table, values, rows))


def format_recommendation(rec: Recommendation) -> str:
    """The plain-text tables ``hrieval recommend`` prints (times in ms, clearances in m)."""
    lines = [
        f"objective: {rec.objective} (weights {', '.join(f'{k}={v:g}' for k, v in rec.weights.items())}); "
        f"{rec.resamples} bootstrap resamples, seed {rec.seed}; Holm-adjusted Mann-Whitney at alpha = {rec.alpha:g}"
        + (f"; requirements: {' '.join(map(str, rec.requirements))}" if rec.requirements else "")
    ]
    for s in rec.scenes:
        lines += ["", f"{s.campaign} / {s.experiment}" + (f" (posture {s.posture})" if s.posture else "")]
        lines += _scene_table(s, list(rec.weights))
        lines += [f"  excluded {t.config}: {t.excluded}" for t in s.standings if t.excluded]
        lines.append(f"advice: {s.advice}")
    return "\n".join(lines)


def _scene_table(scene: SceneRecommendation, metrics: list[str]) -> list[str]:
    """A scene's standings as a table of left-aligned columns, the header line first."""
    heads = ["rank", "config", "score", "first", "rank 95 %", "success [95 % CI]"] + [
        f"{m} ({_unit(m)})" for m in metrics
    ]
    table = [_standing_row(t, metrics) for t in scene.standings]
    widths = [max(len(h), *(len(r[i]) for r in table)) for i, h in enumerate(heads)]
    lines = ["  ".join(h.ljust(wd) for h, wd in zip(heads, widths, strict=True))]
    lines += ["  ".join(c.ljust(wd) for c, wd in zip(r, widths, strict=True)) for r in table]
    return lines


def _standing_row(t: Standing, metrics: list[str]) -> list[str]:
    """The cells of one config's row (``-`` in the rank columns of an excluded one)."""
    sr = t.success
    succ = f"{sr.rate:.2f} [{sr.low:.2f}, {sr.high:.2f}]" if sr.n else "-"
    cells = [_cell(m, t.means.get(m)) for m in metrics]
    if t.excluded:
        return ["-", t.config, "-", "-", "-", succ, *cells]
    return [
        str(t.rank),
        t.config,
        f"{t.score:.3f}",
        _fmt_pct(t.first),
        f"{t.rank_low:.0f}-{t.rank_high:.0f}",
        succ,
        *cells,
    ]


def _unit(metric: str) -> str:
    if metric in ("time", "ppt", "it", "st", "pt") or metric.endswith("_time"):
        return "ms"
    if "clearance" in metric or "separation" in metric or metric.endswith("_length") or "margin" in metric:
        return "m"
    if metric == "length":
        return "rad"
    return "-"


def _cell(metric: str, value: float | None) -> str:
    if value is None or not math.isfinite(value):
        return "-"
    return f"{value * 1e3:.1f}" if _unit(metric) == "ms" else f"{value:.3f}"
