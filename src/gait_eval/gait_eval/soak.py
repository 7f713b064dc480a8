"""`make soak` / `python -m gait_eval.soak [--minutes 10] [--fps 30] [--burst]`: load test of the live chain.

The three nodes run as separate processes over DDS (isolated ``ROS_DOMAIN_ID``, localhost discovery),
exactly as in `demo`. The input is the project's synthetic walker walking to the right and back again
(positions continuous at the turn), looped for as long as asked and **re-stamped monotonically**, so the
nodes see one endless walk and never a clock jump. Every few seconds the resident memory (``VmRSS`` of
``/proc/<pid>/status``) and CPU time (``utime + stime`` of ``/proc/<pid>/stat``) of each node process are
sampled; the report gives the memory slope (MB/min, least squares after a warm-up) and the CPU load.

With ``--burst`` the same input is then played at 10x the nominal rate for ``--burst-seconds`` (stamps
keep the nominal spacing, as `play -r 10` would), and the frames are accounted for: each published image
must end in a FrameStatus -- fitted, skipped, or skipped with reason ``shed`` when the chain sheds load.
Images without any status are *unaccounted* (lost in a queue, silently).

The figures go to stdout and to ``docs/robustness.md`` (``--doc``). The exit code is 0 when every
criterion holds (no node died, memory flat, every frame accounted for), else 1.
"""

from __future__ import annotations

import argparse
import datetime
import math
import os
import random
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from gait_common import names
from gait_eval.paths import workspace_root
from gait_sim.make_bag import START_S, BagSpec

if TYPE_CHECKING:
    from sensor_msgs.msg import CameraInfo, Image, JointState

#: Topics of the input and of the ground truth that the generated walk carries.
INPUT_TOPICS = (names.TOPIC_CAMERA_INFO, names.TOPIC_IMAGE, names.TOPIC_MASK)


# -- generated input -------------------------------------------------------------------------------
@dataclass
class WalkFrame:
    """One frame of the generated walk: rclpy messages (re-stamped in place before each publication)."""

    info: CameraInfo
    image: Image
    mask: Image
    truth: JointState | None = None  # ground_truth/joint_states


@dataclass
class Walk:
    frames: list[WalkFrame]
    #: Ground-truth key frames (indices into ``frames``).
    key_frames: list[int]
    period_ns: int


def _leg(spec: BagSpec, workdir: Path) -> tuple[list[WalkFrame], list[int]]:
    from rclpy.serialization import deserialize_message

    from gait_bringup.bagio import read_raw, ros_message_class
    from gait_sim.make_bag import write_bag

    path = workdir / f'leg_{"right" if spec.direction > 0 else "left"}'
    write_bag(path, spec, overwrite=True)
    by_topic: dict[str, list] = {}
    for topic, msgtype, _t, raw in read_raw(path):
        by_topic.setdefault(topic.lstrip('/'), []).append(deserialize_message(raw, ros_message_class(msgtype)))
    infos, images, masks = (by_topic[t] for t in INPUT_TOPICS)
    truth = by_topic.get(names.TOPIC_GT_JOINT_STATES, [None] * len(images))
    frames = [WalkFrame(*m) for m in zip(infos, images, masks, truth, strict=True)]
    return frames, [int(k.frame_index) for k in by_topic.get(names.TOPIC_GT_KEY_FRAMES, [])]


