"""Drivers: the simulated UR3, and the RTDE driver's command translation against a fake ur-rtde.

The RTDE driver cannot be tested against a robot here; these tests check what it sends to ur-rtde.
"""

import numpy as np
import pytest

from hrieval.errors import HrievalError
from hrieval.live.driver import RTDEDriver, ServoParams, SimulatedUR3


def test_simulated_ur3_follows_commands_in_scene_time():
    d = SimulatedUR3(np.zeros(6), lower=-np.ones(6), upper=np.ones(6))
    q = np.full(6, 0.1)
    d.command(q, np.full(6, 0.5), 0.008)
    s = d.state()
    np.testing.assert_allclose(s.q, q)
    np.testing.assert_allclose(s.qd, 0.5)
    assert s.time_s == 0.008
    d.stop(1.0)
    np.testing.assert_allclose(d.state().qd, 0.0)
    with pytest.raises(HrievalError, match="limits"):
        d.command(np.full(6, 2.0), np.zeros(6), 0.016)
    with pytest.raises(HrievalError):
        d.command(np.zeros(5), np.zeros(5), 0.016)


@pytest.mark.parametrize("side", ["lower", "upper"])
def test_simulated_ur3_checks_a_single_joint_limit(side):
    """One limit without the other: the given one is checked (the upper one was read whenever a lower one was
    given, so lower= alone raised TypeError on every command)."""
    sign = -1.0 if side == "lower" else 1.0
    d = SimulatedUR3(np.zeros(6), **{side: sign * np.ones(6)})
    d.command(np.full(6, -sign * 3.0), np.zeros(6), 0.008)  # far beyond on the side with no limit
    with pytest.raises(HrievalError, match="limits"):
        d.command(np.full(6, sign * 2.0), np.zeros(6), 0.016)


class FakeControl:
    def __init__(self):
        self.calls = []

    def initPeriod(self):
        self.calls.append(("initPeriod",))
        return 123

    def servoJ(self, q, speed, acceleration, time, lookahead_time, gain):
        self.calls.append(("servoJ", list(q), speed, acceleration, time, lookahead_time, gain))
        return True

    def waitPeriod(self, t_start):
        self.calls.append(("waitPeriod", t_start))

    def servoStop(self, a):
        self.calls.append(("servoStop", a))

    def stopScript(self):
        self.calls.append(("stopScript",))

    def disconnect(self):
        self.calls.append(("disconnect",))


class FakeReceive:
    def getActualQ(self):
        return [0.1, -1.5, 1.5, -1.5, -1.5, 0.0]

    def getActualQd(self):
        return [0.0] * 6

    def getTimestamp(self):
        return 12.5

    def disconnect(self):
        pass


def test_rtde_command_translation():
    c, r = FakeControl(), FakeReceive()
    drv = RTDEDriver(control=c, receive=r, frequency_hz=125.0, servo=ServoParams(lookahead_time_s=0.05, gain=500))
    q = np.array([0.1, -1.4, 1.5, -1.6, -1.5, 0.2])
    drv.command(q, np.zeros(6), 0.008)
    assert c.calls[0] == ("initPeriod",)
    name, sent, speed, acc, t, lookahead, gain = c.calls[1]
    assert name == "servoJ" and sent == pytest.approx(q.tolist())
    assert all(isinstance(x, float) for x in sent)
    assert (speed, acc, t, lookahead, gain) == (0.0, 0.0, pytest.approx(0.008), 0.05, 500)
    assert c.calls[2] == ("waitPeriod", 123)
    st = drv.state()
    np.testing.assert_allclose(st.q, r.getActualQ())
    assert st.time_s == 12.5
    drv.stop(3.0)
    assert c.calls[-1] == ("servoStop", 3.0)
    drv.stop(3.0)  # not servoing any more: nothing sent
    assert c.calls[-1] == ("servoStop", 3.0) and sum(x[0] == "servoStop" for x in c.calls) == 1
    drv.close()
    assert ("stopScript",) in c.calls and c.calls[-1] == ("disconnect",)


def test_rtde_refused_servo_raises():
    c = FakeControl()
    c.servoJ = lambda *a: False
    drv = RTDEDriver(control=c, receive=FakeReceive())
    with pytest.raises(HrievalError, match="refused"):
        drv.command(np.zeros(6), np.zeros(6), 0.0)


def test_rtde_needs_a_host():
    with pytest.raises(HrievalError, match="host"):
        RTDEDriver()
