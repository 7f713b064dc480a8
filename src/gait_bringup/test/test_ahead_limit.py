"""AheadLimit: the player's flow control (at most N images published that the chain has not answered)."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest

from gait_bringup.bagio import cdr_stamp_ns
from gait_bringup.play import AheadLimit, Player
from gait_common.errors import ConfigError

DEFAULT_BAG = Path(__file__).resolve().parents[3] / 'bags' / 'default'


def test_a_wait_returns_at_once_below_the_limit_and_blocks_at_it():
    a = AheadLimit(2, timeout_s=5.0)
    assert a.wait() and a.pending == 0
    a.sent(10)
    assert a.wait()
    a.sent(20)
    done = threading.Event()

    def waiter():
        a.wait()
        done.set()

    t = threading.Thread(target=waiter)
    t.start()
    assert not done.wait(0.2), 'two images are unanswered: the third must wait'
    a.answered(10)
    assert done.wait(2.0), 'an answer makes room'
    t.join()
    assert a.pending == 1 and a.answers == 1 and a.timeouts == 0


def test_answers_to_images_not_sent_are_ignored_and_repeated_stamps_count_twice():
    a = AheadLimit(3, timeout_s=5.0)
    a.answered(99)
    assert a.answers == 0
    a.sent(5)
    a.sent(5)  # a repeated image stamp: the tracker answers each (duplicate_stamp)
    assert a.pending == 2
    a.answered(5)
    assert a.pending == 1
    a.answered(5)
    a.answered(5)  # a third answer for two images is not one more
    assert a.pending == 0 and a.answers == 2


def test_an_image_never_answered_is_given_up_after_the_timeout_and_counted():
    given_up = []
    a = AheadLimit(1, timeout_s=0.15, on_give_up=given_up.append)
    a.sent(1)
    t0 = time.monotonic()
    assert a.wait() is False
    waited = time.monotonic() - t0
    assert 0.14 <= waited < 2.0, waited
    assert a.timeouts == 1 and a.pending == 0 and given_up == [1]
    assert a.wait() is True, 'the one given up no longer holds the replay'
    assert '1 given up after 0.15 s' in a.summary()


def test_drain_waits_for_every_answer_and_gives_each_up_after_the_timeout():
    a = AheadLimit(4, timeout_s=0.1)
    for st in (1, 2, 3):
        a.sent(st)
    threading.Timer(0.05, a.answered, (2,)).start()
    t0 = time.monotonic()
    a.drain()
    assert a.pending == 0 and a.answers == 1 and a.timeouts == 2
    assert time.monotonic() - t0 >= 0.2, 'each unanswered image is waited for in its turn'


def test_wait_spins_the_callers_node_for_the_answers():
    a = AheadLimit(1, timeout_s=5.0)
    a.sent(7)
    calls = []

    def spin(timeout_s):
        calls.append(timeout_s)
        if len(calls) == 3:
            a.answered(7)  # as a subscription callback run by spin_once would

    assert a.wait(spin) is True
    assert len(calls) == 3 and all(0 < c <= 0.01 for c in calls)


@pytest.mark.parametrize('limit, timeout', [(0, 1.0), (-3, 1.0), (2, 0.0), (2, float('nan'))])
def test_bad_settings_are_refused(limit, timeout):
    with pytest.raises(ConfigError):
        AheadLimit(limit, timeout_s=timeout)


class _Pub:
    def __init__(self, log, topic):
        self.log, self.topic = log, topic

    def publish(self, raw):
        self.log.append(self.topic)


class _Node:
    def __init__(self):
        self.log = []

    def create_publisher(self, cls, topic, qos):
        return _Pub(self.log, topic)


def test_the_player_holds_only_the_images_and_sends_each_after_room_is_made():
    """Unpaced through a chain that answers each image only after the next one is due: with a limit of 1 the
    player never has two images out, and the masks and camera_info are not held back."""
    node = _Node()
    player = Player(node)
    ahead = AheadLimit(1, timeout_s=5.0)
    out_at_send, sent, answered = [], [], []

    def on_publish(topic, raw):
        if ahead.applies(topic):
            out_at_send.append(ahead.pending)
            sent.append(cdr_stamp_ns(raw))

    player.on_publish = on_publish

    def spin(_t):  # the chain answers the oldest unanswered image when the player waits
        if len(answered) < len(sent):
            answered.append(sent[len(answered)])
            ahead.answered(answered[-1])

    counts = player.play(DEFAULT_BAG, rate=0.0, topics=['/camera/image_raw', '/camera/mask', '/camera/camera_info'],
                         ahead=ahead, spin=spin)
    n = counts['/camera/image_raw']
    assert n == 80
    assert out_at_send == [1] * n, 'each image goes out with no other unanswered'
    assert len(answered) == n and ahead.pending == 0 and ahead.timeouts == 0, 'the last answer is waited for'
    assert node.log.count('/camera/mask') == n and node.log.count('/camera/camera_info') >= 1
