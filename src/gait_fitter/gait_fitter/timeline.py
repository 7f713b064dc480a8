"""The key-frame timeline: frames of the current pass, key frames, footprints, turns, and each frame's phase.

Timing. Key frames (double support) alternate legs: phase 0 (right leg leading) and 0.5 (left leading);
each key frame adds ``0.5 * round(dt / half_period)`` to the previous one's phase (a missed key frame
does not swap the legs). The phase of a frame is interpolated between the bracketing key frames, or
extrapolated with the current half period (upstream's, else from our key frames, else estimated from the
masks' feet-spread autocorrelation, else ``default_half_period_s``), all by stamps, not indices. The
bracket (timing class, previous / next key frame) is decided by the key frames' stamps, the phase by their
key instants ``t`` (the stamp, or the stamp refined by RQI, :mod:`gait_fitter.tuning`).

Hip weights. ``kappa_i`` (the hip factor of key frame i, :mod:`gait_fitter.placement`) applies from a quarter
cycle before key frame i to halfway to key frame i + 1, i.e. to the frames whose nearest key frame is i (the
paper; the switch falls at mid-stance where both hips are near 0, so the jump is small).

Pivot foot (Fig. 7). Between key frames i and i + 1 the foot that led at i stays planted; its position is the
key frame's leading sole point plus whole steps.

Passes. A walker turning back: ``turn_confirm_steps`` steps (footprint to footprint on the floor), each longer
than ``turn_min_step_m``, against the direction of the step before them end the pass. The fitter then releases
what it holds from before the turn, this timeline forgets the pass's key frames, footprints and frames (the body
and the factors stay), and a new pass starts at the turn.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from gait_fitter.config import FitterConfig
from gait_fitter.fitdata import TIMING_AFTER, TIMING_BEFORE, TIMING_BETWEEN, CycleInfo, FootprintInfo, Frame

#: ``floor_of(footprint) -> (x, y)`` on the floor (m), or None.
FloorOf = Callable[[FootprintInfo], np.ndarray | None]


@dataclass
class KeyFrame:
    """A key frame of the current pass and what has been measured at it."""

    index: int
    stamp: int
    #: Half cycles since the first key frame of the pass.
    half: int
    phase: float
    #: 'r' or 'l': the leg that leads at this double support.
    lead_side: str
    #: Step length on the floor (m) and the leading / trailing sole points (ground x, y).
    step_m: float = math.nan
    lead_xy: np.ndarray | None = None
    trail_xy: np.ndarray | None = None
    #: Where the step comes from: 'none', 'quick' (feet extent of the mask), 'silhouette' (RQI search),
    #: 'footprints' (the closed chain) or 'predicted' (the previous key frame's step).
    source: str = 'none'
    height_m: float = math.nan
    #: Time of the key instant (ns): the stamp, or the stamp refined by RQI.
    t: int = 0
    time_refined: bool = False
    #: A silhouette step search / key-instant search for this key frame is queued or running.
    sil_pending: bool = False
    time_pending: bool = False

    def __post_init__(self) -> None:
        self.t = self.t or self.stamp


@dataclass(frozen=True)
class Timing:
    """Phase, pivot foot and hip weights of a frame (:meth:`Timeline.timing`)."""

    #: Phase in cycles since the first key frame's (not wrapped).
    phase_abs: float
    #: ``TIMING_BETWEEN`` / ``TIMING_AFTER`` / ``TIMING_BEFORE``.
    timing: str
    #: Frame indices of the previous / next key frame (-1: none).
    prev: int
    next: int
    yaw: float
    #: The planted foot ('l' or 'r') and its sole point on the floor (None: not known).
    stance_side: str
    stance_xy: np.ndarray | None
    #: ``(key frame, weight)`` pairs whose kappas make this frame's.
    kappa_w: tuple[tuple[KeyFrame, float], ...]


def _finite(v: float) -> float:
    return v if math.isfinite(v) else 0.0


class Timeline:
    """Frames, key frames and footprints of the current pass (bounded), and the half period and legs."""

    def __init__(self, config: FitterConfig) -> None:
        c = self.config = config
        #: Valid frames of the pass kept for the searches and measurements (the last ``window_frames``).
        self.window: deque[Frame] = deque(maxlen=c.window_frames)
        self.key_frames: list[KeyFrame] = []
        #: Footprints of the pass by peak frame index.
        self.footprints: dict[int, FootprintInfo] = {}
        #: Stamp of the start of the current pass (the last turn); older events are ignored.
        self.pass_start: int | None = None
        #: Stamp of a turn detected and not yet acted on.
        self.turn_at: int | None = None
        self.turns = 0
        #: Half period (s) in use, set by :meth:`refresh_half_period`.
        self.half_period = c.default_half_period_s
        self._cycle_half_period: float | None = None
        #: Phase of the first key frame of the pass (the leg assignment).
        self.phase0 = c.first_key_frame_phase
        #: Changes with every frame added and every pass (keys of cached derived values).
        self.version = 0
        #: The key-frame records need updating (new events, a new camera, a search result).
        self.dirty = False
        #: A key frame came since the last update.
        self.new_key_frame = False

    # -- input ---------------------------------------------------------------------------------------
    def add_frame(self, fr: Frame) -> None:
        self.window.append(fr)
        self.version += 1

    def update(self, cycle: CycleInfo, floor_of: FloorOf) -> bool:
        """Take the key frames and footprints the key-frame stage knows now; True if the pass's first key
        frame came. A turn found on the footprints is left in :attr:`turn_at`."""
        if cycle.half_period_s is not None and math.isfinite(cycle.half_period_s) and cycle.half_period_s > 0:
            self._cycle_half_period = float(cycle.half_period_s)
        start = self.pass_start
        history = self.config.key_frame_history
        for fp in cycle.footprints:
            if fp.peak_frame_index not in self.footprints and (start is None or fp.stamp_ns >= start):
                self.footprints[fp.peak_frame_index] = fp
                self.dirty = True
                self.turn_at = self.turn_at or self._detect_turn(floor_of)
        if len(self.footprints) > 2 * history:
            for k in sorted(self.footprints)[:len(self.footprints) - 2 * history]:
                del self.footprints[k]
        kfs = self.key_frames
        last = kfs[-1].stamp if kfs else None
        first = False
        for kf in sorted(cycle.key_frames, key=lambda k: k.stamp_ns):
            if (last is not None and kf.stamp_ns <= last) or (start is not None and kf.stamp_ns <= start):
                continue
            if kfs:
                prev = kfs[-1]
                hp = self.current_half_period()
                half = prev.half + max(1, round((kf.stamp_ns - prev.stamp) * 1e-9 / hp))
            else:
                half = 0
                first = True
            phase = (self.phase0 + 0.5 * half) % 1.0
            kfs.append(KeyFrame(int(kf.frame_index), int(kf.stamp_ns), half, phase, 'r' if phase < 0.25 else 'l'))
            last = kf.stamp_ns
            self.dirty = True
            self.new_key_frame = True
        if len(kfs) > history:
            del kfs[:len(kfs) - history]
        return first

    def _detect_turn(self, floor_of: FloorOf) -> int | None:
        """Stamp of a turn, or None: the last ``turn_confirm_steps`` steps (footprint to footprint on the floor,
        each longer than ``turn_min_step_m``; shorter ones, e.g. the feet side by side while turning, are
        skipped) all go against the one before them. The turn is put midway between the last footprint of
        the way there and the next one (the double support at which the walker turned)."""
        m, k = self.config.turn_min_step_m, self.config.turn_confirm_steps
        if m <= 0:
            return None
        seen = [(fp.stamp_ns, floor_of(fp)) for _, fp in sorted(self.footprints.items())][-8:]
        pts = [(t, xy) for t, xy in seen if xy is not None]
        steps = [(i, pts[i + 1][1][0] - pts[i][1][0]) for i in range(len(pts) - 1)]
        steps = [(i, d) for i, d in steps if abs(d) > m]
        if len(steps) < k + 1:
            return None
        i0, d0 = steps[-k - 1]
        if all(d * d0 < 0 for _, d in steps[-k:]) and i0 + 2 < len(pts):
            return int((pts[i0 + 1][0] + pts[i0 + 2][0]) // 2)
        return None

    def start_pass(self, start: int) -> None:
        """A new pass from ``start`` (the turn): forget the key frames, and the footprints and frames before it."""
        self.pass_start = start
        self.turns += 1
        self.key_frames = []
        self.footprints = {k: fp for k, fp in self.footprints.items() if fp.stamp_ns >= start}
        kept = [f for f in self.window if f.stamp >= start]
        self.window.clear()
        self.window.extend(kept)
        self.phase0 = self.config.first_key_frame_phase
        self.version += 1
        self.dirty = True
        self.new_key_frame = False

    # -- half period and legs ---------------------------------------------------------------------------
    def current_half_period(self) -> float:
        """Half period: the key-frame stage's, else from our key frames, else from the silhouettes, else default."""
        if self._cycle_half_period is not None:
            return self._cycle_half_period
        kfs = self.key_frames
        if len(kfs) >= 2:
            d = [(b.stamp - a.stamp) * 1e-9 / (b.half - a.half) for a, b in zip(kfs[:-1], kfs[1:], strict=True)]
            return float(np.median(d[-4:]))
        if self.config.estimate_half_period:
            hp = self.silhouette_half_period()
            if hp is not None:
                return hp
        return self.config.default_half_period_s

    def refresh_half_period(self) -> None:
        self.half_period = self.current_half_period()

    def silhouette_half_period(self) -> float | None:
        """Half period from the buffered masks: autocorrelation of the feet-region width / height.

        The feet spread peaks at every double support, so the signal repeats every half cycle. Frames are
        resampled on a regular grid by stamp (dropped frames are interpolated); the lag of the highest
        autocorrelation peak in 0.3..0.8 s is refined by a parabola. None if the peak is weak (< 0.4) or the
        frames span fewer than 2.5 half periods.
        """
        fr = [f for f in self.window if f.valid][-75:]
        if len(fr) < 12:
            return None
        t = np.array([f.stamp for f in fr], float) * 1e-9
        x = np.array([(f.silhouette.feet_hi_u - f.silhouette.feet_lo_u) / f.silhouette.roi[3] for f in fr])
        dt = float(np.median(np.diff(t)))
        if not dt > 0:
            return None
        lo, hi = max(1, int(math.ceil(0.3 / dt))), int(math.floor(0.8 / dt))
        grid = np.arange(t[0], t[-1] + 1e-9, dt)
        if grid.size < lo + 4 or hi <= lo:
            return None
        y = np.interp(grid, t, x)
        y = y - y.mean()
        den = float(np.dot(y, y))
        if den <= 0:
            return None
        hi = min(hi, grid.size - 4)
        if hi <= lo:
            return None
        ac = np.array([np.dot(y[:-k], y[k:]) / den * grid.size / (grid.size - k) for k in range(1, hi + 2)])
        k = lo + int(np.argmax(ac[lo - 1:hi]))
        if ac[k - 1] < 0.4 or grid.size < 2.5 * k:
            return None  # weak, or fewer than 2.5 half periods seen
        lag = float(k)
        if 1 < k < ac.size:
            a, b, c = ac[k - 2], ac[k - 1], ac[k]
            denom = a - 2 * b + c
            lag = k + (0.5 * (a - c) / denom if denom < 0 else 0.0)
        return float(lag * dt)

    def set_phase0(self, phase0: float) -> None:
        """(Re)assign the legs: the first key frame remembered gets ``phase0``; what was measured at each
        key frame (step, feet, key instant) is forgotten."""
        self.phase0 = phase0
        for kf in self.key_frames:
            kf.phase = (phase0 + 0.5 * kf.half) % 1.0
            kf.lead_side = 'r' if kf.phase < 0.25 else 'l'
            kf.step_m, kf.lead_xy, kf.trail_xy, kf.source = math.nan, None, None, 'none'
            kf.t, kf.time_refined = kf.stamp, False

    # -- look-ups ------------------------------------------------------------------------------------
    def valid_frames(self) -> list[Frame]:
        return [f for f in self.window if f.valid]

    def frame(self, index: int) -> Frame | None:
        """The frame of ``index`` in the window, if kept."""
        for f in reversed(self.window):
            if f.index == index:
                return f
            if f.index < index:
                return None
        return None

    def near_frames(self, kf: KeyFrame) -> list[Frame]:
        """Frames within ``key_frame_time_window`` half periods of key frame ``kf``."""
        w = self.config.key_frame_time_window * self.half_period * 1e9
        return [f for f in self.window if f.valid and abs(f.stamp - kf.stamp) <= w]

    def frames_after_complete(self, kf: KeyFrame) -> bool:
        """The window holds the frames up to ``key_frame_time_window`` half periods after ``kf``."""
        latest = self.window[-1].stamp if self.window else 0
        return latest >= kf.stamp + self.config.key_frame_time_window * self.half_period * 1e9

    def key_frame_footprints(self, i: int) -> tuple[FootprintInfo | None, FootprintInfo | None]:
        """The trailing and the leading footprint of the double support at key frame ``i`` (or None)."""
        kfs, kf = self.key_frames, self.key_frames[i]
        hp = self.half_period * 1e9
        prev_t = kfs[i - 1].stamp if i > 0 else kf.stamp - 1.5 * hp
        next_t = kfs[i + 1].stamp if i + 1 < len(kfs) else kf.stamp + 1.5 * hp
        trail = lead = None
        for fp in sorted(self.footprints.values(), key=lambda f: f.stamp_ns):
            if prev_t < fp.stamp_ns < kf.stamp:
                trail = fp
            elif kf.stamp < fp.stamp_ns < next_t and lead is None:
                lead = fp
        return trail, lead

    # -- timing --------------------------------------------------------------------------------------
    @staticmethod
    def stance(k: KeyFrame, dh: float, u: np.ndarray) -> tuple[str, np.ndarray | None]:
        """Pivot foot ``dh`` half cycles after key frame ``k`` (negative: before it)."""
        j = int(math.floor(dh))
        other = 'l' if k.lead_side == 'r' else 'r'
        side = k.lead_side if j % 2 == 0 else other
        step = _finite(k.step_m)
        if j >= 0:
            xy = None if k.lead_xy is None else k.lead_xy + j * step * u
        else:
            xy = None if k.trail_xy is None else k.trail_xy + (j + 1) * step * u
        return side, xy

    def timing(self, stamp: int, yaw: float) -> Timing:
        """Phase, pivot foot and hip weights of a frame at ``stamp`` walking along heading ``yaw``."""
        kfs = self.key_frames
        hp = self.half_period
        u = np.array([math.cos(yaw), math.sin(yaw)])
        ph0 = self.phase0
        i = None
        for j in range(len(kfs) - 1, -1, -1):
            if kfs[j].stamp <= stamp:
                i = j
                break
        kappa_w: tuple[tuple[KeyFrame, float], ...]
        if i is None or i == len(kfs) - 1:
            k = kfs[0] if i is None else kfs[i]
            dh = (stamp - k.t) * 1e-9 / hp
            phase_abs = ph0 + 0.5 * (k.half + dh)
            timing = TIMING_BEFORE if i is None else TIMING_AFTER
            prev_i, next_i = (-1, k.index) if i is None else (k.index, -1)
            kappa_w = ((k, 1.0),)
        else:
            k, k2 = kfs[i], kfs[i + 1]
            frac = (stamp - k.t) / max(1, k2.t - k.t)
            dh = (k2.half - k.half) * frac
            phase_abs = ph0 + 0.5 * (k.half + dh)
            timing, prev_i, next_i = TIMING_BETWEEN, k.index, k2.index
            kappa_w = ((k, 1.0),) if frac < 0.5 else ((k2, 1.0),)
        stance_side, stance_xy = self.stance(k, dh, u)
        return Timing(phase_abs, timing, prev_i, next_i, yaw, stance_side, stance_xy, kappa_w)


__all__ = ['FloorOf', 'KeyFrame', 'Timeline', 'Timing']
