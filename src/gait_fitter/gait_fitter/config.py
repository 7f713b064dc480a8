"""Parameters of the fitter (:class:`FitterConfig`) and the overrides of its offline use."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from gait_common.errors import ConfigError
from gait_fitter.motion import MotionModel

MODES = ('keyframe', 'per_frame')
ARM_SEARCHES = ('nelder_mead', 'coordinate', 'grid')
CORRECTIONS = ('template', 'search', 'none')
RELEASES = ('immediate', 'next_key_frame', 'end')
#: Overrides of the offline (whole-sequence) use, e.g. ``gait_bringup process``: every frame held to the end
#: (at most 300), the factors searched once over all of it, no per-step search budget, key instants refined.
OFFLINE_OVERRIDES = {'release': 'end', 'search_budget': 0, 'hold_max_frames': 300, 'window_frames': 300,
                     'key_frame_time_range_s': 0.06, 'turn_confirm_steps': 2, 'arm_max_evals': 40,
                     'search_max_frames': 8}
KAPPA_BLENDS = ('piecewise', 'linear')
KAPPA_SOURCES = ('footprints', 'silhouette')


@dataclass(frozen=True)
class FitterConfig:
    """Parameters of :class:`GaitFitter` (validated on construction; ``ConfigError`` names the field)."""

    #: 'keyframe' (the paper: the motion model tuned at key frames) or 'per_frame' (the baseline: a pose
    #: search at every frame).
    mode: str = 'keyframe'
    #: Half a gait cycle (s) assumed until the key frames or the masks give one.
    default_half_period_s: float = 0.55
    #: At most this many frames wait to be released (for the first key frame, the next one, or the end);
    #: beyond it the oldest go out (skipped ``no_gait_cycle`` before any key frame).
    hold_max_frames: int = 90
    #: Standing height (m) of the body model until it is measured on the silhouette at a key frame.
    default_height_m: float = 1.70
    #: A mask with fewer person pixels is skipped (``no_person``).
    min_person_px: int = 200
    #: Before two key frames (and no half period from upstream), estimate it from the masks' feet spread.
    estimate_half_period: bool = True
    #: Motion model variant ('' = the default CGM2.3 adult curves), see ``MotionModel.variants()``.
    motion_model: str = ''
    #: Left/right at the key frames: 'auto' (RQI of both hypotheses at the first key frame) or 'fixed'.
    leg_assignment: str = 'auto'
    #: Phase of the first key frame seen: 0.0 (right leg leading) or 0.5 (left leading); with 'auto' the
    #: hypothesis tried first (kept on a tie).
    first_key_frame_phase: float = 0.0
    #: 'piecewise' (the paper: kappa_i from a quarter cycle before key frame i to halfway to i + 1) or 'linear'.
    kappa_blend: str = 'piecewise'
    #: 'footprints' (the paper; silhouette fallback until they arrive) or 'silhouette' (always the RQI fit).
    kappa_source: str = 'footprints'
    #: Depth of the walking line: 'silhouette' (feet row of the masks) or 'footprints' (their mean ground y).
    depth_source: str = 'silhouette'
    #: Percentile of the masks' bottom rows taken as the near foot's floor contact (silhouette depth).
    feet_row_percentile: float = 90.0
    #: Where the footprint point lies along the foot, 0 = heel .. 1 = toe (static points of the whole sole: 0.5).
    footprint_foot_fraction: float = 0.5
    #: Search ranges of the knee, shoulder and elbow factors.
    knee_min: float = 0.5
    knee_max: float = 1.6
    shoulder_min: float = 0.0
    shoulder_max: float = 2.5
    elbow_min: float = 0.2
    elbow_max: float = 2.0
    #: Also tune an offset of the shoulder curve, ``angle = shoulder_scale * curve + offset`` (not in the
    #: paper: people carry their arms further forward or back than the normative curve, which a factor about
    #: zero cannot follow; the silhouette then pulls the elbow factor off to put the forearm in place), within
    #: [shoulder_offset_min_deg, shoulder_offset_max_deg]. It joins the shoulder and elbow factors' search.
    tune_shoulder_offset: bool = True
    shoulder_offset_min_deg: float = -20.0
    shoulder_offset_max_deg: float = 20.0
    #: Initial factors (used until the first search).
    knee_init: float = 1.0
    shoulder_init: float = 1.0
    elbow_init: float = 1.0
    #: Also tune the girth of the body (``BodyShape.from_height(width_scale=...)``) by RQI, before the knee
    #: (not in the paper: its future work; real people in clothes are wider than the anthropometric model).
    tune_width: bool = True
    #: In the whole-sequence factor search (``release='end'``), also scale the measured height by RQI within
    #: +- height_span (not in the paper: masks lose hair and soles, or gain shadows, so the head-top
    #: measurement is biased by a few pixels). Not online: that search runs within the frame budget.
    tune_height: bool = True
    height_span: float = 0.08
    #: Initial value and search range of the girth factor (``tune_width``).
    width_init: float = 1.0
    width_min: float = 0.8
    width_max: float = 1.6
    #: Search for the knee / arm factors at all (False: keep the init values).
    tune_factors: bool = True
    #: Hold every factor and offset at its prior: no knee / arm / width / shoulder-offset search and kappa 1 (no
    #: hip tuning from the footprints' closed chain or the silhouette); placement, timing and height are still
    #: estimated. The untuned reference of a tuned fit (``process --prior-only``).
    prior_only: bool = False
    #: Refine the factors at every new key frame (False: only at the first key frame).
    refine_online: bool = True
    #: Use every n-th eligible buffered frame in the factor search.
    search_subsample: int = 2
    #: At most this many frames in the factor search: the most recent ones live (6: each online refinement
    #: re-runs the search within the frame budget), spread over the sequence offline (8, the offline overrides).
    search_max_frames: int = 6
    #: Termination of the 1-D searches (factor units).
    search_tol: float = 0.02
    #: Shoulder + elbow search: 'nelder_mead' | 'coordinate' (golden per axis) | 'grid'.
    arm_search: str = 'nelder_mead'
    #: Evaluation budget of the arm search (2-D: shoulder and elbow factors; 3-D with the shoulder offset).
    #: 30 live (each online refinement re-runs it); the offline overrides give the one whole-sequence search 40.
    arm_max_evals: int = 30
    #: Half width of the bracket around the current factors for later (online) refinements; 0 = full range.
    refine_span: float = 0.35
    #: The bracket of each factor then narrows to 3x its last change, down to this.
    refine_span_min: float = 0.1
    #: Per-frame correction of the open-loop placement (not in the paper): 'template' (one render; the slide
    #: along the heading with the best RQI, found by cross-correlating model and silhouette), 'search' (the
    #: older Nelder-Mead over phase and slide, ``correction_max_evals`` renders) or 'none' (the paper's pure
    #: pivot-foot placement).
    correction: str = 'template'
    #: Slide the torso along the heading by up to +- this (m); 0 = no slide.
    position_search_m: float = 0.6
    #: Also shift the motion model's phase by up to +- this (cycles); 0 = key-frame timing only. With
    #: 'template' the shift climbs from the previous frame's by at most ``phase_step`` a frame (3-4 renders).
    phase_search: float = 0.08
    phase_step: float = 0.02
    #: RQI evaluations of the 'search' correction (Nelder-Mead over phase and position).
    correction_max_evals: int = 8
    #: A walker turning back: ``turn_confirm_steps`` steps (footprint to footprint) each longer than this against
    #: the direction of the step before them end the pass; the fitter releases what it holds from before the turn, forgets the key
    #: frames and footprints (the body and the factors stay) and starts a new pass at the turn (0 = never).
    turn_min_step_m: float = 0.15
    #: Reversed steps that confirm a turn: 1 online (the pass ends about a step after the turn), 2 in the
    #: offline overrides (the frames are held anyway, so the extra step costs nothing there).
    turn_confirm_steps: int = 1
    #: Frames kept for refinement and key-frame measurement (bounded memory).
    window_frames: int = 150
    #: Key frames remembered (older ones are dropped).
    key_frame_history: int = 16
    #: Height estimates kept (median).
    height_window: int = 9
    #: Per-frame mode: RQI evaluation budget per frame and initial step of the angles (rad).
    per_frame_max_evals: int = 400
    per_frame_step_rad: float = 0.12
    #: Refine each key frame's time by RQI within +- this (s); 0 disables (the paper uses the frame's stamp).
    #: Off online (the per-frame phase correction follows the timing for a fraction of the renders); the
    #: offline defaults of ``process`` turn it on (0.06).
    key_frame_time_range_s: float = 0.0
    #: Frames within this fraction of the half period around a key frame are used for its time refinement.
    key_frame_time_window: float = 0.4
    #: Silhouette fit of kappa at a key frame: search range.
    kappa_min: float = 0.2
    kappa_max: float = 2.5
    #: RQI evaluations of that fit (the joint kappa / key-instant refinement gets a third of it per variable).
    kappa_max_evals: int = 30
    #: RQI of the searches at 1/rqi_downsample resolution (silhouette area-downsampled, camera scaled) with
    #: ``rqi_samples`` (latitude, longitude) surface samples per part; outputs are rendered at full resolution.
    #: 0 = auto: the factor that makes the person about ``rqi_person_px`` search pixels tall (at least 2),
    #: fixed at the first whole (not border-cut) silhouette, so the search cost does not grow with resolution.
    rqi_downsample: int = 0
    rqi_person_px: int = 80
    rqi_samples: tuple[int, int] = (7, 16)
    #: RQI renders per step() spent on the key-frame searches (silhouette kappa, key instants, factors), which
    #: continue over the following frames; their results apply when they finish. 0 = finish every search
    #: inside the step that starts it.
    search_budget: int = 16
    #: Of that, at most this many renders a step on the online factor refinements once the first factor search
    #: has ended (0 = no separate limit).
    refine_budget: int = 6
    #: Frames of the first key frame are held until its searches finish (at most hold_max_frames).
    hold_for_first_search: bool = False
    #: When a fitted frame is released: 'immediate' (as soon as it comes, phase extrapolated from the last key
    #: frame: the live default) or 'next_key_frame' (once the key frame after it is known and the searches it
    #: started have ended, at most hold_max_frames later: the refined output) or 'end' (offline: every frame is
    #: held to the end of the stream, or at most hold_max_frames, and the knee / arm / width factors are
    #: searched once over frames spread over the whole sequence; the default of ``process``).
    release: str = 'immediate'

    def __post_init__(self) -> None:
        def bad(name: str, why: str) -> None:
            msg = f'fitter {name} {why}, got {getattr(self, name)!r}'
            raise ConfigError(msg)

        if self.mode not in MODES:
            bad('mode', f'must be one of {MODES}')
        if self.release not in RELEASES:
            bad('release', f'must be one of {RELEASES}')
        if self.correction not in CORRECTIONS:
            bad('correction', f'must be one of {CORRECTIONS}')
        if self.arm_search not in ARM_SEARCHES:
            bad('arm_search', f'must be one of {ARM_SEARCHES}')
        if self.kappa_blend not in KAPPA_BLENDS:
            bad('kappa_blend', f'must be one of {KAPPA_BLENDS}')
        if self.kappa_source not in KAPPA_SOURCES:
            bad('kappa_source', f'must be one of {KAPPA_SOURCES}')
        if self.depth_source not in ('silhouette', 'footprints'):
            bad('depth_source', "must be 'silhouette' or 'footprints'")
        if not 0.0 <= self.feet_row_percentile <= 100.0:
            bad('feet_row_percentile', 'must be in [0, 100]')
        if self.leg_assignment not in ('auto', 'fixed'):
            bad('leg_assignment', "must be 'auto' or 'fixed'")
        if self.first_key_frame_phase not in (0.0, 0.5):
            bad('first_key_frame_phase', 'must be 0.0 or 0.5')
        if self.motion_model and self.motion_model not in MotionModel.variants():
            bad('motion_model', f'must be one of {MotionModel.variants()}')
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, (bool, str, tuple)):
                continue
            if isinstance(v, float) and not math.isfinite(v):
                bad(f.name, 'must be finite')
        positive = ('default_half_period_s', 'default_height_m', 'search_tol', 'per_frame_step_rad', 'phase_step')
        for name in positive:
            if not getattr(self, name) > 0:
                bad(name, 'must be > 0')
        ints_ge = {'hold_max_frames': 0, 'min_person_px': 1, 'search_subsample': 1, 'search_max_frames': 1,
                   'arm_max_evals': 3, 'window_frames': 2, 'correction_max_evals': 3, 'key_frame_history': 2, 'height_window': 1,
                   'per_frame_max_evals': 1,
                   'rqi_downsample': 0, 'rqi_person_px': 10, 'search_budget': 0, 'refine_budget': 0,
                   'turn_confirm_steps': 1}
        for name, lo in ints_ge.items():
            v = getattr(self, name)
            if not isinstance(v, int) or v < lo:
                bad(name, f'must be an integer >= {lo}')
        if len(self.rqi_samples) != 2 or not all(isinstance(v, int) for v in self.rqi_samples) \
                or self.rqi_samples[0] < 2 or self.rqi_samples[1] < 3:
            bad('rqi_samples', 'must be (n_theta >= 2, n_phi >= 3) integers')
        if not 0.0 <= self.footprint_foot_fraction <= 1.0:
            bad('footprint_foot_fraction', 'must be in [0, 1]')
        if self.key_frame_time_range_s < 0:
            bad('key_frame_time_range_s', 'must be >= 0')
        if not 0 < self.key_frame_time_window <= 1:
            bad('key_frame_time_window', 'must be in (0, 1]')
        if not 0 <= self.height_span < 0.5:
            bad('height_span', 'must be in [0, 0.5)')
        if self.turn_min_step_m < 0:
            bad('turn_min_step_m', 'must be >= 0')
        if self.position_search_m < 0:
            bad('position_search_m', 'must be >= 0')
        if not 0 <= self.phase_search <= 0.25:
            bad('phase_search', 'must be in [0, 0.25]')
        if self.refine_span < 0:
            bad('refine_span', 'must be >= 0')
        if not -90.0 <= self.shoulder_offset_min_deg <= 0.0:
            bad('shoulder_offset_min_deg', 'must be in [-90, 0] deg')
        if not 0.0 <= self.shoulder_offset_max_deg <= 90.0:
            bad('shoulder_offset_max_deg', 'must be in [0, 90] deg')
        if self.tune_shoulder_offset and not self.shoulder_offset_max_deg > self.shoulder_offset_min_deg:
            bad('shoulder_offset_max_deg', f'must be > shoulder_offset_min_deg={self.shoulder_offset_min_deg}')
        if self.default_height_m > 3.0:
            bad('default_height_m', 'must be <= 3 m')
        for lo, hi, init in (('knee_min', 'knee_max', 'knee_init'), ('shoulder_min', 'shoulder_max', 'shoulder_init'),
                             ('elbow_min', 'elbow_max', 'elbow_init'), ('kappa_min', 'kappa_max', None),
                             ('width_min', 'width_max', 'width_init')):
            a, b = getattr(self, lo), getattr(self, hi)
            if a < 0:
                bad(lo, 'must be >= 0')
            if not b > a:
                bad(hi, f'must be > {lo}={a}')
            if init is not None and not a <= getattr(self, init) <= b:
                bad(init, f'must be in [{lo}, {hi}] = [{a}, {b}]')



__all__ = ['OFFLINE_OVERRIDES', 'FitterConfig']
