"""Tests of static points and footprints on synthetic silhouettes whose feet are planted in turn."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gait_common.errors import ConfigError
from gait_keyframes.events import KEY_FRAME, PEAK, GaitEvent, GaitEventDetector
from gait_keyframes.footprints import (
    Footprint,
    FootprintConfig,
    FootprintDetector,
    _has_neighbour,
    foot_boundary,
    step_lengths,
    stride_lengths,
)

FRAME_NS = 40_000_000
FLOOR_Y = 200  # world row of the floor (the soles' bottom row is FLOOR_Y - 1)
FOOT_LEN, FOOT_H = 14, 6


class Gait:
    """World-coordinate silhouettes of a lateral walker; feet alternate being planted.

    Key frame k (double support) at t = t0 + k T; during step k (t in [t0 + k T, t0 + (k + 1) T]) the
    stance foot is planted at ``x0 + k * step`` and the other swings from ``x0 + (k - 1) * step`` to
    ``x0 + (k + 1) * step``, lifted. Mid-stance (the peak) at t0 + (k + 1/2) T.
    """

    def __init__(self, *, T: int = 12, t0: int = 0, step: float = 24.0, x0: float = 60.0,
                 direction: int = 1, lift: float = 8.0, size=(240, 400)) -> None:
        self.T, self.t0, self.step, self.x0, self.dir, self.lift, self.size = T, t0, step, x0, direction, lift, size

    def planted_x(self, k: int) -> float:
        """Heel x (world) of the foot planted during step k."""
        return self.x0 + self.dir * k * self.step

    def peaks(self, n: int) -> list[int]:
        return [self.t0 + k * self.T + self.T // 2 for k in range(n) if self.t0 + k * self.T + self.T // 2 < n]

    def feet(self, t: float) -> list[tuple[float, float]]:
        """(heel x, lift) of the two feet at time t."""
        k = math.floor((t - self.t0) / self.T)
        phase = (t - self.t0) / self.T - k
        stance = (self.planted_x(k), 0.0)
        a, b = self.planted_x(k - 1), self.planted_x(k + 1)
        swing_x = a + (b - a) * (0.5 - 0.5 * math.cos(math.pi * phase))
        swing = (swing_x, self.lift * math.sin(math.pi * phase))
        return [stance, swing]

    def mask(self, t: float, shift=(0.0, 0.0)) -> np.ndarray:
        """Silhouette at time t drawn shifted by -shift (a camera pan of +shift)."""
        h, w = self.size
        m = np.zeros((h, w), bool)
        sx, sy = shift
        feet = self.feet(t)
        hip_x = 0.5 * (feet[0][0] + feet[1][0]) + FOOT_LEN / 2
        top = FLOOR_Y - 120

        def rect(x0, y0, x1, y1):
            xa, xb = int(round(x0 - sx)), int(round(x1 - sx))
            ya, yb = int(round(y0 - sy)), int(round(y1 - sy))
            m[max(0, ya):max(0, yb), max(0, xa):max(0, xb)] = True

        rect(hip_x - 12, top, hip_x + 12, top + 70)  # head + torso
        for fx, lift in feet:
            fy = FLOOR_Y - lift
            rect(fx, fy - FOOT_H, fx + FOOT_LEN, fy)  # foot
            ankle = fx + 3
            rect(min(ankle, hip_x) - 3, top + 68, max(ankle, hip_x) + 3, top + 72)  # thigh junction
            rect(ankle, top + 70, ankle + 6, fy - FOOT_H + 1)  # leg
        return m

    def contact(self, k: int) -> np.ndarray:
        """True contact point (world) of the foot planted during step k: centre of the sole."""
        return np.array([self.planted_x(k) + (FOOT_LEN - 1) / 2, FLOOR_Y - 1.0])


def peak_event(frame: int) -> GaitEvent:
    return GaitEvent(PEAK, frame, frame * FRAME_NS, 0.0, frame + 10)


def feed(g: Gait, n: int, *, pan=(0.0, 0.0), peaks_late: int = 10, config=None, drop=()):
    """Run the detector over n frames, adding each peak ``peaks_late`` frames after it."""
    det = FootprintDetector(config)
    out: list[Footprint] = []
    peaks = g.peaks(n)
    for t in range(n):
        if t in drop:
            continue
        shift = (pan[0] * t, pan[1] * t)
        H = np.array([[1.0, 0.0, shift[0]], [0.0, 1.0, shift[1]], [0.0, 0.0, 1.0]])
        out += det.step(t, t * FRAME_NS, g.mask(t, shift), H)
        for p in peaks:
            if p + peaks_late == t:
                out += det.add_peak(peak_event(p))
    return out, peaks


# -- configuration -----------------------------------------------------------------------------------

@pytest.mark.parametrize(('field', 'value'), [
    ('min_static_frames', 0), ('peak_window_frames', -1), ('foot_region_fraction', 0.0),
    ('foot_region_fraction', 1.2), ('static_tolerance_px', math.nan), ('cluster_gap_px', -1.0),
    ('contact_band_px', math.inf), ('buffer_frames', 5), ('max_points_per_frame', 0),
    ('min_static_frames', 2.0),
])
def test_config_rejects_bad_values(field, value):
    with pytest.raises(ConfigError, match=field):
        FootprintConfig(**{field: value})


# -- boundary ------------------------------------------------------------------------------------------

def test_foot_boundary_is_the_bottom_of_the_silhouette():
    m = np.zeros((100, 60), bool)
    m[10:90, 20:40] = True  # bbox height 80 -> foot region = rows >= 90 - 12 = 78
    b = foot_boundary(m, foot_region_fraction=0.15)
    assert b[:, 1].min() == 78 and b[:, 1].max() == 89
    # Sides and bottom only; the cut at row 78 is not a boundary.
    inner = b[(b[:, 1] < 89)]
    assert set(inner[:, 0]) == {20.0, 39.0}
    assert len(b[b[:, 1] == 89]) == 20
    assert foot_boundary(np.zeros((10, 10), bool)).shape == (0, 2)
    with pytest.raises(ValueError, match=r'\(H, W\)'):
        foot_boundary(np.zeros((4, 4, 3), bool))


# -- footprints ---------------------------------------------------------------------------------------

@pytest.mark.parametrize('direction', [1, -1])
@pytest.mark.parametrize('T', [9, 12, 18])
def test_one_footprint_per_peak_at_the_planted_foot(direction, T):
    g = Gait(T=T, direction=direction, x0=60.0 if direction > 0 else 340.0)
    n = 5 * T
    out, peaks = feed(g, n)
    expected = [p for p in peaks if p + 10 < n]
    assert [f.peak_frame_index for f in out] == expected
    for f in out:
        k = (f.peak_frame_index - g.t0) // T
        np.testing.assert_allclose(f.stabilised_point, g.contact(k), atol=1.0)
        np.testing.assert_allclose(f.image_point, f.stabilised_point)  # static camera
        assert f.first_frame_index >= f.peak_frame_index - 3 and f.last_frame_index <= f.peak_frame_index + 3
        assert f.n_points > 10 and f.peak_stamp_ns == f.peak_frame_index * FRAME_NS
    assert np.allclose(step_lengths(out), g.step, atol=1.5)
    assert np.allclose(stride_lengths(out), 2 * g.step, atol=1.5)


def test_panning_camera_footprints_stay_put():
    g = Gait(T=12)
    pan = (1.7, 0.4)
    out, _ = feed(g, 60, pan=pan)
    assert len(out) >= 3
    for f in out:
        k = (f.peak_frame_index - g.t0) // g.T
        np.testing.assert_allclose(f.stabilised_point, g.contact(k), atol=1.0)
        shift = np.array(pan) * f.peak_frame_index
        np.testing.assert_allclose(f.image_point, g.contact(k) - shift, atol=1.0)


def test_pan_without_homography_misplaces_the_feet():
    """Negative control: the same pan without the homography does not find the planted feet.

    (The moving legs still leave a few pixel coincidences that pass the paper's test, so the
    assertion is on position: none is at the true contact point.)
    """
    g = Gait(T=12)
    det = FootprintDetector()
    out = []
    for t in range(40):
        out += det.step(t, t * FRAME_NS, g.mask(t, (-2.0 * t, 2.0 * t)), None)
    for p in g.peaks(30):
        out += det.add_peak(peak_event(p))
    for f in out:
        k = (f.peak_frame_index - g.t0) // g.T
        assert np.linalg.norm(f.stabilised_point - g.contact(k)) > 5.0
    with_h, _ = feed(g, 40, pan=(-2.0, 2.0))
    assert len(with_h) >= 2


def test_peak_added_early_is_emitted_when_the_window_completes():
    g = Gait(T=12)
    det = FootprintDetector()
    det.step(0, 0, g.mask(0))
    assert det.add_peak(peak_event(6)) == []
    got = {}
    for t in range(1, 20):
        new = det.step(t, t * FRAME_NS, g.mask(t))
        if new:
            got[t] = new
    assert list(got) == [9] and got[9][0].peak_frame_index == 6
    assert det.add_peak(peak_event(6)) == []  # exactly once


def test_duplicate_and_key_frame_events():
    g = Gait(T=12)
    det = FootprintDetector()
    for t in range(30):
        det.step(t, t * FRAME_NS, g.mask(t))
    assert len(det.add_peak(peak_event(6))) == 1
    assert det.add_peak(peak_event(6)) == []
    with pytest.raises(ValueError, match='key_frame'):
        det.add_peak(GaitEvent(KEY_FRAME, 12, 0, 0.0, 20))


def test_peak_older_than_buffer_gives_nothing():
    g = Gait(T=12)
    det = FootprintDetector(FootprintConfig(buffer_frames=20))
    for t in range(60):
        det.step(t, t * FRAME_NS, g.mask(t))
    assert det.add_peak(peak_event(6)) == []
    assert len(det.add_peak(peak_event(54))) == 1


def test_no_person_and_standing_person():
    det = FootprintDetector()
    empty = np.zeros((100, 100), bool)
    for t in range(20):
        assert det.step(t, t, empty) == []
    assert det.add_peak(peak_event(10)) == []
    # Standing: both feet static -> a footprint at the lower/left-most cluster, deterministically.
    g = Gait(T=12)
    stand = g.mask(0.0)
    det = FootprintDetector()
    for t in range(20):
        det.step(t, t, stand)
    a = det.add_peak(peak_event(10))
    assert len(a) == 1 and a[0].n_points > 0


def test_missing_masks_and_dropped_frames_break_runs():
    g = Gait(T=12)
    # Every other frame missing around the peak at 18: no run of 3 consecutive frames, no footprint.
    drop = {15, 17, 19, 21}
    out, _ = feed(g, 50, drop=drop)
    assert 18 not in [f.peak_frame_index for f in out]
    assert 6 in [f.peak_frame_index for f in out] and 30 in [f.peak_frame_index for f in out]


def test_backwards_frame_resets():
    g = Gait(T=12)
    det = FootprintDetector()
    for t in range(20):
        det.step(t, t, g.mask(t))
    assert det.step(5, 5, g.mask(5)) == []
    assert det.add_peak(peak_event(6)) == []  # the frames before the reset are gone


def test_with_the_event_detector_end_to_end():
    """Head bob from the same gait -> peaks -> footprints at the planted feet."""
    T, n = 12, 80
    g = Gait(T=T)
    rng = np.random.default_rng(0)
    ev = GaitEventDetector()
    det = FootprintDetector()
    out = []
    for t in range(n):
        # Mid-stance (peak) = head highest = image y minimum at t0 + (k + 1/2) T.
        y = 80.0 - 3.0 * math.cos(2 * math.pi * (t - g.t0 - T / 2) / T) + rng.normal(0, 0.2)
        events = ev.step(t, t * FRAME_NS, y)
        out += det.step(t, t * FRAME_NS, g.mask(t))
        for e in events:
            if e.kind == PEAK:
                out += det.add_peak(e)
    assert len(out) >= 4
    for f in out:
        k = round((f.peak_frame_index - g.t0 - T / 2) / T)
        np.testing.assert_allclose(f.stabilised_point, g.contact(k), atol=1.5)


def test_step_lengths_helpers():
    def fp(i, x):
        return Footprint(i, 0, np.array([x, 0.0]), np.array([x, 0.0]), i, i, 1)
    fps = [fp(30, 50.0), fp(10, 10.0), fp(20, 30.0)]
    np.testing.assert_allclose(step_lengths(fps), [20.0, 20.0])
    np.testing.assert_allclose(stride_lengths(fps), [40.0])
    assert step_lengths(fps[:1]).shape == (0,) and stride_lengths(fps[:2]).shape == (0,)


def test_neighbour_search_matches_brute_force():
    rng = np.random.default_rng(3)
    for _ in range(100):
        a = rng.uniform(0, 20, (int(rng.integers(0, 40)), 2))
        b = rng.uniform(0, 20, (int(rng.integers(0, 40)), 2))
        tol = float(rng.uniform(0, 3))
        ref = ((np.linalg.norm(a[:, None] - b[None], axis=2) <= tol).any(axis=1) if len(b)
               else np.zeros(len(a), bool))
        np.testing.assert_array_equal(_has_neighbour(a, b, tol), ref)


def test_degenerate_homography_gives_no_nan_footprint_and_no_warning():
    """A homography that sends the foot points to infinity (w = 0, e.g. a broken upstream estimate): those
    points are dropped quietly and no footprint is published with a NaN position."""
    import warnings

    g = Gait(T=24, direction=1, x0=60.0)
    det = FootprintDetector()
    out = []
    bad = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0]])  # w = 0: every point to infinity
    with warnings.catch_warnings():
        warnings.simplefilter('error', RuntimeWarning)
        for t in range(5 * 24):
            out += det.step(t, t * FRAME_NS, g.mask(t), bad if 30 <= t < 60 else np.eye(3))
            for p in g.peaks(5 * 24):
                if p + 10 == t:
                    out += det.add_peak(peak_event(p))
    assert out
    assert all(np.all(np.isfinite(f.image_point)) and np.all(np.isfinite(f.stabilised_point)) for f in out)