def round_trip_walk(spec: BagSpec = BagSpec(n_frames=90), *, legs: int = 2, workdir=None) -> Walk:
    """``legs`` walks of ``spec.n_frames`` frames each, alternately to the right and back to the left.

    Each walk is centred on x = 0, so a walk to the right ends where the walk back starts: the walker turns
    on the spot and stays in view for as long as the legs are short enough (90 frames at the bundled
    bag's 320x240 and 7 m). Stamps are consecutive at ``spec.fps`` from the first frame on.
    """
    from dataclasses import replace

    from gait_common.msgconv import set_stamp

    with tempfile.TemporaryDirectory(prefix='gait_walk_') as tmp:
        d = Path(workdir) if workdir is not None else Path(tmp)
        right = _leg(replace(spec, direction=1), d)
        left = _leg(replace(spec, direction=-1), d)
    period = round(1e9 / spec.fps)
    frames: list[WalkFrame] = []
    key_frames: list[int] = []
    import copy

    for k in range(legs):
        leg_frames, leg_kfs = right if k % 2 == 0 else left
        offset = len(frames)
        for f in leg_frames:
            f = copy.deepcopy(f)
            ns = START_S * 1_000_000_000 + len(frames) * period
            for m in (f.info, f.image, f.mask, f.truth):
                if m is not None:
                    set_stamp(m.header.stamp, ns)
            frames.append(f)
        # Each leg starts at phase 0 (double support): its first frame is a key frame of the walk, too.
        key_frames += [offset + i for i in leg_kfs]
    return Walk(frames, key_frames, period)


def write_walk_bag(path, walk: Walk, *, overwrite: bool = False) -> dict[str, int]:
    """The walk as an input bag (image, mask, camera_info, ground_truth/joint_states and key_frames)."""
    import math as _math

    from gait_bringup.bagio import BagWriter
    from gait_common.msgconv import stamp_to_ns
    from gait_msgs.msg import KeyFrame

    with BagWriter(path, overwrite=overwrite) as w:
        for f in walk.frames:
            t = stamp_to_ns(f.image.header.stamp)
            w.write_ros(names.TOPIC_CAMERA_INFO, f.info, t)
            w.write_ros(names.TOPIC_IMAGE, f.image, t)
            w.write_ros(names.TOPIC_MASK, f.mask, t)
            if f.truth is not None:
                w.write_ros(names.TOPIC_GT_JOINT_STATES, f.truth, t)
        prev = None
        for k in walk.key_frames:
            kf = KeyFrame()
            kf.header = walk.frames[k].image.header
            kf.frame_index = kf.confirmed_frame_index = k
            kf.trajectory_y = _math.nan
            kf.half_period_s = (k - prev) * walk.period_ns * 1e-9 if prev is not None else _math.nan
            prev = k
            w.write_ros(names.TOPIC_GT_KEY_FRAMES, kf, stamp_to_ns(kf.header.stamp))
        return dict(w.counts)


class LoopPlayer:
    """Publishes the frames of a :class:`Walk` over and over, re-stamped ``t0 + seq * period`` (monotonic)."""

    def __init__(self, node, walk: Walk, *, qos: str = 'reliable', t0_ns: int | None = None) -> None:
        from rclpy.qos import qos_profile_sensor_data
        from sensor_msgs.msg import CameraInfo, Image

        from gait_common.node_util import QOS_INPUT_KEEP_ALL

        # Reliable and KEEP_ALL like the nodes' subscriptions: a KEEP_LAST writer discards a sample that a
        # reader has not acknowledged yet once it is that many samples ahead (under a burst, on a loaded
        # machine, the nodes' DDS threads fall behind), and the image is lost without a trace. KEEP_ALL
        # waits instead; the achieved rate in the report shows when it had to.
        profile = QOS_INPUT_KEEP_ALL if qos == 'reliable' else qos_profile_sensor_data
        self.walk = walk
        self.pub_info = node.create_publisher(CameraInfo, names.TOPIC_CAMERA_INFO, profile)
        self.pub_image = node.create_publisher(Image, names.TOPIC_IMAGE, profile)
        self.pub_mask = node.create_publisher(Image, names.TOPIC_MASK, profile)
        self.t0_ns = t0_ns if t0_ns is not None else time.time_ns()
        self.seq = 0

    def publish_next(self) -> int:
        """Publish the next frame (camera_info, image, mask); returns its stamp (ns)."""
        from gait_common.msgconv import set_stamp

        f = self.walk.frames[self.seq % len(self.walk.frames)]
        ns = self.t0_ns + self.seq * self.walk.period_ns
        for m in (f.info, f.image, f.mask):
            set_stamp(m.header.stamp, ns)
        self.pub_info.publish(f.info)
        self.pub_image.publish(f.image)
        self.pub_mask.publish(f.mask)
        self.seq += 1
        return ns

    def run(self, duration_s: float, fps: float, *, on_frame: Callable[[int], None] = lambda ns: None,
            should_stop: Callable[[], bool] = lambda: False) -> tuple[int, float]:
        """Publish at ``fps`` (wall clock) for ``duration_s``; returns (frames, seconds taken)."""
        start = time.monotonic()
        n = 0
        while not should_stop():
            due = start + n / fps
            if due - start >= duration_s:
                break
            delay = due - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            on_frame(self.publish_next())
            n += 1
        return n, time.monotonic() - start


