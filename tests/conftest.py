"""Shared fixtures: the UR3 + phone model and the E1-E3 setups are built once per test session."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("NB_LEAK_CHECK", "0")


@pytest.fixture(scope="session")
def ur3():
    from hrieval.robot.model import load_robot

    return load_robot("ur3")


@pytest.fixture(scope="session")
def ur3_spheres(ur3):
    from hrieval.robot.spheres import phone_at_tool0, robot_spheres

    return robot_spheres(ur3, attached=(phone_at_tool0(),))


@pytest.fixture(scope="session")
def setups():
    from hrieval.planning.experiment import setup_experiment

    cache: dict[str, object] = {}

    def get(name: str):
        if name not in cache:
            cache[name] = setup_experiment(name)
        return cache[name]

    return get
