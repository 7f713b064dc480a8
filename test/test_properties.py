"""Property tests (hypothesis): random encodings, sizes, steps, stamps, gaps, NaNs and noise never raise
anything but the documented errors, and the invariants of the conversions, the stamp sync, the stream
checks, the event and footprint detectors and the tracker/key-frame stages hold.

What the stage tests already check on hand-made cases (src/*/test) is checked here on generated ones;
the GaitEventDetector invariants under NaNs and dropped frames are in src/gait_keyframes/test/test_events.py
and are not repeated: here the stamps are irregular, the frame index restarts and jumps, and values are
extreme.
"""

from __future__ import annotations

import array
import itertools
import math
from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from sensor_msgs.msg import Image

from gait_common.errors import ImageError
from gait_common.images import MAX_SIDE_PX, SUPPORTED_ENCODINGS, image_to_array, mask_to_bool
from gait_common.msgconv import fill_image_msg, image_msg_to_array, set_stamp, stamp_to_ns
from gait_common.streamcheck import CLOCK_JUMP, DUPLICATE, OK, OUT_OF_ORDER, StampCheck, StampCheckConfig
from gait_common.sync import StampSync, SyncConfig

MS = 1_000_000
S = 1_000_000_000
IMAGE_REASONS = {'bad_encoding', 'empty_image', 'too_large', 'bad_step'}
FAST = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
SLOW = settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                        HealthCheck.data_too_large])


# -- image conversions ---------------------------------------------------------------------------------
ENCODINGS = st.one_of(st.sampled_from(sorted(SUPPORTED_ENCODINGS) + ['BGR8', 'Mono8', '16UC1', '32FC1', 'yuv422',
                                                                      'bayer_rggb8', '8UC3', 'rgb16', '']),
                      st.text(max_size=8))
BUFFERS = st.sampled_from([bytes, bytearray, lambda b: array.array('B', b), memoryview])


@st.composite
def raw_images(draw):
    """Fields of a sensor_msgs/Image: mostly consistent, often not."""
    enc = draw(ENCODINGS)
    channels = SUPPORTED_ENCODINGS.get(enc.lower(), draw(st.integers(1, 4)))
    h = draw(st.one_of(st.integers(0, 24), st.integers(-3, 0), st.sampled_from([MAX_SIDE_PX, MAX_SIDE_PX + 1, 2**31])))
    w = draw(st.one_of(st.integers(0, 24), st.integers(-3, 0), st.sampled_from([MAX_SIDE_PX, MAX_SIDE_PX + 1, 2**31])))
    pad = draw(st.integers(0, 5))
    step = draw(st.one_of(st.just(max(w, 0) * channels + pad), st.integers(-2, 200), st.just(2**40)))
    exact = max(h, 0) * max(step, 0) if max(h, 0) * max(step, 0) <= 20_000 else 0
    n = draw(st.one_of(st.just(exact), st.integers(0, 3000), st.just(exact + draw(st.integers(-3, 3)))))
    data = draw(st.binary(min_size=max(n, 0), max_size=max(n, 0))) if 0 <= n <= 20_000 else b''
    return enc, h, w, step, draw(BUFFERS)(data)


@FAST
@given(raw_images())
def test_image_to_array_returns_an_array_or_raises_image_error(img):
    enc, h, w, step, data = img
    try:
        out = image_to_array(enc, h, w, step, data)
    except ImageError as err:
        assert err.reason in IMAGE_REASONS, err
        assert err.detail
        return
    channels = SUPPORTED_ENCODINGS[enc.lower()]
    assert isinstance(out, np.ndarray) and out.dtype == np.uint8
    assert out.shape == ((h, w) if channels == 1 else (h, w, 3))
    # The pixels are the right bytes, converted to BGR.
    rows = np.frombuffer(memoryview(data), np.uint8)[: step * h].reshape(h, step)[:, : w * channels]
    px = rows.reshape(h, w, channels)
    want = {'bgr8': px, 'rgb8': px[..., ::-1], 'bgra8': px[..., :3], 'rgba8': px[..., 2::-1]}.get(
        enc.lower(), px[..., 0])
    assert np.array_equal(out, want)


