"""The phone app and the dashboard in a real browser (Debian's chromium, driven by playwright-core), with the
real live loop behind the server.

``serve()`` runs with :func:`~hrieval.live.topics.attach_to_bridge` (E1, RRTConnect, the ground-truth
scene, the simulated clock paced to the wall clock, so the simulated person's script starts when the app
starts tracking). ``tests/node/app_browser.mjs`` opens the dashboard, then ``/app`` on a 412x915 touch
screen, connects, opens "Touch the circle" and starts tracking. The loop tracks the person (mode 1) until
the person's hand reaches the phone (mode 2); the script then taps the circle, which reports the exercise
done, and the robot moves the phone to the next target. Both pages must show that move's plan with the
metrics the loop published; then it does the "Touch and hold" and "Swipe" exercises.

Needs ``/usr/bin/chromium`` (``apt-get install chromium``) and ``npm ci --prefix tests/node``; skipped
otherwise. Screenshots go to a temporary folder, or to ``$HRIEVAL_SCREENSHOTS`` when set (the committed
``app.png`` and ``dashboard.png`` in docs/screenshots/ come from such a run).
"""

from __future__ import annotations

import json
import os
import subprocess
import threading
from pathlib import Path

import pytest

from _node_util import CHROMIUM, NODE_DIR, chromium_skip_reason
from hrieval.live.loop import LoopConfig
from hrieval.live.topics import attach_to_bridge
from hrieval.server.app import serve

METRICS = "/hrieval/plan_metrics"
LOOP = "/hrieval/loop_state"


pytestmark = pytest.mark.skipif(chromium_skip_reason() is not None, reason=chromium_skip_reason() or "")


# The pages' number formats (static/js/metrics.js), to compare what they show with what the loop sent.
def fmt_time(s: float) -> str:
    if abs(s) < 1:
        return f"{s * 1000:.{1 if s < 0.01 else 0}f} ms"
    return f"{s:.2f} s"


def fmt_metres(m: float | None) -> str:
    if m is None:
        return "–"
    return f"{m * 100:.1f} cm" if abs(m) < 1 else f"{m:.2f} m"


def fmt_number(x: float | None, digits: int) -> str:
    return "–" if x is None else f"{x:.{digits}f}"


def _report_dir(root: Path) -> Path:
    """Two stored reports: ``E1-static/index.html`` and ``E2/report/index.html`` with a figure and a table."""
    from PIL import Image, ImageDraw

    reports = root / "report"
    for rel, title in (("E1-static", "E1 static evaluation"), ("E2/report", "E2 static evaluation")):
        d = reports / rel
        (d / "figures").mkdir(parents=True)
        (d / "index.html").write_text(f"<!doctype html><title>{title}</title><h1>{title}</h1>", encoding="utf-8")
        (d / "table1.csv").write_text("planner,T_s,tpix\nPRM,10.1,0.94\nRRT,0.02,0.91\n", encoding="utf-8")
        img = Image.new("RGB", (240, 160), "white")
        draw = ImageDraw.Draw(img)
        for k, h in enumerate((120, 95, 60, 30)):
            draw.rectangle((20 + 55 * k, 150 - h, 60 + 55 * k, 150), fill=(10, 106, 102))
        img.save(d / "figures" / "clearance.png")
    return reports


