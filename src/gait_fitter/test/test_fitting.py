"""Tests of gait_fitter.fitting on rendered synthetic walks with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gait_common.camera import CameraModel
from gait_common.errors import ConfigError
from gait_fitter.config import OFFLINE_OVERRIDES
from gait_fitter.fitdata import admit
from gait_fitter.fitting import (
    TIMING_AFTER,
    TIMING_BEFORE,
    TIMING_BETWEEN,
    TIMING_PER_FRAME,
    CycleInfo,
    FitInput,
    FitterConfig,
    GaitFitter,
    KeyFrameInfo,
    golden_max,
    nelder_mead_max,
    optimize_pose,
)
from gait_fitter.person import Person
from gait_fitter.render import SilhouetteRenderer, rqi
from gait_fitter.scoring import Scorer
from gait_sim.synthesis import synthesize_walk

CAM = CameraModel.default(320, 240)
LAG = 3  # frames between an event and its confirmation upstream


def _walk(**kw):
    args = dict(n_frames=48, fps=25.0, height_m=1.75, depth_y_m=5.0, start_phase=0.5 - 11 / 28, half_period_s=0.56)
    args.update(kw)
    walk = synthesize_walk(**args)
    r = SilhouetteRenderer(walk.body, CAM)
    masks = [r.render(p) for p in walk.poses]
    return walk, masks


def _inputs(walk, masks, *, footprints=True, key_frames=None, lag=LAG, kf_from=0):
    """FitInputs as the key-frame stage would give them online: events confirmed ``lag`` frames later."""
    stamps = (walk.times * 1e9).astype(np.int64)
    kf_idx = walk.key_frame_indices if key_frames is None else key_frames
    fps = walk.footprint_infos(CAM) if footprints else []
    out = []
    for n in range(walk.n_frames):
        kfs = tuple(KeyFrameInfo(int(k), int(stamps[k])) for k in kf_idx if k <= n - lag and n >= kf_from)[-8:]
        fpi = tuple(f for f in fps if f.peak_frame_index <= n - lag)[-8:]
        out.append(FitInput(n, int(stamps[n]), masks[n], CycleInfo(kfs, fpi, None)))
    return out


def _config(walk, **kw):
    base = dict(first_key_frame_phase=float(walk.key_frame_phases[0] % 1.0) if walk.key_frame_phases.size else 0.0,
                footprint_foot_fraction=walk.body.heel_m / walk.body.foot_length_m,
                # the tuned results these tests check are those after the first key frame's searches
                hold_for_first_search=True)
    base.update(kw)
    return FitterConfig(**base)


def _run(fitter, inputs):
    res = []
    for inp in inputs:
        res += fitter.step(inp)
    return res + fitter.flush()


def _iou(res, masks):
    return [rqi(r.model_mask, masks[r.frame_index]) for r in res if r.fitted]


# --------------------------------------------------------------------------------------------------
# configuration and small numerics
# --------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(('field', 'value'), [
    ('mode', 'fast'), ('hold_max_frames', -1), ('default_half_period_s', 0.0), ('min_person_px', 0),
    ('knee_max', 0.1), ('correction', 'search'), ('first_key_frame_phase', 0.25), ('search_subsample', 0),
    ('default_height_m', math.nan), ('release', 'later'), ('footprint_foot_fraction', 1.5),
    ('leg_assignment', 'left'), ('width_min', 2.0), ('phase_search', 0.5), ('position_search_m', -0.1),
    ('search_budget', -1), ('rqi_downsample', -1), ('rqi_samples', (1, 3)), ('rqi_samples', (2, 2)),
    ('shoulder_offset_min_deg', 5.0), ('shoulder_offset_max_deg', 120.0), ('knee_init', 2.0), ('kappa_max', 0.1),
    ('hold_max_frames', 2.5), ('prior_only', 'yes'), ('refine_span_min', -0.1), ('motion_model', 'nope'),
])
def test_config_rejects_bad_values_naming_the_field(field, value):
    with pytest.raises(ConfigError, match=field):
        FitterConfig(**{field: value})


def test_config_accepts_ints_for_floats_and_refuses_removed_options():
    cfg = FitterConfig(default_height_m=2, phase_search=0)
    assert isinstance(cfg.default_height_m, float) and cfg.default_height_m == 2.0
    for name in ('arm_search', 'kappa_blend', 'kappa_source', 'depth_source', 'correction_max_evals'):
        with pytest.raises(TypeError, match=name):
            FitterConfig(**{name: None})


def test_golden_section_finds_maximum():
    x, fx, n = golden_max(lambda x: -(x - 0.7) ** 2, 0.0, 2.0, 1e-3)
    assert abs(x - 0.7) < 2e-3
    assert n < 25


def test_nelder_mead_finds_bounded_maximum():
    f = lambda x: -((x[0] - 1.3) ** 2 + 2 * (x[1] - 0.4) ** 2)  # noqa: E731
    x, fx, n = nelder_mead_max(f, np.array([0.5, 1.0]), np.array([0.3, 0.3]), np.array([0.0, 0.0]),
                               np.array([2.0, 2.0]), max_evals=80, xtol=1e-3)
    assert np.allclose(x, [1.3, 0.4], atol=0.02)
    # on the bound
    x, _, _ = nelder_mead_max(lambda x: x[0] + x[1], np.array([0.5, 0.5]), np.array([0.2, 0.2]),
                              np.zeros(2), np.ones(2), max_evals=60, xtol=1e-3)
    assert np.allclose(x, [1.0, 1.0], atol=0.02)


# --------------------------------------------------------------------------------------------------
# key-frame mode
# --------------------------------------------------------------------------------------------------
@pytest.fixture(scope='module')
def tuned_run():
    walk, masks = _walk(kappa=1.15, knee_scale=1.2, shoulder_scale=1.5, elbow_scale=0.8)
    # Hold the first frames until the first key frame's searches end, so the last results carry the
    # tuned factors (the live default releases them at once; see FitterConfig.hold_for_first_search).
    fitter = GaitFitter(_config(walk, hold_for_first_search=True, tune_arms=True, tune_elbow=True,
                                tune_shoulder_offset=True), CAM)
    res = _run(fitter, _inputs(walk, masks))
    return walk, masks, fitter, res


def test_exactly_one_result_per_frame_in_order(tuned_run):
    walk, _, _, res = tuned_run
    assert [r.frame_index for r in res] == list(range(walk.n_frames))
    assert all(r.fitted and r.reason == 'none' for r in res)
    assert {r.timing for r in res} <= {TIMING_BEFORE, TIMING_AFTER, TIMING_BETWEEN}
    first_kf = int(walk.key_frame_indices[0])
    assert all(r.timing == TIMING_BEFORE for r in res[:first_kf])
    assert all(r.pose.shape == (12,) and r.model_mask.shape == (240, 320) for r in res)


def test_kappa_recovered_from_footprints(tuned_run):
    walk, _, fitter, _ = tuned_run
    kk = fitter.key_frame_kappas()
    assert len(kk) == len(walk.key_frame_indices)
    for _, kappa, source in kk:
        assert source == 'footprints'
        assert abs(kappa - 1.15) < 0.04


def test_knee_shoulder_elbow_factors_recovered(tuned_run):
    _, _, fitter, res = tuned_run
    knee, shoulder, elbow = fitter.factors
    assert abs(knee - 1.2) < 0.1
    assert abs(shoulder - 1.5) < 0.3
    assert abs(elbow - 0.8) < 0.3
    assert res[-1].knee_scale == pytest.approx(knee)


def test_joint_rmse_and_iou(tuned_run):
    walk, masks, fitter, res = tuned_run
    P = np.array([r.pose for r in res])
    err = P - walk.poses
    rmse = np.sqrt(np.mean(err ** 2, axis=0))
    assert np.all(rmse[:3] < 0.05)          # torso position (m)
    assert abs(err[:, 3]).max() < 1e-9      # heading
    assert np.all(rmse[4:6] < 0.05)         # hips (rad)
    assert np.all(rmse[6:8] < 0.08)         # knees
    assert np.all(rmse[8:] < 0.08)          # arms
    assert np.mean(_iou(res, masks)) >= 0.82
    assert abs(fitter.person_height_m - 1.75) < 0.05
    phase_err = [(r.phase - p + 0.5) % 1.0 - 0.5 for r, p in zip(res, walk.phases, strict=True)]
    assert np.max(np.abs(phase_err)) < 0.03


def test_walking_left_heading_pi_and_online_delay_without_footprints():
    walk, masks = _walk(direction=-1, kappa=0.95)
    fitter = GaitFitter(_config(walk), CAM)
    res = _run(fitter, _inputs(walk, masks, footprints=False))
    assert [r.frame_index for r in res] == list(range(walk.n_frames))
    assert all(r.fitted for r in res)
    assert all(abs(r.pose[3] - math.pi) < 1e-9 for r in res)
    assert np.mean(_iou(res, masks)) >= 0.75
    assert all(src == 'silhouette' for _, _, src in fitter.key_frame_kappas())


@pytest.mark.parametrize('start_phase', [0.1, 0.6])
def test_leg_assignment_auto_picks_the_right_leg(start_phase):
    """Default config (first key frame assumed right-leading): perspective tells the near leg from the far one."""
    walk, masks = _walk(n_frames=30, start_phase=start_phase)
    cfg = FitterConfig(footprint_foot_fraction=walk.body.heel_m / walk.body.foot_length_m, tune_factors=False,
                       hold_for_first_search=True)
    fitter = GaitFitter(cfg, CAM)
    res = _run(fitter, _inputs(walk, masks))
    a, b = fitter.leg_assignment_scores
    assert abs(a - b) > 0.02
    err = [abs((r.phase - p + 0.5) % 1.0 - 0.5) for r, p in zip(res, walk.phases, strict=True)]
    assert max(err) < 0.05
    fixed = GaitFitter(FitterConfig(leg_assignment='fixed', first_key_frame_phase=float(walk.key_frame_phases[0] % 1),
                                    footprint_foot_fraction=cfg.footprint_foot_fraction, tune_factors=False,
                                    hold_for_first_search=True), CAM)
    res_fixed = _run(fixed, _inputs(walk, masks))
    # same legs (a mirrored assignment differs by 0.5); the budgeted searches end at different steps with the
    # extra assignment search, so the refined key instants may differ by a few ms
    assert [r.phase for r in res] == pytest.approx([r.phase for r in res_fixed], abs=0.02)


def test_frames_before_first_key_frame_are_held_then_released():
    walk, masks = _walk()
    inputs = _inputs(walk, masks)
    first_kf = int(walk.key_frame_indices[0])
    # search_budget=0: the key frame's searches finish inside its step, so nothing is held after it
    fitter = GaitFitter(_config(walk, tune_factors=False, search_budget=0), CAM)
    released = []
    for n, inp in enumerate(inputs):
        out = fitter.step(inp)
        if n < first_kf + LAG:
            assert out == []
        released += out
        if n == first_kf + LAG:
            assert [r.frame_index for r in out] == list(range(n + 1))
            assert [r.timing for r in out[:first_kf]] == [TIMING_BEFORE] * first_kf
            assert out[first_kf].prev_key_frame_index == first_kf
        if n > first_kf + LAG:
            assert len(out) == 1 and out[0].timing in (TIMING_AFTER,)
    assert [r.frame_index for r in released] == list(range(walk.n_frames))
    assert fitter.flush() == []
    for r in released[:first_kf]:
        assert abs((r.phase - walk.phases[r.frame_index] + 0.5) % 1 - 0.5) < 0.03
        assert r.next_key_frame_index == first_kf and r.prev_key_frame_index == -1


def test_held_frames_between_two_key_frames():
    """Key frames confirmed late (both at once): held frames between them get 'between_key_frames'."""
    walk, masks = _walk()
    kfs = walk.key_frame_indices
    inputs = _inputs(walk, masks, kf_from=int(kfs[1]) + LAG)
    fitter = GaitFitter(_config(walk, tune_factors=False), CAM)
    res = _run(fitter, inputs)
    between = [r for r in res if kfs[0] <= r.frame_index < kfs[1]]
    assert between and all(r.timing == TIMING_BETWEEN for r in between)
    assert all(r.prev_key_frame_index == kfs[0] and r.next_key_frame_index == kfs[1] for r in between)
    assert [r.frame_index for r in res] == list(range(walk.n_frames))


def test_skip_reasons_are_reported_in_order():
    walk, masks = _walk(n_frames=30)
    inputs = _inputs(walk, masks)
    inputs[2] = FitInput(2, inputs[2].stamp_ns, None, inputs[2].cycle)
    inputs[3] = FitInput(3, inputs[3].stamp_ns, masks[3], inputs[3].cycle, status='bad_encoding', detail='x')
    inputs[4] = FitInput(4, inputs[4].stamp_ns, np.zeros((240, 320), bool), inputs[4].cycle)
    tiny = np.zeros((240, 320), bool)
    tiny[10:15, 10:15] = True
    inputs[20] = FitInput(20, inputs[20].stamp_ns, tiny, inputs[20].cycle)
    fitter = GaitFitter(_config(walk, tune_factors=False), CAM)
    res = _run(fitter, inputs)
    assert [r.frame_index for r in res] == list(range(30))
    reasons = {r.frame_index: r.reason for r in res}
    assert reasons[2] == 'no_mask'
    assert reasons[3] == 'bad_encoding' and res[3].detail == 'x'
    assert reasons[4] == 'no_person'
    assert reasons[20] == 'no_person'
    assert all(reasons[i] == 'none' for i in range(30) if i not in (2, 3, 4, 20))
    assert all(not r.fitted and r.pose is None and r.timing == '' for r in res if r.reason != 'none')


def test_no_key_frame_within_hold_limit_gives_no_gait_cycle():
    walk, masks = _walk(n_frames=20)
    inputs = _inputs(walk, masks, key_frames=[])
    fitter = GaitFitter(_config(walk, hold_max_frames=5), CAM)
    res = []
    for n, inp in enumerate(inputs):
        out = fitter.step(inp)
        assert len(out) == (1 if n >= 5 else 0)
        res += out
    res += fitter.flush()
    assert [r.frame_index for r in res] == list(range(20))
    assert all(r.reason == 'no_gait_cycle' and not r.fitted for r in res)


def test_flush_releases_held_frames_and_reset_forgets():
    walk, masks = _walk(n_frames=10)
    fitter = GaitFitter(_config(walk), CAM)
    for inp in _inputs(walk, masks, key_frames=[]):
        assert fitter.step(inp) == []
    out = fitter.flush()
    assert [r.reason for r in out] == ['no_gait_cycle'] * 10
    fitter.reset()
    assert fitter.flush() == []


def test_single_key_frame_only_and_default_camera():
    walk, masks = _walk(n_frames=30)
    first = int(walk.key_frame_indices[0])
    fitter = GaitFitter(_config(walk, tune_factors=False))  # camera from the mask size
    res = _run(fitter, _inputs(walk, masks, key_frames=[first]))
    assert [r.frame_index for r in res] == list(range(30))
    assert all(r.fitted for r in res)
    assert {r.timing for r in res} == {TIMING_BEFORE, TIMING_AFTER}
    assert np.mean(_iou(res, masks)) >= 0.7


def test_all_empty_masks():
    fitter = GaitFitter(FitterConfig(), CAM)
    res = []
    for n in range(5):
        res += fitter.step(FitInput(n, n * 40_000_000, np.zeros((240, 320), bool),
                                    CycleInfo((KeyFrameInfo(0, 0),), (), 0.5)))
    res += fitter.flush()
    assert [r.reason for r in res] == ['no_person'] * 5


def test_deterministic():
    walk, masks = _walk(n_frames=28, kappa=1.1, knee_scale=0.9)
    runs = []
    for _ in range(2):
        fitter = GaitFitter(_config(walk), CAM)
        runs.append(_run(fitter, _inputs(walk, masks)))
    for a, b in zip(*runs, strict=True):
        assert a.frame_index == b.frame_index and a.timing == b.timing
        assert np.array_equal(a.pose, b.pose) and a.rqi == b.rqi


# --------------------------------------------------------------------------------------------------
# per-frame mode
# --------------------------------------------------------------------------------------------------
def test_optimize_pose_improves_rqi_over_prior():
    walk, masks = _walk(n_frames=20)
    body = walk.body
    r = SilhouetteRenderer(body, CAM)
    truth = walk.poses[10]
    prior = truth.copy()
    prior[[4, 5, 6, 7, 8, 9, 10, 11]] += np.array([0.2, -0.15, 0.2, -0.1, 0.3, -0.3, 0.2, 0.2])
    prior[0] += 0.05

    def f(x):
        p = truth.copy()
        p[[0, 2]] = x[:2]
        p[4:] = x[2:]
        return rqi(r.render(p), masks[10])

    x0 = np.r_[prior[[0, 2]], prior[4:]]
    before = f(x0)
    x, after, n = optimize_pose(f, x0, np.r_[0.05, 0.03, np.full(8, 0.12)], x0 - 1.0, x0 + 1.0, max_evals=400)
    assert after > before + 0.1
    assert after == pytest.approx(f(x))
    assert n <= 400


def test_per_frame_mode_one_result_per_frame_and_improves():
    walk, masks = _walk(n_frames=8)
    fitter = GaitFitter(FitterConfig(mode='per_frame', per_frame_max_evals=150), CAM)
    inputs = _inputs(walk, masks, key_frames=[])
    inputs[3] = FitInput(3, inputs[3].stamp_ns, None, inputs[3].cycle)
    res = _run(fitter, inputs)
    assert [r.frame_index for r in res] == list(range(8))
    assert res[3].reason == 'no_mask'
    fitted = [r for r in res if r.fitted]
    assert all(r.timing == TIMING_PER_FRAME for r in fitted)
    assert np.mean([r.rqi for r in fitted]) > 0.6
    assert all(r.rqi == pytest.approx(rqi(r.model_mask, masks[r.frame_index]), abs=0.02) for r in fitted)


def test_key_frame_searches_are_budgeted_per_step():
    """No step() runs a whole key-frame search: at most search_budget search renders, plus the correction
    (at most four alignments) and the output render of each released frame."""
    walk, masks = _walk(kappa=1.1)
    cfg = _config(walk)
    fitter = GaitFitter(cfg, CAM)
    per_step = []
    res = []
    for inp in _inputs(walk, masks):
        n0 = fitter.stats['renders']
        out = fitter.step(inp)
        res += out
        per_step.append((fitter.stats['renders'] - n0, len(out)))
    res += fitter.flush()
    assert [r.frame_index for r in res] == list(range(walk.n_frames))
    assert fitter.stats['searches'] >= 2
    for renders, released in per_step:
        assert renders <= cfg.search_budget + released * 5
    assert np.mean(_iou(res, masks)) >= 0.8


def _scorer(walk, **kw):
    """A scorer of the walk's own body (its height, the default girth) through CAM."""
    return Scorer(_config(walk, **kw), Person(walk.body.height_m), {'renders': 0, 'position_evals': 0}, CAM)


