"""gait_eval.fit_score: joint RMSE with one left/right choice, key-frame and footprint matching, the true phase."""

import json
import math

import numpy as np
import pytest

from gait_eval import fit_score as fs

DEG = math.pi / 180


def test_score_poses_exact_swapped_and_offset():
    rng = np.random.default_rng(3)
    G = rng.normal(0.0, 0.4, (40, 8))
    r = fs.score_poses(G, G)
    assert not r['swapped'] and r['hip_knee'] == 0.0 and r['shoulder_elbow'] == 0.0
    # The whole sequence with left and right exchanged is scored as the same fit, flagged.
    r = fs.score_poses(fs.swap_sides(G), G)
    assert r['swapped'] and r['hip_knee'] == pytest.approx(0.0, abs=1e-9)
    # 2 deg on the left knee only: that column 2, the knee (l, r pooled) sqrt(2), hip+knee (4 columns) 1.
    P = G.copy()
    P[:, 2] += 2 * DEG
    r = fs.score_poses(P, G)
    assert r['rmse_columns']['l_knee'] == pytest.approx(2.0)
    assert r['rmse_columns']['r_knee'] == pytest.approx(0.0, abs=1e-9)
    assert r['rmse']['knee'] == pytest.approx(math.sqrt(2.0))
    assert r['hip_knee'] == pytest.approx(1.0)
    assert r['shoulder_elbow'] == pytest.approx(0.0, abs=1e-9)


def test_score_poses_leaves_out_unfitted_frames_and_missing_truth():
    G = np.zeros((10, 8))
    G[:, 4:] = np.nan  # no arm truth
    P = np.full((10, 8), 3 * DEG)
    P[:5] = np.nan  # five frames not fitted
    r = fs.score_poses(P, G)
    assert r['frames_scored'] == 5
    assert r['hip_knee'] == pytest.approx(3.0)
    assert math.isnan(r['shoulder_elbow']) and math.isnan(r['rmse']['elbow'])
    with pytest.raises(ValueError, match='shape'):
        fs.score_poses(np.zeros((3, 8)), np.zeros((4, 8)))


def test_one_left_right_choice_for_the_whole_sequence():
    # Half the frames swapped: the global choice cannot undo both halves, so the error stays.
    G = np.zeros((20, 8))
    G[:, 0], G[:, 1] = 0.3, -0.3
    P = G.copy()
    P[10:] = fs.swap_sides(G[10:])
    r = fs.score_poses(P, G)
    assert r['rmse']['hip'] == pytest.approx(math.degrees(0.6) / math.sqrt(2), rel=1e-6)


def test_match_key_frames_tolerance_dontcare_and_range():
    truth = [10, 27, 44]
    r = fs.match_key_frames([11, 25, 44], truth, tol=2)
    assert (r['tp'], r['fp'], r['fn'], r['f1']) == (3, 0, 0, 1.0)
    r = fs.match_key_frames([11, 24, 44], truth, tol=2)  # 24 is 3 frames off
    assert (r['tp'], r['fp'], r['fn']) == (2, 1, 1)
    assert r['f1'] == pytest.approx(2 / 3)
    # One detection cannot match two truths, nor two detections one truth.
    r = fs.match_key_frames([27, 28], truth, tol=2)
    assert (r['tp'], r['fp'], r['fn']) == (1, 1, 2)
    # A detection on a don't-care frame counts neither way; one outside lo..hi neither.
    r = fs.match_key_frames([10, 27, 44, 60, 2], truth, dontcare=[61], tol=2, lo=5, hi=70)
    assert (r['tp'], r['fp'], r['fn'], r['f1']) == (3, 0, 0, 1.0)
    r = fs.match_key_frames([], truth)
    assert r['f1'] == 0.0 and r['fn'] == 3


def test_match_footprints_by_frame_and_distance():
    truth = [{'frame': 10, 'x': 100.0, 'y': 300.0}, {'frame': 30, 'x': 200.0, 'y': 300.0}]
    found = [(12, 103.0, 304.0), (30, 260.0, 300.0)]  # the second is 60 px off: > 10 % of 200 px
    r = fs.match_footprints(found, truth, height_px=200.0)
    assert r['found'] == 1 and r['truth'] == 2 and r['published'] == 2
    assert r['error_px'] == pytest.approx(5.0)
    assert fs.match_footprints([(20, 100.0, 300.0)], truth, height_px=200.0)['found'] == 0


