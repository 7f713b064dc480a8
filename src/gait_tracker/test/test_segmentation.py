"""Background-subtraction segmentation on synthetic scenes with a known person mask."""

import math
import os
import sys

import cv2
import numpy as np
import pytest

from gait_common.errors import ConfigError
from gait_tracker.segmentation import (
    BACKGROUND,
    FOREGROUND,
    MASK_FILES,
    SHADOW,
    SOURCE_CLIP,
    SOURCE_FOOTAGE,
    SOURCE_ROLLING,
    MaskQuality,
    RollingBackground,
    Segmenter,
    SegmenterConfig,
    camera_shift,
    clean_mask,
    estimate_gain,
    fill_holes,
    masked_temporal_median,
    select_person,
    temporal_median,
)

sys.path.insert(0, os.path.dirname(__file__))
from synthetic_video import Walker, render  # noqa: E402

H, W = 120, 160
EMPTY = np.zeros((H, W), bool)


def _background(rng) -> np.ndarray:
    """A static textured BGR scene (blobs of every colour, 60..200)."""
    t = rng.uniform(0, 1, (H, W, 3)).astype(np.float32)
    t = cv2.GaussianBlur(t, (0, 0), 3.0)
    t = (t - t.min()) / (t.max() - t.min())
    return (60 + 140 * t).astype(np.float32)


def _person(cx: float, *, foot_y: int = 110, height: int = 70) -> np.ndarray:
    """(H, W) bool stick-figure silhouette (head, torso, two spread legs) standing at column cx."""
    m = np.zeros((H, W), np.uint8)
    top = foot_y - height
    cx = int(round(cx))
    cv2.circle(m, (cx, top + 7), 7, 1, -1)
    cv2.rectangle(m, (cx - 8, top + 14), (cx + 8, top + 42), 1, -1)
    cv2.line(m, (cx - 4, top + 42), (cx - 12, foot_y), 1, 6)
    cv2.line(m, (cx + 4, top + 42), (cx + 12, foot_y), 1, 6)
    return m.astype(bool)


