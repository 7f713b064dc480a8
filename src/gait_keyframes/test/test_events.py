"""Tests of the online key-frame / peak detector on synthetic head trajectories with known extrema."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from gait_common.errors import ConfigError
from gait_keyframes.events import KEY_FRAME, PEAK, EventConfig, GaitEvent, GaitEventDetector

FRAME_NS = 33_333_333


def bob(n: int, half_period: float, *, amp: float = 4.0, noise: float = 0.3, drift: float = 0.0,
        t0: float = 5.0, seed: int = 0) -> np.ndarray:
    """Head image row y(t) = 200 + A cos(2 pi (t - t0) / T) + drift t + noise; y down.

    Image-y maxima (body-height valleys = key frames) are at t0 + k T, minima (peaks) half way.
    """
    rng = np.random.default_rng(seed)
    t = np.arange(n, dtype=float)
    return 200.0 + amp * np.cos(2 * np.pi * (t - t0) / half_period) + drift * t + rng.normal(0, noise, n)


def truth(n: int, half_period: float, t0: float, kind: str) -> np.ndarray:
    off = 0.0 if kind == KEY_FRAME else 0.5
    k = np.arange(-2, n / half_period + 2)
    return np.round(t0 + (k + off) * half_period)


def run(y, frames=None, config: EventConfig | None = None) -> tuple[list[GaitEvent], GaitEventDetector]:
    det = GaitEventDetector(config)
    frames = range(len(y)) if frames is None else frames
    events: list[GaitEvent] = []
    for f in frames:
        new = det.step(int(f), int(f) * FRAME_NS, float(y[f]))
        for ev in new:
            assert ev.confirmed_frame_index == f
        events += new
    return events, det


def check_against_truth(events, n, half_period, t0, lag, *, tol=1, skip_before=0):
    for kind in (KEY_FRAME, PEAK):
        tr = truth(n, half_period, t0, kind)
        found = np.array([e.frame_index for e in events if e.kind == kind])
        # Every event is within tol of a true extremum ...
        for f in found:
            if f >= skip_before:
                assert np.min(np.abs(tr - f)) <= tol, (kind, f, tr)
        # ... and every true extremum that could be confirmed is found exactly once.
        expected = tr[(tr >= max(skip_before, 4)) & (tr <= n - 1 - lag)]
        for x in expected:
            near = np.sum(np.abs(found - x) <= tol)
            assert near == 1, (kind, x, found)


# -- configuration ---------------------------------------------------------------------------------

@pytest.mark.parametrize(('field', 'value'), [
    ('smooth_window_frames', 6), ('smooth_window_frames', 0), ('smooth_window_frames', 7.0),
    ('smooth_polyorder', 6), ('min_separation_frames', 1), ('confirm_window_frames', 2),
    ('min_prominence_px', -1.0), ('min_prominence_px', math.nan), ('noise_factor', math.inf),
    ('detrend_window_frames', 2), ('max_gap_frames', 0), ('cadence_window', 0),
    ('refine_max_frames', 3), ('smooth_window_frames', True),
])
def test_config_rejects_bad_values(field, value):
    with pytest.raises(ConfigError, match=field):
        EventConfig(**{field: value})


def test_lag_frames_default():
    cfg = EventConfig()
    assert cfg.lag_frames == cfg.smooth_window_frames // 2 + cfg.confirm_window_frames + cfg.refine_max_frames
    assert GaitEventDetector(cfg).lag_frames == cfg.lag_frames == 12


# -- recovery of known extrema ---------------------------------------------------------------------

@pytest.mark.parametrize('half_period', [8, 10.5, 13, 17, 25])
@pytest.mark.parametrize('seed', [0, 1])
def test_key_frames_and_peaks_within_one_frame(half_period, seed):
    n = 220
    y = bob(n, half_period, seed=seed, t0=6.0)
    events, det = run(y)
    check_against_truth(events, n, half_period, 6.0, det.lag_frames)
    for ev in events:
        assert 0 <= ev.confirmed_frame_index - ev.frame_index <= det.lag_frames
        assert ev.stamp_ns == ev.frame_index * FRAME_NS
        assert abs(ev.value - y[ev.frame_index]) < 2.0


@pytest.mark.parametrize('drift', [0.25, -0.35])
@pytest.mark.parametrize('half_period', [9, 16, 24])
def test_drift_is_removed(drift, half_period):
    """Oblique walking: the head drifts up (or down) the image by up to a third of its bob speed."""
    n = 240
    y = bob(n, half_period, amp=5.0, drift=drift, seed=3, t0=7.0)
    events, det = run(y)
    # The first events come before the bob period is known and are not detrended.
    check_against_truth(events, n, half_period, 7.0, det.lag_frames, skip_before=2 * half_period + 5)


def test_drift_would_bias_without_detrending():
    """The drift test can fail: with detrending off, a strong drift shifts the extrema."""
    n, T = 240, 24
    y = bob(n, T, amp=5.0, drift=-0.45, noise=0.0, t0=7.0)
    events, _ = run(y, config=EventConfig(detrend_window_frames=0))
    tr = truth(n, T, 7.0, KEY_FRAME)
    errs = [np.min(np.abs(tr - e.frame_index)) for e in events if e.kind == KEY_FRAME]
    assert max(errs) >= 2
    events, _ = run(y)
    errs = [np.min(np.abs(tr - e.frame_index)) for e in events if e.kind == KEY_FRAME and e.frame_index > 60]
    assert errs and max(errs) <= 1


def test_y_axis_down_key_frame_is_image_maximum():
    y = bob(120, 12, noise=0.0, t0=10.0)
    events, _ = run(y)
    keys = [e for e in events if e.kind == KEY_FRAME]
    peaks = [e for e in events if e.kind == PEAK]
    assert keys and peaks
    assert all(e.value > 202 for e in keys)
    assert all(e.value < 198 for e in peaks)


def test_events_exactly_once_and_alternating():
    events, _ = run(bob(400, 11, seed=5))
    keys = [(e.kind, e.frame_index) for e in events]
    assert len(keys) == len(set(keys))
    kinds = [e.kind for e in events]
    assert all(a != b for a, b in itertools.pairwise(kinds))
    frames = [e.frame_index for e in events]
    assert frames == sorted(frames)


def test_flat_topped_extremum_is_not_lost():
    """y = 100 + 5 cos(2 pi (f/14 - 0.25)): the maximum at 31.5 lies on two equal frames, 31 and 32.

    Judged one call apart under slightly different drift slopes, each of the two can lose to the other
    unless ties are handled: the key frame is then missed, the key-frame period stays wrong and no key
    frame comes after frame 18 while the peaks go on.
    """
    det = GaitEventDetector()
    events = []
    for f in range(200):
        events += det.step(f, f * 40_000_000, 100.0 + 5.0 * math.cos(2 * math.pi * (f / 14 - 0.25)))
    kinds = [e.kind for e in events]
    assert all(a != b for a, b in itertools.pairwise(kinds)), [(e.kind, e.frame_index) for e in events]
    keys = [e.frame_index for e in events if e.kind == KEY_FRAME]
    assert 32 in keys or 31 in keys
    # Every maximum (3.5 + 14 k) found to within a frame, up to the confirmation lag before the end.
    for k in range(0, 14):
        t = 3.5 + 14 * k
        if t < 200 - det.lag_frames - 1:
            assert any(abs(f - t) <= 1.0 for f in keys), (t, keys)


def test_deterministic_and_reset_replays():
    y = bob(200, 14, seed=9)
    a, det = run(y)
    b, _ = run(y)
    assert a == b
    det.reset()
    c = []
    for f in range(len(y)):
        c += det.step(f, f * FRAME_NS, float(y[f]))
    assert c == a


# -- degenerate input ------------------------------------------------------------------------------

@pytest.mark.parametrize('noise', [0.1, 0.5, 1.5])
def test_standing_person_gives_no_events(noise):
    rng = np.random.default_rng(11)
    y = 240.0 + rng.normal(0, noise, 600)
    events, det = run(y)
    assert events == []
    assert det.half_period_s() is None and det.cadence_steps_per_min() is None
    assert det.noise_px == pytest.approx(noise, rel=0.4)


def test_constant_and_all_nan_give_no_events():
    assert run(np.full(100, 250.0))[0] == []
    assert run(np.full(100, np.nan))[0] == []


def test_one_step_only():
    """Standing, one dip of the body (one key frame between two stances), standing again."""
    n = 120
    t = np.arange(n, dtype=float)
    y = 300.0 + 4.0 * np.exp(-0.5 * ((t - 60.0) / 3.0) ** 2) + np.random.default_rng(2).normal(0, 0.2, n)
    events, _ = run(y)
    keys = [e for e in events if e.kind == KEY_FRAME]
    assert len(keys) == 1 and abs(keys[0].frame_index - 60) <= 1
    assert [e for e in events if e.kind == PEAK] == []


def test_nan_gaps_and_dropped_frames():
    n, T = 300, 14
    rng = np.random.default_rng(4)
    y = bob(n, T, seed=4, t0=3.0)
    y[rng.uniform(size=n) < 0.1] = np.nan
    frames = [f for f in range(n) if rng.uniform() > 0.15 or f == n - 1]
    events, det = run(y, frames=frames)
    gaps = np.diff(frames).max()
    for ev in events:
        assert ev.confirmed_frame_index - ev.frame_index <= det.lag_frames + gaps - 1
    check_against_truth(events, n - 2, T, 3.0, det.lag_frames + gaps)


def test_stamp_of_dropped_frame_is_interpolated():
    y = bob(120, 12, noise=0.0, t0=10.0)
    frames = [f for f in range(120) if f != 46]  # 46 = 10 + 3 * 12 is a key frame
    events, _ = run(y, frames=frames)
    ev = [e for e in events if e.kind == KEY_FRAME and e.frame_index == 46]
    assert len(ev) == 1 and ev[0].stamp_ns == 46 * FRAME_NS


def test_backwards_index_resets_and_returns_nothing():
    y = bob(200, 12, seed=1)
    det = GaitEventDetector()
    for f in range(100):
        det.step(f, f * FRAME_NS, float(y[f]))
    assert det.half_period_s() is not None
    assert det.step(50, 50 * FRAME_NS, float(y[50])) == []
    assert det.half_period_s() is None
    assert det.step(50, 50 * FRAME_NS, float(y[50])) == []  # a repeat is also out of order


def test_long_gap_resets():
    y = bob(300, 12, seed=1)
    det = GaitEventDetector()
    for f in range(100):
        det.step(f, f * FRAME_NS, float(y[f]))
    assert det.half_period_s() is not None
    assert det.step(200, 200 * FRAME_NS, float(y[200])) == []
    assert det.half_period_s() is None


# -- cadence ---------------------------------------------------------------------------------------

def test_half_period_and_cadence():
    T = 15
    _, det = run(bob(300, T, seed=2))
    assert det.half_period_s() == pytest.approx(T * FRAME_NS * 1e-9, rel=0.08)
    assert det.cadence_steps_per_min() == pytest.approx(60.0 / (T * FRAME_NS * 1e-9), rel=0.08)
    assert det.half_period_frames() == pytest.approx(T, abs=1)


def test_cadence_none_until_two_key_frames():
    det = GaitEventDetector()
    y = bob(40, 16, noise=0.0, t0=8.0)
    keys = 0
    for f in range(40):
        keys += sum(e.kind == KEY_FRAME for e in det.step(f, f * FRAME_NS, float(y[f])))
        if keys < 2:
            assert det.half_period_s() is None


def test_memory_is_bounded():
    det = GaitEventDetector()
    y = bob(5000, 12, seed=0)
    for f in range(5000):
        det.step(f, f * FRAME_NS, float(y[f]))
    sizes = (det._raw.size, det._smooth.size, len(det._key_stamps))
    for f in range(5000, 6000):
        det.step(f, f * FRAME_NS, 200.0)
    assert (det._raw.size, det._smooth.size, len(det._key_stamps)) == sizes
    assert len(det._key_stamps) <= det.config.cadence_window + 1


# -- properties on arbitrary input -------------------------------------------------------------------

try:
    from hypothesis import given, settings
    from hypothesis import strategies as st
except ImportError:  # hypothesis is a test extra: skip this one test without it
    given = settings = st = None


@pytest.mark.skipif(given is None, reason='hypothesis is not installed')
def test_invariants_on_arbitrary_sequences():
    @settings(max_examples=60, deadline=None)
    @given(half_period=st.floats(6.0, 30.0), amp=st.floats(0.0, 8.0), noise=st.floats(0.0, 2.0),
           drift=st.floats(-0.5, 0.5), nan_frac=st.floats(0.0, 0.4), drop_frac=st.floats(0.0, 0.3),
           seed=st.integers(0, 10_000))
    def check(**kw):
        _check_invariants(**kw)

    check()


def _check_invariants(half_period, amp, noise, drift, nan_frac, drop_frac, seed):
    rng = np.random.default_rng(seed)
    n = 150
    y = bob(n, half_period, amp=amp, noise=noise, drift=drift, seed=seed)
    y[rng.uniform(size=n) < nan_frac] = np.nan
    frames = [f for f in range(n) if rng.uniform() >= drop_frac]
    det = GaitEventDetector()
    events = []
    prev = None
    for f in frames:
        new = det.step(f, f * FRAME_NS, float(y[f]))
        gap = 1 if prev is None else f - prev
        for ev in new:
            assert ev.confirmed_frame_index == f
            assert 0 <= f - ev.frame_index <= det.lag_frames + gap - 1
            assert ev.kind in (KEY_FRAME, PEAK) and math.isfinite(ev.value)
        events += new
        prev = f
    seen = [(e.kind, e.frame_index) for e in events]
    assert len(seen) == len(set(seen))
    for kind in (KEY_FRAME, PEAK):
        fr = [e.frame_index for e in events if e.kind == kind]
        assert all(b - a >= det.config.min_separation_frames for a, b in itertools.pairwise(fr))
    hp = det.half_period_s()
    assert hp is None or hp > 0


def test_flush_decides_the_events_the_lag_holds_back():
    """A valley within lag_frames of the end is only confirmed by flush(), once, at the last real frame."""
    det = GaitEventDetector()
    half = 12
    n = 5 * half + 4  # the last valley (frame 60) is 3 frames before the end
    got = []
    for f in range(n):
        y = 100.0 + 5.0 * math.cos(2 * math.pi * f / (2 * half))  # image y: valleys (max y) at multiples of 24
        got += det.step(f, f * 40_000_000, y)
    assert all(e.frame_index < n - det.lag_frames for e in got)
    late = det.flush()
    assert late, 'flush must decide the held-back events'
    assert all(e.confirmed_frame_index == n - 1 for e in late)
    keys = [e.frame_index for e in got + late if e.kind == 'key_frame']
    assert any(abs(k - 48) <= 1 for k in keys)
    assert len(keys) == len(set(keys))
    assert det.flush() == []