@FAST
@given(raw_images())
def test_mask_to_bool_returns_a_bool_mask_or_raises_image_error(img):
    enc, h, w, step, data = img
    try:
        out = mask_to_bool(enc, h, w, step, data)
    except ImageError as err:
        assert err.reason in IMAGE_REASONS
        return
    assert enc.lower() in ('mono8', '8uc1')
    assert out.dtype == bool and out.shape == (h, w)


@FAST
@given(h=st.integers(1, 20), w=st.integers(1, 20), color=st.booleans(), seed=st.integers(0, 2**16))
def test_fill_image_msg_round_trips(h, w, color, seed):
    a = np.random.default_rng(seed).integers(0, 256, (h, w, 3) if color else (h, w), dtype=np.uint8)
    m = Image()
    fill_image_msg(m, a)
    assert (m.height, m.width, m.step) == (h, w, w * (3 if color else 1))
    assert np.array_equal(image_msg_to_array(m), a)
    # A non-contiguous view is copied, not misread.
    m2 = Image()
    fill_image_msg(m2, a[:, ::-1])
    assert np.array_equal(image_msg_to_array(m2), a[:, ::-1])


@FAST
@given(ns=st.integers(-(2**31) * S, (2**31 - 1) * S + S - 1))
def test_stamps_round_trip(ns):
    m = Image()
    set_stamp(m.header.stamp, ns)
    assert 0 <= m.header.stamp.nanosec < S
    assert stamp_to_ns(m.header.stamp) == ns


# -- stream checks -----------------------------------------------------------------------------------------
@FAST
@given(steps=st.lists(st.one_of(st.integers(-3 * S, 3 * S), st.sampled_from([0, 1, -1, 40 * MS, -40 * MS])),
                      min_size=1, max_size=60),
       jump=st.integers(1, 5 * S))
def test_stamp_check_classifies_every_stamp(steps, jump):
    c = StampCheck(StampCheckConfig(clock_jump_ns=jump))
    stamp = 10**18
    last = None
    jumps = 0
    accepted_run: list[int] = []
    for d in steps:
        stamp += d
        verdict = c.check(stamp)
        if last is None or stamp > last:
            assert verdict == OK
        elif stamp == last:
            assert verdict == DUPLICATE
        elif last - stamp > jump:
            assert verdict == CLOCK_JUMP
        else:
            assert verdict == OUT_OF_ORDER
        if verdict in (OK, CLOCK_JUMP):
            last = stamp
            if verdict == CLOCK_JUMP:
                jumps += 1
                accepted_run = []
            accepted_run.append(stamp)
        assert c.last_ns == last
        # Between clock jumps the accepted stamps strictly increase.
        assert all(a < b for a, b in itertools.pairwise(accepted_run))
    assert c.resets == jumps


@FAST
@given(n=st.integers(2, 120), period=st.integers(1 * MS, 100 * MS), drop=st.floats(0.0, 0.6),
       jitter=st.floats(0.0, 0.2), seed=st.integers(0, 2**16))
def test_frame_clock_numbers_increase_and_keep_gaps(n, period, drop, jitter, seed):
    from gait_common import streamcheck

    if not hasattr(streamcheck, 'FrameClock'):
        pytest.skip('gait_common.streamcheck has no FrameClock')
    rng = np.random.default_rng(seed)
    kept = [k for k in range(n) if k == 0 or rng.uniform() >= drop]
    stamps = [round(k * period + rng.uniform(-jitter, jitter) * period) for k in kept]
    assume(all(a < b for a, b in itertools.pairwise(stamps)))
    clock = streamcheck.FrameClock()
    idx = [clock.index(10**18 + s) for s in stamps]
    assert idx[0] == 0
    assert all(b > a for a, b in itertools.pairwise(idx))
    if drop == 0.0 and jitter == 0.0:
        assert idx == list(range(len(kept)))


# -- stamp sync ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Event:
    kind: str  # 'primary' or 'mask'
    stamp: int
    seq: int  # index of the frame


