"""Robot drivers behind one interface: a simulated UR3 in scene time, and a real UR over RTDE.

A driver executes a :class:`~hrieval.live.trajectory.TimedTrajectory` one control period at a time:
the loop calls :meth:`Driver.command` with the next sample and :meth:`Driver.state` reads the joints back.
Streaming sample by sample (rather than handing over the whole trajectory) is what lets the loop stop
between any two samples when the scene changes.

- :class:`SimulatedUR3`: the commanded sample *is* the new joint state (a perfect position servo); its time
  is scene time, so the sensor sees the arm move and the self filter removes it.
- :class:`RTDEDriver`: PyPI ``ur-rtde`` (``pip install 'hrieval[rtde]'``), imported only when one is made.
  Each sample becomes ``servoJ(q, 0, 0, period, lookahead, gain)`` inside the RTDE control period
  (``initPeriod`` / ``waitPeriod``), a stop is ``servoStop(deceleration)``, the state is
  ``getActualQ`` / ``getActualQd``. It cannot be tested here against a robot: its command translation is
  tested against a fake RTDE interface (``tests/test_live_driver.py``). Joint values need no frame change:
  the URDF's ``base_link`` and the controller's ``base`` differ by a rotation about z, not in joint space.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from hrieval.errors import HrievalError, MissingDependencyError


@dataclass(frozen=True)
class JointState:
    q: np.ndarray
    """(dof,) float64 joint positions, rad."""
    qd: np.ndarray
    """(dof,) float64 joint velocities, rad/s."""
    time_s: float
    """Scene time of the reading, seconds."""


class Driver(Protocol):
    """What the loop needs from a robot."""

    dof: int
    realtime: bool
    """True when the driver paces the loop itself (a real robot's control period)."""

    def state(self) -> JointState: ...

    def command(self, q: np.ndarray, qd: np.ndarray, time_s: float) -> None:
        """Servo to joint sample (q, qd) (dof,) float64, the sample of scene time ``time_s``."""
        ...

    def stop(self, deceleration_rad_s2: float) -> None:
        """Stop now (the loop has already streamed the samples of a stop along the path)."""
        ...

    def close(self) -> None: ...


class SimulatedUR3:
    """A perfect position servo in scene time: after ``command(q, qd, t)`` the state is (q, qd, t)."""

    realtime = False

    def __init__(self, q0: np.ndarray, *, lower: np.ndarray | None = None, upper: np.ndarray | None = None) -> None:
        q0 = np.asarray(q0, dtype=np.float64)
        if q0.ndim != 1:
            raise HrievalError(f"initial joint state must be (dof,); got shape {q0.shape}")
        self.dof = len(q0)
        self._q = q0.copy()
        self._qd = np.zeros(self.dof)
        self._t = 0.0
        self._lower = None if lower is None else np.asarray(lower, float)
        self._upper = None if upper is None else np.asarray(upper, float)
        self.commands = 0

    def state(self) -> JointState:
        return JointState(self._q.copy(), self._qd.copy(), self._t)

    def command(self, q: np.ndarray, qd: np.ndarray, time_s: float) -> None:
        q = np.asarray(q, dtype=np.float64)
        if q.shape != (self.dof,):
            raise HrievalError(f"command must be ({self.dof},); got {q.shape}")
        if self._lower is not None and ((q < self._lower - 1e-9) | (q > self._upper + 1e-9)).any():
            raise HrievalError(f"commanded joint state {np.round(q, 4).tolist()} is outside the joint limits")
        self._q = q.copy()
        self._qd = np.asarray(qd, dtype=np.float64).copy()
        self._t = float(time_s)
        self.commands += 1

    def stop(self, deceleration_rad_s2: float) -> None:
        self._qd = np.zeros(self.dof)

    def close(self) -> None:
        pass

    def __enter__(self) -> SimulatedUR3:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass(frozen=True)
class ServoParams:
    """``servoJ`` parameters of ur-rtde (UR script ``servoj``)."""

    lookahead_time_s: float = 0.1
    """Smooths the trajectory with this lookahead, [0.03, 0.2] s."""
    gain: float = 300.0
    """Proportional gain for following the target position, [100, 2000]."""
    stop_deceleration_rad_s2: float = 2.0
    """Joint deceleration of ``servoStop`` when the loop stops, rad/s²."""


def _rtde_modules() -> tuple[Any, Any]:
    try:
        import rtde_control
        import rtde_receive
    except ImportError as exc:
        raise MissingDependencyError(
            "the RTDE driver needs PyPI ur-rtde: pip install 'hrieval[rtde]' (or pip install ur-rtde)"
        ) from exc
    return rtde_control, rtde_receive


class RTDEDriver:
    """A real UR over RTDE (``ur-rtde``). ``control`` / ``receive`` may be given (tests use fakes)."""

    realtime = True

    def __init__(
        self,
        host: str = "",
        *,
        frequency_hz: float = 125.0,
        servo: ServoParams = ServoParams(),
        control: Any = None,
        receive: Any = None,
    ) -> None:
        if control is None or receive is None:
            if not host:
                raise HrievalError("RTDEDriver needs the robot's host name or IP address")
            rtde_control, rtde_receive = _rtde_modules()
            try:
                control = control or rtde_control.RTDEControlInterface(host, frequency_hz)
                receive = receive or rtde_receive.RTDEReceiveInterface(host, frequency_hz)
            except Exception as exc:  # ur-rtde raises RuntimeError for an unreachable or busy robot
                text = " ".join(str(exc).split())[:200]
                raise HrievalError(
                    f"cannot connect to the UR at {host} over RTDE ({type(exc).__name__}: {text}); check the host, "
                    "that the robot is on and in remote control, and that no other RTDE client holds it"
                ) from None
        self._c = control
        self._r = receive
        self.period_s = 1.0 / frequency_hz
        self.servo = servo
        self.dof = 6
        self._servoing = False

    def state(self) -> JointState:
        q = np.asarray(self._r.getActualQ(), dtype=np.float64)
        qd = np.asarray(self._r.getActualQd(), dtype=np.float64)
        ts = float(self._r.getTimestamp()) if hasattr(self._r, "getTimestamp") else 0.0
        return JointState(q, qd, ts)

    def command(self, q: np.ndarray, qd: np.ndarray, time_s: float) -> None:
        q = np.asarray(q, dtype=np.float64)
        if q.shape != (self.dof,):
            raise HrievalError(f"command must be ({self.dof},); got {q.shape}")
        t_start = self._c.initPeriod()
        # servoJ(q, speed, acceleration, time, lookahead_time, gain): speed and acceleration are unused by
        # the controller in this mode; `time` is how long the command blocks = one control period.
        ok = self._c.servoJ(
            [float(x) for x in q], 0.0, 0.0, self.period_s, self.servo.lookahead_time_s, self.servo.gain
        )
        self._c.waitPeriod(t_start)
        self._servoing = True
        if ok is False:
            raise HrievalError("the robot refused servoJ (protective stop, or the RTDE control script stopped)")

    def stop(self, deceleration_rad_s2: float | None = None) -> None:
        if self._servoing:
            self._c.servoStop(float(deceleration_rad_s2 or self.servo.stop_deceleration_rad_s2))
            self._servoing = False

    def close(self) -> None:
        self.stop()
        if hasattr(self._c, "stopScript"):
            self._c.stopScript()
        for iface in (self._c, self._r):
            if hasattr(iface, "disconnect"):
                iface.disconnect()

    def __enter__(self) -> RTDEDriver:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
