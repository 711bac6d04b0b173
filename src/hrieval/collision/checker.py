"""Batched validity and clearance: (N, dof) joint states -> valid mask and clearance, in one call.

Robot and attached bodies are covered by spheres (:mod:`hrieval.robot.spheres`); the world is a signed
distance grid (:mod:`hrieval.scene.field`) covering everything the robot can reach. For sphere ``s`` with
centre ``c_s(q)`` and radius ``r_s`` the checker reads the grid at the nearest cell centre and reports

    clearance(q) = max(0, min_s [ grid(c_s(q)) - h·sqrt(3)/2 - r_s ])

which is a lower bound of the true robot-to-world distance (the spheres contain the links; the grid term is
a lower bound of the distance of the centre). A state is valid when that minimum is positive, it is within
the joint limits, and no two bodies that may collide overlap (self-collision: one enclosing capsule per
body, all body pairs at once through a vectorised segment-segment distance).

Links that never move (the base, on the table) are not checked against the world: their contact with the
table is part of the scene, as in MoveIt's allowed collision matrix. Links that only spin about the first
joint's axis (the UR's ``shoulder_link``, 8.6 cm above the table whatever q is) are checked for validity
but do not count for clearance: otherwise their constant distance to the table would be every path's
clearance (``clearance_ignore``).

``check`` runs the compiled kernel of :mod:`hrieval.collision.kernel` (numba) on the arrays laid out by
:mod:`hrieval.collision.layout` (moving frames only, z joint axes, sphere centres in grid units, spheres in
the order that rejects colliding states soonest); ``check_reference`` is the NumPy implementation of the
same model, kept as the reference the tests compare the kernel against.

Data layout of the NumPy path: sphere centres are produced directly in grid units, (S, 3, N), by one matrix
product per link
on the column-major rotations of :mod:`hrieval.robot.kinematics`, so one integer conversion and one ``take``
read the whole batch; index arithmetic is int32 and distances stay float32.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from hrieval.collision.kernel import PRIM_ROW, check_segment, check_states, pack
from hrieval.collision.kernel import check_motion as _check_motion
from hrieval.collision.layout import (
    compact_chain,
    greedy_order,
    motion_bounds,
    primitive_table,
    self_layout,
    world_clusters,
)
from hrieval.robot.kinematics import Kinematics
from hrieval.robot.model import RobotModel
from hrieval.robot.spheres import PairTable, RobotSpheres, SphereSet, static_links
from hrieval.scene.field import DistanceGrid, GridSpec
from hrieval.scene.world import World


@dataclass(frozen=True)
class CheckResult:
    valid: np.ndarray
    """(N,) bool."""
    clearance: np.ndarray
    """(N,) float64 metres; 0 where invalid."""


@dataclass(frozen=True)
class _LinkSpheres:
    link: int
    center: np.ndarray  # (S_l, 3) local centres (grid units for env spheres, metres for self)
    first: int  # index of the first sphere of this link in the stacked array
    count: int


def _group(spheres: SphereSet, keep: np.ndarray, scale: float) -> tuple[list[_LinkSpheres], np.ndarray]:
    groups, radii, start = [], [], 0
    for link in dict.fromkeys(spheres.link[keep].tolist()):
        sel = keep & (spheres.link == link)
        groups.append(_LinkSpheres(int(link), (spheres.center[sel] * scale).astype(np.float32), start, int(sel.sum())))
        radii.append(spheres.radius[sel])
        start += int(sel.sum())
    return groups, np.concatenate(radii) if radii else np.zeros(0)


def _capsule_ends(spheres: RobotSpheres) -> SphereSet:
    """The two end points of every capsule (rows 2i and 2i + 1 for capsule i) as radius-0 spheres of its link."""
    cap_link = spheres.body_link[spheres.capsule_body]
    return SphereSet(
        np.repeat(cap_link, 2),
        np.stack([spheres.capsule_a, spheres.capsule_b], axis=1).reshape(-1, 3),
        np.zeros(2 * len(cap_link)),
        tuple(spheres.bodies[b] for b in spheres.capsule_body for _ in range(2)),
    )


def _capsule_pairs(spheres: RobotSpheres) -> list[tuple[int, int]]:
    """Every (capsule of body a, capsule of body b) of the body pairs that may collide."""
    return [
        (int(i), int(j))
        for a, b in spheres.body_pairs
        for i in np.flatnonzero(spheres.capsule_body == a)
        for j in np.flatnonzero(spheres.capsule_body == b)
    ]


def _end_rows(ends: SphereSet, keep: np.ndarray, groups: list[_LinkSpheres]) -> dict[int, int]:
    """The stacked row (in ``_group``'s order, by link) of every kept end point of :func:`_capsule_ends`."""
    order = (
        np.concatenate([np.flatnonzero(keep & (ends.link == g.link)) for g in groups])
        if groups
        else np.zeros(0, dtype=np.int64)
    )
    return {int(o): k for k, o in enumerate(order)}


def reach_bounds(model: RobotModel, spheres: SphereSet) -> tuple[np.ndarray, np.ndarray]:
    """A box that contains every sphere for every joint state (a chain-length bound, not sampled).

    For a sphere on link k, its centre lies within ``sum |t_j| + |c|`` of the origin of the first moving
    link on its path from the root (t_j: joint-origin translations from there on, c: local centre).
    """
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    kin = Kinematics(model)
    R, p = kin.forward(np.zeros((1, model.dof)))
    for s in range(len(spheres)):
        chain = []
        i = int(spheres.link[s])
        while i >= 0:
            chain.append(i)
            i = int(model.link_parent[i])
        chain.reverse()
        moving = [i for i in chain if model.link_joint[i] >= 0]
        if not moving:
            c = R[chain[-1]][:, :, 0].T @ spheres.center[s] + p[chain[-1]][:, 0]
            lo, hi = np.minimum(lo, c - spheres.radius[s]), np.maximum(hi, c + spheres.radius[s])
            continue
        first = moving[0]
        anchor = p[first][:, 0]  # the first moving joint's origin does not move
        reach = sum(np.linalg.norm(model.parent_T_link[i][:3, 3]) for i in chain[chain.index(first) + 1 :])
        reach += np.linalg.norm(spheres.center[s]) + spheres.radius[s]
        lo, hi = np.minimum(lo, anchor - reach), np.maximum(hi, anchor + reach)
    return lo, hi


#: How far beyond the largest robot sphere a fitted grid reads distances exactly (m).
FIT_MARGIN_M = 0.10


def fitted_grid_box(
    reach_lo: np.ndarray,
    reach_hi: np.ndarray,
    world: tuple[np.ndarray, np.ndarray] | None,
    resolution: float,
    *,
    margin: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The box a distance grid needs when every sphere centre stays in the reach box: the reach box cut to the
    obstacles' bounding box grown by ``margin`` (and two cells). Lookups outside the grid are clamped to it per
    axis, which is conservative: on an axis where a centre lies outside the grid it lies beyond every obstacle's
    extent by more than ``margin`` (the grid's face is between them), so clamping it onto that face brings it no
    closer to any obstacle, and it reads at least ``margin`` less the grid's error: with ``margin`` above the
    largest sphere radius such a sphere is never called in contact, and every distance below ``margin`` is
    read inside the grid. The reach box itself when the world is empty or lies outside the reach on some axis."""
    if world is None:
        return reach_lo, reach_hi
    margin = margin + 2.0 * resolution
    lo = np.maximum(reach_lo, world[0] - margin)
    hi = np.minimum(reach_hi, world[1] + margin)
    if np.any(hi - lo < 2.0 * resolution):
        return reach_lo, reach_hi
    return lo, hi


#: The kernel's cluster arrays, empty: every world sphere looked up (:func:`hrieval.collision.kernel.pack`).
_NO_CLUSTERS: dict[str, Any] = {
    "env_grp": np.zeros(0, dtype=np.int64),
    "grp_link": np.zeros(0, dtype=np.int64),
    "grp_center": np.zeros((0, 3)),
    "grp_bound": np.zeros(0),
}


def _table_arrays(tables: tuple[PairTable, ...]) -> dict[str, Any]:
    """The kernel's pair-table arrays (``tab_*``): per table its joints, cells' lower edges and widths, cell
    counts, periodic axes, and its free cells as bits (cell i * n2 + j is bit c % 64 of word c // 64)."""
    starts, words = [0], []
    for t in tables:
        bits = np.packbits(np.ascontiguousarray(t.free, dtype=bool).ravel(), bitorder="little")
        bits = np.concatenate([bits, np.zeros(-len(bits) % 8, dtype=np.uint8)])
        words.append(bits.view(np.int64))
        starts.append(starts[-1] + len(words[-1]))
    return {
        "tab_lower": np.array([t.lower for t in tables], dtype=np.float64).reshape(-1, 2),
        "tab_step": np.array([t.step for t in tables], dtype=np.float64).reshape(-1, 2),
        "tab_joint": np.array([t.joints for t in tables], dtype=np.int64).reshape(-1, 2),
        "tab_count": np.array([t.count for t in tables], dtype=np.int64).reshape(-1, 2),
        "tab_periodic": np.array([t.periodic for t in tables], dtype=np.int64).reshape(-1, 2),
        "tab_start": np.array(starts, dtype=np.int64),
        "tab_bits": np.concatenate(words) if words else np.zeros(0, dtype=np.int64),
    }


def table_free_reference(table: PairTable, q: np.ndarray) -> np.ndarray:
    """(N,) bool: the cells of joint states q (N, dof) are free in ``table`` (NumPy; the kernel's rule)."""
    idx = []
    for k in range(2):
        n = table.count[k]
        j = table.joints[k]
        if j < 0:
            idx.append(np.zeros(len(q), dtype=np.int64))
            continue
        i = np.floor((q[:, j] - table.lower[k]) / table.step[k]).astype(np.int64)
        idx.append(np.mod(i, n) if table.periodic[k] else np.clip(i, 0, n - 1))
    free: np.ndarray = table.free[idx[0], idx[1]]
    return free


def checker_grid(
    model: RobotModel, spheres: RobotSpheres, env_keep: np.ndarray, world: World, resolution: float, *, fit: bool
) -> GridSpec:
    """The distance grid of a checker: the reach of the spheres ``env_keep`` selects (:func:`reach_bounds`) plus a
    cell, or with ``fit`` that reach cut to the obstacles (:func:`fitted_grid_box`: exact readings up to
    :data:`FIT_MARGIN_M` beyond the largest sphere, so no free sphere reads as touching)."""
    kept = SphereSet(
        spheres.fine.link[env_keep],
        spheres.fine.center[env_keep],
        spheres.fine.radius[env_keep],
        tuple(b for b, k in zip(spheres.fine.body, env_keep, strict=True) if k),
    )
    lo, hi = reach_bounds(model, kept)
    if fit:
        margin = float(kept.radius.max(initial=0.0)) + FIT_MARGIN_M
        lo, hi = fitted_grid_box(lo, hi, world.bounds(), resolution, margin=margin)
    return GridSpec.covering(lo - resolution, hi + resolution, resolution)


def first_joint_links(model: RobotModel) -> tuple[str, ...]:
    """Links moved only by the first actuated joint (rigidly attached to its child link)."""
    first = [i for i in range(len(model.link_names)) if model.link_joint[i] >= 0]
    if not first:
        return ()
    root_child = min(first, key=lambda i: model.link_joint[i])
    out = {root_child}
    for i in range(len(model.link_names)):
        j = i
        while j >= 0 and model.link_joint[j] < 0:
            j = int(model.link_parent[j])
        if j == root_child:
            out.add(i)
    return tuple(model.link_names[i] for i in sorted(out))


class CollisionChecker:
    """Validity and clearance of many joint states of ``model`` (with spheres) in ``world``."""

    def __init__(
        self,
        model: RobotModel,
        spheres: RobotSpheres,
        world: World,
        *,
        resolution: float = 0.015,
        padding: float = 0.0,
        clearance_ignore: tuple[str, ...] | None = None,
        fit_grid: bool = False,
        exact_primitives: bool = False,
        sphere_clusters: bool = True,
    ) -> None:
        """``fit_grid``: the distance grid covers only where the robot's reach and the obstacles overlap
        (:func:`fitted_grid_box`), not the whole reach: far fewer cells for a scene of a few small objects.

        ``exact_primitives``: in a world of boxes, cylinders, spheres and capsules only, a sphere that the grid
        calls touching (within its error bound, h·sqrt(3)/2) is measured exactly against those shapes, by
        states and motions alike (:func:`hrieval.collision.kernel.exact_world_distance`): a state a few
        millimetres from an object is valid, as in the exact geometry of the sphere model. Ignored (the grid
        alone, :attr:`exact_world` False) when the world has a mesh, and while a perceived field is set.

        ``sphere_clusters``: the world check skips the spheres whose cluster's one look-up shows they cannot
        touch (:func:`hrieval.collision.layout.world_clusters`): the same results as looking every sphere up
        (False, kept for comparisons), in fewer look-ups; off while a perceived field is set."""
        self.model = model
        self.spheres = spheres
        self.world = world
        self.padding = float(padding)
        # the pairs of a pair table are decided by it, not by their capsules
        tabled = {(t.body_a, t.body_b) for t in spheres.pair_tables}
        pairs = np.asarray(spheres.body_pairs, dtype=np.int64).reshape(-1, 2)
        keep = np.array([(int(a), int(b)) not in tabled for a, b in pairs], dtype=bool)
        self._capsule_model = replace(spheres, body_pairs=pairs[keep]) if tabled else spheres
        self.clearance_ignore = tuple(first_joint_links(model) if clearance_ignore is None else clearance_ignore)
        env_keep = self._env_layout(resolution, fit_grid)
        self._self_layout()
        links = {self.model.link_names[g.link] for g in self._env + self._cap_groups}
        self._kin = Kinematics(model, sorted(links))
        arrays = self._kernel_arrays(env_keep)
        if not sphere_clusters:
            arrays.update(_NO_CLUSTERS)
        self._grid_args = pack(arrays)
        # A perceived field is no distance function everywhere (it is "far" outside the map): every sphere
        # is looked up, no cluster bound, and a certified motion looks every sphere up at every state (no
        # horizons carried between states).
        self._field_args = pack({**arrays, **_NO_CLUSTERS, "horizons": [0.0]})
        prims = primitive_table(world.shapes) if exact_primitives else None
        self.exact_world = prims is not None
        self._exact_args = (
            pack({**arrays, "prim_kind": prims[0], "prim_f": prims[1]}) if prims is not None else self._grid_args
        )
        self._exact_active = self.exact_world  # off while a perceived field is set
        self._kernel_args = self._exact_args
        self._buf_valid = np.empty(256, dtype=np.bool_)
        self._buf_clear = np.empty(256)
        self._buf_q = np.empty((256, self.model.dof))
        self._jump = 2.0 * self._static.error_bound

    def _env_layout(self, resolution: float, fit_grid: bool) -> np.ndarray:
        """The world check's layout: the grid covering every reachable sphere (:func:`checker_grid`), and the
        spheres of the links that move, grouped by link (centres in grid units); returns which fine spheres
        those are."""
        model, fine = self.model, self.spheres.fine
        fixed = static_links(model)
        env_keep = np.array([int(li) not in fixed for li in fine.link])
        ignore_idx = {model.link_index(n) for n in self.clearance_ignore}
        self._env_counts = np.array([int(li) not in ignore_idx for li in fine.link[env_keep]])
        self._env_bodies = tuple(b for b, k in zip(fine.body, env_keep, strict=True) if k)
        self.spec = checker_grid(model, self.spheres, env_keep, self.world, resolution, fit=fit_grid)
        self._static = self.world.grid(self.spec)
        self._field = self._static
        self._flat = self._static.values.ravel()
        inv = 1.0 / resolution
        self._env, radii = _group(fine, env_keep, inv)
        self._env_margin = (radii + self._static.error_bound + self.padding)[:, None].astype(np.float32)
        # Centre in grid units + 0.5, so truncation to int is rounding to the nearest cell (all positive).
        self._offset = (-np.asarray(self.spec.origin) * inv + 0.5)[:, None].astype(np.float32)
        nx, ny, nz = self.spec.shape
        self._strides = (ny * nz, nz)
        self._inv = inv
        return env_keep

    def _self_layout(self) -> None:
        """The self-collision check's layout: the end points of every capsule of a body in a pair (as radius-0
        "spheres", grouped by link), and every capsule pair of those body pairs, tested in one vectorised call."""
        sp = self._capsule_model
        ends = _capsule_ends(sp)
        self._pairs = sp.body_pairs
        cap_pairs = _capsule_pairs(sp)
        used = sorted({i for pair in cap_pairs for i in pair})
        keep = np.zeros(len(ends.radius), dtype=bool)
        keep[[2 * i for i in used] + [2 * i + 1 for i in used]] = True
        self._cap_groups, _ = _group(ends, keep, 1.0)
        row = _end_rows(ends, keep, self._cap_groups)
        self._ia = np.array([row[2 * i] for i, _ in cap_pairs], dtype=np.int64)
        self._ja = np.array([row[2 * i + 1] for i, _ in cap_pairs], dtype=np.int64)
        self._ib = np.array([row[2 * j] for _, j in cap_pairs], dtype=np.int64)
        self._jb = np.array([row[2 * j + 1] for _, j in cap_pairs], dtype=np.int64)
        rad = sp.capsule_radius
        self._pair_r2 = np.array([(rad[i] + rad[j]) ** 2 for i, j in cap_pairs], dtype=np.float32)[:, None]
        self._self_links = {g.link for g in self._cap_groups}

    def _kernel_arrays(self, env_keep: np.ndarray) -> dict[str, Any]:
        """The kernel's arrays, laid out by :mod:`hrieval.collision.layout`, for ``kernel.pack``; no analytic
        obstacles (``prim_kind`` / ``prim_f`` empty: the grid alone)."""
        m, sp = self.model, self.spheres
        chain = compact_chain(m)
        env_model_link = sp.fine.link[env_keep]
        env_margin = sp.fine.radius[env_keep] + self._static.error_bound + self.padding
        # Rows of the environment spheres in the NumPy path's order (grouped by link), to rank them.
        rows = np.concatenate([np.flatnonzero(env_model_link == g.link) for g in self._env])
        sample = np.random.default_rng(0).uniform(m.lower, m.upper, (4096, m.dof))
        hit = self.sphere_distances(sample)[0] <= 0.0
        order = rows[greedy_order(hit)]
        metric = chain.to_anchor(env_model_link[order], sp.fine.center[env_keep][order])
        centre = metric * self._inv
        sl = self_layout(chain, self._capsule_model)
        env_link = chain.anchor[env_model_link[order]]
        mb = motion_bounds(chain, m, sl, env_link, metric)
        wc = world_clusters(env_link, centre, env_margin[order], 1.0 / self._inv)
        return {
            "lower": m.lower,
            "upper": m.upper,
            "parent": chain.parent,
            "R0": chain.R0,
            "t0": chain.t0,
            "joint": chain.joint,
            "prismatic": chain.prismatic,
            "env_link": env_link,
            "env_center": centre,
            "env_margin": env_margin[order],
            "env_counts": self._env_counts[order],
            "origin": np.asarray(self.spec.origin, dtype=np.float64),
            "inv_res": [self._inv],
            "shape": self.spec.shape,
            "cap_link": sl.cap_link,
            "cap_a": sl.cap_a,
            "cap_b": sl.cap_b,
            "cap_r": sl.cap_r,
            "cap_bound": sl.cap_bound,
            "body_link": sl.body_link,
            "body_center": sl.body_center,
            "body_radius": sl.body_radius,
            "body_cap_start": sl.body_cap_start,
            "pair_body_a": sl.pair_body_a,
            "pair_body_b": sl.pair_body_b,
            "pair_start": sl.pair_start,
            "pair_cap_a": sl.pair_cap_a,
            "pair_cap_b": sl.pair_cap_b,
            "env_reach": mb.env_reach,
            "pair_reach": mb.pair_reach,
            "cpair_reach": mb.cpair_reach,
            "horizons": [1.0],
            "env_exact": (env_margin - self._static.error_bound)[order],
            "prim_kind": np.zeros(0, dtype=np.int64),
            "prim_f": np.zeros((0, PRIM_ROW)),
            **_table_arrays(sp.pair_tables),
            "env_grp": wc.sphere_cluster,
            "grp_link": wc.link,
            "grp_center": wc.center,
            "grp_bound": wc.bound,
        }

    # -- world updates ------------------------------------------------------------------------------
    def set_dynamic_field(self, grid: DistanceGrid | None) -> None:
        """Add obstacles seen by perception (a grid with this checker's ``spec``); None removes them."""
        self._field = self._static if grid is None else self._static.minimum(grid)
        self._flat = self._field.values.ravel()
        # The analytic shapes do not know what perception saw: with a perceived field, the grid alone.
        self._exact_active = self.exact_world and grid is None
        self._kernel_args = self._exact_args if grid is None else self._field_args

    @property
    def field(self) -> DistanceGrid:
        return self._field

    # -- the batched call ---------------------------------------------------------------------------
    def check(self, q: np.ndarray) -> CheckResult:
        """Validity (N,) bool and clearance (N,) metres of joint states q (N, dof) (compiled kernel)."""
        q = np.ascontiguousarray(self.model.check_joint_array(q))
        valid = np.empty(len(q), dtype=np.bool_)
        clearance = np.empty(len(q))
        check_states(q, *self._kernel_args, self._flat, valid, clearance)
        return CheckResult(valid, clearance)

    def valid_one(self, q: np.ndarray) -> bool:
        """Validity of one state q (dof,) float64 (trusted shape): a planner's state validity check."""
        v = self._buf_valid[:1]
        check_states(q.reshape(1, -1), *self._kernel_args, self._flat, v, self._buf_clear[:0])
        return bool(v[0])

    def all_valid(self, q: np.ndarray) -> bool:
        """True when every row of q (N, dof) float64 (C-contiguous, trusted shape) is valid: the motion check."""
        n = len(q)
        if n > len(self._buf_valid):
            self._buf_valid = np.empty(2 * n, dtype=np.bool_)
            self._buf_clear = np.empty(2 * n)
        v = self._buf_valid[:n]
        check_states(q, *self._kernel_args, self._flat, v, self._buf_clear[:0])
        return bool(v.all())

    def segment_valid(self, qa: np.ndarray, qb: np.ndarray, inv_resolution: float) -> tuple[bool, int]:
        """Discrete check of qa -> qb (dof,) float64: every state qa + (qb - qa) * k / n, k = 1..n,
        n = max(1, ceil(|qb - qa| * inv_resolution)), valid; (all valid, n). One compiled call, states written
        to a buffer kept by the checker (no allocation per motion)."""
        q = self._buf_q
        ok, n = check_segment(
            qa, qb, inv_resolution, q, self._buf_valid, self._buf_clear, *self._kernel_args, self._flat
        )
        if n < 0:  # a longer motion than the buffers hold: grow them once, check again
            self._buf_q = np.empty((-2 * n, q.shape[1]))
            self._buf_valid = np.empty(-2 * n, dtype=np.bool_)
            self._buf_clear = np.empty(-2 * n)
            return self.segment_valid(qa, qb, inv_resolution)
        return ok, n

    def check_motion(
        self,
        qa: np.ndarray,
        qb: np.ndarray,
        *,
        max_step: float = 1.0,
        min_margin: float = 0.002,
    ) -> tuple[bool, int]:
        """Certified check of the straight motion qa -> qb (dof,): (free, states checked).

        Conservative advancement (see :func:`hrieval.collision.kernel.check_motion`): when it passes, every
        state between qa and qb passes :meth:`check` (so a path interpolated along certified motions is valid
        at every waypoint), and none touches the world or the robot itself in the sphere and capsule models,
        unlike a fixed-resolution check. World margins and self gaps at or below ``min_margin`` (metres) at
        the states it checks, and a sphere centre within 0.1 mm of a grid cell that reads as contact, count
        as contact.
        ``max_step`` caps each step as a fraction of the motion.
        """
        ok, n = _check_motion(
            np.ascontiguousarray(qa, dtype=np.float64),
            np.ascontiguousarray(qb, dtype=np.float64),
            float(min_margin),
            float(max_step),
            self._jump,
            *self._kernel_args,
            self._flat,
        )
        return bool(ok), int(n)

    def kernel_args(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(f64, i64, meta): the packed model the compiled kernels take now (:func:`hrieval.collision.kernel.pack`;
        with the field as set, :attr:`field`)."""
        f64, i64, meta = self._kernel_args
        return f64, i64, meta

    def motion_free(self, qa: np.ndarray, qb: np.ndarray) -> tuple[bool, int]:
        """:meth:`check_motion` with its default margins on trusted (dof,) float64 C-contiguous arrays (a motion
        validator's call): the compiled call and nothing around it."""
        return _check_motion(qa, qb, 0.002, 1.0, self._jump, *self._kernel_args, self._flat)

    def check_reference(self, q: np.ndarray) -> CheckResult:
        """The same as :meth:`check`, computed with NumPy (the reference implementation)."""
        q = self.model.check_joint_array(q)
        R, p = self._kin.forward(q, dtype=np.float32)
        env = self._env_distance(R, p)
        valid = (env > 0.0) & self.model.within_bounds(q)
        for t in self.spheres.pair_tables:
            valid &= table_free_reference(t, q)
        if len(self._pairs):
            # Self-collision only decides states that passed the world check (short-circuit "and").
            todo = np.flatnonzero(valid)
            if len(todo) == len(valid):
                valid &= ~self._self_collision(R, p)
            elif len(todo):
                sub_R = {k: v[:, :, todo] for k, v in R.items() if k in self._self_links}
                sub_p = {k: v[:, todo] for k, v in p.items() if k in self._self_links}
                valid[todo] = ~self._self_collision(sub_R, sub_p)
        return CheckResult(valid, np.where(valid, self._last_clearance, 0.0))

    def exact_free(self, q: np.ndarray) -> np.ndarray:
        """(N,) bool: the sphere and capsule model is free at q (N, dof) against the static world's exact
        signed distance (no grid): within the joint limits, every environment sphere clear of the world by
        more than its radius plus ``padding``, no self-collision.

        :meth:`check` is more conservative by up to the grid's error (h·sqrt(3)/2) per sphere: a state that
        passes :meth:`check` is free here, and the certified motion check guarantees both for every state
        between the ones it checks.
        """
        q = self.model.check_joint_array(q)
        centres = self.sphere_centres_world(q)  # (N, S, 3)
        d = self.world.signed_distance(centres.reshape(-1, 3)).reshape(centres.shape[:2])
        free: np.ndarray = (d - self.env_radii[None] - self.padding > 0.0).all(axis=1) & self.model.within_bounds(q)
        if len(self._pairs):
            R, p = self._kin.forward(q, dtype=np.float32)
            free &= ~self._self_collision(R, p)
        return free

    def _centres(
        self,
        groups: list[_LinkSpheres],
        R: dict[int, np.ndarray],
        p: dict[int, np.ndarray],
        scale: float,
        offset: np.ndarray | np.float32,
    ) -> np.ndarray:
        n = p[groups[0].link].shape[1]
        total = groups[-1].first + groups[-1].count
        out = np.empty((total, 3 * n), dtype=np.float32)
        for g in groups:
            block = out[g.first : g.first + g.count]
            np.matmul(g.center, R[g.link].reshape(3, 3 * n), out=block)
            block += (p[g.link] * np.float32(scale) + offset).reshape(1, 3 * n)
        centres: np.ndarray = out.reshape(total, 3, n)
        return centres

    def _env_distance(self, R: dict[int, np.ndarray], p: dict[int, np.ndarray]) -> np.ndarray:
        """(N,) min over environment spheres of grid distance - radius - grid error - padding."""
        G = self._centres(self._env, R, p, self._inv, self._offset)
        vals = self._flat.take(self._cells(G))
        vals -= self._env_margin
        if self._exact_active:  # exact_primitives: what the grid calls touching, exactly
            s_idx, n_idx = np.nonzero(vals <= 0.0)
            if len(s_idx):
                pts = (G[s_idx, :, n_idx].astype(np.float64) - self._offset[:, 0].astype(np.float64)) / self._inv
                exact = self.world.signed_distance(pts) - (self._env_margin[s_idx, 0] - self._static.error_bound)
                vals[s_idx, n_idx] = exact
        self._last_clearance = vals[self._env_counts].min(axis=0).astype(np.float64)
        env: np.ndarray = vals.min(axis=0).astype(np.float64)  # (N,) float64 for callers
        return env

    def _cells(self, G: np.ndarray) -> np.ndarray:
        """Flat grid indices of the nearest cells of centres G (S, 3, N) in grid units + 0.5, each axis clamped
        into the grid as the kernel does (a centre outside the grid reads the nearest border cell)."""
        idx = G.astype(np.int32)
        for axis, n in enumerate(self.spec.shape):
            np.clip(idx[:, axis], 0, n - 1, out=idx[:, axis])
        flat = idx[:, 0] * np.int32(self._strides[0])
        flat += idx[:, 1] * np.int32(self._strides[1])
        flat += idx[:, 2]
        return flat

    def _self_collision(self, R: dict[int, np.ndarray], p: dict[int, np.ndarray]) -> np.ndarray:
        """(N,) bool: some pair of body capsules overlaps (closest points of segments, Ericson 2005 §5.1.9)."""
        E = self._centres(self._cap_groups, R, p, 1.0, np.float32(0.0))  # (2B, 3, N) capsule end points
        p1, p2 = E[self._ia], E[self._ib]
        d1 = E[self._ja] - p1
        d2 = E[self._jb] - p2
        r = p1 - p2
        a = np.maximum((d1 * d1).sum(axis=1), 1e-12)
        e = np.maximum((d2 * d2).sum(axis=1), 1e-12)
        f = (d2 * r).sum(axis=1)
        c = (d1 * r).sum(axis=1)
        b = (d1 * d2).sum(axis=1)
        denom = a * e - b * b
        s = np.clip((b * f - c * e) / np.maximum(denom, 1e-12), 0.0, 1.0)
        s = np.where(denom > 1e-12, s, 0.0)
        t = (b * s + f) / e
        tc = np.clip(t, 0.0, 1.0)
        s = np.where(t == tc, s, np.clip((tc * b - c) / a, 0.0, 1.0))
        diff = r + d1 * s[:, None] - d2 * tc[:, None]
        diff *= diff
        hit: np.ndarray = (diff.sum(axis=1) < self._pair_r2).any(axis=0)
        return hit

    # -- diagnostics --------------------------------------------------------------------------------
    def sphere_distances(self, q: np.ndarray) -> tuple[np.ndarray, tuple[str, ...]]:
        """(N, S) per-sphere lower-bound distance to the world and the body of each sphere (for reports)."""
        q = self.model.check_joint_array(q)
        R, p = self._kin.forward(q, dtype=np.float32)
        G = self._centres(self._env, R, p, self._inv, self._offset)
        return (self._flat.take(self._cells(G)) - self._env_margin).T.astype(np.float64), self._env_bodies

    def sphere_centres_world(self, q: np.ndarray) -> np.ndarray:
        """(N, S, 3) world positions of the environment spheres (for rendering and the self filter)."""
        q = self.model.check_joint_array(q)
        R, p = self._kin.forward(q, dtype=np.float32)
        G = self._centres(self._env, R, p, self._inv, self._offset).astype(np.float64)  # grid units
        world = (G - self._offset.astype(np.float64)[None]) / self._inv
        return np.transpose(world, (2, 0, 1))

    @property
    def env_radii(self) -> np.ndarray:
        """(S,) radii of the environment spheres (same order as sphere_centres_world)."""
        radii: np.ndarray = self._env_margin[:, 0].astype(np.float64) - self._static.error_bound - self.padding
        return radii

    @property
    def env_bodies(self) -> tuple[str, ...]:
        """(S,) the body (link name, "phone", ...) of each environment sphere, in the order of :attr:`env_radii`."""
        return self._env_bodies

    def self_colliding(self, q: np.ndarray) -> np.ndarray:
        """(N,) bool: some pair of the robot's body capsules overlaps at q (N, dof) (the NumPy model of
        :meth:`check_reference`; the world is not looked at)."""
        q = self.model.check_joint_array(q)
        if not len(self._pairs):
            return np.zeros(len(q), dtype=bool)
        R, p = self._kin.forward(q, dtype=np.float32)
        return self._self_collision(R, p)
