"""``run_sense``: synthetic runs for E1-E3 and both inputs, a bag written by the sensor itself read back
with both inputs, dropped frames counted, and the stage-time figure."""

from __future__ import annotations

import pytest

from hrieval.errors import PerceptionError
from hrieval.perception.figure import write_stage_figure
from hrieval.perception.sense import run_sense


def _check(rep, frames):
    assert rep.frames == frames and rep.processed + rep.dropped == frames
    assert rep.update_rate_hz > 0
    names = [s.stage for s in rep.stages]
    assert names[-1] == "total" and "distance" in names and "publish" in names
    assert rep.records and {"frame", "stage", "seconds", "input"} <= set(rep.records[0])


def test_synthetic_run_writes_a_bag_that_both_inputs_read(tmp_path):
    bag = tmp_path / "e1.bag"
    rep = run_sense("E1", "depth", 6, write_bag=bag, warmup=1)
    _check(rep, 6)
    assert rep.render_fps and rep.bag_written == str(bag)
    for kind in ("depth", "pointcloud"):
        back = run_sense("E1", kind, None, bag=bag, warmup=1)
        _check(back, 6)
        assert back.source.startswith("bag:") and back.render_fps is None
    pngs = write_stage_figure([rep, back], tmp_path / "fig9")
    assert all(p.stat().st_size > 1000 for p in pngs) and {p.suffix for p in pngs} == {".png", ".svg"}


def test_dropped_frames_are_counted():
    rep = run_sense("E2", "pointcloud", 8, drop_rate=0.4, warmup=0, seed=1)
    _check(rep, 8)
    assert 0 < rep.dropped < 8


def test_bad_input_name():
    with pytest.raises(PerceptionError, match="valid inputs: depth, pointcloud"):
        run_sense("E1", "lidar", 1)


@pytest.mark.slow
@pytest.mark.parametrize("experiment", ["E1", "E2", "E3"])
@pytest.mark.parametrize("kind", ["depth", "pointcloud"])
def test_every_experiment_and_input(experiment, kind):
    _check(run_sense(experiment, kind, 30), 30)


@pytest.mark.parametrize("frames", [0, -5, 2.5, True])
def test_frame_counts_below_one_are_refused(frames, capsys):
    with pytest.raises(PerceptionError, match="frames must be a whole number >= 1"):
        run_sense("E1", "depth", frames)
    if isinstance(frames, int) and not isinstance(frames, bool):
        from hrieval.cli import main

        assert main(["sense", "--frames", str(frames)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        msg = f"frames must be a whole number >= 1; got {frames} (without a count a bag is read to its end)"
        assert err == [f"hrieval: error: {msg}"]
    with pytest.raises(PerceptionError, match="warmup"):
        run_sense("E1", "depth", 3, warmup=-1)


def test_warmup_that_eats_every_frame_is_said_and_kept():
    """Main: --frames 3 printed an empty table (the 3 warm-up frames were dropped silently)."""
    rep = run_sense("E1", "depth", 3)
    assert rep.processed == 3 and rep.stage("total").frames == 3 and rep.update_rate_hz > 0
    assert rep.notes and "not more than the 3 warm-up frames" in rep.notes[0]
    assert "note: only 3 frame(s) processed" in rep.table()
    rep = run_sense("E1", "depth", 5)
    assert rep.stage("total").frames == 2 and not rep.notes
