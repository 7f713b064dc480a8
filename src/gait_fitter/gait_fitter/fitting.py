"""Key-frame tuning of the generic motion model (Sappa et al. 2005, sec. 3.3) and a per-frame baseline.

``GaitFitter`` turns a stream of silhouettes plus the key frames / footprints found upstream into one
12-DOF pose per frame. No ROS here: the live node and the offline pipeline feed the same object frame by
frame, so both give identical, deterministic results (``refit()`` re-runs the factor search over the
buffered window on demand).

Key-frame mode (the paper)
--------------------------
Timing. Key frames (double support) alternate legs: phase 0 (right leg leading) and 0.5 (left leading);
each key frame adds ``0.5 * round(dt / half_period)`` to the previous one's phase (a missed key frame
does not swap the legs). The phase of a frame is interpolated between the bracketing key frames, or
extrapolated with the current half period (upstream's, else from our key frames, else estimated from the
masks' feet-spread autocorrelation, else ``default_half_period_s``) -- all by stamps, not indices.
Left/right: in a lateral silhouette they are NOT quite ambiguous -- the near leg is larger and its foot
a few pixels lower (perspective, camera above the floor), so a mirrored pose has IoU ~0.75-0.85 with the
original. ``leg_assignment='auto'`` (default) therefore tries both hypotheses at the first key frame and
keeps the one with the higher mean RQI over the buffered frames (``first_key_frame_phase`` first, kept on
a tie); ``'fixed'`` uses ``first_key_frame_phase``.

Hip (closed chain). At key frame i both feet are on the floor: the two footprints of that double
support (the trailing one, planted at key frame i - 1, and the leading one, planted at i) give the step
length on the floor, and ``MotionModel.kappa_for_step`` (the exact inverse of the body model; here a
tabulated version of it, so kappa follows the knee factor cheaply) gives ``kappa_i``. ``kappa_i`` applies
from a quarter cycle before key frame i to halfway to key frame i + 1, i.e. to the frames whose nearest
key frame is i (``kappa_blend='piecewise'``, the paper; the switch falls at mid-stance where both hips are
near 0, so the jump is small; ``'linear'`` interpolates between key frames instead). When the leading
footprint is not confirmed yet (online it comes about a quarter cycle after the key frame) the step is
measured from the silhouette: kappa (and, without any anchor, the feet midpoint) maximising the RQI at the
key frame, then jointly with the key instant over the frames around it (Nelder-Mead); the footprint value
replaces it once it arrives.

Placement (pivot foot, Fig. 7). Between key frames i and i + 1 the foot that led at i (A = A' = A'')
stays planted; the torso follows from A and the leg angles (``place_on_foot`` geometry), its height such
that the lower sole is on the floor (the model has no ankle: the stance heel rises late in stance, as in
``synthesis``). Feet: the sole points (below the ankle) of the footprints (``floor_xy`` or the
back-projected ``image_point``, shifted from the point on the foot, ``footprint_foot_fraction``, to the
sole point) along the walking line; their depth (ground y) is the walking line +- half the hip width, the
line from the masks' feet row (``depth_source='silhouette'``, default: a footprint contact point a pixel
above the floor contact is ~6 cm of depth at 5 m) or from the footprints. The foot planted at i is, by
continuity, the trailing foot of i + 1. Heading: 0 toward the image right, pi toward the left, from the
footprint progression, else from the silhouette centroid motion. Height: at each key frame from the
mask's head-top row at the walking-line depth, divided by the model's head-top height in the key frame
posture; median over the remembered key frames.

Factors (RQI). The knee factor maximising the mean RQI over subsampled recent frames (``search_max_frames``) is found by
golden-section search (~10 evaluations); then the shoulder and elbow factors together by a bounded
Nelder-Mead (~20-25 evaluations; ``arm_search`` also offers coordinate-wise golden, ~40, and a 7x7 grid,
49 -- same optimum on the synthetic benchmark, see ``gait_eval.bench_fitting``). Before the knee, the body
girth (``tune_width``, not in the paper) by golden-section. Online the factors are refined at every new
key frame within +-``refine_span`` of the current values, on the bounded window of recent masks;
already-released frames are not revisited.

Extensions beyond the paper (each can be switched off; all zero/False = the paper's open-loop model):
``key_frame_time_range_s`` refines each key instant by RQI (key frames come as whole frames, and with a
planted foot a phase error of half a frame moves the whole body); ``correction='template'`` places each
fitted frame on its silhouette: one render, then ``cv2.matchTemplate`` gives the overlap of every slide of
the torso along the heading (+-``position_search_m``) at once, and the union follows from the areas
(model pixels outside the image excluded), so the best slide is exact at search resolution; the motion
model's phase shift (+-``phase_search``) climbs from the previous frame's by three such alignments
(``correction='search'`` is the older Nelder-Mead over both, ``'none'`` the paper's open loop). The factor
searches score each candidate after that alignment, so the factors are not bent to absorb misplacement.
``tune_width``; ``tune_height`` (whole-sequence search only).

Release. ``release='immediate'`` (live default): each frame is fitted when it comes, its phase
extrapolated from the last key frame. ``'next_key_frame'``: it waits for the key frame after it (phase
interpolated; the refined output). ``'end'`` (the offline default of ``process``): every frame is held to
the end of the stream (at most ``hold_max_frames``) and the factors are searched once, over frames spread
over the whole sequence, as the paper's offline mode does.

Cost (amortised searches)
-------------------------
Every search (leg assignment, silhouette kappa, key instants, factors) is a generator queued by
``_prepare`` and advanced by ``search_budget`` RQI renders per ``step()`` (placement searches first, then
key instants, then factors; a running factor search is preempted by a new key frame's placement search);
its result applies when it ends. Frames of the first key frame can be held until its searches end
(``hold_for_first_search``, off by default: in the live chain it held every frame until the stream's end,
seconds of latency and one burst of output, since the budgeted searches keep running). The order depends only on the frame sequence, so offline == online and
``step()`` stays deterministic; ``flush()`` / ``refit()`` finish all pending searches. Until a key frame's
silhouette search ends, its step is the quick estimate from the feet extent of its mask (source 'quick').
Search RQIs render at 1/``rqi_downsample`` resolution with ``rqi_samples`` surface samples, only in the
overlap of the model's and the silhouette's boxes (``SilhouetteRenderer.render_in_box``); the output model
mask and ``FitResult.rqi`` are full resolution. Later factor refinements use brackets that narrow to 3x the
last change (``refine_span_min``). Per fitted frame: one full-resolution render plus the correction
(3-4 search renders with 'template', ``correction_max_evals`` with 'search').
Measured figures (accuracy, renders and CPU per frame, side by side with the per-frame mode and the
untuned prior) are in ``docs/fitting.md`` and ``docs/benchmarks.md``, regenerated by their scripts.

Per-frame mode (the baseline)
-----------------------------
Every frame independently: the 8 limb angles plus the torso x / z are optimised by a compass (pattern)
search on the RQI (``per_frame_max_evals``), starting from the previous frame's solution (shifted with the
silhouette), with no key frames and no motion-model timing.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import cv2
import numpy as np

from gait_common.camera import CameraModel
from gait_fitter.body import BodyShape
from gait_fitter.config import (  # noqa: F401  (re-exported)
    ARM_SEARCHES,
    CORRECTIONS,
    KAPPA_BLENDS,
    KAPPA_SOURCES,
    MODES,
    OFFLINE_OVERRIDES,
    RELEASES,
    FitterConfig,
)
from gait_fitter.kinematics import sole_offsets
from gait_fitter.motion import MotionModel
from gait_fitter.render import SilhouetteRenderer

TIMING_BETWEEN = 'between_key_frames'
TIMING_AFTER = 'after_last_key_frame'
TIMING_BEFORE = 'before_first_key_frame'
TIMING_PER_FRAME = 'per_frame'

#: Bounds of the limb angles in per-frame mode (rad), ANGLE_NAMES order.
ANGLE_LO = np.array([-0.9, -0.9, 0.0, 0.0, -1.2, -1.2, 0.0, 0.0])
ANGLE_HI = np.array([1.0, 1.0, 1.5, 1.5, 1.2, 1.2, 2.0, 2.0])
_KAPPA_GRID = np.linspace(0.0, 3.0, 301)
_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


# --------------------------------------------------------------------------------------------------
# Data types
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class KeyFrameInfo:
    """A confirmed key frame (double support, trajectory valley)."""

    frame_index: int
    stamp_ns: int


@dataclass(frozen=True)
class FootprintInfo:
    """A confirmed footprint (static points clustered around a trajectory peak)."""

    peak_frame_index: int
    stamp_ns: int
    image_point: tuple[float, float]
    first_frame_index: int
    last_frame_index: int
    floor_xy: tuple[float, float] | None = None


@dataclass(frozen=True)
class CycleInfo:
    """What the key-frame stage knew after a frame: most recent key frames / footprints, oldest first."""

    key_frames: tuple[KeyFrameInfo, ...] = ()
    footprints: tuple[FootprintInfo, ...] = ()
    half_period_s: float | None = None


@dataclass(frozen=True)
class FitInput:
    """One frame for :meth:`GaitFitter.step`."""

    frame_index: int
    stamp_ns: int
    mask: np.ndarray | None
    cycle: CycleInfo = field(default_factory=CycleInfo)
    status: str = 'ok'
    detail: str = ''


@dataclass
class FitResult:
    """Outcome of one frame (see the module docstring)."""

    frame_index: int
    stamp_ns: int
    fitted: bool
    reason: str
    detail: str = ''
    timing: str = ''
    pose: np.ndarray | None = None
    model_mask: np.ndarray | None = None
    rqi: float = math.nan
    phase: float = math.nan
    kappa: float = math.nan
    knee_scale: float = math.nan
    shoulder_scale: float = math.nan
    elbow_scale: float = math.nan
    prev_key_frame_index: int = -1
    next_key_frame_index: int = -1
    person_height_m: float = math.nan
    #: Shoulder curve offset in use (rad).
    shoulder_offset: float = math.nan


# --------------------------------------------------------------------------------------------------
# Small numeric helpers
# --------------------------------------------------------------------------------------------------
def golden_ask(lo: float, hi: float, tol: float):
    """Golden-section search as an ask/tell generator: yields points, is sent their values.

    Returns (``StopIteration.value``) ``(x_best, f_best, evaluations)``; ends excluded. Driving it with
    ``f`` (:func:`golden_max`) or incrementally (``GaitFitter``'s budgeted searches) gives the same points.
    """
    a, b = float(lo), float(hi)
    c = b - _GOLDEN * (b - a)
    d = a + _GOLDEN * (b - a)
    fc = yield c
    fd = yield d
    n = 2
    best = (c, fc) if fc >= fd else (d, fd)
    while b - a > tol:
        if fc >= fd:
            b, d, fd = d, c, fc
            c = b - _GOLDEN * (b - a)
            fc = yield c
            n += 1
            if fc > best[1]:
                best = (c, fc)
        else:
            a, c, fc = c, d, fd
            d = a + _GOLDEN * (b - a)
            fd = yield d
            n += 1
            if fd > best[1]:
                best = (d, fd)
    return best[0], best[1], n


def nelder_mead_ask(x0: np.ndarray, step: np.ndarray, lo: np.ndarray, hi: np.ndarray, *,
                    max_evals: int, xtol: float):
    """Bounded (clipped) Nelder-Mead maximisation as an ask/tell generator (see :func:`golden_ask`)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    x0 = np.clip(np.asarray(x0, float), lo, hi)
    n = x0.size
    simplex = [x0]
    for i in range(n):
        x = x0.copy()
        x[i] = x[i] + step[i] if x[i] + step[i] <= hi[i] else x[i] - step[i]
        simplex.append(np.clip(x, lo, hi))
    vals = []
    for x in simplex:
        vals.append((yield x))
    evals = n + 1
    while evals < max_evals:
        order = np.argsort(vals)[::-1]  # best first
        simplex = [simplex[i] for i in order]
        vals = [vals[i] for i in order]
        if max(np.max(np.abs(s - simplex[0])) for s in simplex[1:]) < xtol:
            break
        centroid = np.mean(simplex[:-1], axis=0)
        worst = simplex[-1]
        xr = np.clip(centroid + (centroid - worst), lo, hi)
        fr = yield xr
        evals += 1
        if fr > vals[0]:
            xe = np.clip(centroid + 2.0 * (centroid - worst), lo, hi)
            fe = yield xe
            evals += 1
            simplex[-1], vals[-1] = (xe, fe) if fe > fr else (xr, fr)
        elif fr > vals[-2]:
            simplex[-1], vals[-1] = xr, fr
        else:
            xc = np.clip(centroid + 0.5 * (worst - centroid), lo, hi) if fr <= vals[-1] else \
                np.clip(centroid + 0.5 * (xr - centroid), lo, hi)
            fc = yield xc
            evals += 1
            if fc > max(fr, vals[-1]):
                simplex[-1], vals[-1] = xc, fc
            else:  # shrink toward the best
                for i in range(1, n + 1):
                    simplex[i] = simplex[0] + 0.5 * (simplex[i] - simplex[0])
                    vals[i] = yield simplex[i]
                    evals += 1
    i = int(np.argmax(vals))
    return simplex[i], float(vals[i]), evals


def _drive(opt, f):
    """Run an ask/tell optimiser with a plain function ``f``."""
    try:
        x = next(opt)
        while True:
            x = opt.send(f(x))
    except StopIteration as e:
        return e.value


def _drive_g(opt, f_g):
    """Run an ask/tell optimiser with a generator function ``f_g`` (``yield from``-able, returns the value)."""
    try:
        x = next(opt)
        while True:
            v = yield from f_g(x)
            x = opt.send(v)
    except StopIteration as e:
        return e.value


def golden_max(f, lo: float, hi: float, tol: float) -> tuple[float, float, int]:
    """Maximise a unimodal ``f`` on ``[lo, hi]`` by golden-section search.

    Returns ``(x_best, f_best, evaluations)``; the best evaluated point (ends excluded) is returned.
    """
    return _drive(golden_ask(lo, hi, tol), f)


def nelder_mead_max(f, x0: np.ndarray, step: np.ndarray, lo: np.ndarray, hi: np.ndarray, *,
                    max_evals: int, xtol: float) -> tuple[np.ndarray, float, int]:
    """Maximise ``f`` with a bounded (clipped) Nelder-Mead simplex; returns ``(x, f, evaluations)``."""
    return _drive(nelder_mead_ask(x0, step, lo, hi, max_evals=max_evals, xtol=xtol), f)


def _finite(v: float) -> float:
    return v if math.isfinite(v) else 0.0


def _mask_stats(mask: np.ndarray) -> dict | None:
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(mask.any(axis=0))
    y0, y1, x0, x1 = int(rows[0]), int(rows[-1]), int(cols[0]), int(cols[-1])
    crop = np.ascontiguousarray(mask[y0:y1 + 1, x0:x1 + 1])
    ys, xs = np.nonzero(crop)
    h = y1 - y0 + 1
    # feet: the lowest 8 % of the silhouette; head: the top 3 %
    low = ys >= h - max(2, round(0.08 * h))
    top = ys <= max(1, round(0.03 * h))
    return {
        'roi': (x0, y0, x1 - x0 + 1, h), 'crop': crop, 'area': int(ys.size),
        'cx': float(xs.mean() + x0 + 0.5), 'cy': float(ys.mean() + y0 + 0.5),
        'bottom_v': float(y1 + 1), 'top_v': float(y0),
        'feet_u': float(0.5 * (xs[low].min() + xs[low].max() + 1) + x0),
        'feet_lo_u': float(xs[low].min() + x0), 'feet_hi_u': float(xs[low].max() + 1 + x0),
        'head_u': float(xs[top].mean() + x0 + 0.5),
    }


def _small_stats(st: dict, f: int) -> None:
    """Add the silhouette at 1/f resolution (a pixel is set when at least half of its f x f block is)."""
    if st.get('s_f') == f:
        return
    st['s_f'] = f
    x0, y0, w, h = st['roi']
    if f == 1:
        st['s_crop'], st['s_x0'], st['s_y0'], st['s_area'] = st['crop'], x0, y0, st['area']
        return
    X0, Y0 = x0 // f, y0 // f
    X1, Y1 = -(-(x0 + w) // f), -(-(y0 + h) // f)
    pad = np.zeros(((Y1 - Y0) * f, (X1 - X0) * f), np.uint8)
    pad[y0 - Y0 * f:y0 - Y0 * f + h, x0 - X0 * f:x0 - X0 * f + w] = st['crop']
    small = pad.reshape(Y1 - Y0, f, X1 - X0, f).sum(axis=(1, 3)) * 2 >= f * f
    st['s_crop'], st['s_x0'], st['s_y0'], st['s_area'] = small, X0, Y0, int(np.count_nonzero(small))


@dataclass
class _Frame:
    index: int
    stamp: int
    shape: tuple[int, int] | None = None
    stats: dict | None = None
    reason: str = ''
    detail: str = ''

    @property
    def valid(self) -> bool:
        return self.stats is not None and not self.reason

    @property
    def partial(self) -> bool:
        """The silhouette touches the image border (the person is cut)."""
        x0, y0, w, h = self.stats['roi']
        return x0 == 0 or y0 == 0 or x0 + w >= self.shape[1] or y0 + h >= self.shape[0]


@dataclass
class _KeyFrame:
    index: int
    stamp: int
    half: int  # half cycles since the first key frame seen
    phase: float
    lead_side: str
    step_m: float = math.nan
    lead_xy: np.ndarray | None = None
    trail_xy: np.ndarray | None = None
    source: str = 'none'
    height_m: float = math.nan
    #: Time of the key instant (ns): the stamp, or the stamp refined by RQI (``refine_key_frame_time``).
    t: int = 0
    time_refined: bool = False
    #: A silhouette kappa search / key-instant search for this key frame is queued or running.
    sil_pending: bool = False
    time_pending: bool = False

    def __post_init__(self) -> None:
        self.t = self.t or self.stamp


# --------------------------------------------------------------------------------------------------
# The fitter
# --------------------------------------------------------------------------------------------------
class GaitFitter:
    """Key-frame (paper) or per-frame fitting of the 12-DOF body to a stream of silhouettes."""

    def __init__(self, config: FitterConfig | None = None, camera: CameraModel | None = None) -> None:
        self.config = config or FitterConfig()
        self.model = MotionModel.load(self.config.motion_model or None)
        self._explicit_camera = camera
        self.camera: CameraModel | None = camera
        #: Evaluation counters (RQI evaluations of each search, renders, searches run).
        self.stats: dict[str, int] = {}
        self.reset()

    # -- public API ------------------------------------------------------------------------------
    def set_camera(self, camera: CameraModel) -> None:
        """Use ``camera`` from now on (positions derived from the old camera are recomputed lazily)."""
        self._explicit_camera = camera
        if self.camera is not None and camera.width == self.camera.width and camera.height == self.camera.height \
                and np.allclose(camera.K, self.camera.K) and camera.height_m == self.camera.height_m \
                and camera.pitch_rad == self.camera.pitch_rad:
            return
        self.camera = camera
        self._renderer = None
        self._drop_kf_jobs()
        for kf in self._kfs:
            kf.lead_xy = kf.trail_xy = None
            kf.source = 'none'
        self._kf_dirty = True

    def reset(self) -> None:
        """Forget everything seen (the configuration and an explicitly set camera are kept)."""
        c = self.config
        self.camera = self._explicit_camera
        self._renderer: SilhouetteRenderer | None = None
        self._body: BodyShape | None = None
        self._body_key: tuple[float, float] | None = None
        self._renderers: dict[tuple, SilhouetteRenderer] = {}
        self._width = c.width_init
        self._height = c.default_height_m
        self._height_scale = 1.0
        self._rqi_f: int | None = None
        self._window: deque[_Frame] = deque(maxlen=c.window_frames)
        self._held: deque[_Frame] = deque()
        self._kfs: list[_KeyFrame] = []
        self._fps: dict[int, FootprintInfo] = {}
        #: Stamp of the first footprint of the current pass (after the last turn); older events are ignored.
        self._pass_start: int | None = None
        self._turn_at: int | None = None
        #: Turns seen (passes - 1).
        self.turns = 0
        self._half_period = c.default_half_period_s
        self._cycle_half_period: float | None = None
        self._knee, self._shoulder, self._elbow = c.knee_init, c.shoulder_init, c.elbow_init
        self._shoulder_off = 0.0  # rad
        self._searched = False
        self._kf_dirty = False
        self._kappa_tables: dict[tuple[float, float], np.ndarray] = {}
        self._last_index: int | None = None
        self._pf_state: np.ndarray | None = None
        self._pf_frame: _Frame | None = None
        self._pf_yaw = 0.0
        self._pf_partial = False
        self._version = 0
        self._phase0 = c.first_key_frame_phase
        self._assigned = False
        #: Mean RQI of the two leg assignments tried at the first key frame (first_key_frame_phase first).
        self.leg_assignment_scores: tuple[float, float] | None = None
        self._corr = np.zeros(2)
        self._corr_key = -2
        self._phase_corr = 0.0
        self._memos: dict[str, tuple] = {}
        self._new_kf = False
        #: Pending searches (generators yielding after each RQI render), run FIFO within search_budget.
        self._jobs: list[list] = []
        self._job_seq = 0
        self._factor_job_queued = False
        self._factor_job_wanted = False
        self._warmup = False
        self._assign_queued = False
        self._spans: dict[str, float] = {}
        self.stats = dict.fromkeys(('knee_evals', 'arm_evals', 'kappa_evals', 'searches', 'per_frame_evals',
                                    'time_evals', 'width_evals', 'height_evals', 'position_evals', 'assignment_evals', 'renders'), 0)

    def step(self, inp: FitInput) -> list[FitResult]:
        """Process one frame; returns the results released now (in frame order)."""
        fr = self._admit(inp)
        out: list[FitResult] = []
        if self.config.mode == 'per_frame':
            out.append(self._fit_per_frame(fr) if fr.valid else self._skip(fr))
            return out
        self._update_cycle(inp.cycle)
        if self._turn_at is not None:
            out += self._start_pass()
        if fr.valid:
            self._window.append(fr)
            self._version += 1
            if self.config.key_frame_time_range_s > 0 and any(
                    not k.time_refined and fr.stamp >= k.stamp + self.config.key_frame_time_window * self._half_period
                    * 1e9 for k in self._kfs[-3:]):
                self._kf_dirty = True
        if not self._kfs:
            self._held.append(fr)
            while self._held and (not self._held[0].valid or len(self._held) > self.config.hold_max_frames):
                h = self._held.popleft()
                if h.valid:
                    out.append(self._skip(h, 'no_gait_cycle',
                                          f'no key frame within hold_max_frames={self.config.hold_max_frames}'))
                else:
                    out.append(self._skip(h))
            return out
        deferred = self.config.release == 'end' and not self._searched and len(self._held) < self.config.hold_max_frames
        # A frame shed upstream under overload costs no search time either: the searches wait for the next frame.
        if not deferred and fr.reason != 'shed':  # offline ('end') they wait for the whole sequence (or an overflow)
            self._prepare()
            self._run_jobs(self.config.search_budget)
        self._held.append(fr)
        if self._warmup and len(self._held) <= self.config.hold_max_frames:
            return out  # the first key frame's searches are still running: hold
        self._warmup = False
        if self.config.release == 'end':
            # Offline, whole sequence: hold every frame (at most hold_max_frames) for the factor search over
            # the whole sequence at flush(); an overflow releases the oldest with the factors searched so far.
            while len(self._held) > self.config.hold_max_frames:
                if not self._searched and self._tuning:
                    self._queue(2, self._factor_job(full=True))
                    self._run_jobs(0)
                out.append(self._fit_keyframe(self._held.popleft()))
            return out
        if self.config.release == 'next_key_frame':
            # Refined output: a frame waits for the key frame after it (phase interpolated, kappa of its own
            # half cycle) and for the searches that key frame started.
            # Wait for the placement searches and the first factor search, not for later refinements (which,
            # refined at every key frame, would otherwise hold the frames for good).
            last = self._kfs[-1].stamp
            busy = any(j[0] < 2 for j in self._jobs) or (not self._searched and self._factor_job_queued)
            while self._held and ((self._held[0].stamp < last and not busy)
                                  or len(self._held) > self.config.hold_max_frames):
                out.append(self._fit_keyframe(self._held.popleft()))
            return out
        while self._held:
            out.append(self._fit_keyframe(self._held.popleft()))
        return out

    def flush(self) -> list[FitResult]:
        """End of stream: release every held frame."""
        out: list[FitResult] = []
        if self._kfs:
            self._prepare()
            self._run_jobs(0)
            self._warmup = False
            if self.config.release == 'end' and self._held:
                if self._tuning:
                    self._queue(2, self._factor_job(full=True))  # then the key instants (_refine_times)
                else:
                    self._refine_times(redo=True)
                self._run_jobs(0)
        while self._held:
            h = self._held.popleft()
            if self._kfs:
                out.append(self._fit_keyframe(h))
            elif h.valid:
                out.append(self._skip(h, 'no_gait_cycle', 'end of stream before the first key frame'))
            else:
                out.append(self._skip(h))
        return out

    def refit(self) -> dict[str, float]:
        """Re-run the factor search over the whole buffered window now (offline use); returns the factors.

        With ``prior_only`` the factors stay at their prior (only the pending placement searches run)."""
        if self._kfs:
            self._prepare()
            self._run_jobs(0)
            if not self.config.prior_only:
                self._queue(2, self._factor_job(full=True))
                self._run_jobs(0)
        return {'knee_scale': self._knee, 'shoulder_scale': self._shoulder, 'elbow_scale': self._elbow,
                'shoulder_offset': self._shoulder_off}

    @property
    def factors(self) -> tuple[float, float, float]:
        """Current (knee, shoulder, elbow) factors."""
        return self._knee, self._shoulder, self._elbow

    @property
    def shoulder_offset(self) -> float:
        """Current shoulder curve offset (rad)."""
        return self._shoulder_off

    @property
    def person_height_m(self) -> float:
        return self._height

    def key_frame_kappas(self) -> list[tuple[int, float, str]]:
        """``(frame_index, kappa, source)`` of the remembered key frames (current knee factor)."""
        return [(k.index, self._kappa_of(k, self._knee), k.source) for k in self._kfs]

    # -- admission ---------------------------------------------------------------------------------
    def _admit(self, inp: FitInput) -> _Frame:
        fr = _Frame(int(inp.frame_index), int(inp.stamp_ns))
        if inp.status != 'ok':
            fr.reason, fr.detail = inp.status or 'error', inp.detail
            return fr
        if inp.mask is None:
            fr.reason, fr.detail = 'no_mask', inp.detail or 'no mask for this frame'
            return fr
        mask = np.asarray(inp.mask)
        if mask.ndim != 2 or mask.size == 0:
            fr.reason, fr.detail = 'bad_mask', f'mask must be a non-empty 2-D array, got shape {mask.shape}'
            return fr
        mask = mask.astype(bool, copy=False)
        h, w = mask.shape
        if self.camera is None or (self._explicit_camera is None and (self.camera.width, self.camera.height) != (w, h)):
            self.camera = CameraModel.default(w, h)
            self._renderer = None
        elif (self.camera.width, self.camera.height) != (w, h):
            fr.reason = 'bad_mask'
            fr.detail = f'mask is {w}x{h} but the camera is {self.camera.width}x{self.camera.height}'
            return fr
        fr.shape = (h, w)
        area = int(np.count_nonzero(mask))
        if area < self.config.min_person_px:
            fr.reason, fr.detail = 'no_person', f'mask has {area} px < min_person_px={self.config.min_person_px}'
            return fr
        fr.stats = _mask_stats(mask)
        if self._rqi_f is None and (self.config.rqi_downsample or not fr.partial):
            self._rqi_f = self.config.rqi_downsample or max(
                2, round(fr.stats['roi'][3] / self.config.rqi_person_px))
        return fr

    @property
    def _tuning(self) -> bool:
        """The factor searches run (``tune_factors`` and not ``prior_only``)."""
        return self.config.tune_factors and not self.config.prior_only

    @property
    def rqi_factor(self) -> int:
        """Resolution divisor of the search RQIs (``rqi_downsample``, or the automatic choice)."""
        return self._rqi_f or self.config.rqi_downsample or 2

    def _skip(self, fr: _Frame, reason: str | None = None, detail: str | None = None) -> FitResult:
        return FitResult(fr.index, fr.stamp, False, reason or fr.reason, detail if detail is not None else fr.detail)

    # -- body / renderer -----------------------------------------------------------------------------
    @property
    def body(self) -> BodyShape:
        key = (self._height, self._width)
        if self._body is None or self._body_key != key:
            self._body = BodyShape.from_height(self._height, width_scale=self._width)
            self._body_key = key
            self._renderer = None
        return self._body

    @property
    def renderer(self) -> SilhouetteRenderer:
        body = self.body
        if self._renderer is None:
            key = (self._body_key, id(self.camera))
            r = self._renderers.get(key)
            if r is None:
                if len(self._renderers) > 32:
                    self._renderers.clear()
                r = SilhouetteRenderer(body, self.camera)
                self._renderers[key] = r
            self._renderer = r
        return self._renderer

    def _search_renderer(self, width: float | None = None) -> SilhouetteRenderer:
        """Renderer of the RQI searches: reduced resolution and sampling (``rqi_downsample``, ``rqi_samples``)."""
        w = self._width if width is None else float(width)
        key = ('search', self._height, w, id(self.camera), self.rqi_factor)
        r = self._renderers.get(key)
        if r is None:
            if len(self._renderers) > 32:
                self._renderers.clear()
            f = self.rqi_factor
            body = self.body if w == self._width else BodyShape.from_height(self._height, width_scale=w)
            cam = self.camera if f == 1 else self.camera.scaled(1.0 / f)
            nt, nph = self.config.rqi_samples
            r = SilhouetteRenderer(body, cam, n_theta=nt, n_phi=nph)
            self._renderers[key] = r
        return r

    def _rqi(self, fr: _Frame, pose: np.ndarray, width: float | None = None) -> float:
        """Search RQI of ``pose`` against the frame's silhouette (reduced resolution, overlap boxes only)."""
        r = self._search_renderer(width)
        self.stats['renders'] += 1
        st = fr.stats
        _small_stats(st, self.rqi_factor)
        m, bx, by = r.render_in_box(pose)
        H, W = r.shape
        # model pixels outside the image do not count (a person cut by the border)
        cx0, cy0 = max(0, -bx), max(0, -by)
        cx1, cy1 = min(m.shape[1], W - bx), min(m.shape[0], H - by)
        if cx1 <= cx0 or cy1 <= cy0:
            return 0.0
        m = m[cy0:cy1, cx0:cx1]
        bx, by = bx + cx0, by + cy0
        sc, sx, sy = st['s_crop'], st['s_x0'], st['s_y0']
        ox0, oy0 = max(bx, sx), max(by, sy)
        ox1, oy1 = min(bx + m.shape[1], sx + sc.shape[1]), min(by + m.shape[0], sy + sc.shape[0])
        inter = 0
        if ox1 > ox0 and oy1 > oy0:
            inter = int(np.count_nonzero(m[oy0 - by:oy1 - by, ox0 - bx:ox1 - bx] & sc[oy0 - sy:oy1 - sy, ox0 - sx:ox1 - sx]))
        union = int(np.count_nonzero(m)) + st['s_area'] - inter
        return inter / union if union else 0.0

    @staticmethod
    def _full_rqi(fr: _Frame, model: np.ndarray) -> float:
        """Full-resolution RQI of a rendered (whole-image) model mask against the frame's silhouette."""
        x0, y0, w, h = fr.stats['roi']
        inter = int(np.count_nonzero(model[y0:y0 + h, x0:x0 + w] & fr.stats['crop']))
        union = int(np.count_nonzero(model)) + fr.stats['area'] - inter
        return inter / union if union else 0.0

    def _align(self, fr: _Frame, pose: np.ndarray, range_m: float, width: float | None = None) -> tuple[float, float]:
        """Best slide of ``pose`` along its heading onto the frame's silhouette, within +-``range_m``.

        One search-resolution render; ``cv2.matchTemplate`` (TM_CCORR of the binary masks) gives the
        overlap for every horizontal pixel shift at once, and the union follows from the areas, so the
        shift with the highest RQI is exact at that resolution (refined by a parabola; a plateau of equal
        overlap is resolved to its middle). The model's pixels outside the image do not count (a person cut
        by the border). Returns ``(rqi, slide_m)``.
        """
        r = self._search_renderer(width)
        self.stats['renders'] += 1
        self.stats['position_evals'] += 1
        m, bx, by = r.render_in_box(pose)
        st = fr.stats
        _small_stats(st, self.rqi_factor)
        sc, sx, sy = st['s_crop'], st['s_x0'], st['s_y0']
        yaw = float(pose[3])
        root = np.asarray(pose[:3], float)
        uv0 = r.camera.project(root)[0]
        uv1 = r.camera.project(root + 0.1 * np.array([math.cos(yaw), math.sin(yaw), 0.0]))[0]
        ppm = float(uv1[0] - uv0[0]) / 0.1  # search pixels per metre of slide (signed)
        if not math.isfinite(ppm) or abs(ppm) < 1e-6 or not m.any():
            return self._rqi(fr, pose, width), 0.0
        R = int(math.ceil(range_m * abs(ppm)))
        mh, mw = m.shape
        # The window also reaches the slide that puts the model's centroid on the silhouette's: a camera that
        # pans to follow the walker moves the person away from the open-loop placement by more than range_m
        # over a few seconds (DAVIS lucia), and there the best slide is beyond +-range_m of it.
        g = 0.0
        if st['s_area'] > 0:
            cols = np.count_nonzero(m, axis=0)
            g = st['cx'] / self.rqi_factor - (bx + float(np.dot(cols, np.arange(mw) + 0.5)) / max(1, int(cols.sum())))
        g = int(round(g)) if math.isfinite(g) else 0
        Lp, Rp = R + max(0, -g), R + max(0, g)
        win = np.zeros((mh, mw + Lp + Rp), np.float32)
        # the silhouette's window: rows by .. by + mh, columns bx - Lp .. bx + mw + Rp (search pixels)
        wx0, wy0 = bx - Lp, by
        ox0, oy0 = max(wx0, sx), max(wy0, sy)
        ox1, oy1 = min(wx0 + win.shape[1], sx + sc.shape[1]), min(wy0 + mh, sy + sc.shape[0])
        if ox1 > ox0 and oy1 > oy0:
            win[oy0 - wy0:oy1 - wy0, ox0 - wx0:ox1 - wx0] = sc[oy0 - sy:oy1 - sy, ox0 - sx:ox1 - sx]
        inter = cv2.matchTemplate(win, m.astype(np.float32), cv2.TM_CCORR)[0].astype(float)
        # the model's area inside the image at each shift (a model slid out of the image loses those pixels)
        W = r.shape[1]
        csum = np.concatenate([[0.0], np.cumsum(np.count_nonzero(m, axis=0))])
        left = bx - Lp + np.arange(inter.size)  # image column of the model's first column at each shift
        lo_c = np.clip(-left, 0, mw)
        hi_c = np.clip(W - left, 0, mw)
        vis = csum[np.maximum(hi_c, lo_c)] - csum[lo_c]
        union = vis + st['s_area'] - inter
        iou = np.where(union > 0, inter / np.maximum(union, 1e-9), 0.0)
        best = float(iou.max())
        if best <= 0:
            return 0.0, 0.0
        lo = hi = int(np.argmax(iou))
        while lo > 0 and iou[lo - 1] >= best - 1e-9:
            lo -= 1
        while hi < iou.size - 1 and iou[hi + 1] >= best - 1e-9:
            hi += 1
        k, sub = (lo + hi) // 2, 0.0
        if lo == hi and 0 < k < iou.size - 1:
            a, b, c_ = iou[k - 1], iou[k], iou[k + 1]
            den = a - 2 * b + c_
            sub = 0.5 * (a - c_) / den if den < 0 else 0.0
        iou = best
        return float(iou), float((k + sub - Lp) / ppm)

    # -- cycle bookkeeping ---------------------------------------------------------------------------
    def _update_cycle(self, cycle: CycleInfo) -> None:
        if cycle.half_period_s is not None and math.isfinite(cycle.half_period_s) and cycle.half_period_s > 0:
            self._cycle_half_period = float(cycle.half_period_s)
        start = self._pass_start
        for fp in cycle.footprints:
            if fp.peak_frame_index not in self._fps and (start is None or fp.stamp_ns >= start):
                self._fps[fp.peak_frame_index] = fp
                self._kf_dirty = True
                self._turn_at = self._turn_at or self._detect_turn()
        if len(self._fps) > 2 * self.config.key_frame_history:
            for k in sorted(self._fps)[:len(self._fps) - 2 * self.config.key_frame_history]:
                del self._fps[k]
        last = self._kfs[-1].stamp if self._kfs else None
        for kf in sorted(cycle.key_frames, key=lambda k: k.stamp_ns):
            if (last is not None and kf.stamp_ns <= last) or (start is not None and kf.stamp_ns <= start):
                continue
            if self._kfs:
                prev = self._kfs[-1]
                hp = self._current_half_period()
                n = max(1, round((kf.stamp_ns - prev.stamp) * 1e-9 / hp))
                half = prev.half + n
            else:
                half = 0
            phase = (self._phase0 + 0.5 * half) % 1.0
            if not self._kfs and self.config.hold_for_first_search and self.config.search_budget > 0:
                self._warmup = True
            self._kfs.append(_KeyFrame(int(kf.frame_index), int(kf.stamp_ns), half, phase,
                                       'r' if phase < 0.25 else 'l'))
            last = kf.stamp_ns
            self._kf_dirty = True
            self._new_kf = True
        if len(self._kfs) > self.config.key_frame_history:
            del self._kfs[:len(self._kfs) - self.config.key_frame_history]

    def _detect_turn(self) -> int | None:
        """Stamp of a turn, or None: the last ``turn_confirm_steps`` steps (footprint to footprint on the floor,
        each longer than ``turn_min_step_m``; shorter ones, e.g. the feet side by side while turning, are
        skipped) all go against the one before them. The turn is put midway between the last footprint of
        the way there and the next one (the double support at which the walker turned)."""
        m, k = self.config.turn_min_step_m, self.config.turn_confirm_steps
        if m <= 0:
            return None
        pts = [(fp.stamp_ns, self._fp_floor(fp)) for _, fp in sorted(self._fps.items())][-8:]
        pts = [(t, xy) for t, xy in pts if xy is not None]
        steps = [(i, pts[i + 1][1][0] - pts[i][1][0]) for i in range(len(pts) - 1)]
        steps = [(i, d) for i, d in steps if abs(d) > m]
        if len(steps) < k + 1:
            return None
        i0, d0 = steps[-k - 1]
        if all(d * d0 < 0 for _, d in steps[-k:]) and i0 + 2 < len(pts):
            return int((pts[i0 + 1][0] + pts[i0 + 2][0]) // 2)
        return None

    def _start_pass(self) -> list[FitResult]:
        """After a turn: release the held frames before it with what this pass knows (as at the end of a stream),
        then forget the pass's key frames, footprints, frames and leg assignment; keep the body and the factors.
        Held frames after the turn wait for the new pass (offline all of them; online the frames since the turn
        were released already, fitted with the old pass)."""
        start, self._turn_at = self._turn_at, None
        later = [f for f in self._held if f.stamp >= start]  # held frames of the new pass wait for it
        self._held = deque(f for f in self._held if f.stamp < start)
        out = self.flush()
        self._held.extend(later)
        self._drop_kf_jobs()
        self._pass_start = start
        self.turns += 1
        self._kfs = []
        self._fps = {k: fp for k, fp in self._fps.items() if fp.stamp_ns >= start}
        kept = [f for f in self._window if f.stamp >= start]
        self._window.clear()
        self._window.extend(kept)
        self._assigned = False
        self._phase0 = self.config.first_key_frame_phase
        self._corr, self._corr_key, self._phase_corr = np.zeros(2), -2, 0.0
        self._memos.clear()
        self._version += 1
        self._kf_dirty = True
        self._new_kf = False
        return out

    def _current_half_period(self) -> float:
        """Half period: the key-frame stage's, else from our key frames, else from the silhouettes, else default."""
        if self._cycle_half_period is not None:
            return self._cycle_half_period
        if len(self._kfs) >= 2:
            d = [(b.stamp - a.stamp) * 1e-9 / (b.half - a.half)
                 for a, b in zip(self._kfs[:-1], self._kfs[1:], strict=True)]
            return float(np.median(d[-4:]))
        if self.config.estimate_half_period:
            hp = self._silhouette_half_period()
            if hp is not None:
                return hp
        return self.config.default_half_period_s

    def _silhouette_half_period(self) -> float | None:
        """Half period from the buffered masks: autocorrelation of the feet-region width / height.

        The feet spread peaks at every double support, so the signal repeats every half cycle. Frames are
        resampled on a regular grid by stamp (dropped frames are interpolated); the lag of the highest
        autocorrelation peak in 0.3..0.8 s is refined by a parabola. None if the peak is weak (< 0.4) or the
        frames span fewer than 2.5 half periods.
        """
        fr = [f for f in self._window if f.valid][-75:]
        if len(fr) < 12:
            return None
        t = np.array([f.stamp for f in fr], float) * 1e-9
        x = np.array([(f.stats['feet_hi_u'] - f.stats['feet_lo_u']) / f.stats['roi'][3] for f in fr])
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
        if 1 < k < ac.size:
            a, b, c = ac[k - 2], ac[k - 1], ac[k]
            denom = a - 2 * b + c
            k = k + (0.5 * (a - c) / denom if denom < 0 else 0.0)
        return float(k * dt)

    def _yaw_uncached(self) -> float:
        pts = [self._fp_floor(fp) for _, fp in sorted(self._fps.items())]
        pts = [p for p in pts if p is not None]
        if len(pts) >= 2:
            dx = pts[-1][0] - pts[0][0]
            if abs(dx) > 1e-3:
                return 0.0 if dx > 0 else math.pi
        valid = [f for f in self._window if f.valid]
        if len(valid) >= 2:
            du = valid[-1].stats['cx'] - valid[0].stats['cx']
            if abs(du) > 2.0:
                return 0.0 if du > 0 else math.pi
        if self._pf_state is not None:
            return float(self._pf_yaw)
        return 0.0

    def _memo(self, name: str, fn):
        key = (self._version, len(self._fps), self._height, id(self.camera))
        hit = self._memos.get(name)
        if hit is not None and hit[0] == key:
            return hit[1]
        v = fn()
        self._memos[name] = (key, v)
        return v

    def _line_y(self) -> float | None:
        return self._memo('line', self._line_y_uncached)

    def _yaw(self) -> float:
        return self._memo('yaw', self._yaw_uncached)

    def _line_y_uncached(self) -> float | None:
        """Depth (ground y) of the walker's mid-sagittal plane (lateral walk: constant).

        ``depth_source='silhouette'``: the near foot's floor contact, i.e. a high percentile of the mask's
        bottom row over the buffered frames, back-projected on the floor, plus half the hip width.
        ``'footprints'``: the mean ground y of an even number of recent footprints (left/right cancel).
        Each falls back to the other.
        """
        if self.config.depth_source == 'footprints':
            return self._footprint_line_y() or self._silhouette_line_y()
        return self._silhouette_line_y() or self._footprint_line_y()

    def _footprint_line_y(self) -> float | None:
        pts = [self._fp_floor(fp) for _, fp in sorted(self._fps.items())]
        pts = [p for p in pts if p is not None][-6:]
        if len(pts) >= 2:
            pts = pts[len(pts) % 2:]
            return float(np.mean([p[1] for p in pts]))
        return None

    def _silhouette_line_y(self) -> float | None:
        valid = [f for f in self._window if f.valid]
        if not valid or self.camera is None:
            return None
        v = float(np.percentile([f.stats['bottom_v'] for f in valid], self.config.feet_row_percentile))
        u = float(np.median([f.stats['feet_u'] for f in valid]))
        foot = self.camera.floor_point(np.array([u, v]))
        if not np.all(np.isfinite(foot)):
            return None
        return float(foot[1] + self.body.hip_width_m / 2)

    def _fp_floor(self, fp: FootprintInfo) -> np.ndarray | None:
        if fp.floor_xy is not None and all(math.isfinite(v) for v in fp.floor_xy):
            return np.asarray(fp.floor_xy, float)
        if self.camera is None:
            return None
        p = self.camera.floor_point(np.asarray(fp.image_point, float))
        return p[:2] if np.all(np.isfinite(p)) else None

    def _fp_sole(self, fp: FootprintInfo, yaw: float) -> np.ndarray | None:
        """Sole point (below the ankle) of the foot of footprint ``fp``."""
        p = self._fp_floor(fp)
        if p is None:
            return None
        b = self.body
        off = self.config.footprint_foot_fraction * b.foot_length_m - b.heel_m
        return p - off * np.array([math.cos(yaw), math.sin(yaw)])

    # -- key-frame preparation -------------------------------------------------------------------------
    def _prepare(self) -> None:
        """Bring the key-frame records (height, feet, step) up to date and queue the searches they need.

        The searches themselves (leg assignment, silhouette kappa, key instants, factors) are generators run
        by :meth:`_run_jobs` within ``search_budget`` renders per step; each applies its result when it ends.
        """
        if not self._kf_dirty:
            return
        self._kf_dirty = False
        self._half_period = self._current_half_period()
        yaw = self._yaw()
        if not self._assigned:
            self._assign_legs(yaw)
            if not self._assigned:
                return  # the assignment search applies the rest when it ends
        new_kf = self._new_kf
        self._new_kf = False
        self._update_feet(yaw)
        c = self.config
        if c.release != 'end' or self._searched:  # offline the key instants follow the factor search
            self._refine_times(redo=False)
        if self._tuning and c.release != 'end' and (new_kf or not self._searched) and (
                c.refine_online or not self._searched):
            if self._factor_job_queued:
                self._factor_job_wanted = self._factor_job_wanted or new_kf
            else:
                self._factor_job_queued = True
                self._queue(2, self._factor_job(full=not self._searched))

    def _run_jobs(self, budget: int) -> None:
        """Advance the queued searches by ``budget`` RQI renders (0: run them all to the end).

        Once the first factor search has ended, a step spends at most ``refine_budget`` renders on the factor
        refinements (they only polish factors already in use), the rest of ``budget`` on placement searches.
        """
        start = self.stats['renders']
        refine = self.config.refine_budget if budget > 0 and self._searched else 0
        while self._jobs and (budget <= 0 or self.stats['renders'] - start < budget):
            job = min(self._jobs, key=lambda j: (j[0], j[1]))  # placement first, then key instants, factors
            if refine and job[0] >= 2 and self.stats['renders'] - start >= refine:
                break
            try:
                next(job[2])
            except StopIteration:
                self._jobs.remove(job)
                self._prepare()

    def _drop_kf_jobs(self) -> None:
        for j in self._jobs:
            j[2].close()
        self._jobs.clear()
        self._factor_job_queued = self._factor_job_wanted = self._assign_queued = False

    def _queue(self, priority: int, job) -> None:
        self._job_seq += 1
        self._jobs.append([priority, self._job_seq, job])

    def _search_q(self, fr: _Frame, pose: np.ndarray, width: float | None = None) -> float:
        """RQI of a candidate in the key-frame searches: after the per-frame placement the output will get
        (the best slide, ``correction='template'``), so that the factors are not bent to absorb misplacement."""
        c = self.config
        if c.correction == 'template' and c.position_search_m > 0:
            return self._align(fr, pose, c.position_search_m, width)[0]
        return self._rqi(fr, pose, width)

    def _mean_g(self, poses: list[tuple[_Frame, np.ndarray]], width: float | None = None):
        """Mean RQI of ``(frame, pose)`` pairs, yielding after each render (poses computed beforehand)."""
        tot = 0.0
        for f, p in poses:
            tot += self._search_q(f, p, width)
            yield
        return tot / max(1, len(poses))

    def _update_feet(self, yaw: float, *, quick: bool = False) -> None:
        for _ in range(2):  # height <-> key-frame posture
            self._update_height()
            for i, kf in enumerate(self._kfs):
                self._key_frame_feet(i, kf, yaw, quick=quick)

    def _set_phase0(self, phase0: float) -> None:
        """(Re)assign the legs: the first key frame remembered gets ``phase0``; derived data is recomputed."""
        self._phase0 = phase0
        for kf in self._kfs:
            kf.phase = (phase0 + 0.5 * kf.half) % 1.0
            kf.lead_side = 'r' if kf.phase < 0.25 else 'l'
            kf.step_m, kf.lead_xy, kf.trail_xy, kf.source = math.nan, None, None, 'none'
            kf.t, kf.time_refined = kf.stamp, False

    def _assign_legs(self, yaw: float) -> None:
        """Left/right assignment at the first key frame (``leg_assignment='auto'``): of the two hypotheses
        (the first key frame has the right or the left leg leading) keep the one with the higher mean RQI over
        the buffered frames. In a lateral view they differ through perspective only -- the near leg is
        larger and its foot lower in the image (the far one a few pixels higher) -- which the RQI sees.
        The poses of both hypotheses use the quick key-frame placement (feet extent of the mask).
        """
        c = self.config
        if c.leg_assignment == 'fixed' or not self._kfs:
            self._set_phase0(c.first_key_frame_phase)
            self._assigned = True
            return
        if not self._assign_queued:
            self._assign_queued = True
            self._queue(0, self._assign_job(yaw))

    def _assign_job(self, yaw: float):
        c = self.config
        offline = c.release == 'end'
        if offline:  # the whole sequence: frames spread over it (the person whole), twice the search's
            valid = [f for f in self._window if f.valid and not f.partial] or [f for f in self._window if f.valid]
            n = 2 * c.search_max_frames
            frames = valid[::max(1, math.ceil(len(valid) / n))][:n]
        else:  # online: the frames just seen, around the first key frame
            frames = [f for f in self._window if f.valid][-c.search_max_frames:][::-1][::c.search_subsample][::-1]
        if not frames:
            self._set_phase0(c.first_key_frame_phase)
            self._assign_queued = False
            return  # no mask yet: decide at the next change
        try:
            hyps = (c.first_key_frame_phase, (c.first_key_frame_phase + 0.5) % 1.0)
            poses = []
            for h in hyps:
                self._set_phase0(h)
                self._update_feet(yaw, quick=True)  # footprints where known, else the feet extent
                poses.append([(f, self._pose_at(self._timing(f.stamp), f, self._knee, self._shoulder, self._elbow)[0])
                              for f in frames])
            self._set_phase0(hyps[0])
            scores = []
            for ps in poses:
                scores.append((yield from self._mean_g(ps)))
                self.stats['assignment_evals'] += len(ps)
            self._set_phase0(hyps[0] if scores[0] >= scores[1] else hyps[1])
            self.leg_assignment_scores = tuple(scores)
            self._assigned = True
        finally:
            self._assign_queued = False
            self._kf_dirty = True

    def _refine_times(self, *, redo: bool) -> None:
        """Sub-frame key instants: shift each key frame's time to maximise the RQI of the frames around it.

        Key frames come as whole frames (the valley frame), up to half a frame or more from the true double
        support; with a planted foot a phase error moves the whole body, so it matters at low frame rates.
        Golden-section over +-``key_frame_time_range_s`` on the frames within ``key_frame_time_window`` half
        periods (queued as a search per key frame once its frames have come, ``redo``: all again).
        """
        c = self.config
        if c.key_frame_time_range_s <= 0:
            return
        latest = self._window[-1].stamp if self._window else 0
        for kf in self._kfs:
            if kf.time_pending or (kf.time_refined and not redo):
                continue
            complete = latest >= kf.stamp + c.key_frame_time_window * self._half_period * 1e9
            if not complete and not redo:
                continue  # wait for the frames after it
            kf.time_pending = True
            self._queue(1, self._time_job(kf))

    def _time_job(self, kf: _KeyFrame):
        c = self.config
        try:
            near = self._near_frames(kf)[::-1][::c.search_subsample][::-1]
            if not near or kf not in self._kfs:
                return
            latest = self._window[-1].stamp
            complete = latest >= kf.stamp + c.key_frame_time_window * self._half_period * 1e9
            knee, sh, el = self._knee, self._shoulder, self._elbow

            def f_t(d: float):
                old = kf.t
                kf.t = kf.stamp + int(round(d * 1e9))
                poses = [(f, self._pose_at(self._timing(f.stamp), f, knee, sh, el)[0]) for f in near]
                kf.t = old
                self.stats['time_evals'] += 1
                return (yield from self._mean_g(poses))

            r = c.key_frame_time_range_s
            d, _, _ = yield from _drive_g(golden_ask(-r, r, r / 20), f_t)
            kf.t = kf.stamp + int(round(d * 1e9))
            kf.time_refined = complete
        finally:
            kf.time_pending = False

    def _window_frame(self, index: int) -> _Frame | None:
        for f in reversed(self._window):
            if f.index == index:
                return f
            if f.index < index:
                return None
        return None

    def _kf_pose_angles(self, kf: _KeyFrame, kappa: float, knee: float) -> np.ndarray:
        return self.model.angles(kf.phase, hip_scale=kappa, knee_scale=knee, shoulder_scale=self._shoulder,
                                 elbow_scale=self._elbow, shoulder_offset=self._shoulder_off)

    def _update_height(self) -> None:
        """Person height: median over the key frames of the mask height at the walking-line depth."""
        line = self._line_y()
        for kf in self._kfs:
            fr = self._window_frame(kf.index)
            if fr is not None and line is not None and not fr.partial:
                kf.height_m = self._measure_height(fr, kf, line)
        hs = [k.height_m for k in self._kfs if math.isfinite(k.height_m)][-self.config.height_window:]
        if hs:
            self._height = float(np.median(hs)) * self._height_scale

    def _measure_height(self, fr: _Frame, kf: _KeyFrame, depth_root: float) -> float:
        """Standing height from the key-frame mask: head-top row at the walker's depth -> metres."""
        cam = self.camera
        st = fr.stats
        H = self._height
        kappa = self._kappa_of(kf, self._knee) if math.isfinite(kf.step_m) else 1.0
        for _ in range(3):
            b = BodyShape.from_height(H)
            a = self._kf_pose_angles(kf, kappa, self._knee)
            off = sole_offsets(a, b)
            root_z = -float(off[:, 2].min())  # lowest foot on the floor
            ratio = (root_z + b.torso_length_m + b.neck_m + b.head_m) / H
            top = cam.plane_point(np.array([st['head_u'], st['top_v']]), depth_root)
            if not np.all(np.isfinite(top)) or top[2] <= 0:
                return math.nan
            H_new = float(top[2]) / ratio
            if not 0.5 < H_new < 2.6:
                return math.nan
            if abs(H_new - H) < 1e-4:
                break
            H = H_new
        return H_new

    def _kappa_table(self, knee: float) -> np.ndarray:
        key = (round(self.body.height_m, 6), round(knee, 6))
        t = self._kappa_tables.get(key)
        if t is None:
            if len(self._kappa_tables) > 256:
                self._kappa_tables.clear()
            a = self.model.angles(np.zeros(_KAPPA_GRID.size), hip_scale=_KAPPA_GRID, knee_scale=knee)
            off = sole_offsets(a, self.body)
            t = off[:, 1, 0] - off[:, 0, 0]  # right sole ahead of the left at phase 0
            t = np.maximum.accumulate(t)
            self._kappa_tables[key] = t
        return t

    def _kappa_for_step(self, step_m: float, knee: float) -> float:
        t = self._kappa_table(knee)
        return float(np.interp(step_m, t, _KAPPA_GRID))

    def _step_for_kappa(self, kappa: float, knee: float) -> float:
        return float(np.interp(kappa, _KAPPA_GRID, self._kappa_table(knee)))

    def _kappa_of(self, kf: _KeyFrame, knee: float) -> float:
        if math.isfinite(kf.step_m) and not self.config.prior_only:
            return self._kappa_for_step(kf.step_m, knee)
        return 1.0

    def _kf_footprints(self, i: int, kf: _KeyFrame) -> tuple[FootprintInfo | None, FootprintInfo | None]:
        hp = self._half_period * 1e9
        prev_t = self._kfs[i - 1].stamp if i > 0 else kf.stamp - 1.5 * hp
        next_t = self._kfs[i + 1].stamp if i + 1 < len(self._kfs) else kf.stamp + 1.5 * hp
        trail = lead = None
        for fp in sorted(self._fps.values(), key=lambda f: f.stamp_ns):
            if prev_t < fp.stamp_ns < kf.stamp:
                trail = fp
            elif kf.stamp < fp.stamp_ns < next_t and lead is None:
                lead = fp
        return trail, lead

    def _key_frame_feet(self, i: int, kf: _KeyFrame, yaw: float, *, quick: bool = False) -> None:
        """Leading / trailing sole points and step length of key frame ``kf`` (footprints or silhouette)."""
        if kf.source == 'footprints':
            return
        u = np.array([math.cos(yaw), math.sin(yaw)])
        trail_fp, lead_fp = self._kf_footprints(i, kf)
        trail = self._fp_sole(trail_fp, yaw) if trail_fp is not None else None
        lead = self._fp_sole(lead_fp, yaw) if lead_fp is not None else None
        prev = self._kfs[i - 1] if i > 0 else None
        if trail is None and prev is not None and prev.lead_xy is not None and kf.half - prev.half == 1:
            trail = prev.lead_xy  # pivot foot continuity: planted at i - 1, trailing at i
        if self.config.kappa_source == 'footprints' and trail is not None and lead is not None:
            step = float(np.dot(lead - trail, u))
            if step > 0.05:
                kf.step_m, kf.lead_xy, kf.trail_xy = step, lead, trail
                kf.source = 'footprints'
                return
        if kf.sil_pending or (kf.source == 'silhouette' and not (trail is not None and kf.trail_xy is None)):
            return
        if kf.source == 'quick' and quick:
            return
        fr = self._window_frame(kf.index)
        if fr is None:
            if prev is not None and prev.lead_xy is not None and math.isfinite(prev.step_m):
                k = kf.half - prev.half
                kf.step_m = prev.step_m
                kf.trail_xy = trail if trail is not None else prev.lead_xy + (k - 1) * prev.step_m * u
                kf.lead_xy = kf.trail_xy + kf.step_m * u
                kf.source = 'predicted'
            return
        setup = self._kf_silhouette_start(fr, kf, yaw, trail)
        if setup is not None and not quick:
            kf.sil_pending = True
            self._queue(0, self._kf_silhouette_job(fr, kf, yaw, *setup))

    def _kf_pose(self, kf: _KeyFrame, kappa: float, yaw: float, trail: np.ndarray | None, x_mid: float,
                 depth_root: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Key-frame pose for ``kappa``: trailing foot at ``trail`` (or feet centred on ``x_mid``)."""
        b = self.body
        a = self._kf_pose_angles(kf, kappa, self._knee)
        off = sole_offsets(a, b)  # (2, 3) l, r in the torso frame
        c, s = math.cos(yaw), math.sin(yaw)
        R = np.array([[c, -s], [s, c]])
        w = off[:, :2] @ R.T  # ground-frame offsets of l, r soles
        li, ti = (1, 0) if kf.lead_side == 'r' else (0, 1)
        if trail is not None:
            root_xy = trail - w[ti]
            root_z = -float(off[:, 2].min())
        else:
            root_xy = np.array([x_mid, depth_root]) - 0.5 * (w[0] + w[1]) * np.array([1.0, 0.0])
            root_xy[1] = depth_root
            root_z = -float(off[:, 2].min())
        pose = np.concatenate([[root_xy[0], root_xy[1], root_z, yaw], a])
        return pose, root_xy + w[li], root_xy + w[ti]

    def _kf_silhouette_start(self, fr: _Frame, kf: _KeyFrame, yaw: float, trail: np.ndarray | None):
        """Quick step of key frame ``kf`` from the extent of the mask's feet region (source 'quick'), the
        starting point of the RQI search; returns ``(trail, x_mid, depth_root, kappa0)`` or None."""
        cam, b, st = self.camera, self.body, fr.stats
        foot = cam.floor_point(np.array([st['feet_u'], st['bottom_v']]))
        if not np.all(np.isfinite(foot)):
            return None
        line = self._line_y()
        depth_root = float(foot[1] + b.hip_width_m / 2) if line is None else line
        if trail is not None and abs(trail[1] - (depth_root - b.hip_width_m / 2)) > 0.5:
            trail = None  # footprint inconsistent with the silhouette
        lo, hi = self.config.kappa_min, self.config.kappa_max
        # initial guess from the extent of the feet region: trailing heel .. leading toe
        ends = cam.plane_point(np.array([[st['feet_lo_u'], st['bottom_v']], [st['feet_hi_u'], st['bottom_v']]]),
                               depth_root - b.hip_width_m / 2)
        fwd = math.cos(yaw)
        toe_minus_heel = b.foot_length_m - 2 * b.heel_m
        x_mid = float(0.5 * (ends[0, 0] + ends[1, 0]) - 0.5 * toe_minus_heel * fwd)
        step0 = float(abs(ends[1, 0] - ends[0, 0]) - b.foot_length_m)
        k0 = float(np.clip(self._kappa_for_step(max(step0, 0.0), self._knee), lo, hi)) if np.all(np.isfinite(ends)) \
            else 1.0
        if not math.isfinite(x_mid):
            x_mid = float(foot[0])
        if self.config.prior_only:
            k0 = 1.0  # the hip held at its prior: the step is the one kappa 1 gives
        _, lead_xy, trail_xy = self._kf_pose(kf, k0, yaw, trail, x_mid, depth_root)
        kf.step_m = self._step_for_kappa(k0, self._knee)
        kf.lead_xy, kf.trail_xy = lead_xy, trail_xy
        kf.source = 'quick'
        return trail, x_mid, depth_root, k0

    def _kf_silhouette_job(self, fr: _Frame, kf: _KeyFrame, yaw: float, trail: np.ndarray | None, x_mid: float,
                           depth_root: float, k0: float):
        """Step of key frame ``kf`` from its silhouette: the kappa that maximises the RQI (a queued search)."""
        try:
            c = self.config
            lo, hi = c.kappa_min, c.kappa_max

            def f_kappa(k: float):
                self.stats['kappa_evals'] += 1
                return (yield from self._mean_g([(fr, self._kf_pose(kf, k, yaw, trail, x_mid, depth_root)[0])]))

            if c.prior_only:  # kappa held at 1: only the horizontal position (if unanchored) is searched
                kappa = 1.0
                if trail is None:
                    def f1(x: float):
                        self.stats['kappa_evals'] += 1
                        return (yield from self._mean_g([(fr, self._kf_pose(kf, 1.0, yaw, None, x, depth_root)[0])]))

                    x_mid, _, _ = yield from _drive_g(golden_ask(x_mid - 0.25, x_mid + 0.25, 0.004), f1)
            elif trail is not None:
                kappa, _, _ = yield from _drive_g(golden_ask(lo, hi, c.search_tol), f_kappa)
            else:  # kappa and the horizontal position together
                def f2(x: np.ndarray):
                    self.stats['kappa_evals'] += 1
                    return (yield from self._mean_g([(fr, self._kf_pose(kf, float(x[0]), yaw, None, float(x[1]),
                                                                        depth_root)[0])]))

                x, _, _ = yield from _drive_g(nelder_mead_ask(np.array([k0, x_mid]), np.array([0.15, 0.04]),
                                                              np.array([lo, x_mid - 0.25]), np.array([hi, x_mid + 0.25]),
                                                              max_evals=c.kappa_max_evals, xtol=0.004), f2)
                kappa, x_mid = float(x[0]), float(x[1])
            _, lead_xy, trail_xy = self._kf_pose(kf, kappa, yaw, trail, x_mid, depth_root)
            best = (self._step_for_kappa(kappa, self._knee), kf.t, trail_xy, lead_xy)
            near = self._near_frames(kf)[::-1][::c.search_subsample][::-1]
            if c.key_frame_time_range_s > 0 and len(near) >= 2:
                # joint refinement over the frames around the key frame: kappa, time (and position if unanchored)
                u = np.array([math.cos(yaw), math.sin(yaw)])
                r = c.key_frame_time_range_s
                mid = 0.5 * (lead_xy + trail_xy)

                def state_of(x: np.ndarray) -> tuple:
                    if c.prior_only:
                        x = np.r_[1.0, x]
                    step = self._step_for_kappa(float(x[0]), self._knee)
                    t = kf.stamp + int(round(float(x[1]) * 1e9))
                    if trail is not None:
                        return step, t, trail, trail + step * u
                    m = mid + float(x[2]) * u
                    return step, t, m - 0.5 * step * u, m + 0.5 * step * u

                def f3(x: np.ndarray):
                    old = (kf.step_m, kf.t, kf.trail_xy, kf.lead_xy)
                    kf.step_m, kf.t, kf.trail_xy, kf.lead_xy = state_of(x)
                    poses = [(f, self._pose_at(self._timing(f.stamp), f, self._knee, self._shoulder, self._elbow)[0])
                             for f in near]
                    kf.step_m, kf.t, kf.trail_xy, kf.lead_xy = old
                    self.stats['kappa_evals'] += 1
                    return (yield from self._mean_g(poses))

                if trail is not None:
                    x0, st0 = np.array([kappa, 0.0]), np.array([0.08, r / 2])
                    lo_, hi_ = np.array([lo, -r]), np.array([hi, r])
                else:
                    x0, st0 = np.array([kappa, 0.0, 0.0]), np.array([0.08, r / 2, 0.02])
                    lo_, hi_ = np.array([lo, -r, -0.1]), np.array([hi, r, 0.1])
                if c.prior_only:
                    x0, st0, lo_, hi_ = x0[1:], st0[1:], lo_[1:], hi_[1:]
                x, _, _ = yield from _drive_g(nelder_mead_ask(x0, st0, lo_, hi_, max_evals=c.kappa_max_evals // 4 * x0.size,
                                                              xtol=0.003), f3)
                best = state_of(x)
            if kf.source == 'quick' and kf in self._kfs:  # not replaced by footprints meanwhile
                kf.step_m, kf.t, kf.trail_xy, kf.lead_xy = best
                kf.source = 'silhouette'
                self._kf_dirty = True
        finally:
            kf.sil_pending = False

    def _near_frames(self, kf: _KeyFrame) -> list[_Frame]:
        w = self.config.key_frame_time_window * self._half_period * 1e9
        return [f for f in self._window if f.valid and abs(f.stamp - kf.stamp) <= w]

    # -- timing / pose ---------------------------------------------------------------------------------
    def _stance(self, k: _KeyFrame, dh: float, u: np.ndarray) -> tuple[str, np.ndarray | None]:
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

    def _timing(self, stamp: int) -> dict:
        """Phase, pivot foot and kappa weights of a frame at ``stamp``.

        The bracket (timing class, previous / next key frame) is decided by the key frames' stamps; the
        phase by their (RQI-refined, ``refine_key_frame_time``) times ``t``.
        """
        kfs = self._kfs
        hp = self._half_period
        yaw = self._yaw()
        u = np.array([math.cos(yaw), math.sin(yaw)])
        ph0 = self._phase0
        i = None
        for j in range(len(kfs) - 1, -1, -1):
            if kfs[j].stamp <= stamp:
                i = j
                break
        if i is None or i == len(kfs) - 1:
            k = kfs[0] if i is None else kfs[i]
            dh = (stamp - k.t) * 1e-9 / hp
            phase_abs = ph0 + 0.5 * (k.half + dh)
            timing = TIMING_BEFORE if i is None else TIMING_AFTER
            prev_i, next_i = (-1, k.index) if i is None else (k.index, -1)
            kappa_w = [(k, 1.0)]
        else:
            k, k2 = kfs[i], kfs[i + 1]
            frac = (stamp - k.t) / max(1, k2.t - k.t)
            n_half = k2.half - k.half
            dh = n_half * frac
            phase_abs = ph0 + 0.5 * (k.half + dh)
            timing, prev_i, next_i = TIMING_BETWEEN, k.index, k2.index
            if self.config.kappa_blend == 'linear':
                f = min(1.0, max(0.0, frac))
                kappa_w = [(k, 1.0 - f), (k2, f)]
            else:
                kappa_w = [(k, 1.0)] if frac < 0.5 else [(k2, 1.0)]
        stance_side, stance_xy = self._stance(k, dh, u)
        return {'phase_abs': phase_abs, 'timing': timing, 'prev': prev_i, 'next': next_i, 'yaw': yaw,
                'stance_side': stance_side, 'stance_xy': stance_xy, 'kappa_w': kappa_w}

    def _pose_at(self, tm: dict, fr: _Frame, knee: float, shoulder: float, elbow: float,
                 shoulder_offset: float | None = None) -> tuple[np.ndarray, float]:
        kappa = sum(w * self._kappa_of(k, knee) for k, w in tm['kappa_w'])
        a = self.model.angles(tm['phase_abs'] % 1.0, hip_scale=kappa, knee_scale=knee, shoulder_scale=shoulder,
                              elbow_scale=elbow,
                              shoulder_offset=self._shoulder_off if shoulder_offset is None else shoulder_offset)
        b = self.body
        off = sole_offsets(a, b)
        yaw = tm['yaw']
        c, s = math.cos(yaw), math.sin(yaw)
        R = np.array([[c, -s], [s, c]])
        w = off[:, :2] @ R.T
        si = 0 if tm['stance_side'] == 'l' else 1
        if tm['stance_xy'] is not None:
            stance_xy = np.array(tm['stance_xy'], float)
            line = self._line_y()
            if line is not None:  # feet on the walking line (a symmetric gait: left/right mirror exactly)
                stance_xy[1] = line + (1.0 if si == 0 else -1.0) * math.cos(yaw) * b.hip_width_m / 2
            root_xy = stance_xy - w[si]
            root_z = -float(off[:, 2].min())  # the lower sole on the floor (heel rise: no ankle DOF)
        else:  # no feet known: silhouette bottom-centre on the floor
            foot = self.camera.floor_point(np.array([fr.stats['feet_u'], fr.stats['bottom_v']]))
            if not np.all(np.isfinite(foot)):
                foot = np.array([0.0, 5.0, 0.0])
            line = self._line_y()
            root_xy = np.array([foot[0] - 0.5 * (w[0, 0] + w[1, 0]), foot[1] + b.hip_width_m / 2 if line is None else line])
            root_z = -float(off[:, 2].min())
        return np.concatenate([[root_xy[0], root_xy[1], root_z, yaw], a]), kappa

    def _fit_keyframe(self, fr: _Frame) -> FitResult:
        if not fr.valid:
            return self._skip(fr)
        tm = self._timing(fr.stamp)
        pose, kappa = self._pose_at(tm, fr, self._knee, self._shoulder, self._elbow)
        pose0, u0 = pose, np.array([math.cos(tm['yaw']), math.sin(tm['yaw'])])
        detail = ''
        c = self.config
        r, rp = c.position_search_m, c.phase_search
        if c.correction == 'template' and (r > 0 or rp > 0):
            # Not in the paper: place this frame's model on its silhouette. The open-loop placement (pivot foot
            # on its footprint, key-frame timing) drifts on real walks and cannot follow a panning camera; one
            # render and a cross-correlation with the silhouette give the best slide along the heading within
            # +-position_search_m (every shift at once); with phase_search, a golden section over the motion
            # model's time shift runs that alignment at each of its points.
            def aligned(dphase: float) -> tuple[float, np.ndarray, dict, float]:
                t2 = tm if dphase == 0.0 else self._timing(fr.stamp + int(round(dphase * cycle_ns)))
                p, k = (pose, kappa) if dphase == 0.0 else self._pose_at(t2, fr, self._knee, self._shoulder,
                                                                        self._elbow)
                qa, dx = self._align(fr, p, r)
                p = p.copy()
                p[:2] += dx * np.array([math.cos(t2['yaw']), math.sin(t2['yaw'])])
                return qa, p, t2, k

            cycle_ns = self._half_period * 1e9 * 2.0
            d = 0.0
            if rp > 0:
                # The time shift changes slowly: climb from the previous frame's, three points a frame
                # (a parabola through them, the step bounded by phase_step).
                h = c.phase_step
                d0 = min(rp, max(-rp, self._phase_corr))
                pts = [min(rp, max(-rp, d0 + k * h)) for k in (-1, 0, 1)]
                res = [aligned(x) for x in pts]
                qs = [v[0] for v in res]
                best = int(np.argmax(qs))
                den = qs[0] - 2 * qs[1] + qs[2]
                d = pts[best]
                cand = res[best]
                if best == 1 and den < 0:
                    x = d0 + h * 0.5 * (qs[0] - qs[2]) / den
                    if abs(x - d0) > 1e-4:
                        v = aligned(x)
                        if v[0] > cand[0]:
                            d, cand = x, v
                self._phase_corr = d
            else:
                cand = aligned(0.0)
            _, pose, tm2, kappa = cand
            tm = dict(tm, phase_abs=tm2['phase_abs'])
            detail = f'phase_offset={d:.3f} position_offset_m={float(np.dot(pose[:2] - pose0[:2], u0)):.3f}'
        elif c.correction == 'search' and (r > 0 or rp > 0):
            # The older per-frame correction: Nelder-Mead over (time shift, slide), warm-started from the
            # previous frame's correction (correction_max_evals renders).
            u = np.array([math.cos(tm['yaw']), math.sin(tm['yaw'])])
            hp_ns = self._half_period * 1e9 * 2.0  # one cycle in ns

            def pose_of(x: np.ndarray) -> tuple[np.ndarray, dict, float]:
                t2 = tm if x[0] == 0.0 else self._timing(fr.stamp + int(round(x[0] * hp_ns)))
                p, k = (pose, kappa) if x[0] == 0.0 else self._pose_at(t2, fr, self._knee, self._shoulder, self._elbow)
                p = p.copy()
                p[:2] += x[1] * u
                return p, t2, k

            def f(x: np.ndarray) -> float:
                self.stats['position_evals'] += 1
                return self._rqi(fr, pose_of(x)[0])

            q = self._rqi(fr, pose)
            lo = np.array([-rp, -r])
            x0 = np.clip(self._corr if self._corr_key == tm['prev'] else np.zeros(2), lo, -lo)
            if rp > 0 and r > 0:
                x, qx, _ = nelder_mead_max(f, x0, np.array([max(rp / 4, 1e-3), max(r / 4, 1e-3)]), lo, -lo,
                                           max_evals=c.correction_max_evals, xtol=0.002)
            elif r > 0:
                d, qx, _ = golden_max(lambda d: f(np.array([0.0, d])), -r, r, 0.004)
                x = np.array([0.0, d])
            else:
                d, qx, _ = golden_max(lambda d: f(np.array([d, 0.0])), -rp, rp, 0.002)
                x = np.array([d, 0.0])
            if qx > q:
                pose, tm2, kappa = pose_of(x)
                tm = dict(tm, phase_abs=tm2['phase_abs'])
                self._corr, self._corr_key = x, tm['prev']
                detail = f'phase_offset={x[0]:.3f} position_offset_m={x[1]:.3f}'
        model = self.renderer.render(pose)
        self.stats['renders'] += 1
        q = self._full_rqi(fr, model)
        return FitResult(fr.index, fr.stamp, True, 'none', detail, tm['timing'], pose, model, q, tm['phase_abs'] % 1.0,
                         kappa, self._knee, self._shoulder, self._elbow, tm['prev'], tm['next'], self._height,
                         self._shoulder_off)

    # -- factor search ---------------------------------------------------------------------------------
    def _search_frames(self) -> list[tuple[_Frame, dict]]:
        if not self._kfs:
            return []
        hp = self._half_period * 1e9
        t0, t1 = self._kfs[0].stamp - hp, self._kfs[-1].stamp + hp
        cand = [f for f in self._window if f.valid and t0 <= f.stamp <= t1]
        c = self.config
        if c.release == 'end':  # the whole sequence: frames spread evenly over it
            step = max(c.search_subsample, math.ceil(len(cand) / c.search_max_frames))
            cand = cand[::step][:c.search_max_frames]
        else:  # online: the most recent ones
            cand = cand[::-1][::c.search_subsample][:c.search_max_frames][::-1]
        return [(f, self._timing(f.stamp)) for f in cand]

    def _factor_job(self, *, full: bool):
        """Width, knee, then shoulder + elbow factors by RQI over the search frames (a queued search).

        The factors apply when it ends. Later (online) refinements search within +-span of the current
        values; each factor's span shrinks to ``3 x`` its last change (at least ``refine_span_min``).
        """
        c = self.config
        first = not self._searched
        try:
            frames = self._search_frames()
            if not frames:
                return
            self.stats['searches'] += 1
            width, knee, sh, el, off = self._width, self._knee, self._shoulder, self._elbow, self._shoulder_off
            if full or c.refine_span <= 0:
                spans = None
            else:
                spans = self._spans

            def bracket(name: str, v: float, lo: float, hi: float, scale: float = 1.0) -> tuple[float, float]:
                if spans is None:
                    return lo, hi
                return max(lo, v - scale * spans[name]), min(hi, v + scale * spans[name])

            def ev(knee: float, sh: float, el: float, width: float, off: float = off):
                poses = [(f, self._pose_at(tm, f, knee, sh, el, off)[0]) for f, tm in frames]
                return (yield from self._mean_g(poses, width))

            def f_width(w: float):
                self.stats['width_evals'] += 1
                return (yield from ev(knee, sh, el, w))

            def f_knee(k: float):
                self.stats['knee_evals'] += 1
                return (yield from ev(k, sh, el, width))

            def f_arm(x: np.ndarray):
                self.stats['arm_evals'] += 1
                return (yield from ev(knee, float(x[0]), float(x[1]), width, float(x[2]) if len(x) > 2 else off))

            if c.tune_height and c.height_span > 0 and full and c.release == 'end':
                # Synchronous (no yield): the trial heights must not leak into frames fitted meanwhile.
                base, scale0 = self._height / self._height_scale, self._height_scale

                def f_height(sc: float) -> float:
                    self.stats['height_evals'] += 1
                    self._height_scale, self._height = sc, base * sc
                    ps = [(f, self._pose_at(self._timing(f.stamp), f, knee, sh, el, off)[0]) for f, _ in frames]
                    return float(np.mean([self._search_q(f, pp, width) for f, pp in ps]))

                q0 = f_height(scale0)
                sc, qs, _ = golden_max(f_height, 1.0 - c.height_span, 1.0 + c.height_span, 0.004)
                best = sc if qs > q0 else scale0
                self._height_scale, self._height = best, base * best
                self._update_feet(self._yaw())
                frames = [(f, self._timing(f.stamp)) for f, _ in frames]
            if c.tune_width:
                width, _, _ = yield from _drive_g(golden_ask(*bracket('width', width, c.width_min, c.width_max, 0.5),
                                                             c.search_tol), f_width)
            knee, _, _ = yield from _drive_g(golden_ask(*bracket('knee', knee, c.knee_min, c.knee_max), c.search_tol),
                                             f_knee)
            lo = np.array([c.shoulder_min, c.elbow_min])
            hi = np.array([c.shoulder_max, c.elbow_max])
            cur = np.array([sh, el])
            if c.tune_shoulder_offset:
                lo = np.r_[lo, math.radians(c.shoulder_offset_min_deg)]
                hi = np.r_[hi, math.radians(c.shoulder_offset_max_deg)]
                cur = np.r_[cur, off]
            if spans is not None:
                sp = np.array([spans['shoulder'], spans['elbow'], spans.get('shoulder_offset', math.inf)][:len(cur)])
                lo, hi = np.maximum(lo, cur - sp), np.minimum(hi, cur + sp)
            x0 = np.clip(cur, lo, hi)
            if c.arm_search == 'nelder_mead':
                x, _, _ = yield from _drive_g(nelder_mead_ask(x0, 0.25 * (hi - lo), lo, hi, max_evals=c.arm_max_evals,
                                                              xtol=c.search_tol), f_arm)
            elif c.arm_search == 'coordinate':
                x = x0.copy()
                for _ in range(2):
                    for i in range(len(x)):
                        def f_i(v, x=x, i=i):
                            xi = x.copy()
                            xi[i] = v
                            return f_arm(xi)
                        x[i], _, _ = yield from _drive_g(golden_ask(lo[i], hi[i], c.search_tol), f_i)
            else:
                n = max(2, int(round(c.arm_max_evals ** (1.0 / len(x0)))))
                best = (x0, -1.0)
                axes = [np.linspace(a, b, n) for a, b in zip(lo, hi, strict=True)]
                for g in np.stack(np.meshgrid(*axes), -1).reshape(-1, len(x0)):
                    v = yield from f_arm(g)
                    if v > best[1]:
                        best = (g, v)
                x = best[0]
            new = {'width': width, 'knee': knee, 'shoulder': float(x[0]), 'elbow': float(x[1]),
                   'shoulder_offset': float(x[2]) if len(x) > 2 else off}
            old = {'width': self._width, 'knee': self._knee, 'shoulder': self._shoulder, 'elbow': self._elbow,
                   'shoulder_offset': self._shoulder_off}
            # (The offset's span is in rad, 0.35 rad = 20 deg, at least refine_span_min = 6 deg.)
            self._spans = {k: c.refine_span if first else
                           min(c.refine_span, max(c.refine_span_min, 3.0 * abs(new[k] - old[k]))) for k in new}
            self._width, self._knee, self._shoulder, self._elbow = width, knee, new['shoulder'], new['elbow']
            self._shoulder_off = new['shoulder_offset']
            self._searched = True
            if first:
                self._refine_times(redo=True)
        finally:
            self._factor_job_queued = False
        if self._factor_job_wanted:  # a key frame came while this search ran: refine again
            self._factor_job_wanted = False
            self._factor_job_queued = True
            self._queue(2, self._factor_job(full=False))

    # -- per-frame baseline ----------------------------------------------------------------------------
    def _fit_per_frame(self, fr: _Frame) -> FitResult:
        self._window.append(fr)
        self._version += 1
        cam, st = self.camera, fr.stats
        foot = cam.floor_point(np.array([st['feet_u'], st['bottom_v']]))
        if not np.all(np.isfinite(foot)):
            return self._skip(fr, 'no_floor', 'the silhouette bottom is above the horizon')
        yaw = self._yaw_from_window()
        partial = fr.partial
        if self._pf_state is None or yaw != self._pf_yaw or (self._pf_partial and not partial):
            # (re)start from the prior; a silhouette cut by the image border says nothing of the height
            self._pf_partial = partial
            a0 = self.model.angles(0.25)
            H = self._pf_height(fr, a0, foot)
            if math.isfinite(H) and (not partial or self._pf_state is None):
                self._height = H
            b = self.body
            off = sole_offsets(a0, b)
            state = np.concatenate([[foot[0], -float(off[:, 2].min())], a0])
        else:
            state = self._pf_state.copy()
            prev = self._pf_frame
            # follow the silhouette: shift by the bottom-centre motion on the floor
            p_prev = cam.floor_point(np.array([prev.stats['feet_u'], prev.stats['bottom_v']]))
            if np.all(np.isfinite(p_prev)):
                state[0] += float(foot[0] - p_prev[0])
        depth_root = float(foot[1] + self.body.hip_width_m / 2)

        def pose_of(x: np.ndarray) -> np.ndarray:
            return np.concatenate([[x[0], depth_root, x[1], yaw], x[2:]])

        best, q, evals = optimize_pose(lambda x: self._rqi(fr, pose_of(x)), state,
                                       np.r_[0.05, 0.03, np.full(8, self.config.per_frame_step_rad)],
                                       np.r_[state[0] - 1.0, 0.3 * self.body.leg_length_m, ANGLE_LO],
                                       np.r_[state[0] + 1.0, 1.1 * self.body.leg_length_m, ANGLE_HI],
                                       max_evals=self.config.per_frame_max_evals)
        self.stats['per_frame_evals'] += evals
        self._pf_state, self._pf_frame, self._pf_yaw = best, fr, yaw
        pose = pose_of(best)
        model = self.renderer.render(pose)
        q = self._full_rqi(fr, model)
        return FitResult(fr.index, fr.stamp, True, 'none', f'evaluations={evals}', TIMING_PER_FRAME, pose, model, q,
                         math.nan, math.nan, math.nan, math.nan, math.nan, -1, -1, self._height)

    def _yaw_from_window(self) -> float:
        valid = [f for f in self._window if f.valid]
        if len(valid) >= 2:
            du = valid[-1].stats['cx'] - valid[0].stats['cx']
            if abs(du) > 2.0:
                return 0.0 if du > 0 else math.pi
        return getattr(self, '_pf_yaw', 0.0) if self._pf_state is not None else 0.0

    def _pf_height(self, fr: _Frame, a: np.ndarray, foot: np.ndarray) -> float:
        H = self._height
        for _ in range(3):
            b = BodyShape.from_height(H)
            off = sole_offsets(a, b)
            ratio = (-float(off[:, 2].min()) + b.torso_length_m + b.neck_m + b.head_m) / H
            top = self.camera.plane_point(np.array([fr.stats['head_u'], fr.stats['top_v']]),
                                          foot[1] + b.hip_width_m / 2)
            if not np.all(np.isfinite(top)) or top[2] <= 0:
                return math.nan
            H = float(np.clip(top[2] / ratio, 0.5, 2.6))
        return H


def optimize_pose(f, x0: np.ndarray, step: np.ndarray, lo: np.ndarray, hi: np.ndarray, *,
                  max_evals: int, min_step_frac: float = 0.05) -> tuple[np.ndarray, float, int]:
    """Maximise ``f`` by compass (pattern) search from ``x0``: try +-step per coordinate, halve when stuck.

    Returns ``(x_best, f_best, evaluations)``.
    """
    x = np.clip(np.asarray(x0, float).copy(), lo, hi)
    step = np.asarray(step, float).copy()
    s_min = step * min_step_frac
    fx = f(x)
    evals = 1
    while evals < max_evals and np.any(step > s_min):
        improved = False
        for i in range(x.size):
            if step[i] <= s_min[i]:
                continue
            for sgn in (1.0, -1.0):
                if evals >= max_evals:
                    break
                y = x.copy()
                y[i] = min(hi[i], max(lo[i], y[i] + sgn * step[i]))
                if y[i] == x[i]:
                    continue
                fy = f(y)
                evals += 1
                if fy > fx:
                    x, fx, improved = y, fy, True
                    break
        if not improved:
            step *= 0.5
    return x, fx, evals


__all__ = ['CycleInfo', 'FitInput', 'FitResult', 'FitterConfig', 'FootprintInfo', 'GaitFitter', 'KeyFrameInfo',
           'golden_max', 'nelder_mead_max', 'optimize_pose']