# -- process sampling --------------------------------------------------------------------------------
_CLK_TCK = os.sysconf('SC_CLK_TCK') if hasattr(os, 'sysconf') else 100


def proc_sample(pid: int) -> tuple[float, float] | None:
    """(RSS in MB, CPU seconds user+system) of a process from /proc, or None when it is gone."""
    try:
        status = Path(f'/proc/{pid}/status').read_text()
        stat = Path(f'/proc/{pid}/stat').read_text()
    except OSError:
        return None
    rss_kb = 0.0
    for line in status.splitlines():
        if line.startswith('VmRSS:'):
            rss_kb = float(line.split()[1])
            break
    # Fields after the command name (which may hold spaces and parentheses): state is field 3.
    rest = stat[stat.rindex(')') + 2:].split()
    utime, stime = int(rest[11]), int(rest[12])
    return rss_kb / 1024.0, (utime + stime) / _CLK_TCK


@dataclass
class Sample:
    t: float  # s since the start of the soak
    phase: str
    name: str
    rss_mb: float
    cpu_s: float


class Sampler(threading.Thread):
    def __init__(self, pids: Callable[[], dict[str, int]], period_s: float, phase: Callable[[], str]) -> None:
        super().__init__(daemon=True)
        self.pids, self.period_s, self.phase = pids, period_s, phase
        self.samples: list[Sample] = []
        self.t0 = time.monotonic()
        self._stop_event = threading.Event()

    def sample_now(self) -> None:
        t = time.monotonic() - self.t0
        phase = self.phase()
        for name, pid in self.pids().items():
            s = proc_sample(pid)
            if s is not None:
                self.samples.append(Sample(t, phase, name, s[0], s[1]))

    def run(self) -> None:
        while not self._stop_event.wait(self.period_s):
            self.sample_now()

    def stop(self) -> None:
        self._stop_event.set()
        self.join(timeout=5)
        self.sample_now()


def slope_per_min(points: list[tuple[float, float]]) -> float:
    """Least-squares slope of (t in s, value) in value per minute; NaN for fewer than 3 points."""
    if len(points) < 3:
        return math.nan
    ts = [p[0] for p in points]
    vs = [p[1] for p in points]
    tm, vm = sum(ts) / len(ts), sum(vs) / len(vs)
    den = sum((t - tm) ** 2 for t in ts)
    if den == 0:
        return math.nan
    return 60.0 * sum((t - tm) * (v - vm) for t, v in zip(ts, vs, strict=True)) / den


# -- the run -----------------------------------------------------------------------------------------
@dataclass
class PhaseStats:
    name: str
    target_fps: float
    frames: int = 0
    seconds: float = 0.0
    stamps: set[int] = field(default_factory=set)
    by_reason: dict[str, int] = field(default_factory=dict)
    with_status: int = 0
    #: Images of this phase seen on gait/tracks and gait/cycle (where the unaccounted ones were lost).
    tracks: int = 0
    cycles: int = 0
    #: Shed frames by the node that shed them.
    shed_by: dict[str, int] = field(default_factory=dict)

    @property
    def achieved_fps(self) -> float:
        return self.frames / self.seconds if self.seconds > 0 else math.nan

    @property
    def unaccounted(self) -> int:
        return self.frames - self.with_status

    @property
    def shed(self) -> int:
        return self.by_reason.get('shed', 0)


@dataclass
class NodeFigures:
    name: str
    rss_start_mb: float
    rss_end_mb: float
    rss_max_mb: float
    slope_mb_per_min: float
    cpu_soak_pct: float
    cpu_burst_pct: float = math.nan


