"""Tests of corner selection, KLT tracking, stabilisation and the head trajectory on synthetic video."""

from __future__ import annotations

import itertools
import math
import os
import sys

import cv2
import numpy as np
import pytest

from gait_common.errors import ConfigError
from gait_tracker.tracking import (
    FeatureTracker,
    TrackerConfig,
    TrackerOutput,
    _apply_h,
    _dilate,
    corner_strength,
    select_corners,
)

sys.path.insert(0, os.path.dirname(__file__))
from synthetic_video import Walker, render  # noqa: E402

DAVIS = os.path.join(os.path.dirname(__file__), '..', '..', '..', '..', 'shared', 'data', 'davis_lucia')


def run(cfg: Walker, tracker_cfg: TrackerConfig | None = None, *, use_mask: bool = True):
    frames, masks, truth = render(cfg)
    tr = FeatureTracker(tracker_cfg)
    outs = [tr.step(g, m if use_mask else None) for g, m in zip(frames, masks, strict=True)]
    return outs, truth, frames, masks


def traj_error(outs: list[TrackerOutput], truth: dict) -> np.ndarray:
    """Trajectory y minus the true head y, with the (arbitrary) constant offset removed."""
    y = np.array([o.trajectory_xy[1] for o in outs])
    e = y - truth['head_y']
    return e - np.nanmedian(e)


# -- configuration ---------------------------------------------------------------------------------

@pytest.mark.parametrize(('field', 'value'), [
    ('gradient_sigma_px', 0.0), ('window_px', 4), ('window_px', 0), ('min_singular', 1.5),
    ('min_singular', math.nan), ('min_singular_abs', -1.0), ('tiles', (0, 2)), ('tiles', (2,)),
    ('tiles', 'ab'), ('max_corners_per_tile', 0), ('min_distance_px', -1.0), ('mask_dilate_px', -1),
    ('max_background_corners', -1), ('redetect_fraction', 1.5), ('redetect_min_tracks', -1),
    ('klt_window_px', 4), ('klt_window_px', 1), ('klt_levels', 9), ('klt_iterations', 0),
    ('fb_max_px', 0.0), ('static_frames', 0), ('static_px', -0.1), ('stabilize', 'yes'),
    ('ransac_px', 0.0), ('min_background_points', 3), ('still_px', math.inf), ('head_fraction', 0.0),
    ('head_fraction', 1.5), ('mode', 'median'), ('max_corners_per_tile', 2.5), ('max_height_px', 32),
    ('max_height_px', -1),
])
def test_config_rejects_bad_values(field, value):
    with pytest.raises(ConfigError, match=field):
        TrackerConfig(**{field: value})


def test_config_defaults_follow_the_paper():
    c = TrackerConfig()
    assert (c.window_px, c.min_singular, c.tiles) == (5, 0.05, (2, 2))
    assert TrackerConfig(tiles=[3, 1]).tiles == (3, 1)


# -- corner strength and selection ----------------------------------------------------------------

def test_gradient_scale_is_intensity_per_pixel():
    """A ramp of slope a (image in [0, 1]) has Ix = a, so G = [[a^2, 0], [0, 0]] and lambda_min = 0."""
    x = np.tile(np.arange(64, dtype=np.float32) * 0.01, (64, 1))
    xy = x + x.T * 0.5  # Ix = 0.01, Iy = 0.005: still rank one
    lam = corner_strength(xy, sigma=1.0, window_px=5)
    assert np.abs(lam[10:-10, 10:-10]).max() < 1e-9
    # Two perpendicular sinusoid gratings: both gradient directions, lambda_min > 0.
    yy, xx = np.mgrid[:64, :64].astype(np.float32)
    img = 0.5 + 0.25 * np.sin(xx / 3.0) + 0.25 * np.sin(yy / 3.0)
    assert corner_strength(img)[20:-20, 20:-20].min() > 1e-5


def test_corner_strength_peaks_at_corners_not_edges():
    img = np.zeros((60, 60), np.uint8)
    img[20:40, 20:40] = 255
    lam = corner_strength(img)
    corners = [lam[20, 20], lam[20, 39], lam[39, 20], lam[39, 39]]
    assert min(corners) > 20 * lam[30, 20]  # mid-edge
    assert lam[30, 30] == 0.0 and lam[5, 5] == 0.0  # flat
    with pytest.raises(ValueError, match=r'\(H, W\)'):
        corner_strength(np.zeros((4, 4, 3)))


