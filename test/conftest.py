"""Fixtures of the end-to-end tests: the bundled bag, processed offline and played through the live chain."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_BAG = ROOT / 'bags' / 'default'
SHARED_DATA = ROOT.parent / 'shared' / 'data'


def read_bag(path) -> dict[str, list]:
    """topic -> list of deserialised rclpy messages, in file order."""
    from rclpy.serialization import deserialize_message

    from gait_bringup.bagio import read_raw, ros_message_class

    out: dict[str, list] = {}
    for topic, msgtype, _t, raw in read_raw(path):
        out.setdefault(topic.lstrip('/'), []).append(deserialize_message(raw, ros_message_class(msgtype)))
    return out


def stamp_ns(msg) -> int:
    s = msg.header.stamp
    return int(s.sec) * 1_000_000_000 + int(s.nanosec)


@pytest.fixture(scope='session')
def default_bag() -> Path:
    if not DEFAULT_BAG.exists():
        pytest.fail(f'{DEFAULT_BAG} is missing: regenerate it with `make bag`')
    return DEFAULT_BAG


@pytest.fixture(scope='session')
def bag_inputs(default_bag):
    return read_bag(default_bag)


@pytest.fixture(scope='session')
def processed(default_bag, tmp_path_factory):
    """`process` on the bundled bag: (summary, outputs by topic)."""
    from gait_bringup.process import process_bag

    out = tmp_path_factory.mktemp('process') / 'out'
    summary, report = process_bag(default_bag, out)
    assert not report.truncated, report.summary()
    return summary, read_bag(out)


@pytest.fixture(scope='session')
def processed_online(default_bag, tmp_path_factory):
    """`process --online` on the bundled bag (the fitter released frame by frame, as the live node does)."""
    from gait_bringup.process import process_bag

    out = tmp_path_factory.mktemp('process_online') / 'out'
    summary, report = process_bag(default_bag, out, online=True)
    assert not report.truncated, report.summary()
    return summary, read_bag(out)


@pytest.fixture(scope='session')
def live(default_bag, tmp_path_factory):
    """The bundled bag played through the three node processes over DDS (isolated domain, localhost)."""
    from gait_bringup.live import run_live

    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    out = tmp_path_factory.mktemp('live') / 'out'
    # No shedding here, so the comparison with `process` holds however loaded the machine is
    # (shedding itself is tested in test_faults / the soak).
    res = run_live(default_bag, out, rate=1.0, domain_id=100 + os.getpid() % 100,
                   extra_node_args=['-p', 'max_backlog_frames:=100000'])
    return res, read_bag(out)
