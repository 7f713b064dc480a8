"""Bad input through the whole pipeline: every input image ends in exactly one FrameStatus, in order.

Corrupted streams are made from the bundled bag (bags/default) by replacing, dropping, reordering or
repeating its messages, and fed message by message to ``gait_bringup.pipeline.Pipeline`` (the same
stage objects as the live nodes). Every test checks the accounting (one status per input image, in
input order, with the image's stamp; one JointState per fitted frame) and that the good frames around
a bad one are still fitted.

Most streams run with a light fitter configuration (no factor/width/time search, about 1 s per run):
what a frame's outcome is does not depend on the searches. One kitchen-sink stream runs with the
project's configuration (config/gait.yaml) as well.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

import cv2
import numpy as np
import pytest
from conftest import stamp_ns
from sensor_msgs.msg import Image

from gait_bringup.pipeline import Pipeline, load_params
from gait_common import names
from gait_common.msgconv import fill_image_msg, image_msg_to_array, mask_msg_to_bool, set_stamp
from gait_msgs.msg import FrameStatus

#: Fitter parameters that skip the searches (outcomes and accounting do not depend on them).
FAST_FITTER = {'tune_factors': False, 'tune_width': False, 'key_frame_time_range_s': 0.0}
#: Key frames found must be this close (frames) to the ground truth.
KEY_FRAME_TOLERANCE = 2
SKIP_REASONS = {'no_mask', 'no_person', 'no_gait_cycle', 'bad_encoding', 'empty_image', 'too_large', 'bad_step',
                'size_mismatch', 'duplicate_stamp', 'out_of_order', 'clock_jump', 'shed', 'bad_mask'}


# -- building streams ------------------------------------------------------------------------------
@dataclass
class Frame:
    """One frame of the bag, as fresh message copies (the session's bag_inputs are never mutated)."""

    index: int
    info: object
    image: Image
    mask: Image

    @property
    def stamp(self) -> int:
        return stamp_ns(self.image)


@pytest.fixture(scope='module')
def bag(bag_inputs):
    return bag_inputs


def frames_of(bag) -> list[Frame]:
    imgs, masks, infos = bag[names.TOPIC_IMAGE], bag[names.TOPIC_MASK], bag[names.TOPIC_CAMERA_INFO]
    assert len(imgs) == len(masks) == len(infos)
    return [Frame(i, copy.deepcopy(infos[i]), copy.deepcopy(imgs[i]), copy.deepcopy(masks[i]))
            for i in range(len(imgs))]


def events_of(frames: list[Frame]) -> list[tuple[str, object]]:
    """The bag's own order: camera_info, image, mask for each frame."""
    out: list[tuple[str, object]] = []
    for f in frames:
        out += [('camera_info', f.info), ('image', f.image), ('mask', f.mask)]
    return out


def image_like(header, array: np.ndarray, encoding: str | None = None) -> Image:
    m = Image()
    m.header = copy.deepcopy(header)
    fill_image_msg(m, array, encoding=encoding)
    return m


def raw_image(header, encoding: str, height: int, width: int, step: int, data: bytes) -> Image:
    m = Image()
    m.header = copy.deepcopy(header)
    m.encoding, m.height, m.width, m.step, m.data = encoding, height, width, step, data
    return m


def mask_array(msg) -> np.ndarray:
    return mask_msg_to_bool(msg).astype(np.uint8) * 255


@dataclass
class Run:
    images: list[Image]
    outputs: dict[str, list] = field(default_factory=dict)
    pipeline: Pipeline | None = None

    @property
    def statuses(self) -> list[FrameStatus]:
        return self.outputs.get(names.TOPIC_STATUS, [])

    def topic(self, name: str) -> list:
        return self.outputs.get(name, [])

    def status_at(self, i: int) -> FrameStatus:
        return self.statuses[i]

    def key_frames_by_stamp(self, t0: int, period: int) -> list[int]:
        """Key frames as indices of the *original* bag frames (from their stamps)."""
        return [round((stamp_ns(k) - t0) / period) for k in self.topic(names.TOPIC_KEY_FRAMES)]


def run(events, *, fast: bool = True, params: dict | None = None) -> Run:
    p = load_params() if params is None else params
    if fast:
        p.setdefault('gait_fitter', {}).update(FAST_FITTER)
    pipe = Pipeline(p)
    result = Run(images=[m for kind, m in events if kind == 'image'], pipeline=pipe)
    outs: list[tuple[str, object]] = []
    for kind, msg in events:
        outs += getattr(pipe, f'on_{kind}')(msg)
    outs += pipe.finish()
    for topic, msg in outs:
        result.outputs.setdefault(topic, []).append(msg)
    return result


def assert_accounted(r: Run) -> None:
    """Exactly one status per input image, in input order, with its stamp; one JointState per fitted one."""
    st = r.statuses
    assert len(st) == len(r.images), f'{len(r.images)} images in, {len(st)} statuses out'
    assert [s.frame_index for s in st] == list(range(len(r.images)))
    assert [stamp_ns(s) for s in st] == [stamp_ns(im) for im in r.images]
    for s in st:
        if s.outcome == FrameStatus.OUTCOME_FITTED:
            assert s.reason == FrameStatus.REASON_NONE, (s.frame_index, s.reason)
        else:
            assert s.outcome == FrameStatus.OUTCOME_SKIPPED
            assert s.reason in SKIP_REASONS, (s.frame_index, s.reason, s.detail)
            assert s.detail, (s.frame_index, s.reason)
    fitted = [stamp_ns(s) for s in st if s.outcome == FrameStatus.OUTCOME_FITTED]
    js = r.topic(names.TOPIC_JOINT_STATES)
    assert [stamp_ns(j) for j in js] == fitted
    for j in js:
        assert len(j.position) == len(names.JOINT_NAMES) and all(math.isfinite(v) for v in j.position)


def outcomes(r: Run) -> list[tuple[int, str]]:
    return [(s.outcome, s.reason) for s in r.statuses]


def fitted(r: Run, i: int) -> bool:
    return r.status_at(i).outcome == FrameStatus.OUTCOME_FITTED


@pytest.fixture(scope='module')
def clean(bag) -> Run:
    return run(events_of(frames_of(bag)))


@pytest.fixture(scope='module')
def timing(bag):
    """(first stamp, frame period, ground-truth key frames, frames in the bag)."""
    imgs = bag[names.TOPIC_IMAGE]
    t0 = stamp_ns(imgs[0])
    return t0, stamp_ns(imgs[1]) - t0, [k.frame_index for k in bag[names.TOPIC_GT_KEY_FRAMES]], len(imgs)


def test_clean_stream_is_fitted_and_accounted(clean):
    assert_accounted(clean)
    assert all(s.outcome == FrameStatus.OUTCOME_FITTED for s in clean.statuses)


# -- encodings ---------------------------------------------------------------------------------------
def _encode(msg: Image, encoding: str) -> Image:
    bgr = image_msg_to_array(msg)
    if encoding == 'bgr8':
        return msg
    if encoding == 'rgb8':
        return image_like(msg.header, bgr[..., ::-1], 'rgb8')
    if encoding == 'mono8':
        return image_like(msg.header, cv2.cvtColor(np.ascontiguousarray(bgr), cv2.COLOR_BGR2GRAY))
    alpha = np.full(bgr.shape[:2] + (1,), 200, np.uint8)
    a = np.concatenate([bgr, alpha], axis=2) if encoding == 'bgra8' else np.concatenate([bgr[..., ::-1], alpha], axis=2)
    return raw_image(msg.header, encoding, a.shape[0], a.shape[1], 4 * a.shape[1], a.tobytes())


@pytest.mark.parametrize('encodings', [('rgb8',), ('mono8',), ('bgra8',), ('rgba8',),
                                       ('bgr8', 'rgb8', 'mono8', 'bgra8', 'rgba8')],
                         ids=['rgb8', 'mono8', 'bgra8', 'rgba8', 'mixed'])
def test_supported_encodings_give_the_outputs_of_bgr8(bag, clean, encodings):
    frames = frames_of(bag)
    for f in frames:
        f.image = _encode(f.image, encodings[f.index % len(encodings)])
    r = run(events_of(frames))
    assert_accounted(r)
    assert outcomes(r) == outcomes(clean)
    a = np.array([j.position for j in r.topic(names.TOPIC_JOINT_STATES)])
    b = np.array([j.position for j in clean.topic(names.TOPIC_JOINT_STATES)])
    assert np.allclose(a, b, atol=1e-9)
    assert [k.frame_index for k in r.topic(names.TOPIC_KEY_FRAMES)] == \
        [k.frame_index for k in clean.topic(names.TOPIC_KEY_FRAMES)]


# -- broken images and masks: one stream, one case every third frame ------------------------------
def _big_pair(f: Frame) -> tuple[Image, Image]:
    rng = np.random.default_rng(f.index)
    big = rng.integers(0, 255, (2160, 3840, 3), dtype=np.uint8)
    m = np.zeros((2160, 3840), np.uint8)
    m[500:1700, 1700:2100] = 255
    return image_like(f.image.header, big), image_like(f.mask.header, m)


# (id, frame, what to do to the frame, expected reason or None for "fitted", text the detail must contain)
BROKEN = [
    ('16UC1', 12, lambda f: setattr(f, 'image', raw_image(f.image.header, '16UC1', 240, 320, 640, bytes(640 * 240))),
     'bad_encoding', '16UC1'),
    ('32FC1', 15, lambda f: setattr(f, 'image', raw_image(f.image.header, '32FC1', 240, 320, 1280, bytes(1280 * 240))),
     'bad_encoding', '32FC1'),
    ('unknown_encoding', 18,
     lambda f: setattr(f, 'image', raw_image(f.image.header, 'yuv422_yuy2', 240, 320, 640, bytes(640 * 240))),
     'bad_encoding', 'yuv422_yuy2'),
    ('no_encoding', 21, lambda f: setattr(f, 'image', raw_image(f.image.header, '', 240, 320, 960, bytes(960 * 240))),
     'bad_encoding', "''"),
    ('empty_0x0', 24, lambda f: setattr(f, 'image', raw_image(f.image.header, 'bgr8', 0, 0, 0, b'')),
     'empty_image', '0x0'),
    ('empty_0_rows', 27, lambda f: setattr(f, 'image', raw_image(f.image.header, 'bgr8', 0, 320, 960, b'')),
     'empty_image', '320x0'),
    ('step_too_small', 30, lambda f: setattr(f, 'image', raw_image(f.image.header, 'bgr8', 240, 320, 100,
                                                                   bytes(960 * 240))), 'bad_step', 'step 100'),
    ('data_too_short', 33, lambda f: setattr(f, 'image', raw_image(f.image.header, 'bgr8', 240, 320, 960,
                                                                   bytes(960 * 100))), 'bad_step', '96000 bytes'),
    ('too_large', 36, lambda f: setattr(f, 'image', raw_image(f.image.header, 'mono8', 10000, 20, 20, b'')),
     'too_large', '20x10000'),
    ('mask_bgr8', 39, lambda f: setattr(f, 'mask', raw_image(f.mask.header, 'bgr8', 240, 320, 960, bytes(960 * 240))),
     'bad_encoding', 'mask'),
    ('mask_16UC1', 42, lambda f: setattr(f, 'mask', raw_image(f.mask.header, '16UC1', 240, 320, 640, bytes(640 * 240))),
     'bad_encoding', '16UC1'),
    ('mask_smaller', 45, lambda f: setattr(f, 'mask', image_like(f.mask.header, cv2.resize(mask_array(f.mask), (160, 120),
                                                                                      interpolation=cv2.INTER_NEAREST))),
     'size_mismatch', '160x120'),
    ('mask_data_short', 48, lambda f: setattr(f, 'mask', raw_image(f.mask.header, 'mono8', 240, 320, 320, bytes(3200))),
     'bad_step', 'mask'),
    ('mask_0x0', 51, lambda f: setattr(f, 'mask', raw_image(f.mask.header, 'mono8', 0, 0, 0, b'')),
     'empty_image', 'mask'),
    ('mask_empty', 54, lambda f: setattr(f, 'mask', image_like(f.mask.header, np.zeros((240, 320), np.uint8))),
     'no_person', 'mask'),
    ('image_4k_mask_small', 57, lambda f: setattr(f, 'image', _big_pair(f)[0]), 'size_mismatch', '3840x2160'),
    ('image_4k_mask_4k', 60, lambda f: (setattr(f, 'image', _big_pair(f)[0]), setattr(f, 'mask', _big_pair(f)[1])),
     'any', ''),
    ('padded_step', 63, lambda f: setattr(f, 'image', raw_image(
        f.image.header, 'bgr8', 240, 320, 964,
        np.pad(image_msg_to_array(f.image).reshape(240, 960), ((0, 0), (0, 4))).tobytes())), None, ''),
]


def _broken_stream(bag):
    frames = frames_of(bag)
    for _, i, change, _, _ in BROKEN:
        change(frames[i])
    return events_of(frames)


@pytest.fixture(scope='module')
def broken(bag) -> Run:
    return run(_broken_stream(bag))


def test_broken_stream_is_accounted(broken, clean):
    assert_accounted(broken)
    bad = {i for _, i, _, reason, _ in BROKEN if reason is not None}
    # Every other frame keeps its clean outcome: a bad frame does not spoil its neighbours.
    for i, (got, want) in enumerate(zip(outcomes(broken), outcomes(clean), strict=True)):
        if i not in bad:
            assert got == want, (i, got, want, broken.status_at(i).detail)


@pytest.mark.parametrize('case', BROKEN, ids=[c[0] for c in BROKEN])
def test_broken_frame_has_its_reason_and_neighbours_are_fitted(broken, clean, case):
    _, i, _, reason, text = case
    s = broken.status_at(i)
    if reason is None:
        assert s.outcome == FrameStatus.OUTCOME_FITTED, (s.reason, s.detail)
    else:
        assert s.outcome == FrameStatus.OUTCOME_SKIPPED
        if reason != 'any':
            assert s.reason == reason, (s.reason, s.detail)
        assert text in s.detail, s.detail
    for j in (i - 1, i + 1):
        assert fitted(broken, j) == fitted(clean, j), (j, broken.status_at(j).reason, broken.status_at(j).detail)


def test_broken_stream_with_the_project_configuration(bag):
    """The same stream with config/gait.yaml unchanged (factor searches on): the same accounting."""
    r = run(_broken_stream(bag), fast=False)
    assert_accounted(r)
    for _, i, _, reason, _ in BROKEN:
        s = r.status_at(i)
        if reason is None:
            assert s.outcome == FrameStatus.OUTCOME_FITTED
        elif reason != 'any':
            assert s.reason == reason


# -- mask timing ---------------------------------------------------------------------------------------
def _tag_safe_events(bag):
    """events as (kind, msg) plus a parallel list of frame indices (rclpy messages take no attributes)."""
    frames = frames_of(bag)
    ev = events_of(frames)
    tags = [f.index for f in frames for _ in range(3)]
    return ev, tags


def _relocate(ev, tags, kind: str, frame: int, *, after: tuple[str, int] | None = None,
              before: tuple[str, int] | None = None):
    def find(k, i):
        for j, ((kk, _), t) in enumerate(zip(ev, tags, strict=True)):
            if kk == k and t == i:
                return j
        raise KeyError((k, i))

    j = find(kind, frame)
    item, tag = ev.pop(j), tags.pop(j)
    if after is not None:
        j = find(*after) + 1
    elif before is not None:
        j = find(*before)
    else:
        return
    ev.insert(j, item)
    tags.insert(j, tag)


MASK_TIMING = [
    # (id, frame, how, expected reason)
    ('mask_before_image', 20, {'before': ('image', 20)}, 'none'),
    ('mask_two_frames_late', 30, {'after': ('image', 32)}, 'none'),  # within sync_window_s = 0.1 s
    ('mask_after_window', 40, {'after': ('mask', 44)}, 'no_mask'),  # newer masks passed the window first
    ('mask_missing', 50, {}, 'no_mask'),
    ('mask_before_previous_image', 60, {'before': ('image', 59)}, 'none'),
]


@pytest.fixture(scope='module')
def mask_timing(bag) -> Run:
    ev, tags = _tag_safe_events(bag)
    for _, i, how, _ in MASK_TIMING:
        _relocate(ev, tags, 'mask', i, **how)
    for i in range(66, 71):  # a run of five frames without masks
        _relocate(ev, tags, 'mask', i)
    return run(ev)


@pytest.mark.parametrize('case', MASK_TIMING, ids=[c[0] for c in MASK_TIMING])
def test_mask_timing(mask_timing, clean, case):
    _, i, _, reason = case
    assert_accounted(mask_timing)
    s = mask_timing.status_at(i)
    assert s.reason == reason, (s.reason, s.detail)
    for j in (i - 1, i + 1):
        assert fitted(mask_timing, j) == fitted(clean, j)


def test_a_run_of_missing_masks_is_skipped_and_fitting_resumes(mask_timing):
    assert [mask_timing.status_at(i).reason for i in range(66, 71)] == ['no_mask'] * 5
    assert all(fitted(mask_timing, i) for i in range(71, 76))


def test_stream_without_any_mask(bag):
    frames = frames_of(bag)
    r = run([e for e in events_of(frames) if e[0] != 'mask'])
    assert_accounted(r)
    assert {s.reason for s in r.statuses} == {'no_mask'}


# -- mask content: empty, several blobs, border ----------------------------------------------------------
def _map_masks(bag, fn):
    frames = frames_of(bag)
    for f in frames:
        f.mask = image_like(f.mask.header, fn(mask_array(f.mask), f.index))
    return frames


def test_all_masks_empty(bag):
    r = run(events_of(_map_masks(bag, lambda a, i: np.zeros_like(a))))
    assert_accounted(r)
    assert {s.reason for s in r.statuses} == {'no_person'}
    assert not r.topic(names.TOPIC_JOINT_STATES)


def test_every_other_mask_empty(bag, clean):
    r = run(events_of(_map_masks(bag, lambda a, i: np.zeros_like(a) if i % 2 else a)))
    assert_accounted(r)
    assert all(r.status_at(i).reason == 'no_person' for i in range(1, len(r.images), 2))


def _with_blobs(a, i):
    a = a.copy()
    a[200:232, 280:300] = 255  # a bag on the floor, right of the walker
    a[100:140, 5:25] = 255  # someone at the left border
    return a


def _with_stray_blob(a, i):
    a = a.copy()
    a[10:13, 10:13] = 255  # 9 px of segmentation noise above the walker
    return a


@pytest.mark.parametrize('fn', [_with_blobs, _with_stray_blob], ids=['blobs', 'stray_blob'])
def test_masks_with_several_blobs_are_accounted(bag, fn):
    r = run(events_of(_map_masks(bag, fn)))
    assert_accounted(r)


def test_a_stray_blob_above_the_walker_does_not_stop_key_frames(bag, clean, timing):
    """9 px of segmentation noise above the walker must not move the head region off the person."""
    r = run(events_of(_map_masks(bag, _with_stray_blob)))
    assert [k.frame_index for k in r.topic(names.TOPIC_KEY_FRAMES)] == \
        [k.frame_index for k in clean.topic(names.TOPIC_KEY_FRAMES)]
    assert sum(fitted(r, i) for i in range(len(r.images))) >= 0.9 * len(r.images)


def _shift_frames(bag, dx: int, dy: int):
    frames = frames_of(bag)
    M = np.float32([[1, 0, dx], [0, 1, dy]])
    for f in frames:
        img = image_msg_to_array(f.image)
        f.image = image_like(f.image.header, cv2.warpAffine(img, M, (img.shape[1], img.shape[0])))
        m = mask_array(f.mask)
        f.mask = image_like(f.mask.header, cv2.warpAffine(m, M, (m.shape[1], m.shape[0]), flags=cv2.INTER_NEAREST))
    return frames


@pytest.mark.parametrize('dx,dy', [(0, 75), (150, 0), (-150, 0)], ids=['feet_cut_at_bottom', 'leaves_right',
                                                                     'enters_from_left'])
def test_person_touching_the_image_border(bag, dx, dy):
    frames = _shift_frames(bag, dx, dy)
    r = run(events_of(frames))
    assert_accounted(r)
    touching = []
    for f in frames:
        a = mask_msg_to_bool(f.mask)
        touching.append(bool(a[0].any() or a[-1].any() or a[:, 0].any() or a[:, -1].any()))
    assert sum(touching) >= 10, 'the shift must make the person touch the border'
    assert r.topic(names.TOPIC_JOINT_STATES), 'frames with the person in view are still fitted'


# -- stamps --------------------------------------------------------------------------------------------
def test_duplicate_and_out_of_order_stamps(bag, clean):
    frames = frames_of(bag)
    ev = events_of(frames)
    period = frames[1].stamp - frames[0].stamp
    dup = copy.deepcopy(frames[30].image)
    ev.insert(3 * 31, ('image', dup))  # frame 30 again, after its mask
    late = copy.deepcopy(frames[49].image)
    set_stamp(late.header.stamp, frames[49].stamp + period // 2)  # between 49 and 50, arriving after 50
    ev.insert(3 * 51 + 2, ('image', late))
    dup_mask = copy.deepcopy(frames[40].mask)
    ev.insert(3 * 41, ('mask', dup_mask))  # a repeated mask
    r = run(ev)
    assert_accounted(r)
    reasons = [s.reason for s in r.statuses]
    assert reasons[31] == 'duplicate_stamp'
    assert reasons[52] == 'out_of_order'
    rest = [o for k, o in enumerate(outcomes(r)) if k not in (31, 52)]
    assert rest == outcomes(clean)
    # Skipped frames never reach the event detector: the key frames are those of the clean stream.
    assert [stamp_ns(k) for k in r.topic(names.TOPIC_KEY_FRAMES)] == \
        [stamp_ns(k) for k in clean.topic(names.TOPIC_KEY_FRAMES)]


def _expected_key_frames(truth, n, lag):
    return [t for t in truth if 3 <= t <= n - 1 - lag]


def _check_key_frames(r: Run, timing, clean):
    t0, period, truth, n = timing
    found = r.key_frames_by_stamp(t0, period)
    lag = clean.topic(names.TOPIC_CYCLE)[-1].lag_frames
    for t in _expected_key_frames(truth, n, lag):
        assert min((abs(f - t) for f in found), default=99) <= KEY_FRAME_TOLERANCE, (t, found, truth)
    for f in found:
        assert min(abs(f - t) for t in truth) <= KEY_FRAME_TOLERANCE, (f, found, truth)


def _drop(bag, drop: set[int]):
    return events_of([f for f in frames_of(bag) if f.index not in drop])


@pytest.mark.parametrize('drop', [set(range(2, 80, 3)), set(range(1, 80, 2))], ids=['every_3rd', 'every_2nd'])
def test_dropped_frames_keep_gait_cycle_timing(bag, clean, timing, drop):
    r = run(_drop(bag, drop))
    assert_accounted(r)
    _check_key_frames(r, timing, clean)
    t0, period, truth, n = timing
    true_half = float(np.median(np.diff(truth))) * period * 1e-9
    hp = r.topic(names.TOPIC_CYCLE)[-1].half_period_s
    assert abs(hp - true_half) <= 0.1 * true_half, (hp, true_half)
    assert all(s.outcome == FrameStatus.OUTCOME_FITTED for s in r.statuses)


def test_randomly_dropped_frames_keep_key_frames(bag, clean, timing):
    """25 of 80 frames dropped at random (runs of up to 4): key frames stay within +-2 of the truth."""
    drop = {int(i) for i in np.random.default_rng(1).choice(80, 25, replace=False)}
    r = run(_drop(bag, drop))
    assert_accounted(r)
    _check_key_frames(r, timing, clean)


@pytest.mark.parametrize('gap', [range(30, 38), range(30, 45)], ids=['8_frames', '15_frames'])
def test_long_gap_gives_no_spurious_key_frames(bag, clean, timing, gap):
    r = run(_drop(bag, set(gap)))
    assert_accounted(r)
    t0, period, truth, _ = timing
    found = r.key_frames_by_stamp(t0, period)
    assert found
    for f in found:
        assert min(abs(f - t) for t in truth) <= KEY_FRAME_TOLERANCE, (f, found, truth)


@pytest.fixture(scope='module')
def replayed(bag) -> Run:
    """The bag played twice in a row: the second pass jumps the clock back by the bag's length."""
    return run(events_of(frames_of(bag)) + events_of(frames_of(bag)))


def test_clock_jump_back_resets_every_stage_and_says_so(replayed, clean):
    r = replayed
    assert_accounted(r)
    p = r.pipeline
    for stage in (p.tracker, p.keyframes, p.fitter):
        assert stage.counters.resets == 1
        assert 'clock jumped back' in stage.last_reset_reason
    n = len(clean.images)
    # The second pass finds the same key frames as the first (frame indices go on counting).
    kfs = [k.frame_index for k in r.topic(names.TOPIC_KEY_FRAMES)]
    first = [k.frame_index for k in clean.topic(names.TOPIC_KEY_FRAMES)]
    assert kfs == first + [k + n for k in first]
    assert sum(s.outcome == FrameStatus.OUTCOME_FITTED for s in r.statuses[n:]) >= 0.9 * n


def test_clock_jump_back_loses_no_frame(replayed, clean):
    n = len(clean.images)
    assert outcomes(replayed)[n:] == outcomes(clean)


# -- camera_info -----------------------------------------------------------------------------------------
#: Frames used by the camera_info tests: with the default camera the fitter fits kappa on the silhouette
#: (the footprints have no floor position), which is slower; two key frames are enough here.
CAMERA_FRAMES = 42


@pytest.mark.parametrize('focal', [0.0, math.nan, -500.0, math.inf], ids=['zero', 'nan', 'negative', 'inf'])
def test_bad_camera_info_is_ignored_with_a_message(bag, focal):
    frames = frames_of(bag)[:CAMERA_FRAMES]
    for f in frames:
        k = list(f.info.k)
        k[0] = k[4] = focal
        f.info.k = k
    r = run(events_of(frames))
    assert_accounted(r)
    assert all(s.outcome == FrameStatus.OUTCOME_FITTED for s in r.statuses)
    for stage in (r.pipeline.keyframes, r.pipeline.fitter):
        assert 'camera_info ignored' in stage.camera_error
        assert f'fx={focal}' in stage.camera_error


def test_camera_info_comes_and_goes_bad(bag):
    """Every other camera_info is garbage (NaN matrix): the good ones keep the camera, nothing is lost."""
    frames = frames_of(bag)[:CAMERA_FRAMES]
    for f in frames[::2]:
        f.info.k = [math.nan] * 9
    r = run(events_of(frames))
    assert_accounted(r)
    assert all(s.outcome == FrameStatus.OUTCOME_FITTED for s in r.statuses)
