"""The simulated operator of a live run: a seated person whose motion is a fixed script in scene time.

The script's timing and body motion are the same for every planner and seed (they depend on the experiment
and the scenario seed only), so every planner sees the same person, frame for frame — except for the point the
hand reaches for, which is the phone (below). It repeats a *cycle* of five slots; in each slot the person sways
the upper body (so mode 1 has a moving point to track), keeps still, then reaches with the right hand for the
phone, holds the touch, and retracts:

===========  =====================================================================================
slot         the slot's target (where the hand goes when no loop is attached)
===========  =====================================================================================
0 "track"    the mode-1 reach point of the monitored point (Eqs. 6–7)
1 "left"     the mode-2 target 30 cm to the person's left
2 "right"    the mode-2 target 30 cm to the person's right
3 "left",    4 "right": the same, a second time (the paper's "twice")
===========  =====================================================================================

The hand reaches for the phone *where the robot presents it*: when a loop is attached
(:attr:`SimulatedOperator.phone_goal`, set by :func:`~hrieval.live.session.build_live` to the goal of the
loop's latest move), the touch point is taken from that goal, latched when the reach of the slot starts;
without one it is the slot's target above. The two are the same point whenever the reach point of
Eqs. 6–7 is reachable; when it is blocked (the extended arms of E2 / E3) the loop moves the phone to the
nearest reachable point (:func:`hrieval.live.reach.resolve_target`), and a person reaches for the phone
they see, not for a point of the equations. Everything else of the script (the sway, the timing) does not
depend on the loop, and with the same scene the loop resolves the same goal for every planner.

A reach is a minimum-jerk motion of the hand tip, x(τ) = x₀ + (x₁ − x₀)(10τ³ − 15τ⁴ + 6τ⁵) (Flash & Hogan
1985), with the arm's elbow and wrist from a two-link arm solution that keeps the segment lengths of
:mod:`hrieval.scene.person`. The hand *touches* the phone when its tip is within ``touch_tolerance_m`` of the
phone's screen; whether that happens depends on the robot being there in time — that is the loop's business,
not the script's. Tests can add an intrusion (:meth:`SimulatedOperator.intrude`): the hand moves into a given
point and stays there until released.

The upper-body sway (and everything else) never moves the pelvis or the legs; the whole upper body shifts by
a smooth offset (min-jerk between seeded random offsets).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from hrieval.live.reach import ReachTarget, Workspace, lateral_target, track_target
from hrieval.scene.person import FOREARM, HAND, UPPER_ARM, Placement, body_shapes, skeleton
from hrieval.scene.shapes import Capsule, Sphere

SLOTS: tuple[str, ...] = ("track", "left", "right", "left", "right")
UPPER_BODY = (
    "neck",
    "head",
    *(f"{k}_{s}" for k in ("shoulder", "elbow", "wrist", "hand_tip") for s in ("left", "right")),
)


def min_jerk(tau: float) -> float:
    """Minimum-jerk profile 10τ³ − 15τ⁴ + 6τ⁵ for τ clipped to [0, 1]."""
    t = min(1.0, max(0.0, tau))
    return t * t * t * (10.0 + t * (-15.0 + 6.0 * t))


@dataclass(frozen=True)
class OperatorScript:
    """Timing of one slot, seconds from the slot's start, and the motion amplitudes."""

    slot_s: float = 7.0
    """Length of a slot."""
    sway_s: float = 2.4
    """The upper body sways during [0, sway_s] (two min-jerk moves)."""
    reach_start_s: float = 4.0
    """The hand starts towards the phone (the body is still from sway_s on)."""
    reach_s: float = 0.9
    hold_s: float = 0.4
    retract_s: float = 0.8
    sway_amplitude_m: tuple[float, float, float] = (0.03, 0.08, 0.03)
    """Largest upper-body offset along world x, y, z."""
    touch_standoff_m: float = 0.06
    """The hand tip stops this far in front of the phone's screen (hand radius 0.045 + a few mm)."""
    lean_margin_m: float = 0.03
    """A phone farther from the shoulder than the arm's reach minus this makes the person lean (see
    :meth:`SimulatedOperator._lean`), metres."""
    touch_tolerance_m: float = 0.08
    """A hand tip this close to the phone's screen centre touches it."""
    monitored: str = "head"
    """Skeleton point the loop tracks (the line of Eq. 7 aims at it)."""


