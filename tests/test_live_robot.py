"""``hrieval live --robot ur-rtde:HOST``: argument validation and the dry run (no real UR here: the RTDE
driver itself is exercised only with fakes in tests/test_live_driver.py)."""

from __future__ import annotations

import subprocess
import sys

import pytest

from hrieval.errors import HrievalError
from hrieval.live.robot import DEFAULT_RTDE_SPEED_SCALE, parse_robot


def _live(*args):
    return subprocess.run(
        [sys.executable, "-m", "hrieval.cli", "live", *args], capture_output=True, text=True, timeout=120
    )


def test_parse_robot_defaults_and_hosts():
    assert parse_robot("sim").speed_scale == 1.0 and not parse_robot("sim").real
    ur = parse_robot("ur-rtde:192.168.1.10")
    assert ur.real and ur.host == "192.168.1.10" and ur.speed_scale == DEFAULT_RTDE_SPEED_SCALE <= 0.25
    assert parse_robot("ur-rtde:ur3-cell.lab.example", speed_scale=0.1).speed_scale == 0.1
    assert parse_robot("ur-rtde:[fe80::1]").host == "fe80::1"
    for bad, why in (
        ("ur5", "unknown robot 'ur5'"),
        ("ur-rtde", "unknown robot"),
        ("ur-rtde:", "not a host name"),
        ("ur-rtde:bad host", "not a host name"),
        ("ur-rtde:300.1.1.1", "not a host name"),
        ("ur-rtde:-x.lab", "not a host name"),
    ):
        with pytest.raises(HrievalError, match=why):
            parse_robot(bad)
    for scale in (0.0, -0.1, 1.01):
        with pytest.raises(HrievalError, match="--speed-scale"):
            parse_robot("ur-rtde:10.0.0.2", speed_scale=scale)


def test_dry_run_validates_and_prints_without_connecting(tmp_path):
    db = tmp_path / "cell.db"
    proc = _live("--robot", "ur-rtde:10.0.0.2", "--dry-run", "-p", "prm", "--iterations", "7", "--db", str(db))
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert "robot: UR over RTDE at 10.0.0.2" in out
    assert "speed scale: 25 % of the joint velocity and acceleration limits" in out
    assert "servoJ at 125 Hz" in out
    assert f"run: E1 PRM, input depth, 7 plans -> {db}" in out
    assert "nothing connected" in out
    assert not db.exists()
    proc = _live("--robot", "ur-rtde:10.0.0.2", "--speed-scale", "0.1", "--dry-run")
    assert proc.returncode == 0 and "speed scale: 10 %" in proc.stdout


@pytest.mark.parametrize(
    "args, expected",
    [
        (("--robot", "ur-rtde:"), "is not a host name or IP address; accepted: sim, or ur-rtde:HOST"),
        (("--robot", "abb:1.2.3.4"), "unknown robot 'abb:1.2.3.4'"),
        (("--robot", "ur-rtde:10.0.0.2", "--speed-scale", "2"), "--speed-scale is 2"),
        (("--robot", "ur-rtde:10.0.0.2", "--bag", "x.bag"), "--bag replays with the simulated robot"),
        (("--robot", "ur-rtde:10.0.0.2", "-p", "NoSuch", "--dry-run"), "NoSuch"),
    ],
)
def test_bad_robot_arguments_are_one_line_errors(args, expected, tmp_path):
    db = tmp_path / "x.db"
    proc = _live(*args, "--db", str(db))
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hrieval: error: ") and expected in lines[0], proc.stderr
    assert not db.exists()


def test_without_ur_rtde_a_real_run_says_what_to_install(tmp_path):
    from hrieval.live.robot import rtde_available

    if rtde_available():
        pytest.skip("ur-rtde is installed: a real run would try to connect")
    db = tmp_path / "x.db"
    proc = _live("--robot", "ur-rtde:10.0.0.2", "--iterations", "1", "--db", str(db))
    assert proc.returncode == 2
    assert "pip install" in proc.stderr and "ur-rtde" in proc.stderr
    assert not db.exists()
