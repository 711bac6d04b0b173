"""Algorithm 1 in scene time: mode 2 order, stepping into the trajectory, planner failures, determinism."""

from dataclasses import replace

import numpy as np
import pytest

from hrieval.live.loop import LoopConfig
from hrieval.live.records import MemorySink
from hrieval.live.session import build_live, run_live
from hrieval.planning.result import PlanResult, PlanStatus, PlanTimes


def _run(iterations, *, on_event=None, config=None, seed=0, patch=None):
    sink = MemorySink()
    loop, op = build_live("E1", "RRTConnect", input="ground_truth", iterations=iterations, seed=seed, sink=sink,
                          config=config)  # fmt: skip
    if on_event is not None:
        loop.on_event = lambda e: on_event(loop, op, e)
    if patch is not None:
        patch(loop)
    loop.run()
    return loop, op, sink


def test_mode_2_moves_left_right_left_right_after_the_first_reach():
    events = []
    loop, _, sink = _run(6, on_event=lambda _loop, _op, e: events.append(e))
    modes = [(e.time_s, e.data["mode"]) for e in events if e.kind == "mode"]
    assert modes and modes[0][1] == 2  # entered when the person first reached the target
    recs = sink.records
    first_reach = modes[0][0]
    assert all(r.mode == 1 for r in recs if r.scene_time_s < first_reach)
    mode2 = [r.target for r in recs if r.mode == 2 and r.outcome == "completed"]
    assert mode2[:4] == ["left", "right", "left", "right"]
    assert loop.stats.mode2_targets[:4] == ["left", "right", "left", "right"]
    # Each mode-2 move started after the exercise at the previous target was reported done.
    done_times = [e.time_s for e in events if e.kind == "exercise_done"]
    starts = [r.scene_time_s for r in recs if r.mode == 2]
    for k, t in enumerate(starts[:4]):
        assert sum(d <= t for d in done_times) >= k + 1


def test_person_stepping_into_the_trajectory_stops_and_replans_without_contact():
    injected = {}

    def on_event(loop, op, e):
        if e.kind == "execute" and not injected:
            traj = loop.trajectory
            k = int(0.9 * (len(traj) - 1))
            _, tcp = loop.monitor.centres(traj.q[k])
            op.intrude(e.time_s + 0.05, tcp, duration_s=0.4)  # the hand goes where the phone will pass
            injected.update(seq=e.data["sequence"], t=e.time_s)
        if e.kind == "stop":
            injected["stop"] = e.time_s
        if e.kind == "plan" and "stop" in injected and e.time_s > injected["stop"] + 0.5:
            op.release(e.time_s)  # the person withdraws; the replan can then go through

    loop, op, sink = _run(6, on_event=on_event)
    recs = {r.sequence: r for r in sink.records}
    stopped = recs[injected["seq"]]
    assert stopped.outcome == "stopped" and stopped.safety.stops == 1
    assert stopped.executed_s < 0.9 * stopped.trajectory_s  # stopped before the point the hand went to
    replans = [r for r in sink.records if r.replan_of == injected["seq"]]
    assert replans and replans[-1].outcome == "completed", [(r.status, r.outcome, r.reason) for r in replans]
    assert replans[-1].safety.replans == 1
    assert loop.stats.stops >= 1 and loop.stats.replans >= 1
    executed = [r for r in sink.records if r.safety is not None]
    assert all(r.safety.collisions == 0 for r in executed)
    assert min(r.safety.min_separation_true_m for r in executed) > 0.0


def test_a_planner_failure_is_recorded_and_the_loop_continues():
    def patch(loop):
        real = loop.context.plan
        calls = {"n": 0}

        def plan(query, config, **kw):
            calls["n"] += 1
            if calls["n"] == 2:
                return PlanResult(
                    planner="RRTConnect", status=PlanStatus.TIMEOUT, reason="injected failure", times=PlanTimes(0.1),
                    path=np.zeros((0, 6)), raw_path=np.zeros((0, 6)), metrics=None, tcp_path=np.zeros((0, 3)),
                )  # fmt: skip
            return real(query, config, **kw)

        loop.context.plan = plan

    loop, _, sink = _run(5, patch=patch)
    recs = sink.records
    assert len(recs) == 5
    failed = recs[1]
    assert failed.status == "TIMEOUT" and failed.outcome == "not_executed" and "injected" in failed.reason
    assert ("solved", 0.0) in failed.metric_rows()
    assert any(r.outcome == "completed" for r in recs[2:])
    assert loop.stats.plan_failures >= 1
    del loop.context.plan  # back to the class's method for the other tests (the context is cached)


def test_invalid_goal_is_recorded_and_the_loop_continues():
    # A workspace sphere far larger than the UR3's reach: every reach point is unreachable.
    from hrieval.live.reach import Workspace

    cfg = replace(LoopConfig(), workspace=Workspace(radius_m=0.9), max_scene_time_s=5.0)
    loop, _, sink = _run(3, config=cfg)
    assert len(sink.records) == 3
    assert all(r.status == "INVALID_GOAL" and r.outcome == "not_executed" for r in sink.records)


