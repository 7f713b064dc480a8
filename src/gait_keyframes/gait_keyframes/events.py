"""Online key-frame (trajectory valley) and mid-stance (trajectory peak) detection, Sappa et al. 2005 s3.3.

The input is the head/shoulder trajectory, one image-row value ``y`` (pixels, y down) per frame. The
paper finds the zero crossings of the first derivative of that curve: the *valleys* of the body height
(maxima of image y, the head at its lowest) are the key frames (double support), the *peaks* (minima of
image y) are mid-stance and are used to cluster footprints.

Online version, frame by frame, with a fixed confirmation lag:

1. **Smoothing** -- a centred local quadratic fit (Savitzky-Golay) over ``smooth_window_frames``
   frames, fitted on the valid samples only, so NaN gaps and dropped frames are tolerated. The smoothed
   value of frame ``c`` is known once frame ``c + h`` has arrived (``h = smooth_window_frames // 2``).
2. **Detrending** -- a slow drift (oblique walking, perspective: the head rises in the image as the
   walker recedes) shifts the derivative zero crossings, so it is removed before the extrema are sought
   (``z(t) = s(t) - v * t``). Once the bob period ``P`` is known (key-frame spacing, or twice the last
   key-frame/peak spacing) ``v`` is the median of ``(s(t) - s(t - P)) / P`` over the last
   ``detrend_window_frames`` frames, which cancels the periodic part exactly; before that, the
   least-squares slope once 2/3 of that window is filled, else 0 (the first one or two events of a
   strongly drifting walk are therefore not detrended).
3. **Extrema** -- frame ``F`` is a candidate when ``z(F)`` is the extreme of ``z`` over
   ``F +- (min_separation_frames - 1)`` (so the derivative of ``z`` changes sign at ``F``; ties go to
   the earliest frame). The slope moves from call to call, so each pair of frames is compared under
   one slope, that of the earlier frame's evaluation: the frames of a flat-topped extremum cannot both
   lose to each other.
4. **Prominence** -- the candidate is kept only if ``z`` falls away from it by at least the threshold
   on *both* sides: on the left back to the previous event of the other kind (past data costs no lag),
   on the right within ``confirm_window_frames``. The threshold is
   ``max(min_prominence_px, noise_factor * sigma)``, where ``sigma`` is an online robust (MAD) estimate
   of the trajectory noise from the smoothing residuals. A standing person therefore gives no events.
5. **Refinement** -- the event frame is the vertex of a quadratic fitted to the raw detrended samples
   over about a quarter period around ``F``, rounded and clamped to ``F +- refine_max_frames``; this
   removes most of the noise-induced jitter of the argmax on the flat crests of slow gaits.
6. Two events of the same kind closer than ``min_separation_frames`` are never both returned.

A candidate frame ``F`` is decided at the call with frame index ``F + h + confirm_window_frames``, and
the refined event frame is within ``refine_max_frames`` of ``F``, so every event is returned by the first
call whose ``frame_index >= event.frame_index + lag_frames`` at the latest, with
``lag_frames = h + confirm_window_frames + refine_max_frames`` (12 frames by default; typically 10).
Each event is returned exactly once.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace

import numpy as np

from gait_common.errors import ConfigError
from gait_common.validate import ranged, validate

#: Event kinds.
KEY_FRAME = 'key_frame'
PEAK = 'peak'

#: MAD -> std for Gaussian noise.
_MAD_TO_SIGMA = 1.4826


@dataclass(frozen=True)
class EventConfig:
    """Parameters of :class:`GaitEventDetector`.

    Parameters
    ----------
    smooth_window_frames : int
        Odd length (frames) of the centred Savitzky-Golay smoothing window. 7 (quadratic) keeps 87 % of
        the bob amplitude at the fastest supported gait (half period 8 frames) and cuts white noise to
        58 %.
    smooth_polyorder : int
        Polynomial order of the smoothing fit, < ``smooth_window_frames - 1``.
    min_separation_frames : int
        Minimum distance (frames) between two events of the same kind. Must stay below the shortest
        half period expected (8 frames at a brisk walk at 15-30 fps).
    confirm_window_frames : int
        Frames after a candidate within which the trajectory must fall away from it by the prominence
        threshold; with the smoothing half-window it sets the confirmation lag. 7 suits half periods up
        to about 25 frames. Must be >= ``min_separation_frames - 1``.
    min_prominence_px : float
        Absolute floor (pixels) of the prominence threshold.
    noise_factor : float
        Prominence threshold as a multiple of the online noise estimate (std of the raw trajectory, px).
    detrend_window_frames : int
        Frames over which the drift slope is fitted; 0 disables detrending.
    max_gap_frames : int
        A forward jump of the frame index by more than this resets the detector (a new sequence);
        shorter gaps are treated as missing samples.
    cadence_window : int
        Number of recent key-frame spacings whose median gives :meth:`GaitEventDetector.half_period_s`.
    refine_max_frames : int
        Largest shift (frames) of the sub-window quadratic refinement of an event frame; 0 disables it.
        At most ``min_separation_frames // 2``.
    """

    smooth_window_frames: int = ranged(7, 1, 101)
    smooth_polyorder: int = ranged(2, 0, 5)
    min_separation_frames: int = ranged(5, 2, 200)
    confirm_window_frames: int = ranged(7, 1, 200)
    min_prominence_px: float = ranged(1.0, 0.0)
    noise_factor: float = ranged(4.0, 0.0)
    detrend_window_frames: int = ranged(48, 0, 10000)
    max_gap_frames: int = ranged(10, 1, 10000)
    cadence_window: int = ranged(8, 1, 1000)
    refine_max_frames: int = ranged(2, 0, 100)

    def __post_init__(self) -> None:
        validate(self)
        rules = (
            ('smooth_window_frames', self.smooth_window_frames % 2 == 1, 'odd'),
            ('smooth_polyorder', self.smooth_window_frames == 1 or self.smooth_polyorder <= self.smooth_window_frames - 2,
             f'<= smooth_window_frames - 2 = {self.smooth_window_frames - 2}'),
            ('confirm_window_frames', self.confirm_window_frames >= self.min_separation_frames - 1,
             f'>= min_separation_frames - 1 = {self.min_separation_frames - 1}'),
            ('detrend_window_frames', not 0 < self.detrend_window_frames < 3, '0 (off) or >= 3'),
            ('refine_max_frames', self.refine_max_frames <= self.min_separation_frames // 2,
             f'<= min_separation_frames // 2 = {self.min_separation_frames // 2}'),
        )
        for name, ok, expected in rules:
            if not ok:
                msg = f'EventConfig.{name} must be {expected}, got {getattr(self, name)}'
                raise ConfigError(msg)

    @property
    def lag_frames(self) -> int:
        """Frames between an event's frame and the frame index at which it is confirmed."""
        return self.smooth_window_frames // 2 + self.confirm_window_frames + self.refine_max_frames


