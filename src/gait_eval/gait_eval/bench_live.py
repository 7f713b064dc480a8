"""Live part of `make bench`: a bag played through the node chain, or through do-nothing relays, over DDS.

One run starts three processes (the real ``tracker``/``keyframes``/``fitter``, started as
:class:`gait_bringup.live.NodeProcesses` starts them, or the relays of :mod:`gait_eval.relay`) on a
private ``ROS_DOMAIN_ID`` with localhost discovery, waits until every endpoint is matched, plays the
bag's image, mask and camera_info topics from this process (:class:`gait_bringup.play.Player`, reliable)
and receives ``gait/status``, ``gait/joint_states`` and ``gait/key_frames`` here.

Measured per run: images published, statuses and JointStates received, dropped frames (images with no
FrameStatus at all, or answered ``skipped: shed``), sustained rate (JointStates per second), the latency of every JointState (receipt here minus the publication
here of the image with the same stamp, one monotonic clock), CPU seconds of each node process over the
run (``/proc/PID/stat`` utime + stime, from "ready" to "all answered") and its peak RSS (``VmHWM``).
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO, TypedDict

from gait_bringup.bagio import cdr_stamp_ns
from gait_common import names

#: Topics the player publishes (the ground-truth topics of synthetic bags are not played).
INPUT_TOPICS = ('/' + names.TOPIC_IMAGE, '/' + names.TOPIC_MASK, '/' + names.TOPIC_CAMERA_INFO)
#: Process names of a run, in start order.
ROLES = ('tracker', 'keyframes', 'fitter')
#: What each run kind starts.
KINDS = ('chain', 'chain:refined', 'relay:chain', 'relay:image')
#: Extra fitter arguments of a kind: 'chain:refined' releases each frame at the key frame after it.
_FITTER_ARGS = {'chain:refined': ['-p', 'release:=next_key_frame']}

#: QoS of every link, for the report.
QOS_TEXT = [
    ('camera/image_raw, camera/mask, camera/camera_info (player -> nodes)',
     'reliable, keep all, volatile (`QOS_INPUT_KEEP_ALL`, player and nodes; the nodes run with '
     '`input_qos:=reliable`, as `demo` and the tests do)'),
    ('gait/tracks, gait/cycle, gait/status, gait/joint_states, gait/key_frames (node -> node / bench)',
     'reliable, keep all, volatile (`QOS_STREAM`)'),
    ('bench receiver (status, joint_states, key_frames)', 'reliable, keep last 1000, volatile'),
]


def _clk_tck() -> int:
    return os.sysconf('SC_CLK_TCK')


def proc_cpu_s(pid: int) -> float | None:
    """utime + stime of a live process (all its threads), in seconds; None once it is gone."""
    try:
        text = Path(f'/proc/{pid}/stat').read_text()
    except OSError:
        return None
    fields = text[text.rfind(')') + 2:].split()
    return (int(fields[11]) + int(fields[12])) / _clk_tck()


def proc_peak_rss_mb(pid: int) -> float | None:
    """Peak resident set (VmHWM) of a live process, in MiB."""
    try:
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith('VmHWM:'):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


@dataclass
class LiveRun:
    """What one live run measured (times in s)."""

    name: str
    kind: str
    rate: float
    bag_fps: float
    frames: int = 0
    statuses: int = 0
    joint_states: int = 0
    outcomes: dict[str, int] = field(default_factory=dict)
    play_s: float = 0.0
    wall_s: float = 0.0
    js_wall_s: float = 0.0
    #: (image index in play order, latency_s, held, sent_s): one per JointState received; sent_s from the first
    #: image sent.
    latencies: list[tuple[int, float, bool, float]] = field(default_factory=list)
    #: First JointState received, from the first image sent (s).
    first_js_s: float | None = None
    #: One per KeyFrame: frame_index, confirmed_frame_index, latency_s (receipt minus publication of its image).
    key_frames: list[dict] = field(default_factory=list)
    first_confirmed_index: int | None = None
    #: Play-order indices of the images that got no FrameStatus.
    lost_indices: list[int] = field(default_factory=list)
    cpu_s: dict[str, float] = field(default_factory=dict)
    startup_cpu_s: dict[str, float] = field(default_factory=dict)
    peak_rss_mb: dict[str, float] = field(default_factory=dict)
    bench_cpu_s: float = 0.0
    returncodes: dict[str, int] = field(default_factory=dict)
    log_tails: dict[str, str] = field(default_factory=dict)
    error: str = ''
    #: With ``max_ahead``: the limit, the waits given up and the longest wait (s).
    ahead: dict = field(default_factory=dict)

    @property
    def lost(self) -> int:
        """Images that got no FrameStatus at all."""
        return self.frames - self.statuses

    @property
    def shed(self) -> int:
        """Images the chain answered with ``skipped: shed`` (dropped under overload)."""
        return self.outcomes.get('skipped:shed', 0)

    @property
    def dropped(self) -> int:
        """Images dropped: lost on the way, or shed by the chain."""
        return self.lost + self.shed

    @property
    def sustained_fps(self) -> float:
        """JointStates per second, from the first image sent to the last JointState received."""
        return self.joint_states / self.js_wall_s if self.js_wall_s > 0 else float('nan')

    @property
    def answered_fps(self) -> float:
        """FrameStatuses per second, from the first image sent to the last status received."""
        return self.statuses / self.wall_s if self.wall_s > 0 else float('nan')

    def as_dict(self) -> dict:
        d = {k: getattr(self, k) for k in self.__dataclass_fields__}
        for k in ('lost', 'shed', 'dropped', 'sustained_fps', 'answered_fps'):
            d[k] = getattr(self, k)
        return d


class _PlayState(TypedDict):
    done: bool
    first: float | None  # monotonic time of the first and last image published
    last: float | None


class _Procs:
    """The three processes of a run; stopped with SIGINT (clean rclpy shutdown), then SIGKILL."""

    def __init__(self, env: dict[str, str], log_dir: Path) -> None:
        self.env, self.log_dir = env, log_dir
        self.procs: dict[str, subprocess.Popen] = {}
        self.logs: dict[str, TextIO] = {}
        log_dir.mkdir(parents=True, exist_ok=True)

    def start(self, name: str, cmd: list[str]) -> None:
        log = open(self.log_dir / f'{name}.log', 'w')  # noqa: SIM115 - closed in stop()
        self.logs[name] = log
        self.procs[name] = subprocess.Popen(cmd, env=self.env, stdout=log, stderr=subprocess.STDOUT,
                                            stdin=subprocess.DEVNULL)

    def cpu(self) -> dict[str, float | None]:
        return {n: proc_cpu_s(p.pid) for n, p in self.procs.items()}

    def stop(self) -> dict[str, int]:
        for p in self.procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        codes = {}
        for name, p in self.procs.items():
            for sig, wait_s in ((None, 5.0), (signal.SIGTERM, 2.0), (signal.SIGKILL, 10.0)):
                if sig is not None:
                    p.send_signal(sig)
                try:
                    codes[name] = p.wait(timeout=wait_s)
                    break
                except subprocess.TimeoutExpired:
                    continue
            self.logs[name].close()
        return codes


def _commands(kind: str, params_file: str) -> dict[str, list[str]]:
    if kind.startswith('chain'):
        from gait_bringup.live import CHAIN, find_executable

        # Exactly the command line of gait_bringup.live.NodeProcesses.start (plus _FITTER_ARGS).
        return {exe: [find_executable(pkg, exe), '--ros-args', '--params-file', params_file,
                      '-p', 'input_qos:=reliable', *(_FITTER_ARGS.get(kind, []) if exe == 'fitter' else [])]
                for pkg, exe in CHAIN}
    mode = kind.split(':', 1)[1]
    return {role: [sys.executable, '-m', 'gait_eval.relay', role, '--mode', mode] for role in ROLES}


def run(bag, *, kind: str = 'chain', rate: float = 1.0, bag_fps: float = 30.0, name: str = '',
        params_file=None, log_dir, settle_s: float = 6.0, discovery_timeout_s: float = 30.0,
        max_s: float = 300.0, max_ahead: int = 0) -> LiveRun:
    """Play ``bag`` (its input topics) at ``rate`` (1 = the bag's timing, 0 = unpaced) through ``kind``;
    ``max_ahead`` > 0: at most that many images ahead of the first stage's answers (``play --max-ahead``)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import Image, JointState

    from gait_bringup.live import close_context
    from gait_bringup.pipeline import default_params_file
    from gait_bringup.play import AheadLimit, Player
    from gait_bringup.readiness import ChainWatch, chain_topics
    from gait_msgs.msg import FrameStatus, KeyFrame, Tracks

    if kind not in KINDS:
        msg = f'kind must be one of {KINDS}, got {kind!r}'
        raise ValueError(msg)
    result = LiveRun(name or f'{kind}@{rate:g}', kind, rate, bag_fps)
    domain_id = random.randint(201, 232)  # the tests and demo draw from 100..200
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONUNBUFFERED'] = '1'
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    log_dir = Path(log_dir)
    procs = _Procs(env, log_dir)
    for proc_name, cmd in _commands(kind, str(params_file or default_params_file())).items():
        procs.start(proc_name, cmd)

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    lock = threading.Lock()
    published: dict[int, float] = {}
    statuses: dict[int, tuple] = {}
    js_recv: dict[int, float] = {}
    kfs: list[tuple] = []
    last_change = [time.monotonic()]
    bench_cpu0 = time.process_time()
    state: _PlayState = {'done': False, 'first': None, 'last': None}
    nodes: list = []
    try:
        node = rclpy.create_node('gait_bench_receiver', context=context)
        play_node = rclpy.create_node('gait_bench_player', context=context)
        nodes += [node, play_node]
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        player = Player(play_node, qos='reliable')
        player.prepare(bag, topics=INPUT_TOPICS)
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                         durability=DurabilityPolicy.VOLATILE)

        def on_status(raw):
            t = time.monotonic()
            st = deserialize_message(raw, FrameStatus)
            stamp = int(st.header.stamp.sec) * 1_000_000_000 + int(st.header.stamp.nanosec)
            with lock:
                statuses[stamp] = (int(st.frame_index), int(st.outcome), st.reason, st.timing, t)
                last_change[0] = t

        def on_js(raw):
            t = time.monotonic()
            with lock:
                js_recv.setdefault(cdr_stamp_ns(raw), t)

        def on_kf(raw):
            t = time.monotonic()
            k = deserialize_message(raw, KeyFrame)
            stamp = int(k.header.stamp.sec) * 1_000_000_000 + int(k.header.stamp.nanosec)
            with lock:
                kfs.append((int(k.frame_index), int(k.confirmed_frame_index), stamp, t))

        subs = {names.TOPIC_STATUS: node.create_subscription(FrameStatus, names.TOPIC_STATUS, on_status, qos,
                                                             raw=True),
                names.TOPIC_JOINT_STATES: node.create_subscription(JointState, names.TOPIC_JOINT_STATES, on_js,
                                                                   qos, raw=True)}
        ahead = AheadLimit(max_ahead) if max_ahead > 0 else None
        if ahead is not None:  # the first stage's output: the tracker's tracks, or the first relay's images
            stage1 = names.TOPIC_TRACKS if kind in ('chain', 'chain:refined', 'relay:chain') else 'relay/image_1'
            stage1_type = Tracks if stage1 == names.TOPIC_TRACKS else Image
            subs[stage1] = node.create_subscription(stage1_type, stage1, ahead.answered_raw, qos, raw=True)
        if kind.startswith('chain'):
            subs[names.TOPIC_KEY_FRAMES] = node.create_subscription(KeyFrame, names.TOPIC_KEY_FRAMES, on_kf,
                                                                    qos, raw=True)
        # Ready: the nodes subscribe to what is played, their outputs reach us, and the links between
        # them exist in the graph. Then the stage nodes' links matched on both sides, as they report it
        # (ChainWatch); the relays report nothing, so they get a grace period for their endpoints to match.
        image_topic, mask_topic = INPUT_TOPICS[0], INPUT_TOPICS[1]
        links = ([names.TOPIC_TRACKS, names.TOPIC_CYCLE] if kind in ('chain', 'chain:refined', 'relay:chain')
                 else ['relay/image_1', 'relay/image_2'])
        watch = ChainWatch(node) if kind in ('chain', 'chain:refined') else None
        unmatched = ['the graph itself is not complete']
        deadline = time.monotonic() + discovery_timeout_s
        while True:
            executor.spin_once(timeout_sec=0.05)
            ok = (player.publishers[image_topic].get_subscription_count() >= 1
                  and player.publishers[mask_topic].get_subscription_count() >= 3
                  and all(s.get_publisher_count() >= 1 for s in subs.values())
                  and all(node.count_publishers('/' + t) >= 1 and node.count_subscribers('/' + t) >= 1
                          for t in links))
            if ok:
                unmatched = watch.unmatched(chain_topics()) if watch is not None else []
                if not unmatched:
                    break
            dead = {n: p.poll() for n, p in procs.procs.items() if p.poll() is not None}
            if dead or time.monotonic() > deadline:
                msg = (f'the {kind} processes did not come up within {discovery_timeout_s} s (exited: {dead}; '
                       f'unmatched: {"; ".join(unmatched)})')
                raise RuntimeError(msg)
        t_grace = time.monotonic() + (0.0 if watch is not None else 1.0)
        while time.monotonic() < t_grace:
            executor.spin_once(timeout_sec=0.05)
        cpu_ready = procs.cpu()
        result.startup_cpu_s = {n: v for n, v in cpu_ready.items() if v is not None}

        def on_publish(topic, raw):
            if topic != image_topic:
                return
            t = time.monotonic()
            with lock:
                published[cdr_stamp_ns(raw)] = t
                if state['first'] is None:
                    state['first'] = t
                state['last'] = t

        player.on_publish = on_publish

        def play():
            try:
                player.play(bag, rate=rate, topics=INPUT_TOPICS, ahead=ahead)
            finally:
                state['done'] = True

        thread = threading.Thread(target=play, daemon=True)
        t_start = time.monotonic()
        thread.start()
        while True:
            executor.spin_once(timeout_sec=0.02)
            now = time.monotonic()
            if now - t_start > max_s:
                result.error = f'stopped after {max_s:.0f} s'
                break
            if state['done']:
                with lock:
                    n_status, idle = len(statuses), now - last_change[0]
                n_images = player.published.get(image_topic, 0)
                if n_status >= n_images or (idle > settle_s and now - (state['last'] or now) > settle_s):
                    break
        # A frame's JointState and FrameStatus travel on different topics: let the last JointStates land.
        t_grace = time.monotonic() + 1.0
        while time.monotonic() < t_grace:
            with lock:
                fitted = sum(1 for s in statuses.values() if s[1] == 0)
                if len(js_recv) >= fitted:
                    break
            executor.spin_once(timeout_sec=0.02)
        thread.join(timeout=5)
        cpu_done = procs.cpu()
        result.cpu_s = {n: done - ready for n, done in cpu_done.items()
                        if done is not None and (ready := cpu_ready.get(n)) is not None}
        result.peak_rss_mb = {n: v for n, p in procs.procs.items() if (v := proc_peak_rss_mb(p.pid)) is not None}
        result.bench_cpu_s = time.process_time() - bench_cpu0
        result.frames = player.published.get(image_topic, 0)
        if ahead is not None:
            result.ahead = {'limit': ahead.limit, 'timeouts': ahead.timeouts, 'max_wait_s': ahead.max_wait_s}
    except Exception as err:  # noqa: BLE001 - a failed run is reported, the bench goes on
        result.error = f'{type(err).__name__}: {err}'
    finally:
        result.returncodes = procs.stop()
        close_context(context, nodes)
    for n in procs.procs:
        try:
            lines = (log_dir / f'{n}.log').read_text(errors='replace').splitlines()
        except OSError:
            lines = []
        result.log_tails[n] = '\n'.join(lines[-5:])

    with lock:
        result.statuses = len(statuses)
        result.joint_states = len(js_recv)
        for _idx, outcome, reason, _timing, _t in statuses.values():
            key = 'fitted' if outcome == 0 else f'skipped:{reason}'
            result.outcomes[key] = result.outcomes.get(key, 0) + 1
        first, last_pub = state.get('first'), state.get('last')
        if first is not None and last_pub is not None:
            result.play_s = last_pub - first
            t_end = max([s[4] for s in statuses.values()], default=last_pub)
            result.wall_s = t_end - first
            result.js_wall_s = max(js_recv.values(), default=first) - first
            result.first_js_s = (min(js_recv.values()) - first) if js_recv else None
        order = sorted(published)
        play_index = {st: i for i, st in enumerate(order)}
        result.lost_indices = [i for i, st in enumerate(order) if st not in statuses]
        confirmed = sorted(k[1] for k in kfs)
        result.first_confirmed_index = confirmed[0] if confirmed else None
        for stamp, t in js_recv.items():
            sent = published.get(stamp)
            st = statuses.get(stamp)
            if sent is None:
                continue
            idx = st[0] if st is not None else -1
            if kind != 'chain':
                held = False  # relays hold nothing; the refined chain holds every frame (reported whole)
            else:
                # The fitter holds every frame until the first key frame reaches it (the GaitCycle of the
                # frame that confirms it); from then on each frame is released as it arrives.
                held = result.first_confirmed_index is None or idx < result.first_confirmed_index
            result.latencies.append((play_index[stamp], t - sent, held, sent - (first or sent)))
        result.latencies.sort()
        for idx, conf, stamp, t in sorted(kfs):
            sent = published.get(stamp)
            result.key_frames.append({'frame_index': idx, 'confirmed_frame_index': conf,
                                      'latency_s': (t - sent) if sent is not None else None})
    return result
