"""Fig. 11 of a live run: ``run_live(figure_dir=)`` / ``hrieval live --figure DIR`` draws the frame the first
plan was made from, every frame that stopped a move, and the last frame; the files show the perceived person."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from hrieval.errors import HrievalError
from hrieval.live.figures import LiveFigures
from hrieval.live.loop import LiveEvent
from hrieval.live.records import MemorySink
from hrieval.live.session import build_live, run_live


def _person_pixels(path) -> int:
    """Pixels of the overlay panel (the right third) drawn in colour: occupied cells over the grey image."""
    img = np.asarray(Image.open(path).convert("RGB")).astype(int)
    right = img[:, 2 * img.shape[1] // 3 :]
    r, g, b = right[..., 0], right[..., 1], right[..., 2]
    return int(((np.abs(r - g) > 40) | (np.abs(g - b) > 40)).sum())


def test_a_live_run_draws_fig11_of_its_first_plan_its_stops_and_its_last_frame(tmp_path):
    out = tmp_path / "fig"
    summary = run_live("E2", "RRTConnect", input="depth", iterations=2, db_path=None, figure_dir=out)
    files = sorted(p.name for p in out.iterdir())
    assert "fig11_E2-RRTConnect-depth_plan000.png" in files and "fig11_E2-RRTConnect-depth_last.png" in files
    assert len(files) == 2 + summary.stops  # one per stop of the run
    notes = [n for n in summary.notes if n.startswith("figure: ")]
    assert len(notes) == len(files)
    for name in files:
        n_cells = int(next(n for n in notes if name in n).split(", ")[-1].split()[0])
        assert n_cells > 50  # E2's extended arm is in the map
        assert _person_pixels(out / name) > 200  # and drawn over the camera image
    img = np.asarray(Image.open(out / files[0]))
    assert img.shape[1] > 2.5 * img.shape[0]  # three panels side by side


class _Scene:
    input = "depth"

    def __init__(self):
        self.calls = []

    def write_figure(self, path, *, title=""):
        self.calls.append((path.name, title))
        return None  # as before the first frame


def test_which_frames_are_drawn():
    scene = _Scene()
    seen = []
    figs = LiveFigures(scene, "/tmp", label="x", every=2, on_event=seen.append)

    class Rec:
        def __init__(self, seq, outcome):
            self.sequence, self.outcome = seq, outcome

    events = [
        LiveEvent("plan", 0.1, {"record": Rec(0, "not_executed")}),  # first plan, not executed: its frame
        LiveEvent("execute", 0.2, {"sequence": 1}),  # not every 2nd
        LiveEvent("stop", 0.3, {"sequence": 1}),
        LiveEvent("stop", 0.4, {"sequence": 1}),
        LiveEvent("plan", 0.5, {"record": Rec(1, "stopped")}),  # executed plans are drawn at execute
        LiveEvent("execute", 0.6, {"sequence": 2}),
        LiveEvent("plan", 0.7, {"record": Rec(2, "completed")}),
        LiveEvent("execute", 0.8, {"sequence": 3}),
    ]
    for e in events:
        figs(e)
    figs.finish()
    assert [c[0] for c in scene.calls] == [
        "fig11_x_plan000", "fig11_x_stop001_1", "fig11_x_stop001_2", "fig11_x_plan002", "fig11_x_last"
    ]  # fmt: skip
    assert "plan 0 was made from" in scene.calls[0][1] and "stopped plan 1" in scene.calls[1][1]
    assert seen == events  # every event handed on


def test_fig11_needs_a_perception_input(tmp_path):
    loop, _ = build_live("E1", "RRTConnect", input="ground_truth", iterations=1, sink=MemorySink())
    with pytest.raises(HrievalError, match="depth, pointcloud or raw_pointcloud"):
        LiveFigures(loop.scene, tmp_path)
    with pytest.raises(HrievalError, match="depth, pointcloud or raw_pointcloud"):
        run_live("E1", "RRTConnect", input="ground_truth", iterations=1, db_path=None, figure_dir=tmp_path)
    loop.driver.close()


def test_cli_live_figure(tmp_path):
    out = tmp_path / "f"
    r = subprocess.run(
        [sys.executable, "-m", "hrieval.cli", "live", "-e", "E2", "--input", "pointcloud", "--iterations", "1",
         "--quiet", "--db", str(tmp_path / "l.db"), "--figure", str(out)],
        capture_output=True, text=True, timeout=900,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert (out / "fig11_E2-RRTConnect-pointcloud_plan000.png").exists()
    assert "figure: " in r.stdout and "Fig. 11" in r.stdout
    for bad in (["--input", "ground_truth"], ["--figure-every", "-1"]):
        b = subprocess.run(
            [sys.executable, "-m", "hrieval.cli", "live", "--figure", str(out), *bad],
            capture_output=True, text=True, timeout=120,
        )  # fmt: skip
        assert b.returncode == 2 and len(b.stderr.strip().splitlines()) == 1, b.stderr
