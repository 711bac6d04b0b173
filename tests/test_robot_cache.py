"""The parsed-robot cache under $HRIEVAL_CACHE: same model as a parse, keyed by the files, no yourdfpy on a hit."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys

import numpy as np
import pytest

from hrieval.robot.kinematics import Kinematics
from hrieval.robot.model import load_robot, resolve_robot_path


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("HRIEVAL_CACHE", str(tmp_path / "cache"))
    load_robot.cache_clear()
    yield tmp_path / "cache"
    load_robot.cache_clear()


def _assert_same_model(a, b) -> None:
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and np.array_equal(x, y), f.name
        elif f.name == "collision":
            assert x.keys() == y.keys()
            for link in x:
                for g, h in zip(x[link], y[link], strict=True):
                    assert (g.kind, g.mesh_path, g.scale, g.size) == (h.kind, h.mesh_path, h.scale, h.size)
                    assert np.array_equal(g.link_T_geom, h.link_T_geom)
        else:
            assert x == y, f.name


def test_cached_model_equals_parsed_and_fk_is_identical(cache):
    parsed = load_robot("ur3", use_cache=False)
    assert not cache.exists()
    first = load_robot("ur3")  # parses and writes the cache
    files = list((cache / "robots").glob("*.pkl"))
    assert len(files) == 1
    load_robot.cache_clear()
    cached = load_robot("ur3")  # reads the cache
    _assert_same_model(parsed, first)
    _assert_same_model(parsed, cached)
    q = np.random.default_rng(3).uniform(-3, 3, (50, 6))
    ref = Kinematics(parsed).poses(q, ["tool0", "forearm_link"])
    assert np.array_equal(Kinematics(cached).poses(q, ["tool0", "forearm_link"]), ref)


def test_changed_urdf_is_parsed_again(cache, tmp_path):
    urdf = tmp_path / "robot.urdf"
    text = resolve_robot_path("ur3").read_text()
    urdf.write_text(text)
    a = load_robot(urdf)
    load_robot.cache_clear()
    urdf.write_text(text.replace('velocity="2.16"', 'velocity="1.5"', 1))
    b = load_robot(urdf)
    assert a.velocity_limit[0] == pytest.approx(2.16) and b.velocity_limit[0] == pytest.approx(1.5)
    assert len(list((cache / "robots").glob("*.pkl"))) == 2


def test_corrupt_cache_file_is_ignored(cache):
    load_robot("ur3")
    (path,) = (cache / "robots").glob("*.pkl")
    path.write_bytes(b"not a pickle")
    load_robot.cache_clear()
    _assert_same_model(load_robot("ur3"), load_robot("ur3", use_cache=False))


def test_a_cache_hit_imports_neither_yourdfpy_nor_trimesh(tmp_path):
    code = (
        "import sys\n"
        "from hrieval.robot.model import load_robot\n"
        "from hrieval.robot.spheres import phone_at_tool0, robot_spheres\n"
        "robot_spheres(load_robot('ur3'), attached=(phone_at_tool0(),))\n"
        "print(sorted({m.split('.')[0] for m in sys.modules} & {'yourdfpy', 'trimesh'}))\n"
    )
    env = {**os.environ, "HRIEVAL_CACHE": str(tmp_path / "cache")}
    cold = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    warm = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert cold.stdout.strip() == "['trimesh', 'yourdfpy']"  # the first run parses and fits
    assert warm.stdout.strip() == "[]"


@pytest.mark.slow  # ~5-20 s: fits the sphere model once
def test_a_fresh_install_reads_the_shipped_sphere_model_and_it_is_the_fit(cache):
    """The built-in scenarios' robot + phone need no sphere fit on a fresh install (hrieval/data/spheres): an
    empty cache reads the shipped model (nothing is fitted or written), and it is what the fit gives. If this
    fails after a change of the fit or its inputs, refit: empty $HRIEVAL_CACHE, run robot_spheres for the
    scenario, copy $HRIEVAL_CACHE/spheres/*.npz to src/hrieval/data/spheres/ (and delete the stale file)."""
    from hrieval.campaign.scenario import load_scenario
    from hrieval.robot.spheres import SHIPPED_DIR, robot_spheres

    sc = load_scenario("paper_static", check_reach=False)
    model = load_robot(sc.robot)
    attached = tuple(a.box() for a in sc.attached)
    shipped = robot_spheres(model, attached=attached)
    assert not (cache / "spheres").exists(), "no shipped sphere model for paper_static: refit (see the docstring)"
    fitted = robot_spheres(model, attached=attached, use_cache=False)
    for f in ("link", "center", "radius"):
        assert np.array_equal(getattr(shipped.fine, f), getattr(fitted.fine, f)), f
    assert shipped.fine.body == fitted.fine.body
    for f in ("capsule_body", "capsule_a", "capsule_b", "capsule_radius"):
        assert np.array_equal(getattr(shipped, f), getattr(fitted, f)), f
    assert len(list(SHIPPED_DIR.glob("*.npz"))) == 1  # no stale file left behind
