"""``hrieval ros`` through a real roscore: frame → JointTrajectory at the driver, and intrusion → stop command.

The cell of the tests (``tests/_ros_cell.py``: a 125 Hz driver node following JointTrajectory, the synthetic
Azure Kinect at ``--fps`` / ``--mode``, body-tracking markers) and ``hrieval ros`` as its own process, on a
private roscore. The moves go back and forth between two goals (:data:`GOALS`).

1. frame → trajectory: a goal on ``huro_move_robot_metric`` is sent right after frame k is published; the
   node updates its scene with the newest frame and plans. Measured: frame k published → the goal's own
   JointTrajectory (ending at the goal) received by the driver node (includes perception, planning, metrics,
   time parameterisation, validation and two ROS hops; if the node used frame k+1 the figure is an
   overestimate). A trial without that command within 10 s counts as missing (``n`` says how many made it).
2. intrusion → stop: while a move towards the person executes, the person's hand appears (from one frame to
   the next) on the rest of its path, at a point of it the hand reaches (``Cell.reachable_point``). Measured:
   the first frame showing it published → the stop along the path received.

Beside them: the node's own account of each goal (``node_latency_ms`` of its plan metrics: queued, the
newest frame perceived, planned, published, and the worker thread's CPU time; printed when the node
publishes it), and the in-process figure of ``hrieval live`` (``LiveSummary.frame_to_plan_ms_p50``: frame
taken → evaluated, validated plan, no ROS). Run: python benchmarks/bench_ros.py [--trials 12] [--fps 30] [-v]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

GOALS = ((0.25, 0.0, 0.40), (0.30, 0.15, 0.30))
"""The moves of the trials, one after the other; the second ends within the person's reach (intrusions)."""
FACING_XYZW = (0.0, 0.7071068, 0.0, 0.7071068)


def wait_until(cond, timeout_s: float):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        v = cond()
        if v:
            return v
        time.sleep(0.002)
    return None


