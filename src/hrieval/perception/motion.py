"""The person over time: scripted reaches, posture switches, steps and leaving, deterministic for a seed.

A :class:`PersonScript` is a start posture and placement and a list of :class:`MotionStep` played one after
the other. :class:`PersonMotion` evaluates it at any time t: the tracked skeleton points (what the Azure
Kinect body tracker publishes), the body capsules, and whether the person is in the scene.

Movements follow the minimum-jerk profile of point-to-point human reaching (Flash & Hogan 1985),
``s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5``, ``tau = (t - t0) / T``:

- ``reach``: the hand tip moves on the straight line from where it is towards a target (a world point, or
  the phone, tracked while it moves) stopping ``stop_short_m`` before it: ``tip(t) = tip0 + s(tau)
  (target(t) - tip0)``. Elbow and wrist follow from a two-link arm (upper arm 0.30 m; forearm + hand
  0.45 m, straight wrist) with the elbow kept on the side it started on; a correction that fades with
  ``1 - s`` makes the start pose exact.
- ``retract`` / ``posture``: both arms blend to a posture's arms with bone directions and lengths
  interpolated by s (every bone keeps a valid length, start and end are exact).
- ``step``: the whole body moves ``distance_m`` towards the robot (negative: away) along its facing.
- ``leave``: the body moves ``distance_m`` to its left and is then absent (no shapes, no skeleton).
- ``hold``: nothing moves.

With ``sway_m > 0`` the upper body sways (two sines of random phase, 0.2 and 0.27 Hz) for realism;
phases come from ``seed``, so a script and a seed give the same motion every time.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from hrieval.errors import SceneError, unknown_name
from hrieval.scene.person import FOREARM, HAND, POSTURES, UPPER_ARM, Placement, body_shapes, skeleton
from hrieval.scene.shapes import Capsule, Sphere

StepKind = Literal["hold", "reach", "retract", "posture", "step", "leave"]
STEP_KINDS = ("hold", "reach", "retract", "posture", "step", "leave")
ARM_POINTS = ("shoulder", "elbow", "wrist", "hand_tip")
UPPER_BODY = ("neck", "head", "shoulder_left", "shoulder_right", "elbow_left", "elbow_right", "wrist_left",
              "wrist_right", "hand_tip_left", "hand_tip_right")  # fmt: skip


def min_jerk(tau: float) -> float:
    """Minimum-jerk position profile s(tau) on [0, 1] (0 before, 1 after)."""
    t = min(max(tau, 0.0), 1.0)
    return t * t * t * (10.0 - 15.0 * t + 6.0 * t * t)


@dataclass(frozen=True)
class MotionStep:
    """One scripted movement."""

    kind: str
    """One of hold, reach, retract, posture, step, leave."""
    duration_s: float
    hand: Literal["left", "right"] = "right"
    """Hand of a reach."""
    target: str | tuple[float, float, float] = "phone"
    """Reach target: "phone" or a world point (x, y, z), metres."""
    stop_short_m: float = 0.05
    """A reach stops this far before the target."""
    posture: str = ""
    """Posture of a ``posture`` step (E1, E2, E3)."""
    distance_m: float = 0.0
    """``step``: towards the robot (negative: away); ``leave``: to the person's left (0: 2.5 m)."""

    def __post_init__(self) -> None:
        if self.kind not in STEP_KINDS:
            raise SceneError(unknown_name("motion step", self.kind, STEP_KINDS))
        if not self.duration_s > 0:
            raise SceneError(f"motion step {self.kind!r} needs duration_s > 0; got {self.duration_s}")
        if self.kind == "posture" and self.posture not in POSTURES:
            raise SceneError(unknown_name("posture", self.posture, POSTURES))
        if self.hand not in ("left", "right"):
            raise SceneError(unknown_name("hand", self.hand, ("left", "right")))

    @classmethod
    def from_dict(cls, d: dict) -> MotionStep:
        """From a scenario-file entry, e.g. ``{"do": "reach", "hand": "right", "target": "phone", "duration_s": 2}``."""
        d = dict(d)
        kind = d.pop("do", d.pop("kind", None))
        if kind is None:
            raise SceneError(f"motion step needs 'do' (one of {', '.join(STEP_KINDS)}); got {d}")
        if isinstance(d.get("target"), list):
            d["target"] = tuple(float(v) for v in d["target"])
        known = {f for f in cls.__dataclass_fields__ if f != "kind"}
        extra = set(d) - known
        if extra:
            raise SceneError(f"motion step {kind!r}: unknown keys {sorted(extra)}; valid: {sorted(known)}")
        return cls(kind=kind, **d)


