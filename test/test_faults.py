"""Faults in the live chain: a node killed mid-stream and restarted, best-effort input, mismatched QoS.

The nodes run as separate processes over DDS (isolated ROS_DOMAIN_ID, localhost only), fed in real time
from a synthetic walk long enough to watch the recovery (the walker goes right, back and right again,
270 frames at 25 fps). The fitter runs without its factor searches so that it keeps up with the stream
on a small machine; what is tested here is the plumbing, not the fit.
"""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import read_bag, stamp_ns

from gait_bringup.pipeline import default_params_file
from gait_common import names
from gait_msgs.msg import FrameStatus
from gait_sim.make_bag import START_S, BagSpec

pytestmark = pytest.mark.live

DOMAIN_ID = 150 + os.getpid() % 50
#: Frames of each leg of the walk (the walker stays in view for 90 frames at 320x240, 7 m).
LEG_FRAMES = 90
#: Kill well after the first key frame (before it the fitter holds its frames, which die with it), restart
#: 0.4 s later.
KILL_AT, RESTART_AT = 80, 90
#: Frames of the killed node's input that may be lost with it, before KILL_AT: its worker's backlog
#: (max_backlog_frames = 30 before it sheds) and what is in flight.
IN_FLIGHT = 40
#: Frames the restarted process may need to start and be discovered (a Python node takes 2-3 s, more on a
#: loaded machine).
START_UP = 140


@pytest.fixture(scope='module')
def fast_params(tmp_path_factory) -> Path:
    data = yaml.safe_load(default_params_file().read_text())
    data['gait_fitter']['ros__parameters'].update(tune_factors=False, tune_width=False, key_frame_time_range_s=0.0)
    p = tmp_path_factory.mktemp('params') / 'fast.yaml'
    p.write_text(yaml.safe_dump(data))
    return p


@pytest.fixture(scope='module')
def walk_bag(tmp_path_factory):
    """(bag path, ground-truth key frames, frames, period): right, back and right again, 3 x 90 frames at 25 fps."""
    from gait_eval.soak import round_trip_walk, write_walk_bag

    walk = round_trip_walk(BagSpec(n_frames=LEG_FRAMES), legs=3)
    path = tmp_path_factory.mktemp('walk') / 'walk'
    write_walk_bag(path, walk)
    return path, walk.key_frames, len(walk.frames), walk.period_ns


def _index(msg, period_ns: int) -> int:
    return round((stamp_ns(msg) - START_S * 1_000_000_000) / period_ns)


def _run_with_fault(walk_bag, fast_params, tmp_path, node: tuple[str, str]):
    from gait_bringup.live import run_live

    bag, _, _, _ = walk_bag
    package, exe = node
    events: dict[str, float] = {}
    published: dict[int, int] = {}  # image number (0-based) -> wall-clock ns of its publication

    def during(procs, n_images):
        published[n_images - 1] = time.time_ns()
        if n_images == KILL_AT:
            procs.kill(exe)
            events['killed'] = time.monotonic()
        elif n_images == RESTART_AT:
            procs.start(package, exe)
            events['restarted'] = time.monotonic()

    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    out = tmp_path / 'out'
    res = run_live(bag, out, params_file=fast_params, rate=1.0, domain_id=DOMAIN_ID, settle_s=4.0, linger_s=2.0,
                   during=during)
    return res, out, events, published


def _spans(frames: list[int]) -> str:
    """Sorted frame numbers as runs: ``[3, 4, 5, 9]`` -> ``'3-5, 9'``."""
    runs: list[list[int]] = []
    for f in frames:
        if runs and f == runs[-1][1] + 1:
            runs[-1][1] = f
        else:
            runs.append([f, f])
    return ', '.join(str(a) if a == b else f'{a}-{b}' for a, b in runs) or 'none'


def _received(out, topic: str, period: int) -> list[tuple[int, int]]:
    """(frame, wall-clock ns of receipt) of each message on ``topic``: the recorder logs receive times."""
    from rclpy.serialization import deserialize_message

    from gait_bringup.bagio import read_raw, ros_message_class

    return [(_index(deserialize_message(raw, ros_message_class(t)), period), log_ns)
            for _, t, log_ns, raw in read_raw(out, topics=[topic])]


@pytest.mark.parametrize('node', [('gait_tracker', 'tracker'), ('gait_keyframes', 'keyframes'),
                                  ('gait_fitter', 'fitter')], ids=['tracker', 'keyframes', 'fitter'])