def pct(xs: list[float]) -> str:
    if not xs:
        return "n/a"
    a = np.asarray(xs) * 1e3
    return f"p50 {np.percentile(a, 50):6.1f} ms  p95 {np.percentile(a, 95):6.1f} ms  (n={len(a)})"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--trials", type=int, default=12)
    ap.add_argument("--fps", type=float, default=30.0)
    ap.add_argument("--mode", default="NFOV_UNBINNED")
    ap.add_argument("--no-in-process", action="store_true")
    ap.add_argument("--verbose", "-v", action="store_true", help="print every trial")
    args = ap.parse_args()

    with open("/proc/loadavg") as f:
        load0 = " ".join(f.read().split()[:3])
    from hrieval.ros import import_rospy

    import_rospy()  # Debian's ROS 1 packages on sys.path
    from geometry_msgs.msg import PoseStamped

    from _ros_cell import Cell, Roscore

    tmp = Path(tempfile.mkdtemp(prefix="bench_ros_"))
    with Roscore(tmp / "home") as core:
        for k in ("ROS_MASTER_URI", "ROS_IP", "ROS_HOME", "ROS_LOG_DIR"):
            os.environ[k] = core.env[k]
        cell = Cell(fps=args.fps, mode=args.mode)
        # The person holds still (no reaching in the way of the measurement): the loop's own task waits.
        with open(tmp / "node.log", "w") as out:
            node = subprocess.Popen(
                [sys.executable, "-m", "hrieval.cli", "ros", "--db", str(tmp / "ros.db"), "--wait-for-app",
                 "--time-limit", "0.5"],
                env=dict(os.environ), stdout=out, stderr=subprocess.STDOUT,
            )  # fmt: skip
        rospy = cell.rospy
        pub = rospy.Publisher("huro_move_robot_metric", PoseStamped, queue_size=5)
        frame_to_cmd: list[float] = []
        intrusion_to_stop: list[float] = []
        try:
            from std_msgs.msg import String

            ready: list[str] = []
            node_ms: list[dict] = []  # the node's own account of each goal (this branch's node publishes it)
            rospy.Subscriber("/hrieval/loop_state", String, lambda m: ready.append(m.data))
            rospy.Subscriber(
                "/hrieval/plan_metrics",
                String,
                lambda m: node_ms.append(json.loads(m.data).get("node_latency_ms") or {}),
            )
            if not wait_until(lambda: any("waiting for the app" in s for s in ready), 180):
                raise SystemExit("the node did not come up: " + (tmp / "node.log").read_text()[-2000:])
            for trial in range(args.trials):
                wait_until(lambda: not cell.moving(), 10)
                time.sleep(0.3)
                tcp = cell.phone_position()
                goal = max(GOALS, key=lambda g: float(np.linalg.norm(np.asarray(g) - tcp)))
                n_frames, n_cmds = len(cell.frames), len(cell.commands)
                wait_until(lambda n=n_frames: len(cell.frames) > n, 2)
                t_frame = cell.frames[-1][0]
                msg = PoseStamped()
                msg.header.frame_id = "base_link"
                msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = goal
                o = msg.pose.orientation
                o.x, o.y, o.z, o.w = FACING_XYZW
                pub.publish(msg)

                def goal_move(n=n_cmds, goal=goal):  # the goal's JointTrajectory (not a hold of a stop rule)
                    for c in list(cell.commands)[n:]:
                        end = cell.tcp(np.array(c[1].points[-1].positions))
                        if len(c[1].points) > 5 and np.linalg.norm(end - np.asarray(goal)) < 0.01:
                            return c
                    return None

                got = wait_until(goal_move, 10)
                if not got:
                    if args.verbose:
                        print(f"trial {trial}: no command within 10 s", flush=True)
                    continue
                frame_to_cmd.append(got[0] - t_frame)
                if args.verbose:
                    print(f"trial {trial}: frame -> trajectory {(got[0] - t_frame) * 1e3:.1f} ms", flush=True)
                if goal == GOALS[1]:  # every other move, the one towards the person: the hand steps into it
                    q = np.array([p.positions for p in got[1].points])
                    into = cell.reachable_point(q) if len(q) >= 60 else None  # a move of 0.5 s at least
                    if into is None:  # the hand cannot reach the rest of this move
                        if args.verbose:
                            print(f"trial {trial}: no intrusion (the path is out of the hand's reach)", flush=True)
                        continue
                    t_in = cell.scene_time()
                    cell.operator.intrude(t_in, into[1], duration_s=0.001)
                    fr = wait_until(lambda t=t_in: next((f for f in list(cell.frames) if f[1] >= t), None), 2)

                    k_goal = next(i for i, c in enumerate(list(cell.commands)) if c is got)

                    def along_path(n=k_goal, q=q):  # the loop's stop: starts at a sample of the move
                        for c in list(cell.commands)[n + 1 :]:
                            first = np.array(c[1].points[0].positions)
                            if len(c[1].points) > 1 and np.min(np.max(np.abs(q - first), axis=1)) < 1e-6:
                                return c
                        return None

                    stop = wait_until(along_path, 5)
                    if fr and stop:
                        intrusion_to_stop.append(stop[0] - fr[0])
                    if args.verbose:
                        print(
                            f"trial {trial}: intrusion -> stop "
                            f"{(stop[0] - fr[0]) * 1e3 if fr and stop else float('nan'):.1f} ms",
                            flush=True,
                        )
                    cell.operator.release(cell.scene_time())
                    time.sleep(2.0)  # the hand withdraws (0.8 s) and the map sees its cells free again
        finally:
            node.send_signal(signal.SIGTERM)
            node.wait(60)
            cell.close()
    with open("/proc/loadavg") as f:
        load = f.read().split()[:3]
    if args.verbose:
        from hrieval.live.storage import read_runs

        for r in read_runs(tmp / "ros.db")[0].records:
            if r.outcome == "stopped":
                print(f"  stopped move {r.sequence}: {r.reason}")
    print(f"hrieval ros through roscore, depth {args.mode} at {args.fps:g} Hz, load {load0} -> {' '.join(load)}")
    print(f"  frame published -> JointTrajectory at the driver: {pct(frame_to_cmd)}")
    print(f"  intrusion frame -> stop command at the driver:    {pct(intrusion_to_stop)}")
    node_ms = [d for d in node_ms if d]
    if node_ms:
        parts = "  ".join(
            f"{k} {np.percentile([d[k] for d in node_ms], 50):.1f}/{np.percentile([d[k] for d in node_ms], 95):.1f}"
            for k in ("queued", "perceive", "plan", "publish", "cpu")
        )
        print(f"  in the node, goal received -> trajectory published, ms p50/p95 (n={len(node_ms)}): {parts}")
    if not args.no_in_process:
        from hrieval.live.session import run_live

        s = run_live("E1", "RRTConnect", input="depth", iterations=8, db_path=None)
        print(f"  in process (hrieval live, no ROS): frame -> plan p50 {s.frame_to_plan_ms_p50:.1f} ms")


if __name__ == "__main__":
    main()