def test_app_touch_reaches_the_real_loop_and_the_dashboard(tmp_path):
    out = Path(os.environ.get("HRIEVAL_SCREENSHOTS") or tmp_path / "screenshots")
    db = tmp_path / "live.db"
    stop = threading.Event()
    errors: list[BaseException] = []
    plans: list[dict] = []
    circles: list[dict] = []
    tracking: list[dict] = []
    with serve(host="127.0.0.1", port=0, report_dir=_report_dir(tmp_path), db_path=db) as bridge:
        bridge.subscribe(METRICS, lambda m: plans.append(json.loads(m["data"])), type="std_msgs/String")
        bridge.subscribe("/huro_app_circle", circles.append, type="std_msgs/Bool")
        bridge.subscribe("/hu_app_user_tracking", tracking.append, type="std_msgs/Bool")
        first_state = threading.Event()
        bridge.subscribe(LOOP, lambda m: first_state.set(), type="std_msgs/String")

        def run() -> None:
            try:
                attach_to_bridge(
                    bridge, experiment="E1", planner="RRTConnect", input="ground_truth", db_path=str(db), stop=stop,
                    realtime=False, config=LoopConfig(simulated_touch=False, time_limit_s=0.5),
                )  # fmt: skip
            except BaseException as exc:  # reported below
                errors.append(exc)

        live = threading.Thread(target=run, name="test-live", daemon=True)
        live.start()
        try:
            assert first_state.wait(60), errors
            proc = subprocess.run(
                ["node", str(NODE_DIR / "app_browser.mjs"), f"http://127.0.0.1:{bridge.port}", str(out)],
                capture_output=True,
                text=True,
                timeout=180,
                env=os.environ | {"HRIEVAL_CHROMIUM": CHROMIUM},
            )
        finally:
            stop.set()
            live.join(30)
        assert not live.is_alive() and not errors, errors
        assert proc.returncode == 0, f"{proc.stderr[-3000:]}\n{proc.stdout[-3000:]}"
        seen = json.loads(proc.stdout.strip().splitlines()[-1])
        assert circles == [{"data": True}] * 4  # the touch, the hold, two swipes
        assert tracking == [{"data": True}]

    app, dash = seen["app"], seen["dashboard"]
    assert seen["problems"] == []
    # the app: connect screen defaults to its own host, three exercises, a large circle
    assert app["path_after_load"] == "/app/"
    assert app["default_server"] == f"127.0.0.1:{bridge.port}"
    assert app["exercises"] == ["Touch the circle", "Touch and hold", "Swipe left and right"]
    assert app["target_css_px"] >= 150
    assert app["tracking_pressed"] == "true"
    # tracking: the loop's own mode-1 moves, then mode 2 once the person reached the phone
    assert "Mode 2 · reaching" in app["loop_before_tap"] and "RRTConnect" in app["loop_before_tap"]
    assert "waiting for the exercise" in app["loop_before_tap"]
    assert any(p["mode"] == "tracking" and p["target"] == "track" and p["status"] == "EXACT" for p in plans)
    # the robot's move for the touch: the next reaching target, as the loop published it
    shown = int(app["m-iteration"].lstrip("#"))
    assert app["m-iteration"] != app["plan_before_tap"]
    plan = next(p for p in plans if p["iteration"] == shown)
    assert plan["mode"] == "reaching" and plan["target"] == "left", plan
    assert plan["status"] == "EXACT" and plan["outcome"] == "completed" and plan["length"] > 0
    assert app["reps"] == "1"
    assert app["m-planner"] == "RRTConnect"
    assert app["m-status"] == "Solved"
    assert app["m-time"] == fmt_time(plan["planning_time_s"])
    assert app["m-length"] == fmt_metres(plan["tcp_length_m"])
    assert app["m-clearance"] == fmt_metres(plan["clearance_min_m"])
    assert app["m-separation"] == fmt_metres(plan["min_separation_m"])
    assert app["m-smoothness"] == fmt_number(plan["smoothness"], 3)
    assert f"iteration {shown}" in app["loop-line"] and "E1" in app["loop-line"]
    assert "robot has moved" in app["feedback"]
    assert "since you connected" in app["progress-summary"]
    # installable PWA, progress kept on the phone
    sw = app["service_worker"]
    assert sw["active"] and sw["scope"].endswith("/app/") and sw["cached"] >= 10
    assert sw["icons"] == [200, 200, 200]
    assert app["count_after_reload"].startswith("1 repetition in 1 session")
    # the dashboard: the loop's plans, that move's on top, the loop state, the scene and joints
    assert dash["status_before"] == "waiting for the app" and dash["history_rows"] == 0
    assert dash["rows"] == len([p for p in plans if p["iteration"] <= shown])
    row = dash["first_row"]
    assert row[:5] == [str(shown), "reaching", "RRTConnect", "exact", fmt_time(plan["planning_time_s"])]
    assert row[5:11] == [
        fmt_number(plan["length"], 3),
        fmt_metres(plan["tcp_length_m"]),
        fmt_number(plan["smoothness"], 3),
        fmt_metres(plan["clearance_mean_m"]),
        fmt_metres(plan["clearance_min_m"]),
        fmt_metres(plan["min_separation_m"]),
    ]
    assert row[11] == "–"  # TPIx needs the other planners
    assert dash["s-mode"] == "Mode 2 · reaching" and dash["s-iteration"] == str(shown)
    assert dash["s-planner"] == "RRTConnect" and dash["s-experiment"] == "E1"
    assert dash["s-status"].startswith("waiting for the exercise")
    assert dash["s-rate"].endswith(" Hz")
    assert dash["joints"] == 6
    assert "occupied cells" in dash["scene-info"] and "8 robot points" in dash["scene-info"]
    static = [c for c in dash["campaigns"] if not c.startswith("live-")]
    assert sorted(static) == ["E1 static evaluation", "E2 static evaluation"]
    live = [c for c in dash["campaigns"] if c.startswith("live-E1-RRTConnect-")]  # this session, in the store
    assert len(live) == 1 and len(dash["campaigns"]) == 3
    assert "/reports/E2/report/index.html" in dash["report_links"]
    assert dash["phone_overflow_px"] <= 0
    # the other exercises: a short hold and a swipe the wrong way do not count
    assert app["hold_short"] == 0 and "longer" in app["hold_short_feedback"]
    assert app["hold_reps"] == 1
    assert app["swipe_label"] == "← Swipe left" and app["swipe_wrong"] == 0
    assert app["swipe_label_after"] == "Swipe right →" and app["swipe_reps"] == 2
    for name in ("app.png", "app-list.png", "dashboard.png"):
        assert (out / name).stat().st_size > 10_000
    # the person's side, stored from the app's topics beside the plans (docs/topics.md, "App sessions"): one
    # session (tracking started once), the phone's anonymous id, each exercise's repetitions
    from hrieval.store.app import read_app_sessions

    (session,) = read_app_sessions(db)
    assert session.participant.startswith("phone-") and session.ended_at is not None
    assert session.counts() == {"touch": 1, "hold": 1, "swipe": 2}
