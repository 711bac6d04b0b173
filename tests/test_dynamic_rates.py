"""Observed scene-update rates beside capacities: a scripted worker whose true update rate is known, and the
three inputs of the paper's comparison measured on the real pipeline."""

from __future__ import annotations

import pytest

from hrieval.errors import PerceptionError
from hrieval.perception.rates import RATE_INPUTS, paced_updates, rate_row, rates_markdown


@pytest.mark.parametrize(
    ("process_s", "true_hz"),
    [
        (0.1, 10.0),  # 3 frame periods exactly: every third frame
        (0.05, 20.0),  # 1.5 periods: a new frame is always waiting, the capacity is the rate
        (0.02, 30.0),  # faster than the sensor: it waits for each frame, the sensor's 30 Hz (capacity 50 Hz)
        (0.001, 30.0),
        (0.5, 2.0),
        (0.34, 1 / 0.34),
    ],
)
def test_a_scripted_worker_is_updated_at_its_known_rate(process_s, true_hz):
    seen = []

    def process(k):
        seen.append(k)
        return process_s

    duration = 7.0
    ups = paced_updates(process, sensor_hz=30.0, duration_s=duration)
    row = rate_row("depth", ups, sensor_hz=30.0, duration_s=duration)
    assert row.observed_hz == pytest.approx(len(ups) / duration)
    assert abs(row.observed_hz - true_hz) <= 1.0 / duration + 1e-9  # at most one update off at the end
    assert row.capacity_hz == pytest.approx(1.0 / process_s)
    assert seen == [u.frame for u in ups]
    for u in ups:  # always the newest frame that has arrived, or the next one when none is new
        assert u.frame == int(u.start_s * 30.0 + 1e-9)
    assert len(set(seen)) == len(seen)
    assert row.frames_skipped == 7 * 30 - len(ups)  # frames 0..209 arrive in [0, 7 s)


def test_observed_is_not_capacity_when_processing_varies():
    alternating = iter([0.02, 0.2] * 1000)
    ups = paced_updates(lambda k: next(alternating), sensor_hz=30.0, duration_s=70.0)
    row = rate_row("pointcloud", ups, duration_s=70.0)
    # one cycle: 0.02 s (then waits for the next frame: 1 period) + 0.2 s (6 periods) = 7 periods per 2 updates
    assert row.observed_hz == pytest.approx(2 * 30 / 7, abs=0.05)  # 8.6 Hz observed, 9.1 Hz capacity
    assert row.capacity_hz == pytest.approx(1 / 0.11)


def test_bad_rates_are_refused():
    with pytest.raises(PerceptionError, match="sensor rate"):
        paced_updates(lambda k: 0.1, sensor_hz=0)
    with pytest.raises(PerceptionError, match="processing time"):
        paced_updates(lambda k: -1.0)


def test_rates_table_lists_the_paper_rows():
    rows = [rate_row(n, paced_updates(lambda k: 0.1, duration_s=1.0), duration_s=1.0) for n in RATE_INPUTS]
    md = rates_markdown(rows)
    assert [r.paper_hz for r in rows] == [0.4, 0.7, 1.96]
    assert "| raw_pointcloud | 10 |" in md and "observed (Hz)" in md and "capacity (Hz)" in md


@pytest.mark.slow
def test_the_three_inputs_measured_on_the_pipeline():
    from hrieval.perception.rates import measure_update_rates

    rows = measure_update_rates(duration_s=2.0)
    assert [r.input for r in rows] == list(RATE_INPUTS)
    for r in rows:
        assert 0 < r.observed_hz <= 30.0 + 1e-9
        assert (
            r.observed_hz <= r.capacity_hz + 1.0 / r.duration_s + 1e-9
        )  # a frame must arrive first (one update of slack at the end)
    raw, filt, depth = rows
    assert raw.mean_ms > filt.mean_ms  # a ray per point costs more than a ray per voxel


def test_the_campaign_report_writes_the_three_row_comparison(tmp_path):
    from hrieval.report.dynamic import write_rate_comparison

    rows = [rate_row(n, paced_updates(lambda k: 0.1, duration_s=2.0), duration_s=2.0).as_dict() for n in RATE_INPUTS]
    files = write_rate_comparison(rows, out_dir=tmp_path)
    md = (tmp_path / "dynamic_rate_comparison.md").read_text()
    assert [line.split("|")[1].strip() for line in md.splitlines()[2:5]] == list(RATE_INPUTS)
    assert "| 10.00 | 10.00 |" in md  # observed and capacity
    assert str(tmp_path / "dynamic_rate_comparison.md") in files