def _gt_file(tmp_path, angles, key_frames, **extra):
    n = angles.shape[0]
    joints = {'frames': list(range(n))}
    for k, name in enumerate(fs.LIMBS):
        if not np.isnan(angles[:, k]).all():
            joints[name] = angles[:, k].tolist()
    g = {'name': 'x', 'n_frames': n, 'person_frames': list(range(n)), 'key_frames': key_frames, 'joints': joints,
         **extra}
    p = tmp_path / 'gt.json'
    p.write_text(json.dumps(g))
    return p


def test_true_phase_and_prior_at_it(tmp_path):
    from gait_fitter.motion import MotionModel

    motion = MotionModel.default()
    n, half = 70, 16.5  # key frames every 16.5 frames (not whole: the truth keeps whole frames)
    keys = [int(round(5 + half * i)) for i in range(4)]
    phase_true = (np.arange(n) - 5) / (2 * half)
    gt = fs.load_ground_truth(_gt_file(tmp_path, motion.angles(phase_true), keys))
    ph = fs.true_phase(gt)
    assert ph[keys].tolist() == [0.0, 0.5, 1.0, 1.5]
    assert np.all(np.diff(ph) > 0)
    inside = slice(keys[0], keys[-1] + 1)  # between key frames: within half a frame's phase of the truth
    assert np.max(np.abs(ph - phase_true)[inside]) < 0.5 / (2 * half) + 1e-9
    assert np.max(np.abs(ph - phase_true)) < 0.05  # extrapolated with the nearest interval at the ends
    r = fs.prior_true_phase(gt, motion)
    assert r['hip_knee'] < 3.0 and r['shoulder_elbow'] < 3.0  # the phase error of whole-frame key frames
    # The other leg leading at the first key frame is the same prior with the sides exchanged.
    gt2 = fs.load_ground_truth(_gt_file(tmp_path, motion.angles(phase_true + 0.5), keys))
    assert fs.prior_true_phase(gt2, motion)['hip_knee'] == pytest.approx(r['hip_knee'], abs=1e-6)
    with pytest.raises(ValueError, match='2 key frames'):
        fs.true_phase(fs.load_ground_truth(_gt_file(tmp_path, motion.angles(phase_true), [5])))


def test_load_ground_truth_errors_and_missing_joints(tmp_path):
    p = tmp_path / 'gt.json'
    p.write_text('{"n_frames": 3}')
    with pytest.raises(ValueError, match='key_frames'):
        fs.load_ground_truth(p)
    with pytest.raises(ValueError, match='cannot read'):
        fs.load_ground_truth(tmp_path / 'absent.json')
    a = np.zeros((5, 8))
    a[:, 4:] = np.nan
    gt = fs.load_ground_truth(_gt_file(tmp_path, a, [1, 3]))
    assert gt.has == {'hip': True, 'knee': True, 'shoulder': False, 'elbow': False}
    assert gt.masks_dir is None


def test_phase_from_initial_contacts(tmp_path):
    from gait_fitter.motion import MotionModel

    motion = MotionModel.default()
    n = 60
    phase = (np.arange(n) - 4) / 34.0
    ds = np.zeros(n, int)
    for start in (0, 4, 21, 38, 55):  # the run at frame 0 is cut by the start: not a contact
        ds[start:start + 3] = 1
    keys = [5, 22, 39]  # maximal separation a frame after each contact
    gt = fs.load_ground_truth(_gt_file(tmp_path, motion.angles(phase), keys, double_support=ds.tolist()))
    assert gt.initial_contacts == [4, 21, 38, 55]
    ph = fs.true_phase(gt, at='contacts')
    assert ph[[4, 21, 38, 55]].tolist() == [0.0, 0.5, 1.0, 1.5]
    # The curves' own phase 0 is the contact: scored there, the prior is exact; a frame later, it is not.
    assert fs.prior_true_phase(gt, motion, at='contacts')['hip_knee'] < 1e-6
    assert fs.prior_true_phase(gt, motion, at='key_frames')['hip_knee'] > 1.0
    with pytest.raises(ValueError, match="'key_frames' or 'contacts'"):
        fs.true_phase(gt, at='heel')


