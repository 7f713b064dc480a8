"""Parameters of the fitter (:class:`FitterConfig`) and the overrides of its offline use."""

from __future__ import annotations

from dataclasses import dataclass

from gait_common.errors import ConfigError
from gait_common.validate import choice, ranged, validate
from gait_fitter.motion import MotionModel

MODES = ('keyframe', 'per_frame')
LEG_ASSIGNMENTS = ('auto', 'fixed')
CORRECTIONS = ('template', 'none')
RELEASES = ('immediate', 'next_key_frame', 'end')
#: Overrides of the offline (whole-sequence) use, e.g. ``gait_bringup process``: every frame held to the end
#: (at most 300), the factors searched once over all of it, no per-step search budget, key instants refined, and
#: the per-frame phase shift under a prior.
OFFLINE_OVERRIDES = {'release': 'end', 'search_budget': 0, 'hold_max_frames': 300, 'window_frames': 300,
                     'key_frame_time_range_s': 0.06, 'turn_confirm_steps': 2, 'arm_max_evals': 40,
                     'search_max_frames': 8, 'phase_shift_sd': 0.02}


@dataclass(frozen=True)
class FitterConfig:
    """Parameters of :class:`gait_fitter.fitting.GaitFitter`.

    Validated on construction (types, the ranges and choices declared with each field, and the rules between
    fields below); ``ConfigError`` names the field.
    """

    #: 'keyframe' (the paper: the motion model tuned at key frames) or 'per_frame' (the baseline: a pose
    #: search at every frame).
    mode: str = choice('keyframe', MODES)
    #: Half a gait cycle (s) assumed until the key frames or the masks give one.
    default_half_period_s: float = ranged(0.55, 0.0, lo_open=True)
    #: At most this many frames wait to be released (for the first key frame, the next one, or the end);
    #: beyond it the oldest go out (skipped ``no_gait_cycle`` before any key frame).
    hold_max_frames: int = ranged(90, 0)
    #: Standing height (m) of the body model until it is measured on the silhouette at a key frame.
    default_height_m: float = ranged(1.70, 0.0, 3.0, lo_open=True)
    #: A mask with fewer person pixels is skipped (``no_person``).
    min_person_px: int = ranged(200, 1)
    #: Before two key frames (and no half period from upstream), estimate it from the masks' feet spread.
    estimate_half_period: bool = True
    #: Motion model variant ('' = the default CGM2.3 adult curves), see ``MotionModel.variants()``.
    motion_model: str = ''
    #: Left/right at the key frames: 'auto' (RQI of both hypotheses at the first key frame) or 'fixed'.
    leg_assignment: str = choice('auto', LEG_ASSIGNMENTS)
    #: Phase of the first key frame seen: 0.0 (right leg leading) or 0.5 (left leading); with 'auto' the
    #: hypothesis tried first (kept on a tie).
    first_key_frame_phase: float = 0.0
    #: With 'auto', in the whole-sequence search (``release='end'``): when the two hypotheses' RQIs at the first
    #: key frame differ by less than this, the whole search runs under both and the one whose tuned model scores
    #: the higher mean RQI over the search frames is kept (in a side view the two differ by a few thousandths,
    #: and the coin flip changed the tuned fit by 0.05 RQI). 0 = decide at the first key frame only.
    leg_assignment_tie: float = ranged(0.01, 0.0, 1.0)
    #: Percentile of the masks' bottom rows taken as the near foot's floor contact (the walking line's depth).
    feet_row_percentile: float = ranged(90.0, 0.0, 100.0)
    #: Where the footprint point lies along the foot, 0 = heel .. 1 = toe (static points of the whole sole: 0.5).
    footprint_foot_fraction: float = ranged(0.5, 0.0, 1.0)
    #: Search ranges of the knee, shoulder and elbow factors.
    knee_min: float = ranged(0.5, 0.0)
    knee_max: float = ranged(1.6, 0.0)
    shoulder_min: float = ranged(0.0, 0.0)
    shoulder_max: float = ranged(2.5, 0.0)
    elbow_min: float = ranged(0.2, 0.0)
    elbow_max: float = ranged(2.0, 0.0)
    #: Also tune an offset of the shoulder curve, ``angle = shoulder_scale * curve + offset`` (not in the
    #: paper: people carry their arms further forward or back than the normative curve, which a factor about
    #: zero cannot follow), within [shoulder_offset_min_deg, shoulder_offset_max_deg], in the arm search. Off by
    #: default: in a side view the upper arm lies over the torso, so the silhouette sees only where the hand is,
    #: and a shoulder carried back with a bent elbow puts it in the same place as the truth (docs/fitting.md: on
    #: the real mocap walks the offset made the arms worse).
    tune_shoulder_offset: bool = False
    shoulder_offset_min_deg: float = ranged(-20.0, -90.0, 0.0)
    shoulder_offset_max_deg: float = ranged(20.0, 0.0, 90.0)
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
    height_span: float = ranged(0.08, 0.0, 0.5, hi_open=True)
    #: Initial value and search range of the girth factor (``tune_width``).
    width_init: float = 1.0
    width_min: float = ranged(0.8, 0.0)
    width_max: float = ranged(1.6, 0.0)
    #: Search for the knee / arm factors at all (False: keep the init values).
    tune_factors: bool = True
    #: Also search the arms: the shoulder factor (the arm swing's amplitude, which the silhouette shows where the
    #: swinging arm leaves the torso's outline), with ``tune_elbow`` the elbow factor and with
    #: ``tune_shoulder_offset`` the shoulder offset. In the whole-sequence search the arms are searched last,
    #: once the build and the legs are final, so that the arms cannot bend the legs' fit. Off by default: the
    #: swing alone came out better than the prior on two of the three real mocap walks with arm truth and worse
    #: on two of the three capsule-drawn DeepMimic walks (a long coat read as a wider swing; docs/fitting.md),
    #: and refined live on the recent frames alone it was worse. With it off the arms follow the normative
    #: curves at the fitted phase (their SDs are not published).
    tune_arms: bool = False
    #: Also search the elbow factor in the arm search. Off by default: the forearm's flexion trades against the
    #: shoulder angle for the same hand position, and on independent ground truth (docs/fitting.md) the tuned
    #: elbows came out worse than the prior.
    tune_elbow: bool = False
    #: The factor searches maximise a posterior, not the RQI alone: ``mean RQI - e / n * sum(z^2) / 2`` over the
    #: n search frames, z = (value - prior mean) / prior SD of each factor and offset, and e the RQI of one
    #: frame worth one nat of image evidence: one independent error cell, a square of this side (m) at the
    #: walker (about a limb's width: silhouette errors are correlated over a limb's cross-section), over the
    #: silhouette's area. So a factor the silhouette hardly changes (an arm over the torso) stays near its
    #: prior. 0 = no prior (the RQI alone).
    prior_cell_m: float = ranged(0.1, 0.0, 1.0)
    #: Prior SDs about the normative curves (prior means: the init factors, offsets 0), from the CGM2.3
    #: corridors (mean +- SD of each curve over the cycle): the SD one parameter alone gives that band, by least
    #: squares (a scale: SD ~ sd * |curve|; an offset: SD ~ sd). Offsets in degrees.
    knee_scale_sd: float = ranged(0.13, 0.0, lo_open=True)
    shoulder_scale_sd: float = ranged(0.45, 0.0, lo_open=True)
    elbow_scale_sd: float = ranged(0.23, 0.0, lo_open=True)
    shoulder_offset_sd_deg: float = ranged(8.6, 0.0, lo_open=True)
    hip_offset_sd_deg: float = ranged(6.0, 0.0, lo_open=True)
    knee_offset_sd_deg: float = ranged(4.8, 0.0, lo_open=True)
    #: Hip factor kappa (the closed chain): a Gaussian prior 1 +- kappa_sd, from the CGM2.3 corridor of the thigh
    #: angle (the band's SD at peak flexion and extension, 4.8 and 6.1 deg, over the 40.3 deg range), times one
    #: measurement per footprint step whose SD is footprint_step_sd_m (the two footprints' image positions on the
    #: floor, a pixel ~1 cm at 5 m, and the contact point along the foot) through the step's slope in kappa.
    kappa_sd: float = ranged(0.14, 0.0, lo_open=True)
    footprint_step_sd_m: float = ranged(0.04, 0.0, lo_open=True)
    #: A footprint step is not believed (the silhouette's estimate instead, the reason in
    #: ``Placement.step_rejections``) when its kappa lies more than footprint_reject_sds SDs (prior and
    #: measurement together) from 1, or when it differs from the mask's feet spread at the key frame by more
    #: than footprint_spread_tol_m (0: no such check).
    footprint_reject_sds: float = ranged(4.0, 0.0, lo_open=True)
    footprint_spread_tol_m: float = ranged(0.25, 0.0)
    #: Prior SD of the girth factors (``width`` and the torso / arm / leg girths; an anthropometric estimate:
    #: girths vary by about 10 % between adults, more in clothes).
    width_sd: float = ranged(0.12, 0.0, lo_open=True)
    girth_sd: float = ranged(0.12, 0.0, lo_open=True)
    #: Also tune per-person offsets of the hip and knee curves (rad added to both sides; not in the paper:
    #: a stance knee kept flexed, thighs carried forward), with the knee factor, within +-leg_offset_max_deg.
    #: The closed chain's kappa follows them (the step is measured between the soles).
    tune_leg_offsets: bool = True
    leg_offset_max_deg: float = ranged(15.0, 0.0, 45.0, lo_open=True)
    #: Shape before angles (whole-sequence search only): before the angle factors, the torso, arm and leg
    #: girths and the leg length (the torso takes up the difference) maximise the posterior over the key
    #: frames' silhouettes (legs apart) with the factors at their prior; replaces the single ``width`` there.
    tune_shape: bool = True
    #: Prior SD and range (+-) of the leg-length scale (an anthropometric estimate: leg length / height varies
    #: by about 3 % between adults).
    leg_scale_sd: float = ranged(0.03, 0.0, lo_open=True)
    leg_scale_span: float = ranged(0.1, 0.0, 0.5, lo_open=True)
    #: With ``tune_shape``, also the forward lean of the upper body (within +-30 deg), prior 0 +- trunk_lean_sd_deg
    #: (the CGM2.3 thorax tilt corridor's SD). A walker with a flexed trunk otherwise has the lean absorbed by the
    #: hip and knee offsets (docs/fitting.md). At the key frames a lean also moves the shoulders, so with
    #: ``tune_arms`` it trades off against the shoulder offset.
    tune_trunk_lean: bool = True
    trunk_lean_sd_deg: float = ranged(5.7, 0.0, lo_open=True)
    #: RQI evaluations of that build search (a bounded Nelder-Mead over 4 or 5 values).
    shape_max_evals: int = ranged(40, 5)
    #: Measure how well the silhouette determines each factor and offset: its posterior SD from the curvature
    #: of the objective at the optimum (two more evaluations per value, in the first and whole-sequence
    #: searches), published per frame (``FrameStatus.*_sd``); the prior SD where the curvature says nothing.
    factor_confidence: bool = True
    #: Hold every factor and offset at its prior: no knee / arm / width / shoulder-offset search and kappa 1 (no
    #: hip tuning from the footprints' closed chain or the silhouette); placement, timing and height are still
    #: estimated. The untuned reference of a tuned fit (``process --prior-only``).
    prior_only: bool = False
    #: Live, refine the factors at every new key frame (False: they are searched at the first key frame only).
    #: Off by default: measured on the mocap renders, CASIA-B and the DeepMimic capsule walks (``process
    #: --online``), the refinements changed no angle and no IoU on seven of nine walks and made two worse
    #: (DeepMimic: hip+knee 5.3 and 10.3 deg against 4.9 and 8.6 without), for a quarter to a third more search
    #: renders a frame (the bundled bag: 10.7 against 8.1). Offline the factors are searched once anyway.
    refine_online: bool = False
    #: Live, spend a step's key-instant and factor search renders after fitting the frames it releases (the
    #: placement searches still before them), so that the searches do not delay those frames' outputs by up to
    #: ``search_budget`` renders; a search that ends in a step then applies from the next frame on. Off by default:
    #: measured with ``process --online``, hip+knee +0.01 to +0.03 deg on the mocap renders (DeepMimic: up to +0.1).
    search_after_output: bool = False
    #: Offline, what a pass after a turn searches again: 'search' everything, as the first pass (the height scale,
    #: the build and the factors from their priors); 'factors' the factors only, the height scale and the build
    #: kept from the passes before; 'keep' only its key instants and placement, everything else kept (its searches
    #: wait for the pass's end, as the first pass's do). Measured on the mocap renders played there and back
    #: (``python -m gait_eval.bench_passes``): see ``docs/profiling.md``.
    later_passes: str = choice('factors', ('search', 'factors', 'keep'))
    #: Use every n-th eligible buffered frame in the factor search.
    search_subsample: int = ranged(2, 1)
    #: At most this many frames in the factor search: the most recent ones live (6: each online refinement
    #: re-runs the search within the frame budget), spread over the sequence offline (8, the offline overrides).
    search_max_frames: int = ranged(6, 1)
    #: Termination of the 1-D searches (factor units).
    search_tol: float = ranged(0.02, 0.0, lo_open=True)
    #: Evaluation budget of the arm search (golden section for the shoulder factor alone; a bounded Nelder-Mead with
    #: the elbow factor and / or the shoulder offset).
    #: 30 live (each online refinement re-runs it); the offline overrides give the one whole-sequence search 40.
    arm_max_evals: int = ranged(30, 3)
    #: Half width of the bracket around the current factors for later (online) refinements; 0 = full range.
    refine_span: float = ranged(0.35, 0.0)
    #: The bracket of each factor then narrows to 3x its last change, down to this.
    refine_span_min: float = ranged(0.1, 0.0)
    #: Per-frame correction of the open-loop placement (not in the paper): 'template' (one render; the slide
    #: along the heading with the best RQI, found by cross-correlating model and silhouette) or 'none' (the
    #: paper's pure pivot-foot placement).
    correction: str = choice('template', CORRECTIONS)
    #: Slide the torso along the heading by up to +- this (m); 0 = no slide.
    position_search_m: float = ranged(0.6, 0.0)
    #: Also shift the motion model's phase by up to +- this (cycles); 0 = key-frame timing only. With
    #: 'template' the shift climbs from the previous frame's by at most ``phase_step`` a frame (3-4 renders).
    phase_search: float = ranged(0.08, 0.0, 0.25)
    phase_step: float = ranged(0.02, 0.0, lo_open=True)
    #: The shift climbs on every n-th fitted frame; the frames between keep the last shift (one alignment each).
    #: Measured on the mocap renders with 3 (a fitted frame then takes about 2.8 renders, not 4.6): hip+knee
    #: +0.01-0.09 deg and IoU -0.003 offline; live -0.6 to +0.5 deg by walk (mean +0.06) and IoU -0.005 to -0.01.
    phase_climb_every: int = ranged(1, 1)
    #: Prior SD of that shift (cycles): the shift maximises ``RQI - e * (shift / phase_shift_sd)^2 / 2``, ``e`` the
    #: frame's RQI worth one nat (``prior_cell_m``), so the silhouette moves it only where its evidence is strong;
    #: 0 = no prior, the RQI alone. 0 live, where the shift also carries the key frames' own timing error (their
    #: instants are not refined there); the offline overrides give 0.02, the stride-to-stride variation of the
    #: timing left once the key instants are refined (a stride-time CV of about 2 % in healthy adults).
    #: Measured on the mocap renders: unbounded offline, the shift follows silhouette noise (+-0.01-0.02 cycles
    #: frame to frame, zero mean) and costs the legs' angles; live, a prior costs them.
    phase_shift_sd: float = ranged(0.0, 0.0)
    #: A walker turning back: ``turn_confirm_steps`` steps (footprint to footprint) each longer than this against
    #: the direction of the step before them end the pass; the fitter releases what it holds from before the turn, forgets the key
    #: frames and footprints (the body and the factors stay) and starts a new pass at the turn (0 = never).
    turn_min_step_m: float = ranged(0.15, 0.0)
    #: Reversed steps that confirm a turn: 1 online (the pass ends about a step after the turn), 2 in the
    #: offline overrides (the frames are held anyway, so the extra step costs nothing there).
    turn_confirm_steps: int = ranged(1, 1)
    #: Frames kept for refinement and key-frame measurement (bounded memory).
    window_frames: int = ranged(150, 2)
    #: Key frames remembered (older ones are dropped).
    key_frame_history: int = ranged(16, 2)
    #: Height estimates kept (median).
    height_window: int = ranged(9, 1)
    #: Per-frame mode: RQI evaluation budget per frame and initial step of the angles (rad).
    per_frame_max_evals: int = ranged(400, 1)
    per_frame_step_rad: float = ranged(0.12, 0.0, lo_open=True)
    #: Refine each key frame's time by RQI within +- this (s); 0 disables (the paper uses the frame's stamp).
    #: Off online (the per-frame phase correction follows the timing for a fraction of the renders); the
    #: offline defaults of ``process`` turn it on (0.06).
    key_frame_time_range_s: float = ranged(0.0, 0.0)
    #: Frames within this fraction of the half period around a key frame are used for its time refinement.
    key_frame_time_window: float = ranged(0.4, 0.0, 1.0, lo_open=True)
    #: Silhouette fit of kappa at a key frame: search range.
    kappa_min: float = ranged(0.2, 0.0)
    kappa_max: float = ranged(2.5, 0.0)
    #: RQI evaluations of that fit (the joint kappa / key-instant refinement gets a quarter of it per variable).
    kappa_max_evals: int = ranged(30, 3)
    #: RQI of the searches at 1/rqi_downsample resolution (silhouette area-downsampled, camera scaled) with
    #: ``rqi_samples`` (latitude, longitude) surface samples per part; outputs are rendered at full resolution.
    #: 0 = auto: the factor that makes the person about ``rqi_person_px`` search pixels tall (at least 2),
    #: fixed at the first whole (not border-cut) silhouette, so the search cost does not grow with resolution.
    rqi_downsample: int = ranged(0, 0)
    rqi_person_px: int = ranged(80, 10)
    rqi_samples: tuple[int, int] = ranged((7, 16), 2)
    #: RQI renders per step() spent on the key-frame searches (silhouette kappa, key instants, factors), which
    #: continue over the following frames; their results apply when they finish. 0 = finish every search
    #: inside the step that starts it.
    search_budget: int = ranged(16, 0)
    #: Of that, at most this many renders a step on the online factor refinements once the first factor search
    #: has ended (0 = no separate limit).
    refine_budget: int = ranged(6, 0)
    #: Frames of the first key frame are held until its searches finish (at most hold_max_frames).
    hold_for_first_search: bool = False
    #: When a fitted frame is released: 'immediate' (as soon as it comes, phase extrapolated from the last key
    #: frame: the live default) or 'next_key_frame' (once the key frame after it is known and the searches it
    #: started have ended, at most hold_max_frames later: the refined output) or 'end' (offline: every frame is
    #: held to the end of the stream, or at most hold_max_frames, and the knee / arm / width factors are
    #: searched once over frames spread over the whole sequence; the default of ``process``).
    release: str = choice('immediate', RELEASES)

    def __post_init__(self) -> None:
        validate(self)

        def bad(name: str, why: str) -> None:
            msg = f'FitterConfig.{name} {why}, got {getattr(self, name)!r}'
            raise ConfigError(msg)

        if self.first_key_frame_phase not in (0.0, 0.5):
            bad('first_key_frame_phase', 'must be 0.0 or 0.5')
        if self.motion_model and self.motion_model not in MotionModel.variants():
            bad('motion_model', f'must be one of {MotionModel.variants()}')
        if self.rqi_samples[1] < 3:
            bad('rqi_samples', 'must be (n_theta >= 2, n_phi >= 3)')
        if self.tune_shoulder_offset and not self.shoulder_offset_max_deg > self.shoulder_offset_min_deg:
            bad('shoulder_offset_max_deg', f'must be > shoulder_offset_min_deg={self.shoulder_offset_min_deg}')
        for lo, hi, init in (('knee_min', 'knee_max', 'knee_init'), ('shoulder_min', 'shoulder_max', 'shoulder_init'),
                             ('elbow_min', 'elbow_max', 'elbow_init'), ('kappa_min', 'kappa_max', None),
                             ('width_min', 'width_max', 'width_init')):
            a, b = getattr(self, lo), getattr(self, hi)
            if not b > a:
                bad(hi, f'must be > {lo}={a}')
            if init is not None and not a <= getattr(self, init) <= b:
                bad(init, f'must be in [{lo}, {hi}] = [{a}, {b}]')


__all__ = ['CORRECTIONS', 'LEG_ASSIGNMENTS', 'MODES', 'OFFLINE_OVERRIDES', 'RELEASES', 'FitterConfig']