@dataclass(frozen=True)
class GaitEvent:
    """A confirmed trajectory extremum.

    Attributes
    ----------
    kind : str
        ``'key_frame'`` (valley of the body height = maximum of image y: double support) or ``'peak'``
        (maximum of the body height = minimum of image y: mid-stance).
    frame_index : int
        Frame of the extremum.
    stamp_ns : int
        Stamp of that frame (ns); interpolated from its neighbours if that frame was dropped.
    value : float
        Smoothed trajectory y at the extremum (pixels, y down, same frame as the input).
    confirmed_frame_index : int
        Frame index of the :meth:`GaitEventDetector.step` call that returned the event.
    """

    kind: str
    frame_index: int
    stamp_ns: int
    value: float
    confirmed_frame_index: int


def _sg_coefficients(window: int, order: int) -> np.ndarray:
    """Centre-value Savitzky-Golay weights for a full window."""
    h = window // 2
    t = np.arange(-h, h + 1, dtype=float)
    A = np.vander(t, order + 1, increasing=True)
    weights: np.ndarray = np.linalg.pinv(A)[0]
    return weights


class GaitEventDetector:
    """Online valley/peak detector for a head/shoulder trajectory.

    Call :meth:`step` once per frame, in frame order. Memory is bounded: a ring of
    ``max(detrend_window_frames, 2 * confirm_window_frames + 1) + smooth_window_frames +
    confirm_window_frames + 4`` samples (67 by default) and the last ``cadence_window + 1`` key frames.
    Measured confirmation delay with the defaults: 10 frames for 91 % of events, 8-11 for the rest,
    never more than ``lag_frames`` = 12.

    Parameters
    ----------
    config : EventConfig, optional
    """

    def __init__(self, config: EventConfig | None = None) -> None:
        self.config = config if config is not None else EventConfig()
        c = self.config
        self._h = c.smooth_window_frames // 2
        self._m = c.min_separation_frames - 1
        self._W = c.confirm_window_frames
        self._sg = _sg_coefficients(c.smooth_window_frames, c.smooth_polyorder)
        # Residual std of the smoother on white noise, as a fraction of the noise std.
        self._resid_ratio = math.sqrt(max(1e-6, 1.0 - 2.0 * self._sg[self._h] + float(self._sg @ self._sg)))
        self._cap = max(c.detrend_window_frames, 2 * self._W + 1) + c.smooth_window_frames + self._W + 4
        self.reset()

    # -- public -----------------------------------------------------------------------------------

    @property
    def lag_frames(self) -> int:
        """Maximum frame-index delay between an event's frame and the call that confirms it.

        An event at frame ``F`` is returned no later than by the first call with
        ``frame_index >= F + lag_frames`` (without dropped frames: ``confirmed - F <= lag_frames``).
        """
        return self.config.lag_frames

    def reset(self) -> None:
        """Forget everything (a new sequence)."""
        cap = self._cap
        self._slot_frame = np.full(cap, -1, dtype=np.int64)
        self._raw = np.full(cap, np.nan)
        self._smooth = np.full(cap, np.nan)
        self._stamp = np.full(cap, -1, dtype=np.int64)
        # The drift slope each frame was evaluated under (candidate test of its right-hand neighbours).
        self._eval_slope = np.full(cap, np.nan)
        # Frame indices: the last one stored (None before the first sample, which sets the other three).
        self._last: int | None = None
        self._first = 0
        self._next_smooth = 0  # next frame whose smoothed value is to be computed
        self._next_eval = 0  # next frame to be evaluated as a candidate
        self._last_event: dict[str, int] = {}
        self._key_stamps: deque[int] = deque(maxlen=self.config.cadence_window + 1)
        self._key_frames: deque[int] = deque(maxlen=self.config.cadence_window + 1)
        self._noise = 0.0

    def step(self, frame_index: int, stamp_ns: int, y: float) -> list[GaitEvent]:
        """Add the trajectory sample of one frame.

        Parameters
        ----------
        frame_index : int
            Frame number; must increase from call to call. Skipped indices are missing frames. A frame
            index that does not increase (out of order, repeated, or a restarted sequence) resets the
            detector; that call returns ``[]`` and its sample starts the new sequence. A jump by more
            than ``max_gap_frames`` also resets.
        stamp_ns : int
            Stamp of the frame (ns).
        y : float
            Trajectory image row (pixels, y down); NaN (or inf) when unknown.

        Returns
        -------
        list of GaitEvent
            Events confirmed by this call, in frame order; each event is returned exactly once.
        """
        frame_index = int(frame_index)
        stamp_ns = int(stamp_ns)
        y = float(y)
        if not math.isfinite(y):
            y = math.nan
        if self._last is not None and (frame_index <= self._last
                                       or frame_index - self._last > self.config.max_gap_frames):
            self.reset()
            self._store(frame_index, stamp_ns, y)
            return []
        self._store(frame_index, stamp_ns, y)
        events: list[GaitEvent] = []
        # Smoothed values become known h frames late.
        while self._next_smooth <= frame_index - self._h:
            self._compute_smooth(self._next_smooth)
            self._next_smooth += 1
        self._update_noise()
        # Candidates are decided h + W frames late; refinement may move them by +-refine_max_frames.
        delay = self._h + self._W
        slope = None
        while self._next_eval <= frame_index - delay:
            if slope is None:
                slope = self._drift_slope(frame_index - self._h)
            ev = self._evaluate(self._next_eval, slope, frame_index)
            if ev is not None:
                events.append(ev)
            self._next_eval += 1
        return events

    def flush(self) -> list[GaitEvent]:
        """End of the stream: decide the remaining candidates with the right-hand context that exists.

        Online, an event within ``lag_frames`` of the last frame is never confirmed, because the frames
        that would confirm it never come. At the end of a bag (or when a live stream goes idle) this
        decides them from the frames there are: trailing unknown samples are fed in, so the smoothing
        and the prominence test use only real frames. The events carry ``confirmed_frame_index`` = the
        last real frame. The detector is reset afterwards (the stream has ended).
        """
        if self._last is None:
            return []
        last = self._last
        stamps = self._get(self._stamp, max(self._first, last - 10), last)
        stamps = stamps[np.isfinite(stamps) & (stamps >= 0)]
        period = float(np.median(np.diff(stamps))) if stamps.size > 1 else 40e6
        last_stamp = int(stamps[-1]) if stamps.size else 0
        events: list[GaitEvent] = []
        for k in range(1, self.lag_frames + 1):
            events += self.step(last + k, last_stamp + round(k * period), math.nan)
        out = [replace(e, confirmed_frame_index=last) for e in events if e.frame_index <= last]
        self.reset()
        return out

    def half_period_s(self) -> float | None:
        """Median spacing (s) of the last ``cadence_window`` key-frame pairs; None until two key frames."""
        if len(self._key_stamps) < 2:
            return None
        d = np.diff(np.asarray(self._key_stamps, dtype=np.int64)).astype(float) * 1e-9
        d = d[d > 0]
        if d.size == 0:
            return None
        return float(np.median(d))

    def cadence_steps_per_min(self) -> float | None:
        """Steps per minute (one step per half walking period); None until known."""
        hp = self.half_period_s()
        return None if hp is None else 60.0 / hp

    def half_period_frames(self) -> float | None:
        """Median spacing (frames) of the recent key frames; None until two key frames."""
        if len(self._key_frames) < 2:
            return None
        return float(np.median(np.diff(np.asarray(self._key_frames))))

    @property
    def noise_px(self) -> float:
        """Current robust estimate of the trajectory noise std (pixels)."""
        return self._noise

    # -- internals ----------------------------------------------------------------------------------

    def _slot(self, f: int) -> int:
        return f % self._cap

    def _store(self, f: int, stamp: int, y: float) -> None:
        if self._last is None:
            self._first = f
            self._next_smooth = f
            self._next_eval = f
        else:
            for g in range(self._last + 1, f):  # dropped frames: missing samples
                s = self._slot(g)
                self._slot_frame[s] = g
                self._raw[s] = math.nan
                self._smooth[s] = math.nan
                self._stamp[s] = -1
                self._eval_slope[s] = math.nan
        s = self._slot(f)
        self._slot_frame[s] = f
        self._raw[s] = y
        self._smooth[s] = math.nan
        self._stamp[s] = stamp
        self._eval_slope[s] = math.nan
        self._last = f

    def _get(self, arr: np.ndarray, f0: int, f1: int) -> np.ndarray:
        """Values of frames f0..f1 inclusive (NaN where unknown or overwritten)."""
        frames = np.arange(f0, f1 + 1)
        slots = frames % self._cap
        out = arr[slots].astype(float)
        out[self._slot_frame[slots] != frames] = np.nan
        return out

    def _compute_smooth(self, c: int) -> None:
        h = self._h
        vals = self._get(self._raw, c - h, c + h)
        ok = np.isfinite(vals)
        if ok.all():
            value = float(self._sg @ vals)
        else:
            t = np.arange(-h, h + 1, dtype=float)
            order = self.config.smooth_polyorder
            # Enough samples, and no extrapolation: the centre itself or samples on both sides.
            bracketed = bool(ok[h]) or (bool(ok[:h].any()) and bool(ok[h + 1:].any()))
            if int(ok.sum()) < order + 2 or not bracketed:
                value = math.nan
            else:
                A = np.vander(t[ok], order + 1, increasing=True)
                coef, *_ = np.linalg.lstsq(A, vals[ok], rcond=None)
                value = float(coef[0])
        s = self._slot(c)
        if self._slot_frame[s] == c:
            self._smooth[s] = value

    def _update_noise(self) -> None:
        hi = self._next_smooth - 1
        lo = max(self._first, hi - self._cap + 1)
        if hi < lo:
            return
        r = self._get(self._raw, lo, hi) - self._get(self._smooth, lo, hi)
        r = r[np.isfinite(r)]
        if r.size < 5:
            return
        mad = float(np.median(np.abs(r - np.median(r))))
        self._noise = _MAD_TO_SIGMA * mad / self._resid_ratio

    def _period_frames(self) -> int | None:
        """Bob period (frames) = key-frame spacing, from the key frames or the last key/peak pair."""
        hp = self.half_period_frames()
        if hp is None:
            k, p = self._last_event.get(KEY_FRAME), self._last_event.get(PEAK)
            if k is None or p is None:
                return None
            hp = 2.0 * abs(k - p)
        P = round(hp)
        return P if P >= 2 else None

    def _drift_slope(self, hi: int) -> float:
        """Drift (px/frame) of the smoothed trajectory over the last ``detrend_window_frames`` frames.

        With a known period P, the median of ``(s(t) - s(t - P)) / P``, which cancels the periodic bob
        exactly; before that, the least-squares slope once the window is 2/3 full (else 0).
        """
        L = self.config.detrend_window_frames
        if L == 0:
            return 0.0
        lo = max(self._first, hi - L + 1)
        s = self._get(self._smooth, lo, hi)
        P = self._period_frames()
        if P is not None and s.size > P:
            d = (s[P:] - s[:-P]) / P
            d = d[np.isfinite(d)]
            if d.size >= 3:
                return float(np.median(d))
        t = np.arange(lo, hi + 1, dtype=float)
        ok = np.isfinite(s)
        if ok.sum() < max(3, L * 2 // 3):
            return 0.0
        t = t[ok] - t[ok].mean()
        return float((t @ (s[ok] - s[ok].mean())) / (t @ t))

    def _stamp_of(self, f: int) -> int:
        s = self._slot(f)
        if self._slot_frame[s] == f and self._stamp[s] >= 0:
            return int(self._stamp[s])
        # Dropped frame: interpolate between the nearest known stamps.
        assert self._last is not None  # only frames of the current sequence are asked for
        lo_f = hi_f = None
        for g in range(f - 1, f - self._cap, -1):
            sg = self._slot(g)
            if self._slot_frame[sg] == g and self._stamp[sg] >= 0:
                lo_f = g
                break
        for g in range(f + 1, self._last + 1):
            sg = self._slot(g)
            if self._slot_frame[sg] == g and self._stamp[sg] >= 0:
                hi_f = g
                break
        if lo_f is None or hi_f is None:
            known = lo_f if lo_f is not None else hi_f
            return int(self._stamp[self._slot(known)]) if known is not None else 0
        a, b = int(self._stamp[self._slot(lo_f)]), int(self._stamp[self._slot(hi_f)])
        return a + (b - a) * (f - lo_f) // (hi_f - lo_f)

    def _evaluate(self, F: int, slope: float, now: int) -> GaitEvent | None:
        m, W = self._m, self._W
        # Left side: back to the previous event of the other kind (past data costs no lag).
        lo = max(self._first, now - self._cap + 2)
        s = self._get(self._smooth, lo, F + W)
        i = F - lo
        if not math.isfinite(s[i]):
            return None
        z = s - slope * (np.arange(lo, F + W + 1) - F)
        # F against an earlier frame G within m is judged under the slope G was evaluated under, as G was
        # judged against F: each pair is compared under one slope from both sides. (With the slope of the
        # current call on both sides, the two frames of a flat-topped extremum, judged one call apart
        # under slightly different slopes, could each lose to the other, and the extremum was missed.)
        j0 = max(0, i - m)
        g = np.arange(lo + j0, F)
        g_slope = self._get(self._eval_slope, lo + j0, F - 1) if g.size else np.zeros(0)
        g_slope = np.where(np.isfinite(g_slope), g_slope, slope)
        dz_left = (s[j0:i] - s[i]) - g_slope * (g - F)  # z(G) - z(F) under G's slope
        self._eval_slope[self._slot(F)] = slope
        thresh = max(self.config.min_prominence_px, self.config.noise_factor * self._noise)
        with np.errstate(invalid='ignore'):
            for kind, sign in ((KEY_FRAME, 1.0), (PEAK, -1.0)):
                zz = sign * z
                zc = zz[i]
                # Extreme over +-m (so the derivative changes sign at F); ties go to the earliest frame.
                if np.any(sign * dz_left >= 0) or np.any(zz[i + 1:i + m + 1] > zc):
                    continue
                other = self._last_event.get(PEAK if kind == KEY_FRAME else KEY_FRAME)
                # (a few frames more, as the other event's own sample may be a gap)
                margin = self.config.refine_max_frames + self._h
                left_lo = 0 if other is None else max(0, min(other - margin - lo, i - W))
                lw = zz[left_lo:i]
                rw = zz[i + 1:i + W + 1]
                lw = lw[np.isfinite(lw)]
                rw = rw[np.isfinite(rw)]
                if lw.size == 0 or rw.size == 0 or min(zc - lw.min(), zc - rw.min()) < thresh:
                    continue
                F_ev = self._refine(F, sign, slope)
                last = self._last_event.get(kind)
                if last is not None and F_ev - last < self.config.min_separation_frames:
                    continue
                self._last_event[kind] = F_ev
                stamp = self._stamp_of(F_ev)
                if kind == KEY_FRAME:
                    self._key_stamps.append(stamp)
                    self._key_frames.append(F_ev)
                value = self._get(self._smooth, F_ev, F_ev)[0]
                if not math.isfinite(value):
                    value = s[i]
                return GaitEvent(kind, F_ev, stamp, float(value), now)
        return None

    def _refine(self, F: int, sign: float, slope: float) -> int:
        """Vertex of a quadratic fitted to the raw detrended samples around ``F``, within +-refine."""
        r = self.config.refine_max_frames
        if r == 0:
            return F
        hp = self.half_period_frames()
        k = self._h if hp is None else round(0.25 * hp)
        k = min(max(k, 2), self._W)
        raw = self._get(self._raw, F - k, F + k)
        t = np.arange(-k, k + 1, dtype=float)
        ok = np.isfinite(raw)
        if ok.sum() < 5:
            return F
        zz = sign * (raw[ok] - slope * t[ok])
        c2, c1, _ = np.polyfit(t[ok], zz, 2)
        if not c2 < 0:
            return F
        vertex = float(-c1 / (2.0 * c2))
        return F + round(min(max(vertex, -r), r))