def _frame(scorer, mask, index=0):
    fr, _ = admit(FitInput(index, index, mask, CycleInfo((), (), None)), scorer.camera, camera_fixed=True,
                  min_person_px=200)
    scorer.note_frame(fr)
    return fr


@pytest.mark.parametrize('slide_m', [-1.5, -0.35, -0.08, 0.0, 0.12, 0.4, 1.2])
def test_template_alignment_recovers_a_known_slide(slide_m):
    """The silhouette is the model slid along the heading by a known distance: ``Scorer.align`` finds it (to
    about a search pixel) in one render, and its RQI is ~1. Slides beyond the +-0.6 m range (a panning
    camera) are found too: the window also covers the slide that puts the model's centroid on the
    silhouette's."""
    walk, _ = _walk()
    pose = walk.poses[20].copy()
    r = SilhouetteRenderer(walk.body, CAM)
    moved = pose.copy()
    moved[:2] += slide_m * np.array([math.cos(pose[3]), math.sin(pose[3])])
    scorer = _scorer(walk)
    assert scorer.person.body == walk.body
    fr = _frame(scorer, r.render(moved))
    n0 = scorer.stats['renders']
    q, d = scorer.align(fr, pose, 0.6)
    assert scorer.stats['renders'] - n0 == 1
    px_per_m = CAM.K[0, 0] / 5.0 / scorer.rqi_factor  # search pixels per metre at 5 m
    assert d == pytest.approx(slide_m, abs=1.0 / px_per_m)
    # search resolution and sampling: ~0.85 for an exact match (far slides: the slid template differs from
    # the render there, perspective); never below the unslid pose's
    assert q > (0.8 if abs(slide_m) <= 0.6 else 0.65)
    assert q >= scorer.rqi(fr, pose) - 1e-9
    # the search candidates are scored after that slide, unless the correction is off
    assert scorer.score(fr, pose) == q
    assert _scorer(walk, correction='none').score(fr, pose) == pytest.approx(scorer.rqi(fr, pose))


