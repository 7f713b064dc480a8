"""Tracker stage at message level: one Tracks per image whatever the input, with the reason when skipped."""

import numpy as np
import pytest
from sensor_msgs.msg import Image

from gait_common.msgconv import fill_image_msg, set_stamp
from gait_tracker.processor import TrackerProcessor
from gait_tracker.tracking import TrackerConfig

MS = 1_000_000
T0 = 1_700_000_000 * 1_000_000_000


def image(i, *, h=120, w=160, enc='bgr8', stamp=None, seed=0):
    rng = np.random.default_rng(seed + i)
    m = Image()
    set_stamp(m.header.stamp, stamp if stamp is not None else T0 + i * 40 * MS)
    m.header.frame_id = 'camera'
    if enc in ('bgr8', 'rgb8'):
        fill_image_msg(m, rng.integers(0, 255, (h, w, 3), dtype=np.uint8), encoding=enc)
    elif enc == 'mono8':
        fill_image_msg(m, rng.integers(0, 255, (h, w), dtype=np.uint8))
    elif enc in ('bgra8', 'rgba8'):
        m.height, m.width, m.encoding, m.step = h, w, enc, 4 * w
        m.data = rng.integers(0, 255, h * w * 4, dtype=np.uint8).tobytes()
    else:
        m.height, m.width, m.encoding, m.step = h, w, enc, 2 * w
        m.data = bytes(2 * w * h)
    return m


def mask(i, *, h=120, w=160, stamp=None):
    m = Image()
    set_stamp(m.header.stamp, stamp if stamp is not None else T0 + i * 40 * MS)
    a = np.zeros((h, w), np.uint8)
    a[20:100, 60:90] = 255
    fill_image_msg(m, a)
    return m


def run(proc, pairs):
    out = []
    for img, msk in pairs:
        out += proc.on_image(img)
        if msk is not None:
            out += proc.on_mask(msk)
    return out + proc.flush()


@pytest.mark.parametrize('enc', ['bgr8', 'rgb8', 'mono8', 'bgra8', 'rgba8'])
def test_supported_encodings_are_tracked(enc):
    out = run(TrackerProcessor(), [(image(i, enc=enc), mask(i)) for i in range(5)])
    assert [t.status for t in out] == ['ok'] * 5
    assert all(t.has_mask for t in out)
    assert out[-1].image_width == 160 and out[-1].image_height == 120


@pytest.mark.parametrize('enc', ['16UC1', '32FC1', 'weird'])
def test_unsupported_encodings_are_reported(enc):
    out = run(TrackerProcessor(), [(image(0), mask(0)), (image(1, enc=enc), mask(1)), (image(2), mask(2))])
    assert [t.status for t in out] == ['ok', 'bad_encoding', 'ok']
    assert enc in out[1].detail


def test_stamps_are_those_of_the_images_and_frames_are_counted():
    imgs = [image(i) for i in range(4)]
    out = run(TrackerProcessor(), [(im, mask(i)) for i, im in enumerate(imgs)])
    assert [t.header.stamp for t in out] == [im.header.stamp for im in imgs]
    assert [t.frame_index for t in out] == [0, 1, 2, 3]


def test_missing_mask_gives_no_mask_and_tracking_goes_on():
    out = run(TrackerProcessor(), [(image(0), mask(0)), (image(1), None), (image(2), mask(2))])
    assert [t.status for t in out] == ['ok', 'no_mask', 'ok']
    assert not out[1].has_mask


def test_mask_before_image_is_matched():
    p = TrackerProcessor()
    out = p.on_mask(mask(0)) + p.on_image(image(0))
    assert [t.status for t in out] == ['ok']


def test_mask_size_mismatch():
    out = run(TrackerProcessor(), [(image(0), mask(0, h=60, w=80))])
    assert out[0].status == 'size_mismatch'
    assert '80x60' in out[0].detail


def test_empty_and_bad_step_images():
    bad = image(1)
    bad.step = 10
    empty = image(2)
    empty.height = empty.width = empty.step = 0
    empty.data = b''
    out = run(TrackerProcessor(), [(image(0), mask(0)), (bad, mask(1)), (empty, mask(2)), (image(3), mask(3))])
    assert [t.status for t in out] == ['ok', 'bad_step', 'empty_image', 'ok']


def test_duplicate_and_out_of_order_stamps():
    pairs = [(image(0), mask(0)), (image(1), mask(1)), (image(1, seed=5), None),
             (image(0, stamp=T0 + 20 * MS), None), (image(2), mask(2))]
    out = run(TrackerProcessor(), pairs)
    assert [t.status for t in out] == ['ok', 'ok', 'duplicate_stamp', 'out_of_order', 'ok']


def test_clock_jump_resets_and_continues():
    p = TrackerProcessor()
    out = run(p, [(image(i), mask(i)) for i in range(3)])
    back = T0 - 60 * 1_000_000_000
    out += run(p, [(image(i, stamp=back + i * 40 * MS), mask(i, stamp=back + i * 40 * MS)) for i in range(3)])
    assert [t.status for t in out] == ['ok'] * 6
    assert p.counters.resets == 1
    assert 'clock jumped back' in p.last_reset_reason


def test_every_image_has_exactly_one_output_under_random_faults():
    rng = np.random.default_rng(3)
    p = TrackerProcessor()
    n = 60
    out = []
    for i in range(n):
        enc = rng.choice(['bgr8', 'mono8', '16UC1'], p=[0.7, 0.2, 0.1])
        out += p.on_image(image(i, enc=str(enc)))
        if rng.random() < 0.8:
            out += p.on_mask(mask(i))
    out += p.flush()
    assert [t.frame_index for t in out] == list(range(n))


def test_reconfigure_restarts_the_tracks_with_the_new_config_and_keeps_waiting_images():
    p = TrackerProcessor()
    before = run(p, [(image(i), mask(i)) for i in range(3)])
    assert max(before[-1].ages) == 2 and len(before[-1].ids) > 8
    assert p.on_image(image(3)) == [] and p.pending == 1  # waits for its mask
    new = TrackerConfig(max_corners_per_tile=2, max_background_corners=0)
    p.reconfigure(new)
    assert p.config == new
    out = p.on_mask(mask(3))
    out += run(p, [(image(4), mask(4)), (image(4, seed=9), mask(4))])
    # The waiting image is tracked by the new tracker: new tracks (age 0), at most 2 x 2 tiles x 2 corners.
    assert [t.frame_index for t in out] == [3, 4, 5]
    assert out[0].status == 'ok' and max(out[0].ages) == 0 and 0 < len(out[0].ids) <= 8
    assert max(out[1].ages) == 1 and len(out[1].ids) <= 8
    # The stamp check carries on: the same stamp again is still a duplicate.
    assert out[2].status == 'duplicate_stamp'
    assert p.counters.images == 6 and p.counters.resets == 0
