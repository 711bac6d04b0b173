"""Inverse kinematics for a link pose (``tool0`` by default): analytic for UR arms, numerical otherwise.

Analytic: PyPI ``ur-analytic-ik`` (up to 8 closed-form solutions, ~15 µs). Its frame is the DH ``base``
frame, which is the URDF ``base_link`` rotated by pi about z; ``base_T_tool = diag(-1, -1, 1, 1) @
base_link_T_tool``. It uses the nominal DH parameters, which match the URDF exactly.

Numerical: batched damped least squares from many random restarts at once (finite-difference Jacobian on
batched forward kinematics), for any other URDF.

Every solver returns *all* solutions it finds inside the joint limits (angles shifted by ±2π where that
brings them inside), sorted by distance to a reference configuration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hrieval.robot.kinematics import Kinematics
from hrieval.robot.model import RobotModel

UR_JOINTS = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
_BASE_FLIP = np.diag([-1.0, -1.0, 1.0, 1.0])


@dataclass(frozen=True)
class IKSolutions:
    q: np.ndarray
    """(K, dof) float64 joint solutions inside the limits, closest to the reference first (K may be 0)."""
    residual: np.ndarray
    """(K,) float64 position error of each solution, metres."""


def wrap_into_limits(q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Every variant of each row shifted by multiples of 2π that lies inside [lower, upper] (M, dof)."""
    out = []
    for row in q:
        options = []
        for j, v in enumerate(row):
            cands = [v + k * 2 * np.pi for k in (-2, -1, 0, 1, 2)]
            cands = [c for c in cands if lower[j] - 1e-9 <= c <= upper[j] + 1e-9]
            options.append(cands)
        if any(len(o) == 0 for o in options):
            continue
        grids = np.meshgrid(*options, indexing="ij")
        out.append(np.stack([g.ravel() for g in grids], axis=1))
    if not out:
        return np.zeros((0, q.shape[1]))
    clipped: np.ndarray = np.clip(np.vstack(out), lower, upper)
    return clipped


