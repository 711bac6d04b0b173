"""One frozen config dataclass per planner, with OMPL's parameter names and defaults.

Planner names are OMPL's (``RRT``, ``RRTConnect``, ``KPIECE1``, ``PRM``, ``SPARS``, ...), matched without
regard to case; the paper's names are aliases (``KPIECE`` -> ``KPIECE1``). ``range = 0`` means OMPL's
default (a fraction of the space's maximum extent chosen by the planner's setup).

``termination`` decides when planners that keep improving stop: ``"first_solution"`` (default; what a
user waiting for the robot wants) or ``"time_limit"`` (OMPL's and MoveIt's default for PRM and the
asymptotically optimal planners: they grow until the time limit — the paper's PRM ≈ 10 s).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

from hrieval.errors import PlanningError, unknown_name

Termination = Literal["first_solution", "time_limit"]


@dataclass(frozen=True)
class WorkBudget:
    """A planner run's work budget: repeatable plans under any machine load.

    OMPL stops a planner by wall clock (the time limit), so a planner that grows until its limit (PRM with
    ``termination = "time_limit"``, RRT* ...) or one that fails to solve does a different amount of work, and
    gives a different plan, on a loaded machine. With a budget the planner also stops after ``states``
    states checked by the collision checker (single validity checks plus the states of every motion check):
    the same seed and budget give the same plan under any load, as long as the budget is reached before
    the time limit (which stays a safety cap).
    """

    states: int
    """States checked (validity + motion) per planner solve, >= 1."""

    def __post_init__(self) -> None:
        if isinstance(self.states, bool) or not isinstance(self.states, int) or self.states < 1:
            raise PlanningError(f"budget states must be an integer >= 1; got {self.states!r}")

    def to_dict(self) -> dict[str, int]:
        return {"states": self.states}


@dataclass(frozen=True)
class PlannerConfig:
    """Base of the planner configs. ``settings()`` is what gets stored with every run."""

    planner: ClassVar[str] = ""
    multi_query: ClassVar[bool] = False

    def settings(self) -> dict[str, Any]:
        return {"planner": self.planner, **dataclasses.asdict(self)}


@dataclass(frozen=True)
class RRTConfig(PlannerConfig):
    planner: ClassVar[str] = "RRT"
    range: float = 0.0
    """Maximum extension length, rad (0: OMPL default, 0.2 × max extent)."""
    goal_bias: float = 0.05
    """Probability of sampling the goal."""


@dataclass(frozen=True)
class RRTConnectConfig(PlannerConfig):
    planner: ClassVar[str] = "RRTConnect"
    range: float = 0.0
    """Maximum extension length, rad (0: OMPL default)."""


@dataclass(frozen=True)
class KPIECE1Config(PlannerConfig):
    planner: ClassVar[str] = "KPIECE1"
    range: float = 0.0
    """Maximum extension length, rad (0: OMPL default)."""
    goal_bias: float = 0.05
    border_fraction: float = 0.9
    """Fraction of expansions spent on border cells."""
    failed_expansion_score_factor: float = 0.5
    min_valid_path_fraction: float = 0.5
    projection: tuple[int, ...] = (0, 1)
    """Joints the discretisation projects onto (MoveIt's UR config: shoulder_pan, shoulder_lift)."""


@dataclass(frozen=True)
class BKPIECE1Config(PlannerConfig):
    planner: ClassVar[str] = "BKPIECE1"
    range: float = 0.0
    border_fraction: float = 0.9
    failed_expansion_score_factor: float = 0.5
    min_valid_path_fraction: float = 0.5
    projection: tuple[int, ...] = (0, 1)


@dataclass(frozen=True)
class LBKPIECE1Config(PlannerConfig):
    planner: ClassVar[str] = "LBKPIECE1"
    range: float = 0.0
    border_fraction: float = 0.9
    min_valid_path_fraction: float = 0.5
    projection: tuple[int, ...] = (0, 1)


@dataclass(frozen=True)
class PRMConfig(PlannerConfig):
    planner: ClassVar[str] = "PRM"
    multi_query: ClassVar[bool] = True
    max_nearest_neighbors: int = 10
    termination: Termination = "first_solution"


@dataclass(frozen=True)
class PRMstarConfig(PlannerConfig):
    planner: ClassVar[str] = "PRMstar"
    multi_query: ClassVar[bool] = True
    termination: Termination = "first_solution"


@dataclass(frozen=True)
class SPARSConfig(PlannerConfig):
    planner: ClassVar[str] = "SPARS"
    multi_query: ClassVar[bool] = True
    stretch_factor: float = 3.0
    """t of the spanner: sparse paths are within t × the dense path length (+4δ)."""
    sparse_delta_fraction: float = 0.25
    """Visibility range of sparse guards, as a fraction of the max extent."""
    dense_delta_fraction: float = 0.001
    """Dense-graph interface distance, as a fraction of the max extent."""
    max_failures: int = 1000
    """Consecutive samples that add nothing before construction stops."""
    termination: Termination = "first_solution"
    """``time_limit``: build on until the time limit or ``max_failures`` (OMPL 2.x and MoveIt; the paper's ~10 s)."""


@dataclass(frozen=True)
class RRTstarConfig(PlannerConfig):
    planner: ClassVar[str] = "RRTstar"
    range: float = 0.0
    goal_bias: float = 0.05
    rewire_factor: float = 1.1
    termination: Termination = "first_solution"


@dataclass(frozen=True)
class InformedRRTstarConfig(RRTstarConfig):
    planner: ClassVar[str] = "InformedRRTstar"


@dataclass(frozen=True)
class SORRTstarConfig(RRTstarConfig):
    planner: ClassVar[str] = "SORRTstar"


@dataclass(frozen=True)
class AORRTCConfig(PlannerConfig):
    """AORRTC (hrieval.planning.aorrtc: OMPL 2.0.1's C++ one is broken, see docs/planners.md)."""

    planner: ClassVar[str] = "AORRTC"
    range: float = 0.0
    """Maximum extension length, rad (0: OMPL default, 0.2 × max extent)."""
    termination: Termination = "first_solution"
    max_resample_attempts: int = 100
    """Cost-resampling draws per new vertex (OMPL's maxResampleAttempts_)."""
    max_internal_vertices: int = 10_000
    """Tree vertices at which a search without a path restarts, raised by as much per restart (OMPL's)."""
    max_internal_samples: int = 10_000_000
    """Samples at which a search without a path restarts, raised by as much per restart (OMPL's)."""


@dataclass(frozen=True)
class BITstarConfig(PlannerConfig):
    planner: ClassVar[str] = "BITstar"
    samples_per_batch: int = 100
    rewire_factor: float = 1.1
    termination: Termination = "first_solution"


@dataclass(frozen=True)
class FMTConfig(PlannerConfig):
    planner: ClassVar[str] = "FMT"
    num_samples: int = 1000
    """Samples drawn in the single batch."""
    nearest_k: bool = True
    radius_multiplier: float = 1.1


@dataclass(frozen=True)
class BFMTConfig(FMTConfig):
    planner: ClassVar[str] = "BFMT"


CONFIGS: dict[str, type[PlannerConfig]] = {
    c.planner: c
    for c in (
        RRTConfig,
        RRTConnectConfig,
        KPIECE1Config,
        BKPIECE1Config,
        LBKPIECE1Config,
        PRMConfig,
        PRMstarConfig,
        SPARSConfig,
        RRTstarConfig,
        InformedRRTstarConfig,
        SORRTstarConfig,
        AORRTCConfig,
        BITstarConfig,
        FMTConfig,
        BFMTConfig,
    )
}
PLANNERS: tuple[str, ...] = tuple(CONFIGS)
ALIASES = {
    "KPIECE": "KPIECE1",
    "BKPIECE": "BKPIECE1",
    "LBKPIECE": "LBKPIECE1",
    "RRT*": "RRTstar",
    "PRM*": "PRMstar",
    "BIT*": "BITstar",
}
#: The planners of the paper, plus MoveIt's default.
PAPER_PLANNERS: tuple[str, ...] = ("RRT", "KPIECE1", "SPARS", "PRM", "RRTConnect")


def resolve_planner(name: str) -> str:
    """OMPL's planner name for ``name`` (case-insensitive, paper aliases accepted)."""
    lookup = {n.lower(): n for n in PLANNERS} | {a.lower(): n for a, n in ALIASES.items()}
    key = name.strip().lower().removeprefix("geometric_")
    if key not in lookup:
        raise PlanningError(unknown_name("planner", name, list(PLANNERS) + list(ALIASES)))
    return lookup[key]


def planner_config(name: str, **overrides: Any) -> PlannerConfig:
    """The config of planner ``name`` with fields overridden; unknown fields are an error listing valid ones."""
    cls = CONFIGS[resolve_planner(name)]
    fields = {f.name for f in dataclasses.fields(cls)}
    bad = sorted(set(overrides) - fields)
    if bad:
        raise PlanningError(
            f"planner {cls.planner} has no parameter(s) {', '.join(bad)}; valid: {', '.join(sorted(fields)) or 'none'}"
        )
    return cls(**overrides)
