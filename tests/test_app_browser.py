"""The phone app and the dashboard in a real browser: Debian's chromium, driven by playwright-core.

A fake robot (a stand-in for the live loop, in this test only) answers each touch of the green circle
with a plan's metrics on ``/hrieval/plan_metrics`` and a loop state, and publishes a scene, joint states
and the scene rate. ``tests/node/app_browser.mjs`` opens the dashboard, then ``/app`` on a 412x915 touch
screen, connects, opens "Touch the circle", taps it and reads what both pages show; then it does the
"Touch and hold" and "Swipe" exercises.

Needs ``/usr/bin/chromium`` (``apt-get install chromium``) and ``npm ci --prefix tests/node``; skipped
otherwise. Screenshots go to a temporary folder, or to ``$HRIEVAL_SCREENSHOTS`` when set (the committed
ones in docs/screenshots/ come from ``HRIEVAL_SCREENSHOTS=docs/screenshots pytest tests/test_app_browser.py``).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from hrieval.server import protocol
from hrieval.server.app import serve

NODE_DIR = Path(__file__).parent / "node"
CHROMIUM = os.environ.get("HRIEVAL_CHROMIUM", "/usr/bin/chromium")
METRICS = "/hrieval/plan_metrics"
LOOP = "/hrieval/loop_state"

# The plan the fake robot reports for the touch (what both pages must show).
TOUCH_PLAN = {
    "planner": "RRTConnect",
    "experiment": "E1",
    "mode": "reaching",
    "status": "EXACT",
    "planning_time_s": 0.021,
    "times_s": {"plan": 0.012, "interpolate": 0.002, "simplify": 0.005, "process": 0.002},
    "length": 1.234,
    "tcp_length_m": 0.312,
    "smoothness": 0.0421,
    "clearance_mean_m": 0.142,
    "clearance_min_m": 0.084,
    "min_separation_m": 0.231,
    "tpix": 0.91,
}


def _skip_reason() -> str | None:
    if not Path(CHROMIUM).exists():
        return f"no chromium at {CHROMIUM} (apt-get install chromium)"
    if shutil.which("node") is None:
        return "node is not installed"
    if not (NODE_DIR / "node_modules" / "playwright-core").is_dir():
        return "playwright-core is not installed (npm ci --prefix tests/node)"
    return None


pytestmark = pytest.mark.skipif(_skip_reason() is not None, reason=_skip_reason() or "")


def _scene() -> tuple[dict, list[str], list[float]]:
    """A scene message (the UR3 at home, the E1 person, its surface cells), joint names, home q."""
    from hrieval.robot.kinematics import Kinematics
    from hrieval.robot.model import load_robot
    from hrieval.scene.experiments import home
    from hrieval.scene.person import person_shapes
    from hrieval.scene.world import Table

    model = load_robot("ur3")
    links = ["base_link", "shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link", "wrist_2_link"]
    links += ["wrist_3_link", "tool0"]
    poses = Kinematics(model).poses(home()[None, :], links)[0]
    shapes = person_shapes("E1")
    capsules = []
    for s in shapes:
        a = getattr(s, "a", getattr(s, "center", None))
        b = getattr(s, "b", a)
        capsules.append({"name": s.name, "a": np.round(a, 3).tolist(), "b": np.round(b, 3).tolist(), "r": s.radius})
    # occupied cells: the 5 cm voxels of the person's surface facing the camera
    voxel = 0.05
    axes = [np.arange(lo, hi, voxel) + voxel / 2 for lo, hi in ((0.2, 1.4), (-0.6, 0.6), (-0.8, 0.7))]
    centres = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    sd = np.min([s.signed_distance(centres) for s in shapes], axis=0)
    surface = centres[(sd < 0.0) & (sd > -voxel)]
    table = Table()
    return (
        {
            "frame": "world",
            "robot_points": np.round(poses[:, :3, 3], 3).tolist(),
            "person_capsules": capsules,
            "occupied": np.round(surface, 3).tolist(),
            "voxel_m": voxel,
            "table": {"x": list(table.x_range), "y": list(table.y_range), "z_top": 0.0, "thickness": table.thickness},
            "goal": [0.42, 0.0, 0.33],
        },
        list(model.joint_names),
        home().tolist(),
    )


class FakeRobot:
    """Test-only stand-in for the live loop: a touch on the circle -> one plan's metrics + loop state."""

    def __init__(self, bridge) -> None:
        self.bridge = bridge
        self.circles: list[dict] = []
        self.tracking: list[dict] = []
        self.iteration = 0
        bridge.subscribe("/huro_app_circle", self._on_circle, type="std_msgs/Bool")
        bridge.subscribe("/hu_app_user_tracking", self.tracking.append, type="std_msgs/Bool")

    def publish_world(self) -> None:
        scene, names, q = _scene()
        self.bridge.publish("/hrieval/scene", {"data": json.dumps(scene)}, type="std_msgs/String", latch=True)
        joints = {"header": {"seq": 1, "stamp": protocol.ros_time(), "frame_id": ""}, "name": names}
        joints |= {"position": q, "velocity": [0.0] * len(q), "effort": []}
        self.bridge.publish("/joint_states", joints, type="sensor_msgs/JointState", latch=True)
        self.bridge.publish("/hrieval/scene_rate", {"data": 1.96}, type="std_msgs/Float32", latch=True)

    def publish_history(self) -> None:
        """Four earlier iterations of two planners, in mode 1 (tracking), so the TPIx chart has lines."""
        for it in range(1, 5):
            self.iteration = it
            for planner, tpix, t, length in (
                ("RRTConnect", 0.86 + 0.01 * it, 0.018 + 0.002 * it, 1.31 - 0.03 * it),
                ("PRM", 0.80 - 0.02 * it, 1.1 + 0.05 * it, 1.02 + 0.01 * it),
            ):
                plan = TOUCH_PLAN | {"planner": planner, "mode": "tracking", "tpix": round(tpix, 3)}
                plan |= {"planning_time_s": t, "length": length, "tcp_length_m": 0.25 * length}
                self._plan(plan)

    def _plan(self, plan: dict) -> None:
        plan = plan | {"version": 1, "iteration": self.iteration, "stamp": protocol.ros_time()}
        self.bridge.publish(METRICS, {"data": json.dumps(plan)}, type="std_msgs/String", latch=True)

    def _state(self, status: str) -> None:
        state = {"mode": "reaching", "iteration": self.iteration, "planner": "RRTConnect", "experiment": "E1"}
        self.bridge.publish(LOOP, {"data": json.dumps(state | {"status": status})}, type="std_msgs/String", latch=True)

    def _on_circle(self, msg: dict) -> None:
        self.circles.append(msg)
        if msg.get("data") is not True:
            return
        self.iteration += 1
        self._state("planning")
        self._plan(TOUCH_PLAN)
        self._state("executing")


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