def _phase_offsets(results) -> np.ndarray:
    return np.array([float(r.detail.split('phase_offset=')[1].split()[0]) for r in results
                     if r.fitted and 'phase_offset=' in r.detail])


def test_the_phase_shift_prior_holds_the_shift_unless_the_silhouette_insists():
    """Every silhouette is drawn 0.04 cycles ahead of the key frames' timing (a known lead). With no prior
    (``phase_shift_sd`` 0) the per-frame correction follows the silhouette; with a tight one it stays near 0, and
    the offline default's stride-variation prior is in between."""
    walk, _ = _walk()
    ahead, masks = _walk(start_phase=float(walk.phases[0]) + 0.04)
    inputs = _inputs(walk, masks)
    means = {}
    for sd in (0.0, 0.02, 0.002):
        res = _run(GaitFitter(_config(walk, phase_shift_sd=sd), camera=CAM), inputs)
        off = _phase_offsets(res)
        assert off.size >= 30
        means[sd] = float(np.mean(off[10:]))
    assert means[0.0] == pytest.approx(0.04, abs=0.015)
    assert abs(means[0.002]) < 0.01
    assert abs(means[0.002]) < abs(means[0.02]) < abs(means[0.0]) + 1e-9


@pytest.mark.parametrize(('correction', 'phase_search', 'every', 'per_frame'), [
    ('none', 0.0, 1, (1, 1)), ('template', 0.0, 1, (2, 2)), ('template', 0.08, 1, (4, 5)),
    ('template', 0.08, 3, (2.5, 3.1))])