def test_select_corners_square():
    img = np.zeros((60, 60), np.uint8)
    img[20:40, 20:40] = 255
    pts = select_corners(corner_strength(img), tiles=(1, 1))
    assert len(pts) == 4
    for p in pts:
        assert min(np.hypot(*(p - c)) for c in [(20, 20), (39, 20), (20, 39), (39, 39)]) <= 2.5


def test_select_corners_region_distance_tiles_exclude():
    rng = np.random.default_rng(0)
    img = cv2.GaussianBlur(rng.uniform(0, 255, (120, 160)).astype(np.float32), (0, 0), 1.5)
    s = corner_strength(img / 255.0)
    region = np.zeros(s.shape, bool)
    region[20:100, 30:130] = True
    pts = select_corners(s, region, tiles=(2, 2), max_per_tile=10, min_distance_px=6.0)
    assert 0 < len(pts) <= 40
    assert region[pts[:, 1].astype(int), pts[:, 0].astype(int)].all()
    d = np.hypot(*(pts[:, None, :] - pts[None, :, :]).transpose(2, 0, 1))
    assert d[np.triu_indices(len(pts), 1)].min() >= 6.0
    for ti in range(2):
        for tj in range(2):
            inside = ((pts[:, 1] >= 60 * ti) & (pts[:, 1] < 60 * (ti + 1))
                      & (pts[:, 0] >= 80 * tj) & (pts[:, 0] < 80 * (tj + 1)))
            assert inside.sum() <= 10
    again = select_corners(s, region, tiles=(2, 2), max_per_tile=10, min_distance_px=6.0, exclude=pts)
    if len(again):
        assert np.hypot(*(again[:, None, :] - pts[None, :, :]).transpose(2, 0, 1)).min() >= 6.0
    np.testing.assert_array_equal(pts, select_corners(s, region, tiles=(2, 2), max_per_tile=10,
                                                      min_distance_px=6.0))


def test_relative_threshold_is_needed_on_real_scale():
    """The paper's 0.05 as an absolute threshold finds no corner on a strongly textured image."""
    rng = np.random.default_rng(1)
    img = cv2.GaussianBlur(rng.uniform(0, 255, (120, 160)).astype(np.float32), (0, 0), 1.5)
    s = corner_strength(img.astype(np.uint8))
    assert len(select_corners(s, min_singular=0.0, min_singular_abs=0.05)) == 0
    assert len(select_corners(s)) > 50


# -- tracking on synthetic walks ---------------------------------------------------------------------

@pytest.mark.parametrize('vx', [1.5, -2.0])
def test_trajectory_follows_head_bob(vx):
    outs, truth, _, _ = run(Walker(vx=vx, n_frames=90))
    e = traj_error(outs, truth)
    assert not np.isnan(e).any()
    assert np.sqrt(np.mean(e**2)) < 0.35 and np.abs(e).max() < 1.0
    for o in outs:
        np.testing.assert_allclose(o.homography, np.eye(3))
        assert o.n_head == int(o.head.sum()) >= 3
        assert o.points.dtype == np.float32 and o.ids.dtype == np.int64 and o.ages.dtype == np.int32
        assert o.points.shape == (len(o.ids), 2) and o.static.shape == o.head.shape == o.ids.shape


def test_head_tracks_are_in_the_top_of_the_mask():
    outs, _, _, masks = run(Walker(n_frames=40))
    for o, m in zip(outs, masks, strict=True):
        ys = np.nonzero(m)[0]
        limit = ys.min() + 0.25 * (ys.max() - ys.min() + 1)
        assert (o.points[o.head, 1] <= limit + 1e-6).all()


def test_background_is_static_person_is_not():
    outs, _, _, masks = run(Walker(n_frames=40))
    o, m = outs[-1], masks[-1]
    far = cv2.dilate(m.astype(np.uint8), np.ones((15, 15), np.uint8)) == 0
    xi, yi = o.points[:, 0].astype(int), o.points[:, 1].astype(int)
    bg = far[yi, xi] & (o.ages >= 4)
    assert bg.sum() > 50 and o.static[bg].mean() > 0.95
    assert not o.static[o.head].any()


def test_ids_stable_and_ages_count_frames():
    outs, _, _, _ = run(Walker(n_frames=30))
    for a, b in itertools.pairwise(outs):
        common, ia, ib = np.intersect1d(a.ids, b.ids, return_indices=True)
        assert len(common) > 0
        np.testing.assert_array_equal(b.ages[ib], a.ages[ia] + 1)
        assert (np.linalg.norm(b.points[ib] - a.points[ia], axis=1) < 6).all()
        new = np.setdiff1d(b.ids, a.ids)
        assert (b.ages[np.isin(b.ids, new)] == 0).all()
        assert new.size == 0 or new.min() > a.ids.max()


