"""Run the live chain: tracker, keyframes and fitter as separate processes over DDS, fed by a bag.

Used by `demo`, the end-to-end tests and the benchmarks. The node processes are started exactly as
`ros2 run gait_tracker tracker` would start them (the executable from the ament index).
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from gait_bringup.bagio import BagWriter
from gait_bringup.pipeline import default_params_file
from gait_bringup.play import Player
from gait_bringup.readiness import ChainWatch, chain_topics
from gait_bringup.record import Recorder
from gait_bringup.summary import RunSummary
from gait_common import names

#: (package, executable) of the chain, in start order.
CHAIN = (('gait_tracker', 'tracker'), ('gait_keyframes', 'keyframes'), ('gait_fitter', 'fitter'))

#: Output topics recorded, with their types.
OUTPUT_TYPES = {
    names.TOPIC_TRACKS: 'gait_msgs/msg/Tracks',
    names.TOPIC_CYCLE: 'gait_msgs/msg/GaitCycle',
    names.TOPIC_KEY_FRAMES: 'gait_msgs/msg/KeyFrame',
    names.TOPIC_FOOTPRINTS: 'gait_msgs/msg/Footprint',
    names.TOPIC_JOINT_STATES: 'sensor_msgs/msg/JointState',
    names.TOPIC_MODEL_MASK: 'sensor_msgs/msg/Image',
    names.TOPIC_STATUS: 'gait_msgs/msg/FrameStatus',
}


def find_executable(package: str, executable: str) -> str:
    """ros2cli's rule: ``<prefix>/lib/<package>/<executable>`` of the package's ament prefix."""
    from ament_index_python.packages import get_package_prefix

    root = Path(get_package_prefix(package)) / 'lib' / package
    for path in root.rglob(executable):
        if os.access(path, os.X_OK) and not any(p.startswith('.') for p in path.relative_to(root).parts):
            return str(path)
    msg = f'no executable {executable!r} in package {package!r} (looked in {root})'
    raise FileNotFoundError(msg)


@dataclass
class LiveResult:
    summary: RunSummary
    published: dict[str, int]
    received: dict[str, int]
    #: Image published -> its JointState received, every fitted frame (s).
    latencies_s: list[float] = field(default_factory=list)
    logs: dict[str, str] = field(default_factory=dict)
    returncodes: dict[str, int] = field(default_factory=dict)
    #: The wait for the first key frame: first image published -> first JointState received (s; None if none).
    first_output_s: float | None = None
    #: The latencies of the frames published after the first JointState arrived: the steady state (s).
    steady_latencies_s: list[float] = field(default_factory=list)


class NodeProcesses:
    """The chain's node processes; stopped with SIGINT (clean rclpy shutdown), then SIGKILL if need be."""

    def __init__(self, env: dict[str, str], params_file: str, log_dir: Path, extra_args=()) -> None:
        self.procs: dict[str, subprocess.Popen] = {}
        self.env, self.params_file, self.log_dir, self.extra = env, params_file, log_dir, list(extra_args)
        log_dir.mkdir(parents=True, exist_ok=True)

    def start(self, package: str, executable: str) -> None:
        exe = find_executable(package, executable)
        log = open(self.log_dir / f'{executable}.log', 'w')  # noqa: SIM115 - closed in stop()
        cmd = [exe, '--ros-args', '--params-file', self.params_file, '-p', 'input_qos:=reliable', *self.extra]
        self.procs[executable] = subprocess.Popen(cmd, env=self.env, stdout=log, stderr=subprocess.STDOUT,
                                                  stdin=subprocess.DEVNULL)
        self.procs[executable]._gait_log = log  # type: ignore[attr-defined]

    def kill(self, executable: str) -> None:
        p = self.procs[executable]
        p.kill()
        p.wait()

    def stop(self) -> dict[str, int]:
        for p in self.procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        codes = {}
        for name, p in self.procs.items():
            try:
                codes[name] = p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                codes[name] = p.wait()
            p._gait_log.close()  # type: ignore[attr-defined]
        return codes


def close_context(context, nodes) -> None:
    """Destroy ``nodes``, then shut ``context`` down. A shut-down context whose nodes were not destroyed keeps
    its DDS participant, and with it every endpoint of those nodes in the graph of the later runs in this
    process."""
    import contextlib

    import rclpy

    for node in nodes:
        with contextlib.suppress(Exception):  # already gone: nothing more to release
            node.destroy_node()
    rclpy.try_shutdown(context=context)