def test_the_renders_of_each_fitted_frame_are_counted_apart_from_the_searches(correction, phase_search, every,
                                                                              per_frame):
    """A fitted frame costs its output mask, plus one alignment per phase tried: 1 with no correction, 2 with the
    slide alone, 4-5 with the phase climb (three phases and at most one refinement), 2 on the frames between climbs
    (``phase_climb_every``); the key-frame searches' renders are the rest of ``renders``."""
    walk, masks = _walk()
    f = GaitFitter(_config(walk, correction=correction, phase_search=phase_search, phase_climb_every=every),
                   camera=CAM)
    res = _run(f, _inputs(walk, masks))
    n = sum(r.fitted for r in res)
    assert f.stats['frames_fitted'] == n > 30
    lo, hi = per_frame
    assert lo * n <= f.stats['frame_renders'] <= hi * n
    assert f.stats['renders'] - f.stats['frame_renders'] > 0  # the key-frame searches


def test_in_the_per_frame_mode_every_render_is_the_frames_own():
    walk, masks = _walk(n_frames=6)
    f = GaitFitter(FitterConfig(mode='per_frame', per_frame_max_evals=20), camera=CAM)
    res = _run(f, _inputs(walk, masks))
    assert f.stats['frames_fitted'] == sum(r.fitted for r in res) == 6
    assert f.stats['frame_renders'] == f.stats['renders'] > 6


