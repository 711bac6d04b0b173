"""hrieval recommend: ranking with bootstrap uncertainty, Holm-corrected ties, constraints (synthetic store)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hrieval.report.recommend import RecommendError, format_recommendation, parse_requirements, recommend
from hrieval.store import RunKey, RunRecord, open_store

#: config -> (mean planning time s, mean clearance m, fraction of runs that fail)
CONFIGS = {
    "Best": (0.010, 0.060, 0.0),
    "TwinA": (0.030, 0.060, 0.0),
    "TwinB": (0.030, 0.060, 0.0),
    "Flaky": (0.012, 0.020, 0.2),
}


def _record(exp: str, query: str, planner: str, run: int, rng: np.random.Generator) -> RunRecord:
    t, clear, fail = CONFIGS[planner]
    key = RunKey(exp, query, planner, run)
    if run < round(fail * 25):
        return RunRecord(key=key, seed=run, status=4, status_name="TIMEOUT", reason="no solution", time_plan_s=5.0)
    return RunRecord(
        key=key,
        seed=run,
        status=6,
        status_name="EXACT",
        reason="",
        time_plan_s=float(t * rng.lognormal(0.0, 0.3)),
        length=float(4.0 + rng.random()),
        smoothness=float(0.1 + 0.01 * rng.random()),
        clearance_mean=float(clear + 0.005 * rng.random()),
        clearance_min=float(clear / 2 + 0.002 * rng.random()),
        tcp_length_m=0.5,
        correct=True,
        waypoints=10,
        joint_path=np.zeros((10, 6)),
        tcp_path=np.zeros((10, 3)),
    )


def make_db(
    path: Path, *, runs: int = 25, experiments=("E1", "E2"), configs=tuple(CONFIGS), name="synthetic", digest="feedbeef"
) -> Path:
    """One campaign; every experiment × 2 queries × CONFIGS × runs, written through the store API."""
    rng = np.random.default_rng(7)
    with open_store(path) as store:
        cid = store.ensure_campaign(
            name=name,
            config_hash=digest,
            scenario={"name": "synthetic"},
            source="test",
            seed=0,
            reuse_roadmap=False,
            runs_requested=runs,
        )
        pids = {p: store.ensure_planner("RRT", {"planner": "RRT", "label": p}) for p in configs}
        for e in experiments:
            eid = store.ensure_experiment(
                cid,
                name=e,
                posture=e,
                robot="ur3",
                time_limit=5.0,
                scene={"person": {"posture": e}},
                queries=[{"name": q} for q in ("M1", "M2")],
                provenance={},
            )
            for q in ("M1", "M2"):
                for p in configs:
                    for k in range(runs):
                        store.add_run(
                            _record(e, q, p, k, rng),
                            campaign_id=cid,
                            experiment_id=eid,
                            planner_config_id=pids[p],
                            session_id=None,
                        )
    return path


@pytest.fixture(scope="module")
def db(tmp_path_factory) -> Path:
    return make_db(tmp_path_factory.mktemp("rec") / "rec.db")


def _standing(scene, name):
    return next(s for s in scene.standings if s.config == name)


def test_known_best_ranks_first_with_high_bootstrap_frequency(db):
    rec = recommend(db, objective="time", resamples=1000, seed=1)
    assert [s.experiment for s in rec.scenes] == ["E1", "E2"]
    for scene in rec.scenes:
        assert scene.best.config == "Best"
        assert scene.best.first >= 0.95
        assert sum(s.first for s in scene.standings) == pytest.approx(1.0)
        assert scene.advice.startswith("Best: best time in ")


def test_identical_distributions_are_not_distinguishable(db):
    rec = recommend(db, objective="time", resamples=500)
    for scene in rec.scenes:
        pairs = {frozenset((p.a, p.b)): p for p in scene.pairs}
        assert not pairs[frozenset(("TwinA", "TwinB"))].significant
        assert pairs[frozenset(("Best", "TwinA"))].significant
        assert pairs[frozenset(("Best", "TwinB"))].significant
        assert "TwinA and TwinB not distinguishable" in scene.advice


def test_success_interval_and_requirements_exclude(db):
    free = recommend(db, objective="time", resamples=200)
    flaky = _standing(free.scenes[0], "Flaky")
    assert flaky.success.n == 50 and flaky.success.successes == 40  # 5 of 25 fail in each query
    assert flaky.success.low < 0.8 < flaky.success.high
    assert not flaky.excluded and flaky.rank == 2

    rec = recommend(db, objective="time", requirements=["success>=0.99 clearance_min>=0.02"], resamples=200)
    for scene in rec.scenes:
        f = _standing(scene, "Flaky")
        assert f.excluded.startswith("success 0.8 fails")
        assert f.rank == 0
        assert {s.config for s in scene.standings if not s.excluded} == {"Best", "TwinA", "TwinB"}
        assert "excluded: Flaky" in scene.advice
    # a clearance floor the twins and Best meet, and one nobody meets
    none = recommend(db, objective="time", requirements=["clearance_min>=1"], resamples=200)
    assert all(s.best is None for s in none.scenes)
    assert none.scenes[0].advice.startswith("no config meets the requirements")


def test_tpix_and_weights_move_the_ranking(db):
    # Flaky is fast but close to the obstacles: weighting clearance heavily puts it last
    rec = recommend(db, weights="time=1,clearance=10", resamples=200)
    assert rec.objective == "weights"
    ranked = [s.config for s in rec.scenes[0].standings]
    assert ranked[0] == "Best" and ranked[-1] == "Flaky"
    tp = recommend(db, objective="tpix", resamples=200)
    assert set(tp.weights) == {"time", "length", "clearance", "smoothness"}
    assert 0.0 <= tp.scenes[0].best.score <= 1.0


def test_same_seed_same_numbers(db):
    a = recommend(db, objective="time", resamples=300, seed=5).to_dict()
    b = recommend(db, objective="time", resamples=300, seed=5).to_dict()
    assert a == b


def test_bad_names_list_what_exists(db):
    with pytest.raises(RecommendError, match="available metrics: .*clearance"):
        recommend(db, objective="person-clearance")
    with pytest.raises(RecommendError, match="unknown objective 'speed'; valid objectives: tpix"):
        recommend(db, objective="speed")
    with pytest.raises(RecommendError, match="unknown metric 'bogus'"):
        recommend(db, requirements=["bogus>=1"])
    with pytest.raises(RecommendError, match="expected NAME OP NUMBER"):
        parse_requirements(["success=>1"])
    with pytest.raises(RecommendError, match="expected NAME=NUMBER"):
        recommend(db, weights="time")
    with pytest.raises(RecommendError, match="no experiment E9"):
        recommend(db, experiments=["E9"])


def test_format_prints_units_and_advice(db):
    text = format_recommendation(recommend(db, objective="time", resamples=200))
    assert "time (ms)" in text and "success [95 % CI]" in text
    assert text.count("advice: Best: best time") == 2


def test_cli_recommend_json_and_errors(db, tmp_path):
    env_cmd = [sys.executable, "-m", "hrieval.cli", "recommend", str(db)]
    out = subprocess.run([*env_cmd, "--objective", "time", "--json"], capture_output=True, text=True, check=True)
    data = json.loads(out.stdout)
    assert data["scenes"][0]["ranking"][0]["config"] == "Best"
    bad = subprocess.run([*env_cmd, "--objective", "person-clearance"], capture_output=True, text=True)
    assert bad.returncode == 2 and "available metrics" in bad.stderr and bad.stderr.count("\n") == 1
    missing = subprocess.run(
        [sys.executable, "-m", "hrieval.cli", "recommend", str(tmp_path / "none.db")], capture_output=True, text=True
    )
    assert missing.returncode == 2 and "no result database" in missing.stderr


def test_html_report_has_the_recommendation(db, tmp_path):
    from hrieval.report import write_report

    paths = write_report(db, tmp_path / "report")
    page = Path(getattr(paths, "html", tmp_path / "report" / "index.html")).read_text(encoding="utf-8")
    section = page.split("<h2>Recommendation</h2>", 1)[1].split("<h2>", 1)[0]
    assert section.count("<h3>Experiment") == 2
    assert "<b>Advice:</b> Best: best TPIx in" in section


def test_campaigns_of_the_same_scene_are_pooled(tmp_path):
    db = tmp_path / "two.db"
    make_db(db, experiments=("E1",), configs=("TwinA", "Flaky"), name="first", digest="aaaa")
    make_db(db, experiments=("E1",), configs=("Best", "TwinB"), name="second", digest="bbbb")
    (scene,) = recommend(db, objective="time", resamples=300).scenes
    assert scene.campaign == "first+second"
    assert {s.config for s in scene.standings} == set(CONFIGS)
    assert scene.best.config == "Best"
    # a campaign alone is its own scene
    (only,) = recommend(db, objective="time", resamples=300, campaign="first").scenes
    assert {s.config for s in only.standings} == {"TwinA", "Flaky"}


def test_bootstrap_first_share_matches_a_plain_stratified_bootstrap(tmp_path):
    """The vectorised bootstrap against a loop that resamples each config's runs within each query."""
    db = make_db(tmp_path / "twins.db", configs=("TwinA", "TwinB"))
    rec = recommend(db, objective="time", resamples=4000, seed=3)
    rng = np.random.default_rng(0)
    with open_store(db, readonly=True) as store:
        table = store.metric_table(store.campaign().id)
    time = table.column("time")
    for scene in rec.scenes:
        means = {}
        for cfg in ("TwinA", "TwinB"):
            total = np.zeros(4000)
            for q in ("M1", "M2"):
                rows = [
                    i
                    for i in range(len(table))
                    if (table.experiment[i], table.query[i], table.planner[i]) == (scene.experiment, q, cfg)
                ]
                x = time[rows]
                total += x[rng.integers(0, x.size, size=(4000, x.size))].sum(axis=1)
            means[cfg] = total / 50
        expected = float(np.mean(means["TwinA"] < means["TwinB"]))  # lower time is better
        assert 0.03 < expected < 0.97  # the twins overlap: a real resampling from none (0 or 1) is told apart
        assert _standing(scene, "TwinA").first == pytest.approx(expected, abs=0.03)  # >= 5 standard errors
        assert _standing(scene, "TwinA").rank_low == 1 and _standing(scene, "TwinA").rank_high == 2
