"""Batched forward kinematics over (N, dof) joint arrays.

Each link pose is ``root_T_link = root_T_parent · parent_T_link(origin) · joint(q)``. The data layout is
chosen for many states per call: a rotation is stored column-major as ``Rc[k, i, n] = R_n[i, k]`` (3, 3, N)
and a translation as (3, N). Every column of every rotation is then a contiguous (3, N) block, and
``C @ Rc.reshape(3, 3N)`` places all of a link's sphere centres (C: (S, 3)) for all states in one BLAS call.
Constant joint origins whose
rotation is a signed permutation (every UR joint: identity or ±90° about an axis) are applied as column
shuffles, and rotations about a coordinate axis as two-column updates, so one link costs a handful of
vectorised operations instead of a (N, 4, 4) matrix product.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hrieval.robot.model import RobotModel


@dataclass(frozen=True)
class _LinkStep:
    index: int
    parent: int
    perm: np.ndarray | None  # column permutation for a signed-permutation origin rotation
    sign: np.ndarray | None  # column signs for it
    rot: np.ndarray | None  # general (3, 3) origin rotation, when not a signed permutation
    identity_rot: bool
    trans: np.ndarray  # (3,) origin translation in the parent frame
    trans_nz: tuple[int, ...]  # its non-zero components
    joint: int  # index into q, -1 if fixed
    axis_code: int  # 0/1/2 for ±x/y/z, -1 for a general axis
    axis_sign: float
    axis: np.ndarray
    prismatic: bool


@dataclass(frozen=True)
class StepTable:
    """A chain of fixed and coordinate-axis revolute steps as arrays (:meth:`Kinematics.step_table`): per step,
    in order, the link, its parent, its joint (-1 fixed), axis code (0/1/2: x/y/z) and sign, whether its origin
    rotation is a signed permutation and that permutation and its signs (identity otherwise), the origin
    translation and which of its components are non-zero; then the root link and the number of links."""

    index: NDArray[np.int64]
    parent: NDArray[np.int64]
    joint: NDArray[np.int64]
    code: NDArray[np.int64]
    axis_sign: NDArray[np.float64]
    has_perm: NDArray[np.bool_]
    perm: NDArray[np.int64]
    sign: NDArray[np.float64]
    trans: NDArray[np.float64]
    trans_mask: NDArray[np.bool_]
    root: int
    links: int


def _fast_step(st: _LinkStep) -> bool:
    """Whether a step is fixed or revolute about a coordinate axis, with an identity or signed-permutation
    origin rotation (what :meth:`Kinematics.step_table` covers)."""
    if not (st.identity_rot or st.perm is not None):
        return False
    return st.joint < 0 or not (st.prismatic or st.axis_code < 0)


def _origin_rotation(st: _LinkStep, Rp: np.ndarray, dtype: type) -> np.ndarray:
    """R_parent · R_origin (3, 3, N) of a step whose joint is not fused with its origin in the fast path."""
    if st.identity_rot:
        return Rp
    if st.perm is not None:
        assert st.sign is not None  # perm and sign are set together
        permuted: np.ndarray = Rp[st.perm] * st.sign.astype(dtype)[:, None, None]
        return permuted
    assert st.rot is not None  # neither identity nor a signed permutation
    rotated: np.ndarray = np.einsum("kin,kj->jin", Rp, st.rot.astype(dtype))
    return rotated


def _signed_permutation(R: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """If R has one ±1 per column (within 1e-9): (perm, sign) with R_parent @ R == R_parent[:, perm] * sign."""
    rounded = np.round(R)
    if not np.allclose(R, rounded, atol=1e-9) or not np.all(np.abs(rounded).sum(axis=0) == 1):
        return None
    perm = np.argmax(np.abs(rounded), axis=0)
    sign = rounded[perm, np.arange(3)]
    return perm, sign


def _axis_code(axis: np.ndarray) -> tuple[int, float]:
    for k in range(3):
        if abs(abs(axis[k]) - 1.0) < 1e-12:
            return k, float(np.sign(axis[k]))
    return -1, 1.0


class Kinematics:
    """Forward kinematics for a subset of links (their ancestors are computed, nothing else).

    ``forward(q)`` returns ``(Rc, p)``: dicts from link index to column-major (3, 3, N) rotations
    (``Rc[k, i, n]`` is component i of column k) and (3, N) positions of ``root_T_link``.
    """

    def __init__(self, model: RobotModel, links: Sequence[str] | None = None) -> None:
        self.model = model
        wanted = range(len(model.link_names)) if links is None else [model.link_index(n) for n in links]
        needed: set[int] = set()
        for i in wanted:
            while i >= 0 and i not in needed:
                needed.add(i)
                i = int(model.link_parent[i])
        self._steps: list[_LinkStep] = []
        for i in sorted(needed):  # topological order: parents have smaller indices
            parent = int(model.link_parent[i])
            if parent < 0:
                continue
            T = model.parent_T_link[i]
            R0 = T[:3, :3]
            identity = bool(np.allclose(R0, np.eye(3), atol=1e-12))
            sp = None if identity else _signed_permutation(R0)
            code, sign = _axis_code(model.joint_axis[i])
            self._steps.append(
                _LinkStep(
                    index=i,
                    parent=parent,
                    perm=None if sp is None else sp[0],
                    sign=None if sp is None else sp[1],
                    rot=None if identity or sp is not None else R0.copy(),
                    identity_rot=identity,
                    trans=T[:3, 3].copy(),
                    trans_nz=tuple(int(k) for k in np.flatnonzero(np.abs(T[:3, 3]) > 0)),
                    joint=int(model.link_joint[i]),
                    axis_code=code,
                    axis_sign=sign,
                    axis=model.joint_axis[i].copy(),
                    prismatic=bool(model.joint_prismatic[i]),
                )
            )
        self._root = int(np.flatnonzero(model.link_parent < 0)[0])

    def forward(
        self, q: np.ndarray, *, dtype: type = np.float64
    ) -> tuple[dict[int, np.ndarray], dict[int, np.ndarray]]:
        """Poses of the needed links for q (N, dof): column-major rotations (3, 3, N), positions (3, N).

        ``dtype=np.float32`` halves the memory traffic for collision checking (1e-7 relative error).
        """
        n = q.shape[0]
        R: dict[int, np.ndarray] = {self._root: np.broadcast_to(np.eye(3, dtype=dtype)[:, :, None], (3, 3, n))}
        p: dict[int, np.ndarray] = {self._root: np.zeros((3, n), dtype=dtype)}
        qT: np.ndarray = np.ascontiguousarray(q.T, dtype=dtype)
        cos_sin: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        for st in self._steps:
            Rp, pp = R[st.parent], p[st.parent]
            # Origin translation in the parent frame: p = p_parent + R_parent @ t.
            pos = pp
            for k in st.trans_nz:
                pos = pos + Rp[k] * dtype(st.trans[k])
            revolute = st.joint >= 0 and not st.prismatic and st.axis_code >= 0
            if revolute and (st.identity_rot or st.perm is not None):
                # Signed-permutation origin fused with the rotation about a coordinate axis.
                if st.joint not in cos_sin:
                    cos_sin[st.joint] = (np.cos(qT[st.joint]), np.sin(qT[st.joint]))
                c, s = cos_sin[st.joint]
                rot = _rotate_permuted(Rp, st.perm, st.sign, c, s, st.axis_sign, st.axis_code)
                R[st.index], p[st.index] = rot, pos
                continue
            rot = _origin_rotation(st, Rp, dtype)
            if st.joint >= 0:
                if st.prismatic:
                    pos = pos + np.einsum("kin,k->in", rot, st.axis.astype(dtype)) * qT[st.joint]
                else:
                    if st.joint not in cos_sin:
                        cos_sin[st.joint] = (np.cos(qT[st.joint]), np.sin(qT[st.joint]))
                    c, s = cos_sin[st.joint]
                    rot = np.einsum("kin,jkn->jin", rot, _rodrigues(st.axis, c, s))
            R[st.index], p[st.index] = rot, pos
        return R, p

    def step_table(self) -> StepTable | None:
        """The chain as arrays, for a compiled forward pass that repeats :meth:`forward`'s float64 operations
        one for one (:func:`hrieval.collision.clearance_bounds.link_poses`); None if some step is not of the
        fast kind (fixed, or revolute about a coordinate axis, with an identity or signed-permutation origin)."""
        rows = self._steps
        if not all(_fast_step(st) for st in rows):
            return None
        mask = np.zeros((len(rows), 3), dtype=np.bool_)
        for r, st in enumerate(rows):
            mask[r, list(st.trans_nz)] = True
        return StepTable(
            index=np.array([st.index for st in rows], dtype=np.int64),
            parent=np.array([st.parent for st in rows], dtype=np.int64),
            joint=np.array([st.joint for st in rows], dtype=np.int64),
            code=np.array([max(st.axis_code, 0) for st in rows], dtype=np.int64),
            axis_sign=np.array([st.axis_sign for st in rows], dtype=np.float64),
            has_perm=np.array([st.perm is not None for st in rows], dtype=np.bool_),
            perm=np.array([st.perm if st.perm is not None else (0, 1, 2) for st in rows], dtype=np.int64).reshape(
                -1, 3
            ),
            sign=np.array(
                [st.sign if st.sign is not None else (1.0, 1.0, 1.0) for st in rows], dtype=np.float64
            ).reshape(-1, 3),
            trans=np.array([st.trans for st in rows], dtype=np.float64).reshape(-1, 3),
            trans_mask=mask,
            root=self._root,
            links=len(self.model.link_names),
        )

    def poses(self, q: np.ndarray, links: Sequence[str]) -> np.ndarray:
        """(N, len(links), 4, 4) float64 ``root_T_link`` for q (N, dof)."""
        q = self.model.check_joint_array(q)
        R, p = self.forward(q)
        idx = [self.model.link_index(n) for n in links]
        out = np.zeros((q.shape[0], len(idx), 4, 4))
        for k, i in enumerate(idx):
            out[:, k, :3, :3] = np.transpose(R[i], (2, 1, 0))
            out[:, k, :3, 3] = p[i].T
        out[:, :, 3, 3] = 1.0
        return out


def _rotate_permuted(
    R: np.ndarray,
    perm: np.ndarray | None,
    sign: np.ndarray | None,
    c: np.ndarray,
    s: np.ndarray,
    axis_sign: float,
    code: int,
) -> np.ndarray:
    """R @ P @ Rot(±e_code, q) for column-major R (3, 3, N), P a signed permutation (None: identity).

    Column m of R @ P is ``sign[m] * R[perm[m]]``; the rotation about axis ``code`` then mixes columns
    i, j (cyclic after ``code``): e_i -> c e_i + s e_j, e_j -> -s e_i + c e_j, with s negated for a
    negative axis. Written straight into the output, with no permuted intermediate.
    """
    i, j = _CYCLIC[code]
    if perm is None:
        ci, cj, ck = R[i], R[j], R[code]
        si = sj = sk = 1.0
    else:
        assert sign is not None  # given together with perm
        ci, cj, ck = R[perm[i]], R[perm[j]], R[perm[code]]
        si, sj, sk = float(sign[i]), float(sign[j]), float(sign[code])
    sj *= axis_sign  # s -> -s for a negative axis is the same as negating column j's weight on s
    si_s = si * axis_sign
    out = np.empty(R.shape, dtype=R.dtype)
    oi, oj = out[i], out[j]
    np.multiply(ci, c, out=oi)
    if si != 1.0:
        oi *= si
    tmp = cj * s
    if sj == 1.0:
        oi += tmp
    else:
        oi -= tmp
    np.multiply(cj, c, out=oj)
    if sj * axis_sign != 1.0:
        oj *= sj * axis_sign
    np.multiply(ci, s, out=tmp)
    if si_s == 1.0:
        oj -= tmp
    else:
        oj += tmp
    if sk == 1.0:
        out[code] = ck
    else:
        np.negative(ck, out=out[code])
    return out


_CYCLIC = {0: (1, 2), 1: (2, 0), 2: (0, 1)}


def _rodrigues(axis: np.ndarray, c: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Column-major (3, 3, N) rotation about a unit axis: c I + s [a]x + (1 - c) a a^T (stored as its transpose)."""
    x, y, z = axis
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    aa = np.outer(axis, axis)
    R: np.ndarray = np.eye(3)[:, :, None] * c + K.T[:, :, None] * s + aa[:, :, None] * (1.0 - c)
    return R