def _run_robot(robot: FakeRobot, stop: threading.Event) -> None:
    """Once the dashboard (opened first) subscribes: the history, then the scene rate every 0.25 s."""
    deadline = time.monotonic() + 120
    while not stop.is_set() and robot.bridge.subscriber_count(METRICS) < 1:
        if time.monotonic() > deadline:
            return
        time.sleep(0.05)
    robot.publish_history()
    robot._state("waiting for the app")
    k = 0
    while not stop.wait(0.25):
        hz = 1.96 + 0.08 * np.sin(k / 3.0)  # about the paper's depth-map rate
        robot.bridge.publish("/hrieval/scene_rate", {"data": round(hz, 3)}, type="std_msgs/Float32")
        k += 1


def test_app_touch_reaches_the_robot_and_the_dashboard(tmp_path):
    out = Path(os.environ.get("HRIEVAL_SCREENSHOTS") or tmp_path / "screenshots")
    with serve(host="127.0.0.1", port=0, report_dir=_report_dir(tmp_path), db_path=tmp_path / "none.db") as bridge:
        robot = FakeRobot(bridge)
        robot.publish_world()
        stop = threading.Event()
        history = threading.Thread(target=_run_robot, args=(robot, stop), daemon=True)
        history.start()
        try:
            proc = subprocess.run(
                ["node", str(NODE_DIR / "app_browser.mjs"), f"http://127.0.0.1:{bridge.port}", str(out)],
                capture_output=True,
                text=True,
                timeout=180,
                env=os.environ | {"HRIEVAL_CHROMIUM": CHROMIUM},
            )
        finally:
            stop.set()
            history.join(5)
        assert proc.returncode == 0, f"{proc.stderr[-3000:]}\n{proc.stdout[-3000:]}"
        seen = json.loads(proc.stdout.strip().splitlines()[-1])
        assert robot.circles == [{"data": True}] * 4  # the touch, the hold, two swipes
        assert robot.tracking == [{"data": True}]

    app, dash = seen["app"], seen["dashboard"]
    assert seen["problems"] == []
    # the app: connect screen defaults to its own host, three exercises, a large circle
    assert app["path_after_load"] == "/app/"
    assert app["default_server"] == f"127.0.0.1:{bridge.port}"
    assert app["exercises"] == ["Touch the circle", "Touch and hold", "Swipe left and right"]
    assert app["target_css_px"] >= 150
    assert app["tracking_pressed"] == "true"
    # the robot's move reported for the touch
    assert app["reps"] == "1"
    assert app["m-iteration"] == "#5"
    assert app["m-planner"] == "RRTConnect"
    assert app["m-status"] == "Solved"
    assert app["m-time"] == "21 ms"
    assert app["m-length"] == "31.2 cm"
    assert app["m-clearance"] == "8.4 cm"
    assert app["m-separation"] == "23.1 cm"
    assert app["m-smoothness"] == "0.042"
    assert "Mode 2 · reaching" in app["loop-line"] and "iteration 5" in app["loop-line"]
    assert "robot has moved" in app["feedback"]
    assert "since you connected" in app["progress-summary"]
    # installable PWA, progress kept on the phone
    sw = app["service_worker"]
    assert sw["active"] and sw["scope"].endswith("/app/") and sw["cached"] >= 10
    assert sw["icons"] == [200, 200, 200]
    assert app["count_after_reload"].startswith("1 repetition in 1 session")
    # the dashboard: the history, then the touch's plan on top
    assert dash["history_rows"] == 8
    assert dash["rows"] == 9
    row = dash["first_row"]
    assert row[:5] == ["5", "reaching", "RRTConnect", "exact", "21 ms"]
    assert row[5:] == ["1.234", "31.2 cm", "0.042", "14.2 cm", "8.4 cm", "23.1 cm", "0.91"]
    assert dash["s-mode"] == "Mode 2 · reaching" and dash["s-iteration"] == "5"
    assert dash["s-planner"] == "RRTConnect" and dash["s-experiment"] == "E1"
    assert dash["s-status"] == "executing"
    assert dash["s-rate"].endswith(" Hz")
    assert dash["tpix_series"] == 2
    assert dash["joints"] == 6
    assert "occupied cells" in dash["scene-info"] and "8 robot points" in dash["scene-info"]
    assert sorted(dash["campaigns"]) == ["E1 static evaluation", "E2 static evaluation"]
    assert "/reports/E2/report/index.html" in dash["report_links"]
    assert dash["phone_overflow_px"] <= 0
    # the other exercises: a short hold and a swipe the wrong way do not count
    assert app["hold_short"] == 0 and "longer" in app["hold_short_feedback"]
    assert app["hold_reps"] == 1
    assert app["swipe_label"] == "← Swipe left" and app["swipe_wrong"] == 0
    assert app["swipe_label_after"] == "Swipe right →" and app["swipe_reps"] == 2
    for name in ("app.png", "app-list.png", "dashboard.png"):
        assert (out / name).stat().st_size > 10_000
