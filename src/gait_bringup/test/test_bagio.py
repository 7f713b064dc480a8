"""MCAP bag I/O: round trips, bare .mcap files, and damaged files that are read up to the damage."""

import shutil

import pytest
from sensor_msgs.msg import Image
from std_msgs.msg import String

from gait_bringup.bagio import BagError, BagWriter, ReadReport, list_topics, mcap_files, read_raw
from gait_msgs.msg import KeyFrame


def _write(path, n=50, size=2000):
    with BagWriter(path) as w:
        for i in range(n):
            img = Image(height=1, width=size, encoding='mono8', step=size, data=bytes([i % 256]) * size)
            img.header.stamp.sec = i
            w.write_ros('/camera/image_raw', img, i * 1_000_000_000)
            kf = KeyFrame(frame_index=i)
            w.write_ros('gait/key_frames', kf, i * 1_000_000_000)
    return path


def test_round_trip_keeps_order_types_and_bytes(tmp_path):
    from rclpy.serialization import deserialize_message

    bag = _write(tmp_path / 'bag', n=5)
    got = list(read_raw(bag))
    assert [t for t, *_ in got] == ['/camera/image_raw', '/gait/key_frames'] * 5
    assert got[2][1] == 'sensor_msgs/msg/Image'
    assert deserialize_message(got[3][3], KeyFrame).frame_index == 1
    assert list_topics(bag) == {'/camera/image_raw': 'sensor_msgs/msg/Image',
                                '/gait/key_frames': 'gait_msgs/msg/KeyFrame'}


def test_gait_types_decode_without_ros_typestore(tmp_path):
    """The definitions are embedded: rosbags' AnyReader decodes gait_msgs with only the stock typestore."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    bag = _write(tmp_path / 'bag', n=3)
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = [c for c in reader.connections if c.topic == '/gait/key_frames']
        msgs = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(connections=conns)]
    assert [m.frame_index for m in msgs] == [0, 1, 2]


def test_bare_mcap_file_is_accepted(tmp_path):
    bag = _write(tmp_path / 'bag', n=3)
    (mcap,) = mcap_files(bag)
    bare = tmp_path / 'bare.mcap'
    shutil.copy(mcap, bare)
    assert len(list(read_raw(bare))) == 6


def test_topic_filter(tmp_path):
    bag = _write(tmp_path / 'bag', n=4)
    assert {t for t, *_ in read_raw(bag, topics=['gait/key_frames'])} == {'/gait/key_frames'}


@pytest.mark.parametrize('keep', [0.3, 0.6, 0.9])
def test_truncated_file_reads_up_to_the_cut(tmp_path, keep):
    bag = _write(tmp_path / 'bag', n=400, size=20000)
    (mcap,) = mcap_files(bag)
    data = mcap.read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[: int(len(data) * keep)])
    report = ReadReport()
    got = list(read_raw(cut, report=report))
    assert report.truncated
    # Everything in the chunks before the cut comes through, streamed in file order.
    assert 0 < len(got) <= 800
    assert [t for t, *_ in got[:2]] == ['/camera/image_raw', '/gait/key_frames']
    assert 'damaged' in report.summary()


def test_corrupted_chunk_is_reported(tmp_path):
    bag = _write(tmp_path / 'bag', n=400, size=20000)
    (mcap,) = mcap_files(bag)
    data = bytearray(mcap.read_bytes())
    mid = len(data) // 2
    data[mid:mid + 64] = bytes(64)
    bad = tmp_path / 'bad.mcap'
    bad.write_bytes(bytes(data))
    report = ReadReport()
    got = list(read_raw(bad, report=report))
    assert report.truncated
    assert len(got) < 800


@pytest.mark.parametrize('name', ['missing', 'file.db3', 'emptydir'])
def test_unreadable_inputs_raise_bag_error(tmp_path, name):
    p = tmp_path / name
    if name == 'file.db3':
        p.write_bytes(b'sqlite')
    elif name == 'emptydir':
        p.mkdir()
    with pytest.raises(BagError):
        list(read_raw(p))


def test_garbage_file_is_reported_not_raised(tmp_path):
    p = tmp_path / 'junk.mcap'
    p.write_bytes(b'not an mcap at all' * 100)
    report = ReadReport()
    assert list(read_raw(p, report=report)) == []
    assert report.truncated


def test_writer_refuses_to_overwrite(tmp_path):
    bag = _write(tmp_path / 'bag', n=1)
    with pytest.raises(BagError, match='exists'):
        BagWriter(bag)
    with BagWriter(bag, overwrite=True) as w:
        w.write_ros('/x', String(data='a'), 0)
    assert len(list(read_raw(bag))) == 1