def test_kill_and_restart_a_node_mid_stream(walk_bag, fast_params, tmp_path, node):
    _, truth, n, period = walk_bag
    res, out_bag, events, published = _run_with_fault(walk_bag, fast_params, tmp_path, node)
    out = read_bag(out_bag)
    logs = {k: v[-3000:] for k, v in res.logs.items()}
    assert {'killed', 'restarted'} <= set(events), events
    assert res.summary.frames_in == n
    # The restarted node and the two others run to the end and stop cleanly.
    assert all(code in (0, -2) for code in res.returncodes.values()), (res.returncodes, logs)
    for name, text in res.logs.items():
        assert 'Traceback' not in text, (name, text[-3000:])

    statuses = out.get(names.TOPIC_STATUS, [])
    idx = [_index(s, period) for s in statuses]
    twice = sorted({i for i in idx if idx.count(i) > 1})
    assert not twice, ('exactly one status per frame; more than one for ' + ', '.join(
        f'{i}: {[(s.reason, s.detail) for s, j in zip(statuses, idx, strict=True) if j == i]}' for i in twice),
        {k: v for k, v in logs.items() if k == node[1]})
    assert set(idx) <= set(range(n))
    missing = sorted(set(range(n)) - set(idx))
    # Only frames published while the node was down (or queued in it when it died) have no status.
    assert all(KILL_AT - IN_FLIGHT <= i <= RESTART_AT + START_UP for i in missing), (
        f'frames without a status: {_spans(missing)}, allowed {KILL_AT - IN_FLIGHT}-{RESTART_AT + START_UP}', logs)
    assert missing, 'a node that was killed must have lost some frames (or the fault was not injected)'
    resumed = max(missing) + 1
    assert resumed < n - 30, f'the chain came back only at frame {resumed} of {n}: {logs}'
    assert set(range(resumed, n)) <= set(idx)

    fitted = sorted(_index(s, period) for s in statuses if s.outcome == FrameStatus.OUTCOME_FITTED)
    js = _received(out_bag, names.TOPIC_JOINT_STATES, period)
    assert sorted(i for i, _ in js) == fitted
    # From the first frame the restarted chain saw, the frames are fitted again (or, on a loaded machine,
    # shed with their status: the chain is back, and overload is not what this test is about) ...
    # A restarted fitter first hears key-frame stage outputs of frames whose masks went out before it was
    # discovered: those frames rightly say no_mask (the key-frame stage's confirmation lag, 14 frames, plus its
    # queue), so the count starts after them.
    no_mask = {_index(s, period) for s in statuses if s.reason == FrameStatus.REASON_NO_MASK}
    start = resumed
    while start in no_mask and start < resumed + 30:
        start += 1
    tail = range(start, n)
    shed = {_index(s, period) for s in statuses if s.reason == FrameStatus.REASON_SHED}
    n_fit = sum(i in set(fitted) for i in tail)
    why = {}
    for s in statuses:
        i = _index(s, period)
        if i >= resumed and s.outcome != FrameStatus.OUTCOME_FITTED:
            why.setdefault(s.reason, []).append(i)
    assert n_fit + sum(i in shed for i in tail) >= 0.8 * len(tail), (resumed, start, fitted[-10:], why)
    # (At least a quarter fitted: on a loaded 2-core machine many of the tail frames can be shed; a chain
    # that never came back fits none.)
    assert n_fit >= 0.25 * len(tail), (resumed, start, n_fit, len(tail))
    # ... and fitting resumes within about one gait cycle of the next key frame being confirmed (in frames), while
    # the stream still plays: the first JointState after the restart arrives before the last image is published
    # (a restarted node that sat on its input would answer only at the end; no wall-clock threshold, the machine
    # may be loaded).
    cycle_frames = 2 * float(np.median(np.diff(truth)))
    next_kf = min(k for k in truth if k >= resumed)
    lag = 12 + 2  # the event detector's confirmation lag, plus the support refinement
    due_frame = min(n - 1, round(next_kf + lag + cycle_frames))
    assert min(i for i in fitted if i >= resumed) <= due_frame, (resumed, due_frame, fitted[:10])
    first_after = min((t for i, t in js if i >= resumed), default=None)
    assert first_after is not None
    assert first_after < published[n - 1], ('no JointState after the restart until the stream ended', logs)