def test_template_alignment_slides_a_cut_person_out_of_the_image():
    """A walker half out of the image: the model pixels outside it do not count, so the best slide puts the
    model where the person is (partly outside), not wholly inside the image."""
    walk, _ = _walk()
    pose = walk.poses[20].copy()
    r = SilhouetteRenderer(walk.body, CAM)
    # root at the image's left border: about half the body is outside
    u_root = CAM.project(pose[:3])[0][0]
    slide = -(u_root / (CAM.K[0, 0] / 5.0))
    moved = pose.copy()
    moved[0] += slide
    mask = r.render(moved)
    assert 0 < mask.sum() < 0.7 * r.render(pose).sum()
    scorer = _scorer(walk)
    q, d = scorer.align(_frame(scorer, mask), pose, 3.0)
    assert d == pytest.approx(slide, abs=0.03)
    assert q > 0.6  # the cut silhouette is small, so search-resolution edges weigh more


def test_offline_release_holds_the_sequence_and_searches_once():
    """``release='end'``: nothing is released before flush(); then every frame, the frames between key frames
    interpolated, with one (whole-sequence) factor search whose frames span the sequence."""
    walk, masks = _walk(kappa=1.1, knee_scale=1.2)
    fitter = GaitFitter(_config(walk, release='end', search_budget=0, hold_for_first_search=False), CAM)
    early = []
    for inp in _inputs(walk, masks):
        early += fitter.step(inp)
    assert early == []
    spans = [f.index for f, _ in fitter.tuner.search_frames()]
    res = fitter.flush()
    assert [r.frame_index for r in res] == list(range(walk.n_frames))
    assert fitter.stats['searches'] == 1
    kfs = walk.key_frame_indices
    assert max(spans) - min(spans) >= 0.6 * (kfs[-1] - kfs[0])
    between = [r for r in res if kfs[0] < r.frame_index < kfs[-1]]
    assert between and all(r.timing == TIMING_BETWEEN for r in between)
    assert np.mean(_iou(res, masks)) >= 0.85
    assert fitter.factors[0] == pytest.approx(1.2, abs=0.15)


