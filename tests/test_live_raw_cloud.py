"""The raw point cloud (no crop box, no voxel grid, a ray per point: the paper's slowest scene-update path) as
an input of the live loop: ``build_live(input="raw_pointcloud")``, ``run_live`` and ``hrieval live --input``."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from hrieval.errors import HrievalError
from hrieval.live.records import MemorySink
from hrieval.live.session import INPUTS, build_live, run_live


def test_raw_cloud_is_a_live_input_beside_depth_and_filtered_cloud():
    assert {"depth", "pointcloud", "raw_pointcloud", "ground_truth"} == set(INPUTS)
    with pytest.raises(HrievalError, match="raw_pointcloud"):  # an unknown input lists the valid ones
        build_live("E2", "RRTConnect", input="raw_cloud", iterations=1, sink=MemorySink())


def test_the_live_scene_of_the_raw_cloud_skips_crop_and_voxel_and_perceives_the_person():
    loop, op = build_live("E2", "RRTConnect", input="raw_pointcloud", iterations=1, sink=MemorySink(), noise=False)
    filt, _ = build_live("E2", "RRTConnect", input="pointcloud", iterations=1, sink=MemorySink(), noise=False)
    try:
        assert loop.scene.input == "raw_pointcloud" and loop.scene.pipeline.input == "raw_pointcloud"
        q = loop.driver.state().q
        for k in range(4):
            raw = loop.scene.update(k / 30.0, q)
            cloud = filt.scene.update(k / 30.0, q)
        assert {"convert", "transform", "insert"} <= set(raw.stages_s)
        assert "crop" not in raw.stages_s and "voxel" not in raw.stages_s
        assert {"crop", "voxel"} <= set(cloud.stages_s)
        counts = loop.scene.pipeline.log.processed[-1].counts
        assert counts["clear_rays"] == counts["returns"] > 10_000  # one ray per return
        assert raw.points > 0 and raw.published
        # the person is in the map the checker plans against: E2's extended arm gives occupied cells in reach
        occupied = loop.scene.pipeline.occupancy.occupied_centres()
        assert len(occupied) > 50
        hand = op.shapes(3 / 30.0)
        from hrieval.scene.shapes import signed_distance

        near = signed_distance(hand, occupied) < 0.05
        assert near.sum() > 20
    finally:
        loop.driver.close()
        filt.driver.close()


def test_run_live_with_the_raw_cloud_stores_its_input(tmp_path):
    from hrieval.live.storage import read_runs

    db = tmp_path / "raw.db"
    summary = run_live("E2", "RRTConnect", input="raw_pointcloud", iterations=1, db_path=str(db))
    assert summary.input == "raw_pointcloud" and summary.plans == 1 and summary.scene_updates > 0
    (run,) = read_runs(db)
    assert run.input == "raw_pointcloud" and [r.input for r in run.records] == ["raw_pointcloud"]
    assert np.isfinite(summary.scene_update_hz)


def test_cli_live_accepts_the_raw_cloud():
    r = subprocess.run(
        [sys.executable, "-m", "hrieval.cli", "live", "--input", "raw_pointcloud", "--dry-run", "-e", "E2"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "input raw_pointcloud" in r.stdout
    bad = subprocess.run(
        [sys.executable, "-m", "hrieval.cli", "live", "--input", "raw", "--dry-run"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert bad.returncode == 2 and "raw_pointcloud" in bad.stderr