def run_live(bag, out_bag, *, params_file=None, rate: float = 1.0, domain_id: int | None = None,
             overwrite: bool = True, settle_s: float = 6.0, linger_s: float = 3.0, discovery_timeout_s: float = 30.0,
             extra_node_args=(), during=None) -> LiveResult:
    """Play ``bag`` through the three node processes and record their outputs to ``out_bag``.

    Returns when every played image has its FrameStatus (or ``settle_s`` after the last status if some
    never come), plus ``linger_s`` for the events the nodes release when the stream goes idle. ``during(procs, player_progress)`` is called from the player thread after each image,
    for fault-injection tests.
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import Image, JointState

    from gait_msgs.msg import FrameStatus

    domain_id = domain_id if domain_id is not None else random.randint(100, 200)
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env['PYTHONUNBUFFERED'] = '1'
    out_bag = Path(out_bag)
    params_file = str(params_file or default_params_file())
    log_dir = out_bag.parent / (out_bag.name + '.logs')
    procs = NodeProcesses(env, params_file, log_dir, extra_node_args)
    for pkg, exe in CHAIN:
        procs.start(pkg, exe)

    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = env['ROS_AUTOMATIC_DISCOVERY_RANGE']
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    summary = RunSummary()
    published_stamps: dict[int, float] = {}
    latencies: list[float] = []
    steady: list[float] = []
    first_js: dict[str, float | None] = {'t': None}
    lock = threading.Lock()
    cycle_raw: dict[str, bytes] = {}
    nodes = []
    try:
        rec_node = rclpy.create_node('gait_live_recorder', context=context)
        play_node = rclpy.create_node('gait_live_player', context=context)
        nodes += [rec_node, play_node]
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(rec_node)
        watch = ChainWatch(rec_node)
        player = Player(play_node, qos='reliable')
        player.prepare(bag)
        image_topic = '/' + names.TOPIC_IMAGE
        statuses: list[int] = []

        def on_message(topic, msgtype, raw):
            if topic == '/' + names.TOPIC_STATUS:
                st = deserialize_message(raw, FrameStatus)
                stamp = int(st.header.stamp.sec) * 1_000_000_000 + int(st.header.stamp.nanosec)
                with lock:
                    statuses.append(stamp)
                    summary.add(topic, st)
            elif topic == '/' + names.TOPIC_JOINT_STATES:
                js = deserialize_message(raw, JointState)
                stamp = int(js.header.stamp.sec) * 1_000_000_000 + int(js.header.stamp.nanosec)
                with lock:
                    summary.joint_states += 1
                    sent = published_stamps.get(stamp)
                    now = time.monotonic()
                    t_first = first_js['t']
                    if t_first is None:
                        t_first = first_js['t'] = now
                    if sent is not None:
                        latencies.append(now - sent)
                        if sent > t_first:
                            steady.append(now - sent)
            elif topic == '/' + names.TOPIC_CYCLE:
                with lock:
                    cycle_raw['last'] = raw
            elif topic in ('/' + names.TOPIC_KEY_FRAMES, '/' + names.TOPIC_FOOTPRINTS):
                with lock:
                    summary.add(topic, None)

        with BagWriter(out_bag, overwrite=overwrite) as writer:
            rec = Recorder(rec_node, writer, list(OUTPUT_TYPES), types=OUTPUT_TYPES, on_message=on_message)
            # Discovery: every node subscribed to what the player publishes and to its upstream node,
            # every output has a publisher. Volatile streams lose what is sent before a match.
            # Then every link matched on both sides, as each node reports it (ChainWatch).
            deadline = time.monotonic() + discovery_timeout_s
            need = {image_topic: 1, '/' + names.TOPIC_MASK: 3}
            internal = {'/' + names.TOPIC_TRACKS: 2, '/' + names.TOPIC_CYCLE: 2}  # next node + recorder
            unmatched = ['the graph itself is not complete']
            while time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.05)
                subs_ok = all(player.publishers[t].get_subscription_count() >= n
                              for t, n in need.items() if t in player.publishers)
                chain_ok = all(rec_node.count_subscribers(t) >= n for t, n in internal.items())
                pubs_ok = all(s.get_publisher_count() >= 1 for t, s in rec.subs.items()
                              if t != '/' + names.TOPIC_MODEL_MASK)
                if subs_ok and chain_ok and pubs_ok:
                    unmatched = watch.unmatched(chain_topics())
                    if not unmatched:
                        break
            else:
                dead = {n: p.poll() for n, p in procs.procs.items() if p.poll() is not None}
                msg = (f'the node chain did not come up within {discovery_timeout_s} s (exited: {dead}; '
                       f'unmatched: {"; ".join(unmatched)})')
                raise RuntimeError(msg)

            progress = {'images': 0, 'done': False}

            def on_publish(topic, raw):
                if topic != image_topic:
                    return
                msg = deserialize_message(raw, Image)
                stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
                with lock:
                    published_stamps[stamp] = time.monotonic()
                progress['images'] += 1
                if during is not None:
                    during(procs, progress['images'])

            player.on_publish = on_publish

            def play():
                try:
                    player.play(bag, rate=rate)
                finally:
                    progress['done'] = True

            t_start = time.perf_counter()
            thread = threading.Thread(target=play, daemon=True)
            thread.start()
            last_count, last_change = 0, time.monotonic()
            while True:
                executor.spin_once(timeout_sec=0.05)
                with lock:
                    n_status = len(statuses)
                if n_status != last_count:
                    last_count, last_change = n_status, time.monotonic()
                if progress['done']:
                    n_images = player.published.get(image_topic, 0)
                    if n_status >= n_images or time.monotonic() - last_change > settle_s:
                        break
            wall = time.perf_counter() - t_start
            # Events the key-frame lag held back come when the nodes see the stream idle (idle_flush_s).
            linger_end = time.monotonic() + linger_s
            while time.monotonic() < linger_end:
                executor.spin_once(timeout_sec=0.05)
            thread.join(timeout=5)
        summary.frames_in = player.published.get(image_topic, 0)
        if 'last' in cycle_raw:
            from gait_msgs.msg import GaitCycle

            summary.add(names.TOPIC_CYCLE, deserialize_message(cycle_raw['last'], GaitCycle))
        summary.wall_s = wall
        received = dict(rec.counts)
        published = dict(player.published)
    finally:
        codes = procs.stop()
        close_context(context, nodes)
    logs = {name: (log_dir / f'{name}.log').read_text(errors='replace') for name in procs.procs}
    first_out = first_js['t'] - min(published_stamps.values()) \
        if first_js['t'] is not None and published_stamps else None
    return LiveResult(summary, published, received, latencies, logs, codes, first_out, steady)