class SimulatedOperator:
    """The person of a simulated live run: skeleton points, body capsules and tracked points at time t."""

    def __init__(
        self,
        posture: str,
        *,
        placement: Placement = Placement(),
        script: OperatorScript = OperatorScript(),
        workspace: Workspace = Workspace(),
        seed: int = 0,
    ) -> None:
        self.posture = posture
        self.placement = placement
        self.script = script
        self.workspace = workspace
        self.seed = int(seed)
        self._base = skeleton(posture, placement=placement)
        self._forward = placement.world_T_person()[:3, 0].copy()  # the person's forward axis (towards the robot)
        self._offsets: dict[int, np.ndarray] = {}
        self._intrusion: tuple[float, float, np.ndarray, np.ndarray, float | None] | None = None
        self.phone_goal: Callable[[], np.ndarray | None] | None = None
        """Where the robot presents the phone ((3,) tool0 goal, world, metres; None: not known); the hand
        reaches for it. None: the hand reaches for the slot's target (:meth:`target`)."""
        self._touch: dict[int, np.ndarray] = {}

    # -- script -------------------------------------------------------------------------------------
    def slot(self, t_s: float) -> tuple[int, str, float]:
        """(slot number since the start, slot label, time into the slot)."""
        k = int(np.floor(t_s / self.script.slot_s))
        return k, SLOTS[k % len(SLOTS)], t_s - k * self.script.slot_s

    def _slot_offset(self, k: int) -> np.ndarray:
        """The upper-body offset the person holds at the end of slot k's sway (seeded, cached).

        Only "track" slots sway; during the reaching task (the other slots of a cycle) the person keeps
        the offset of the cycle's track slot, so every target of the task is computed from the same point.
        """
        if k < 0:
            return np.zeros(3)
        k -= k % len(SLOTS)
        if k not in self._offsets:
            rng = np.random.default_rng([self.seed, k])
            amp = np.asarray(self.script.sway_amplitude_m)
            self._offsets[k] = rng.uniform(-1.0, 1.0, size=3) * amp
            if len(self._offsets) > 64:
                self._offsets.pop(min(self._offsets))
        return self._offsets[k]

    def body_offset(self, t_s: float) -> np.ndarray:
        """(3,) upper-body offset at time t: min-jerk from slot k−1's offset to slot k's (via a midpoint)."""
        k, _, tau = self.slot(t_s)
        a, b = self._slot_offset(k - 1), self._slot_offset(k)
        half = self.script.sway_s / 2.0
        mid = 0.5 * (a + b) + np.array([0.0, 0.5, 0.0]) * (b - a)  # overshoot sideways, then settle
        if tau < half:
            return a + (mid - a) * min_jerk(tau / half)
        return mid + (b - mid) * min_jerk((tau - half) / half)

    def target(self, t_s: float) -> ReachTarget:
        """The phone position the hand reaches for in the slot containing ``t_s``."""
        k, label, _ = self.slot(t_s)
        still = (k + 0.999) * self.script.slot_s - 1e-9  # the body is still at the end of the sway
        monitored = self._points_no_arm(still)[self.script.monitored]
        if label == "track":
            return track_target(monitored, workspace=self.workspace)
        return lateral_target(monitored, label, placement=self.placement, workspace=self.workspace)

    def _latched_touch(self, t_s: float) -> np.ndarray:
        """The touch point of the slot containing t_s, fixed at the first look once the reach started (a new
        goal of the robot meanwhile does not make the hand jump)."""
        k = self.slot(t_s)[0]
        if k not in self._touch:
            goal = self.phone_goal() if self.phone_goal is not None else None
            phone = self.target(t_s).position if goal is None else np.asarray(goal, dtype=np.float64)
            self._touch[k] = self.touch_point(phone)
            if len(self._touch) > 64:
                self._touch.pop(min(self._touch))
        return self._touch[k]

    def touch_point(self, phone_screen_m: np.ndarray) -> np.ndarray:
        """(3,) where the hand tip stops to touch a phone screen centred at ``phone_screen_m``."""
        return np.asarray(phone_screen_m, float) - self.script.touch_standoff_m * self._forward

    def intrude(self, t0_s: float, point_m: np.ndarray, *, duration_s: float = 0.5) -> None:
        """From ``t0_s`` the right hand tip moves to ``point_m`` (min-jerk, ``duration_s``) and stays."""
        self._intrusion = (float(t0_s), float(duration_s), np.asarray(point_m, float).copy(), None, None)

    def release(self, t_s: float) -> None:
        """End the intrusion: the hand returns to the script over the next 0.8 s."""
        if self._intrusion is not None:
            t0, d, p, _, _ = self._intrusion
            self._intrusion = (t0, d, p, None, float(t_s))

    # -- body ---------------------------------------------------------------------------------------
    def _points_no_arm(self, t_s: float) -> dict[str, np.ndarray]:
        off = self.body_offset(t_s)
        pts = dict(self._base)
        for name in UPPER_BODY:
            pts[name] = self._base[name] + off
        # The torso leans: the neck moves, the pelvis stays.
        return pts

    def _reach_phase(self, t_s: float) -> float | None:
        """0 → 1 while the hand reaches, 1 while it holds the touch, 1 → 0 while it retracts (min-jerk);
        None outside a reach."""
        _, _, tau = self.slot(t_s)
        s = self.script
        t_reach, t_hold = s.reach_start_s, s.reach_start_s + s.reach_s
        t_back, t_done = t_hold + s.hold_s, t_hold + s.hold_s + s.retract_s
        if tau < t_reach or tau >= t_done:
            return None
        if tau < t_hold:
            return min_jerk((tau - t_reach) / s.reach_s)
        if tau < t_back:
            return 1.0
        return 1.0 - min_jerk((tau - t_back) / s.retract_s)

    def _scripted_hand(self, t_s: float, rest: np.ndarray) -> np.ndarray | None:
        w = self._reach_phase(t_s)
        if w is None:
            return None
        touch = self._latched_touch(t_s)
        return rest + (touch - rest) * w

    def _lean(self, t_s: float, shoulder: np.ndarray) -> np.ndarray:
        """(3,) the upper body's lean towards a phone beyond the arm's reach: horizontal, as far as the arm
        is short of the touch point (plus ``lean_margin_m``), in the reach's min-jerk phase; zero otherwise.
        A seated person leans to touch a phone 30 cm beside them (the mode-2 targets of E1: 0.86 m from the
        right shoulder, the arm reaches 0.75 m)."""
        w = self._reach_phase(t_s)
        if w is None:
            return np.zeros(3)
        d = self._latched_touch(t_s) - shoulder
        d[2] = 0.0
        horizontal = float(np.linalg.norm(d))
        full = np.linalg.norm(self._latched_touch(t_s) - shoulder)
        short = float(full) - (UPPER_ARM + FOREARM + HAND - self.script.lean_margin_m)
        if short <= 0.0 or horizontal < 1e-9:
            return np.zeros(3)
        return d / horizontal * short * w

    def points(self, t_s: float) -> dict[str, np.ndarray]:
        """World positions (3,) of the skeleton points at time ``t_s`` (what a body tracker publishes)."""
        pts = self._points_no_arm(t_s)
        lean = self._lean(t_s, pts["shoulder_right"])
        if lean.any():
            for name in UPPER_BODY:
                pts[name] = pts[name] + lean
        rest = pts["hand_tip_right"]
        hand = self._scripted_hand(t_s, rest)
        if self._intrusion is not None:
            t0, d, p, _, t_rel = self._intrusion
            if t_s >= t0:
                into = rest + (p - rest) * min_jerk((t_s - t0) / d)
                if t_rel is not None and t_s >= t_rel:
                    w = min_jerk((t_s - t_rel) / 0.8)
                    into = into + ((hand if hand is not None else rest) - into) * w
                hand = into
        if hand is not None:
            pts.update(_arm_to(pts["shoulder_right"], hand))
        return pts

    def shapes(self, t_s: float) -> tuple[Capsule | Sphere, ...]:
        """The person's capsules (and head sphere) at time ``t_s``, world frame."""
        return body_shapes(self.points(t_s))