@dataclass
class SoakResult:
    args: dict
    phases: list[PhaseStats]
    nodes: list[NodeFigures]
    returncodes: dict[str, int]
    joint_states: int
    status_total: int
    duplicates: int
    started: str
    wall_s: float
    verdicts: list[tuple[str, bool, str]] = field(default_factory=list)
    samples: list[Sample] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return all(ok for _, ok, _ in self.verdicts)


def _cdr_stamp(raw: bytes) -> int:
    """header.stamp of a CDR message whose first field is a std_msgs/Header (little-endian CDR)."""
    import struct

    sec, nanosec = struct.unpack_from('<iI', raw, 4)
    return sec * 1_000_000_000 + nanosec


class StatusMonitor:
    """Follows gait/status in this process, only to know when the chain has drained (thread-safe).

    It may miss messages under a burst (it shares this process with the player): the accounting is done
    on what a separate ``record`` process wrote (:func:`read_recording`).
    """

    def __init__(self, node) -> None:
        from gait_common.node_util import QOS_STREAM
        from gait_msgs.msg import FrameStatus

        self.lock = threading.Lock()
        self.stamps: set[int] = set()
        self.last_change = time.monotonic()
        self.sub_status = node.create_subscription(FrameStatus, names.TOPIC_STATUS, self._on_status, QOS_STREAM,
                                                   raw=True)

    def _on_status(self, raw: bytes) -> None:
        stamp = _cdr_stamp(raw)
        with self.lock:
            self.stamps.add(stamp)
            self.last_change = time.monotonic()


#: What the recorder process records: the outcome of each frame, and the internal streams to see where a
#: frame without an outcome was lost.
RECORDED = (names.TOPIC_STATUS, names.TOPIC_TRACKS, names.TOPIC_CYCLE, names.TOPIC_JOINT_STATES)


@dataclass
class Recording:
    reasons: dict[int, str] = field(default_factory=dict)  # stamp -> 'fitted' or the skip reason
    shed_by: dict[int, str] = field(default_factory=dict)  # stamp of a shed frame -> the node that shed it
    duplicates: int = 0
    stream_stamps: dict[str, set[int]] = field(default_factory=dict)
    joint_states: int = 0
    report: str = ''


#: The nodes that shed, as named in the status detail of a shed frame ("the tracker was behind ...").
SHED_STAGES = ('tracker', 'keyframes', 'fitter')


def shed_stage(detail: str) -> str:
    """The node that shed a frame, from its FrameStatus detail (``other`` when none is named)."""
    for stage in SHED_STAGES:
        if f'the {stage}' in detail:
            return stage
    return 'other'


def read_recording(path) -> Recording:
    from rclpy.serialization import deserialize_message

    from gait_bringup.bagio import ReadReport, read_raw
    from gait_msgs.msg import FrameStatus

    rec = Recording(stream_stamps={names.TOPIC_TRACKS: set(), names.TOPIC_CYCLE: set()})
    report = ReadReport()
    for topic, _t, _log, raw in read_raw(path, report=report):
        topic = topic.lstrip('/')
        if topic == names.TOPIC_STATUS:
            m = deserialize_message(raw, FrameStatus)
            stamp = int(m.header.stamp.sec) * 1_000_000_000 + int(m.header.stamp.nanosec)
            if stamp in rec.reasons:
                rec.duplicates += 1
            rec.reasons[stamp] = 'fitted' if m.outcome == FrameStatus.OUTCOME_FITTED else m.reason
            if m.reason == FrameStatus.REASON_SHED:
                rec.shed_by[stamp] = shed_stage(m.detail)
        elif topic in rec.stream_stamps:
            rec.stream_stamps[topic].add(_cdr_stamp(raw))
        elif topic == names.TOPIC_JOINT_STATES:
            rec.joint_states += 1
    rec.report = report.summary()
    return rec


