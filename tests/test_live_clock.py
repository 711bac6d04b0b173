"""Simulated and wall clocks, the bounded frame mailbox."""

import threading

import pytest

from hrieval.errors import HrievalError
from hrieval.live.clock import FrameTimer, Mailbox, SimClock, WallClock


def test_sim_clock_moves_only_forward_when_told():
    c = SimClock()
    assert c.now() == 0.0
    c.sleep_until(0.5)
    c.sleep_until(0.2)
    assert c.now() == 0.5
    c.advance(0.25)
    assert c.now() == 0.75
    with pytest.raises(HrievalError):
        c.advance(-1)


def test_wall_clock_sleeps():
    c = WallClock()
    t0 = c.now()
    c.sleep_until(t0 + 0.02)
    assert c.now() >= t0 + 0.02


def test_mailbox_keeps_the_newest_and_counts_drops():
    box: Mailbox[int] = Mailbox(1)
    assert box.take() is None
    for i in range(5):
        box.put(i)
    assert len(box) == 1
    assert box.take() == 4
    s = box.stats
    assert (s.received, s.taken, s.dropped) == (5, 1, 4)


def test_mailbox_capacity_and_take_drops_the_older():
    box: Mailbox[int] = Mailbox(3)
    for i in range(10):
        box.put(i)
    assert len(box) == 3
    assert box.take() == 9
    s = box.stats
    assert s.received == s.taken + s.dropped == 10
    with pytest.raises(HrievalError):
        Mailbox(0)


def test_mailbox_is_bounded_under_a_fast_producer():
    box: Mailbox[int] = Mailbox(1)

    def produce():
        for i in range(20000):
            box.put(i)

    th = threading.Thread(target=produce)
    th.start()
    taken = []
    while th.is_alive():
        x = box.take()
        if x is not None:
            taken.append(x)
        assert len(box) <= 1
    th.join()
    last = box.take()
    if last is not None:
        taken.append(last)
    assert taken == sorted(taken) and taken[-1] == 19999
    s = box.stats
    assert s.received == s.taken + s.dropped == 20000


def test_frame_timer_is_a_function_of_scene_time():
    ft = FrameTimer(30.0)
    assert ft.due(0.0) == [(0, 0.0)]
    assert ft.due(0.01) == []
    got = ft.due(0.1)
    assert [k for k, _ in got] == [1, 2, 3]
