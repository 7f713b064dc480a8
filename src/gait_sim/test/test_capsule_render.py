"""gait_sim.capsule_render: exact sagittal truth under other proportions, planted feet, key frames, the drawing.

The synthetic cases build a skeleton walk from known angles and need no data; the ``data`` cases use
``../shared/data/deepmimic_walk`` and skip when it is absent.
"""

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from gait_common.camera import CameraModel
from gait_sim import capsule_render as cr

DATA = Path(__file__).resolve().parents[3].parent / 'shared' / 'data' / 'deepmimic_walk'
needs_data = pytest.mark.skipif(not (DATA / 'humanoid3d_walk.txt').is_file(),
                                reason=f'DeepMimic walk data not found at {DATA} (optional real-data tests)')
N = 60


@dataclass
class _Walk:
    """The parts of gait_sim.mocap.MocapWalk that capsule_walk reads."""

    points: dict
    poses: np.ndarray
    fps: float = 30.0
    source: str = 'made up'


def made_up_walk(heading: float = 0.3) -> tuple[_Walk, np.ndarray]:
    """A skeleton whose sagittal angles are known (LIMB order), walking along ``heading``, with a lateral lean."""
    t = np.arange(N) / 30.0
    w = 2 * math.pi / 1.1
    ang = np.column_stack([0.4 * np.sin(w * t), -0.4 * np.sin(w * t), 0.5 + 0.4 * np.sin(w * t + 1),
                           0.5 - 0.4 * np.sin(w * t + 1), -0.3 * np.sin(w * t), 0.3 * np.sin(w * t),
                           0.4 + 0.1 * np.cos(w * t), 0.4 - 0.1 * np.cos(w * t)])
    h = np.array([math.cos(heading), math.sin(heading), 0.0])
    left = np.array([-math.sin(heading), math.cos(heading), 0.0])
    up = np.array([0.0, 0.0, 1.0])

    def seg(a):  # unit vector at sagittal angle a (from the downward vertical, + ahead), (N, 3)
        return np.sin(a)[:, None] * h + (-np.cos(a))[:, None] * up

    root = np.outer(1.2 * t, h) + np.array([0.0, 0.0, 0.9])
    P = {'root': root, 'chest': root + 0.25 * up, 'neck': root + 0.5 * up, 'head': root + 0.62 * up}
    for k, (s, sign) in enumerate((('l', 1), ('r', -1))):
        hip = root + sign * 0.09 * left
        knee = hip + 0.42 * seg(ang[:, k])
        ankle = knee + 0.41 * seg(ang[:, k] - ang[:, 2 + k])
        sh = root + 0.48 * up + sign * (0.18 * left + 0.01 * up)
        el = sh + 0.28 * seg(ang[:, 4 + k])
        wr = el + 0.26 * seg(ang[:, 4 + k] + ang[:, 6 + k])
        P.update({f'{s}_hip': hip, f'{s}_knee': knee, f'{s}_ankle': ankle, f'{s}_heel': ankle + [0, 0, -0.06] - 0.05 * h,
                  f'{s}_toe': ankle + [0, 0, -0.08] + 0.13 * h, f'{s}_shoulder': sh, f'{s}_elbow': el, f'{s}_wrist': wr})
    poses = np.zeros((N, 12))
    poses[:, 3] = heading
    poses[:, 4:] = ang
    return _Walk(P, poses), ang


def test_sagittal_angles_recover_known_angles():
    walk, ang = made_up_walk()
    np.testing.assert_allclose(cr.sagittal_angles(walk.points, walk.poses[:, 3]), ang, atol=1e-9)


@pytest.mark.parametrize('direction', [1, -1])
def test_other_proportions_keep_the_angles_exact(direction):
    walk, ang = made_up_walk()
    body = cr.CapsuleBody(height_m=1.62, thigh_scale=1.1, shank_scale=0.9, trunk_scale=1.05, upper_arm_scale=0.9,
                          forearm_scale=1.1)
    cw = cr.capsule_walk(walk, body, direction=direction, depth_y_m=4.0)
    np.testing.assert_allclose(cw.angles, ang, atol=1e-9)
    np.testing.assert_allclose(cw.angles, cr.sagittal_angles(cw.points, cw.heading), atol=1e-12)
    # Turned onto the image axis, toward +x or -x, at the depth asked for, feet on the floor.
    np.testing.assert_allclose(np.cos(cw.heading), direction, atol=1e-9)
    assert np.sign(cw.points['root'][-1, 0] - cw.points['root'][0, 0]) == direction
    assert np.mean(cw.points['root'][:, 1]) == pytest.approx(4.0)
    low = np.minimum.reduce([cw.points[f'{s}_{p}'][:, 2] for s in 'lr' for p in ('heel', 'toe')])
    assert np.percentile(low, 5) == pytest.approx(0.0, abs=1e-9)
    # Segment lengths scaled as asked (thigh 0.42 x 1.1, upper arm 0.28 x 0.9, before the overall scale).
    thigh = np.linalg.norm(cw.points['l_knee'] - cw.points['l_hip'], axis=1)
    upper = np.linalg.norm(cw.points['l_elbow'] - cw.points['l_shoulder'], axis=1)
    assert np.allclose(thigh / upper, (0.42 * 1.1) / (0.28 * 0.9))