@st.composite
def interleavings(draw, *, ordered_masks: bool = True):
    """Frames with increasing stamps; each mask, if any, arrives up to 3 frames before or after its image."""
    n = draw(st.integers(1, 40))
    gaps = draw(st.lists(st.integers(1, 120 * MS), min_size=n, max_size=n))
    stamps = list(itertools.accumulate(gaps))
    has_mask = draw(st.lists(st.booleans(), min_size=n, max_size=n))
    offsets = draw(st.lists(st.integers(-35, 35), min_size=n, max_size=n))
    keyed = [(10 * i, 0, Event('primary', stamps[i], i)) for i in range(n)]
    mask_pos = [10 * i + offsets[i] for i in range(n) if has_mask[i]]
    mask_frames = [i for i in range(n) if has_mask[i]]
    if ordered_masks:
        mask_pos.sort()  # masks come in stamp order, each with its own delay
    keyed += [(p, 1, Event('mask', stamps[i], i)) for p, i in zip(mask_pos, mask_frames, strict=True)]
    if not ordered_masks and draw(st.booleans()):
        # Duplicate primaries (a repeated image) and repeated masks.
        extra = draw(st.lists(st.integers(0, n - 1), max_size=4))
        keyed += [(10 * i + 5, 0, Event('primary', stamps[i], i)) for i in extra]
        keyed += [(10 * i + 6, 1, Event('mask', stamps[i], i)) for i in extra if has_mask[i]]
    keyed.sort(key=lambda t: (t[0], t[1]))
    return [e for _, _, e in keyed], has_mask


def _drive(sync: StampSync, events):
    released = []  # (event number at release, stamp, item, mask)
    mask_seen_at: dict[int, int] = {}
    for k, e in enumerate(events):
        if e.kind == 'primary':
            out = sync.add_primary(e.stamp, ('img', e.seq, k))
        else:
            mask_seen_at.setdefault(e.stamp, k)
            out = sync.add_mask(e.stamp, ('mask', e.stamp))
        released += [(k, *r) for r in out]
        assert sync.pending <= sync.config.max_pending
        assert len(sync._masks) <= sync.config.max_masks
    released += [(len(events), *r) for r in sync.flush()]
    assert sync.pending == 0
    return released, mask_seen_at


@FAST
@given(data=interleavings(), window=st.sampled_from([0, 40 * MS, 100 * MS, S]), max_pending=st.integers(1, 12))
def test_sync_releases_every_image_once_in_order_matched_iff_its_mask_came_in_time(data, window, max_pending):
    events, _ = data
    sync = StampSync(SyncConfig(window_ns=window, max_pending=max_pending, max_masks=1000))
    released, mask_seen_at = _drive(sync, events)
    primaries = [e for e in events if e.kind == 'primary']
    assert [r[2][1] for r in released] == [p.seq for p in primaries], 'each image once, in arrival order'
    for when, stamp, _item, mask in released:
        assert mask is None or mask == ('mask', stamp)
        arrived = mask_seen_at.get(stamp)
        # Matched iff its mask had arrived when it was released (masks come in order, so a newer mask
        # never overtakes a pending frame's own).
        assert (mask is not None) == (arrived is not None and arrived <= when), (stamp, when, arrived)


@FAST
@given(data=interleavings(ordered_masks=False), window=st.sampled_from([0, 40 * MS, 100 * MS]),
       max_pending=st.integers(1, 12), max_masks=st.integers(1, 8))
def test_sync_survives_unordered_repeated_and_overflowing_input(data, window, max_pending, max_masks):
    events, _ = data
    sync = StampSync(SyncConfig(window_ns=window, max_pending=max_pending, max_masks=max_masks))
    released, _ = _drive(sync, events)
    arrivals = [k for k, e in enumerate(events) if e.kind == 'primary']
    assert [r[2][2] for r in released] == arrivals, 'each image once, in arrival order'
    for _, stamp, _, mask in released:
        assert mask is None or mask == ('mask', stamp)


