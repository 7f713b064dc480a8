"""KeyframeProcessor at the message level: one GaitCycle per Tracks, and the shed (overload) path."""

from __future__ import annotations

import math

import numpy as np
from sensor_msgs.msg import Image

from gait_common.msgconv import set_stamp
from gait_keyframes.events import EventConfig
from gait_keyframes.processor import KeyframeProcessor
from gait_keyframes.support import SupportConfig
from gait_msgs.msg import Tracks

START_NS = 1_000_000_000_000
PERIOD_NS = 33_333_333
HALF = 14  # frames per half cycle of the bob


def _tracks(i: int) -> Tracks:
    m = Tracks()
    set_stamp(m.header.stamp, START_NS + i * PERIOD_NS)
    m.header.frame_id = 'camera'
    m.frame_index = i
    m.status = 'ok'
    m.has_mask = True
    m.homography = np.eye(3).ravel().tolist()
    m.has_trajectory = True
    m.trajectory_x = 100.0 + i
    m.trajectory_y = 100.0 + 5.0 * math.cos(2 * math.pi * i / (2 * HALF))
    return m


def _mask(i: int) -> Image:
    m = Image()
    set_stamp(m.header.stamp, START_NS + i * PERIOD_NS)
    m.height, m.width, m.encoding, m.step = 48, 32, 'mono8', 32
    a = np.zeros((48, 32), np.uint8)
    a[10:46, 12:20] = 255
    m.data = a.tobytes()
    return m


class Spy(KeyframeProcessor):
    """Counts the masks the (expensive) mask path receives."""

    def __init__(self) -> None:
        super().__init__()
        self.masks_used = 0
        support_add = self.support.add

        def add(index, stamp, mask):
            self.masks_used += mask is not None
            return support_add(index, stamp, mask)
        self.support.add = add


def _run(shed_every: int, n: int = 120):
    p = Spy()
    cycles = []
    for i in range(n):
        out = p.on_mask(_mask(i))
        cycles += out.cycles
        out = p.on_tracks(_tracks(i), shed=(shed_every > 0 and i % shed_every == 1))
        cycles += out.cycles
    out = p.flush()
    cycles += out.cycles
    return p, cycles


def test_every_tracks_gets_one_cycle_and_shed_frames_say_so():
    p, cycles = _run(shed_every=3)
    assert [c.frame_index for c in cycles] == list(range(120))
    shed = [c for c in cycles if c.status == 'shed']
    assert [c.frame_index for c in shed] == [i for i in range(120) if i % 3 == 1]
    # The fitter tells the shed frames apart by their detail (the soak counts them by node).
    assert all('the keyframes node was behind' in c.detail for c in shed)
    assert all(c.status == 'ok' for c in cycles if c not in shed)
    # The shed frames' masks are not used (that is where the cost is) ...
    assert p.masks_used == 120 - len(shed)


def test_shed_frames_keep_the_trajectory_events():
    """... but their trajectory points still feed the event detector: the key frames come as without load
    (+-1 frame: the double-support refinement has no mask for the shed frames)."""
    _, clean = _run(shed_every=0)
    _, loaded = _run(shed_every=3)
    kf = [[k.frame_index for k in c.key_frames] for c in (clean[-1], loaded[-1])]
    assert len(kf[0]) == len(kf[1]) >= 3
    assert all(abs(a - b) <= 1 for a, b in zip(*kf, strict=True)), kf


def test_a_shed_frame_with_a_problem_keeps_its_reason():
    p = KeyframeProcessor()
    m = _tracks(0)
    m.status, m.detail = 'bad_encoding', 'x'
    p.on_mask(_mask(0))
    (c,) = p.on_tracks(m, shed=True).cycles
    assert c.status == 'bad_encoding'


def _feed(p: KeyframeProcessor, frames) -> list:
    cycles = []
    for i in frames:
        cycles += p.on_mask(_mask(i)).cycles
        cycles += p.on_tracks(_tracks(i)).cycles
    return cycles


def test_reconfigure_restarts_event_detection_with_the_new_config():
    """After reconfigure the new thresholds decide (a prominence above the 5 px bob: no key frame), the
    recent events are forgotten, and the Tracks waiting for its mask still gets its one GaitCycle."""
    p, control = KeyframeProcessor(), KeyframeProcessor()
    for q in (p, control):
        _feed(q, range(72))
        assert q.counters.key_frames >= 2
        assert q.on_tracks(_tracks(72)).cycles == []  # waits for its mask
    footprints = p.footprint_config
    strict = EventConfig(min_prominence_px=50.0)
    p.reconfigure(events=strict)
    assert p.event_config == strict and p.footprint_config is footprints
    (c72,) = p.on_mask(_mask(72)).cycles
    assert c72.frame_index == 72 and c72.status == 'ok' and list(c72.key_frames) == []
    key_frames = p.counters.key_frames
    cycles = _feed(p, range(73, 180))
    assert [c.frame_index for c in cycles] == list(range(73, 180))
    assert p.counters.key_frames == key_frames and p.counters.frames == 180
    # The same frames without the change give key frames: the test sees the new threshold, not a quiet stream.
    control.on_mask(_mask(72))
    _feed(control, range(73, 180))
    assert control.counters.key_frames >= key_frames + 3