def test_body_validation():
    with pytest.raises(ValueError, match='thigh_scale'):
        cr.CapsuleBody(thigh_scale=0.0)
    with pytest.raises(ValueError, match='shank_radius_m'):
        cr.CapsuleBody(shank_radius_m=(0.05,))
    walk, _ = made_up_walk()
    with pytest.raises(ValueError, match='direction'):
        cr.capsule_walk(walk, direction=0)
    del walk.points['l_toe']
    with pytest.raises(ValueError, match='l_toe'):
        cr.capsule_walk(walk)


def test_drawing_mask_is_the_figure_and_nothing_else():
    walk, _ = made_up_walk()
    cam = CameraModel.default(320, 240)
    cw = cr.capsule_walk(walk, cr.CapsuleBody(height_m=1.7), depth_y_m=6.0)
    bg = cr.make_background(cam, rng_seed=4)
    frames = list(cr.render_capsule_frames(cw, cam, noise_sigma=0.0, background=bg))
    assert len(frames) == N
    for img, mask in frames[::10]:
        assert img.shape == (240, 320, 3) and img.dtype == np.uint8 and mask.dtype == bool
        assert np.array_equal(img[~mask], bg[~mask])  # nothing drawn outside the mask
        assert np.mean(np.any(img[mask] != bg[mask], axis=1)) > 0.95  # the figure covers the mask
        ys = np.flatnonzero(mask.any(axis=1))
        # About the standing height at the depth (the walker is a little shorter while walking).
        assert 0.85 < (ys[-1] - ys[0] + 1) / (cam.K[1, 1] * 1.7 / 6.0) < 1.05
    # Deterministic for a seed; noise only changes the colour frame.
    img2, mask2 = next(cr.render_capsule_frames(cw, cam, noise_sigma=2.0, background=bg, rng_seed=0))
    assert np.array_equal(mask2, frames[0][1]) and not np.array_equal(img2, frames[0][0])
    img3, _ = next(cr.render_capsule_frames(cw, cam, noise_sigma=2.0, background=bg, rng_seed=0))
    assert np.array_equal(img2, img3)
    with pytest.raises(ValueError, match='background'):
        next(cr.render_capsule_frames(cw, cam, background=np.zeros((10, 10, 3), np.uint8)))


@pytest.fixture(scope='module')
def dm_walk():
    from gait_sim.mocap import load_deepmimic, resample

    return resample(load_deepmimic(DATA / 'humanoid3d_walk.txt', loop_cycles=3), 30.0)


@needs_data
def test_deepmimic_in_capsules_keeps_the_angles_and_the_planted_feet(dm_walk):
    body = cr.CapsuleBody(height_m=1.8, thigh_scale=1.06, shank_scale=0.94)
    cw = cr.capsule_walk(dm_walk, body, direction=-1, depth_y_m=5.0)
    np.testing.assert_allclose(cw.angles, dm_walk.angles, atol=1e-9)
    # A foot in single support stays where it is (the re-planting), as in the capture.
    c = cr.contacts(cw)
    mid = np.stack([(cw.points[f'{s}_heel'] + cw.points[f'{s}_toe']) / 2 for s in 'lr'], axis=1)
    for k in range(2):
        single = c[:, k] & ~c[:, 1 - k]
        both = single[1:] & single[:-1]
        slide = np.linalg.norm(np.diff(mid[:, k, :2], axis=0), axis=1)[both]
        assert both.sum() > 10 and np.median(slide) < 0.01, np.median(slide)


@needs_data
def test_deepmimic_key_frames_and_footprints(dm_walk):
    cam = CameraModel(np.array([[600.0, 0, 320], [0, 600.0, 240], [0, 0, 1]]), 640, 480)
    cw = cr.capsule_walk(dm_walk, cr.CapsuleBody(), direction=1, depth_y_m=6.0)
    keys, dontcare = cr.key_frames(cw)
    c = cr.contacts(cw)
    assert len(keys) >= 4 and all(c[k].all() for k in keys)  # double support at each key frame
    gaps = np.diff(keys)
    half = dm_walk.cycle_period_s * 30.0 / 2
    assert np.all(np.abs(gaps - half) <= 1.5), (gaps, half)
    assert all(k in (0, cw.n_frames - 1) or c[k].all() for k in dontcare)
    prints = cr.footprints(cw, cam)
    assert len(prints) >= len(keys) - 1
    assert [p['foot'] for p in prints] == [('l', 'r')[(i + (prints[0]['foot'] == 'r')) % 2] for i in range(len(prints))]
    xs = [p['x'] for p in prints]
    assert np.all(np.diff(xs) > 0)  # right-going: each footprint right of the previous one
    # Near the floor row of the camera at the walking depth.
    floor_row = cam.project(np.array([0.0, 6.0, 0.0]))[0][1]
    assert all(abs(p['y'] - floor_row) < 25 for p in prints), (floor_row, [p['y'] for p in prints])
