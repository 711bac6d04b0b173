"""Where the phone goes: the reach point of the paper's Eqs. 6–7 and the reaching-task targets (§4.2).

**Mode 1 (continuous operator tracking).** The robot's workspace is the sphere

.. math::

    (x - a)^2 + (y - b)^2 + (z - c)^2 = r^2 \\qquad \\text{(Eq. 6)}

centred on the robot base (a, b, c) with r = 0.5 m, the UR3's rated reach. Eq. 7 is the line from the base
to the person's monitored point p (printed in the plane as y − y_0 = m (x − x_0); we take the same line in
3-D). Its intersection with the sphere on the person's side is the *reach point*, the farthest the phone can
go towards the person:

.. math::

    \\mathbf{r} = \\mathbf{c} + r \\, \\frac{\\mathbf{p} - \\mathbf{c}}{\\lVert \\mathbf{p} - \\mathbf{c} \\rVert}.

**Mode 2 (reaching task).** "Move the end effector 30 cm to the left / right of the operator". A point
30 cm beside the reach point lies outside the workspace sphere by construction (it is already at the
maximum radius; IK finds no solution there for the UR3). The default rule (``lateral="chord"``) keeps the
phone on the sphere and moves it 30 cm: the mode-2 target is the mode-1 reach point **r** of the monitored
point turned about the vertical through the base by the angle whose chord is 0.30 m,

.. code-block:: text

    φ = 2 asin(0.15 m / ρ),   ρ = horizontal distance of r from the vertical through the base c,

towards the person's left (right), so ‖target − **r**‖ = 0.30 m exactly, at the same height. When ρ < 0.15 m
(the reach point almost straight above or below the base) no such chord exists: the target is turned by π
(displacement 2ρ) and :attr:`ReachTarget.displacement_note` says why. The displacement is measured from the
mode-1 reach point of the same monitored point (:attr:`ReachTarget.reference_m`), the point the phone
presents in mode 1: left and right are each 30 cm from it (60 cm from each other), as in the paper's task.
:func:`displacement_fields` gives the achieved displacement of the point planned to (after
:func:`resolve_target`) and, when it is not 0.30 m, the reason — the loop stores both with the plan.

The earlier rule stays available as ``lateral="aim_shift"``: the reach point of the monitored point moved
0.30 m along the person's left (or right) axis (the line from the base aims 30 cm beside the person). With
the person 1.05 m in front of the base it moves the phone only about 0.13 m sideways.

**When the nominal point is blocked: the nearest reachable point on the sphere.** Eqs. 6–7 say where the
phone should go, not whether the robot can put it there. With the person's arms extended (E3, and E2 on
the right) the reach point lies between or beside the forearms and hands, where no IK solution of the
UR3 is collision-free. Then — and only then — :func:`resolve_target` takes the nearest point *on the same
workspace sphere*, in angle from the nominal direction u, that is acceptable:

1. candidates lie on rings of angular offset θ_k = k·Δ (k = 1, 2, …, θ_k ≤ θ_max; Δ = ``step_deg``,
   θ_max = ``max_offset_deg``), each ring sampled every ≈ Δ of arc, azimuths φ_j = 2πj/n_k measured about
   u from the "up" tangent (world +z projected ⟂ u; world +x when u is vertical):
   d = cos θ_k u + sin θ_k (cos φ_j e_up + sin φ_j (u × e_up)), position c + r d;
2. a point is *acceptable* when the phone's pose there (same orientation, facing the person) has an
   IK solution that is valid in the loop's current scene (table, self-collision and the perceived
   person: what the planner will be given), within ``max_joint_distance_rad`` (L2) of the run's ready
   configuration — on the arm's working IK branch, no reconfiguration (a UR3 wrist flip between the
   person's forearms is a 4–5 rad detour through them); the ready state rather than the current one, so
   the target depends on the scene, not on where a planner's last path left the arm — and with the
   robot, phone included, at least
   ``min_clearance_m`` from the perceived person (:class:`hrieval.live.reachable.GoalClearance`). A goal
   state valid with a millimetre to spare is an island of free space no planner reaches, and a robot
   parked a few cm from extended forearms is hit as soon as the person sways;
3. the first ring with an acceptable candidate wins; within it, the candidate farthest from the person
   (ties: the lower azimuth index j).

The nominal point is always tried first (with the same test) and kept when acceptable, so Eqs. 6–7
stay the target whenever the robot can reach it. The search is deterministic: a fixed candidate order,
and the scene of a seeded run is seeded. When no candidate within θ_max is acceptable the nominal point
is kept (the plan is then recorded as INVALID_GOAL). Every plan records the nominal point, the point
used, θ and the rule that gave it (``"nominal"``, ``"nearest_valid"`` or ``"blocked"``), so a moved
target is never hidden.

Why not Eq. 7 in the horizontal plane at a fixed working height? Printed that way, Eqs. 6–7 leave the
height free, and some height has to be chosen; the 3-D line to the monitored point (the head) chooses
it. A different fixed height does not unblock E3: below the forearms (z ≈ 0.29 m) no point of the
sphere between them keeps the UR3's wrist ``min_clearance_m`` from them (measured on the 2.5° grid),
and above them the sphere is already over the hands — the search finds those points, at a recorded
offset, without a new constant.

Frames: world = robot ``base_link`` (x towards the person, z up), metres. The person faces −x in the
default placement, so the person's left is world −y; :func:`person_left_axis` derives it from a
:class:`~hrieval.scene.person.Placement`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from typing import Any, Literal

import numpy as np

from hrieval.errors import SceneError
from hrieval.scene.experiments import FACING_PERSON_XYZW
from hrieval.scene.person import Placement

Side = Literal["left", "right"]
ReachRule = Literal["nominal", "nearest_valid", "blocked"]
LateralRule = Literal["chord", "aim_shift"]
"""How a mode-2 target is placed: "chord" (default: the end effector moves ``offset_m`` along the sphere about
the vertical through the base) or "aim_shift" (the line of Eq. 7 aims ``offset_m`` beside the person)."""

#: The paper's mode-2 move (§4.2): "Move end effector 30 cm to the left / right of the operator", metres.
MODE2_OFFSET_M = 0.30
DISPLACEMENT_TOLERANCE_M = 0.01
"""An achieved mode-2 displacement this close to the requested one needs no reason, metres."""

#: The UR3's rated reach (Universal Robots UR3 technical specifications: 500 mm), the r of Eq. 6.
UR3_REACH_M = 0.5


@dataclass(frozen=True)
class Workspace:
    """The workspace sphere of Eq. 6."""

    center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """(a, b, c): world position of the robot base, metres."""
    radius_m: float = UR3_REACH_M
    """r, metres."""


@dataclass(frozen=True)
class ReachTarget:
    """A goal for the phone: a ``tool0`` pose facing the person."""

    position: np.ndarray
    """(3,) float64 world position of tool0, metres."""
    orientation_xyzw: np.ndarray
    """(4,) float64 unit quaternion (x, y, z, w); the phone screen faces the person."""
    monitored_m: np.ndarray
    """(3,) float64 the point the line of Eq. 7 aims at (the monitored point, shifted in mode 2)."""
    label: str
    """"track" (mode 1), "left" or "right" (mode 2)."""
    nominal_m: np.ndarray | None = None
    """(3,) float64 the reach point of Eqs. 6–7 before any search; None: ``position`` is that point."""
    offset_deg: float = 0.0
    """Angle at the sphere centre between the nominal point and ``position``, degrees."""
    rule: ReachRule = "nominal"
    """How ``position`` was chosen: the nominal point, the nearest acceptable point on the sphere, or the
    nominal point kept because none within the search's maximum offset was acceptable."""
    reference_m: np.ndarray | None = None
    """(3,) float64 mode 2: the mode-1 reach point the move is measured from; None: not a mode-2 move."""
    requested_m: float = 0.0
    """Mode 2: the displacement asked for (``offset_m``), metres; 0 when not a mode-2 move."""
    displacement_note: str = ""
    """Mode 2: why the nominal target is not ``requested_m`` from ``reference_m`` (empty when it is)."""

    @property
    def nominal(self) -> np.ndarray:
        """(3,) the reach point of Eqs. 6–7 (``position`` unless a search moved it)."""
        return self.position if self.nominal_m is None else self.nominal_m


