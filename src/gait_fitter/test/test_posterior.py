"""The posterior factor search, per-person leg offsets and the build measured before the angles (known answers)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gait_common.camera import CameraModel
from gait_fitter.body import BodyShape
from gait_fitter.fitting import CycleInfo, FitInput, FitterConfig, GaitFitter, KeyFrameInfo
from gait_fitter.kinematics import forward_kinematics
from gait_fitter.motion import CURVE_NAMES, MotionModel
from gait_fitter.optimize import posterior_search
from gait_fitter.render import SilhouetteRenderer
from gait_sim.synthesis import synthesize_walk

CAM = CameraModel.default(320, 240)
LAG = 3
SD_FIELDS = ('knee_scale_sd', 'shoulder_scale_sd', 'elbow_scale_sd', 'shoulder_offset_sd', 'hip_offset_sd',
             'knee_offset_sd', 'trunk_lean_sd')


def _run_gen(gen):
    try:
        while True:
            next(gen)
    except StopIteration as e:
        return e.value


def _lik(f):
    """A plain function as the search's likelihood (a generator function that never yields)."""
    def g(v):
        return f(v)
        yield  # noqa: B901 - makes this a generator function
    return g


# -- the search itself ------------------------------------------------------------------------------------
def test_flat_likelihood_leaves_every_value_at_its_prior_with_the_prior_sd():
    prior = {'a': (1.0, 0.2, 0.0, 3.0), 'b': (0.0, 0.1, -1.0, 1.0), 'c': (2.0, 0.5, 0.5, 4.0)}
    x, sd = _run_gen(posterior_search(_lik(lambda v: 0.7), {'a': 1.6, 'b': -0.4, 'c': 3.0}, prior,
                                      [['a'], ['b', 'c']], 0.01, tol=1e-4, max_evals=300))
    for k, (mu, s, _, _) in prior.items():
        assert x[k] == pytest.approx(mu, abs=2e-3), k
        assert sd[k] == pytest.approx(s, rel=1e-3), k


@pytest.mark.parametrize('s_lik', [0.05, 0.2, 1.0])
def test_gaussian_likelihood_gives_the_gaussian_posterior(s_lik):
    """Likelihood scale * log N(x; m, s_lik) and prior N(mu, sd): posterior mean and SD are the textbook ones."""
    mu, sd0, m, scale = 1.0, 0.2, 1.5, 0.003
    prior = {'a': (mu, sd0, 0.0, 3.0), 'b': (0.0, 0.3, -2.0, 2.0)}

    def f(v):
        return 0.8 - scale * ((v['a'] - m) ** 2 / s_lik ** 2 + (v['b'] - 0.5) ** 2 / s_lik ** 2) / 2.0

    prec = 1 / sd0 ** 2 + 1 / s_lik ** 2
    mean_a = (mu / sd0 ** 2 + m / s_lik ** 2) / prec
    mean_b = (0.5 / s_lik ** 2) / (1 / 0.3 ** 2 + 1 / s_lik ** 2)
    for stages in ([['a'], ['b']], [['a', 'b']]):
        x, sd = _run_gen(posterior_search(_lik(f), {'a': 1.0, 'b': 0.0}, prior, stages, scale, tol=1e-5,
                                          max_evals=400))
        assert x['a'] == pytest.approx(mean_a, abs=2e-3)
        assert x['b'] == pytest.approx(mean_b, abs=2e-3)
        assert sd['a'] == pytest.approx(1 / math.sqrt(prec), rel=1e-3)


def test_without_a_prior_the_likelihood_is_maximised_within_the_bounds():
    prior = {'a': (1.0, 0.2, 0.0, 1.4), 'b': (0.0, 0.1, -1.0, 1.0)}
    x, sd = _run_gen(posterior_search(_lik(lambda v: -(v['a'] - 2.0) ** 2 - (v['b'] + 0.3) ** 2),
                                      {'a': 1.0, 'b': 0.0}, prior, [['a'], ['b']], 0.0, tol=1e-5, max_evals=100))
    assert x['a'] == pytest.approx(1.4, abs=1e-3)  # the bound
    assert x['b'] == pytest.approx(-0.3, abs=1e-3)
    assert sd == {}


