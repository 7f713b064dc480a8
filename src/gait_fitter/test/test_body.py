"""Tests of the superquadric body: shapes, volumes, anthropometry."""

import math

import numpy as np
import pytest

from gait_fitter.body import PART_ID, PART_NAMES, BodyShape, Superquadric


def test_sphere_surface_and_volume():
    s = Superquadric(0.2, 0.2, 0.2, 1.0, 1.0)
    p = s.surface_points(9, 16)
    assert p.shape == (9 * 16, 3)
    np.testing.assert_allclose(np.linalg.norm(p, axis=1), 0.2, atol=1e-12)
    assert s.volume() == pytest.approx(4 / 3 * math.pi * 0.2 ** 3, rel=1e-12)


def test_box_limit_volume_and_section():
    s = Superquadric(0.1, 0.2, 0.3, 0.02, 0.02)
    assert s.volume() == pytest.approx(8 * 0.1 * 0.2 * 0.3, rel=0.03)
    assert s.section_area() == pytest.approx(4 * 0.1 * 0.2, rel=0.03)


def test_ellipse_section_area():
    assert Superquadric(0.1, 0.3, 0.05).section_area() == pytest.approx(math.pi * 0.1 * 0.3, rel=1e-12)


@pytest.mark.parametrize('params', [(0.1, 0.25, 0.07, 0.6, 0.4, 0.3, -0.2), (0.05, 0.1, 0.08, 1.0, 0.7, -0.5, 0.6)])
def test_tapered_volume_matches_monte_carlo(params):
    s = Superquadric(*params)
    rng = np.random.default_rng(1234)
    lim = np.array([s.a1 * (1 + abs(s.t1)), s.a2, s.a3 * (1 + abs(s.t3))])
    pts = rng.uniform(-lim, lim, size=(400_000, 3))
    frac = np.mean(s.inside_outside(pts) <= 1.0)
    mc = frac * np.prod(2 * lim)
    assert s.volume() == pytest.approx(mc, rel=0.01)


def test_surface_points_lie_on_the_tapered_surface():
    s = Superquadric(0.1, 0.25, 0.07, 0.6, 0.4, 0.3, -0.2)
    p = s.surface_points(7, 12)
    f = s.inside_outside(p)
    ok = np.isfinite(f) & (np.abs(p[:, 1]) < s.a2 * 0.999)
    np.testing.assert_allclose(f[ok], 1.0, atol=1e-6)


def test_taper_widens_the_positive_end():
    s = Superquadric(0.1, 0.2, 0.1, 1.0, 0.3, 0.5, 0.5)
    p = s.surface_points(15, 32)
    top = p[p[:, 1] > 0.15]
    bottom = p[p[:, 1] < -0.15]
    assert np.abs(top[:, 0]).max() > 2 * np.abs(bottom[:, 0]).max()


@pytest.mark.parametrize('kw', [dict(a1=0.0), dict(e1=2.5), dict(t1=1.5), dict(a3=math.nan)])
def test_superquadric_rejects_bad_parameters(kw):
    args = dict(a1=0.1, a2=0.1, a3=0.1)
    args.update(kw)
    with pytest.raises(ValueError, match=next(iter(kw))):
        Superquadric(**args)


def test_surface_points_rejects_too_few_samples():
    with pytest.raises(ValueError, match='n_theta'):
        Superquadric(0.1, 0.1, 0.1).surface_points(1, 8)


def test_body_from_height_proportions():
    b = BodyShape.from_height(1.80)
    assert len(b.parts) == 16 and tuple(p.name for p in b.parts) == PART_NAMES
    assert sorted(PART_ID.values()) == list(range(1, 17))
    # Winter: greater trochanter at 0.530 H, knee 0.285 H, ankle 0.039 H, shoulder 0.818 H.
    assert b.leg_length_m == pytest.approx(0.530 * 1.80)
    assert b.thigh_m == pytest.approx(0.245 * 1.80)
    assert b.leg_length_m + b.torso_length_m == pytest.approx(0.818 * 1.80)
    assert b.leg_length_m + b.torso_length_m + b.neck_m + b.head_m == pytest.approx(1.80)
    assert b.upper_arm_m == pytest.approx(0.186 * 1.80)
    assert b.hip_width_m < b.shoulder_width_m


def test_body_scales_with_height_and_width():
    b1, b2 = BodyShape.from_height(1.5), BodyShape.from_height(1.8)
    assert b2.leg_length_m / b1.leg_length_m == pytest.approx(1.2)
    wide = BodyShape.from_height(1.8, width_scale=1.3)
    assert wide.leg_length_m == b2.leg_length_m
    assert wide.part('thorax').shape.a3 == pytest.approx(1.3 * b2.part('thorax').shape.a3)
    assert wide.part('thorax').shape.a2 == b2.part('thorax').shape.a2


def test_body_volume_is_human():
    # A 1.75 m adult of ~65-85 kg at ~1000 kg/m^3.
    v = sum(p.shape.volume() for p in BodyShape.from_height(1.75).parts)
    assert 0.055 < v < 0.095


@pytest.mark.parametrize('h, kw, match', [(0.0, {}, 'height_m'), (1.7, {'width_scale': -1.0}, 'width_scale')])
def test_body_rejects_bad_input(h, kw, match):
    with pytest.raises(ValueError, match=match):
        BodyShape.from_height(h, **kw)


def test_from_height_keeps_the_bodies_it_built():
    a = BodyShape.from_height(1.71, girth=(1.1, 0.9, 1.0), leg_scale=1.02, trunk_lean_rad=0.05)
    assert BodyShape.from_height(np.float64(1.71), girth=[1.1, 0.9, 1.0], leg_scale=1.02, trunk_lean_rad=0.05) is a
    b = BodyShape.from_height(1.72, girth=(1.1, 0.9, 1.0), leg_scale=1.02, trunk_lean_rad=0.05)
    assert b is not a and b.height_m == pytest.approx(1.72)
    with pytest.raises(ValueError, match='height_m'):
        BodyShape.from_height(math.nan)
    with pytest.raises(ValueError, match='girth'):
        BodyShape.from_height(1.7, girth=(1.0, 1.0))
