"""Self filter: the robot and the phone must not enter the map as obstacles of their own.

The robot is covered by its conservative sphere model (:mod:`hrieval.robot.spheres`: every collision mesh
lies inside its link's spheres; the phone has its own). At the frame's joint state, every cell that a
sphere grown by ``padding_m`` touches (centre within ``r + padding + h sqrt(3)/2`` of the cell centre, so
any point of the padded sphere falls in a marked cell) takes no hits; cells whose centre lies inside a
sphere itself are the robot's own volume and are set free every frame (the robot is there, so nothing else
can be), so an obstacle remembered where the robot now is cannot block the robot. The padding absorbs depth
noise and the robot's motion during a frame. MoveIt's ``mesh_filter`` does the same with the link meshes
rendered into the depth image.

Unlike the checker, which leaves out links that never move, the filter uses every link: the base on the
table is seen by the camera too.
"""

from __future__ import annotations

import numpy as np

from hrieval.perception import kernels
from hrieval.robot.kinematics import Kinematics
from hrieval.robot.model import RobotModel
from hrieval.robot.spheres import RobotSpheres
from hrieval.scene.field import GridSpec


class SelfFilter:
    """Cells of the robot (and attached bodies) at a joint state, padded."""

    def __init__(self, model: RobotModel, spheres: RobotSpheres, *, padding_m: float = 0.03) -> None:
        self.model = model
        self.padding_m = float(padding_m)
        fine = spheres.fine
        self._center = fine.center
        self.radii = np.ascontiguousarray(fine.radius, dtype=np.float64)
        names = sorted({model.link_names[i] for i in np.unique(fine.link)})
        self._names = names
        self._slot = np.array([names.index(model.link_names[i]) for i in fine.link])
        self._kin = Kinematics(model, names)

    def centres(self, q: np.ndarray) -> np.ndarray:
        """(S, 3) float64 world centres of all spheres at joint state q (dof,)."""
        return self.centres_batch(np.asarray(q, dtype=np.float64).reshape(1, -1))[0]

    def centres_batch(self, q: np.ndarray) -> np.ndarray:
        """(N, S, 3) float64 world centres of all spheres at joint states q (N, dof)."""
        T = self._kin.poses(q, self._names)  # (N, L, 4, 4)
        Ts = T[:, self._slot]  # (N, S, 4, 4)
        return np.einsum("nsij,sj->nsi", Ts[:, :, :3, :3], self._center) + Ts[:, :, :3, 3]

    def mark(self, spec: GridSpec, q: np.ndarray, mask: np.ndarray) -> None:
        """Fill the flat uint8 ``mask`` of grid ``spec`` for joint state q (1 padded robot, 2 own volume)."""
        mask[:] = 0
        kernels.sphere_mask(
            self.centres(q),
            self.radii,
            self.padding_m,
            np.asarray(spec.origin, dtype=np.float64),
            float(spec.resolution),
            np.asarray(spec.shape, dtype=np.int64),
            mask,
        )
