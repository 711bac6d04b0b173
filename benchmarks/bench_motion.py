"""One motion check and the validity kernel, per call (issue 18's targets), this tree beside a reference tree.

Prints medians of CPU time per call, in one process per tree, the trees run alternately (``--rounds``):

- a certified 0.5-rad motion check (``CollisionChecker.motion_free``, the default motion validator's call) and a
  discrete one (``segment_valid`` at OMPL's resolution, 0.005 x the joint space's extent): 400 motions from
  random valid states of E2 in random directions (goals: certified <= 10 us, discrete <= 6 us);
- the validity kernel on collision-free random states of E2, states per CPU second: validity alone (a planner's
  check, ``all_valid``) and with the clearance (``check``) (goal >= 1.5 M/s).

    python benchmarks/bench_motion.py                              # this tree only
    python benchmarks/bench_motion.py --against /work/wt/base/src  # beside another tree's src
    python benchmarks/bench_motion.py --kernel-ab /work/wt/base/src/hrieval/collision/kernel.py

``--kernel-ab``: that file's kernel (compiled afresh from a copy: about a minute) against this tree's, in one
process on the same model arrays (each packed by its own ``pack``; the other kernel must take a subset of this
one's fields), the two called alternately, 40 times each: UR3 + phone in E2, and the MBM UR5 and Panda with
VAMP's spheres in ``box`` problem 1 when ``../shared/data/mbm`` is there. Prints the median of the
per-repetition ratios this / other (a host that changes speed between repetitions changes both sides alike)
and whether both gave the same results.

The machine's load average is printed with each round, and ``machine_ms``: a fixed piece of work (sorting 1M
floats) timed in the same process, so a slow host (this VM's speed varies by ~25 % over a day, CPU time
included) can be told apart from a slow tree. Read the ratios of the same round first.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

CHILD = r"""
import json, sys, time
import numpy as np
from hrieval.collision.checker import CollisionChecker
from hrieval.robot.model import load_robot
from hrieval.robot.spheres import phone_at_tool0, robot_spheres
from hrieval.scene.world import experiment_world

model = load_robot("ur3")
checker = CollisionChecker(model, robot_spheres(model, attached=(phone_at_tool0(),)), experiment_world("E2"))
rng = np.random.default_rng(0)
q = rng.uniform(model.lower, model.upper, (40000, model.dof))
free = np.ascontiguousarray(q[checker.check(q).valid])
starts = free[:400]
d = rng.normal(size=(400, model.dof))
ends = np.ascontiguousarray(starts + 0.5 * d / np.linalg.norm(d, axis=1, keepdims=True))
inv_res = 1.0 / (0.005 * float(np.linalg.norm(model.upper - model.lower)))

def machine_ms():  # a fixed piece of work (sorting 1M floats, the fastest of 5): a slow host, not a slow tree
    x = np.random.default_rng(1).random(1_000_000)
    out = []
    for _ in range(5):
        t = time.process_time(); np.sort(x); out.append(time.process_time() - t)
    return min(out) * 1e3

def per_call(fn, passes=7):
    fn(0)
    out = []
    for _ in range(passes):
        t = time.process_time()
        for i in range(400):
            fn(i)
        out.append((time.process_time() - t) / 400)
    return float(np.median(out))

def rate(fn, n):
    fn()
    out = []
    for _ in range(5):
        t = time.process_time(); r = 0
        while time.process_time() - t < 0.5:
            fn(); r += 1
        out.append(r * n / (time.process_time() - t))
    return float(np.median(out))

