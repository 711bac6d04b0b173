"""Live-loop benchmarks (bounded: well under 2 minutes on 2 shared cores).

1. toppra vs ruckig on UR3 RRTConnect paths: compute time and trajectory duration (why toppra).
2. Frame → evaluated, validated RRTConnect plan, depth input at 640×576 (NFOV unbinned): the perception
   update of a synthetic Azure Kinect frame, the merge into the checker, the plan with its metrics, the time
   parameterisation and the validation of every sample. Target: p50 ≤ 33 ms (one frame at 30 Hz).
3. Soak: the loop at 30 Hz input for 10 minutes of scene time (ground-truth field, RRTConnect), its wall
   time and resident memory at 1/4 and at the end (growth must stay near zero).

Run: python benchmarks/bench_live.py [--soak-minutes 10] [--plans 40]
"""

from __future__ import annotations

import argparse
import gc
import resource
import time
from dataclasses import replace

import numpy as np


def rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return float(line.split()[1]) / 1024.0
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def bench_parameterisation(n_paths: int = 4) -> None:
    import ruckig

    from hrieval.live.trajectory import parameterize
    from hrieval.planning.experiment import setup_experiment

    s = setup_experiment("E2")
    vl, al = s.model.velocity_limit, s.model.acceleration_limit
    paths = [
        s.context.plan(q, "RRTConnect", time_limit=1.0, seed=k).path for q in s.queries for k in range(n_paths // 2)
    ]
    parameterize(paths[0], velocity_limit=vl, acceleration_limit=al)  # import + warm-up
    tt, dur = [], []
    for p in paths:
        tr = parameterize(p, velocity_limit=vl, acceleration_limit=al)
        tt.append(tr.compute_time_s)
        dur.append(tr.duration_s)
    rt, rdur = [], []
    for p in paths:
        w = time.perf_counter()
        otg = ruckig.Ruckig(6, 0.008)
        total = 0.0
        for a, b in zip(p[:-1], p[1:], strict=True):
            inp = ruckig.InputParameter(6)
            inp.current_position, inp.target_position = a, b
            inp.max_velocity, inp.max_acceleration, inp.max_jerk = vl, al, al * 10
            traj = ruckig.Trajectory(6)
            otg.calculate(inp, traj)
            total += traj.duration
        rt.append(time.perf_counter() - w)
        rdur.append(total)
    print(
        f"[param] toppra: {np.median(tt) * 1e3:.1f} ms p50 (max {max(tt) * 1e3:.1f}), motion {np.mean(dur):.2f} s; "
        f"ruckig stop-at-waypoints: {np.median(rt) * 1e3:.2f} ms, motion {np.mean(rdur):.2f} s "
        f"({np.mean(rdur) / np.mean(dur):.1f}x longer)"
    )


def bench_frame_to_plan(plans: int) -> None:
    from hrieval.live.loop import LoopConfig
    from hrieval.live.session import build_live

    loop, op = build_live("E1", "RRTConnect", input="depth", iterations=plans, config=LoopConfig())
    # Warm up (numba kernels, toppra import) on the first frames and plan.
    loop.step()
    loop.run()
    f2p = np.asarray(loop.stats.frame_to_plan_s[1:]) * 1e3
    upd = np.asarray(loop.stats.scene_update_s) * 1e3
    plan_t = np.asarray([r.times_s["T"] for r in loop.records[1:]]) * 1e3
    par = np.asarray([r.parameterize_time_s for r in loop.records[1:] if r.parameterize_time_s]) * 1e3
    print(
        f"[frame->plan] depth 640x576, RRTConnect, {len(f2p)} plans: p50 {np.median(f2p):.1f} ms, "
        f"p90 {np.percentile(f2p, 90):.1f} ms (update p50 {np.median(upd):.1f} ms, plan T p50 "
        f"{np.median(plan_t):.1f} ms, parameterise p50 {np.median(par):.1f} ms); "
        f"scene updates {loop.stats.scene_updates} at {1e3 / upd.mean():.1f} Hz processing rate"
    )


def bench_soak(minutes: float) -> None:
    from hrieval.live.loop import LoopConfig
    from hrieval.live.session import build_live

    horizon = 60.0 * minutes
    cfg = replace(LoopConfig(), max_scene_time_s=horizon, idle_update_period_s=0.0)  # every frame, idle or not
    loop, _ = build_live("E1", "RRTConnect", input="ground_truth", iterations=1_000_000, config=cfg)
    gc.collect()
    w0 = time.perf_counter()
    marks = []
    next_mark = horizon / 4
    while loop.state != "done":
        loop.step()
        if loop.clock.now() >= next_mark:
            gc.collect()
            marks.append((loop.clock.now(), time.perf_counter() - w0, rss_mb()))
            next_mark += horizon / 4
    wall = time.perf_counter() - w0
    mb = loop.frames.stats
    rss = [m[2] for m in marks]
    print(
        f"[soak] {horizon:.0f} s of scene time at 30 Hz input in {wall:.1f} s wall ({horizon / wall:.1f}x real "
        f"time); frames {mb.received} received, {mb.taken} used, {mb.dropped} dropped, mailbox now {len(loop.frames)}; "
        f"plans {loop.sequence}; RSS at 1/4 {rss[0]:.1f} MB, end {rss[-1]:.1f} MB "
        f"(growth {rss[-1] - rss[0]:+.1f} MB)"
    )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--soak-minutes", type=float, default=10.0)
    ap.add_argument("--plans", type=int, default=10)
    ap.add_argument("--skip", action="append", default=[], choices=["param", "frame", "soak"])
    args = ap.parse_args()
    t0 = time.perf_counter()
    if "param" not in args.skip:
        bench_parameterisation()
    if "frame" not in args.skip:
        bench_frame_to_plan(args.plans)
    if "soak" not in args.skip:
        bench_soak(args.soak_minutes)
    print(f"[total] {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
