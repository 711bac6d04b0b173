"""The loop's one entry for external goals (:meth:`LiveLoop.handle_goal`), its public scene update and halt."""

import numpy as np

from hrieval.live.loop import LoopConfig
from hrieval.live.records import MemorySink
from hrieval.live.session import build_live

GOAL_XYZ = (0.25, 0.0, 0.40)
FACING_XYZW = (0.0, 0.7071068, 0.0, 0.7071068)  # tool0 z towards the person (+x)
CONFIG = LoopConfig(simulated_touch=False, time_limit_s=0.5)


def _loop(**config):
    sink = MemorySink()
    cfg = LoopConfig(**{**CONFIG.__dict__, **config})
    loop, op = build_live("E1", "RRTConnect", input="ground_truth", iterations=5, sink=sink, config=cfg)
    events = []
    loop.on_event = events.append
    return loop, op, sink, events


def test_an_external_goal_is_planned_executed_stored_and_the_state_restored():
    loop, _, sink, events = _loop(wait_for_start=True)
    assert loop.state == "waiting"
    rec = loop.handle_goal(np.array(GOAL_XYZ), np.array(FACING_XYZW), perceive=False, extra={"goal_frame": "world"})
    assert rec.target == "external" and rec.status == "EXACT" and rec.outcome == "completed"
    assert rec.sequence == 0 and loop.sequence == 1 and sink.records == [rec]
    assert rec.goal_rule == "external" and rec.goal_nominal_position is None
    assert rec.scene_updates >= 5  # re-perceived at the frame rate while it moved
    assert np.allclose(loop.driver.state().q, rec.path[-1], atol=1e-6)  # the driver is at the path's end
    plans = [e for e in events if e.kind == "plan"]
    assert len(plans) == 1 and plans[0].data["extra"] == {"goal_frame": "world"}
    assert loop.state == "waiting"  # the task's state is unchanged
    assert loop.stats.scene_updates >= 15  # the warm-up (0.5 s at 30 Hz) and the move


def test_the_rest_of_the_trajectory_is_rechecked_when_the_scene_changes():
    """Issue 10: the person's hand lands on the far end of the path early in the move; the stop must come
    with the frame that shows it, not when the robot is about to reach the blocked sample (a check of only the
    next sample would stop there)."""
    loop, op, sink, events = _loop()
    seen = {}

    def on_event(e):
        events.append(e)
        if e.kind == "execute":
            traj = e.data["trajectory"]
            _, tcp = loop.monitor.centres(traj.q[int(0.9 * (len(traj) - 1))])
            op.intrude(e.time_s + 0.05, tcp, duration_s=0.1)
            seen.update(t0=e.time_s, landed=e.time_s + 0.15)
        if e.kind == "stop":
            seen.update(stop=e.time_s, blocked=e.data["blocked_at_s"])

    loop.on_event = on_event
    rec = loop.handle_goal(np.array(GOAL_XYZ), np.array(FACING_XYZW), perceive=False)
    assert rec.outcome == "stopped" and rec.safety.stops == 1 and rec.safety.collisions == 0
    assert rec.reason.endswith("stopped: the person stepped into it")  # stored, not only emitted
    assert rec.executed_s < rec.trajectory_s
    stop_after_s = seen["stop"] - seen["t0"]
    # The blocked sample lies well ahead of the robot when it stops ...
    assert seen["blocked"] - stop_after_s > 0.1, seen
    # ... and the stop came within two frames of the hand landing there.
    assert seen["stop"] - seen["landed"] <= 2.0 / loop.config.frame_rate_hz + 1e-9, seen
    assert loop.stats.replans == 0 and loop.pending_target is None  # an external goal is not replanned


def test_halt_records_the_move_as_stopped_and_replans_its_target():
    loop, _, sink, events = _loop()
    for _ in range(2000):
        if loop.state == "executing":
            break
        loop.step()
    seq = loop.executing_sequence
    for _ in range(5):
        loop.step()
    q = loop.driver.state().q.copy()
    rec = loop.halt("joint states are stale")
    assert rec.sequence == seq and rec.outcome == "stopped" and rec.safety.stops == 1
    assert rec.reason.endswith("halted: joint states are stale")
    assert loop.state == "idle" and loop.trajectory is None
    assert np.array_equal(loop.driver.state().q, q)  # held where it was
    stops = [e for e in events if e.kind == "stop"]
    assert stops[-1].data["reason"] == "joint states are stale" and stops[-1].data["hold"] is True
    assert loop.halt("again") is None  # nothing executes
    for _ in range(2000):  # the replan is made (and executed) within a few seconds of scene time
        if len(sink.records) >= 2:
            break
        loop.step()
    assert sink.records[1].replan_of == seq