@dataclass(frozen=True)
class ReachSearch:
    """How :func:`resolve_target` looks for a reachable point when the nominal one is blocked."""

    step_deg: float = 2.5
    """Δ: angular offset between rings, and the arc spacing of the candidates on a ring, degrees."""
    max_offset_deg: float = 40.0
    """θ_max: the largest angular offset searched, degrees."""
    min_clearance_m: float = 0.06
    """At an acceptable point the robot (every collision sphere, the phone's included) is at least this far
    from the perceived person, metres, in its IK solution farthest from the person. 0.06 m: ISO/TS 15066's
    position uncertainties Z_d + Z_r (0.02 + 0.02 m, :data:`hrieval.metrics.DEFAULT_SSM`) plus the
    field's lookup error h·√3/2 (0.013 m on the 1.5 cm grid), rounded up. Measured: with 0.03 m the
    swaying E3 person (up to 8 cm sideways) ran into the robot parked between the forearms; with
    0.06 m it did not (tests/test_live_reach.py)."""
    max_joint_distance_rad: float | None = 2.5
    """An acceptable point has a valid IK solution this close (L2, rad) to the run's ready configuration
    (:attr:`hrieval.live.loop.LiveLoop.reference_q`); None: any valid IK solution. The UR3's IK branches of
    one tool pose are ≥ 3 rad apart; the reach points of the experiments are ≤ 2.0 rad from the ready pose
    on its own branch."""
    enabled: bool = True
    """False: always the nominal point (the paper's Eqs. 6–7 only)."""