def test_search_resolution_follows_the_person_size():
    """rqi_downsample=0 (auto): the search divisor makes the person ~rqi_person_px tall, decided at the first
    whole silhouette (a border-cut one is not used), so a 4x larger image gets a 4x larger divisor."""
    sizes = {}
    for scale in (1, 4):
        cam = CameraModel.default(320 * scale, 240 * scale)
        walk = synthesize_walk(n_frames=3, fps=25.0, height_m=1.75, depth_y_m=5.0)
        r = SilhouetteRenderer(walk.body, cam)
        scorer = Scorer(FitterConfig(), Person(1.75), {}, cam)
        whole = r.render(walk.poses[0])
        cut = np.zeros_like(whole)  # the person moved left until the image border cuts it in half
        cx = int(np.nonzero(whole.any(axis=0))[0].mean())
        cut[:, :whole.shape[1] - cx] = whole[:, cx:]
        assert _frame(scorer, cut).partial
        assert not scorer.rqi_factor_fixed  # a cut silhouette decides nothing
        fr = _frame(scorer, r.render(walk.poses[1]), 1)
        assert not fr.partial and scorer.rqi_factor_fixed
        sizes[scale] = (scorer.rqi_factor, fr.sil.roi[3])
    (f1, h1), (f4, h4) = sizes[1], sizes[4]
    assert f1 == max(2, round(h1 / 80))
    assert f4 == round(h4 / 80) and f4 >= 3 * f1


def _folded_walk(n_frames=140, band_m=1.8):
    from gait_sim.synthesis import fold_walk

    walk, turns = fold_walk(synthesize_walk(n_frames=n_frames, fps=25.0, height_m=1.75, depth_y_m=5.0,
                                            start_x_m=-0.6), band_m)
    r = SilhouetteRenderer(walk.body, CAM)
    return walk, [r.render(p) for p in walk.poses], turns


def _pass_ious(res, masks, turns):
    ious = dict(zip([r.frame_index for r in res if r.fitted], _iou(res, masks), strict=True))
    edges = [0, *turns, len(masks)]
    return [float(np.mean([ious[i] for i in range(a, b) if i in ious])) for a, b in zip(edges[:-1], edges[1:], strict=True)]


def test_a_turn_starts_a_new_pass_offline():
    """The walker turns on the spot and walks back: the fitter sees the footprints reverse, ends the pass,
    and fits the way back as well as the way there (turn_min_step_m=0, the negative control, does not)."""
    walk, masks, turns = _folded_walk()
    assert len(turns) == 2
    out = {}
    for m in (0.15, 0.0):
        fitter = GaitFitter(_config(walk, release='end', search_budget=0, hold_max_frames=300, window_frames=300,
                                    hold_for_first_search=False, turn_min_step_m=m), CAM)
        res = _run(fitter, _inputs(walk, masks))
        assert [r.frame_index for r in res] == list(range(walk.n_frames))
        out[m] = (fitter.turns, _pass_ious(res, masks, turns))
    (n_turns, ious), (n0, ious0) = out[0.15], out[0.0]
    assert n_turns == 2 and n0 == 0
    assert min(ious) > 0.8, ious
    assert ious0[1] < 0.6, ious0


def test_later_passes_search_again_what_later_passes_says_offline():
    """Offline, a pass after a turn searches everything again (``later_passes: search``), the factors only with
    the build of the first pass (``factors``, the default), or only its key instants (``keep``): one factor search in
    all with ``keep``, one a pass otherwise; the build and height searched once with ``factors`` and ``keep``;
    renders falling in that order; each pass's key instants refined; the way back fitted as well as the way there,
    and the first pass the same whatever comes after it."""
    walk, masks, turns = _folded_walk()
    out = {}
    for mode in ('search', 'factors', 'keep'):
        fitter = GaitFitter(_config(walk, release='end', search_budget=0, hold_max_frames=300, window_frames=300,
                                    hold_for_first_search=False, key_frame_time_range_s=0.06,
                                    later_passes=mode), CAM)
        res = _run(fitter, _inputs(walk, masks))
        assert fitter.turns == 2
        out[mode] = (dict(fitter.stats), _pass_ious(res, masks, turns))
    (st0, ious0), (stf, iousf), (st, ious) = out['search'], out['factors'], out['keep']
    assert st0['searches'] == stf['searches'] == 3 and st['searches'] == 1
    assert stf['height_evals'] == st['height_evals'] and 0 < st['height_evals'] < st0['height_evals']
    assert stf['width_evals'] == st['width_evals'] and 0 < st['width_evals'] < st0['width_evals']
    assert st['renders'] < 0.8 * st0['renders'], (st['renders'], st0['renders'])
    assert st['renders'] < stf['renders'] < st0['renders'], (st['renders'], stf['renders'], st0['renders'])
    for s_, q in ((st0, ious0), (stf, iousf), (st, ious)):
        assert s_['time_evals'] > 0  # each pass's key instants are refined
        assert min(q) > 0.85, q
        assert max(abs(x - q[0]) for x in q) < 0.03, q  # later passes fitted as well as the first
    assert ious0[0] == iousf[0] == ious[0]  # the first pass is the same either way


