"""`ros2 run gait_bringup play BAG`: publish a bag's messages with their original stamps and timing."""

from __future__ import annotations

import argparse
import sys
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

from gait_bringup.bagio import BagError, ReadReport, cdr_stamp_ns, read_raw, ros_message_class
from gait_common import names
from gait_common.errors import ConfigError

if TYPE_CHECKING:
    from rclpy.publisher import Publisher


def _qos(kind: str):
    from rclpy.qos import qos_profile_sensor_data

    from gait_common.node_util import QOS_INPUT_KEEP_ALL

    # KEEP_ALL: a KEEP_LAST writer discards samples its reliable readers have not acknowledged yet, so a replay
    # on a loaded machine could lose images at the player.
    return QOS_INPUT_KEEP_ALL if kind == 'reliable' else qos_profile_sensor_data


class AheadLimit:
    """Flow control for a fast replay: at most ``limit`` images on ``topic`` published that the chain has not
    answered yet.

    The answer to an image is the message with its stamp on the chain's first stage's output (the tracker's
    ``gait/tracks``: one per image, whatever happened to it): the player feeds them to :meth:`answered`. Unpaced
    with a limit, the player offers images as fast as the chain takes them, and the tracker, whose backlog stays
    under the limit, sheds none. An image not answered within ``timeout_s`` (an answer lost, a node restarted)
    stops being waited for: the replay goes on and the wait is counted in ``timeouts``.

    Thread-safe: answers may come from another thread's executor. Without one, :meth:`wait` takes a ``spin``
    callable (``spin(timeout_s)``) that lets the answers in.
    """

    def __init__(self, limit: int, *, topic: str = names.TOPIC_IMAGE, timeout_s: float = 2.0,
                 clock: Callable[[], float] = time.monotonic,
                 on_give_up: Callable[[int], None] | None = None) -> None:
        if limit < 1:
            msg = f'the limit of images ahead must be >= 1, got {limit}'
            raise ConfigError(msg)
        if not timeout_s > 0:
            msg = f'the timeout of a wait for an answer must be > 0, got {timeout_s}'
            raise ConfigError(msg)
        self.limit, self.timeout_s, self.clock = int(limit), float(timeout_s), clock
        #: Called with the stamp of each image given up (outside the lock).
        self.on_give_up = on_give_up
        self.topic = '/' + topic.lstrip('/')
        self._cond = threading.Condition()
        self._pending: list[int] = []  # stamps sent and not answered, oldest first (an image stamp may repeat)
        #: Waits given up after ``timeout_s``; images answered; the longest wait (s).
        self.timeouts = 0
        self.answers = 0
        self.max_wait_s = 0.0

    @property
    def pending(self) -> int:
        with self._cond:
            return len(self._pending)

    def applies(self, topic: str) -> bool:
        return '/' + topic.lstrip('/') == self.topic

    def sent(self, stamp_ns: int) -> None:
        """Call just before the image is published (its answer can come at once)."""
        with self._cond:
            self._pending.append(stamp_ns)

    def answered(self, stamp_ns: int) -> None:
        """The chain's answer to the image with this stamp (answers to images not sent here are ignored)."""
        with self._cond:
            if stamp_ns not in self._pending:  # at most ``limit`` long
                return
            self._pending.remove(stamp_ns)
            self.answers += 1
            self._cond.notify_all()

    def answered_raw(self, raw: bytes | memoryview) -> None:
        """:meth:`answered` from an answer's CDR bytes (a message that starts with a std_msgs/Header)."""
        self.answered(cdr_stamp_ns(raw))

    def wait(self, spin: Callable[[float], None] | None = None, *, room_for: int | None = None) -> bool:
        """Block until fewer than ``limit`` images (``room_for``, if given) are unanswered; False if the oldest
        was given up instead."""
        limit = self.limit if room_for is None else room_for
        t0 = self.clock()
        deadline = t0 + self.timeout_s
        while True:
            with self._cond:
                if len(self._pending) < limit:
                    self.max_wait_s = max(self.max_wait_s, self.clock() - t0)
                    return True
                left = deadline - self.clock()
                if left <= 0:
                    gave_up = self._pending.pop(0)
                    self.timeouts += 1
                    self.max_wait_s = max(self.max_wait_s, self.clock() - t0)
                    break
                if spin is None:
                    self._cond.wait(min(left, 0.05))
                    continue
            spin(min(left, 0.01))
        if self.on_give_up is not None:
            self.on_give_up(gave_up)
        return False

    def drain(self, spin: Callable[[float], None] | None = None) -> None:
        """Wait for the answers to every image sent (each for at most ``timeout_s``, as :meth:`wait`)."""
        while self.pending:
            self.wait(spin, room_for=1)

    def summary(self) -> str:
        return (f'at most {self.limit} images ahead of the chain: {self.answers} answered, longest wait '
                f'{self.max_wait_s:.2f} s, {self.timeouts} given up after {self.timeout_s:g} s')