def reach_point(monitored_m: np.ndarray, *, workspace: Workspace = Workspace()) -> np.ndarray:
    """(3,) intersection of the line base → monitored point with the workspace sphere (Eqs. 6–7).

    Args:
        monitored_m: (3,) float64 world position of the person's monitored point, metres.
        workspace: the sphere (centre = robot base, radius r).

    Raises:
        SceneError: the monitored point coincides with the base (the line of Eq. 7 is undefined).
    """
    p = np.asarray(monitored_m, dtype=np.float64)
    if p.shape != (3,) or not np.isfinite(p).all():
        raise SceneError(f"monitored point must be a finite (3,) world position; got {p!r}")
    c = np.asarray(workspace.center, dtype=np.float64)
    d = p - c
    n = float(np.linalg.norm(d))
    if n < 1e-9:
        raise SceneError(f"monitored point {p.tolist()} is at the workspace centre; Eq. 7 needs a direction")
    return c + workspace.radius_m * d / n


def person_left_axis(placement: Placement = Placement()) -> np.ndarray:
    """(3,) world direction of the person's left (the person frame's +y axis)."""
    return placement.world_T_person()[:3, 1].copy()


def track_target(
    monitored_m: np.ndarray,
    *,
    workspace: Workspace = Workspace(),
    orientation_xyzw: tuple[float, float, float, float] = FACING_PERSON_XYZW,
) -> ReachTarget:
    """Mode 1: the phone at the reach point of the monitored point, facing the person."""
    p = np.asarray(monitored_m, dtype=np.float64)
    return ReachTarget(reach_point(p, workspace=workspace), np.asarray(orientation_xyzw, float), p.copy(), "track")