# -- event detector ----------------------------------------------------------------------------------------
@st.composite
def trajectories(draw):
    n = draw(st.integers(1, 160))
    half = draw(st.floats(8.0, 25.0))
    amp = draw(st.floats(0.0, 10.0))
    noise = draw(st.floats(0.0, 3.0))
    seed = draw(st.integers(0, 2**16))
    rng = np.random.default_rng(seed)
    f = np.arange(n)
    y = 100.0 + amp * np.cos(2 * np.pi * f / half) + noise * rng.standard_normal(n)
    specials = draw(st.lists(st.tuples(st.integers(0, max(n - 1, 0)),
                                       st.sampled_from([math.nan, math.inf, -math.inf, 1e12, -1e12, 0.0])),
                             max_size=6))
    for i, v in specials:
        y[i] = v
    # Frame indices: mostly +1, sometimes a gap (possibly > max_gap_frames) or a step back (a restart).
    steps = draw(st.lists(st.sampled_from([1] * 12 + [2, 3, 11, 40, 0, -5]), min_size=n, max_size=n))
    idx = list(itertools.accumulate(steps, initial=1000))[1:]
    # Stamps: irregular, sometimes repeated or going back.
    dts = draw(st.lists(st.sampled_from([40 * MS] * 8 + [33 * MS, 80 * MS, 0, -40 * MS, 5 * S]), min_size=n,
                        max_size=n))
    stamps = list(itertools.accumulate(dts, initial=10**18))[1:]
    return list(zip(idx, stamps, y.tolist(), strict=True))


@FAST
@given(trajectories())
def test_event_detector_on_irregular_streams(samples):
    from gait_keyframes.events import KEY_FRAME, PEAK, GaitEventDetector

    det = GaitEventDetector()
    lag = det.lag_frames
    seg_start = None
    prev = None
    seen: set[tuple[str, int]] = set()
    last_of_kind: dict[str, int] = {}
    for f, stamp, y in samples:
        restart = prev is None or f <= prev or f - prev > det.config.max_gap_frames
        if restart:
            seg_start, seen, last_of_kind = f, set(), {}
        events = det.step(f, stamp, y)
        if restart and prev is not None:
            assert events == [], 'a restart returns nothing'
        for ev in events:
            assert ev.kind in (KEY_FRAME, PEAK)
            assert ev.confirmed_frame_index == f
            assert seg_start <= ev.frame_index <= f
            gap = f - prev
            assert f - ev.frame_index <= lag + gap - 1, (ev, f, prev)
            assert math.isfinite(ev.value)
            assert (ev.kind, ev.frame_index) not in seen, 'each event once'
            seen.add((ev.kind, ev.frame_index))
            if ev.kind in last_of_kind:
                assert ev.frame_index - last_of_kind[ev.kind] >= det.config.min_separation_frames
            last_of_kind[ev.kind] = ev.frame_index
        hp = det.half_period_s()
        assert hp is None or (math.isfinite(hp) and hp > 0)
        cad = det.cadence_steps_per_min()
        assert cad is None or (math.isfinite(cad) and cad > 0)
        prev = f
    if hasattr(det, 'flush'):
        late = det.flush()
        for ev in late:
            assert (ev.kind, ev.frame_index) not in seen, 'flush returns only events not returned before'
            assert ev.frame_index <= prev
        assert det.flush() == []


def _clean_bob(half, amp, phase, n):
    from gait_keyframes.events import GaitEventDetector

    det = GaitEventDetector()
    events = []
    for f in range(n):
        events += det.step(f, f * 40 * MS, 100.0 + amp * math.cos(2 * math.pi * (f / half - phase)))
    return det, events


CLEAN_BOBS = dict(half=st.floats(9.0, 25.0), amp=st.floats(3.0, 20.0), phase=st.floats(0.0, 1.0),
                  n=st.integers(60, 200))


@FAST
@given(**CLEAN_BOBS)
def test_event_detector_finds_extrema_where_they_are(half, amp, phase, n):
    """A clean periodic bob: each key frame (max image y) and peak is at the true extremum, +-1 frame."""
    from gait_keyframes.events import KEY_FRAME

    det, events = _clean_bob(half, amp, phase, n)
    for e in events:
        # Key frames at the maxima of y (t = (k + phase) * half), peaks half-way between.
        t = e.frame_index / half - phase
        frac = (t - round(t)) if e.kind == KEY_FRAME else (t - 0.5 - round(t - 0.5))
        assert abs(frac * half) <= 1.01, (e, half, phase)
        assert e.confirmed_frame_index - e.frame_index <= det.lag_frames