certified = per_call(lambda i: checker.motion_free(starts[i], ends[i]))
discrete = per_call(lambda i: checker.segment_valid(starts[i], ends[i], inv_res))
outcomes = [checker.motion_free(starts[i], ends[i]) for i in range(400)]
print(json.dumps({
    "certified_us": certified * 1e6,
    "discrete_us": discrete * 1e6,
    "certified_states": float(np.median([n for _, n in outcomes])),
    "free_motions": int(sum(ok for ok, _ in outcomes)),
    "valid_only_Mps": rate(lambda: checker.all_valid(free), len(free)) / 1e6,
    "with_clearance_Mps": rate(lambda: checker.check(free), len(free)) / 1e6,
    "free_states": len(free),
    "machine_ms": machine_ms(),
}))
"""


def run(src: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=str(src), NB_LEAK_CHECK="0")
    out = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, check=True).stdout
    result: dict = json.loads(out.strip().splitlines()[-1])
    return result


def _load_kernel(path: Path):
    """The kernel file ``path`` as the module ``other_kernel``, from a copy in a temporary folder: its numba
    cache is then its own (a cached function of the original file would resolve its callees in the module of
    that name, which may be this tree's kernel)."""
    import importlib.util
    import shutil
    import tempfile

    copy = Path(tempfile.mkdtemp(prefix="other_kernel_")) / "other_kernel.py"
    shutil.copyfile(path, copy)
    spec = importlib.util.spec_from_file_location("other_kernel", copy)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["other_kernel"] = module  # numba's cache re-imports a function's module by name
    spec.loader.exec_module(module)
    return module


def _checkers():
    """(name, checker, free states, motion starts, motion ends, discrete resolution) of the A/B cases."""
    import numpy as np

    from hrieval.collision.checker import CollisionChecker
    from hrieval.robot.model import load_robot
    from hrieval.robot.spheres import phone_at_tool0, robot_spheres
    from hrieval.scene.world import experiment_world

    model = load_robot("ur3")
    cases = [("ur3 E2", model, CollisionChecker(model, robot_spheres(model, attached=(phone_at_tool0(),)),
                                                 experiment_world("E2")))]  # fmt: skip
    repo = Path(__file__).resolve().parents[1]
    found = [p / "shared/data/mbm" for p in (repo.parent, repo.parent.parent) if (p / "shared/data/mbm").is_dir()]
    data = found[0] if found else None
    if data is not None:
        from hrieval.campaign.problems import iter_problems, load_problem_robot
        from hrieval.robot.spherized import spheres_from_urdf

        for robot in ("ur5", "panda"):
            d = data / robot
            m, _ = load_problem_robot(d / f"{robot}.urdf", d / f"{robot}.srdf")
            sp = spheres_from_urdf(m, d / f"{robot}_spherized.urdf")
            problem = next(iter_problems(d / "problems.tar.bz2", scenario="box", limit=1))
            world = problem.scene.world(robot_links=m.link_names)
            cases.append((f"{robot} box/1", m, CollisionChecker(m, sp, world, fit_grid=True)))
    out = []
    for name, m, checker in cases:
        rng = np.random.default_rng(0)
        q = rng.uniform(m.lower, m.upper, (40000, m.dof))
        free = np.ascontiguousarray(q[checker.check(q).valid][:5000])
        starts = free[:400]
        step = rng.normal(size=(400, m.dof))
        ends = np.ascontiguousarray(starts + 0.5 * step / np.linalg.norm(step, axis=1, keepdims=True))
        out.append((name, checker, free, starts, ends, 1.0 / (0.005 * float(np.linalg.norm(m.upper - m.lower)))))
    return out


def _ab_case(case: tuple, this, other, reps: int) -> None:  # noqa: C901 - four closures over one case
    """One case of :func:`kernel_ab`: four checks, each kernel on its own packing of the same model arrays."""
    import numpy as np

    name, checker, free, starts, ends, inv_res = case
    fields = this.unpacked_fields(*checker.kernel_args())
    grid, jump = checker.field.values.ravel(), 2.0 * checker.field.error_bound
    buf = np.empty((64, checker.model.dof)), np.empty(64, dtype=np.bool_), np.empty(64)

    def states(k, args, want):
        # validity alone: an empty clearance buffer; the other kernel always gets a full one (kernels before
        # the sphere clusters write it whatever is asked)
        v = np.empty(len(free), dtype=np.bool_)
        k.check_states(free, *args, grid, v, np.empty(len(free) if want or k is other else 0))
        return v

    def motions(k, args):
        return [k.check_motion(starts[i], ends[i], 0.002, 1.0, jump, *args, grid) for i in range(len(starts))]

    def segments(k, args):
        return [k.check_segment(starts[i], ends[i], inv_res, *buf, *args, grid) for i in range(len(starts))]

    tests = {
        "states, validity": (lambda k, a: states(k, a, False), len(free)),
        "states, + clearance": (lambda k, a: states(k, a, True), len(free)),
        "certified motion": (motions, len(starts)),
        "discrete motion": (segments, len(starts)),
    }
    mine, theirs = this.pack(fields), other.pack(fields)
    for label, (fn, n) in tests.items():
        same = np.array_equal(np.asarray(fn(this, mine), dtype=object), np.asarray(fn(other, theirs), dtype=object))
        t_this, t_other = [], []
        for _ in range(reps):
            t = time.process_time()
            fn(this, mine)
            t_this.append(time.process_time() - t)
            t = time.process_time()
            fn(other, theirs)
            t_other.append(time.process_time() - t)
        ratio = float(np.median(np.array(t_this) / np.array(t_other)))
        a, b = np.median(t_this) / n * 1e6, np.median(t_other) / n * 1e6
        print(f"{name:>12} {label:>22} {a:9.3f} us {b:9.3f} us {ratio:7.2f}  {same}")


def kernel_ab(path: Path, reps: int = 40) -> None:
    """This tree's kernel against the kernel file ``path``, in one process (see the module's docstring)."""
    from hrieval.collision import kernel as this

    other = _load_kernel(path)
    print(f"this kernel / {path}, in one process, alternating, {reps} repetitions; load {os.getloadavg()[0]:.1f}")
    print(f"{'case':>12} {'check':>22} {'this':>12} {'other':>12} {'ratio':>7}  same")
    for case in _checkers():
        _ab_case(case, this, other, reps)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--against", type=Path, default=None, help="another tree's src folder to run beside this one")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--kernel-ab", type=Path, default=None, help="another kernel.py to compare in process")
    args = ap.parse_args()
    if args.kernel_ab:
        kernel_ab(args.kernel_ab)
        return
    here = Path(__file__).resolve().parents[1] / "src"
    trees = {"this": here} | ({"ref": args.against} if args.against else {})
    keys = (
        "certified_us", "discrete_us", "valid_only_Mps", "with_clearance_Mps", "certified_states", "free_motions",
        "machine_ms",
    )  # fmt: skip
    print(f"{'round':>5} {'tree':>5} " + " ".join(f"{k:>19}" for k in keys) + "   load")
    rows: dict[str, list[dict]] = {k: [] for k in trees}
    for r in range(args.rounds):
        for name, src in trees.items():
            t = time.perf_counter()
            res = run(src)
            rows[name].append(res)
            vals = " ".join(f"{res[k]:19.3f}" for k in keys)
            print(f"{r:5} {name:>5} {vals}   {os.getloadavg()[0]:.1f} ({time.perf_counter() - t:.0f} s)")
    if args.against:
        for k in keys[:4]:
            ratios = [a[k] / b[k] for a, b in zip(rows["this"], rows["ref"], strict=True)]
            print(f"{k}: this / ref = " + ", ".join(f"{x:.2f}" for x in ratios))
    print("goals: certified <= 10 us, discrete <= 6 us, validity >= 1.5 M states/s (issue 18)")


if __name__ == "__main__":
    main()