@pytest.mark.parametrize('pan', [(1.5, 0.4), (-1.0, 0.0)])
def test_panning_camera_homography_and_static_points(pan):
    outs, truth, _, masks = run(Walker(n_frames=70, pan=pan, vx=1.0))
    C = np.array([[160.0, 120.0], [0.0, 0.0], [319.0, 239.0]])
    for o, Ht in zip(outs, truth['H'], strict=True):
        err = np.abs(_apply_h(o.homography, C) - _apply_h(Ht, C)).max(axis=1)
        assert err[0] < 0.3 and err[1:].max() < 1.5
    o, m = outs[-1], masks[-1]
    far = cv2.dilate(m.astype(np.uint8), np.ones((15, 15), np.uint8)) == 0
    bg = far[o.points[:, 1].astype(int), o.points[:, 0].astype(int)] & (o.ages >= 4)
    assert bg.sum() > 30 and o.static[bg].mean() > 0.9
    e = traj_error(outs, truth)
    assert np.sqrt(np.mean(e**2)) < 0.4


def test_without_stabilisation_a_pan_is_not_compensated():
    """Negative control: stabilize=False gives the identity, so the background is not static."""
    outs, _, _, masks = run(Walker(n_frames=30, pan=(1.5, 0.0)), TrackerConfig(stabilize=False))
    o, m = outs[-1], masks[-1]
    np.testing.assert_array_equal(o.homography, np.eye(3))
    far = cv2.dilate(m.astype(np.uint8), np.ones((15, 15), np.uint8)) == 0
    bg = far[o.points[:, 1].astype(int), o.points[:, 0].astype(int)] & (o.ages >= 4)
    assert o.static[bg].mean() < 0.1


def test_no_mask_uses_topmost_moving_tracks():
    outs, truth, _, _ = run(Walker(n_frames=80), use_mask=False)
    e = traj_error(outs, truth)
    # The first static_frames frames cannot tell moving tracks yet.
    assert np.isnan(e[:4]).all() and not np.isnan(e[4:]).any()
    assert np.sqrt(np.nanmean(e**2)) < 0.35


def test_no_mask_panning_camera():
    outs, truth, _, _ = run(Walker(n_frames=60, pan=(1.0, 0.3)), use_mask=False)
    C = np.array([[160.0, 120.0]])
    for o, Ht in zip(outs, truth['H'], strict=True):
        assert np.abs(_apply_h(o.homography, C) - _apply_h(Ht, C)).max() < 0.3
    assert np.sqrt(np.nanmean(traj_error(outs, truth) ** 2)) < 0.4


def test_carried_object_does_not_disturb_the_trajectory():
    outs, truth, _, _ = run(Walker(n_frames=80, carried=True, half_period=9))
    assert np.sqrt(np.mean(traj_error(outs, truth) ** 2)) < 0.35


def test_single_mode_follows_one_track_without_jumps():
    outs, truth, _, _ = run(Walker(n_frames=80), TrackerConfig(mode='single'))
    e = traj_error(outs, truth)
    assert not np.isnan(e).any() and np.abs(e).max() < 1.0
    assert all(o.n_head == 1 for o in outs)


def test_head_tracks_dying_do_not_make_the_trajectory_jump():
    """Re-texture the head at one frame: every head track dies, new ones take over, no jump."""
    w = Walker(n_frames=60, amp=0.0, vx=1.0)
    frames, masks, truth = render(w)
    rng = np.random.default_rng(7)
    for t in range(30, 60):  # a new head texture from frame 30 on (same place, same motion)
        m = masks[t]
        ys, xs = np.nonzero(m)
        top = ys.min()
        head = m.copy()
        head[top + 24:] = False
        tex = cv2.GaussianBlur(np.random.default_rng(100 + 0).uniform(0, 255, m.shape).astype(np.float32),
                               (0, 0), 1.0)
        f = frames[t].astype(np.float32)
        shift = np.float32([[1, 0, t * 1.0], [0, 1, 0]])
        tex_t = cv2.warpAffine(tex, shift, (m.shape[1], m.shape[0]), borderMode=cv2.BORDER_WRAP)
        f[head] = tex_t[head] + rng.normal(0, 1.0, int(head.sum()))
        frames[t] = np.clip(f, 0, 255).astype(np.uint8)
    tr = FeatureTracker()
    outs = [tr.step(g, m) for g, m in zip(frames, masks, strict=True)]
    y = np.array([o.trajectory_xy[1] for o in outs])
    heads_29 = set(outs[29].ids[outs[29].head])
    heads_31 = set(outs[31].ids[outs[31].head])
    assert len(heads_29 & heads_31) <= len(heads_29) // 2  # most head tracks were replaced
    assert np.nanmax(np.abs(np.diff(y))) < 0.6  # amp = 0: the trajectory is flat, no jump