@dataclass(frozen=True)
class PersonScript:
    """A start posture and placement, and the steps played one after the other."""

    posture: str = "E1"
    placement: Placement = field(default_factory=Placement)
    steps: tuple[MotionStep, ...] = ()
    sway_m: float = 0.0
    """Amplitude of the upper-body sway, metres (0: none)."""
    seed: int = 0

    @classmethod
    def from_dict(cls, d: dict) -> PersonScript:
        """From a scenario-file section: posture, placement {x, y, yaw, floor_z}, sway_m, seed, steps [...]."""
        placement = Placement(**d.get("placement", {}))
        steps = tuple(MotionStep.from_dict(s) for s in d.get("steps", ()))
        return cls(d.get("posture", "E1"), placement, steps, float(d.get("sway_m", 0.0)), int(d.get("seed", 0)))

    @property
    def duration_s(self) -> float:
        return float(sum(s.duration_s for s in self.steps))


def default_script(posture: str = "E1", *, placement: Placement = Placement(), seed: int = 0) -> PersonScript:
    """10 s of a session: hold, reach the phone with the right hand, retract, step closer and back, leave."""
    steps = (
        MotionStep("hold", 1.0),
        MotionStep("reach", 2.0, hand="right", target="phone"),
        MotionStep("retract", 1.5),
        MotionStep("step", 1.5, distance_m=0.10),
        MotionStep("step", 1.5, distance_m=-0.10),
        MotionStep("leave", 2.5),
    )
    return PersonScript(posture, placement, steps, sway_m=0.004, seed=seed)


Skeleton = dict[str, np.ndarray]
PhoneFn = Callable[[float], np.ndarray]


def _unit(v: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v)
    return v / n if n > 1e-9 else fallback