@FAST
@given(**CLEAN_BOBS)
def test_event_detector_alternates_on_a_clean_bob(half, amp, phase, n):
    """... and key frames and peaks alternate, none missing away from the ends."""
    det, events = _clean_bob(half, amp, phase, n)
    kinds = [e.kind for e in events]
    assert all(a != b for a, b in itertools.pairwise(kinds)), [(e.kind, e.frame_index) for e in events]
    expected = sum(1 for k in range(-2, int(n / half) + 3) for off in (0.0, 0.5)
                   if 4 <= (k + phase + off) * half <= n - 1 - det.lag_frames - 1)
    assert len(events) >= expected


# -- footprint detector ------------------------------------------------------------------------------------
@st.composite
def masks(draw, h, w):
    kind = draw(st.sampled_from(['empty', 'full', 'noise', 'blobs', 'pixel', 'person']))
    rng = np.random.default_rng(draw(st.integers(0, 2**16)))
    m = np.zeros((h, w), bool)
    if kind == 'full':
        m[:] = True
    elif kind == 'noise':
        m = rng.uniform(size=(h, w)) < draw(st.floats(0.0, 1.0))
    elif kind == 'pixel':
        m[rng.integers(h), rng.integers(w)] = True
    elif kind in ('blobs', 'person'):
        for _ in range(1 if kind == 'person' else draw(st.integers(1, 4))):
            y0, x0 = int(rng.integers(h)), int(rng.integers(w))
            m[y0:y0 + int(rng.integers(1, h + 1)), x0:x0 + int(rng.integers(1, w + 1))] = True
    return m


HOMOGRAPHIES = st.sampled_from([
    None, np.eye(3), np.array([[1.0, 0, 3.5], [0, 1, -2], [0, 0, 1]]), np.array([[1.02, 0.01, 1], [0, 0.98, 0],
                                                                                [1e-4, 0, 1]])])


@SLOW
@given(data=st.data(), h=st.integers(1, 40), w=st.integers(1, 40), n=st.integers(1, 40))
def test_footprint_detector_on_random_masks_and_peaks(data, h, w, n):
    from gait_keyframes.events import PEAK, GaitEvent
    from gait_keyframes.footprints import FootprintDetector

    det = FootprintDetector()
    frame = 0
    added: set[int] = set()
    got = []
    for _ in range(n):
        frame += data.draw(st.sampled_from([1, 1, 1, 2, 5, 0, -3]))
        mask = data.draw(st.one_of(st.none(), masks(h, w)))
        got += det.step(frame, frame * 40 * MS, mask, data.draw(HOMOGRAPHIES))
        if data.draw(st.booleans()):
            p = frame + data.draw(st.integers(-12, 4))
            added.add(p)
            got += det.add_peak(GaitEvent(PEAK, p, p * 40 * MS, 50.0, frame))
    peaks = [fp.peak_frame_index for fp in got]
    assert set(peaks) <= added
    for fp in got:
        assert fp.first_frame_index <= fp.last_frame_index
        assert fp.n_points > 0
        assert np.all(np.isfinite(fp.image_point)) and np.all(np.isfinite(fp.stabilised_point))
        assert -1 <= fp.image_point[0] <= w + 1 and -1 <= fp.image_point[1] <= h + 1


@FAST
@given(data=st.data(), h=st.integers(1, 50), w=st.integers(1, 50), frac=st.floats(0.01, 1.0))
def test_foot_boundary_points_are_boundary_pixels_of_the_feet(data, h, w, frac):
    from gait_keyframes.footprints import foot_boundary

    m = data.draw(masks(h, w))
    pts = foot_boundary(m, foot_region_fraction=frac)
    if not m.any():
        assert pts.shape == (0, 2)
        return
    rows = np.nonzero(m.any(axis=1))[0]
    top, bottom = int(rows[0]), int(rows[-1])
    r0 = max(top, math.floor(bottom + 1 - frac * (bottom - top + 1)))
    pad = np.pad(m, 1)
    assert len(pts) == len({(x, y) for x, y in pts.tolist()})
    for x, y in pts.astype(int):
        assert m[y, x] and r0 <= y <= bottom, (x, y, r0, bottom)
        # An inner boundary pixel: a 4-neighbour is outside the person.
        assert not (pad[y, x + 1] and pad[y + 2, x + 1] and pad[y + 1, x] and pad[y + 1, x + 2]), (x, y)