# -- degenerate sequences ---------------------------------------------------------------------------

def test_no_person_empty_masks():
    frames, masks, _ = render(Walker(n_frames=20, present=(0, 0)))
    tr = FeatureTracker()
    for g, m in zip(frames, masks, strict=True):
        assert not m.any()
        o = tr.step(g, m)
        assert o.n_head == 0 and np.isnan(o.trajectory_xy).all()
        np.testing.assert_allclose(o.homography, np.eye(3))


def test_person_entering_and_leaving():
    outs, truth, _, _ = run(Walker(n_frames=70, present=(15, 55)))
    valid = np.array([np.isfinite(o.trajectory_xy[1]) for o in outs])
    assert not valid[:15].any() and not valid[55:].any()
    assert valid[15:55].mean() > 0.95
    e = traj_error(outs, truth)
    assert np.sqrt(np.nanmean(e[16:55] ** 2)) < 0.4


def test_standing_person_flat_trajectory():
    outs, truth, _, _ = run(Walker(n_frames=40, vx=0.0, amp=0.0))
    y = np.array([o.trajectory_xy[1] for o in outs])
    assert np.isfinite(y).all() and np.ptp(y) < 0.5


def test_mask_gap_keeps_the_head_tracks():
    frames, masks, truth = render(Walker(n_frames=50))
    tr = FeatureTracker()
    outs = [tr.step(g, None if 20 <= i < 25 else m) for i, (g, m) in enumerate(zip(frames, masks, strict=True))]
    e = traj_error(outs, truth)
    assert not np.isnan(e).any() and np.abs(e).max() < 1.0


def test_size_change_resets_and_input_checks():
    frames, masks, _ = render(Walker(n_frames=5))
    tr = FeatureTracker()
    for g, m in zip(frames, masks, strict=True):
        o = tr.step(g, m)
    assert o.frame_index == 4
    last_id = int(o.ids.max())
    small = cv2.resize(frames[0], (160, 120))
    o2 = tr.step(small, None)
    assert o2.frame_index == 0 and (o2.ages == 0).all() and int(o2.ids.min()) > last_id
    with pytest.raises(ValueError, match='uint8'):
        tr.step(frames[0].astype(np.float32))
    with pytest.raises(ValueError, match='mask must have shape'):
        tr.step(small, masks[0])
    tr.reset()
    assert tr.step(frames[0], masks[0]).frame_index == 0


def test_deterministic():
    frames, masks, _ = render(Walker(n_frames=30, pan=(1.0, 0.2)))
    t1, t2 = FeatureTracker(), FeatureTracker()
    for g, m in zip(frames, masks, strict=True):
        a, b = t1.step(g, m), t2.step(g, m)
        np.testing.assert_array_equal(a.points, b.points)
        np.testing.assert_array_equal(a.ids, b.ids)
        np.testing.assert_array_equal(a.homography, b.homography)
        np.testing.assert_array_equal(a.trajectory_xy, b.trajectory_xy)


def test_memory_bounded():
    cfg = TrackerConfig(max_corners_per_tile=20, max_background_corners=30)
    frames, masks, _ = render(Walker(n_frames=60))
    tr = FeatureTracker(cfg)
    for g, m in zip(frames, masks, strict=True):
        o = tr.step(g, m)
        assert len(o.ids) <= 4 * 20 + 30


# -- end to end with the event detector -------------------------------------------------------------

@pytest.mark.parametrize(('half_period', 'vx', 'pan'), [(9, 2.0, (0.0, 0.0)), (14, -1.5, (0.0, 0.0)),
                                                       (20, 1.0, (1.2, 0.3))])
