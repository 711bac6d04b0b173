"""hrieval tune: Optuna study on a toy objective, resume after a kill, and (slow) a real E2 study."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest

pytest.importorskip("optuna")

from hrieval.campaign.tune import SearchParam, run_study, space_for, trial_label  # noqa: E402
from hrieval.errors import CampaignError  # noqa: E402

SPACE = (SearchParam("x", -5.0, 5.0), SearchParam("k", 1, 9, integer=True))


def toy(label, p):
    return ((p["x"] - 1.5) ** 2 + (p["k"] - 7) ** 2,)


def test_toy_objective_finds_the_known_optimum(tmp_path):
    res = run_study(toy, space=SPACE, trials=40, directions=["minimize"], storage=tmp_path / "s.db", study_name="t")
    (best,) = res.best
    assert best.params["k"] == 7 and abs(best.params["x"] - 1.5) < 0.5
    assert len(res.trials) == 40 and res.ran == 40
    # seeded: the same study again gives the same trials
    again = run_study(toy, space=SPACE, trials=40, directions=["minimize"], storage=tmp_path / "s2.db", study_name="t")
    assert [t.params for t in again.trials] == [t.params for t in res.trials]
    # asking for trials the study holds already runs none
    more = run_study(toy, space=SPACE, trials=40, directions=["minimize"], storage=tmp_path / "s.db", study_name="t")
    assert more.ran == 0 and len(more.trials) == 40


def test_two_objectives_give_a_pareto_front(tmp_path):
    def two(label, p):
        return (p["x"] ** 2, (p["x"] - 2.0) ** 2)

    res = run_study(
        two, space=SPACE[:1], trials=30, directions=["minimize", "minimize"], storage=tmp_path / "m.db", study_name="m"
    )
    front = np.array([t.params["x"] for t in res.best])
    assert len(front) >= 3 and front.min() >= -0.3 and front.max() <= 2.3  # the front is x in [0, 2]
    dominated = [t for t in res.trials if t.params["x"] < -1 or t.params["x"] > 3]
    assert dominated and not {t.number for t in dominated} & {t.number for t in res.best}


KILLED = textwrap.dedent(
    """
    import json, os, sys
    from hrieval.campaign.tune import SearchParam, run_study
    log = sys.argv[2]
    def ev(label, p):
        with open(log, "a") as f:
            f.write(json.dumps({"label": label, "x": p["x"]}) + "\\n")
        if label == "3":
            os._exit(9)  # killed in the middle of trial 3
        return ((p["x"] - 1.0) ** 2,)
    run_study(ev, space=(SearchParam("x", -5.0, 5.0),), trials=8, directions=["minimize"], storage=sys.argv[1],
              study_name="k")
    """
)


def test_killed_study_resumes_without_repeating_finished_trials(tmp_path):
    storage, log = tmp_path / "k.db", tmp_path / "calls.jsonl"
    proc = subprocess.run([sys.executable, "-c", KILLED, str(storage), str(log)], capture_output=True, text=True)
    assert proc.returncode == 9
    first = [json.loads(x) for x in log.read_text().splitlines()]
    assert [c["label"] for c in first] == ["0", "1", "2", "3"]
    calls = []

    def ev(label, p):
        calls.append((label, p["x"]))
        return ((p["x"] - 1.0) ** 2,)

    res = run_study(
        ev, space=(SearchParam("x", -5.0, 5.0),), trials=8, directions=["minimize"], storage=storage, study_name="k"
    )
    # the killed trial is tried again first, with its parameters and label; finished trials are not repeated
    assert calls[0] == ("3", first[3]["x"])
    assert len(calls) == 5 and len(res.trials) == 8
    assert not {x for _, x in calls[1:]} & {c["x"] for c in first}


def test_space_and_labels():
    assert [p.name for p in space_for("RRTConnect")] == ["range"]
    assert {p.name for p in space_for("KPIECE")} >= {"range", "goal_bias", "border_fraction"}
    assert space_for("PRM")[0].integer
    assert trial_label("RRT", 4, {"range": 0.123456, "goal_bias": 0.05}) == "RRT[trial=4,range=0.1235,goal_bias=0.05]"
    with pytest.raises(CampaignError, match="no tunable parameter"):
        space_for("PRMstar")


@pytest.mark.slow
def test_tune_e2_stores_trials_whose_best_beats_the_default(tmp_path):
    from hrieval.campaign import run_campaign
    from hrieval.campaign.tune import tune
    from hrieval.store import open_store

    db = tmp_path / "t.db"
    res = tune("paper_static", planner="RRTConnect", trials=20, runs=3, db_path=db, experiments=["E2"])
    assert len(res.trials) == 20
    with open_store(db, readonly=True) as store:
        labels = {r["planner"] for c in store.campaigns() for r in store.run_rows(c.id)}
    assert len(labels) == 20
    default = run_campaign("paper_static", db_path=db, runs=3, experiments=["E2"], planners=["RRTConnect"])
    with open_store(db, readonly=True) as store:
        t = [r["time_total"] for r in store.run_rows(default.campaign_id)]
    assert res.best[0].values[0] < float(np.median(t))


def test_cli_tune_refuses_bad_input_before_running(tmp_path):
    db = tmp_path / "t.db"
    base = [sys.executable, "-m", "hrieval.cli", "tune", "--db", str(db), "--trials", "1"]
    bad = subprocess.run([*base, "--objective", "speed"], capture_output=True, text=True)
    assert bad.returncode == 2 and "unknown metric 'speed'; available metrics: clearance" in bad.stderr
    none = subprocess.run([*base, "--planner", "PRMstar"], capture_output=True, text=True)
    assert none.returncode == 2 and "no tunable parameter; tunable: border_fraction" in none.stderr
    assert not db.exists()
