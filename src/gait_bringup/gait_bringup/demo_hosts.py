"""`make demo-hosts` / `ros2 run gait_bringup demo_hosts`: the live chain with no two nodes on one localhost.

Tracker, keyframes and fitter each run in a network namespace of their own; the bag is played from a fourth
and the outputs are recorded from a fifth. The namespaces are made without root (a user namespace,
``unshare --user --map-root-user --net``), and veth pairs join them to one bridge on 10.77.0.0/24, as five
hosts on one switch. DDS is the only link between them: the RMW's own discovery (``SUBNET`` range, the
multicast of the bridge) over UDPv4 only (Fast DDS's shared-memory transport would otherwise connect processes
of one machine behind the network's back). Nothing of the project's own carries data between the nodes.

The recorded JointStates are then compared with ``process --online`` of the same bag, which gives exactly
what the live chain gives on one host (``make demo``): the command fails unless they are the same.

Needs ``unshare`` and ``nsenter`` (util-linux) and ``ip`` (iproute2), and unprivileged user namespaces
(``/proc/sys/user/max_user_namespaces`` > 0); without them it says so and exits with status 3.
"""

from __future__ import annotations

import argparse
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from gait_common import names

#: Exit status when the machine cannot make the namespaces (missing tools, user namespaces disabled).
EXIT_UNSUPPORTED = 3
#: The hosts, in start order: the three nodes, then the recorder, then the player.
ROLES = ('tracker', 'keyframes', 'fitter', 'recorder', 'player')
SUBNET = '10.77.0'
BRIDGE = 'gaitbr0'
#: The recorded topics (the outputs of the chain).
RECORDED = (names.TOPIC_KEY_FRAMES, names.TOPIC_FOOTPRINTS, names.TOPIC_JOINT_STATES, names.TOPIC_STATUS,
            names.TOPIC_TRACKS, names.TOPIC_CYCLE)
TOOLS = ('unshare', 'nsenter', 'ip')


def unsupported_reason() -> str | None:
    """Why this machine cannot run the demo, or None."""
    missing = [t for t in TOOLS if shutil.which(t) is None]
    if missing:
        return f'{", ".join(missing)} not found (util-linux and iproute2 are needed)'
    try:
        if int(Path('/proc/sys/user/max_user_namespaces').read_text().strip() or 0) <= 0:
            return 'user namespaces are disabled (/proc/sys/user/max_user_namespaces is 0)'
    except (OSError, ValueError):
        pass
    probe = subprocess.run(['unshare', '--user', '--map-root-user', '--net', 'ip', 'link', 'add', 'probe0', 'type',
                            'bridge'], capture_output=True, text=True, check=False)
    if probe.returncode != 0:
        return f'cannot make a network namespace without root: {probe.stderr.strip() or probe.returncode}'
    return None


def _ip(*args: str, pid: int | None = None) -> None:
    cmd = ['ip', *args] if pid is None else ['nsenter', '-t', str(pid), '-n', 'ip', *args]
    r = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if r.returncode != 0:
        msg = f'{" ".join(cmd)}: {r.stderr.strip()}'
        raise RuntimeError(msg)