def run_soak(*, minutes: float = 10.0, fps: float = 30.0, burst: bool = False, burst_factor: float = 10.0,
             burst_seconds: float = 10.0, sample_s: float = 5.0, params_file=None, domain_id: int | None = None,
             settle_s: float = 10.0, max_slope_mb_per_min: float = 2.0, warmup_s: float | None = None,
             log_dir=None, spec: BagSpec | None = None, progress=print) -> SoakResult:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from gait_bringup.live import CHAIN, NodeProcesses, close_context, find_executable
    from gait_bringup.pipeline import default_params_file
    from gait_bringup.readiness import ChainWatch, chain_topics

    started = datetime.datetime.now(datetime.UTC).strftime('%Y-%m-%d %H:%M UTC')
    t_begin = time.monotonic()
    spec = spec or BagSpec(n_frames=90, fps=fps)
    progress(f'soak: generating the input walk ({2 * spec.n_frames} frames, {spec.width}x{spec.height}, '
             f'{spec.fps:g} fps stamps)')
    walk = round_trip_walk(spec, legs=2)
    domain_id = domain_id if domain_id is not None else random.randint(100, 200)
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env['PYTHONUNBUFFERED'] = '1'
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = env['ROS_AUTOMATIC_DISCOVERY_RANGE']
    params_file = str(params_file or default_params_file())
    log_dir = Path(log_dir) if log_dir else Path(tempfile.mkdtemp(prefix='gait_soak_logs_'))
    procs = NodeProcesses(env, params_file, log_dir)
    for pkg, exe in CHAIN:
        procs.start(pkg, exe)
    record_dir = log_dir / 'recorded'
    record_log = open(log_dir / 'record.log', 'w')  # noqa: SIM115 - closed below
    recorder = subprocess.Popen([find_executable('gait_bringup', 'record'), '-o', str(record_dir), '--overwrite',
                                 *RECORDED], env=env, stdout=record_log, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL)
    progress(f'soak: nodes and recorder started on ROS_DOMAIN_ID={domain_id}; logs in {log_dir}')

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    phases: list[PhaseStats] = []
    phase_name = {'now': 'startup'}
    sampler = Sampler(lambda: {n: p.pid for n, p in procs.procs.items() if p.poll() is None},
                      sample_s, lambda: phase_name['now'])
    codes: dict[str, int] = {}
    died: dict[str, int] = {}
    nodes: list = []
    try:
        mon_node = rclpy.create_node('gait_soak_monitor', context=context)
        play_node = rclpy.create_node('gait_soak_player', context=context)
        nodes += [mon_node, play_node]
        monitor = StatusMonitor(mon_node)
        player = LoopPlayer(play_node, walk)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(mon_node)
        spin = threading.Thread(target=executor.spin, daemon=True)
        spin.start()
        # Ready: the graph complete (the recorder subscribed to each recorded stream, the next node to each
        # link), then every link matched on both sides as the nodes report it.
        watch = ChainWatch(mon_node)
        deadline = time.monotonic() + 60.0
        unmatched = ['the graph itself is not complete']
        while time.monotonic() < deadline:
            if (player.pub_image.get_subscription_count() >= 1 and player.pub_mask.get_subscription_count() >= 3
                    and monitor.sub_status.get_publisher_count() >= 1
                    and all(play_node.count_subscribers('/' + t) >= (1 if t == names.TOPIC_JOINT_STATES else 2)
                            for t in RECORDED)):
                unmatched = watch.unmatched(chain_topics())
                if not unmatched:
                    break
            dead = {n: p.poll() for n, p in procs.procs.items() if p.poll() is not None}
            if recorder.poll() is not None:
                dead['record'] = recorder.returncode
            if dead:
                raise RuntimeError(f'node processes exited during start-up: {dead} (logs in {log_dir})')
            time.sleep(0.1)
        else:
            raise RuntimeError(f'the node chain did not come up within 60 s (unmatched: {"; ".join(unmatched)}; '
                               f'logs in {log_dir})')
        sampler.start()

        def stop_if_dead() -> bool:
            for n, p in procs.procs.items():
                if p.poll() is not None:
                    died[n] = p.returncode
            return bool(died)

        def play_phase(name: str, seconds: float, rate: float) -> PhaseStats:
            ph = PhaseStats(name, rate)
            phases.append(ph)
            phase_name['now'] = name
            progress(f'soak: {name}: {seconds:g} s at {rate:g} fps')
            ph.frames, ph.seconds = player.run(seconds, rate, on_frame=ph.stamps.add, should_stop=stop_if_dead)
            return ph

        def drain(phase: PhaseStats) -> None:
            phase_name['now'] = f'{phase.name} (drain)'
            end = time.monotonic() + 10 * settle_s
            while time.monotonic() < end and not stop_if_dead():
                with monitor.lock:
                    done = phase.stamps <= monitor.stamps
                    idle = time.monotonic() - monitor.last_change
                if done or idle > settle_s:
                    break
                time.sleep(0.2)

        soak = play_phase('soak', 60.0 * minutes, fps)
        drain(soak)
        burst_phase = None
        if burst and not died:
            burst_phase = play_phase('burst', burst_seconds, fps * burst_factor)
            drain(burst_phase)
        sampler.stop()
        executor.shutdown(timeout_sec=2)
    finally:
        sampler.stop() if sampler.is_alive() else None
        codes = procs.stop()
        if recorder.poll() is None:
            recorder.send_signal(signal.SIGTERM)  # record closes its bag on SIGTERM
        try:
            recorder.wait(timeout=30)
        except subprocess.TimeoutExpired:
            recorder.kill()
            recorder.wait()
        record_log.close()
        close_context(context, nodes)
    rec = read_recording(record_dir)
    for ph in phases:
        for s in ph.stamps:
            r = rec.reasons.get(s)
            if r is not None:
                ph.with_status += 1
                ph.by_reason[r] = ph.by_reason.get(r, 0) + 1
                if s in rec.shed_by:
                    ph.shed_by[rec.shed_by[s]] = ph.shed_by.get(rec.shed_by[s], 0) + 1
        ph.tracks = len(ph.stamps & rec.stream_stamps[names.TOPIC_TRACKS])
        ph.cycles = len(ph.stamps & rec.stream_stamps[names.TOPIC_CYCLE])
    joint_states, total, duplicates = rec.joint_states, len(rec.reasons), rec.duplicates

    warmup = warmup_s if warmup_s is not None else min(60.0, 0.25 * 60.0 * minutes)
    nodes = _node_figures(sampler.samples, warmup)
    result = SoakResult(
        args=dict(minutes=minutes, fps=fps, burst=burst, burst_factor=burst_factor, burst_seconds=burst_seconds,
                  sample_s=sample_s, params_file=params_file, warmup_s=warmup, frames_per_loop=len(walk.frames),
                  image=f'{spec.width}x{spec.height}', cpus=os.cpu_count(),
                  load_average=' '.join(f'{v:.2f}' for v in os.getloadavg())),
        phases=phases, nodes=nodes, returncodes=codes, joint_states=joint_states, status_total=total,
        duplicates=duplicates, started=started, wall_s=time.monotonic() - t_begin, samples=sampler.samples)
    alive = not died and all(c in (0, -2, 130) for c in codes.values())
    result.verdicts.append(('no node died', alive, f'return codes {codes}' + (f', died during the run: {died}'
                                                                               if died else '')))
    flat = [n for n in nodes if math.isfinite(n.slope_mb_per_min)]
    worst = max(flat, key=lambda n: n.slope_mb_per_min, default=None)
    result.verdicts.append((
        f'memory flat (slope <= {max_slope_mb_per_min:g} MB/min after {warmup:.0f} s warm-up)',
        worst is not None and all(n.slope_mb_per_min <= max_slope_mb_per_min for n in flat),
        f'largest slope {worst.slope_mb_per_min:+.2f} MB/min ({worst.name})' if worst else 'not enough samples'))
    for ph in phases:
        result.verdicts.append((f'{ph.name}: every image has a status', ph.unaccounted == 0 and ph.frames > 0,
                                f'{ph.unaccounted} of {ph.frames} unaccounted, {ph.shed} shed'))
    result.verdicts.append(('exactly one status per image', duplicates == 0, f'{duplicates} repeated'))
    return result