def test_key_frames_from_video_within_one_frame(half_period, vx, pan):
    events_mod = pytest.importorskip('gait_keyframes.events')
    w = Walker(n_frames=110, half_period=half_period, vx=vx, pan=pan, amp=3.0, t0=6.0)
    outs, _, _, _ = run(w)
    det = events_mod.GaitEventDetector()
    events = []
    for i, o in enumerate(outs):
        events += det.step(i, i * 33_333_333, float(o.trajectory_xy[1]))
    keys = np.array([e.frame_index for e in events if e.kind == 'key_frame'])
    truth = w.key_frames()
    expected = truth[(truth >= 4) & (truth <= 110 - 1 - det.lag_frames)]
    assert len(keys) == len(expected)
    for k in expected:
        assert np.min(np.abs(keys - k)) <= 1


# -- real data (optional) ---------------------------------------------------------------------------

@pytest.mark.data
@pytest.mark.skipif(not os.path.isdir(DAVIS), reason='DAVIS lucia not found in ../shared/data')
def test_davis_lucia_runs_and_gives_a_periodic_trajectory():
    tr = FeatureTracker()
    ys = []
    for i in range(70):
        g = cv2.imread(os.path.join(DAVIS, 'JPEGImages', f'{i:05d}.jpg'), cv2.IMREAD_GRAYSCALE)
        m = cv2.imread(os.path.join(DAVIS, 'Annotations', f'{i:05d}.png'), cv2.IMREAD_GRAYSCALE) > 127
        o = tr.step(g, m)
        assert o.n_head >= 5
        ys.append(o.trajectory_xy[1])
    # The camera pans right to follow her: the reference x of the image centre grows.
    assert o.homography[0, 2] > 300
    ys = np.asarray(ys)
    detr = ys - np.convolve(ys, np.ones(15) / 15, mode='same')
    assert np.ptp(detr[10:-10]) > 4  # a visible bob


@pytest.mark.parametrize('pan', [(0.0, 0.0), (1.2, 0.3)])
def test_working_resolution_gives_image_pixel_outputs(pan):
    """A 3x upscaled video tracked at the original height (max_height_px): points, trajectory and
    homography come back in the large image's pixels and match 3x the native run's (the cost stays that of
    the small image)."""
    frames, masks, truth = render(Walker(n_frames=40, pan=pan, vx=1.0))
    native = FeatureTracker(TrackerConfig(max_height_px=0))
    big = FeatureTracker(TrackerConfig(max_height_px=frames[0].shape[0]))
    S = np.diag([3.0, 3.0, 1.0])
    for g, m in zip(frames, masks, strict=True):
        G = cv2.resize(g, None, fx=3, fy=3, interpolation=cv2.INTER_NEAREST)  # area-downscales back exactly
        M = cv2.resize(m.astype(np.uint8), None, fx=3, fy=3, interpolation=cv2.INTER_NEAREST).astype(bool)
        a, b = native.step(g, m), big.step(G, M)
        assert np.array_equal(a.ids, b.ids)
        assert np.allclose(b.points, 3 * a.points, atol=0.3)
        assert np.allclose(b.trajectory_xy, 3 * a.trajectory_xy, atol=0.3, equal_nan=True)
        assert np.allclose(b.homography, S @ a.homography @ np.linalg.inv(S), atol=1e-3)
    # an image no taller than max_height_px is tracked as it is
    a = FeatureTracker(TrackerConfig()).step(frames[0], masks[0])
    b = FeatureTracker(TrackerConfig(max_height_px=0)).step(frames[0], masks[0])
    assert np.array_equal(a.points, b.points)


def test_working_resolution_checks_the_mask_size():
    g = np.zeros((720, 960), np.uint8)
    with pytest.raises(ValueError, match='mask must have shape'):
        FeatureTracker(TrackerConfig(max_height_px=240)).step(g, np.zeros((240, 320), bool))


def test_dilation_in_the_masks_box_equals_the_whole_frame_dilation():
    """``_dilate`` works in the mask's box grown by the radius: the same pixels as dilating the whole frame,
    masks touching the borders and empty masks included."""
    rng = np.random.default_rng(1)
    for trial in range(200):
        h, w = (int(v) for v in rng.integers(10, 80, 2))
        m = np.zeros((h, w), bool)
        for _ in range(int(rng.integers(0, 4))):
            y, x = int(rng.integers(0, h)), int(rng.integers(0, w))
            m[y:y + int(rng.integers(1, 20)), x:x + int(rng.integers(1, 20))] = True
        r = int(rng.integers(1, 12))
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
        assert np.array_equal(_dilate(m, r), cv2.dilate(m.astype(np.uint8), k) > 0), trial