@dataclass
class Host:
    """One network namespace on the bridge: a holder process keeps it alive, commands enter it."""

    role: str
    address: str
    holder: subprocess.Popen

    def popen(self, cmd: list[str], env: dict[str, str], log: Path) -> subprocess.Popen:
        fh = open(log, 'w')  # noqa: SIM115 - closed by the caller through _logs
        p = subprocess.Popen(['nsenter', '-t', str(self.holder.pid), '-n', *cmd], env=env, stdout=fh,
                             stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
        p._gait_log = fh  # type: ignore[attr-defined]
        return p


def make_hosts() -> list[Host]:
    """In the current (user + network) namespace: the bridge and one namespace per role linked to it."""
    _ip('link', 'set', 'lo', 'up')
    _ip('link', 'add', BRIDGE, 'type', 'bridge')
    _ip('link', 'set', BRIDGE, 'up')
    own = os.readlink('/proc/self/ns/net')
    hosts = []
    for i, role in enumerate(ROLES, start=1):
        holder = subprocess.Popen(['unshare', '--net', 'sleep', 'infinity'], stdin=subprocess.DEVNULL)
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline:  # until the holder is in its own namespace
            try:
                if os.readlink(f'/proc/{holder.pid}/ns/net') != own:
                    break
            except OSError:
                pass
            time.sleep(0.01)
        else:
            holder.kill()
            msg = 'a namespace holder did not start'
            raise RuntimeError(msg)
        addr = f'{SUBNET}.{i}'
        _ip('link', 'add', f'gait{i}', 'type', 'veth', 'peer', 'name', 'eth0', 'netns', str(holder.pid))
        _ip('link', 'set', f'gait{i}', 'master', BRIDGE, 'up')
        _ip('link', 'set', 'lo', 'up', pid=holder.pid)
        _ip('addr', 'add', f'{addr}/24', 'dev', 'eth0', pid=holder.pid)
        _ip('link', 'set', 'eth0', 'up', pid=holder.pid)
        _ip('route', 'add', 'default', 'dev', 'eth0', pid=holder.pid)  # (multicast goes out there too)
        hosts.append(Host(role, addr, holder))
    return hosts


def link_bytes(index: int) -> tuple[int, int]:
    """(bytes the host sent, bytes it received) through its veth, read on the bridge side."""
    import json

    r = subprocess.run(['ip', '-j', '-s', 'link', 'show', 'dev', f'gait{index}'], capture_output=True, text=True,
                       check=False)
    try:
        st = json.loads(r.stdout)[0]['stats64']
    except (ValueError, LookupError):
        return -1, -1
    return int(st['rx']['bytes']), int(st['tx']['bytes'])  # the bridge side receives what the host sends


def _stop(procs: dict[str, subprocess.Popen], sig: int = signal.SIGINT, timeout: float = 30.0) -> dict[str, int]:
    for p in procs.values():
        if p.poll() is None:
            p.send_signal(sig)
    codes = {}
    for name, p in procs.items():
        try:
            codes[name] = p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            p.kill()
            codes[name] = p.wait()
        log = getattr(p, '_gait_log', None)
        if log is not None:
            log.close()
    return codes


def play_when_ready(bag: str, rate: float, timeout_s: float) -> int:
    """The player host: wait until the whole graph is matched, play the bag, wait for every image's status."""
    import rclpy

    from gait_bringup.play import Player
    from gait_bringup.readiness import ChainWatch, chain_topics
    from gait_common.node_util import QOS_STREAM
    from gait_msgs.msg import FrameStatus

    rclpy.init()
    node = rclpy.create_node('gait_hosts_player')
    statuses: set[int] = set()

    def on_status(msg: FrameStatus) -> None:
        statuses.add(int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec))

    node.create_subscription(FrameStatus, '/' + names.TOPIC_STATUS, on_status, QOS_STREAM)
    player = Player(node, qos='reliable')
    player.prepare(bag)
    image, mask = '/' + names.TOPIC_IMAGE, '/' + names.TOPIC_MASK
    # every node subscribed to the player and to its upstream node, the recorder to each output
    need_subs = {'/' + names.TOPIC_TRACKS: 2, '/' + names.TOPIC_CYCLE: 2, '/' + names.TOPIC_JOINT_STATES: 1,
                 '/' + names.TOPIC_STATUS: 2, '/' + names.TOPIC_KEY_FRAMES: 1, '/' + names.TOPIC_FOOTPRINTS: 1}
    watch = ChainWatch(node)
    unmatched = ['the graph itself is not complete']
    deadline = time.monotonic() + timeout_s
    code = 0
    try:
        while True:
            rclpy.spin_once(node, timeout_sec=0.05)
            ok = player.publishers[image].get_subscription_count() >= 1 and \
                player.publishers[mask].get_subscription_count() >= 3 and \
                all(node.count_subscribers(t) >= n for t, n in need_subs.items()) and \
                node.count_publishers('/' + names.TOPIC_STATUS) >= 1
            if ok:
                # the graph is complete; now every link matched on both sides, as the nodes report it
                unmatched = watch.unmatched(chain_topics())
                if not unmatched:
                    break
            if time.monotonic() > deadline:
                print(f'player: the graph did not come up within {timeout_s} s (unmatched: {"; ".join(unmatched)})',
                      file=sys.stderr)
                return 1
        print('player: graph matched; playing', flush=True)
        import threading

        done = {'v': False}

        def play() -> None:
            try:
                player.play(bag, rate=rate)
            finally:
                done['v'] = True

        t = threading.Thread(target=play, daemon=True)
        t.start()
        last, last_change = 0, time.monotonic()
        while True:
            rclpy.spin_once(node, timeout_sec=0.05)
            if len(statuses) != last:
                last, last_change = len(statuses), time.monotonic()
            if done['v']:
                n = player.published.get(image, 0)
                if len(statuses) >= n or time.monotonic() - last_change > 10.0:
                    break
        t.join(timeout=5)
        n = player.published.get(image, 0)
        print(f'player: {n} images published, {len(statuses)} statuses received', flush=True)
        code = 0 if n and len(statuses) >= n else 1
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return code