def test_spans_keep_a_refinement_near_the_current_values():
    prior = {'a': (1.0, 10.0, 0.0, 3.0)}
    x, _ = _run_gen(posterior_search(_lik(lambda v: -(v['a'] - 2.5) ** 2), {'a': 1.0}, prior, [['a']], 0.001,
                                     tol=1e-5, max_evals=50, spans={'a': 0.3}))
    assert x['a'] == pytest.approx(1.3, abs=1e-3)


# -- the motion model and the body ----------------------------------------------------------------------
def test_hip_and_knee_offsets_shift_both_sides():
    m = MotionModel.default()
    ph = np.linspace(0, 1, 7)
    a0 = m.angles(ph)
    a1 = m.angles(ph, hip_offset=0.1, knee_offset=-0.05)
    np.testing.assert_allclose(a1[:, :2] - a0[:, :2], 0.1)
    np.testing.assert_allclose(a1[:, 2:4] - a0[:, 2:4], -0.05)
    np.testing.assert_allclose(a1[:, 4:], a0[:, 4:])


def test_leg_scale_keeps_the_height_and_girths_scale_their_parts():
    b0 = BodyShape.from_height(1.7)
    b = BodyShape.from_height(1.7, leg_scale=1.05, girth=(1.2, 0.9, 1.1))
    assert b.thigh_m + b.shank_m == pytest.approx(1.05 * (b0.thigh_m + b0.shank_m))
    stand = np.zeros(12)
    for body in (b0, b):
        stand[2] = body.leg_length_m
        assert forward_kinematics(stand, body)['head_top'][2] == pytest.approx(1.7)
    for name, g in (('thorax', 1.2), ('pelvis', 1.2), ('l_forearm', 0.9), ('r_thigh', 1.1), ('head', 1.0)):
        assert b.part(name).shape.a1 == pytest.approx(g * b0.part(name).shape.a1), name
        assert b.part(name).shape.a3 == pytest.approx(g * b0.part(name).shape.a3), name


def test_trunk_lean_moves_the_shoulders_and_head_forward():
    b = BodyShape.from_height(1.7, trunk_lean_rad=math.radians(10))
    pose = np.zeros(12)
    pose[2] = b.leg_length_m
    sk = forward_kinematics(pose, b)
    assert sk['l_shoulder'][0] == pytest.approx(b.torso_length_m * math.sin(math.radians(10)))
    assert sk['l_shoulder'][2] == pytest.approx(pose[2] + b.torso_length_m * math.cos(math.radians(10)))
    top = b.torso_length_m + b.neck_m + b.head_m
    assert sk['head_top'][0] == pytest.approx(top * math.sin(math.radians(10)))
    r = SilhouetteRenderer(b, CAM)
    r0 = SilhouetteRenderer(BodyShape.from_height(1.7), CAM)
    pose[1] = 5.0
    def head_col(mask):
        top = np.flatnonzero(mask.any(axis=1))[0]
        return np.flatnonzero(mask[top:top + 8].any(axis=0)).mean()

    # the head drawn further forward (image right, heading 0): 10 deg over ~0.9 m at 5 m, ~12 px
    assert head_col(r.render(pose)) - head_col(r0.render(pose)) > 8


# -- the fitter --------------------------------------------------------------------------------------------
def _offset_model(hip_deg: float, knee_deg: float) -> MotionModel:
    """The default curves with constant offsets added to the hip and knee curves (both sides)."""
    m = MotionModel.default()
    c = m.coefficients.copy()
    c[CURVE_NAMES.index('hip'), 0] += math.radians(hip_deg)
    c[CURVE_NAMES.index('knee'), 0] += math.radians(knee_deg)
    return MotionModel(c, name='offset')


