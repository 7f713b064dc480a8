"""Tests of the synthetic walks and their rendering."""

import itertools
import math

import numpy as np
import pytest

from gait_common.camera import CameraModel
from gait_fitter.kinematics import forward_kinematics
from gait_fitter.render import SilhouetteRenderer
from gait_sim.synthesis import render_frames, synthesize_walk


@pytest.fixture(scope='module', params=[1, -1], ids=['right', 'left'])
def walk(request):
    return synthesize_walk(n_frames=90, fps=30.0, height_m=1.7, cadence_steps_per_min=105, kappa=1.1,
                           direction=request.param, depth_y_m=5.0, start_phase=0.13)


def test_stance_foot_does_not_slide(walk):
    sk = forward_kinematics(walk.poses, walk.body)
    assert len(walk.footprints) >= 5
    for fp in walk.footprints:
        if fp.first_frame < 0:
            continue
        sole = sk[f'{fp.side}_sole'][fp.first_frame:fp.last_frame + 1]
        np.testing.assert_allclose(sole[:, :2], np.broadcast_to(fp.xy, sole[:, :2].shape), atol=1e-9)
        assert np.all(walk.stance_side[fp.first_frame:fp.last_frame + 1] == fp.side)
        # Planted: on the floor except for the heel-rise-like lift at the end of the stance.
        assert np.all(sole[:, 2] > -1e-9) and np.all(sole[:, 2] < 0.04)


def test_lowest_sole_on_floor(walk):
    sk = forward_kinematics(walk.poses, walk.body)
    lowest = np.minimum(sk['l_sole'][:, 2], sk['r_sole'][:, 2])
    np.testing.assert_allclose(lowest, 0.0, atol=1e-9)
    # Continuous torso height (no jumps at the pivot switch).
    assert np.abs(np.diff(walk.poses[:, 2])).max() < 0.02


def test_stance_mode_keeps_the_stance_sole_on_the_floor():
    w = synthesize_walk(n_frames=40, ground_contact='stance')
    sk = forward_kinematics(w.poses, w.body)
    z = np.where(w.stance_side == 'l', sk['l_sole'][:, 2], sk['r_sole'][:, 2])
    np.testing.assert_allclose(z, 0.0, atol=1e-9)


def test_key_frames_have_max_hip_separation(walk):
    sep = np.abs(walk.poses[:, 4] - walk.poses[:, 5])
    half = walk.half_period_s * walk.fps
    assert len(walk.key_frame_indices) >= 4
    for k, side, ph in zip(walk.key_frame_indices, walk.key_frame_sides, walk.key_frame_phases, strict=True):
        lo, hi = max(0, int(k - half / 2)), min(walk.n_frames, int(k + half / 2) + 1)
        assert abs(int(np.argmax(sep[lo:hi])) + lo - k) <= 1
        assert abs(walk.phases[k] - ph) <= 0.5 / (2 * half) + 1e-9
        lead = walk.poses[k, 4] if side == 'l' else walk.poses[k, 5]
        trail = walk.poses[k, 5] if side == 'l' else walk.poses[k, 4]
        assert lead > 0 > trail
    assert all(a != b for a, b in itertools.pairwise(walk.key_frame_sides))


def test_steady_progression_and_footprint_spacing(walk):
    x = walk.poses[:, 0] * walk.direction
    assert np.all(np.diff(x) > 0)
    assert walk.poses[0, 3] == (0.0 if walk.direction == 1 else math.pi)
    step = walk.motion.step_for_kappa(1.1, walk.body)
    xs = np.array([fp.xy[0] for fp in walk.footprints]) * walk.direction
    np.testing.assert_allclose(np.diff(xs), step, rtol=1e-9)
    assert walk.speed_mps == pytest.approx(step / walk.half_period_s, rel=0.03)
    for fp in walk.footprints:
        left_y = 5.0 + walk.direction * walk.body.hip_width_m / 2
        assert fp.xy[1] == pytest.approx(left_y if fp.side == 'l' else 10.0 - left_y)
    assert all(a.side != b.side for a, b in itertools.pairwise(walk.footprints))
    assert abs(walk.poses[:, 0].mean()) < step  # centred on x = 0 by default


def test_rhythm_and_phases():
    w = synthesize_walk(n_frames=50, fps=25.0, half_period_s=0.5)
    np.testing.assert_allclose(np.diff(w.phases), 1 / 25.0)
    np.testing.assert_array_equal(w.key_frame_indices, [0, 12, 25, 38])  # 12.5 rounds to even
    np.testing.assert_array_equal(w.key_frame_sides, ['r', 'l', 'r', 'l'])
    assert synthesize_walk(n_frames=3, cadence_steps_per_min=120).half_period_s == pytest.approx(0.5)
    with pytest.raises(ValueError, match='not both'):
        synthesize_walk(n_frames=3, cadence_steps_per_min=100, half_period_s=0.5)
    with pytest.raises(ValueError, match='direction'):
        synthesize_walk(n_frames=3, direction=0)
    with pytest.raises(ValueError, match='n_frames'):
        synthesize_walk(n_frames=0)


def test_render_frames_deterministic_and_masks_exact():
    w = synthesize_walk(n_frames=12, depth_y_m=5.0, start_x_m=-0.3)
    cam = CameraModel.default(160, 120)
    a = list(render_frames(w, cam, rng_seed=7))
    b = list(render_frames(w, cam, rng_seed=7))
    c = next(iter(render_frames(w, cam, rng_seed=8)))
    assert len(a) == 12
    r = SilhouetteRenderer(w.body, cam)
    for (img1, m1), (img2, _m2), pose in zip(a, b, w.poses, strict=True):
        assert img1.shape == (120, 160, 3) and img1.dtype == np.uint8 and m1.dtype == bool
        np.testing.assert_array_equal(img1, img2)
        np.testing.assert_array_equal(m1, r.render(pose))
    assert not np.array_equal(a[0][0], c[0])
    # Static background: pixels outside both masks are identical across frames.
    out = ~(a[0][1] | a[-1][1])
    np.testing.assert_array_equal(a[0][0][out], a[-1][0][out])
    # Textured body: the walker is not a flat fill.
    body_px = a[0][0][a[0][1]]
    assert body_px.std(axis=0).max() > 10


def test_render_frames_untextured():
    w = synthesize_walk(n_frames=2)
    img, mask = next(iter(render_frames(w, CameraModel.default(160, 120), textured=False)))
    assert np.all(img[~mask] == 128) and mask.any()