def test_refined_release_waits_for_the_next_key_frame_only():
    """``release='next_key_frame'``: a frame comes out once a key frame after it is known (so its phase is
    interpolated), not later: the factor refinements of later key frames do not hold it."""
    walk, masks = _walk(n_frames=90, kappa=1.1)
    fitter = GaitFitter(_config(walk, release='next_key_frame', hold_for_first_search=False), CAM)
    inputs = _inputs(walk, masks)
    released_at = {}
    for n, inp in enumerate(inputs):
        for r in fitter.step(inp):
            released_at[r.frame_index] = (n, r)
    for r in fitter.flush():
        released_at[r.frame_index] = (len(inputs), r)
    assert sorted(released_at) == list(range(walk.n_frames))
    kfs = [int(k) for k in walk.key_frame_indices]
    for i, (n, r) in released_at.items():
        nxt = [k for k in kfs if k > i]
        if not nxt or nxt[0] + LAG >= walk.n_frames:
            continue
        if nxt[0] in kfs[:3]:
            continue  # these wait for the first searches (the leg assignment, the first factor search) too
        # out within a couple of frames of the next key frame's confirmation
        assert n <= nxt[0] + LAG + 2, (i, n, nxt[0])
        if kfs[0] < i:
            assert r.timing == TIMING_BETWEEN


@pytest.mark.parametrize('after', [True, False])
def test_with_search_after_output_a_step_fits_its_frames_before_the_factor_search(after):
    """``search_after_output``: the factor search's renders of a step come after the frames the step releases
    (they do not delay them): no factor evaluation happens between a step's start and the fit of a frame it
    releases. Without it (the default) they come before."""
    walk, masks = _walk(n_frames=90, kappa=1.1)
    fitter = GaitFitter(_config(walk, hold_for_first_search=False, search_budget=16, search_after_output=after), CAM)
    evals = ('knee_evals', 'arm_evals', 'width_evals')
    at_fit, fit = [], fitter._fit

    def spy(fr):
        at_fit.append(tuple(fitter.stats[k] for k in evals))
        return fit(fr)
    fitter._fit = spy
    moved = before = 0
    for inp in _inputs(walk, masks):
        start, at_fit[:] = tuple(fitter.stats[k] for k in evals), []
        fitter.step(inp)
        before += any(a != start for a in at_fit)
        moved += tuple(fitter.stats[k] for k in evals) != start
    assert moved > 5  # the factor search ran over several steps (within their budget)
    assert (before == 0) if after else (before >= moved - 1), (before, moved)


def test_a_shed_frame_costs_no_search_renders():
    """Under overload (status 'shed' from upstream) step() reports the frame without running the searches."""
    walk, masks = _walk(kappa=1.1)
    fitter = GaitFitter(_config(walk, hold_for_first_search=False), CAM)
    inputs = _inputs(walk, masks)
    for inp in inputs[:30]:
        fitter.step(inp)
    assert fitter.scheduler.pending()  # searches under way
    n0 = fitter.stats['renders']
    shed = FitInput(30, inputs[30].stamp_ns, None, inputs[30].cycle, status='shed', detail='overload')
    out = fitter.step(shed)
    assert fitter.stats['renders'] == n0
    assert [(r.frame_index, r.fitted, r.reason) for r in out][-1] == (30, False, 'shed')


def test_a_turn_is_detected_a_step_after_it_online():
    """Online (frames released at once) the pass ends one reversed step after the turn: the walk fits better
    than with two steps of confirmation or with no turn handling."""
    walk, masks, turns = _folded_walk()
    means = {}
    for k, m in ((1, 0.15), (2, 0.15), (1, 0.0)):
        fitter = GaitFitter(_config(walk, hold_for_first_search=False, turn_confirm_steps=k, turn_min_step_m=m), CAM)
        res = _run(fitter, _inputs(walk, masks))
        assert [r.frame_index for r in res] == list(range(walk.n_frames))
        means[(k, m)] = (fitter.turns, float(np.mean(_iou(res, masks))))
    assert means[(1, 0.15)][0] == 2 and means[(1, 0.0)][0] == 0
    # (Margin 0.03: since the slide window reaches the silhouette's centroid, the alignment recovers part of a
    # missed turn by itself; measured 0.761 vs 0.711 (two steps) and 0.721 (no turn handling).)
    assert means[(1, 0.15)][1] > max(means[(2, 0.15)][1], means[(1, 0.0)][1]) + 0.03, means


def test_shoulder_offset_recovered_and_it_frees_the_elbow():
    """Arms carried 12 deg further forward than the normative curve: with the offset in the arm search the fit
    finds it and the elbow factor stays near the truth; without it, the shoulders miss by about the offset.
    (The trunk lean is held upright: a lean also moves the shoulders forward, the trade-off ``tune_trunk_lean``
    documents.)"""
    walk, masks = _walk(n_frames=60, shoulder_offset_deg=12.0, elbow_scale=0.8)
    runs = {}
    for tune in (True, False):
        fitter = GaitFitter(_config(walk, release='end', search_budget=0, hold_for_first_search=False,
                                    arm_max_evals=40, tune_arms=True, tune_elbow=True, tune_shoulder_offset=tune,
                                    tune_trunk_lean=False), CAM)
        res = _run(fitter, _inputs(walk, masks))
        P = np.array([r.pose for r in res if r.fitted])
        G = walk.poses[[r.frame_index for r in res if r.fitted]]
        runs[tune] = (fitter, np.degrees(np.sqrt(np.mean((P - G)[:, 8:10] ** 2))), res)
    fitter, sh_rmse, res = runs[True]
    assert math.degrees(fitter.shoulder_offset) == pytest.approx(12.0, abs=4.0)
    assert res[-1].shoulder_offset == pytest.approx(fitter.shoulder_offset)
    assert fitter.factors[2] == pytest.approx(0.8, abs=0.25)
    assert sh_rmse < 4.0
    fitter0, sh_rmse0, _ = runs[False]
    assert fitter0.shoulder_offset == 0.0
    assert sh_rmse0 > sh_rmse + 3.0, (sh_rmse0, sh_rmse)