def _node_figures(samples: list[Sample], warmup_s: float) -> list[NodeFigures]:
    out = []
    for name in dict.fromkeys(s.name for s in samples):
        mine = [s for s in samples if s.name == name]
        soak = [s for s in mine if s.phase.startswith('soak')]
        steady = [s for s in soak if s.t >= warmup_s] or soak

        def cpu_pct(ss: list[Sample]) -> float:
            if len(ss) < 2 or ss[-1].t <= ss[0].t:
                return math.nan
            return 100.0 * (ss[-1].cpu_s - ss[0].cpu_s) / (ss[-1].t - ss[0].t)

        burst = [s for s in mine if s.phase.startswith('burst')]
        if burst and soak:
            burst = [soak[-1], *burst]
        out.append(NodeFigures(
            name=name,
            rss_start_mb=steady[0].rss_mb if steady else math.nan,
            rss_end_mb=mine[-1].rss_mb,
            rss_max_mb=max(s.rss_mb for s in mine),
            slope_mb_per_min=slope_per_min([(s.t, s.rss_mb) for s in steady]),
            cpu_soak_pct=cpu_pct(soak),
            cpu_burst_pct=cpu_pct(burst)))
    return out


# -- report ------------------------------------------------------------------------------------------
def report_lines(r: SoakResult) -> list[str]:
    a = r.args
    lines = [
        f'soak of the live chain, {r.started}: {a["minutes"]:g} min at {a["fps"]:g} fps'
        + (f', then a burst of {a["burst_seconds"]:g} s at {a["burst_factor"]:g}x' if a['burst'] else '')
        + f' ({r.wall_s:.0f} s wall)',
        f'input: generated walk, {a["frames_per_loop"]} frames per loop, {a["image"]}, re-stamped monotonically; '
        f'params {a["params_file"]}; {a["cpus"]} CPUs, load average at the end {a["load_average"]}',
        '',
        '| node | RSS after warm-up (MB) | RSS at end (MB) | RSS max (MB) | slope (MB/min) | CPU soak (%) '
        '| CPU burst (%) |',
        '|---|---|---|---|---|---|---|',
    ]
    for n in r.nodes:
        lines.append(f'| {n.name} | {n.rss_start_mb:.1f} | {n.rss_end_mb:.1f} | {n.rss_max_mb:.1f} | '
                     f'{n.slope_mb_per_min:+.2f} | {n.cpu_soak_pct:.0f} | {n.cpu_burst_pct:.0f} |')
    lines += ['', '| phase | target fps | achieved fps | images | on gait/tracks | on gait/cycle | with status '
              '| fitted | shed | other skips | unaccounted |', '|---|---|---|---|---|---|---|---|---|---|---|']
    for ph in r.phases:
        other = ph.with_status - ph.by_reason.get('fitted', 0) - ph.shed
        lines.append(f'| {ph.name} | {ph.target_fps:g} | {ph.achieved_fps:.1f} | {ph.frames} | {ph.tracks} | '
                     f'{ph.cycles} | {ph.with_status} | {ph.by_reason.get("fitted", 0)} | {ph.shed} | {other} | '
                     f'{ph.unaccounted} |')
    for ph in r.phases:
        if ph.unaccounted:
            lines.append(f'\n{ph.name}: {ph.unaccounted} images without status: {ph.frames - ph.tracks} lost before '
                         f'gait/tracks (tracker input), {ph.tracks - ph.cycles} between gait/tracks and gait/cycle '
                         f'(keyframes), {ph.cycles - ph.with_status} between gait/cycle and gait/status (fitter)')
    for ph in r.phases:
        skips = {k: v for k, v in sorted(ph.by_reason.items()) if k not in ('fitted',)}
        if skips:
            lines.append(f'\n{ph.name} skip reasons: ' + ', '.join(f'{k} {v}' for k, v in skips.items()))
        if ph.shed:
            lines.append(f'\n{ph.name}: {ph.shed} shed, by the node that shed them: '
                         + ', '.join(f'{k} {ph.shed_by[k]}' for k in (*SHED_STAGES, 'other') if ph.shed_by.get(k)))
    lines += ['', f'JointStates received: {r.joint_states}; statuses received: {r.status_total}', '']
    for name, ok, detail in r.verdicts:
        lines.append(f'- {"PASS" if ok else "FAIL"}: {name} -- {detail}')
    return lines