def pose_error(kin: Kinematics, link: str, q: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position error (N,) metres and rotation angle error (N,) rad of ``link`` at q (N, dof) vs target (4, 4)."""
    T = kin.poses(q, [link])[:, 0]
    dp = np.linalg.norm(T[:, :3, 3] - target[:3, 3], axis=1)
    Rrel = np.einsum("nji,jk->nik", T[:, :3, :3], target[:3, :3])
    cos = np.clip((np.trace(Rrel, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
    return dp, np.arccos(cos)


class InverseKinematics:
    """IK of ``link`` for ``model``: analytic when the model is a UR arm of ur-analytic-ik, else numerical."""

    def __init__(self, model: RobotModel, *, link: str = "tool0", seed: int = 0, analytic: bool = True) -> None:
        self.model = model
        self.link = link
        model.link_index(link)
        self._kin = Kinematics(model, [link])
        self._rng = np.random.default_rng(seed)
        self._analytic = None
        if analytic and model.joint_names == UR_JOINTS and link == "tool0":
            import ur_analytic_ik

            variant = model.name.split("_")[0]
            self._analytic = getattr(ur_analytic_ik, variant, None)
            # The solver's frame is base_link's; a URDF may place base_link off its root (MBM's UR5: 0.9144 m up).
            base = Kinematics(model, ["base_link"]).poses(np.zeros((1, model.dof)), ["base_link"])[0, 0]
            self._root_to_dh = _BASE_FLIP @ np.linalg.inv(base)

    @property
    def analytic(self) -> bool:
        return self._analytic is not None

    def solve(self, target: np.ndarray, *, reference: np.ndarray | None = None, tol: float = 1e-5) -> IKSolutions:
        """All solutions for ``root_T_link`` = target (4, 4), sorted by L2 distance to ``reference`` (dof,)."""
        target = np.asarray(target, dtype=np.float64)
        if self._analytic is not None:
            raw = self._analytic.inverse_kinematics(self._root_to_dh @ target)
            q, dp = self._accept(
                np.array([np.asarray(s, dtype=float) for s in raw]).reshape(-1, self.model.dof), target, tol
            )
        else:
            # Random restarts converge to different solutions (or none): retry a bounded number of times.
            found_q, found_dp = [], []
            for _ in range(4):
                qa, da = self._accept(self._numerical(target), target, tol)
                found_q.append(qa)
                found_dp.append(da)
                if len(qa):
                    break
            q, dp = np.vstack(found_q), np.concatenate(found_dp)
        if len(q) == 0:
            return IKSolutions(np.zeros((0, self.model.dof)), np.zeros(0))
        ref = np.zeros(self.model.dof) if reference is None else np.asarray(reference, dtype=float)
        order = np.argsort(np.linalg.norm(q - ref, axis=1))
        q, dp = q[order], dp[order]
        # Drop duplicates (numerical restarts converge to the same solution).
        keep: list[int] = []
        for i in range(len(q)):
            if all(np.abs(q[i] - q[j]).max() > 1e-4 for j in keep):
                keep.append(i)
        return IKSolutions(q[keep], dp[keep])

    def _accept(self, q: np.ndarray, target: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
        """Rows of q that are finite, inside the limits (after ±2π shifts) and reach the target."""
        q = q[np.all(np.isfinite(q), axis=1)]
        q = wrap_into_limits(q, self.model.lower, self.model.upper)
        if len(q) == 0:
            return q, np.zeros(0)
        dp, dr = pose_error(self._kin, self.link, q, target)
        ok = (dp < max(tol, 1e-4)) & (dr < 1e-3)
        return q[ok], dp[ok]

    def _numerical(self, target: np.ndarray, restarts: int = 64, iters: int = 200) -> np.ndarray:
        """Damped least squares on ``restarts`` random seeds at once."""
        m = self.model
        dof = m.dof
        q = self._rng.uniform(m.lower, m.upper, size=(restarts, dof))
        eps = 1e-6
        lam = 1e-2
        for _ in range(iters):
            batch = np.concatenate([q[:, None, :], q[:, None, :] + eps * np.eye(dof)[None]], axis=1)
            T = self._kin.poses(batch.reshape(-1, dof), [self.link])[:, 0].reshape(restarts, dof + 1, 4, 4)
            err = _twist_error(T[:, 0], target)  # (R, 6)
            if np.all(np.linalg.norm(err, axis=1) < 1e-9):
                break
            J = np.stack(
                [(_twist_error(T[:, 0], target) - _twist_error(T[:, k + 1], target)) / eps for k in range(dof)], axis=2
            )  # (R, 6, dof): d(err)/dq with sign for a descent step
            JJt = J @ np.transpose(J, (0, 2, 1)) + lam * np.eye(6)
            step = np.transpose(J, (0, 2, 1)) @ np.linalg.solve(JJt, err[:, :, None])
            q = np.clip(q + step[:, :, 0], m.lower, m.upper)
        return q


def _twist_error(T: np.ndarray, target: np.ndarray) -> np.ndarray:
    """(N, 6) position and rotation-vector error of poses T (N, 4, 4) towards target (4, 4), world frame."""
    dp = target[:3, 3] - T[:, :3, 3]
    Rerr = target[:3, :3] @ np.transpose(T[:, :3, :3], (0, 2, 1))
    # Small-angle rotation vector from the skew part (good enough for a converging DLS).
    w = 0.5 * np.stack([Rerr[:, 2, 1] - Rerr[:, 1, 2], Rerr[:, 0, 2] - Rerr[:, 2, 0], Rerr[:, 1, 0] - Rerr[:, 0, 1]], 1)
    return np.concatenate([dp, w], axis=1)


def pose_matrix(position: np.ndarray, quaternion_xyzw: np.ndarray) -> np.ndarray:
    """(4, 4) pose from a position (3,) and a unit quaternion (x, y, z, w) as in geometry_msgs/Pose."""
    x, y, z, w = np.asarray(quaternion_xyzw, dtype=float) / np.linalg.norm(quaternion_xyzw)
    T = np.eye(4)
    T[:3, :3] = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]
    T[:3, 3] = position
    return T


def quaternion_xyzw(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) of a rotation matrix (3, 3)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(R).as_quat()
