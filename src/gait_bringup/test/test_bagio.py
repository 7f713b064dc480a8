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


def _rosbags_joint_state(ts, *, stamp=(0, 0), frame_id='', name=(), position=(), velocity=(), effort=()):
    """A JointState built directly from rosbags' classes (no conversion from rclpy involved)."""
    import numpy as np

    t = ts.types
    header = t['std_msgs/msg/Header'](stamp=t['builtin_interfaces/msg/Time'](sec=stamp[0], nanosec=stamp[1]),
                                      frame_id=frame_id)
    return t['sensor_msgs/msg/JointState'](header=header, name=list(name),
                                           position=np.array(position, dtype=np.float64),
                                           velocity=np.array(velocity, dtype=np.float64),
                                           effort=np.array(effort, dtype=np.float64))


FILLED_JOINT_STATE = {
    # Odd-length strings and an empty sequence between filled ones put alignment gaps everywhere.
    'stamp': (1765000123, 40000001), 'frame_id': 'gait_ground',
    'name': ['torso_x', 'l_p_hip', 'r_knee', 'elbow_x'],
    'position': [0.25, -1.5, 3.0e-9, float('inf')], 'velocity': [1.0, 2.0, -3.0, 4.5], 'effort': [],
}


@pytest.mark.parametrize('fields', [{}, FILLED_JOINT_STATE], ids=['empty', 'filled'])
def test_joint_state_is_exactly_its_cdr_encoding(fields):
    from sensor_msgs.msg import JointState

    from gait_bringup.bagio import serialize_cdr, typestore

    ts = typestore()
    js = JointState(name=fields.get('name', []), position=fields.get('position', []),
                    velocity=fields.get('velocity', []), effort=fields.get('effort', []))
    js.header.frame_id = fields.get('frame_id', '')
    js.header.stamp.sec, js.header.stamp.nanosec = fields.get('stamp', (0, 0))
    expected = bytes(ts.serialize_cdr(_rosbags_joint_state(ts, **fields), 'sensor_msgs/msg/JointState',
                                      little_endian=True))
    assert bytes(serialize_cdr(js)) == expected
    # Also what rosbags' strict decoder accepts, with nothing left over.
    back = ts.deserialize_cdr(bytes(serialize_cdr(js)), 'sensor_msgs/msg/JointState')
    assert back.name == fields.get('name', [])


def _messages_the_project_writes():
    """One of each message type written to bags, filled so that every kind of field is non-trivial."""
    import math

    import numpy as np
    from builtin_interfaces.msg import Duration
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from geometry_msgs.msg import Point
    from sensor_msgs.msg import CameraInfo, JointState
    from std_msgs.msg import Byte, ByteMultiArray, Char, ColorRGBA
    from visualization_msgs.msg import Marker, MarkerArray

    from gait_msgs.msg import Footprint, FrameStatus, GaitCycle, Tracks

    img = Image(height=3, width=5, encoding='bgr8', step=15, data=bytes(range(45)))
    img.header.frame_id = 'camera'
    img.header.stamp.sec, img.header.stamp.nanosec = 7, 123
    info = CameraInfo(height=480, width=640, distortion_model='plumb_bob', d=[0.1, -0.2, 0.0, 0.0, 0.01])
    info.k = np.arange(9, dtype=float)
    info.p = np.arange(12, dtype=float) / 3
    tracks = Tracks(frame_index=9, status='ok', has_mask=True, ids=[1, 2, 2**40], x=[0.5, 1.25, -3.0],
                    y=[1.0, 2.0, 3.0], ages=[1, 5, 9], is_static=[True, False, True], is_head=[False, True, False],
                    homography=np.eye(3).ravel(), has_trajectory=True, trajectory_x=1.5, trajectory_y=-2.5)
    cycle = GaitCycle(frame_index=3, status='ok', key_frames=[KeyFrame(frame_index=1, half_period_s=math.nan)],
                      footprints=[Footprint(peak_frame_index=2, image_point=Point(x=1.0, y=2.0),
                                            step_length_px=math.nan)],
                      peak_frame_indices=[2], peak_stamps_ns=[2**62], half_period_s=0.5)
    status = FrameStatus(frame_index=4, outcome=FrameStatus.OUTCOME_SKIPPED, reason=FrameStatus.REASON_NO_CYCLE,
                         detail='waiting for key frames', rqi=math.nan, phase=math.nan, prev_key_frame_index=-1)
    mesh = Marker(ns='body', id=3, type=Marker.TRIANGLE_LIST, lifetime=Duration(sec=1),
                  points=[Point(x=float(i), y=-float(i), z=0.5) for i in range(7)],
                  colors=[ColorRGBA(r=0.5, a=1.0)] * 7, text='x')
    mesh.mesh_file.data = bytes(range(11))
    markers = MarkerArray(markers=[mesh, Marker(ns='b', id=4)])
    diag = DiagnosticArray(status=[DiagnosticStatus(level=DiagnosticStatus.WARN, name='gait_fitter',
                                                    values=[KeyValue(key='fitted', value='80')])])
    js = JointState(name=['a', 'bcd'], position=[1.0, 2.0], effort=[0.5])
    return [img, info, tracks, cycle, status, KeyFrame(frame_index=5, confirmed_frame_index=9), mesh, markers,
            diag, js, String(data='<robot/>'), Byte(data=b'\x07'), Char(data=65),
            ByteMultiArray(data=[b'\x01', b'\xff'])]