def write_doc(path: Path, r: SoakResult) -> None:
    text = [
        '# Robustness: soak and burst figures',
        '',
        'Written by `python -m gait_eval.soak` (`make soak`); every run overwrites this file. The three '
        'nodes run as separate processes over DDS on an isolated domain with the parameters shown; the input '
        'is the synthetic walker walking right and back, looped and re-stamped so that the stamps never '
        'jump back. Memory is `VmRSS`, CPU is user + system time of each node process (100 % = one core). '
        'The slope is a least-squares fit over the samples after the warm-up. "Unaccounted" images have no '
        'FrameStatus at all (lost in a queue); shed ones have one with reason `shed`, and its detail names '
        'the node that shed it (each node sheds beyond `max_backlog_frames` waiting frames; see '
        '[design.md](design.md#overload)).',
        '',
        *report_lines(r),
        '',
        f'RSS samples (MB, every {r.args["sample_s"]:g} s; phase changes marked |):',
        '',
    ]
    for name in dict.fromkeys(s.name for s in r.samples):
        parts, phase = [], None
        for s in (s for s in r.samples if s.name == name):
            mark = '| ' if phase is not None and s.phase != phase else ''
            phase = s.phase
            parts.append(f'{mark}{s.rss_mb:.0f}')
        text.append(f'- {name}: ' + ' '.join(parts))
    text.append('')
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text('\n'.join(text))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='soak', description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--minutes', type=float, default=10.0, help='length of the soak at the nominal rate')
    ap.add_argument('--fps', type=float, default=30.0, help='nominal rate (frames per second)')
    ap.add_argument('--burst', action='store_true', help='then play at --burst-factor x the nominal rate')
    ap.add_argument('--burst-factor', type=float, default=10.0)
    ap.add_argument('--burst-seconds', type=float, default=10.0)
    ap.add_argument('--sample-seconds', type=float, default=5.0, help='memory/CPU sampling period')
    ap.add_argument('--params', help='ROS 2 parameters YAML for the nodes (default: config/gait.yaml)')
    ap.add_argument('--max-slope', type=float, default=2.0, help='memory slope (MB/min) above which the soak fails')
    ap.add_argument('--domain-id', type=int)
    ap.add_argument('--logs', help='directory for the node logs (default: a temporary one)')
    ap.add_argument('--doc', default=None, help='markdown report (default: docs/robustness.md of the workspace)')
    ap.add_argument('--no-doc', action='store_true', help='do not write the markdown report')
    args = ap.parse_args(argv)
    for name in ('minutes', 'fps', 'burst_factor', 'burst_seconds', 'sample_seconds'):
        v = getattr(args, name)
        if not (math.isfinite(v) and v > 0):
            print(f'soak: error: --{name.replace("_", "-")} must be > 0, got {v}', file=sys.stderr)
            return 2
    try:
        r = run_soak(minutes=args.minutes, fps=args.fps, burst=args.burst, burst_factor=args.burst_factor,
                     burst_seconds=args.burst_seconds, sample_s=args.sample_seconds, params_file=args.params,
                     domain_id=args.domain_id, max_slope_mb_per_min=args.max_slope, log_dir=args.logs)
    except (RuntimeError, FileNotFoundError) as err:
        print(f'soak: error: {err}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print('soak: interrupted', file=sys.stderr)
        return 130
    for line in report_lines(r):
        print(line)
    if not args.no_doc:
        root = workspace_root()
        doc = Path(args.doc) if args.doc else root / 'docs' / 'robustness.md'
        write_doc(doc, r)
        print(f'report: {doc}')
    return 0 if r.ok else 1


if __name__ == '__main__':
    sys.exit(main())