# -- QoS ------------------------------------------------------------------------------------------------
class Chain:
    """The three node processes with a given input QoS, a player and a status monitor (no recording)."""

    def __init__(self, tmp_path: Path, params_file, node_qos: str, player_qos: str) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from sensor_msgs.msg import JointState

        from gait_bringup.live import CHAIN, NodeProcesses
        from gait_bringup.play import Player
        from gait_bringup.readiness import ChainWatch
        from gait_common.node_util import QOS_STREAM

        env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                   PYTHONUNBUFFERED='1')
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        self.log_dir = tmp_path / 'logs'
        self.procs = NodeProcesses(env, str(params_file), self.log_dir, ['-p', f'input_qos:={node_qos}'])
        for pkg, exe in CHAIN:
            self.procs.start(pkg, exe)
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=DOMAIN_ID)
        self.node = rclpy.create_node('gait_fault_test', context=self.context)
        self.watch = ChainWatch(self.node)
        self.player = Player(self.node, qos=player_qos)
        self.lock = threading.Lock()
        self.statuses: list[int] = []
        self.shed: list[str] = []  # the details of the statuses that say shed
        self.joint_states = 0

        def on_status(m):
            with self.lock:
                self.statuses.append(stamp_ns(m))
                if m.reason == FrameStatus.REASON_SHED:
                    self.shed.append(m.detail)

        def on_js(_m):
            with self.lock:
                self.joint_states += 1

        self.sub = self.node.create_subscription(FrameStatus, names.TOPIC_STATUS, on_status, QOS_STREAM)
        self.node.create_subscription(JointState, names.TOPIC_JOINT_STATES, on_js, QOS_STREAM)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def wait_up(self, bag, timeout: float = 60.0, *, matched: bool = True) -> None:
        """Until the graph is complete and, with ``matched``, every link matched (as the nodes report it)."""
        from gait_bringup.readiness import chain_topics

        self.player.prepare(bag)
        deadline = time.monotonic() + timeout
        unmatched = ['the graph itself is not complete']
        while time.monotonic() < deadline:
            # Graph counts first (with mismatched QoS nothing ever matches: matched=False).
            if self.node.count_subscribers('/' + names.TOPIC_IMAGE) >= 1 \
                    and self.node.count_subscribers('/' + names.TOPIC_MASK) >= 3 \
                    and self.node.count_publishers('/' + names.TOPIC_STATUS) >= 1:
                unmatched = self.watch.unmatched(chain_topics()) if matched else []
                if not unmatched:
                    return
            dead = {n: p.poll() for n, p in self.procs.procs.items() if p.poll() is not None}
            assert not dead, (dead, self.logs())
            time.sleep(0.1)
        pytest.fail(f'the chain did not come up in {timeout} s (unmatched: {unmatched}): {self.logs()}')

    def wait_statuses(self, n: int, idle_s: float = 5.0) -> None:
        """Until ``n`` statuses have come, or none for ``idle_s``."""
        last, changed = -1, time.monotonic()
        while time.monotonic() - changed < idle_s:
            with self.lock:
                k = len(self.statuses)
            if k != last:
                last, changed = k, time.monotonic()
            if k >= n:
                return
            time.sleep(0.1)

    def logs(self) -> dict[str, str]:
        return {p.name.removesuffix('.log'): p.read_text(errors='replace') for p in self.log_dir.glob('*.log')}

    def close(self) -> dict[str, int]:
        from gait_bringup.live import close_context

        try:
            self.executor.shutdown(timeout_sec=2)
        finally:
            codes = self.procs.stop()
            close_context(self.context, [self.node])  # its best-effort player must not outlive the test
        return codes


def test_best_effort_input_with_reliable_internal_streams(default_bag, fast_params, tmp_path):
    """A camera-like best-effort publisher against nodes with input_qos:=sensor_data."""
    bag = read_bag(default_bag)
    n = len(bag[names.TOPIC_IMAGE])
    chain = Chain(tmp_path, fast_params, 'sensor_data', 'sensor_data')
    try:
        chain.wait_up(default_bag)  # every link matched: best effort has no history for late joiners
        chain.player.play(default_bag, rate=1.0)
        chain.wait_statuses(n)
    finally:
        codes = chain.close()
    logs = chain.logs()
    assert all(c in (0, -2) for c in codes.values()), (codes, logs)
    assert chain.player.published['/' + names.TOPIC_IMAGE] == n
    stamps = chain.statuses
    assert len(stamps) == len(set(stamps)), 'exactly one status per frame'
    assert set(stamps) <= {stamp_ns(m) for m in bag[names.TOPIC_IMAGE]}
    # Best effort may lose a frame on a loaded machine, but not the stream.
    assert len(stamps) >= 0.9 * n, (len(stamps), logs)
    assert chain.joint_states >= 0.8 * n
    for name, text in logs.items():
        assert 'incompatible QoS' not in text and 'Traceback' not in text, (name, text[-2000:])