def _same(a, b, path='msg'):
    """Field-by-field equality of two rclpy messages (NaN equal to NaN)."""
    import math

    import numpy as np

    if hasattr(a, 'get_fields_and_field_types'):
        assert type(a) is type(b), path
        for f in a.get_fields_and_field_types():
            _same(getattr(a, f), getattr(b, f), f'{path}.{f}')
    elif isinstance(a, float):
        assert (math.isnan(a) and math.isnan(b)) or a == b, path
    elif isinstance(a, list) and a and hasattr(a[0], 'get_fields_and_field_types'):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _same(x, y, f'{path}[{i}]')
    elif isinstance(a, list) and a and isinstance(a[0], (str, bytes)):
        assert a == b, path
    elif isinstance(a, (list, np.ndarray)) or type(a).__name__ == 'array':
        x, y = np.asarray(a), np.asarray(b)
        assert np.array_equal(x, y, equal_nan=x.dtype.kind == 'f'), path
    else:
        assert a == b, path


@pytest.mark.parametrize('msg', _messages_the_project_writes(), ids=lambda m: type(m).__name__)
def test_serialised_messages_round_trip_through_rclpy_and_rosbags(msg):
    """rclpy decodes the bytes to the same message; rosbags' strict decoder takes them with nothing left over,
    and re-encodes them to the same bytes (the gaps are zeroed, the length exact)."""
    from rclpy.serialization import deserialize_message

    from gait_bringup.bagio import msgtype_of, serialize_cdr, typestore

    raw = bytes(serialize_cdr(msg))
    _same(msg, deserialize_message(raw, type(msg)))
    ts = typestore()
    decoded = ts.deserialize_cdr(raw, msgtype_of(msg))
    assert bytes(ts.serialize_cdr(decoded, msgtype_of(msg), little_endian=True)) == raw


def test_image_pixels_are_not_copied_before_serialisation():
    """The conversion hands the pixel buffer to the serializer as a view of the rclpy message's array."""
    import numpy as np

    from gait_bringup.bagio import _converter, typestore

    img = Image(height=4, width=4, encoding='mono8', step=4, data=bytes(16))
    conv = _converter(typestore(), 'sensor_msgs/msg/Image')(img)
    assert np.shares_memory(conv.data, np.frombuffer(img.data, dtype=np.uint8))


def test_unknown_type_is_a_bag_error():
    from gait_bringup.bagio import serialize_cdr

    with pytest.raises(BagError, match='not in the typestore'):
        serialize_cdr(String(data='a'), 'nonexistent_msgs/msg/Thing')


def test_written_joint_states_decode_strictly(tmp_path):
    """A bag written with write_ros: every JointState is taken by rosbags' strict AnyReader."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    from sensor_msgs.msg import JointState

    bag = tmp_path / 'bag'
    with BagWriter(bag) as w:
        for i in range(5):
            w.write_ros('/gait/joint_states', JointState(name=['a'] * i, position=[float(i)] * i), i)
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        got = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages()]
    assert [list(m.position) for m in got] == [[float(i)] * i for i in range(5)]