def lateral_target(
    monitored_m: np.ndarray,
    side: Side,
    *,
    offset_m: float = MODE2_OFFSET_M,
    lateral: LateralRule = "chord",
    placement: Placement = Placement(),
    workspace: Workspace = Workspace(),
    orientation_xyzw: tuple[float, float, float, float] = FACING_PERSON_XYZW,
) -> ReachTarget:
    """Mode 2: the target ``offset_m`` to the person's ``side`` (see the module docstring for the two rules)."""
    if side not in ("left", "right"):
        raise SceneError(f"side must be 'left' or 'right'; got {side!r}")
    if lateral not in ("chord", "aim_shift"):
        raise SceneError(f"lateral must be 'chord' or 'aim_shift'; got {lateral!r}")
    if not (np.isfinite(offset_m) and offset_m > 0):
        raise SceneError(f"offset_m must be a finite distance > 0 m; got {offset_m!r}")
    sign = 1.0 if side == "left" else -1.0
    p = np.asarray(monitored_m, dtype=np.float64)
    axis = sign * person_left_axis(placement)
    reference = reach_point(p, workspace=workspace)
    orientation = np.asarray(orientation_xyzw, float)
    if lateral == "aim_shift":
        aim = p + offset_m * axis
        position = reach_point(aim, workspace=workspace)
        note = f"aim_shift rule: the line of Eq. 7 aims {offset_m:.2f} m beside the person"
        return ReachTarget(position, orientation, aim, side, reference_m=reference, requested_m=offset_m,
                           displacement_note=note)  # fmt: skip
    c = np.asarray(workspace.center, dtype=np.float64)
    d = reference - c
    rho = float(np.hypot(d[0], d[1]))
    note = ""
    if rho < offset_m / 2.0:
        phi = np.pi
        note = (
            f"the reach point is {rho:.3f} m from the vertical through the base: the largest move about it is "
            f"{2 * rho:.3f} m < {offset_m:.2f} m"
        )
    else:
        phi = 2.0 * float(np.arcsin(offset_m / (2.0 * rho)))
    # of the two turns by ±φ, the one that moves the phone farther towards the person's side
    turned = [c + np.array([np.cos(a) * d[0] - np.sin(a) * d[1], np.sin(a) * d[0] + np.cos(a) * d[1], d[2]])
              for a in (phi, -phi)]  # fmt: skip
    position = max(turned, key=lambda x: float((x - reference) @ axis))
    return ReachTarget(position, orientation, p.copy(), side, reference_m=reference, requested_m=offset_m,
                       displacement_note=note)  # fmt: skip


def displacement_fields(target: Any) -> dict[str, float | str | None]:
    """The ``goal_displacement_m`` / ``goal_displacement_reason`` fields of a plan's record
    (:class:`hrieval.live.records.LivePlanRecord`): how far the point planned to is from the mode-1 reach
    point of a mode-2 move, metres, and why it may not be the requested distance: the reach rule's note when
    off by more than :data:`DISPLACEMENT_TOLERANCE_M`, and always when :func:`resolve_target` moved the point
    (empty for a nominal point within the tolerance). None and "" for any other goal (mode 1, an external goal)."""
    reference = getattr(target, "reference_m", None)
    if reference is None:
        return {"goal_displacement_m": None, "goal_displacement_reason": ""}
    position = np.asarray(target.position, dtype=np.float64)
    achieved = float(np.linalg.norm(position - np.asarray(reference, dtype=np.float64)))
    requested = float(getattr(target, "requested_m", MODE2_OFFSET_M))
    reasons = []
    rule = getattr(target, "rule", "nominal")
    if rule == "nearest_valid":
        reasons.append(
            f"the {requested:.2f} m point was blocked: the nearest acceptable point on the sphere, "
            f"{float(getattr(target, 'offset_deg', 0.0)):.1f} deg from it, was used"
        )
    elif rule == "blocked":
        reasons.append(f"no acceptable point near the {requested:.2f} m point: the blocked point was kept")
    note = str(getattr(target, "displacement_note", ""))
    if abs(achieved - requested) > DISPLACEMENT_TOLERANCE_M and note:
        reasons.insert(0, note)
    return {"goal_displacement_m": achieved, "goal_displacement_reason": "; ".join(reasons)}


