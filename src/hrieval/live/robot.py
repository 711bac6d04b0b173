"""Which robot ``hrieval live`` drives: the simulated UR3 (default) or a real UR over RTDE (``--robot ur-rtde:HOST``).

A real robot runs the loop on the wall clock through :class:`~hrieval.live.driver.RTDEDriver` (``servoJ`` at
the RTDE frequency), starts from the robot's current joint state, and has its trajectories time-parameterised
at ``speed_scale`` of the UR3's joint velocity and acceleration limits (:data:`DEFAULT_RTDE_SPEED_SCALE`, 25 %,
by default). ``--dry-run`` validates the settings and prints what would run (:func:`describe`) without
connecting.
"""

from __future__ import annotations

import importlib.util
import ipaddress
import re
from dataclasses import dataclass

from hrieval.errors import HrievalError
from hrieval.live.driver import Driver, ServoParams

DEFAULT_RTDE_SPEED_SCALE = 0.25
"""Velocity and acceleration scale of a real robot's trajectories unless given: a quarter of the limits."""
RTDE_FREQUENCY_HZ = 125.0
ACCEPTED = "sim, or ur-rtde:HOST (the UR's host name or IPv4/IPv6 address, e.g. ur-rtde:192.168.1.10)"
_LABEL = r"[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?"
_HOSTNAME = re.compile(rf"^(?=.{{1,253}}$){_LABEL}(\.{_LABEL})*$")


@dataclass(frozen=True)
class RobotSpec:
    """The robot of a live run."""

    kind: str
    """"sim" or "ur-rtde"."""
    host: str = ""
    speed_scale: float = 1.0
    """Scale of the joint velocity and acceleration limits the trajectories are parameterised with, (0, 1]."""
    frequency_hz: float = RTDE_FREQUENCY_HZ
    servo: ServoParams = ServoParams()

    @property
    def real(self) -> bool:
        return self.kind != "sim"


def parse_robot(text: str, *, speed_scale: float | None = None) -> RobotSpec:
    """The robot of ``--robot`` (``sim`` or ``ur-rtde:HOST``) with ``--speed-scale`` (None: 1 for the simulated
    robot, :data:`DEFAULT_RTDE_SPEED_SCALE` for a real one); HrievalError saying what is accepted."""
    text = (text or "").strip()
    if speed_scale is not None and not (0.0 < float(speed_scale) <= 1.0):
        raise HrievalError(f"--speed-scale is {speed_scale:g}; accepted: a fraction of the joint limits in (0, 1]")
    if text == "sim":
        return RobotSpec("sim", speed_scale=1.0 if speed_scale is None else float(speed_scale))
    kind, sep, host = text.partition(":")
    if kind != "ur-rtde" or not sep:
        raise HrievalError(f"unknown robot {text!r}; accepted: {ACCEPTED}")
    host = host.strip()
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    if not _valid_host(host):
        raise HrievalError(f"robot host {host!r} is not a host name or IP address; accepted: {ACCEPTED}")
    scale = DEFAULT_RTDE_SPEED_SCALE if speed_scale is None else float(speed_scale)
    return RobotSpec("ur-rtde", host=host, speed_scale=scale)


def _valid_host(host: str) -> bool:
    if not host:
        return False
    try:
        ipaddress.ip_address(host)
        return True
    except ValueError:
        pass
    return bool(_HOSTNAME.match(host)) and not host.replace(".", "").isdigit()


def rtde_available() -> bool:
    """Whether PyPI ur-rtde (modules rtde_control, rtde_receive) is installed."""
    return all(importlib.util.find_spec(m) is not None for m in ("rtde_control", "rtde_receive"))


def make_driver(spec: RobotSpec) -> Driver | None:
    """The real robot's driver (connects now), None for the simulated robot (the session builds it)."""
    if not spec.real:
        return None
    from hrieval.live.driver import RTDEDriver

    return RTDEDriver(spec.host, frequency_hz=spec.frequency_hz, servo=spec.servo)


def describe(spec: RobotSpec, *, experiment: str, planner: str, input: str, iterations: int, db_path: str) -> str:
    """What a run with this robot would do (the dry run's output), one fact per line."""
    lines = [f"robot: {'simulated UR3' if not spec.real else f'UR over RTDE at {spec.host}'}"]
    if spec.real:
        s = spec.servo
        lines += [
            f"control: servoJ at {spec.frequency_hz:g} Hz, lookahead {s.lookahead_time_s:g} s, gain {s.gain:g}; "
            f"stop: servoStop at {s.stop_deceleration_rad_s2:g} rad/s^2",
            "start: the robot's current joint state (read when the run starts); wall clock",
            f"ur-rtde: {'installed' if rtde_available() else 'NOT installed (pip install hrieval[rtde])'}",
        ]
    lines += [
        f"speed scale: {spec.speed_scale * 100:g} % of the joint velocity and acceleration limits",
        f"run: {experiment} {planner}, input {input}, {iterations} plans -> {db_path}",
        "dry run: nothing connected, nothing moved, nothing stored",
    ]
    return "\n".join(lines)