class Player:
    """Publishes raw CDR from a bag on a node; pacing by the bag's log times divided by ``rate``.

    ``rate`` 0 publishes as fast as the subscribers take it (still in order).
    """

    def __init__(self, node, *, qos: str = 'reliable', publish_clock: bool = False) -> None:
        self.node = node
        self.qos = _qos(qos)
        self.publishers: dict[str, Publisher] = {}
        self.types: dict[str, str] = {}
        #: (topic, msgtype) -> messages skipped because the topic already carries another type.
        self.type_conflicts: dict[tuple[str, str], int] = {}
        self.clock_pub = None
        if publish_clock:
            from rclpy.qos import QoSProfile
            from rosgraph_msgs.msg import Clock

            self.clock_pub = node.create_publisher(Clock, '/clock', QoSProfile(depth=10))
            self._clock_cls = Clock
        self.published: dict[str, int] = {}
        self.report = ReadReport()
        #: Called as ``on_publish(topic, raw)`` right after each message is published.
        self.on_publish: Callable[[str, bytes], None] | None = None

    def publisher(self, topic: str, msgtype: str):
        """The topic's publisher, or None when the topic already carries another type (never mixed)."""
        pub = self.publishers.get(topic)
        if pub is None:
            pub = self.node.create_publisher(ros_message_class(msgtype), topic, self.qos)
            self.publishers[topic] = pub
            self.types[topic] = msgtype
        elif self.types[topic] != msgtype:
            self.type_conflicts[(topic, msgtype)] = self.type_conflicts.get((topic, msgtype), 0) + 1
            return None
        return pub

    def prepare(self, path, topics=None) -> None:
        """Create the publishers up front (so subscribers can match before the first message)."""
        from gait_bringup.bagio import list_topics

        for topic, msgtype in list_topics(path).items():
            if topics is None or topic in topics or topic.lstrip('/') in topics:
                try:
                    self.publisher(topic, msgtype)
                except BagError as err:
                    self.report.errors.append(str(err))

    def play(self, path, *, rate: float = 1.0, topics=None, should_stop=lambda: False,
             ahead: AheadLimit | None = None, spin: Callable[[float], None] | None = None) -> dict[str, int]:
        """Publish the bag's messages (``topics`` only, if given); with ``ahead``, its topic's messages wait for
        room (:meth:`AheadLimit.wait`, with ``spin``) before they are published, and the last ones' answers are
        waited for (:meth:`AheadLimit.drain`) before this returns."""
        start_wall = None
        start_bag = None
        for topic, msgtype, t_ns, raw in read_raw(path, topics=topics, report=self.report):
            if should_stop():
                break
            try:
                pub = self.publisher(topic, msgtype)
            except BagError as err:
                if str(err) not in self.report.errors:
                    self.report.errors.append(str(err))
                continue
            if pub is None:
                continue
            if start_wall is None or start_bag is None:  # both are set together
                start_wall, start_bag = time.monotonic(), t_ns
            if rate > 0:
                due = start_wall + (t_ns - start_bag) * 1e-9 / rate
                delay = due - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            if self.clock_pub is not None:
                c = self._clock_cls()
                c.clock.sec, c.clock.nanosec = divmod(t_ns, 1_000_000_000)
                self.clock_pub.publish(c)
            if ahead is not None and ahead.applies(topic):
                ahead.wait(spin)
                ahead.sent(cdr_stamp_ns(raw))
            pub.publish(raw)
            self.published[topic] = self.published.get(topic, 0) + 1
            if self.on_publish is not None:
                self.on_publish(topic, raw)
        if ahead is not None:
            ahead.drain(spin)
        return self.published


def wait_for_subscribers(node, publisher, count: int, timeout_s: float) -> bool:
    import rclpy

    deadline = time.monotonic() + timeout_s
    while publisher.get_subscription_count() < count:
        if time.monotonic() > deadline:
            return False
        rclpy.spin_once(node, timeout_sec=0.05)
    return True