def sphere_rings(
    direction: np.ndarray, *, step_deg: float = 2.5, max_offset_deg: float = 40.0
) -> Iterator[tuple[float, np.ndarray]]:
    """Rings of unit directions around ``direction``, nearest first: (θ in degrees, (n, 3) float64 directions).

    Ring k (k = 1, 2, ...) is at θ_k = k·step_deg from the (normalised) direction u, sampled at
    n_k = max(6, ⌈360 sin θ_k / step_deg⌉) azimuths φ_j = 2πj/n_k from the "up" tangent e_up (world +z
    made ⟂ u; world +x when u is vertical), towards u × e_up. Deterministic: no randomness, a fixed order.
    """
    if not (step_deg > 0 and max_offset_deg >= 0):
        raise SceneError(f"step_deg must be > 0 and max_offset_deg >= 0; got {step_deg}, {max_offset_deg}")
    u = np.asarray(direction, dtype=np.float64)
    n = float(np.linalg.norm(u))
    if u.shape != (3,) or not np.isfinite(u).all() or n < 1e-12:
        raise SceneError(f"direction must be a finite non-zero (3,) vector; got {u!r}")
    u = u / n
    up = np.array([0.0, 0.0, 1.0])
    if abs(float(u @ up)) > 1.0 - 1e-9:
        up = np.array([1.0, 0.0, 0.0])
    e1 = up - (up @ u) * u
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(u, e1)
    k = 1
    while k * step_deg <= max_offset_deg + 1e-9:
        theta = np.radians(k * step_deg)
        count = max(6, int(np.ceil(360.0 * np.sin(theta) / step_deg - 1e-9)))
        phi = 2.0 * np.pi * np.arange(count) / count
        ring = np.cos(theta) * u + np.sin(theta) * (np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2)
        yield float(k * step_deg), ring
        k += 1


GoalScore = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""``score(positions (K, 3), orientation_xyzw (4,)) -> (K,)``: the robot's clearance from the perceived
person, metres, at tool0 poses that have a valid IK solution near the robot's state
(:class:`hrieval.live.reachable.GoalClearance`); −inf where none is."""


def resolve_target(
    target: ReachTarget,
    score: GoalScore,
    *,
    workspace: Workspace = Workspace(),
    search: ReachSearch = ReachSearch(),
) -> ReachTarget:
    """The nominal target when it is acceptable, else the nearest acceptable point on the sphere (see the
    module docstring), else the nominal target marked ``"blocked"``.

    A target that was already resolved is resolved again from its nominal point (the scene may have
    changed). ``score`` is only called for the nominal point and, when that is not acceptable, ring by ring.
    """
    nominal = np.asarray(target.nominal, dtype=np.float64).copy()
    orientation = np.asarray(target.orientation_xyzw, dtype=np.float64)
    base = replace(target, position=nominal, nominal_m=nominal, offset_deg=0.0, rule="nominal")
    if not search.enabled:
        return base
    need = search.min_clearance_m
    if float(np.asarray(score(nominal[None], orientation), dtype=np.float64)[0]) >= need:
        return base
    c = np.asarray(workspace.center, dtype=np.float64)
    for theta_deg, ring in sphere_rings(nominal - c, step_deg=search.step_deg, max_offset_deg=search.max_offset_deg):
        positions = c + workspace.radius_m * ring
        s = np.asarray(score(positions, orientation), dtype=np.float64)
        ok = np.flatnonzero(s >= need)
        if len(ok):
            best = int(ok[np.argmax(s[ok])])  # argmax returns the first of equal maxima: the lower j
            return replace(base, position=positions[best].copy(), offset_deg=theta_deg, rule="nearest_valid")
    return replace(base, rule="blocked")