def _play_through_chain(default_bag, fast_params, tmp_path, *args: str, timeout: float = 180.0):
    """The `play` executable with ``args`` against the three nodes, once they and this test's status reader are
    matched; ``(play's CompletedProcess, the Chain (closed), the nodes' exit codes, the bag's images)``."""
    import subprocess

    from gait_bringup.live import find_executable

    images = read_bag(default_bag)[names.TOPIC_IMAGE]
    chain = Chain(tmp_path, fast_params, 'reliable', 'reliable')
    try:
        # This test's own status reader is its own business: matched by the fitter before play starts (play
        # cannot wait for readers its graph does not show yet).
        status = '/' + names.TOPIC_STATUS
        assert _wait(lambda: chain.sub.get_publisher_count() >= 1 and not chain.watch.unmatched([status]), 60), \
            chain.watch.unmatched([status])
        env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
        res = subprocess.run([find_executable('gait_bringup', 'play'), str(default_bag), '--wait-chain',
                              '--wait-timeout', '60', *args], capture_output=True, text=True, timeout=timeout,
                             env=env, stdin=subprocess.DEVNULL)
        chain.wait_statuses(len(images))
    finally:
        codes = chain.close()
    assert res.returncode == 0, res.stdout + res.stderr
    assert 'Traceback' not in res.stderr, res.stderr
    assert all(c in (0, -2) for c in codes.values()), (codes, chain.logs())
    return res, chain, images


def test_play_wait_chain_starts_when_the_chain_is_matched(default_bag, fast_params, tmp_path):
    """`play --wait-chain` started with the nodes: it waits for them (no warning), and every image gets its status."""
    res, chain, images = _play_through_chain(default_bag, fast_params, tmp_path)
    assert 'warning' not in res.stderr, res.stderr
    want, got = [stamp_ns(m) for m in images], set(chain.statuses)
    missing = [i for i, t in enumerate(want) if t not in got]
    assert not missing and len(chain.statuses) == len(images), (f'frames without a status: {_spans(missing)}',
                                                                res.stderr)


def test_play_max_ahead_unpaced_sheds_nothing(default_bag, fast_params, tmp_path):
    """`play -r 0 --max-ahead 4`: as fast as the chain takes the images, and the tracker sheds none (without a
    limit, images faster than it takes them are shed: test_a_10x_burst_is_shed_and_every_frame_accounted_for)."""
    res, chain, images = _play_through_chain(default_bag, fast_params, tmp_path, '-r', '0', '--max-ahead', '4',
                                             '--ahead-timeout', '30', timeout=240.0)
    n = len(images)
    assert f'flow: at most 4 images ahead of the chain: {n} answered' in res.stdout, res.stdout
    assert '0 given up' in res.stdout, res.stdout
    assert len(chain.statuses) == n, (len(chain.statuses), res.stdout)
    assert not [d for d in chain.shed if 'tracker' in d], chain.shed


def test_mismatched_qos_is_reported_not_silent(default_bag, fast_params, tmp_path):
    """A best-effort publisher cannot feed a reliable subscription: each node says so in its log."""
    chain = Chain(tmp_path, fast_params, 'reliable', 'sensor_data')
    try:
        chain.wait_up(default_bag, matched=False)
        deadline = time.monotonic() + 15.0
        while time.monotonic() < deadline:
            logs = chain.logs()
            if all('incompatible QoS' in logs.get(name, '') for name in ('tracker', 'keyframes', 'fitter')):
                break
            time.sleep(0.2)
    finally:
        codes = chain.close()
    logs = chain.logs()
    assert all(c in (0, -2) for c in codes.values()), (codes, logs)
    for name in ('tracker', 'keyframes', 'fitter'):
        assert 'incompatible QoS' in logs[name], (name, logs[name][-2000:])
        assert 'input_qos:=sensor_data' in logs[name]
    assert names.TOPIC_IMAGE in logs['tracker'] and names.TOPIC_MASK in logs['fitter']


