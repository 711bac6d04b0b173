"""Is the straight joint motion from each query's start to each valid IK goal free? (issue 10, item 7)

For every experiment (E1-E3), manoeuvre (M1, M2) and every valid IK solution of the goal pose, the straight
joint motion start -> goal is checked

- in the sphere model: the certified motion check (``CollisionChecker.check_motion``, what the planners use);
- in exact geometry: coal on the real link meshes and the phone box against the person's and the table's
  shapes, at ``--states`` evenly spaced states (contact + self-contact) and the minimum exact distance of the
  robot (+ phone, less the shoulder link) to the world along them.

Prints a markdown table (docs/conventions.md carries its output).

    PYTHONPATH=src python scripts/straight_motion.py            # a few minutes
"""

from __future__ import annotations

import argparse
import os

import numpy as np

os.environ.setdefault("NB_LEAK_CHECK", "0")


def main() -> None:
    from hrieval.collision.exact import ExactChecker
    from hrieval.planning.experiment import setup_experiment

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--states", type=int, default=101, help="exact states per motion (default 101)")
    args = ap.parse_args()
    print(
        "| query | goal | joint distance (rad) | sphere model (certified) | exact: contact | exact: min distance (cm) |"
    )
    print("|---|---|---|---|---|---|")
    for name in ("E1", "E2", "E3"):
        s = setup_experiment(name)
        exact = ExactChecker(s.model, s.spheres, s.world, clearance_ignore=s.checker.clearance_ignore)
        t = np.linspace(0.0, 1.0, args.states)[:, None]
        for q in s.queries:
            goals = s.context.goal_states(q.goal, q.start)
            order = np.argsort(np.linalg.norm(goals - q.start, axis=1))
            for rank, k in enumerate(order):
                g = goals[k]
                certified = s.checker.check_motion(q.start, g)[0]
                dense = q.start + t * (g - q.start)
                e = exact.check(dense)
                touch = bool((e.contact | e.self_collision).any())
                who = ""
                if touch:
                    i = int(np.flatnonzero(e.contact | e.self_collision)[0])
                    who = " (self)" if e.self_collision[i] and not e.contact[i] else f" ({e.closest_body[i]})"
                print(
                    f"| {q.name} | {rank + 1} of {len(goals)} | {np.linalg.norm(g - q.start):.2f} | "
                    f"{'free' if certified else 'blocked'} | {'yes' + who if touch else 'no'} | "
                    f"{100 * max(0.0, float(e.distance.min())):.1f} |"
                )


if __name__ == "__main__":
    main()
