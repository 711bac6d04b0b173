"""Fig. 11 (depth image, occupancy map, overlay) from ``hrieval sense --figure`` and from a live run's last frame."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
from PIL import Image

from hrieval.perception.fig11 import project, sense_figure


def test_projection_puts_a_point_on_the_optical_axis_at_the_principal_point():
    from hrieval.perception.camera import CameraModel

    cam = CameraModel.azure_kinect("NFOV_2X2BINNED")
    T = cam.world_T_cam
    ahead = T[:3, 3] + 1.5 * T[:3, 2]  # 1.5 m along the optical axis
    behind = T[:3, 3] - 1.0 * T[:3, 2]
    right = ahead + 0.1 * T[:3, 0]  # 0.1 m along the camera's x (image right)
    down = ahead + 0.2 * T[:3, 1]  # 0.2 m along the camera's y (image down)
    uvz = project(cam, np.stack([ahead, behind, right, down]))
    k = cam.intrinsics
    np.testing.assert_allclose(uvz[0], (k.cx, k.cy, 1.5), atol=1e-9)
    assert uvz[1, 2] < 0
    np.testing.assert_allclose(uvz[2], (k.cx + k.fx * 0.1 / 1.5, k.cy, 1.5), atol=1e-9)
    np.testing.assert_allclose(uvz[3], (k.cx, k.cy + k.fy * 0.2 / 1.5, 1.5), atol=1e-9)


def test_sense_figure_draws_the_perceived_person(tmp_path):
    fig = sense_figure(tmp_path / "f11", experiment="E2", frames=6)
    assert fig.path.exists() and fig.path.suffix == ".png"
    assert fig.occupied_cells > 50  # E2's extended arm reaches into the map
    assert fig.projected == fig.occupied_cells  # every occupied cell is in view of the camera that saw it
    img = np.asarray(Image.open(fig.path))
    assert img.shape[1] > 2.5 * img.shape[0]  # three panels side by side


def test_cli_sense_figure_writes_fig11(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "hrieval.cli", "sense", "--frames", "5", "--figure", "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "fig11_depth.png").exists()
    assert "Fig. 11" in r.stdout
    bad = subprocess.run(
        [sys.executable, "-m", "hrieval.cli", "sense", "--figure", "--bag", str(tmp_path / "x.bag")],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert bad.returncode == 2 and "--figure" in bad.stderr and len(bad.stderr.strip().splitlines()) == 1


def test_a_live_run_writes_fig11_of_its_last_frame(tmp_path):
    from hrieval.live.records import MemorySink
    from hrieval.live.session import build_live

    loop, _ = build_live("E2", "RRTConnect", input="depth", iterations=1, sink=MemorySink())
    assert loop.scene.write_figure(tmp_path / "none") is None  # no frame yet
    q = loop.driver.state().q
    for k in range(4):
        loop.scene.update(k / 30.0, q)
    fig = loop.scene.write_figure(tmp_path / "live_fig11")
    assert fig.path.exists() and fig.stamp_s == 3 / 30.0
    assert fig.occupied_cells > 50
    loop.driver.close()
