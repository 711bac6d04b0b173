"""Shared builders for the perception tests: robot + phone, a table-only checker at 2 cm, a renderer."""

from __future__ import annotations

from functools import cache

import numpy as np

from hrieval.collision.checker import CollisionChecker
from hrieval.perception.camera import CameraModel
from hrieval.perception.render import SceneRenderer
from hrieval.robot.model import load_robot
from hrieval.robot.spheres import phone_at_tool0, robot_spheres
from hrieval.scene.shapes import Box
from hrieval.scene.world import Table, World

HOME = np.array([0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0])
#: A free pose with the arm up and the phone towards the person.
UP = np.array([0.0, -1.2, 0.9, -1.2, -1.5708, 0.0])
FLOOR = Box("floor", np.array([0.5, 0.0, -0.76]), np.array([4.0, 4.0, 0.01]))
#: The lab's wall behind the scene, within the sensor's range (rays that return nothing clear nothing).
WALL = Box("wall", np.array([0.5, 1.6, 0.5]), np.array([4.0, 0.01, 2.0]))


@cache
def robot():
    model = load_robot("ur3")
    return model, robot_spheres(model, attached=(phone_at_tool0(),))


def checker(extra=(), resolution: float = 0.02) -> CollisionChecker:
    model, spheres = robot()
    return CollisionChecker(model, spheres, World((Table().shape(), *extra)), resolution=resolution)


@cache
def shared_checker() -> CollisionChecker:
    return checker()


def camera(mode: str = "NFOV_UNBINNED") -> CameraModel:
    return CameraModel.azure_kinect(mode)


def renderer(cam: CameraModel, *, with_robot: bool = True) -> SceneRenderer:
    model, spheres = robot()
    return SceneRenderer(
        cam,
        model=model if with_robot else None,
        attached=spheres.attached if with_robot else (),
        static_shapes=(Table().shape(), FLOOR, WALL),
    )
