"""PacedPublisher (the fitter's output thread): order, pacing, back-pressure, draining, failures."""

from __future__ import annotations

import threading
import time

import pytest

from gait_common.node_util import PacedPublisher


class Recorder:
    """A publisher that records what it is given, with the (fake or real) time of each call."""

    def __init__(self, name: str, log: list, clock=time.monotonic, gate: threading.Event | None = None) -> None:
        self.name, self.log, self.clock, self.gate = name, log, clock, gate

    def publish(self, msg) -> None:
        if self.gate is not None:
            self.gate.wait(10)
        self.log.append((self.name, msg, self.clock()))


class FakeTime:
    """A clock that only moves when slept on (or when told to), so pacing is checked exactly."""

    def __init__(self) -> None:
        self.now = 100.0
        self.slept: list[float] = []

    def clock(self) -> float:
        return self.now

    def sleep(self, s: float) -> None:
        self.slept.append(s)
        self.now += s


def _wait_for(cond, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while not cond() and time.monotonic() < deadline:
        time.sleep(0.005)
    return cond()


def test_frames_go_out_in_order_and_a_batch_is_paced_but_a_slow_stream_is_not():
    t = FakeTime()
    log: list = []
    js, mask, status, markers = (Recorder(n, log, t.clock) for n in ('js', 'mask', 'status', 'markers'))
    out = PacedPublisher(min_interval_s=0.002, clock=t.clock, sleep=t.sleep)
    for i in range(5):  # a released batch: five frames queued at once
        out.put([(js, i), (mask, i), (status, i)])
    out.put([(markers, 'm')], frame=False)
    assert out.flush(10)
    assert [(n, m) for n, m, _ in log] == [*((n, i) for i in range(5) for n in ('js', 'mask', 'status')),
                                           ('markers', 'm')]
    assert t.slept == pytest.approx([0.002] * 4)  # the first frame at once, each later one 2 ms after the one before
    frame_times = [tm for n, _, tm in log if n == 'js']
    assert all(b - a >= 0.002 - 1e-9 for a, b in zip(frame_times, frame_times[1:], strict=False))
    # A frame that comes later than the interval is not delayed.
    t.now += 1.0
    out.put([(js, 5), (status, 5)])
    assert out.flush(10)
    assert len(t.slept) == 4 and log[-1][:2] == ('status', 5)
    out.stop()
    assert out.published_frames == 6 and out.errors == 0


def test_the_worker_goes_on_while_the_publisher_is_busy_and_blocks_only_at_the_cap():
    gate = threading.Event()
    log: list = []
    pub = Recorder('js', log, gate=gate)
    out = PacedPublisher(min_interval_s=0.0, max_frames=3)
    for i in range(3):  # the first is taken and blocks in publish; three queued in all, none published yet
        out.put([(pub, i)])
    assert _wait_for(lambda: out.queued_frames == 3) and log == []
    fourth_done = threading.Event()
    threading.Thread(target=lambda: (out.put([(pub, 3)]), fourth_done.set()), daemon=True).start()
    assert not fourth_done.wait(0.2)  # at the cap: put waits for room
    gate.set()
    assert fourth_done.wait(10)
    assert out.flush(10)
    assert [m for _, m, _ in log] == [0, 1, 2, 3] and out.max_queued == 3
    out.stop()


def test_stop_publishes_what_is_queued_then_ends():
    log: list = []
    pub = Recorder('js', log)
    out = PacedPublisher(min_interval_s=0.001)
    for i in range(20):
        out.put([(pub, i)])
    out.stop()
    assert [m for _, m, _ in log] == list(range(20))
    assert not out._thread.is_alive()


def test_failures_are_counted_and_logged_and_at_shutdown_only_counted():
    logged: list = []

    class Log:
        def error(self, m):
            logged.append(m)

        def warning(self, m):
            logged.append('warning: ' + m)

    class Broken:
        def publish(self, msg):
            raise RuntimeError('publisher context is invalid')

    log: list = []
    good = Recorder('status', log)
    alive = [True]
    out = PacedPublisher(min_interval_s=0.0, logger=Log(), alive=lambda: alive[0])
    out.put([(Broken(), 0), (good, 0)])  # one failed publish does not stop the frame's other messages
    assert out.flush(10)
    assert out.errors == 1 and 'publisher context is invalid' in logged[0] and log[0][:2] == ('status', 0)
    assert 'publish_errors' in out.diagnostics()
    alive[0] = False
    out.put([(Broken(), 1)])
    out.put([(Broken(), 2)])
    out.stop()
    assert out.errors == 1 and out.unpublished_at_shutdown == 2
    assert logged[1:] == ['warning: shutting down: the outputs still queued are not published']


def test_flush_times_out_while_a_publish_is_stuck():
    gate = threading.Event()
    out = PacedPublisher(min_interval_s=0.0)
    out.put([(Recorder('js', [], gate=gate), 0)])
    assert not out.flush(0.05)
    gate.set()
    assert out.flush(10)
    out.stop()