def _walk(**kw):
    args = dict(n_frames=60, fps=25.0, height_m=1.75, depth_y_m=5.0, start_phase=0.5 - 11 / 28, half_period_s=0.56)
    args.update(kw)
    walk = synthesize_walk(**args)
    r = SilhouetteRenderer(walk.body, CAM)
    return walk, [r.render(p) for p in walk.poses]


def _inputs(walk, masks):
    stamps = (walk.times * 1e9).astype(np.int64)
    fps = walk.footprint_infos(CAM)
    out = []
    for n in range(walk.n_frames):
        kfs = tuple(KeyFrameInfo(int(k), int(stamps[k])) for k in walk.key_frame_indices if k <= n - LAG)[-8:]
        fpi = tuple(f for f in fps if f.peak_frame_index <= n - LAG)[-8:]
        out.append(FitInput(n, int(stamps[n]), masks[n], CycleInfo(kfs, fpi, None)))
    return out


def _fit(walk, masks, **kw):
    cfg = dict(release='end', search_budget=0, hold_max_frames=300, window_frames=300, search_max_frames=8,
               arm_max_evals=40, first_key_frame_phase=float(walk.key_frame_phases[0] % 1.0),
               footprint_foot_fraction=walk.body.heel_m / walk.body.foot_length_m)
    cfg.update(kw)
    fitter = GaitFitter(FitterConfig(**cfg), CAM)
    res = []
    for inp in _inputs(walk, masks):
        res += fitter.step(inp)
    res += fitter.flush()
    return fitter, [r for r in res if r.fitted]


def _leg_rmse(walk, res):
    P = np.array([r.pose for r in res])
    G = walk.poses[[r.frame_index for r in res]]
    return float(np.degrees(np.sqrt(np.mean((P - G)[:, 4:8] ** 2))))


@pytest.mark.parametrize(('hip_deg', 'knee_deg'), [(6.0, 0.0), (0.0, 8.0)])
def test_a_known_hip_or_knee_offset_is_recovered(hip_deg, knee_deg):
    """Thighs carried 6 deg forward, or knees 8 deg more flexed, over the whole cycle: the offset is found (the
    closed chain's kappa follows it), published with a posterior SD well below the prior's, and the legs fit
    better than without the offsets."""
    walk, masks = _walk(motion=_offset_model(hip_deg, knee_deg))
    fitter, res = _fit(walk, masks)
    r = res[-1]
    assert math.degrees(r.hip_offset) == pytest.approx(hip_deg, abs=2.0)
    assert math.degrees(r.knee_offset) == pytest.approx(knee_deg, abs=2.0)
    assert (r.hip_offset, r.knee_offset) == (fitter.person.hip_offset, fitter.person.knee_offset)
    c = fitter.config
    assert 0 < r.hip_offset_sd < 0.5 * math.radians(c.hip_offset_sd_deg)
    assert 0 < r.knee_offset_sd < 0.5 * math.radians(c.knee_offset_sd_deg)
    _, res0 = _fit(walk, masks, tune_leg_offsets=False)
    assert math.isnan(res0[-1].hip_offset_sd) and res0[-1].hip_offset == 0.0
    assert _leg_rmse(walk, res) < _leg_rmse(walk, res0) - 0.4, (_leg_rmse(walk, res), _leg_rmse(walk, res0))