def _arm_ik(S: np.ndarray, T: np.ndarray, side_hint: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Elbow, wrist, tip of a two-link arm from shoulder S to tip target T (clipped to reach); the elbow lies
    on the side of ``side_hint`` (a direction), or below the shoulder-tip line if the hint is degenerate."""
    L1, L2 = UPPER_ARM, FOREARM + HAND
    u = _unit(T - S, np.array([1.0, 0.0, 0.0]))
    d = float(np.clip(np.linalg.norm(T - S), abs(L1 - L2) + 1e-6, L1 + L2 - 1e-6))
    a = (L1 * L1 - L2 * L2 + d * d) / (2.0 * d)
    h = np.sqrt(max(L1 * L1 - a * a, 0.0))
    down = np.array([0.0, 0.0, -1.0])
    w = side_hint - (side_hint @ u) * u
    if np.linalg.norm(w) < 1e-6:
        w = down - (down @ u) * u
    w = _unit(w, np.array([0.0, 1.0, 0.0]))
    elbow = S + a * u + h * w
    tip = S + d * u
    wrist = elbow + FOREARM * _unit(tip - elbow, u)
    return elbow, wrist, tip


def _blend_arm(P0: Skeleton, P1: Skeleton, tag: str, s: float, out: Skeleton) -> None:
    """Bone-direction and bone-length blend of one arm from P0 to P1 (shoulder taken from ``out``)."""
    prev = out[f"shoulder_{tag}"]
    for a, b in zip(ARM_POINTS[:-1], ARM_POINTS[1:], strict=True):
        d0 = P0[f"{b}_{tag}"] - P0[f"{a}_{tag}"]
        d1 = P1[f"{b}_{tag}"] - P1[f"{a}_{tag}"]
        n0, n1 = np.linalg.norm(d0), np.linalg.norm(d1)
        direction = _unit((1 - s) * d0 / n0 + s * d1 / n1, d1 / n1)
        prev = prev + ((1 - s) * n0 + s * n1) * direction
        out[f"{b}_{tag}"] = prev


class PersonMotion:
    """A script evaluated over time (seconds from the script's start)."""

    def __init__(self, script: PersonScript) -> None:
        self.script = script
        rng = np.random.default_rng(script.seed)
        self._phase = rng.uniform(0, 2 * np.pi, size=2)
        start = skeleton(script.posture, placement=script.placement)
        self._segments: list[tuple[float, float, MotionStep, Skeleton | None, str]] = []  # None: see _start_of
        t, posture = 0.0, script.posture
        P: Skeleton | None = start
        # Each segment starts where the previous one ends; phone-tracking reaches end at their target as
        # seen at the segment's end, evaluated lazily (the phone path is only known when asked).
        for step in script.steps:
            self._segments.append((t, t + step.duration_s, step, P, posture))
            P = None  # resolved on demand
            if step.kind == "posture":
                posture = step.posture
            t += step.duration_s
        self._end_cache: dict[int, Skeleton] = {}

    @property
    def duration_s(self) -> float:
        return self.script.duration_s

    def present(self, t: float) -> bool:
        """False once a ``leave`` step has finished."""
        return not any(step.kind == "leave" and t >= t1 for _, t1, step, _, _ in self._segments)

    def _start_of(self, index: int, phone: PhoneFn | None) -> Skeleton:
        P = self._segments[index][3]
        if P is not None:
            return P
        if index not in self._end_cache:
            t0, t1, *_ = self._segments[index - 1]
            self._end_cache[index] = self._evaluate(index - 1, t1, phone)
        return self._end_cache[index]

    def _evaluate(self, index: int, t: float, phone: PhoneFn | None) -> Skeleton:
        t0, t1, step, _, posture = self._segments[index]
        P0 = self._start_of(index, phone)
        s = min_jerk((t - t0) / (t1 - t0))
        out = {k: v.copy() for k, v in P0.items()}
        if step.kind == "hold":
            return out
        if step.kind in ("step", "leave"):
            yaw = self.script.placement.yaw
            facing = np.array([np.cos(yaw), np.sin(yaw), 0.0])
            left = np.array([-np.sin(yaw), np.cos(yaw), 0.0])
            offset = facing * step.distance_m if step.kind == "step" else left * (step.distance_m or 2.5)
            for k in out:
                out[k] = out[k] + s * offset
            return out
        if step.kind in ("posture", "retract"):
            target_posture = step.posture if step.kind == "posture" else posture
            ref = skeleton(target_posture, placement=self.script.placement)
            shift = P0["pelvis"] - ref["pelvis"]  # keep where the body has stepped to
            P1 = {k: v + shift for k, v in ref.items()}
            for tag in ("left", "right"):
                _blend_arm(P0, P1, tag, s, out)
            return out
        # reach
        tag = step.hand
        if isinstance(step.target, str):
            if phone is None:
                raise SceneError("a reach towards the phone needs the phone's position: pass phone=callable(t)")
            goal = np.asarray(phone(min(t, t1)), dtype=float)
        else:
            goal = np.asarray(step.target, dtype=float)
        S = P0[f"shoulder_{tag}"]
        tip0 = P0[f"hand_tip_{tag}"]
        goal = goal - step.stop_short_m * _unit(goal - S, np.array([1.0, 0.0, 0.0]))
        tip = tip0 + s * (goal - tip0)
        hint = P0[f"elbow_{tag}"] - S
        e0, w0, t0_ = _arm_ik(S, tip0, hint)
        e, w, tp = _arm_ik(S, tip, hint)
        fade = 1.0 - s
        out[f"elbow_{tag}"] = e + fade * (P0[f"elbow_{tag}"] - e0)
        out[f"wrist_{tag}"] = w + fade * (P0[f"wrist_{tag}"] - w0)
        out[f"hand_tip_{tag}"] = tp + fade * (tip0 - t0_)
        return out

    def skeleton(self, t: float, *, phone: PhoneFn | None = None) -> Skeleton:
        """World positions (3,) of the tracked body points at time t (seconds); {} once the person has left.

        ``phone(t) -> (3,)`` gives the phone's world position for reaches that target it.
        """
        if not self.present(t):
            return {}
        if not self._segments:
            out = {k: v.copy() for k, v in skeleton(self.script.posture, placement=self.script.placement).items()}
        else:
            index = len(self._segments) - 1
            for i, (_t0, t1, *_rest) in enumerate(self._segments):
                if t < t1:
                    index = i
                    break
            out = self._evaluate(index, max(t, 0.0), phone)
        if self.script.sway_m > 0:
            a = self.script.sway_m
            sway = a * np.array(
                [np.sin(2 * np.pi * 0.2 * t + self._phase[0]), np.sin(2 * np.pi * 0.27 * t + self._phase[1]), 0.0]
            )
            for k in UPPER_BODY:
                out[k] = out[k] + sway
        return out

    def shapes(self, t: float, *, phone: PhoneFn | None = None) -> tuple[Capsule | Sphere, ...]:
        """The person's capsules and head sphere at time t; () once the person has left."""
        pts = self.skeleton(t, phone=phone)
        return body_shapes(pts) if pts else ()