def inside(args) -> int:
    """In the user + network namespace (the switch): make the hosts, run the chain, compare."""
    from gait_bringup.live import CHAIN, find_executable
    from gait_bringup.pipeline import default_params_file

    out = Path(args.output)
    logs = out.parent / (out.name + '.logs')
    logs.mkdir(parents=True, exist_ok=True)
    if out.exists():
        shutil.rmtree(out)
    hosts = {h.role: h for h in make_hosts()}
    env = dict(os.environ)
    env.pop('ROS_LOCALHOST_ONLY', None)
    env.update({'ROS_DOMAIN_ID': str(args.domain_id), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET',
                'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4', 'PYTHONUNBUFFERED': '1'})
    params = str(args.params or default_params_file())
    procs: dict[str, subprocess.Popen] = {}
    try:
        for pkg, exe in CHAIN:
            cmd = [find_executable(pkg, exe), '--ros-args', '--params-file', params, '-p', 'input_qos:=reliable']
            cmd += ['-p', 'max_backlog_frames:=100000'] if args.no_shed else []
            procs[exe] = hosts[exe].popen(cmd, env, logs / f'{exe}.log')
        procs['recorder'] = hosts['recorder'].popen(
            [sys.executable, '-m', 'gait_bringup.record', '-o', str(out), *RECORDED], env, logs / 'recorder.log')
        for role in ROLES:
            print(f'demo-hosts: {role:9s} at {hosts[role].address}')
        print('demo-hosts: playing ' + args.bag, flush=True)
        player = hosts['player'].popen([sys.executable, '-m', 'gait_bringup.demo_hosts', '--play', args.bag,
                                        '--rate', str(args.rate)], env, logs / 'player.log')
        rc_play = player.wait()
        player._gait_log.close()  # type: ignore[attr-defined]
        # the events the nodes release when the stream goes idle (idle_flush_s, 2 s), and that flush's end: a node
        # stopped in the middle of it takes long to exit
        time.sleep(4.0)
        # the nodes first, while the recorder still reads what they write; then the recorder closes its bag
        codes = _stop({k: v for k, v in procs.items() if k != 'recorder'})
        rec_code = _stop({'recorder': procs['recorder']}, signal.SIGTERM)['recorder']
        for i, role in enumerate(ROLES, start=1):
            sent, got = link_bytes(i)
            print(f'demo-hosts: {role:9s} sent {sent / 1e6:7.2f} MB, received {got / 1e6:7.2f} MB over its link')
    finally:
        _stop(procs, signal.SIGKILL)
        for h in hosts.values():
            h.holder.kill()
            h.holder.wait()
    print((logs / 'player.log').read_text().strip())
    if rc_play != 0:
        print(f'demo-hosts: error: the player failed (exit {rc_play}); logs in {logs}/', file=sys.stderr)
        return 1
    bad = {k: v for k, v in codes.items() if v not in (0, -2, 130)}
    if bad or rec_code not in (0, -15):
        print(f'demo-hosts: error: processes exited with {bad or {"recorder": rec_code}}; logs in {logs}/',
              file=sys.stderr)
        return 1
    return compare(args.bag, out, args.params)


def _read(bag) -> tuple[dict[int, tuple[float, ...]], dict[int, str]]:
    """JointState angles and FrameStatus reasons of a bag, by stamp."""
    from rclpy.serialization import deserialize_message

    from gait_bringup.bagio import read_raw, ros_message_class

    js, reasons = {}, {}
    for topic, t, _, raw in read_raw(bag, topics=['/' + names.TOPIC_JOINT_STATES, '/' + names.TOPIC_STATUS]):
        m = deserialize_message(raw, ros_message_class(t))
        stamp = int(m.header.stamp.sec) * 1_000_000_000 + int(m.header.stamp.nanosec)
        if topic.lstrip('/') == names.TOPIC_JOINT_STATES:
            js[stamp] = tuple(m.position)
        else:
            reasons[stamp] = m.reason
    return js, reasons


