"""SerialWorker (the nodes' processing thread): shedding, the hard queue cap, accounting; the GIL setting."""

from __future__ import annotations

import statistics
import sys
import threading
import time

import pytest

from gait_common.node_util import GIL_SWITCH_INTERVAL_S, SerialWorker, queue_limit, share_gil

PAYLOAD = 100_000  # bytes: an image-sized message


class Frame:
    def __init__(self, i: int, payload: bool = True) -> None:
        self.i = i
        self.data = bytes(PAYLOAD) if payload else b''


def _stub(_kind: str, msg: Frame) -> Frame:
    return Frame(msg.i, payload=False)


class Blocked:
    """A handle that blocks on the first item until released, then records every call."""

    def __init__(self) -> None:
        self.release = threading.Event()
        self.started = threading.Event()
        self.calls: list[tuple[str, int, bool, int]] = []  # kind, index, shed, payload size

    def __call__(self, kind: str, msg, shed: bool) -> None:
        if not self.started.is_set():
            self.started.set()
            self.release.wait(10)
        self.calls.append((kind, getattr(msg, 'i', -1), shed, len(getattr(msg, 'data', b''))))


def _drain(worker: SerialWorker, handle: Blocked, n: int, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while len(handle.calls) < n and time.monotonic() < deadline:
        time.sleep(0.01)
    worker.stop()


def test_queue_is_bounded_while_the_worker_is_stuck():
    """A burst while the worker is stuck in one long item: at most max_queue messages keep their payload."""
    handle = Blocked()
    w = SerialWorker(handle, max_backlog=5, max_queue=20, stub=_stub)
    w.submit('frame', Frame(0), sheddable=True)
    assert handle.started.wait(5)
    n = 2000
    for i in range(1, n):
        w.submit('frame', Frame(i), sheddable=True)
        w.submit('mask', Frame(i), droppable=True)
    # Without the cap all 2 x 2000 messages (400 MB of payload here) would wait.
    assert w.queued_full <= 20
    assert sum(len(m.data) for _, m, _, _ in list(w._queue)) <= 20 * PAYLOAD
    assert w.max_queued <= 20
    handle.release.set()
    frames = n
    masks_kept = (n - 1) - w.dropped.get('mask', 0)
    _drain(w, handle, frames + masks_kept)

    got = [c for c in handle.calls if c[0] == 'frame']
    # Every frame is handed over exactly once, in order; the ones past the cap without their payload, as shed.
    assert [c[1] for c in got] == list(range(n))
    refused = [c for c in got if c[3] == 0]
    assert len(refused) == w.refused > 0
    assert all(c[2] for c in refused)
    assert w.shed == sum(c[2] for c in got)
    # Masks past the cap are dropped and counted, never silently.
    assert len([c for c in handle.calls if c[0] == 'mask']) + w.dropped['mask'] == n - 1
    assert w.lost == 0 and w.errors == 0


def test_items_below_the_cap_are_only_shed_beyond_max_backlog():
    handle = Blocked()
    w = SerialWorker(handle, max_backlog=5, max_queue=1000, stub=_stub)
    w.submit('frame', Frame(0), sheddable=True)
    assert handle.started.wait(5)
    for i in range(1, 50):
        w.submit('frame', Frame(i), sheddable=True)
    assert w.refused == 0 and w.queued_full == 49
    handle.release.set()
    _drain(w, handle, 50)
    shed = [c[1] for c in handle.calls if c[2]]
    assert len(shed) == 49 - 5  # the oldest, until max_backlog wait
    assert all(c[3] == PAYLOAD for c in handle.calls)


def test_stubs_are_capped_too_and_what_is_lost_is_counted():
    handle = Blocked()
    w = SerialWorker(handle, max_backlog=1, max_queue=3, stub=_stub, max_stubs=10)
    w.submit('frame', Frame(0), sheddable=True)
    assert handle.started.wait(5)
    accepted = sum(w.submit('frame', Frame(i), sheddable=True) for i in range(1, 101))
    assert accepted == 3 + 10
    assert w.lost == 100 - 13
    handle.release.set()
    _drain(w, handle, 14)
    assert len(handle.calls) == 14


def test_ticks_coalesce_and_control_items_are_never_dropped():
    handle = Blocked()
    w = SerialWorker(handle, max_backlog=1, max_queue=2, stub=_stub)
    w.submit('frame', Frame(0), sheddable=True)
    assert handle.started.wait(5)
    for _ in range(50):
        w.submit('tick', None, coalesce=True)
    for i in range(5):
        w.submit('frame', Frame(i + 1), sheddable=True)
    w.submit('config', None)
    handle.release.set()
    _drain(w, handle, 1 + 1 + 5 + 1)
    kinds = [c[0] for c in handle.calls]
    assert kinds.count('tick') == 1
    assert kinds.count('config') == 1
    assert kinds.count('frame') == 6


def test_queue_limit_is_beyond_max_backlog():
    for b in (1, 30, 1000):
        assert queue_limit(b) > b
    # The end-to-end tests switch shedding off with a huge max_backlog; the cap must not switch it back on.
    assert queue_limit(100000) >= 100000


def test_share_gil_lets_a_waiting_thread_in_quickly():
    """With a worker thread busy in Python, each GIL hand-back lets it run up to the switch interval (5 ms by
    default) before the thread that gave the GIL up gets it back; the executor thread hands it back at every
    wait and C call, so at 5 ms it kept up with too few callbacks and the DDS reader queues overflowed.

    Counted in work, not time: the busy thread's loop iterations per hand-back, in interleaved rounds at the
    default interval and at share_gil's, compared by their medians.
    """
    old = sys.getswitchinterval()
    stop = threading.Event()
    count = [0]

    def busy() -> None:
        while not stop.is_set():
            count[0] += 1

    def iterations_per_hand_back(k: int = 50) -> float:
        start = count[0]
        for _ in range(k):
            time.sleep(0)  # releases the GIL; taking it back waits for the busy thread to yield it
        return (count[0] - start) / k

    t = threading.Thread(target=busy, daemon=True)
    slow, fast = [], []
    try:
        t.start()
        for _ in range(5):
            sys.setswitchinterval(0.005)
            slow.append(iterations_per_hand_back())
            share_gil()
            assert sys.getswitchinterval() == pytest.approx(GIL_SWITCH_INTERVAL_S)
            fast.append(iterations_per_hand_back())
    finally:
        stop.set()
        t.join()
        sys.setswitchinterval(old)
    # The intervals differ tenfold; half is the margin.
    assert statistics.median(fast) < 0.5 * statistics.median(slow), (fast, slow)


def test_run_node_shares_the_gil_before_the_node_starts(monkeypatch):
    """run_node sets the switch interval first, so it holds however the node's start-up ends."""
    import rclpy

    from gait_common.errors import ConfigError
    from gait_common.node_util import run_node

    # No ROS context is needed to see the order (and the default one may be in use by another test).
    monkeypatch.setattr(rclpy, 'init', lambda args=None: None)
    monkeypatch.setattr(rclpy, 'try_shutdown', lambda: None)
    old = sys.getswitchinterval()
    seen = []

    def factory():
        seen.append(sys.getswitchinterval())
        raise ConfigError('refused on purpose')

    try:
        sys.setswitchinterval(0.005)
        assert run_node(factory, args=['gait_test']) == 2
    finally:
        sys.setswitchinterval(old)
    assert seen == [pytest.approx(GIL_SWITCH_INTERVAL_S)]


def test_worker_failures_while_shutting_down_are_not_reported_as_bugs():
    """Once the context is shut down, publishing fails: the worker counts it and warns once, not a traceback
    per message; while alive, a failure is still an error with its traceback."""
    logged = []

    class Log:
        def warning(self, m):
            logged.append(('warning', m))

        def error(self, m):
            logged.append(('error', m))

    alive = [True]

    def handle(kind, msg, shed):
        raise RuntimeError('publisher context is invalid')

    w = SerialWorker(handle, max_backlog=5, stub=_stub, logger=Log(), alive=lambda: alive[0])
    w.submit('frame', 1, sheddable=True)
    w.stop()
    assert w.errors == 1 and logged[0][0] == 'error' and 'Traceback' in logged[0][1]
    logged.clear()
    alive[0] = False
    w = SerialWorker(handle, max_backlog=5, stub=_stub, logger=Log(), alive=lambda: alive[0])
    for i in range(3):
        w.submit('frame', i, sheddable=True)
    w.stop()
    assert w.errors == 0 and w.unhandled_at_shutdown == 3
    assert logged == [('warning', 'shutting down: the messages still queued are not published')]


def test_params_files_are_read_from_the_ros_arguments_only():
    from gait_common.node_util import ros_params_files

    argv = ['fitter', '--params-file', 'not_ros.yaml', '--ros-args', '--params-file', 'a.yaml', '-p', 'x:=1',
            '--', '--params-file', 'app.yaml', '--ros-args', '--params-file', 'b.yaml']
    assert ros_params_files(argv) == ['a.yaml', 'b.yaml']
    assert ros_params_files(['fitter']) == []


def test_shared_only_keys_are_those_of_wildcard_sections_not_named_for_the_node(tmp_path):
    from gait_common.node_util import shared_only_keys

    class Named:
        def get_name(self) -> str:
            return 'gait_tracker'

    f = tmp_path / 'p.yaml'
    f.write_text('/**:\n  ros__parameters:\n    camera_height_m: 1.0\n    window_px: 5\n    events:\n'
                 '      min_prominence_px: 2.0\n    sync_window_s: 0.1\n'
                 '/**/gait_tracker:\n  ros__parameters:\n    window_px: 7\n'
                 'gait_fitter:\n  ros__parameters:\n    mode: keyframe\n')
    argv = ['tracker', '--ros-args', '--params-file', str(f), '-p', 'sync_window_s:=0.2']
    # window_px is named for this node (/**/gait_tracker), sync_window_s given with -p: those are its own.
    assert shared_only_keys(Named(), argv) == {'camera_height_m', 'events.min_prominence_px'}


def test_matched_counts_are_the_nodes_own_matches_and_leave_out_the_system_topics():
    import os

    import rclpy
    from std_msgs.msg import String

    from gait_common.node_util import QOS_STREAM, matched_counts

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=200 + os.getpid() % 30)
    try:
        a = rclpy.create_node('gait_match_a', context=context)
        b = rclpy.create_node('gait_match_b', context=context)
        a.create_publisher(String, 'gait_test/out', QOS_STREAM)
        a.create_subscription(String, 'gait_test/in', lambda _m: None, QOS_STREAM)
        a.create_publisher(String, '/diagnostics', 10)
        assert matched_counts(a) == {'matched_subscribers:/gait_test/out': 0, 'matched_publishers:/gait_test/in': 0}
        b.create_subscription(String, 'gait_test/out', lambda _m: None, QOS_STREAM)
        b.create_subscription(String, 'gait_test/out', lambda _m: None, QOS_STREAM)
        deadline = time.monotonic() + 10.0
        while matched_counts(a)['matched_subscribers:/gait_test/out'] < 2 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert matched_counts(a) == {'matched_subscribers:/gait_test/out': 2, 'matched_publishers:/gait_test/in': 0}
        b.create_publisher(String, 'gait_test/in', QOS_STREAM)
        while matched_counts(a)['matched_publishers:/gait_test/in'] < 1 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert matched_counts(a)['matched_publishers:/gait_test/in'] == 1
    finally:
        rclpy.try_shutdown(context=context)