@pytest.mark.parametrize('footprints', [True, False])
def test_prior_only_holds_every_factor_and_kappa_at_the_prior(footprints):
    """``prior_only``: a walker with longer steps and other knee / arm factors is fitted with kappa 1 and the
    init factors (no factor search runs), while the placement, timing and height are still estimated."""
    walk, masks = _walk(kappa=1.15, knee_scale=1.2, shoulder_scale=1.5, elbow_scale=0.8)
    fitter = GaitFitter(_config(walk, prior_only=True), CAM)
    res = _run(fitter, _inputs(walk, masks, footprints=footprints))
    assert [r.frame_index for r in res] == list(range(walk.n_frames)) and all(r.fitted for r in res)
    assert fitter.factors == (1.0, 1.0, 1.0) and fitter.shoulder_offset == 0.0
    assert fitter.refit() == {'knee_scale': 1.0, 'shoulder_scale': 1.0, 'elbow_scale': 1.0, 'shoulder_offset': 0.0}
    assert all(k == 1.0 for _, k, _ in fitter.key_frame_kappas())
    assert all(r.kappa == 1.0 and r.knee_scale == 1.0 for r in res)
    assert fitter.stats['knee_evals'] == fitter.stats['arm_evals'] == fitter.stats['width_evals'] == 0
    assert abs(fitter.person_height_m - 1.75) < 0.06
    phase_err = [(r.phase - p + 0.5) % 1.0 - 0.5 for r, p in zip(res, walk.phases, strict=True)]
    assert np.max(np.abs(phase_err)) < 0.05
    assert np.mean(_iou(res, masks)) >= 0.7
    # the same walk with only the factor searches off still tunes the hip from the footprints
    if footprints:
        untuned = GaitFitter(_config(walk, tune_factors=False), CAM)
        _run(untuned, _inputs(walk, masks))
        assert all(abs(k - 1.15) < 0.05 for _, k, _ in untuned.key_frame_kappas())


def test_a_new_camera_requeues_the_silhouette_searches_it_dropped():
    """set_camera drops the queued searches; their key frames must be searched again with the new camera.

    The key frames arrive together (``kf_from``), so with one render a step most of their searches are still
    queued, not started, when the camera changes."""
    walk, masks = _walk()
    fitter = GaitFitter(_config(walk, search_budget=1), CAM)
    inputs = _inputs(walk, masks, footprints=False, kf_from=30)
    n = 0
    while sum(kf.sil_pending for kf in fitter.timeline.key_frames) < 2:
        fitter.step(inputs[n])
        n += 1
    other = CameraModel.default(320, 240, height_m=1.05)
    fitter.set_camera(other)
    assert not fitter.scheduler.pending()
    assert not any(kf.sil_pending or kf.time_pending for kf in fitter.timeline.key_frames)
    for inp in inputs[n:]:
        fitter.step(inp)
    fitter.flush()
    assert all(kf.source == 'silhouette' for kf in fitter.timeline.key_frames)


def test_the_arm_search_tunes_only_the_swing_unless_asked():
    """The arm search (``tune_arms``) tunes the shoulder factor (the swing's amplitude, seen where the arm leaves
    the torso's outline) and holds the elbow factor and the shoulder offset at the prior; with ``tune_arms`` off
    (the default, live and offline) the arms follow the normative curves whatever the silhouette."""
    assert not FitterConfig().tune_arms and 'tune_arms' not in OFFLINE_OVERRIDES
    walk, masks = _walk(shoulder_scale=1.5, elbow_scale=0.8)
    fitter = GaitFitter(_config(walk, release='end', search_budget=0, hold_for_first_search=False, tune_arms=True),
                        CAM)
    res = _run(fitter, _inputs(walk, masks))
    knee, shoulder, elbow = fitter.factors
    assert shoulder == pytest.approx(1.5, abs=0.25)
    assert elbow == 1.0 and fitter.shoulder_offset == 0.0
    last = [r for r in res if r.fitted][-1]
    assert 0 < last.shoulder_scale_sd < fitter.config.shoulder_scale_sd
    assert math.isnan(last.elbow_scale_sd) and math.isnan(last.shoulder_offset_sd)
    off = GaitFitter(_config(walk, release='end', search_budget=0, hold_for_first_search=False, tune_arms=False),
                     CAM)
    res = _run(off, _inputs(walk, masks))
    assert off.factors[1:] == (1.0, 1.0) and off.shoulder_offset == 0.0
    assert off.stats['arm_evals'] == 0 and off.stats['knee_evals'] > 0
    assert all(math.isnan(r.shoulder_scale_sd) for r in res if r.fitted)