def _arm_to(shoulder: np.ndarray, tip: np.ndarray) -> dict[str, np.ndarray]:
    """Elbow, wrist and hand tip of a right arm whose tip is at ``tip`` (as close as the arm reaches).

    The hand is straight along the shoulder → tip line; the elbow hangs below that line (pole −z), from the
    law of cosines on the upper arm and forearm.
    """
    d = tip - shoulder
    dist = float(np.linalg.norm(d))
    u = d / dist if dist > 1e-9 else np.array([1.0, 0.0, 0.0])
    reach = UPPER_ARM + FOREARM + HAND
    if dist > reach - 1e-3:
        tip = shoulder + u * (reach - 1e-3)
        dist = reach - 1e-3
    wrist = tip - HAND * u
    w = wrist - shoulder
    D = float(np.clip(np.linalg.norm(w), abs(UPPER_ARM - FOREARM) + 1e-6, UPPER_ARM + FOREARM - 1e-6))
    uw = w / max(float(np.linalg.norm(w)), 1e-9)
    pole = np.array([0.0, 0.0, -1.0])
    n = pole - (pole @ uw) * uw
    if float(np.linalg.norm(n)) < 1e-6:
        n = np.array([1.0, 0.0, 0.0]) - uw[0] * uw
    n /= np.linalg.norm(n)
    cos_a = (UPPER_ARM**2 + D**2 - FOREARM**2) / (2.0 * UPPER_ARM * D)
    a = float(np.arccos(np.clip(cos_a, -1.0, 1.0)))
    elbow = shoulder + UPPER_ARM * (np.cos(a) * uw + np.sin(a) * n)
    return {"elbow_right": elbow, "wrist_right": wrist, "hand_tip_right": tip}