def test_after_reconfigure_events_carry_the_frame_indices_of_the_stream():
    p = KeyframeProcessor()
    _feed(p, range(60))
    p.reconfigure(events=EventConfig(min_prominence_px=2.0))
    cycles = _feed(p, range(60, 180))
    kfs = [k.frame_index for k in cycles[-1].key_frames]
    assert len(kfs) >= 4 and all(60 <= k < 180 for k in kfs)
    # Valleys of the bob (image y maximum) are at multiples of 2 * HALF frames.
    assert all(min(k % (2 * HALF), 2 * HALF - k % (2 * HALF)) <= 1 for k in kfs), kfs


# A walker bent forward: the head bobs once per stride (every other step), its lowest point near a
# mid-stance, while the feet spread peaks at every double support.
STEP = 16  # frames per step
KEY0 = 4  # first double support (widest feet)


def _bent_tracks(i: int) -> Tracks:
    m = _tracks(i)
    m.trajectory_y = 100.0 + 4.0 * math.cos(2 * math.pi * (i - KEY0 - STEP // 2) / (2 * STEP))
    return m


def _feet_mask(i: int) -> Image:
    spread = round(40 + 30 * math.cos(2 * math.pi * (i - KEY0) / STEP))
    a = np.zeros((100, 200), np.uint8)
    a[10:80, 95:105] = 255  # body
    a[80:100, 100 - spread // 2:100 - spread // 2 + 6] = 255  # rear foot
    a[80:100, 100 + spread // 2 - 6:100 + spread // 2] = 255  # front foot
    m = Image()
    set_stamp(m.header.stamp, START_NS + i * PERIOD_NS)
    m.height, m.width, m.encoding, m.step = 100, 200, 'mono8', 200
    m.data = a.tobytes()
    return m


def _run_bent(p: KeyframeProcessor, n: int = 150):
    key_frames, cycles = [], []
    for i in range(n):
        out = p.on_mask(_feet_mask(i))
        out.extend(p.on_tracks(_bent_tracks(i)))
        key_frames += [k.frame_index for k in out.key_frames]
        cycles += out.cycles
    out = p.flush()
    key_frames += [k.frame_index for k in out.key_frames]
    return key_frames, sorted({f for c in cycles for f in c.peak_frame_indices}), cycles


def _near(found, truth, tol=1):
    return [t for t in truth if any(abs(f - t) <= tol for f in found)]


def test_key_frames_and_peaks_come_from_the_feet_spread_where_silhouettes_exist():
    """Double support is the widest feet by definition: a head that bobs at the stride frequency does not
    move the key frames off it, nor drop every other one."""
    true_keys = list(range(KEY0, 150, STEP))
    true_mid = list(range(KEY0 + STEP // 2, 150, STEP))
    kfs, peaks, cycles = _run_bent(KeyframeProcessor())
    # The detector needs a few frames before the first event; every double support after that is found.
    expected = [t for t in true_keys if 10 <= t < 140]
    assert _near(kfs, expected) == expected, kfs
    assert all(any(abs(k - t) <= 1 for t in true_keys) for k in kfs), kfs
    assert _near(peaks, [t for t in true_mid if t >= 10 and t < 140]) == [t for t in true_mid if 10 <= t < 140]
    assert all(any(abs(p - t) <= 1 for t in true_mid) for p in peaks), peaks
    # The published half period is the key-frame spacing, one step.
    assert abs(cycles[-1].half_period_s - STEP * PERIOD_NS * 1e-9) < 0.01
    # The same walk without the feet-spread events: the trajectory alone gets the key frames wrong.
    kfs_off, _, _ = _run_bent(KeyframeProcessor(support=SupportConfig(detect_events=False)))
    assert len(_near(kfs_off, expected)) <= len(expected) // 2, kfs_off


def test_a_still_feet_region_leaves_the_events_to_the_trajectory():
    """The plain test walk's silhouette does not change: its feet spread is flat, so the trajectory decides."""
    p = KeyframeProcessor()
    cycles = _feed(p, range(120))
    kfs = [k.frame_index for k in cycles[-1].key_frames]
    assert len(kfs) >= 3
    assert all(min(k % (2 * HALF), 2 * HALF - k % (2 * HALF)) <= 1 for k in kfs), kfs