def _render(bg, person, rng, *, noise=2.0, shadow=None, colour=(40, 35, 30), gain=(1.0, 1.0, 1.0)) -> np.ndarray:
    """The scene with the person (and a shadow: the background x 0.6), every channel times ``gain``, plus noise."""
    img = bg.copy()
    if shadow is not None:
        img[shadow] *= 0.6
    img[person] = np.asarray(colour, np.float32) + rng.normal(0, 6, (int(person.sum()), 3))
    img *= np.asarray(gain, np.float32)
    img += rng.normal(0, noise, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


def _iou(a, b) -> float:
    u = (a | b).sum()
    return float((a & b).sum() / u) if u else 1.0


def _walk(n, x0=30.0, vx=2.0):
    return [_person(x0 + vx * i) for i in range(n)]


def _learned(rng, bg, *, gain=(1.0, 1.0, 1.0), config=SegmenterConfig(), n=20) -> Segmenter:
    seg = Segmenter(config)
    seg.learn_background(_render(bg, EMPTY, rng, gain=gain) for _ in range(n))
    return seg


# --------------------------------------------------------------------------------------------------------------
# Temporal medians


@pytest.mark.parametrize('n', [1, 2, 3, 5, 8, 15, 16, 17, 31, 40])
def test_temporal_median_is_exact(n):
    rng = np.random.default_rng(n)
    frames = [rng.integers(0, 256, (7, 9, 3), dtype=np.uint8) for _ in range(n)]
    expect = np.sort(np.stack(frames), axis=0)[n // 2]  # the upper median for even n
    assert np.array_equal(temporal_median(frames), expect)


def test_masked_temporal_median_ignores_the_excluded_frames():
    rng = np.random.default_rng(11)
    n = 21
    frames = [rng.integers(0, 256, (6, 8), dtype=np.uint8) for _ in range(n)]
    excluded = [rng.random((6, 8)) < 0.4 for _ in range(n)]
    excluded[0][:] = True  # at least one excluded frame everywhere
    excluded[1][:] = True
    med, used = masked_temporal_median(frames, excluded, min_count=1)
    stack = np.stack(frames).astype(float)
    keep = ~np.stack(excluded)
    assert np.array_equal(used, keep.sum(axis=0))
    for r in range(6):
        for c in range(8):
            v = np.sort(stack[keep[:, r, c], r, c])
            k = len(v)
            # Exact for an even number of excluded frames (the upper median); within one rank for an odd one.
            ok = {v[k // 2]} if (n - k) % 2 == 0 else set(v[max(0, (k - 1) // 2 - 1):k // 2 + 2])
            assert med[r, c] in ok, (r, c)
    # Pixels with too few frames left take the plain median.
    med2, _ = masked_temporal_median(frames, [np.ones((6, 8), bool)] * n, min_count=1)
    assert np.array_equal(med2, temporal_median(frames))


# --------------------------------------------------------------------------------------------------------------
# With an empty-scene clip


def test_learned_background_gives_the_person():
    rng = np.random.default_rng(1234)
    bg = _background(rng)
    seg = _learned(rng, bg)
    assert seg.frozen and seg.source == SOURCE_CLIP and seg.background_frames == 20
    ious = [_iou(seg.step(_render(bg, p, rng)), p) for p in _walk(40)]
    assert min(ious) > 0.9, ious


def test_empty_scene_gives_an_empty_mask():
    rng = np.random.default_rng(1)
    bg = _background(rng)
    seg = _learned(rng, bg)
    for _ in range(5):
        assert not seg.step(_render(bg, EMPTY, rng)).any()


@pytest.mark.parametrize('gain', [(1.15, 1.15, 1.15), (0.85, 0.85, 0.85), (1.10, 1.0, 0.88)],
                         ids=['bright', 'dark', 'colour'])
def test_a_background_clip_of_other_exposure_or_white_balance_is_compensated(gain):
    rng = np.random.default_rng(21)
    bg = _background(rng)
    clip = [_render(bg, EMPTY, rng, gain=gain) for _ in range(20)]
    frames = [(_render(bg, p, rng), p) for p in _walk(20)]
    seg = Segmenter()
    seg.learn_background(clip)
    raw = Segmenter(SegmenterConfig(compensate_gain=False))
    raw.learn_background(clip)
    for f, p in frames:
        assert _iou(seg.step(f), p) > 0.9
        # The frame is the clip divided by its gain: the estimate recovers it to 1 %.
        assert np.allclose(seg.last_gain, 1.0 / np.asarray(gain), rtol=0.01), seg.last_gain
        assert (seg.last_labels[~p] == BACKGROUND).mean() > 0.95
        # Without the compensation the background is foreground everywhere (darker clip, other white balance),
        # or a shadow everywhere (brighter clip: then a shadow is told from nothing).
        raw.step(f)
        assert (raw.last_labels[~p] == BACKGROUND).mean() < 0.5


def test_exposure_drifting_during_the_walk_is_followed_per_frame():
    rng = np.random.default_rng(22)
    bg = _background(rng)
    seg = _learned(rng, bg)
    for i, p in enumerate(_walk(30)):
        g = 1.0 + 0.2 * math.sin(i / 4)  # auto-exposure pumping by +-20 %
        assert _iou(seg.step(_render(bg, p, rng, gain=(g, g, g))), p) > 0.9, i
        assert abs(float(seg.last_gain.mean()) - g) < 0.01 * g


def test_gain_estimate_uses_the_background_not_the_person():
    rng = np.random.default_rng(23)
    bg = _background(rng)
    seg = _learned(rng, bg)
    big = np.zeros((H, W), bool)
    big[10:110, 20:90] = True  # a bright person over 36 % of the frame
    frame = _render(bg, big, rng, colour=(230, 230, 230), gain=(0.9, 0.9, 0.9))
    g = estimate_gain(frame, seg.background, seg.config)
    assert np.allclose(g, 0.9, rtol=0.01), g


def test_standing_person_stays_with_a_clip_and_is_absorbed_by_a_rolling_background():
    rng = np.random.default_rng(2)
    bg = _background(rng)
    person = _person(80)
    frozen = _learned(rng, bg)
    cfg = SegmenterConfig(rolling_frames=9, rolling_period=2)
    rolling = Segmenter(cfg)
    for _ in range(6):
        rolling.step(_render(bg, EMPTY, rng))
    span = cfg.rolling_frames * cfg.rolling_period
    got_frozen, got_rolling = [], []
    for _ in range(span):
        f = _render(bg, person, rng)
        got_frozen.append(_iou(frozen.step(f), person))
        got_rolling.append(rolling.step(f).sum() / person.sum())
    assert min(got_frozen) > 0.9
    # The rolling median keeps him while the empty frames are the majority of its buffer ...
    assert min(got_rolling[:4]) > 0.8
    # ... and has absorbed him once they are not (5 of 9 buffer frames hold him after 8 frames).
    assert max(got_rolling[10:]) < 0.05


def test_shadows_are_removed_when_detected_and_kept_otherwise():
    rng = np.random.default_rng(5)
    bg = _background(rng)
    with_shadows = _learned(rng, bg)
    without = _learned(rng, bg, config=SegmenterConfig(detect_shadows=False))
    for p in _walk(10):
        # A cast shadow on the floor behind the feet, touching them.
        ys, xs = np.nonzero(p)
        shadow = np.zeros((H, W), np.uint8)
        cv2.ellipse(shadow, (int(xs.max()) + 18, int(ys.max()) - 2), (26, 6), 0, 0, 360, 1, -1)
        shadow = shadow.astype(bool) & ~p
        frame = _render(bg, p, rng, shadow=shadow)
        a, b = with_shadows.step(frame), without.step(frame)
        assert (with_shadows.last_labels[shadow] == SHADOW).mean() > 0.8
        assert (a & shadow).sum() < 0.05 * shadow.sum()
        assert _iou(a, p) > 0.9
        assert (b & shadow).sum() > 0.8 * shadow.sum()


def test_shadow_with_a_darker_background_clip_is_still_a_shadow():
    rng = np.random.default_rng(24)
    bg = _background(rng)
    seg = _learned(rng, bg, gain=(0.85, 0.85, 0.85))
    p = _person(70)
    shadow = np.zeros((H, W), bool)
    shadow[100:112, 80:130] = True
    shadow &= ~p
    m = seg.step(_render(bg, p, rng, shadow=shadow))
    assert (m & shadow).sum() < 0.05 * shadow.sum()
    assert _iou(m, p) > 0.9


def test_a_dark_person_of_the_backgrounds_hue_is_not_taken_for_a_shadow():
    rng = np.random.default_rng(25)
    bg = _background(rng)
    seg = _learned(rng, bg)
    p = _person(70)
    frame = _render(bg, EMPTY, rng).astype(np.float32)
    frame[p] = bg[p] * 0.3  # darker than shadow_threshold allows
    m = seg.step(np.clip(frame, 0, 255).astype(np.uint8))
    assert _iou(m, p) > 0.85


# --------------------------------------------------------------------------------------------------------------
# Without a background clip


def test_background_from_footage_leaves_no_ghost_of_a_person_in_the_first_frames():
    rng = np.random.default_rng(3)
    bg = _background(rng)
    people = _walk(40, x0=25.0, vx=2.5)  # in view from frame 0, walking across
    frames = [_render(bg, p, rng) for p in people]
    seg = Segmenter()
    assert seg.background_from_footage(frames) == 40
    assert seg.frozen and seg.source == SOURCE_FOOTAGE
    assert abs(seg.background.camera_shift_px) < 0.5
    start = people[0]
    for f, p in zip(frames, people, strict=True):
        got = seg.step(f)
        assert _iou(got, p) > 0.9
        assert (got & start & ~p).sum() < 0.05 * start.sum()
    # A background taken from the first frame (what a model initialised on it starts from) has the ghost.
    naive = Segmenter()
    naive.learn_background(frames[:1])
    late = naive.step(frames[-1])
    assert (late & start).sum() > 0.5 * start.sum()


def test_background_from_footage_of_a_still_then_walking_person():
    rng = np.random.default_rng(26)
    bg = _background(rng)
    people = [_person(40)] * 12 + _walk(40, x0=40.0, vx=2.5)  # stands for 12 of 52 frames, then walks away
    frames = [_render(bg, p, rng) for p in people]
    seg = Segmenter()
    seg.background_from_footage(frames)
    assert np.abs(seg.background.mean.astype(float) - bg).mean() < 3.0
    ious = [_iou(seg.step(f), p) for f, p in zip(frames, people, strict=True)]
    assert min(ious) > 0.85, ious


def test_background_from_footage_behind_a_slow_textured_walker_who_covers_most_frames():
    rng = np.random.default_rng(28)
    bg = _background(rng)
    n = 30
    people = _walk(n, x0=70.0, vx=1.0)
    shirt = rng.uniform(0, 50, (H, W + n, 3)).astype(np.float32)  # dark, textured, moving with him
    frames = []
    for i, p in enumerate(people):
        img = bg.copy()
        img[p] = shirt[:, n - i:n - i + W][p]
        frames.append(np.clip(img + rng.normal(0, 2, img.shape), 0, 255).astype(np.uint8))
    mostly = np.mean(people, axis=0) > 0.5  # pixels he covers in more than half the frames
    assert mostly.sum() > 300
    seg = Segmenter()
    seg.background_from_footage(frames)
    err = np.abs(seg.background.mean.astype(float) - bg).max(axis=2)
    assert np.median(err[mostly]) < 6.0
    # The plain median over all frames is the dark shirt there.
    plain = np.abs(temporal_median(frames).astype(float) - bg).max(axis=2)
    assert np.median(plain[mostly]) > 40.0
    assert min(_iou(seg.step(f), p) for f, p in zip(frames, people, strict=True)) > 0.9


def test_rolling_background_forgets_a_ghost_of_the_first_frames():
    rng = np.random.default_rng(4)
    bg = _background(rng)
    cfg = SegmenterConfig(rolling_frames=9, rolling_period=3)
    people = _walk(60, x0=20.0, vx=2.0)
    frames = [_render(bg, p, rng) for p in people]
    seg = Segmenter(cfg)
    got = [seg.step(f) for f in frames]
    assert seg.source == SOURCE_ROLLING and not seg.frozen
    start = people[0]
    # Frame 6: the buffer holds frames 0, 3, 6, and the start is covered in two of them: a ghost there.
    ghost = start & ~people[6]
    assert (got[6] & ghost).sum() > 0.2 * ghost.sum()
    # From frame 15 on most of the buffer saw the start empty: the ghost is gone and the person is found.
    for i in range(15, 60):
        assert (got[i] & start & ~people[i]).sum() < 0.05 * start.sum(), i
        assert _iou(got[i], people[i]) > 0.9, i


def test_rolling_buffer_samples_every_period():
    rb = RollingBackground(SegmenterConfig(rolling_frames=3, rolling_period=4))
    taken = [rb.update(np.full((4, 4, 3), i, np.uint8)) for i in range(13)]
    assert taken == [i % 4 == 0 for i in range(13)]
    assert [int(f[0, 0, 0]) for f in rb.buffer] == [4, 8, 12]
    assert int(rb.background.mean[0, 0, 0]) == 8


def test_camera_shift_of_a_pan_and_of_a_static_camera():
    static, _, _ = render(Walker(n_frames=20, pan=(0.0, 0.0), seed=5))
    pan, _, _ = render(Walker(n_frames=20, pan=(3.0, 0.0), seed=5))
    bgr = [[cv2.cvtColor(f, cv2.COLOR_GRAY2BGR) for f in s] for s in (static, pan)]
    assert camera_shift(bgr[0]) < 0.2  # the walker moves 1.5 px per frame: he is not the camera
    assert abs(camera_shift(bgr[1]) - 3.0) < 0.2
    assert camera_shift(static) < 0.2  # gray frames too
    assert camera_shift(static[:1]) == 0.0
    # A smooth background with few corners and a sharp walker: still ~0.
    rng = np.random.default_rng(12)
    bg = _background(rng)
    assert camera_shift([_render(bg, p, rng) for p in _walk(10)]) < 0.2
    assert math.isnan(camera_shift([np.zeros((H, W), np.uint8)] * 3))


# --------------------------------------------------------------------------------------------------------------
# Blobs


def test_noise_blobs_are_dropped_and_nearby_parts_kept():
    rng = np.random.default_rng(6)
    bg = _background(rng)
    seg = _learned(rng, bg)
    person = _person(60)
    bag = np.zeros((H, W), bool)
    bag[70:84, 74:84] = True  # a carried bag 4 px right of the torso: a separate blob, near the person
    far = np.zeros((H, W), bool)
    far[10:14, 140:144] = True  # a small mover far away
    other = np.zeros((H, W), bool)
    other[20:40, 130:150] = True  # a larger, separate object far from the person (not part of him)
    m = seg.step(_render(bg, person | bag | far | other, rng))
    assert _iou(m, person | bag) > 0.85
    assert not (m & far).any()
    assert not (m & other).any()


def test_light_clothes_that_split_the_body_keep_head_and_legs():
    rng = np.random.default_rng(27)
    bg = _background(rng)
    seg = _learned(rng, bg)
    person = _person(70)
    torso = np.zeros((H, W), bool)
    torso[54:83, 60:81] = True  # the shirt, coloured like the wall behind it: no foreground from it
    frame = _render(bg, person & ~torso, rng).astype(np.float32)
    m = seg.step(np.clip(frame, 0, 255).astype(np.uint8))
    head, legs = person & (np.arange(H)[:, None] < 54), person & (np.arange(H)[:, None] >= 83)
    assert (m & head).sum() > 0.9 * head.sum()
    assert (m & legs).sum() > 0.9 * legs.sum()
    # The same with the column-band rule off: only the largest part (the legs) is kept.
    off = _learned(rng, bg, config=SegmenterConfig(band_area_fraction=1.0))
    m = off.step(np.clip(frame, 0, 255).astype(np.uint8))
    assert not (m & head).any()


def test_select_person_band_rule_keeps_blobs_above_not_beside():
    m = np.zeros((H, W), bool)
    m[60:110, 60:80] = True  # legs (largest)
    m[20:34, 64:76] = True  # head: 26 px above, in the legs' column band
    m[62:80, 120:135] = True  # a blob beside, far away: not in the band
    got, sel = select_person(m)
    assert got[20:34, 64:76].all() and got[60:110, 60:80].all()
    assert not got[62:80, 120:135].any()
    assert sel.bbox == (60, 20, 80, 110)
    assert sel.other_person_sized == 1  # 270 px >= 0.4 % of the frame


def test_clean_mask_drops_a_too_small_largest_blob():
    fg = np.zeros((H, W), bool)
    fg[50:54, 50:54] = True  # 16 px < 0.002 * 19200
    assert not clean_mask(fg).any()
    fg[40:80, 40:60] = True
    assert clean_mask(fg).sum() > 700


def test_fill_holes_fills_small_holes_only():
    m = np.zeros((60, 60), bool)
    m[10:50, 10:50] = True
    m[20:23, 20:23] = False  # small hole: 9 px
    m[30:45, 30:45] = False  # large hole: 225 px of a 1375 px mask
    filled = fill_holes(m, max_fraction=0.1)
    assert filled[20:23, 20:23].all()
    assert not filled[30:45, 30:45].any()
    assert fill_holes(m, max_fraction=1.0)[30:45, 30:45].all()
    assert np.array_equal(fill_holes(m, max_fraction=0.0), m)
    # A gap open to the border (between the legs) is not a hole, nor one open to the mask's bounding box.
    legs = np.zeros((60, 60), bool)
    legs[10:60, 10:20] = True
    legs[10:60, 40:50] = True
    legs[10:20, 10:50] = True
    assert np.array_equal(fill_holes(legs), legs)
    assert np.array_equal(fill_holes(legs[:55]), legs[:55])


# --------------------------------------------------------------------------------------------------------------
# Quality


def _quality(masks) -> MaskQuality:
    q = MaskQuality()
    for m in masks:
        q.add(m)
    return q


def test_quality_of_good_masks_has_no_warning():
    masks = [EMPTY] * 10 + _walk(40)
    q = _quality(masks)
    assert (q.frames, q.with_mask, q.one_person) == (50, 40, 40)
    assert q.one_person_fraction == 1.0
    assert abs(q.mean_area_fraction - np.mean([m.mean() for m in masks[10:]])) < 1e-9
    assert q.warnings() == []
    assert '40/50 frames with a person' in q.lines()[0]


def test_quality_flags_masks_covering_half_the_frame():
    half = np.zeros((H, W), bool)
    half[:, : W // 2] = True
    q = _quality([half | p for p in _walk(20)])
    assert q.one_person == 0 and q.too_large == 20 and q.mean_area_fraction > 0.5
    *problems, advice = q.warnings(source=SOURCE_CLIP)
    assert 'cover 5' in problems[0]
    assert problems[1] == 'only 0 of the 20 frames with a mask (0 %) hold one person-sized blob (20 larger than a person)'
    assert advice.startswith('what to try: the --background clip must show the same place')
    assert '--masks' in advice
    assert 'empty scene' in q.warnings(source=SOURCE_FOOTAGE)[-1]


def test_quality_flags_a_ghost_beside_the_person():
    ghost = _person(30)
    q = _quality([ghost | p for p in _walk(20, x0=70.0)])
    assert q.with_other_blob == 20 and q.one_person == 0
    problem, advice = q.warnings(source=SOURCE_FOOTAGE)
    assert 'second person-sized blob' in problem and 'ghost' in problem
    assert advice.startswith('what to try: ')


def test_quality_flags_no_person_and_a_moving_camera():
    assert 'none of the 5 frames has a person' in _quality([EMPTY] * 5).warnings()[0]
    q = _quality(_walk(10))
    assert q.warnings() == [] and q.warnings(source=SOURCE_FOOTAGE, camera_shift_px=0.3) == []
    assert q.warnings(source=SOURCE_FOOTAGE, camera_shift_px=math.nan) == []  # unknown: no claim
    problem, advice = q.warnings(source=SOURCE_FOOTAGE, camera_shift_px=4.0)
    assert 'camera seems to move (the image shifts by 4.0 px' in problem
    assert advice == 'what to try: background subtraction needs a static camera: give masks with --masks'
    assert 'check the mask files' in _quality([EMPTY] * 5).warnings(source=MASK_FILES)[-1]
    assert _quality(_walk(10)).warnings(source=MASK_FILES, camera_shift_px=4.0) == []


# --------------------------------------------------------------------------------------------------------------
# Misc


def test_deterministic():
    rng = np.random.default_rng(7)
    bg = _background(rng)
    empty = [_render(bg, EMPTY, rng) for _ in range(10)]
    frames = [_render(bg, p, rng) for p in _walk(10)]
    a, b = Segmenter(), Segmenter()
    a.learn_background(empty)
    b.learn_background(empty)
    for f in frames:
        assert np.array_equal(a.step(f), b.step(f))


def test_gray_frames_are_accepted():
    rng = np.random.default_rng(8)
    bg = _background(rng)
    seg = Segmenter()
    seg.learn_background(cv2.cvtColor(_render(bg, EMPTY, rng), cv2.COLOR_BGR2GRAY) for _ in range(15))
    p = _person(70)
    m = seg.step(cv2.cvtColor(_render(bg, p, rng), cv2.COLOR_BGR2GRAY))
    assert m.shape == (H, W) and m.dtype == bool
    assert _iou(m, p) > 0.85
    assert (seg.last_labels[p] == FOREGROUND).mean() > 0.9


def test_shape_and_dtype_errors():
    seg = Segmenter()
    with pytest.raises(ValueError, match='uint8'):
        seg.step(np.zeros((H, W, 3), np.float32))
    with pytest.raises(ValueError, match=r'\(H, W\) or \(H, W, 3\), got \(120, 160, 4\)'):
        seg.step(np.zeros((H, W, 4), np.uint8))
    with pytest.raises(ValueError, match='no frames'):
        seg.learn_background([])
    with pytest.raises(ValueError, match='no frames'):
        seg.background_from_footage([])
    seg.learn_background([np.zeros((H, W, 3), np.uint8)] * 3)
    with pytest.raises(ValueError, match='image is 80x60 but the background model is 160x120'):
        seg.step(np.zeros((60, 80, 3), np.uint8))
    with pytest.raises(ValueError, match='background frame 1 is 80x60'):
        seg.learn_background([np.zeros((H, W, 3), np.uint8), np.zeros((60, 80, 3), np.uint8)])
    with pytest.raises(ValueError, match='at least one frame'):
        temporal_median([])


def test_rolling_background_restarts_on_a_size_change():
    seg = Segmenter()
    seg.step(np.zeros((H, W, 3), np.uint8))
    assert seg.step(np.zeros((60, 80, 3), np.uint8)).shape == (60, 80)


@pytest.mark.parametrize(('field', 'value'), [
    ('var_threshold', 0.0), ('var_threshold', math.nan), ('min_noise', 0.0), ('max_noise', 300.0),
    ('detect_shadows', 'yes'), ('shadow_threshold', 1.0), ('shadow_threshold', 0.0), ('compensate_gain', 1),
    ('gain_confident_fraction', 0.0), ('gain_sample_px', 0), ('max_gain', 0.5), ('background_max_frames', 0),
    ('stable_dilate_px', 4), ('rolling_frames', 0), ('rolling_period', 2.5), ('blur_px', 4), ('open_px', -1),
    ('close_px', 6), ('min_area_fraction', 1.5), ('part_area_fraction', -0.1), ('part_margin_fraction', math.nan),
    ('band_area_fraction', 2.0), ('band_gap_fraction', -1.0), ('max_hole_fraction', 2.0),
])
def test_config_validation_names_the_value(field, value):
    with pytest.raises(ConfigError, match=field):
        SegmenterConfig(**{field: value})


def test_config_defaults_are_valid_and_accept_edges():
    SegmenterConfig()
    SegmenterConfig(open_px=0, close_px=1, blur_px=5, max_hole_fraction=0.0, compensate_gain=False, max_gain=1.0,
                    rolling_frames=1, rolling_period=1, stable_dilate_px=0)
    with pytest.raises(ConfigError, match='max_noise .* must be >= min_noise'):
        SegmenterConfig(min_noise=5.0, max_noise=4.0)