def compare(bag: str, recorded: Path, params_file: str | None) -> int:
    """The recorded JointStates against ``process --online`` of the same bag (what the one-host live chain gives).

    A frame the fitter shed under overload (its FrameStatus says so: a loaded machine) has no JointState live;
    it is counted and left out. Every other frame must have the same stamp and angles."""
    import tempfile

    import numpy as np

    from gait_bringup.pipeline import load_params
    from gait_bringup.process import process_bag

    with tempfile.TemporaryDirectory() as tmp:
        process_bag(bag, Path(tmp) / 'ref', params=load_params(params_file), online=True)
        ref, ref_reasons = _read(Path(tmp) / 'ref')
    got, reasons = _read(recorded)
    shed = {k for k, r in reasons.items() if r == 'shed'}
    no_status = sorted(set(ref_reasons) - set(reasons))
    keys = set(ref) - shed
    differ = sorted(k for k in keys if k not in got or not np.allclose(got[k], ref[k], atol=1e-9))
    extra = sorted(set(got) - set(ref))
    print(f'demo-hosts: {len(got)} JointStates recorded on the recorder host, {len(ref)} from process --online'
          + (f'; {len(shed)} frames shed under overload (left out)' if shed else ''))
    ok = bool(ref) and not differ and not extra and not no_status
    if ok:
        print(f'demo-hosts: the same stamps and angles on all {len(keys)} frames compared')
    else:
        print(f'demo-hosts: error: they differ: {len(differ)} frames missing or different, {len(extra)} extra, '
              f'{len(no_status)} without a status' + (' (a shed frame changes the fits after it: the machine was '
                                                     'overloaded; --no-shed compares however loaded it is)'
                                                     if shed else ''), file=sys.stderr)
    print(f'outputs:    {recorded} (MCAP), logs in {recorded.parent / (recorded.name + ".logs")}/')
    return 0 if ok else 1


def main(argv=None) -> int:
    from gait_bringup.demo import repo_root

    root = repo_root()
    ap = argparse.ArgumentParser(prog='demo_hosts', description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--bag', default=str(root / 'bags' / 'default'), help='input bag (default: bags/default)')
    ap.add_argument('-o', '--output', default=str(root / 'out' / 'demo_hosts' / 'outputs'),
                    help='where the fifth host records the outputs (MCAP rosbag2 directory)')
    ap.add_argument('-r', '--rate', type=float, default=1.0, help='replay rate factor (0 = as fast as possible)')
    ap.add_argument('--params', help='ROS 2 parameters YAML for the nodes')
    ap.add_argument('--no-shed', action='store_true',
                    help='the nodes never shed a frame under overload (max_backlog_frames 100000), so that the '
                         'comparison holds however loaded the machine is')
    ap.add_argument('--inside', action='store_true', help=argparse.SUPPRESS)
    ap.add_argument('--play', metavar='BAG', help=argparse.SUPPRESS)
    ap.add_argument('--domain-id', type=int, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.play:
        return play_when_ready(args.play, args.rate, timeout_s=60.0)
    if args.inside:
        return inside(args)
    if not Path(args.bag).exists():
        print(f'demo_hosts: error: no bag at {args.bag} (regenerate it with `make bag`)', file=sys.stderr)
        return 2
    out = Path(args.output)
    if out.exists() and not (out / 'metadata.yaml').is_file():
        print(f'demo_hosts: error: {out} exists and is not a rosbag2 directory; it is replaced by the recording, '
              'so give another -o', file=sys.stderr)
        return 2
    reason = unsupported_reason()
    if reason:
        print(f'demo_hosts: cannot run here: {reason}', file=sys.stderr)
        return EXIT_UNSUPPORTED
    args.bag = str(Path(args.bag).resolve())
    cmd = ['unshare', '--user', '--map-root-user', '--net', '--fork', sys.executable, '-m', 'gait_bringup.demo_hosts',
           '--inside', '--bag', args.bag, '-o', str(Path(args.output).resolve()), '--rate', str(args.rate),
           '--domain-id', str(args.domain_id if args.domain_id is not None else random.randint(1, 100))]
    cmd += ['--no-shed'] if args.no_shed else []
    if args.params:
        cmd += ['--params', str(Path(args.params).resolve())]
    print('demo_hosts: tracker, keyframes, fitter, recorder and player each in a network namespace of their own, '
          'joined by veth to one bridge; DDS over UDPv4 between them')
    return subprocess.call(cmd)


if __name__ == '__main__':
    sys.exit(main())