# -- load ---------------------------------------------------------------------------------------------------
def test_a_10x_burst_is_shed_and_every_frame_accounted_for(tmp_path):
    """A burst at 10x the nominal rate (the soak's, shortened): each image ends in exactly one FrameStatus.

    Before the keyframes node had a worker and the reliable inputs were KEEP_ALL, a 10 s burst left 8 to 387
    of 3000 images with no status at all (lost in a DDS reader's history or behind a starved callback).
    """
    from gait_eval.soak import SHED_STAGES, run_soak

    r = run_soak(minutes=0.25, fps=30.0, burst=True, burst_factor=10.0, burst_seconds=5.0, settle_s=5.0,
                 domain_id=DOMAIN_ID, log_dir=tmp_path / 'logs', spec=BagSpec(n_frames=LEG_FRAMES, fps=30.0),
                 progress=lambda _line: None)
    logs = {p.name: p.read_text(errors='replace')[-2000:] for p in (tmp_path / 'logs').glob('*.log')}
    assert all(c in (0, -2, 130) for c in r.returncodes.values()), (r.returncodes, logs)
    soak, burst = r.phases
    assert burst.frames >= 1400
    for ph in (soak, burst):
        assert ph.unaccounted == 0, (ph.name, ph.frames, ph.with_status, ph.tracks, ph.cycles, logs)
    assert r.duplicates == 0
    # The chain cannot keep up with 300 fps here: it sheds, and says which node shed what.
    assert burst.shed > 0
    assert sum(burst.shed_by.get(k, 0) for k in SHED_STAGES) == burst.shed, burst.shed_by
    for name, text in logs.items():
        assert 'Traceback' not in text and 'item lost' not in text, (name, text)


def _rclpy_node(name: str):
    import rclpy

    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    return context, rclpy.create_node(name, context=context)


def _wait(cond, timeout: float = 20.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.05)
    return False


def test_reliable_input_keeps_what_a_busy_node_has_not_taken_yet():
    """``input_qos:=reliable``: 300 images arrive while the node's executor is busy; none is overwritten.

    With the former KEEP_LAST 100 subscription, only the last 100 were left when the callbacks ran.
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import Image

    from gait_common.node_util import QOS_INPUT_RELIABLE, input_qos

    context, node = _rclpy_node('gait_qos_test')
    try:
        got: list[int] = []
        pub = node.create_publisher(Image, 'qos_test/image', QOS_INPUT_RELIABLE)  # the player's profile
        sub = node.create_subscription(Image, 'qos_test/image', lambda m: got.append(m.header.stamp.sec),
                                       input_qos('reliable'))
        assert _wait(lambda: pub.get_subscription_count() >= 1 and sub.get_publisher_count() >= 1)
        time.sleep(0.5)
        msg = Image(height=48, width=64, encoding='mono8', step=64, data=bytes(64 * 48))
        for i in range(300):  # nobody spins meanwhile: the executor is "busy"
            msg.header.stamp.sec = i
            pub.publish(msg)
            time.sleep(0.002)
        time.sleep(1.0)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        end = time.monotonic() + 10
        while len(got) < 300 and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.1)
        executor.shutdown()
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    assert got == list(range(300))


def test_record_writes_what_it_received_before_sigterm(tmp_path):
    """`record` stopped by SIGTERM right after a fast burst: every message delivered to it is in the bag."""
    import signal
    import subprocess

    import rclpy
    from std_msgs.msg import String

    from gait_bringup.bagio import read_raw
    from gait_bringup.live import find_executable
    from gait_common.node_util import QOS_STREAM

    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    out = tmp_path / 'rec'
    proc = subprocess.Popen([find_executable('gait_bringup', 'record'), '-o', str(out), 'rec_test/data'],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
    context, node = _rclpy_node('gait_record_test')
    try:
        pub = node.create_publisher(String, 'rec_test/data', QOS_STREAM)
        assert _wait(lambda: pub.get_subscription_count() >= 1, 30), proc.stdout.read1().decode() \
            if proc.poll() is not None else 'recorder not matched'
        time.sleep(0.5)
        n = 3000
        for i in range(n):
            pub.publish(String(data=f'{i:06d}' + 'x' * 2000))
        # KEEP_ALL: publish returns once the sample is in the writer; wait until the reader has it all.
        assert _wait(lambda: pub.wait_for_all_acked(rclpy.duration.Duration(seconds=0.1)), 30)
        proc.send_signal(signal.SIGTERM)
        text = proc.communicate(timeout=60)[0].decode()
    finally:
        if proc.poll() is None:
            proc.kill()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    assert proc.returncode == 0, text
    assert sum(1 for _ in read_raw(out)) == n, text
