"""`ros2 run gait_bringup record -o OUT TOPIC...`: record topics to an MCAP rosbag2 directory.

SIGTERM stops it cleanly: what has already reached its subscriptions is written (until 1 s without a
message), then the bag is closed.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from typing import TYPE_CHECKING

from gait_bringup.bagio import BagError, BagWriter, ros_message_class

if TYPE_CHECKING:
    from rclpy.subscription import Subscription


class Recorder:
    """Subscribes (raw CDR, reliable) to topics and writes each message with its receive time."""

    def __init__(self, node, writer: BagWriter, topics: list[str], *, types: dict[str, str] | None = None,
                 qos=None, on_message=None) -> None:
        from gait_common.node_util import QOS_STREAM

        self.node, self.writer = node, writer
        self.wanted = ['/' + t.lstrip('/') for t in topics]
        self.types = {('/' + k.lstrip('/')): v for k, v in (types or {}).items()}
        self.qos = qos or QOS_STREAM
        self.subs: dict[str, Subscription] = {}
        self.counts: dict[str, int] = {}
        self.on_message = on_message
        self.last_message = time.monotonic()
        self.discover()

    def discover(self) -> list[str]:
        """Subscribe to wanted topics whose type is known (given, or now visible in the graph)."""
        graph = {name: tps[0] for name, tps in self.node.get_topic_names_and_types() if tps}
        added = []
        for topic in self.wanted:
            if topic in self.subs:
                continue
            msgtype = self.types.get(topic) or graph.get(topic)
            if msgtype is None:
                continue
            cls = ros_message_class(msgtype)
            self.subs[topic] = self.node.create_subscription(
                cls, topic, self._callback(topic, msgtype), self.qos, raw=True)
            added.append(topic)
        return added

    def _callback(self, topic: str, msgtype: str):
        def cb(raw: bytes) -> None:
            self.writer.write(topic, msgtype, time.time_ns(), raw)
            self.counts[topic] = self.counts.get(topic, 0) + 1
            self.last_message = time.monotonic()
            if self.on_message is not None:
                self.on_message(topic, msgtype, raw)
        return cb


def drain(rec: Recorder, spin_once, *, idle_s: float = 1.0, max_s: float = 20.0) -> None:
    """After SIGTERM: write what has already reached the subscriptions (until ``idle_s`` without a message).

    A recorder that fell behind under a burst still holds messages in its (KEEP_ALL) readers; stopping at
    once lost them from the recording although they had been delivered.
    """
    end = time.monotonic() + max_s
    rec.last_message = time.monotonic()
    while time.monotonic() - rec.last_message < idle_s and time.monotonic() < end:
        spin_once()


def main(argv=None) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException

    ap = argparse.ArgumentParser(prog='record', description=__doc__)
    ap.add_argument('topics', nargs='+', help='topics to record')
    ap.add_argument('-o', '--output', required=True, help='output rosbag2 directory')
    ap.add_argument('--overwrite', action='store_true')
    ap.add_argument('--duration', type=float, default=0.0, help='stop after this many seconds (0 = never)')
    ap.add_argument('--idle-timeout', type=float, default=0.0,
                    help='stop when nothing arrived for this many seconds after the first message (0 = never)')
    args, ros_args = ap.parse_known_args(argv)
    rclpy.init(args=ros_args or None)
    node = rclpy.create_node('gait_recorder')
    stop = {'now': False}
    signal.signal(signal.SIGTERM, lambda *_: stop.update(now=True))
    code = 0
    try:
        with BagWriter(args.output, overwrite=args.overwrite) as writer:
            rec = Recorder(node, writer, args.topics)
            t0 = time.monotonic()
            last_discovery = 0.0
            while rclpy.ok() and not stop['now']:
                rclpy.spin_once(node, timeout_sec=0.1)
                now = time.monotonic()
                if len(rec.subs) < len(rec.wanted) and now - last_discovery > 0.5:
                    rec.discover()
                    last_discovery = now
                if args.duration and now - t0 > args.duration:
                    break
                if args.idle_timeout and rec.counts and now - rec.last_message > args.idle_timeout:
                    break
            if stop['now']:
                drain(rec, lambda: rclpy.spin_once(node, timeout_sec=0.05))
            missing = [t for t in rec.wanted if t not in rec.subs]
        for topic in rec.wanted:
            print(f'{topic}: {rec.counts.get(topic, 0)} messages')
        if missing:
            print(f'record: warning: never saw a publisher for {", ".join(missing)}', file=sys.stderr)
    except BagError as err:
        print(f'record: error: {err}', file=sys.stderr)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
