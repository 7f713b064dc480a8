"""Tuning the motion model to the person: leg assignment, key instants and factors, each a queued search.

Left/right. In a lateral silhouette they are not quite ambiguous: the near leg is larger and its foot a few pixels
lower (perspective, camera above the floor), so a mirrored pose has IoU ~0.75-0.85 with the original.
``leg_assignment='auto'`` (default) therefore tries both hypotheses at the first key frame and keeps the one with
the higher mean RQI over the buffered frames (``first_key_frame_phase`` first, kept on a tie); ``'fixed'`` uses
``first_key_frame_phase``. Offline, where the two scored within ``leg_assignment_tie``, the whole-sequence search
runs under both and keeps the better tuned model (:meth:`Tuner.whole_search`). The poses of both use the quick
key-frame placement (feet extent of the mask).

Key instants (``key_frame_time_range_s`` > 0; off online, on in the offline overrides). Key frames come as whole
frames (the valley frame), up to half a frame or more from the true double support; with a planted foot a phase
error moves the whole body. Each key frame's time is shifted to maximise the RQI of the frames within
``key_frame_time_window`` half periods of it (golden section within +-``key_frame_time_range_s``).

Factors (a posterior, not the RQI alone). Each factor and offset has a prior: a normal distribution about the
normative value (factor 1, offset 0) whose SD is the inter-subject spread of the CGM2.3 corridors (``*_sd`` of
:class:`~gait_fitter.config.FitterConfig`). The image likelihood is the RQI: one frame's RQI is worth ``cell /
area`` per nat (:meth:`Tuner.iou_per_nat`: one independent error cell, a square of ``prior_cell_m`` at the walker,
over the silhouette's area at search resolution), so over n search frames the searches maximise ``mean RQI -
cell/area / n * sum(z^2) / 2``, z = (value - prior mean) / prior SD. A factor the silhouette hardly changes (an arm
over the torso, the knee near double support) then stays near its prior. Stages, each on the same objective: the
girth (``tune_width``) by golden section; the knee factor by golden section, or with the hip and knee offsets
(``tune_leg_offsets``; the closed chain's kappa follows them) by a bounded Nelder-Mead; the shoulder factor
(``tune_arms``) by golden section, or with the elbow factor (``tune_elbow``) and the shoulder offset
(``tune_shoulder_offset``) by a bounded Nelder-Mead (``arm_max_evals``). ``factor_confidence``: at each stage's
optimum the curvature of the objective along each value gives its posterior SD (``Person.factor_sd``, published per
frame); the prior SD where the images say nothing. In the whole-sequence search (``release='end'``) the measured
height is first scaled by RQI within +-``height_span`` (``tune_height``: masks lose hair and soles, or gain
shadows), then the build is measured before the angles (``tune_shape``): torso, arm and leg girths and leg length on
the key frames' silhouettes (legs apart) with the factors at their prior, on the same posterior; it replaces the
single girth there. Then the angle factors, the build again (with the trunk lean, ``tune_trunk_lean``) and the
factors again, the trunk lean now searched with the legs' factors over the whole cycle. Online the factors are
refined at every new key frame within +-``refine_span`` of the current values, on the bounded window of recent masks
(each factor's bracket then narrows to 3x its last change, down to ``refine_span_min``); already-released frames are
not revisited. Every candidate is scored after the per-frame slide (:meth:`gait_fitter.scoring.Scorer.score`).
``prior_only`` (or ``tune_factors`` False) runs none of these factor searches; ``prior_cell_m`` 0 drops the prior
(the RQI alone).
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Callable, Generator

import numpy as np

from gait_fitter.config import FitterConfig
from gait_fitter.fitdata import Frame
from gait_fitter.optimize import drive_gen, golden_ask, golden_max, nelder_mead_max, posterior_search
from gait_fitter.person import Person
from gait_fitter.placement import Placement
from gait_fitter.scheduler import FACTORS, KEY_INSTANTS, PLACEMENT, Job, Scheduler
from gait_fitter.timeline import KeyFrame, Timeline, Timing

#: Bound of the trunk lean's search (rad, either way).
TRUNK_LEAN_MAX = math.radians(30.0)


class Tuner:
    """Queues and runs the leg-assignment, key-instant and factor searches; the factors go to ``person``."""

    def __init__(self, config: FitterConfig, person: Person, timeline: Timeline, placement: Placement,
                 scheduler: Scheduler) -> None:
        self.config = config
        self.person = person
        self.timeline = timeline
        self.placement = placement
        self.scorer = placement.scorer
        self.scheduler = scheduler
        self.stats = placement.stats
        #: A factor search has ended (the factors in use were searched).
        self.searched = False
        #: A factor search has ended in the current pass (offline the pass's searches wait for its whole search).
        self.pass_searched = False
        #: The legs of the current pass are assigned.
        self.legs_assigned = False
        #: Mean RQI of the two leg assignments tried at the first key frame (first_key_frame_phase first).
        self.leg_assignment_scores: tuple[float, float] | None = None
        self._spans: dict[str, float] = {}
        self._factor_queued = False
        self._factor_wanted = False
        self._assign_queued = False

    @property
    def enabled(self) -> bool:
        """The factor searches run at all (``tune_factors`` and not ``prior_only``)."""
        return self.config.tune_factors and not self.config.prior_only

    @property
    def first_search_pending(self) -> bool:
        """The first factor search is queued or running."""
        return not self.searched and self._factor_queued

    def jobs_dropped(self) -> None:
        """The scheduler dropped every search."""
        self._factor_queued = self._factor_wanted = self._assign_queued = False

    @property
    def searches_done(self) -> bool:
        """The factor search offline searches wait for has ended: the pass's own with ``later_passes: keep`` (a
        later pass's searches wait for its end, as the first pass's do), else any (a later pass's searches run as
        its frames come, with the factors of the passes before)."""
        return self.pass_searched if self.config.later_passes == 'keep' else self.searched

    def new_pass(self) -> None:
        self.legs_assigned = False
        self.pass_searched = False

    # -- legs ----------------------------------------------------------------------------------------
    def assign_legs(self, yaw: float) -> None:
        """Assign the legs at the first key frame: at once (``'fixed'``), else queue the RQI search."""
        c = self.config
        if c.leg_assignment == 'fixed' or not self.timeline.key_frames:
            self.timeline.set_phase0(c.first_key_frame_phase)
            self.legs_assigned = True
            return
        if not self._assign_queued:
            self._assign_queued = True
            self.scheduler.queue(PLACEMENT, self._assign_job(yaw))

    def _assign_job(self, yaw: float) -> Job:
        c, tl, pl, p = self.config, self.timeline, self.placement, self.person
        if c.release == 'end':  # the whole sequence: frames spread over it (the person whole), twice the search's
            valid = [f for f in tl.window if f.valid and not f.partial] or tl.valid_frames()
            n = 2 * c.search_max_frames
            frames = valid[::max(1, math.ceil(len(valid) / n))][:n]
        else:  # online: the frames just seen, around the first key frame
            frames = tl.valid_frames()[-c.search_max_frames:][::-1][::c.search_subsample][::-1]
        if not frames:
            tl.set_phase0(c.first_key_frame_phase)
            self._assign_queued = False
            return  # no mask yet: decide at the next change
        try:
            hyps = (c.first_key_frame_phase, (c.first_key_frame_phase + 0.5) % 1.0)
            poses = []
            for h in hyps:
                tl.set_phase0(h)
                pl.update_key_frames(yaw, quick=True)  # footprints where known, else the feet extent
                poses.append([(f, pl.pose_at(tl.timing(f.stamp, pl.heading()), f, p.knee, p.shoulder, p.elbow)[0])
                              for f in frames])
            tl.set_phase0(hyps[0])
            scores = []
            for ps in poses:
                scores.append((yield from self.scorer.mean_score(ps)))
                self.stats['assignment_evals'] += len(ps)
            tl.set_phase0(hyps[0] if scores[0] >= scores[1] else hyps[1])
            self.leg_assignment_scores = (scores[0], scores[1])
            self.legs_assigned = True
        finally:
            self._assign_queued = False
            tl.dirty = True

    def whole_search(self, settle: Callable[[], None]) -> None:
        """The whole-sequence search, then the key instants, each run to its end by ``settle`` (the fitter's
        update and search loop); where the first key frame's leg assignments tied (:meth:`assignment_tied`), again
        under the other assignment, keeping the one whose tuned model scores the higher :meth:`search_score`.

        A pass after a turn (``later_passes``) searches only the factors, with the build and height scale of the
        passes before ('factors', the default: a walker's build does not change when they turn); everything again
        ('search'); or only its own key instants, keeping the factors too ('keep': fewest renders, but a first
        pass's error is carried into the later ones). ``docs/profiling.md`` has the figures of
        ``gait_eval.bench_passes``."""
        later = bool(self.timeline.turns) and self.searched
        mode = self.config.later_passes if later else 'search'
        if mode == 'keep':
            self.pass_searched = True
            self.refine_key_instants(redo=True)
            settle()
            return
        build = mode == 'search'
        self.queue_full_search(build=build)
        settle()
        if not self.assignment_tied():
            return
        q = self.search_score()
        first = self.other_assignment()
        settle()  # the key frames' feet and steps under the other assignment
        self.queue_full_search(build=build)
        settle()
        self.refine_key_instants(redo=True)
        settle()
        if self.search_score() <= q:
            self.restore(first)

    def assignment_tied(self) -> bool:
        """The first key frame's two leg assignments scored within ``leg_assignment_tie`` ('auto' only)."""
        sc, c = self.leg_assignment_scores, self.config
        return c.leg_assignment == 'auto' and sc is not None and abs(sc[0] - sc[1]) < c.leg_assignment_tie

    def search_score(self) -> float:
        """Mean RQI of the search frames with the current factors and build (synchronous; no prior term)."""
        p, pl = self.person, self.placement
        poses = [(f, pl.pose_at(tm, f, p.knee, p.shoulder, p.elbow)[0]) for f, tm in self.search_frames()]
        gen = self.scorer.mean_score(poses)
        while True:
            try:
                next(gen)
            except StopIteration as stop:
                return float(stop.value)

    def other_assignment(self) -> tuple[float, Person, list[KeyFrame], dict[str, float]]:
        """Switch to the other leg assignment (the key frames' measurements are redone); returns what to give
        :meth:`restore` to come back: the phase of the first key frame, the person, the key frames, the spans."""
        tl = self.timeline
        saved = (tl.phase0, copy.copy(self.person), copy.deepcopy(tl.key_frames), dict(self._spans))
        tl.set_phase0((tl.phase0 + 0.5) % 1.0)
        tl.version += 1
        tl.dirty = True
        return saved

    def restore(self, saved: tuple[float, Person, list[KeyFrame], dict[str, float]]) -> None:
        """Back to the state :meth:`other_assignment` saved."""
        tl = self.timeline
        phase0, person, key_frames, spans = saved
        tl.phase0 = phase0
        tl.key_frames[:] = key_frames
        tl.version += 1
        tl.dirty = False
        for f in dataclasses.fields(Person):
            setattr(self.person, f.name, getattr(person, f.name))
        self._spans = spans

    # -- key instants ----------------------------------------------------------------------------------
    def refine_key_instants(self, *, redo: bool) -> None:
        """Queue a key-instant search for each key frame whose frames have come (``redo``: all again)."""
        if self.config.key_frame_time_range_s <= 0:
            return
        for kf in self.timeline.key_frames:
            if kf.time_pending or (kf.time_refined and not redo):
                continue
            if not self.timeline.frames_after_complete(kf) and not redo:
                continue  # wait for the frames after it
            kf.time_pending = True
            self.scheduler.queue(KEY_INSTANTS, self._key_instant_job(kf))

    def _key_instant_job(self, kf: KeyFrame) -> Job:
        c, tl, pl, p = self.config, self.timeline, self.placement, self.person
        try:
            near = tl.near_frames(kf)[::-1][::c.search_subsample][::-1]
            if not near or kf not in tl.key_frames:
                return
            complete = tl.frames_after_complete(kf)
            knee, sh, el = p.knee, p.shoulder, p.elbow

            def f_t(d: float) -> Generator[None, None, float]:
                old = kf.t
                kf.t = kf.stamp + int(round(d * 1e9))
                poses = [(f, pl.frame_pose(f, knee, sh, el)) for f in near]
                kf.t = old
                self.stats['time_evals'] += 1
                return (yield from self.scorer.mean_score(poses))

            r = c.key_frame_time_range_s
            d, _, _ = yield from drive_gen(golden_ask(-r, r, r / 20), f_t)
            kf.t = kf.stamp + int(round(d * 1e9))
            kf.time_refined = complete
        finally:
            kf.time_pending = False

    # -- factors -------------------------------------------------------------------------------------
    def request_factor_search(self, new_key_frame: bool) -> None:
        """Queue a factor search (the first: over the whole bracket), or, while one runs, another after it
        if a key frame came."""
        if self._factor_queued:
            self._factor_wanted = self._factor_wanted or new_key_frame
        else:
            self._factor_queued = True
            self.scheduler.queue(FACTORS, self._factor_job(full=not self.searched))

    def queue_full_search(self, *, build: bool = True) -> None:
        """Queue a search of the factors over their whole brackets (the whole-sequence search offline; with
        ``build`` false the height scale and the build stay as they are)."""
        self.scheduler.queue(FACTORS, self._factor_job(full=True, build=build))

    def search_frames(self) -> list[tuple[Frame, Timing]]:
        """The frames a factor search scores, with their timings: spread over the sequence offline
        (``release='end'``), the most recent ones online; every ``search_subsample``-th, at most
        ``search_max_frames``."""
        tl, c = self.timeline, self.config
        if not tl.key_frames:
            return []
        hp = tl.half_period * 1e9
        t0, t1 = tl.key_frames[0].stamp - hp, tl.key_frames[-1].stamp + hp
        cand = [f for f in tl.window if f.valid and t0 <= f.stamp <= t1]
        if c.release == 'end':
            step = max(c.search_subsample, math.ceil(len(cand) / c.search_max_frames))
            cand = cand[::step][:c.search_max_frames]
        else:
            cand = cand[::-1][::c.search_subsample][:c.search_max_frames][::-1]
        return [(f, tl.timing(f.stamp, self.placement.heading())) for f in cand]

    def _factor_job(self, *, full: bool, build: bool = True) -> Job:
        """The factor search (a queued search): offline height scale and build (unless ``build`` is false), then
        the posterior stages.

        The factors apply when it ends. Later (online) refinements search within +-span of the current
        values; each factor's span shrinks to ``3 x`` its last change (at least ``refine_span_min``).
        """
        c, pl, p = self.config, self.placement, self.person
        first = not self.searched
        try:
            frames = self.search_frames()
            if not frames:
                return
            self.stats['searches'] += 1
            spans = None if full or c.refine_span <= 0 else self._spans
            whole = full and c.release == 'end'
            if c.tune_height and c.height_span > 0 and whole and build:
                self._height_search(frames)
            old = self._values()
            shape = c.tune_shape and whole and build
            # The build and the angles are searched in turn, twice: the build first with the factors at their
            # prior, then again with the tuned ones (a trunk lean or a girth otherwise absorbs, at the key frames,
            # what the arms' or the legs' factors explain), and the factors again for that build.
            for last in ((False, True) if shape else (True,)):
                if shape:
                    self._shape_search(lean=last)
                if whole:
                    frames = [(f, self.timeline.timing(f.stamp, pl.heading())) for f, _ in frames]
                x, sd = yield from self._posterior_search(frames, spans, confidence=last and full and c.factor_confidence,
                                                          width=c.tune_width and not shape and build,
                                                          lean=shape and c.tune_trunk_lean, arms=last)
                p.width, p.knee, p.shoulder, p.elbow = x['width'], x['knee'], x['shoulder'], x['elbow']
                p.shoulder_offset, p.hip_offset, p.knee_offset = x['shoulder_offset'], x['hip_offset'], x['knee_offset']
                if x['trunk_lean'] != p.trunk_lean:  # a new build: the key frames' feet and height follow
                    p.trunk_lean = x['trunk_lean']
                    pl.update_key_frames(pl.heading())
            self._spans = {k: c.refine_span if first else
                           min(c.refine_span, max(c.refine_span_min, 3.0 * abs(x[k] - old[k]))) for k in x}
            if sd is not None:
                p.factor_sd = sd
            self.searched = self.pass_searched = True
            if first:
                self.refine_key_instants(redo=True)
        finally:
            self._factor_queued = False
        if self._factor_wanted:  # a key frame came while this search ran: refine again
            self._factor_wanted = False
            self._factor_queued = True
            self.scheduler.queue(FACTORS, self._factor_job(full=False))

    def _values(self) -> dict[str, float]:
        p = self.person
        return {'width': p.width, 'knee': p.knee, 'hip_offset': p.hip_offset, 'knee_offset': p.knee_offset,
                'shoulder': p.shoulder, 'elbow': p.elbow, 'shoulder_offset': p.shoulder_offset,
                'trunk_lean': p.trunk_lean}

    def prior(self) -> dict[str, tuple[float, float, float, float]]:
        """Prior of each factor / offset: (mean, SD, low bound, high bound), offsets in rad."""
        c = self.config
        d = math.radians
        leg = d(c.leg_offset_max_deg)
        return {
            'width': (c.width_init, c.width_sd, c.width_min, c.width_max),
            'knee': (c.knee_init, c.knee_scale_sd, c.knee_min, c.knee_max),
            'hip_offset': (0.0, d(c.hip_offset_sd_deg), -leg, leg),
            'knee_offset': (0.0, d(c.knee_offset_sd_deg), -leg, leg),
            'shoulder': (c.shoulder_init, c.shoulder_scale_sd, c.shoulder_min, c.shoulder_max),
            'elbow': (c.elbow_init, c.elbow_scale_sd, c.elbow_min, c.elbow_max),
            'shoulder_offset': (0.0, d(c.shoulder_offset_sd_deg), d(c.shoulder_offset_min_deg),
                                d(c.shoulder_offset_max_deg)),
            'trunk_lean': (0.0, d(c.trunk_lean_sd_deg), -TRUNK_LEAN_MAX, TRUNK_LEAN_MAX),
        }

    def iou_per_nat(self, frames: list[Frame]) -> float:
        """How much of one frame's RQI is one nat of evidence (:meth:`Scorer.iou_per_nat`), mean over ``frames``."""
        vals = [self.scorer.iou_per_nat(fr) for fr in frames]
        return float(np.mean(vals)) if vals else 0.0

    def _posterior_search(self, frames: list[tuple[Frame, Timing]], spans: dict[str, float] | None, *,
                          confidence: bool, width: bool, lean: bool = False, arms: bool = True
                          ) -> Generator[None, None, tuple[dict[str, float], dict[str, float] | None]]:
        """The factors by :func:`~gait_fitter.optimize.posterior_search` over the search frames, in stages: the
        girth (``width``), the knee factor with the hip / knee offsets (``tune_leg_offsets``) and the trunk lean
        (``lean``), and (with ``arms`` and ``tune_arms``) the shoulder factor with the elbow factor
        (``tune_elbow``) and the shoulder offset (``tune_shoulder_offset``). Returns the values and, with
        ``confidence`` (and a prior), their posterior SDs.

        The lean is searched with the legs over the whole cycle, not only at the key frames: there a forward lean
        and thighs carried forward look alike, and the build search alone trades one for the other."""
        c, pl, sc, p = self.config, self.placement, self.scorer, self.person
        scale = self.iou_per_nat([f for f, _ in frames]) / max(1, len(frames))
        stages = [['width']] if width else []
        stages.append(['knee', 'hip_offset', 'knee_offset'] if c.tune_leg_offsets else ['knee'])
        if lean:
            stages[-1].append('trunk_lean')
        if c.tune_arms and arms:
            stages.append(['shoulder'] + ['elbow'] * c.tune_elbow + ['shoulder_offset'] * c.tune_shoulder_offset)

        def poses(v: dict[str, float]) -> list[tuple[Frame, np.ndarray]]:
            return [(f, pl.pose_at(tm, f, v['knee'], v['shoulder'], v['elbow'], v['shoulder_offset'],
                                   (v['hip_offset'], v['knee_offset']))[0]) for f, tm in frames]

        def likelihood(v: dict[str, float]) -> Generator[None, None, float]:
            if v['trunk_lean'] == p.trunk_lean:
                return (yield from sc.mean_score(poses(v), v['width']))
            # A trial build: scored at once (no yield), so that it does not leak into frames fitted meanwhile.
            keep = p.trunk_lean
            p.trunk_lean = v['trunk_lean']
            try:
                ps = poses(v)
                q = sum(sc.score(f, pose, v['width']) for f, pose in ps) / max(1, len(ps))
            finally:
                p.trunk_lean = keep
            for _ in ps:
                yield
            return q

        def count(names: list[str]) -> None:
            self.stats['width_evals' if names == ['width'] else 'knee_evals' if 'knee' in names else 'arm_evals'] += 1

        x, sd = yield from posterior_search(likelihood, self._values(), self.prior(), stages, scale, tol=c.search_tol,
                                            max_evals=c.arm_max_evals, spans=spans, confidence=confidence,
                                            on_eval=count)
        return x, (sd if confidence and scale > 0 else None)

    def _height_search(self, frames: list[tuple[Frame, Timing]]) -> None:
        """Scale the measured height by RQI within +-``height_span`` (whole-sequence search, prior factors).

        Synchronous (no yield): the trial heights must not leak into frames fitted meanwhile.
        """
        c, pl, p, sc = self.config, self.placement, self.person, self.scorer
        base, scale0 = p.height_m / p.height_scale, p.height_scale

        def f_height(s: float) -> float:
            self.stats['height_evals'] += 1
            p.height_scale, p.height_m = s, base * s
            ps = [(f, pl.frame_pose(f, p.knee, p.shoulder, p.elbow)) for f, _ in frames]
            return float(np.mean([sc.score(f, pp) for f, pp in ps]))

        q0 = f_height(scale0)
        s, qs, _ = golden_max(f_height, 1.0 - c.height_span, 1.0 + c.height_span, 0.004)
        best = s if qs > q0 else scale0
        p.height_scale, p.height_m = best, base * best
        pl.update_key_frames(pl.heading())

    def _shape_search(self, *, lean: bool = True) -> None:
        """The build before the angles (whole-sequence search): torso / arm / leg girths, leg length and, with
        ``lean`` and ``tune_trunk_lean``, the trunk lean, maximising the posterior over the key frames'
        silhouettes (legs apart), with the motion model's factors as they are (the prior on the first pass).

        Synchronous (no yield): the trial bodies must not leak into frames fitted meanwhile.
        """
        c, pl, p, sc, tl = self.config, self.placement, self.person, self.scorer, self.timeline
        frs = [fr for fr in (tl.frame(k.index) for k in tl.key_frames) if fr is not None and fr.valid
               and not fr.partial][:c.search_max_frames]
        if not frs:
            return
        lam = self.iou_per_nat(frs) / len(frs)
        mu = np.array([1.0, 1.0, 1.0, 1.0, 0.0])
        sd = np.array([c.girth_sd, c.girth_sd, c.girth_sd, c.leg_scale_sd, math.radians(c.trunk_lean_sd_deg)])
        lo = np.array([c.width_min, c.width_min, c.width_min, 1.0 - c.leg_scale_span, -TRUNK_LEAN_MAX])
        hi = np.array([c.width_max, c.width_max, c.width_max, 1.0 + c.leg_scale_span, TRUNK_LEAN_MAX])
        n = 5 if c.tune_trunk_lean and lean else 4

        def put(v: np.ndarray) -> None:
            p.girth = (float(v[0]), float(v[1]), float(v[2]))
            p.leg_scale = float(v[3])
            if n == 5:
                p.trunk_lean = float(v[4])

        def f(v: np.ndarray) -> float:
            self.stats['width_evals'] += 1
            put(v)
            ps = [(fr, pl.frame_pose(fr, p.knee, p.shoulder, p.elbow)) for fr in frs]
            q = float(np.mean([sc.score(fr, pp) for fr, pp in ps]))
            return q - lam * float(np.sum(((v - mu[:n]) / sd[:n]) ** 2)) / 2.0

        x0 = np.array([*p.girth, p.leg_scale, p.trunk_lean][:n])
        x, _, _ = nelder_mead_max(f, x0, sd[:n], lo[:n], hi[:n], max_evals=c.shape_max_evals, xtol=c.search_tol / 2)
        put(x)
        pl.update_key_frames(pl.heading())

__all__ = ['Tuner']