def test_footprint_detector_with_a_nan_homography():
    """A Tracks message is untrusted too: a NaN homography gives no footprint, not an exception."""
    from gait_keyframes.events import PEAK, GaitEvent
    from gait_keyframes.footprints import FootprintDetector

    det = FootprintDetector()
    m = np.zeros((40, 30), bool)
    m[5:35, 10:20] = True
    H = np.full((3, 3), np.nan)
    out = []
    for f in range(12):
        out += det.step(f, f * 40 * MS, m, H)
    out += det.add_peak(GaitEvent(PEAK, 5, 5 * 40 * MS, 10.0, 11))
    for fp in out:
        assert np.all(np.isfinite(fp.image_point))


# -- stages with random faults -------------------------------------------------------------------------
def _image(stamp: int, kind: str, h: int, w: int, seed: int) -> Image:
    m = Image()
    set_stamp(m.header.stamp, stamp)
    m.header.frame_id = 'camera'
    rng = np.random.default_rng(seed)
    if kind in ('bgr8', 'rgb8'):
        fill_image_msg(m, rng.integers(0, 256, (h, w, 3), dtype=np.uint8), encoding=kind)
    elif kind == 'mono8':
        fill_image_msg(m, rng.integers(0, 256, (h, w), dtype=np.uint8))
    elif kind == 'bgra8':
        m.height, m.width, m.encoding, m.step = h, w, 'bgra8', 4 * w
        m.data = rng.integers(0, 256, 4 * h * w, dtype=np.uint8).tobytes()
    elif kind == '16UC1':
        m.height, m.width, m.encoding, m.step = h, w, '16UC1', 2 * w
        m.data = bytes(2 * h * w)
    elif kind == 'empty':
        m.encoding = 'bgr8'
    elif kind == 'bad_step':
        m.height, m.width, m.encoding, m.step = h, w, 'bgr8', w
        m.data = bytes(w * h)
    return m


