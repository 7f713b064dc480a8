"""Background-subtraction segmentation on synthetic scenes with a known person mask."""

import math

import cv2
import numpy as np
import pytest

from gait_common.errors import ConfigError
from gait_tracker.segmentation import Segmenter, SegmenterConfig, clean_mask, fill_holes

H, W = 120, 160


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


def _render(bg, person, rng, *, noise=2.0, shadow=None, colour=(40, 35, 30)) -> np.ndarray:
    img = bg.copy()
    if shadow is not None:
        img[shadow] *= 0.6
    img[person] = np.asarray(colour, np.float32) + rng.normal(0, 6, (int(person.sum()), 3))
    img += rng.normal(0, noise, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


def _iou(a, b) -> float:
    u = (a | b).sum()
    return float((a & b).sum() / u) if u else 1.0


def _walk(n, x0=30.0, vx=2.0):
    return [_person(x0 + vx * i) for i in range(n)]


def test_learned_background_gives_the_person():
    rng = np.random.default_rng(1234)
    bg = _background(rng)
    seg = Segmenter()
    assert seg.learn_background(_render(bg, np.zeros((H, W), bool), rng) for _ in range(20)) == 20
    assert seg.frozen
    ious = [_iou(seg.step(_render(bg, p, rng)), p) for p in _walk(40)]
    assert min(ious) > 0.9, ious


def test_empty_scene_gives_an_empty_mask():
    rng = np.random.default_rng(1)
    bg = _background(rng)
    seg = Segmenter()
    seg.learn_background(_render(bg, np.zeros((H, W), bool), rng) for _ in range(20))
    for _ in range(5):
        assert not seg.step(_render(bg, np.zeros((H, W), bool), rng)).any()


@pytest.mark.parametrize('method', ['mog2', 'knn'])
def test_frozen_background_keeps_a_standing_person_a_learning_one_absorbs_him(method):
    rng = np.random.default_rng(2)
    bg = _background(rng)
    empty = [_render(bg, np.zeros((H, W), bool), rng) for _ in range(20)]
    person = _person(80)
    frames = [_render(bg, person, rng) for _ in range(60)]
    frozen = Segmenter(SegmenterConfig(method=method))
    frozen.learn_background(empty)
    learning = Segmenter(SegmenterConfig(method=method, freeze_background=False, learning_rate=0.1))
    learning.learn_background(empty)
    for f in frames:
        m_frozen, m_learning = frozen.step(f), learning.step(f)
    assert _iou(m_frozen, person) > 0.9
    assert _iou(m_learning, person) < 0.5


def test_running_model_without_a_background_clip():
    rng = np.random.default_rng(3)
    bg = _background(rng)
    seg = Segmenter()
    for _ in range(15):  # the empty scene first: the running model learns it
        assert not seg.step(_render(bg, np.zeros((H, W), bool), rng)).any()
    assert not seg.frozen and seg.background_frames == 0
    ious = [_iou(seg.step(_render(bg, p, rng)), p) for p in _walk(40)]
    assert min(ious) > 0.85, ious


def test_knn_method():
    rng = np.random.default_rng(4)
    bg = _background(rng)
    seg = Segmenter(SegmenterConfig(method='knn'))
    seg.learn_background(_render(bg, np.zeros((H, W), bool), rng) for _ in range(20))
    ious = [_iou(seg.step(_render(bg, p, rng)), p) for p in _walk(20)]
    assert min(ious) > 0.85, ious


def test_shadows_are_removed_when_detected_and_kept_otherwise():
    rng = np.random.default_rng(5)
    bg = _background(rng)
    empty = [_render(bg, np.zeros((H, W), bool), rng) for _ in range(20)]
    with_shadows, without = Segmenter(), Segmenter(SegmenterConfig(detect_shadows=False))
    with_shadows.learn_background(empty)
    without.learn_background(empty)
    for p in _walk(10):
        # A cast shadow on the floor behind the feet, touching them.
        ys, xs = np.nonzero(p)
        shadow = np.zeros((H, W), np.uint8)
        cv2.ellipse(shadow, (int(xs.max()) + 18, int(ys.max()) - 2), (26, 6), 0, 0, 360, 1, -1)
        shadow = shadow.astype(bool) & ~p
        frame = _render(bg, p, rng, shadow=shadow)
        a, b = with_shadows.step(frame), without.step(frame)
        assert (with_shadows.last_labels[shadow] == 127).mean() > 0.8
        assert (a & shadow).sum() < 0.05 * shadow.sum()
        assert _iou(a, p) > 0.9
        assert (b & shadow).sum() > 0.8 * shadow.sum()


def test_noise_blobs_are_dropped_and_nearby_parts_kept():
    rng = np.random.default_rng(6)
    bg = _background(rng)
    seg = Segmenter()
    seg.learn_background(_render(bg, np.zeros((H, W), bool), rng) for _ in range(20))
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
    # A gap open to the border (between the legs) is not a hole.
    legs = np.zeros((60, 60), bool)
    legs[10:60, 10:20] = True
    legs[10:60, 40:50] = True
    legs[10:20, 10:50] = True
    assert np.array_equal(fill_holes(legs), legs)


def test_deterministic():
    rng = np.random.default_rng(7)
    bg = _background(rng)
    empty = [_render(bg, np.zeros((H, W), bool), rng) for _ in range(10)]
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
    seg.learn_background(cv2.cvtColor(_render(bg, np.zeros((H, W), bool), rng), cv2.COLOR_BGR2GRAY)
                         for _ in range(15))
    p = _person(70)
    m = seg.step(cv2.cvtColor(_render(bg, p, rng), cv2.COLOR_BGR2GRAY))
    assert m.shape == (H, W) and m.dtype == bool
    assert _iou(m, p) > 0.85


def test_shape_and_dtype_errors():
    seg = Segmenter()
    with pytest.raises(ValueError, match='uint8'):
        seg.step(np.zeros((H, W, 3), np.float32))
    with pytest.raises(ValueError, match=r'\(H, W\) or \(H, W, 3\), got \(120, 160, 4\)'):
        seg.step(np.zeros((H, W, 4), np.uint8))
    with pytest.raises(ValueError, match='no frames'):
        seg.learn_background([])
    seg.learn_background([np.zeros((H, W, 3), np.uint8)] * 3)
    with pytest.raises(ValueError, match='image is 80x60 but the background model is 160x120'):
        seg.step(np.zeros((60, 80, 3), np.uint8))
    with pytest.raises(ValueError, match='background frame 1 is 80x60'):
        seg.learn_background([np.zeros((H, W, 3), np.uint8), np.zeros((60, 80, 3), np.uint8)])


def test_running_model_restarts_on_a_size_change():
    seg = Segmenter()
    seg.step(np.zeros((H, W, 3), np.uint8))
    assert seg.step(np.zeros((60, 80, 3), np.uint8)).shape == (60, 80)


@pytest.mark.parametrize(('field', 'value'), [
    ('method', 'gmm'), ('history', 0), ('history', 2.5), ('var_threshold', 0.0), ('var_threshold', math.nan),
    ('knn_dist2_threshold', -1.0), ('detect_shadows', 'yes'), ('shadow_threshold', 1.0),
    ('shadow_threshold', 0.0), ('learning_rate', 2.0), ('learning_rate', -0.5),
    ('background_learning_rate', math.inf), ('freeze_background', 1), ('blur_px', 4), ('open_px', -1),
    ('close_px', 6), ('min_area_fraction', 1.5), ('part_area_fraction', -0.1),
    ('part_margin_fraction', math.nan), ('max_hole_fraction', 2.0),
])
def test_config_validation_names_the_value(field, value):
    with pytest.raises(ConfigError, match=field):
        SegmenterConfig(**{field: value})


def test_config_defaults_are_valid_and_accept_edges():
    SegmenterConfig()
    SegmenterConfig(learning_rate=0.0, background_learning_rate=1.0, open_px=0, close_px=1, blur_px=5,
                    max_hole_fraction=0.0, method='knn')
