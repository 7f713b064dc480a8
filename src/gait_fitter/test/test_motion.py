"""Tests of the normative motion curves and their scaling."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from gait_fitter.body import BodyShape
from gait_fitter.motion import CURVE_NAMES, DATA_FILE, MotionModel

SHARED = Path(__file__).resolve().parents[4] / 'shared' / 'data' / 'normative'
needs_shared = pytest.mark.skipif(not (SHARED / 'CGM23.json').exists(),
                                  reason=f'normative source data not found at {SHARED} (../shared/data is not shipped)')
MODEL = MotionModel.default()


def _mean(entry):
    a = np.asarray(entry['X'], dtype=float)
    return a[:, 0] / 100, (a[:, 1] + a[:, 2]) / 2


@pytest.mark.data
@needs_shared
def test_coefficients_reproduce_cgm23():
    d = json.loads((SHARED / 'CGM23.json').read_text())['CGM23']['Spont']
    p, hip = _mean(d['HipAngles'])
    ours = {
        'hip': hip - _mean(d['PelvisAngles'])[1],
        'knee': _mean(d['KneeAngles'])[1],
        'shoulder': _mean(d['ShoulderAngles'])[1] - _mean(d['ThoraxAngles'])[1],
        'elbow': _mean(d['ElbowAngles'])[1],
    }
    for name, deg in ours.items():
        err = np.degrees(MODEL.curve(name, p[1:-1])) - deg[1:-1]
        assert np.abs(err).max() < 0.5, name


@pytest.mark.data
@needs_shared
def test_provenance_checksum_matches_source():
    import hashlib
    digest = hashlib.sha256((SHARED / 'CGM23.json').read_bytes()).hexdigest()
    assert MODEL.provenance['source']['sha256'] == digest


def test_data_file_is_inside_the_package():
    assert DATA_FILE.is_file() and 'gait_fitter' in DATA_FILE.parts
    assert MODEL.name == 'CGM23/Spont'
    assert MODEL.coefficients.shape[0] == len(CURVE_NAMES)


def test_left_is_right_shifted_by_half_a_cycle():
    p = np.linspace(0, 1, 37)
    a = MODEL.angles(p)
    b = MODEL.angles(p + 0.5)
    np.testing.assert_allclose(a[:, 0::2], b[:, 1::2], atol=1e-12)  # left(p) = right(p + 0.5)
    np.testing.assert_allclose(a[:, 1::2], b[:, 0::2], atol=1e-12)


def test_periodic():
    p = np.linspace(0, 1, 11)
    np.testing.assert_allclose(MODEL.angles(p), MODEL.angles(p + 3.0), atol=1e-9)


def test_hip_curve_key_frame_and_peak():
    t = MODEL.table(1000)
    hip = t[:, 0]
    # Right heel strike: the right thigh is forward, close to its swing peak.
    assert MODEL.hip_max_rad == pytest.approx(hip[0])
    assert math.radians(18) < MODEL.hip_max_rad < math.radians(30)
    assert MODEL.hip_peak_rad - MODEL.hip_max_rad < math.radians(4)
    assert MODEL.hip_peak_phase > 0.75  # terminal swing, just before phase 0 (= 1)
    # The step (difference of the two thighs) peaks at the key frames.
    sep = hip - np.roll(hip, 500)
    k = int(np.argmax(sep))
    assert min(k, 1000 - k) < 30
    assert int(np.argmin(sep)) == pytest.approx(500, abs=30)


def test_curve_shapes_plausible():
    t = np.degrees(MODEL.table(1000))
    hip, knee, sh, el = t.T
    assert -20 < hip.min() < -8 and 20 < hip.max() < 30
    assert 55 < knee.max() < 70 and knee[600:800].argmax() + 600 in range(650, 780)  # swing-phase peak
    assert knee.min() > -2
    # Contralateral arm swing: right arm back at right heel strike, forward at left heel strike.
    assert sh[0] < sh[500]
    assert el.min() > 10


def test_scaling_is_about_zero():
    p = np.linspace(0, 1, 21)
    base = MODEL.angles(p)
    s = MODEL.angles(p, hip_scale=1.3, knee_scale=0.5, shoulder_scale=2.0, elbow_scale=0.0)
    np.testing.assert_allclose(s[:, 0:2], 1.3 * base[:, 0:2])
    np.testing.assert_allclose(s[:, 2:4], 0.5 * base[:, 2:4])
    np.testing.assert_allclose(s[:, 4:6], 2.0 * base[:, 4:6])
    np.testing.assert_allclose(s[:, 6:8], 0.0)
    # kappa meaning: the leading hip at the key frame is kappa * hip_max_rad.
    assert MODEL.angles(0.0, hip_scale=1.2)[1] == pytest.approx(1.2 * MODEL.hip_max_rad)
    assert MODEL.angles(0.5, hip_scale=1.2)[0] == pytest.approx(1.2 * MODEL.hip_max_rad)
    # Per-frame scale arrays broadcast.
    k = np.linspace(0.8, 1.2, 21)
    np.testing.assert_allclose(MODEL.angles(p, hip_scale=k)[:, 1], k * base[:, 1])


def test_shoulder_offset_shifts_both_shoulders_only():
    p = np.linspace(0, 1, 21)
    base = MODEL.angles(p, shoulder_scale=1.2)
    s = MODEL.angles(p, shoulder_scale=1.2, shoulder_offset=0.15)
    np.testing.assert_allclose(s[:, 4:6], base[:, 4:6] + 0.15)
    np.testing.assert_allclose(np.delete(s, [4, 5], axis=1), np.delete(base, [4, 5], axis=1))
    assert MODEL.angles(0.3, shoulder_offset=-0.1)[4] == pytest.approx(MODEL.angles(0.3)[4] - 0.1)


def test_angles_shapes():
    assert MODEL.angles(0.3).shape == (8,)
    assert MODEL.angles(np.zeros(4)).shape == (4, 8)
    with pytest.raises(ValueError, match='phase'):
        MODEL.angles(np.zeros((2, 2)))


def test_kappa_for_step_round_trip():
    body = BodyShape.from_height(1.75)
    for kappa in (0.6, 1.0, 1.4):
        s = MODEL.step_for_kappa(kappa, body)
        assert MODEL.kappa_for_step(s, body) == pytest.approx(kappa, abs=1e-9)
    with pytest.raises(ValueError, match='outside'):
        MODEL.kappa_for_step(5.0, body)


def test_variants():
    names = MotionModel.variants()
    assert 'CGM23/Spont' in names
    if 'Schwartz2008/Free' in names:
        slow, fast = MotionModel.load('Schwartz2008/VerySlow'), MotionModel.load('Schwartz2008/VeryFast')
        # Faster walking: larger hip excursion.
        assert np.ptp(fast.table()[:, 0]) > np.ptp(slow.table()[:, 0])
    with pytest.raises(ValueError, match='unknown motion model'):
        MotionModel.load('nope')


def test_angles_at_one_phase_equal_the_array_path_bit_for_bit():
    """``angles`` at a float phase with float factors takes a cached per-phase path: the same numbers as the array
    path, at first call and from the cache, with and without curve offsets."""
    m = MotionModel.default()
    rng = np.random.default_rng(5)
    for _ in range(200):
        ph = float(rng.random())
        kw = dict(hip_scale=float(rng.uniform(0.7, 1.3)), knee_scale=float(rng.uniform(0.7, 1.3)),
                  shoulder_scale=float(rng.uniform(0.5, 1.5)), elbow_scale=float(rng.uniform(0.5, 1.5)))
        if rng.random() < 0.5:
            kw.update(shoulder_offset=float(rng.normal(0, 0.1)), hip_offset=float(rng.normal(0, 0.05)),
                      knee_offset=float(rng.normal(0, 0.1)))
        want = m.angles(np.array([ph]), **kw)[0]
        for _ in range(2):  # the first call fills the cache, the second reads it
            got = m.angles(ph, **kw)
            assert got.shape == (8,) and np.array_equal(got, want), (ph, kw)