def _mask(stamp: int, kind: str, h: int, w: int, seed: int) -> Image:
    m = Image()
    set_stamp(m.header.stamp, stamp)
    a = np.zeros((h, w) if kind != 'small' else (max(h // 2, 1), max(w // 2, 1)), np.uint8)
    if kind in ('person', 'small'):
        rng = np.random.default_rng(seed)
        y0, x0 = int(rng.integers(0, max(a.shape[0] // 2, 1))), int(rng.integers(0, max(a.shape[1] // 2, 1)))
        a[y0:y0 + a.shape[0] // 2 + 1, x0:x0 + a.shape[1] // 3 + 1] = 255
    if kind == 'bgr8':
        fill_image_msg(m, np.zeros((h, w, 3), np.uint8))
    else:
        fill_image_msg(m, a)
    return m


@st.composite
def faulty_streams(draw):
    n = draw(st.integers(1, 30))
    h, w = draw(st.sampled_from([(24, 32), (30, 40)]))
    ops = []
    stamp = 10**18
    for i in range(n):
        stamp += draw(st.sampled_from([40 * MS] * 10 + [0, -20 * MS, -3 * S, 120 * MS]))
        size = draw(st.sampled_from([(h, w)] * 6 + [(h * 2, w), (8, 8)]))
        img = _image(stamp, draw(st.sampled_from(['bgr8'] * 6 + ['rgb8', 'mono8', 'bgra8', '16UC1', 'empty',
                                                                   'bad_step'])), *size, seed=i)
        mask_kind = draw(st.sampled_from(['person'] * 6 + ['none', 'empty', 'small', 'bgr8']))
        msk = None if mask_kind == 'none' else _mask(stamp, mask_kind, *size, seed=i)
        before = draw(st.booleans())
        if msk is not None and before:
            ops.append(('mask', msk))
        ops.append(('image', img))
        if msk is not None and not before:
            ops.append(('mask', msk))
    return ops


@SLOW
@given(faulty_streams())
def test_tracker_stage_gives_one_tracks_per_image_under_random_faults(ops):
    from gait_tracker.processor import TrackerProcessor

    p = TrackerProcessor()
    out = []
    images = []
    for kind, msg in ops:
        if kind == 'image':
            images.append(msg)
            out += p.on_image(msg)
        else:
            out += p.on_mask(msg)
    out += p.flush()
    assert [t.frame_index for t in out] == list(range(len(images)))
    assert [stamp_to_ns(t.header.stamp) for t in out] == [stamp_to_ns(m.header.stamp) for m in images]
    for t in out:
        assert t.status == 'ok' or t.detail, t.status
        assert len(t.ids) == len(t.x) == len(t.y) == len(t.ages) == len(t.is_static) == len(t.is_head)
        assert len(t.homography) == 9
        if t.has_trajectory:
            assert math.isfinite(t.trajectory_x) and math.isfinite(t.trajectory_y)
    assert p.sync.pending == 0


@st.composite
def tracks_streams(draw):
    from gait_msgs.msg import Tracks

    n = draw(st.integers(1, 80))
    half = draw(st.floats(8.0, 20.0))
    stamp = 10**18
    out = []
    for i in range(n):
        stamp += draw(st.sampled_from([40 * MS] * 12 + [0, -20 * MS, -5 * S, 200 * MS]))
        t = Tracks()
        set_stamp(t.header.stamp, stamp)
        t.header.frame_id = 'camera'
        t.frame_index = i
        t.status = draw(st.sampled_from(['ok'] * 8 + ['no_mask', 'bad_encoding', 'duplicate_stamp', 'out_of_order']))
        t.has_trajectory = draw(st.sampled_from([True] * 6 + [False]))
        y = 100.0 + 5.0 * math.cos(2 * math.pi * i / half) + draw(st.floats(-1.0, 1.0))
        t.trajectory_y = y if t.has_trajectory else math.nan
        t.trajectory_x = float(i) if t.has_trajectory else math.nan
        t.homography = draw(st.sampled_from([np.eye(3).ravel().tolist(), [0.0] * 9,
                                             [1.0, 0, 2, 0, 1, 0, 0, 0, 1]]))
        t.image_width, t.image_height = 32, 24
        mask = None
        if draw(st.booleans()):
            mask = _mask(stamp, draw(st.sampled_from(['person', 'empty', 'small'])), 24, 32, seed=i)
        out.append((t, mask))
    return out


@SLOW
@given(tracks_streams())
def test_keyframe_stage_gives_one_gait_cycle_per_tracks(stream):
    from gait_keyframes.processor import KeyframeProcessor

    p = KeyframeProcessor()
    cycles, key_frames = [], []
    for tracks, mask in stream:
        if mask is not None:
            o = p.on_mask(mask)
            cycles += o.cycles
            key_frames += o.key_frames
        o = p.on_tracks(tracks)
        cycles += o.cycles
        key_frames += o.key_frames
    o = p.flush()
    cycles += o.cycles
    key_frames += o.key_frames
    assert [c.frame_index for c in cycles] == [t.frame_index for t, _ in stream]
    assert [stamp_to_ns(c.header.stamp) for c in cycles] == [stamp_to_ns(t.header.stamp) for t, _ in stream]
    for c in cycles:
        assert len(c.key_frames) <= 8 and len(c.footprints) <= 8
        assert math.isnan(c.half_period_s) or c.half_period_s > 0
    stamps = [stamp_to_ns(k.header.stamp) for k in key_frames]
    frames = {t.frame_index for t, _ in stream}
    assert all(k.frame_index in frames for k in key_frames)
    assert all(k.confirmed_frame_index >= k.frame_index for k in key_frames)
    # No key frame is announced twice between two resets (a clock jump restarts the events).
    assert p.counters.resets > 0 or len(stamps) == len(set(stamps))