def test_same_seed_same_plans_and_metrics():
    def strip(rec):
        return (rec.sequence, rec.mode, rec.target, rec.status, rec.outcome, rec.scene_time_s,
                {k: round(v, 9) for k, v in rec.metrics.items()}, rec.trajectory_s)  # fmt: skip

    a = _run(6, seed=3)[2].records
    b = _run(6, seed=3)[2].records
    assert [strip(r) for r in a] == [strip(r) for r in b]
    for ra, rb in zip(a, b, strict=True):
        if ra.path is not None:
            np.testing.assert_array_equal(ra.path, rb.path)
        if ra.safety and ra.safety.figures:
            assert ra.safety.figures == rb.safety.figures


def test_run_live_stores_long_format_metrics(tmp_path):
    from hrieval.live.records import read_metrics

    db = tmp_path / "live.db"
    summary = run_live("E1", "RRTConnect", input="ground_truth", iterations=2, db_path=str(db))
    assert summary.plans == 2 and summary.collisions == 0
    rows = read_metrics(db, [summary.run_id])
    names = {r[3] for r in rows}
    assert {"time_T", "length", "smoothness", "clearance", "metrics_time", "min_separation"} <= names
    assert {r[1] for r in rows} == {0, 1}
    assert summary.scene_update_hz > 0 and summary.frames_received >= summary.frames_dropped


def _by_target(records):
    out = {}
    for r in records:
        solved, plans = out.get(r.target, (0, 0))
        out[r.target] = (solved + (r.status == "EXACT"), plans + 1)
    return out


@pytest.mark.parametrize(
    "experiment",
    [pytest.param("E1", marks=pytest.mark.slow), pytest.param("E2", marks=pytest.mark.slow), "E3"],  # ~13 s each
)
def test_track_left_and_right_are_mostly_solved_in_every_experiment(experiment):
    """Ground-truth input, RRTConnect: the reach point of Eqs. 6-7 (E1) or, where the extended arms block it
    (E2 right, E3), the nearest acceptable point on the workspace sphere is planned to and reached."""
    sink = MemorySink()
    loop, _ = build_live(experiment, "RRTConnect", input="ground_truth", iterations=12, sink=sink)
    loop.run()
    recs = sink.records
    by = _by_target(recs)
    assert set(by) == {"track", "left", "right"}, by
    for target, (solved, plans) in by.items():
        assert solved >= 1 and solved / plans >= 0.6, (target, by)
    assert sum(s for s, _ in by.values()) >= 10, by  # of 12 (a 1 s wall-time limit can time out under load)
    assert sum(r.outcome == "completed" for r in recs) >= 8
    moved = [r for r in recs if r.goal_rule == "nearest_valid"]
    if experiment == "E1":
        # E1's reach points are reachable (Eqs. 6-7 as printed) but for the 0.30 m move to the right, which has
        # no IK solution near the ready pose (tests/test_live_reach.py)
        assert all(r.target == "right" for r in moved)
    else:
        assert moved
    for r in recs:  # the record says where the target came from and how far it moved
        assert r.goal_nominal_position is not None
        g, n = np.array(r.goal_position), np.array(r.goal_nominal_position)
        ang = np.degrees(np.arccos(np.clip(g @ n / (np.linalg.norm(g) * np.linalg.norm(n)), -1, 1)))
        assert abs(ang - r.goal_offset_deg) < 1e-6
        assert (r.goal_offset_deg > 0) == (r.goal_rule == "nearest_valid")
        assert ("goal_offset_deg", r.goal_offset_deg) in r.metric_rows()
    if experiment == "E3":
        # The head's reach point is between the forearms: the first plan already goes elsewhere.
        assert recs[0].goal_rule == "nearest_valid" and recs[0].status == "EXACT"


def test_a_late_intrusion_is_reported_as_contact():
    """The hand lands on the phone's path faster than the robot can stop: the loop stops, the ground truth
    overlaps, and the record and the run summary say so (count of plans with contact, deepest overlap)."""
    from hrieval.live.session import summarize

    injected = {}

    def on_event(loop, op, e):
        if e.kind == "execute" and not injected and e.data["sequence"] >= 1:
            traj = loop.trajectory
            k = min(len(traj) - 1, int(round(0.25 / traj.period_s)))  # where the robot is 0.25 s from now
            _, tcp = loop.monitor.centres(traj.q[k])
            op.intrude(e.time_s + 0.15, tcp, duration_s=0.1)
            injected.update(seq=e.data["sequence"])
        if e.kind == "plan" and injected and e.data["record"].sequence == injected["seq"]:
            op.release(e.time_s + 1.0)

    loop, op, sink = _run(3, on_event=on_event)
    rec = next(r for r in sink.records if r.sequence == injected["seq"])
    s = rec.safety
    assert s.contact and s.collisions > 0 and s.penetration_max_m > 0.005
    assert np.isclose(s.penetration_max_m, -s.min_separation_true_m)
    rows = dict(rec.metric_rows())
    assert rows["contact"] == 1.0 and np.isclose(rows["penetration_max"], s.penetration_max_m)
    summary = summarize(loop, wall_time_s=0.0)
    assert summary.contact_plans >= 1 and summary.penetration_max_m >= s.penetration_max_m
    clean = [r for r in sink.records if r.safety is not None and r.sequence != injected["seq"]]
    assert all(not r.safety.contact and r.safety.penetration_max_m == 0.0 for r in clean if r.safety.collisions == 0)