def test_a_flexed_trunk_is_fitted_as_a_lean_not_as_bent_legs():
    """A walker whose upper body leans 12 deg forward (normative legs): the whole-sequence search finds the lean,
    and the legs fit better than with the trunk held upright, where the hip and knee offsets absorb the lean
    (thighs about 7 deg back). Measured: lean 11.9 deg, leg RMSE 4.2 against 6.5 deg; a knee offset of about
    5 deg remains."""
    walk, masks = _walk(body=BodyShape.from_height(1.75, trunk_lean_rad=math.radians(12.0)))
    fitter, res = _fit(walk, masks)
    upright, res0 = _fit(walk, masks, tune_trunk_lean=False)
    assert math.degrees(fitter.person.trunk_lean) == pytest.approx(12.0, abs=3.0)
    assert res[-1].trunk_lean == fitter.person.trunk_lean
    assert 0 < res[-1].trunk_lean_sd < 0.5 * math.radians(fitter.config.trunk_lean_sd_deg)
    assert upright.person.trunk_lean == 0.0 and res0[-1].trunk_lean == 0.0 and math.isnan(res0[-1].trunk_lean_sd)
    assert abs(fitter.person.hip_offset) < abs(upright.person.hip_offset) - math.radians(3.0)
    assert _leg_rmse(walk, res) < _leg_rmse(walk, res0) - 1.5, (_leg_rmse(walk, res), _leg_rmse(walk, res0))


def test_factor_sds_are_published_and_bounded_by_the_prior():
    walk, masks = _walk()
    fitter, res = _fit(walk, masks, tune_arms=True, tune_elbow=True, tune_shoulder_offset=True)
    c = fitter.config
    prior_sd = {'knee_scale_sd': c.knee_scale_sd, 'shoulder_scale_sd': c.shoulder_scale_sd,
                'elbow_scale_sd': c.elbow_scale_sd, 'shoulder_offset_sd': math.radians(c.shoulder_offset_sd_deg),
                'hip_offset_sd': math.radians(c.hip_offset_sd_deg), 'knee_offset_sd': math.radians(c.knee_offset_sd_deg),
                'trunk_lean_sd': math.radians(c.trunk_lean_sd_deg)}
    for name in SD_FIELDS:
        v = getattr(res[-1], name)
        assert 0 < v <= prior_sd[name] + 1e-12, name
    # the knee of a whole walk is determined far better than the prior says
    assert res[-1].knee_scale_sd < 0.5 * c.knee_scale_sd
    # no prior (the RQI alone) or no search: no SDs
    for kw in (dict(prior_cell_m=0.0), dict(prior_only=True)):
        _, r2 = _fit(walk, masks, **kw)
        assert all(math.isnan(getattr(r2[-1], n)) for n in SD_FIELDS), kw


def test_the_prior_weighs_against_the_image_evidence():
    """A walker with 15 % more knee flexion: with the default (normative) prior SD the knee factor follows the
    images; with a prior 100 times tighter it stays at the prior, and its posterior SD is the prior's."""
    walk, masks = _walk(knee_scale=1.15)
    _, res = _fit(walk, masks)
    assert res[-1].knee_scale == pytest.approx(1.15, abs=0.06)
    _, res_t = _fit(walk, masks, knee_scale_sd=1e-3)
    assert res_t[-1].knee_scale == pytest.approx(1.0, abs=5e-3)
    assert 0.5e-3 < res_t[-1].knee_scale_sd <= 1e-3


def test_a_tied_leg_assignment_is_searched_both_ways_and_the_better_kept():
    """Offline, where the first key frame's two leg assignments tie, the whole search runs under both. On the
    fitter's own walker the first (right) assignment is the better one: it is restored exactly, so every output
    equals that of the search under the first assignment alone, after a second full search has run."""
    walk, masks = _walk()
    once, res1 = _fit(walk, masks, leg_assignment_tie=0.0)
    both, res2 = _fit(walk, masks, leg_assignment_tie=1.0)
    assert both.leg_assignment_scores == once.leg_assignment_scores
    assert both.stats['searches'] > once.stats['searches']
    assert [r.frame_index for r in res2] == [r.frame_index for r in res1]
    for a, b in zip(res1, res2, strict=True):
        assert np.array_equal(a.pose, b.pose) and a.rqi == b.rqi and a.knee_scale == b.knee_scale
    assert _leg_rmse(walk, res2) < 2.0
