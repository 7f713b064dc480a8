"""Every message of every bag the project writes decodes with two decoders it did not write.

- rosbags' ``AnyReader`` with the stock Jazzy typestore (gait_msgs come from the definitions embedded in
  the MCAP), strict: it refuses a message with more than 3 bytes after its end.
- ``mcap-ros2-support``'s ``DecoderFactory`` (what the Foxglove tooling uses), from the embedded schemas only.

Both must give back, field by field, the values that were written: the rclpy messages handed to the bag
writer (``process``, ``import``, ``make_bag``), or what rclpy deserialises from a DDS recording of the live chain.
Beyond decoding, each message must be exactly its CDR encoding: what the project serialises itself byte for byte
as rosbags re-encodes it; a DDS payload as long, plus at most the 3 alignment bytes it may carry.
"""

from __future__ import annotations

import math
import os
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from conftest import DEFAULT_BAG, SHARED_DATA

from gait_common import names

CASIA = SHARED_DATA / 'casia_b_090'
CASIA_WALK, CASIA_BACKGROUND = CASIA / '001-nm-01-090.avi', CASIA / '001-bkgrd-090.avi'


# ---------------------------------------------------------------- decoders


def decode_with_rosbags(bag: Path) -> dict[str, list[tuple[object, bytes, bytes]]]:
    """topic -> [(decoded message, stored bytes, rosbags' encoding of it)], strict AnyReader."""
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.serde import SerdeError
    from rosbags.typesys import Stores, get_typestore

    out: dict[str, list] = {}
    failures: Counter = Counter()
    first_error: dict[str, str] = {}
    with AnyReader([Path(bag)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for conn, _t, raw in reader.messages():
            try:
                msg = reader.deserialize(raw, conn.msgtype)
            except (AnyReaderError, SerdeError) as err:
                failures[conn.topic] += 1
                first_error.setdefault(conn.topic, str(err))
                continue
            exact = bytes(reader.typestore.serialize_cdr(msg, conn.msgtype, little_endian=bool(raw[1])))
            out.setdefault(conn.topic, []).append((msg, bytes(raw), exact))
    assert not failures, f'rosbags AnyReader failed on {dict(failures)} ({first_error})'
    return out


def decode_with_mcap_ros2(bag: Path) -> dict[str, list[object]]:
    """topic -> decoded messages, in file order, with mcap-ros2-support's decoder."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out: dict[str, list] = {}
    for path in sorted(Path(bag).glob('*.mcap')):
        with open(path, 'rb') as fh:
            reader = make_reader(fh, decoder_factories=[DecoderFactory()])
            for _schema, channel, _message, decoded in reader.iter_decoded_messages(log_time_order=False):
                out.setdefault(channel.topic, []).append(decoded)
    return out


# ---------------------------------------------------------------- comparison


def assert_same_values(ref, got, path: str) -> None:
    """``got`` (a rosbags or mcap_ros2 object) holds the values of the rclpy message ``ref``, field by field."""
    if hasattr(ref, 'get_fields_and_field_types'):
        for name in ref.get_fields_and_field_types():
            assert hasattr(got, name), f'{path}: the decoded message has no field {name!r}'
            assert_same_values(getattr(ref, name), getattr(got, name), f'{path}.{name}')
    elif isinstance(ref, list) and ref and hasattr(ref[0], 'get_fields_and_field_types'):
        assert len(got) == len(ref), f'{path}: {len(got)} elements decoded, {len(ref)} written'
        for i, (r, g) in enumerate(zip(ref, got, strict=True)):
            assert_same_values(r, g, f'{path}[{i}]')
    elif isinstance(ref, str) or (isinstance(ref, list) and ref and isinstance(ref[0], str)):
        assert list(got) == ref if isinstance(ref, list) else got == ref, f'{path}: {got!r} != {ref!r}'
    elif isinstance(ref, bytes):  # an rclpy `byte` scalar
        assert got in (ref, ref[0]), f'{path}: {got!r} != {ref!r}'
    elif isinstance(ref, float):
        assert (math.isnan(ref) and math.isnan(got)) or got == ref, f'{path}: {got!r} != {ref!r}'
    elif isinstance(ref, (bool, int)):
        assert got == ref, f'{path}: {got!r} != {ref!r}'
    else:  # a primitive sequence or array: array.array, numpy array or list
        r = np.asarray(ref)
        g = np.frombuffer(got, dtype=np.uint8) if isinstance(got, (bytes, bytearray, memoryview)) else np.asarray(got)
        if r.dtype.itemsize == 1 and g.dtype.itemsize == 1 and r.dtype.kind != 'b':
            g = g.view(r.dtype)
        assert r.shape == g.shape, f'{path}: {g.shape} decoded, {r.shape} written'
        assert np.array_equal(r, g, equal_nan=r.dtype.kind == 'f'), f'{path}: decoded values differ'


def check_bag(bag: Path, written: dict[str, list], *, max_padding: int = 0) -> dict[str, int]:
    """Both decoders give every message of every topic of ``bag`` back as ``written``; returns counts per topic."""
    by_rosbags = decode_with_rosbags(bag)
    by_mcap = decode_with_mcap_ros2(bag)
    counts = {t: len(v) for t, v in written.items()}
    assert {t: len(v) for t, v in by_rosbags.items()} == counts, 'rosbags: messages per topic'
    assert {t: len(v) for t, v in by_mcap.items()} == counts, 'mcap_ros2: messages per topic'
    for topic, refs in written.items():
        for i, ref in enumerate(refs):
            msg, stored, exact = by_rosbags[topic][i]
            assert 0 <= len(stored) - len(exact) <= max_padding, (
                f'{topic}[{i}]: {len(stored)} bytes stored, its CDR encoding is {len(exact)} bytes')
            if max_padding == 0:  # serialised by the project: byte for byte, alignment gaps included
                assert stored == exact, f'{topic}[{i}]: the stored bytes differ from its CDR encoding'
            assert_same_values(ref, msg, f'rosbags {topic}[{i}]')
            assert_same_values(ref, by_mcap[topic][i], f'mcap_ros2 {topic}[{i}]')
    return counts


def capture_writes(monkeypatch, module) -> dict[str, list]:
    """Make ``module``'s BagWriter record what it is given: topic -> the rclpy messages, in write order."""
    from gait_bringup.bagio import BagWriter

    written: dict[str, list] = {}

    class CapturingWriter(BagWriter):
        def write_ros(self, topic, msg, t_ns):
            written.setdefault('/' + topic.lstrip('/'), []).append(msg)
            super().write_ros(topic, msg, t_ns)

    monkeypatch.setattr(module, 'BagWriter', CapturingWriter)
    return written


def process_capturing(in_bag: Path, out_bag: Path, monkeypatch) -> dict[str, list]:
    """Run `process` on ``in_bag``; return topic -> the rclpy messages it handed to the bag writer."""
    import gait_bringup.process as process

    written = capture_writes(monkeypatch, process)
    _, report = process.process_bag(in_bag, out_bag)
    assert not report.truncated and not report.errors, report.summary()
    return written


def rclpy_messages(bag: Path) -> dict[str, list]:
    """topic -> what rclpy deserialises from the bag's raw CDR, in file order."""
    from rclpy.serialization import deserialize_message

    from gait_bringup.bagio import read_raw, ros_message_class

    out: dict[str, list] = {}
    for topic, msgtype, _t, raw in read_raw(bag):
        out.setdefault(topic, []).append(deserialize_message(raw, ros_message_class(msgtype)))
    return out


def assert_output_topics(counts: dict[str, int]) -> None:
    """Every output stream of the chain is there, so that every message type is exercised."""
    for topic in (names.TOPIC_TRACKS, names.TOPIC_CYCLE, names.TOPIC_KEY_FRAMES, names.TOPIC_FOOTPRINTS,
                  names.TOPIC_JOINT_STATES, names.TOPIC_MODEL_MASK, names.TOPIC_STATUS):
        assert counts.get('/' + topic, 0) > 0, f'no /{topic} in the output: {counts}'


# ---------------------------------------------------------------- the bags


def test_process_output_of_the_bundled_bag_decodes(tmp_path, monkeypatch):
    written = process_capturing(DEFAULT_BAG, tmp_path / 'out', monkeypatch)
    counts = check_bag(tmp_path / 'out', written)
    assert_output_topics(counts)
    assert counts['/' + names.TOPIC_JOINT_STATES] == counts['/' + names.TOPIC_MODEL_MASK] > 0
    # The decoded JointStates carry the documented joint names and finite positions.
    js = decode_with_mcap_ros2(tmp_path / 'out')['/' + names.TOPIC_JOINT_STATES]
    assert all(list(j.name) == list(names.JOINT_NAMES) and all(map(math.isfinite, j.position)) for j in js)


def test_make_bag_output_decodes(tmp_path, monkeypatch):
    """The synthetic walker's bag: images, masks, camera_info and the ground truth (JointState, KeyFrame, ...)."""
    import gait_bringup.bagio as bagio
    from gait_sim import make_bag

    written = capture_writes(monkeypatch, bagio)  # make_bag imports BagWriter from bagio when it runs
    make_bag.write_bag(tmp_path / 'bag', make_bag.BagSpec(n_frames=30, width=160, height=120))
    counts = check_bag(tmp_path / 'bag', written)
    for topic in (names.TOPIC_IMAGE, names.TOPIC_MASK, names.TOPIC_CAMERA_INFO, names.TOPIC_GT_JOINT_STATES,
                  names.TOPIC_GT_KEY_FRAMES):
        assert counts['/' + topic] > 0, topic


@pytest.mark.data
@pytest.mark.skipif(not (CASIA_WALK.is_file() and CASIA_BACKGROUND.is_file()),
                    reason=f'CASIA-B walk or background clip absent ({CASIA_WALK.name}, {CASIA_BACKGROUND.name} '
                           f'in {CASIA})')
def test_casia_import_and_its_process_output_decode(tmp_path, monkeypatch):
    from gait_bringup import import_footage

    imported = tmp_path / 'imported'
    code = import_footage.main([str(CASIA_WALK), '--background', str(CASIA_BACKGROUND), '-o', str(imported)])
    assert code == 0
    counts_in = check_bag(imported, rclpy_messages(imported))
    assert counts_in['/' + names.TOPIC_IMAGE] == counts_in['/' + names.TOPIC_MASK] > 50
    written = process_capturing(imported, tmp_path / 'out', monkeypatch)
    counts = check_bag(tmp_path / 'out', written)
    assert_output_topics(counts)


@pytest.mark.live
def test_record_of_the_live_chain_decodes(tmp_path):
    """The bundled bag through the three node processes over DDS, recorded (raw DDS payloads) by the live machinery."""
    from gait_bringup.live import run_live

    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    out = tmp_path / 'live'
    res = run_live(DEFAULT_BAG, out, rate=1.0, linger_s=2.0, extra_node_args=['-p', 'max_backlog_frames:=100000'])
    assert res.summary.frames_in > 0
    recorded = rclpy_messages(out)
    counts = check_bag(out, recorded, max_padding=3)
    assert counts == {t: n for t, n in res.received.items() if n}
    assert_output_topics(counts)