def main(argv=None) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException

    ap = argparse.ArgumentParser(prog='play', description=__doc__)
    ap.add_argument('bag', help='a rosbag2 directory (MCAP) or a bare .mcap file')
    ap.add_argument('-r', '--rate', type=float, default=1.0, help='rate factor (2 = twice as fast; 0 = unpaced)')
    ap.add_argument('--clock', action='store_true', help='also publish /clock from the bag times')
    ap.add_argument('--topics', nargs='*', help='only these topics')
    ap.add_argument('--qos', choices=('reliable', 'sensor_data'), default='reliable')
    ap.add_argument('--loop', action='store_true', help='play again and again until interrupted')
    ap.add_argument('--wait-subscribers', type=int, default=0, metavar='N',
                    help='wait until N subscribers match the first topic before playing')
    ap.add_argument('--wait-chain', action='store_true',
                    help='wait until the gait nodes are up and every link from this player through the chain is '
                         'matched (the nodes\' /diagnostics against the graph) before playing')
    ap.add_argument('--wait-timeout', type=float, default=10.0, help='seconds for either wait (then play anyway)')
    ap.add_argument('--max-ahead', type=int, default=0, metavar='N',
                    help='at most N images published that the tracker has not answered yet on gait/tracks (with '
                         '-r 0: as fast as the chain takes them, none shed by the tracker); 0 = no limit')
    ap.add_argument('--ahead-timeout', type=float, default=2.0, metavar='S',
                    help='with --max-ahead: seconds to wait for an answer before going on without it')
    args, ros_args = ap.parse_known_args(argv)
    if args.rate < 0:
        print(f'play: error: --rate must be >= 0, got {args.rate}', file=sys.stderr)
        return 2
    ahead = None
    if args.max_ahead:
        def give_up(stamp_ns: int) -> None:
            if ahead is not None and ahead.timeouts == 1:  # said once; the count is in the flow: line
                print(f'play: warning: no answer on {names.TOPIC_TRACKS} to the image stamped {stamp_ns} within '
                      f'{args.ahead_timeout:g} s; going on without it (is the tracker running?)', file=sys.stderr)

        try:
            ahead = AheadLimit(args.max_ahead, timeout_s=args.ahead_timeout, on_give_up=give_up)
        except ConfigError as err:
            print(f'play: error: {err}', file=sys.stderr)
            return 2
    rclpy.init(args=ros_args or None)
    node = rclpy.create_node('gait_player')
    code = 0
    try:
        player = Player(node, qos=args.qos, publish_clock=args.clock)
        player.prepare(args.bag, args.topics)
        spin = None
        if ahead is not None:
            from gait_common.node_util import QOS_STREAM
            from gait_msgs.msg import Tracks

            node.create_subscription(Tracks, names.TOPIC_TRACKS, ahead.answered_raw, QOS_STREAM, raw=True)

            def spin(timeout_s: float) -> None:
                rclpy.spin_once(node, timeout_sec=timeout_s)
        if args.wait_subscribers and player.publishers:
            first = next(iter(player.publishers.values()))
            if not wait_for_subscribers(node, first, args.wait_subscribers, args.wait_timeout):
                print(f'play: warning: fewer than {args.wait_subscribers} subscribers after '
                      f'{args.wait_timeout} s; playing anyway', file=sys.stderr)
        if args.wait_chain:
            from gait_bringup.readiness import wait_for_chain

            left = wait_for_chain(node, args.wait_timeout)
            if left:
                print(f'play: warning: the chain is not matched after {args.wait_timeout} s ({"; ".join(left)}); '
                      'playing anyway', file=sys.stderr)
        total = 0
        while True:
            before = sum(player.published.values())
            counts = player.play(args.bag, rate=args.rate, topics=args.topics, ahead=ahead, spin=spin)
            total = sum(counts.values())
            if not args.loop or total == before:
                break
        for topic, n in sorted(counts.items()):
            print(f'{topic}: {n} messages')
        print(f'input: {player.report.summary()}')
        if ahead is not None:
            print(f'flow: {ahead.summary()}')
        for key, n in sorted(player.report.skipped_unknown_type.items()):
            print(f'skipped: {n} messages on {key} (not CDR or no schema)')
        for (topic, msgtype), n in sorted(player.type_conflicts.items()):
            print(f'skipped: {n} {msgtype} messages on {topic}, which already carries {player.types[topic]}')
        if total == 0:
            print(f'play: error: nothing in {args.bag} could be played', file=sys.stderr)
            code = 1
    except (BagError, ConfigError) as err:
        print(f'play: error: {err}', file=sys.stderr)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok():
            raise
        # SIGINT shut the context down while a message was being published (RCLError: the publisher's context
        # is invalid): an interrupt like the others, not a failure
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