def _scaled_walk(motion, phase, elbow_offset_deg=-6.0):
    """The motion model with every factor and offset away from the prior (the elbow offset added by hand)."""
    a = motion.angles(phase, hip_scale=1.1, knee_scale=0.9, shoulder_scale=1.3, elbow_scale=0.8,
                      hip_offset=math.radians(-3), knee_offset=math.radians(5), shoulder_offset=math.radians(4))
    a[:, 6:8] += math.radians(elbow_offset_deg)
    return a


def test_model_bound_recovers_scales_offsets_and_shift(tmp_path):
    from gait_fitter.motion import MotionModel

    motion = MotionModel.default()
    n, keys = 70, [5, 22, 39, 56]  # whole-frame half cycles: the true phase is exact
    phase_true = (np.arange(n) - 5) / 34.0
    want = {'hip': (1.1, -3.0), 'knee': (0.9, 5.0), 'shoulder': (1.3, 4.0), 'elbow': (0.8, -6.0)}
    # The second walk has the other leg leading at the first key frame: the same fit with the sides swapped.
    for lead, swapped in ((0.0, False), (0.5, True)):
        gt = fs.load_ground_truth(_gt_file(tmp_path, _scaled_walk(motion, phase_true + lead + 0.02), keys))
        r = fs.model_bound(gt, motion)
        assert r['bound']['shift'] == pytest.approx(0.02, abs=1e-9)
        for j, (scale, offset_deg) in want.items():
            assert r['bound'][j][0] == pytest.approx(scale, abs=1e-6), j
            assert r['bound'][j][1] == pytest.approx(offset_deg, abs=1e-4), j
        assert r['hip_knee'] < 1e-4 and r['shoulder_elbow'] < 1e-4
        assert r['swapped'] is swapped and r['frames'] == r['fitted'] == n
        prior = fs.prior_true_phase(gt, motion)
        assert prior['hip_knee'] > 2.0 and prior['shoulder_elbow'] > 2.0  # the prior cannot follow the factors


def test_model_bound_is_never_worse_than_the_prior(tmp_path):
    from gait_fitter.motion import MotionModel

    motion = MotionModel.default()
    rng = np.random.default_rng(1234)
    n, keys = 80, [6, 22, 39, 55, 72]  # uneven half cycles and noise: no exact fit
    phase = np.interp(np.arange(n), keys, 0.5 * np.arange(len(keys)))
    for a in (motion.angles(phase), _scaled_walk(motion, phase - 0.03)):
        gt = fs.load_ground_truth(_gt_file(tmp_path, a + rng.normal(0.0, math.radians(2), a.shape), keys))
        r, prior = fs.model_bound(gt, motion), fs.prior_true_phase(gt, motion)
        for g in ('hip_knee', 'shoulder_elbow'):
            assert 1.0 < r[g] <= prior[g] + 1e-9, (g, r[g], prior[g])  # the noise (2 deg) stays
    with pytest.raises(ValueError, match='n_shifts'):
        fs.model_bound(gt, motion, n_shifts=0)
    with pytest.raises(ValueError, match='max_shift'):
        fs.model_bound(gt, motion, max_shift=-0.1)


def test_model_bound_skips_a_joint_without_truth(tmp_path):
    from gait_fitter.motion import MotionModel

    motion = MotionModel.default()
    phase_true = (np.arange(70) - 5) / 34.0
    a = _scaled_walk(motion, phase_true + 0.02)
    a[:, 4:] = np.nan  # no arm truth
    gt = fs.load_ground_truth(_gt_file(tmp_path, a, [5, 22, 39, 56]))
    r = fs.model_bound(gt, motion)
    assert r['hip_knee'] < 1e-4 and math.isnan(r['shoulder_elbow'])
    assert math.isnan(r['rmse']['shoulder']) and math.isnan(r['rmse']['elbow'])
    assert all(math.isnan(v) for v in (*r['bound']['shoulder'], *r['bound']['elbow']))
    assert r['bound']['knee'][0] == pytest.approx(0.9, abs=1e-6)
