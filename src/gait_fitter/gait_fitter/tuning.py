"""Tuning the motion model to the person: leg assignment, key instants and factors, each a queued search.

Left/right. In a lateral silhouette they are not quite ambiguous: the near leg is larger and its foot a few
pixels lower (perspective, camera above the floor), so a mirrored pose has IoU ~0.75-0.85 with the original.
``leg_assignment='auto'`` (default) therefore tries both hypotheses at the first key frame and keeps the one
with the higher mean RQI over the buffered frames (``first_key_frame_phase`` first, kept on a tie); ``'fixed'``
uses ``first_key_frame_phase``. The poses of both use the quick key-frame placement (feet extent of the mask).

Key instants (``key_frame_time_range_s`` > 0; off online, on in the offline overrides). Key frames come as whole
frames (the valley frame), up to half a frame or more from the true double support; with a planted foot a
phase error moves the whole body. Each key frame's time is shifted to maximise the RQI of the frames within
``key_frame_time_window`` half periods of it (golden section within +-``key_frame_time_range_s``).

Factors (RQI). Before the knee, the body girth (``tune_width``, not in the paper: its future work; real people
in clothes are wider than the anthropometric model) by golden section; then the knee factor maximising the
mean RQI over subsampled recent frames (``search_max_frames``) by golden section (~10 evaluations); then the
shoulder and elbow factors, and the shoulder curve offset (``tune_shoulder_offset``), together by a bounded
Nelder-Mead (``arm_max_evals``). Online the factors are refined at every new key frame within
+-``refine_span`` of the current values, on the bounded window of recent masks (each factor's bracket then
narrows to 3x its last change, down to ``refine_span_min``); already-released frames are not revisited. In the
whole-sequence search (``release='end'``) the frames are spread over the sequence, and the measured height is
also scaled by RQI within +-``height_span`` (``tune_height``: masks lose hair and soles, or gain shadows, so the
head-top measurement is biased by a few pixels). Every candidate is scored after the per-frame slide
(:meth:`gait_fitter.scoring.Scorer.score`). ``prior_only`` (or ``tune_factors`` False) runs none of these
factor searches.
"""

from __future__ import annotations

import math

import numpy as np

from gait_fitter.config import FitterConfig
from gait_fitter.fitdata import Frame
from gait_fitter.optimize import drive_gen, golden_ask, golden_max, nelder_mead_ask
from gait_fitter.person import Person
from gait_fitter.placement import Placement
from gait_fitter.scheduler import FACTORS, KEY_INSTANTS, PLACEMENT, Job, Scheduler
from gait_fitter.timeline import KeyFrame, Timeline, Timing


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

    def new_pass(self) -> None:
        self.legs_assigned = False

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

            def f_t(d: float):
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

    def queue_full_search(self) -> None:
        """Queue a search of the factors over their whole brackets (the whole-sequence search offline)."""
        self.scheduler.queue(FACTORS, self._factor_job(full=True))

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

    def _factor_job(self, *, full: bool) -> Job:
        """Width, knee, then shoulder + elbow factors (+ offset) by RQI over the search frames (a queued search).

        The factors apply when it ends. Later (online) refinements search within +-span of the current
        values; each factor's span shrinks to ``3 x`` its last change (at least ``refine_span_min``).
        """
        c, pl, p, sc = self.config, self.placement, self.person, self.scorer
        first = not self.searched
        try:
            frames = self.search_frames()
            if not frames:
                return
            self.stats['searches'] += 1
            width, knee, sh, el, off = p.width, p.knee, p.shoulder, p.elbow, p.shoulder_offset
            spans = None if full or c.refine_span <= 0 else self._spans

            def bracket(name: str, v: float, lo: float, hi: float, scale: float = 1.0) -> tuple[float, float]:
                if spans is None:
                    return lo, hi
                return max(lo, v - scale * spans[name]), min(hi, v + scale * spans[name])

            def ev(knee: float, sh: float, el: float, width: float, off: float = off):
                poses = [(f, pl.pose_at(tm, f, knee, sh, el, off)[0]) for f, tm in frames]
                return (yield from sc.mean_score(poses, width))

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
                base, scale0 = p.height_m / p.height_scale, p.height_scale

                def f_height(s: float) -> float:
                    self.stats['height_evals'] += 1
                    p.height_scale, p.height_m = s, base * s
                    ps = [(f, pl.frame_pose(f, knee, sh, el, off)) for f, _ in frames]
                    return float(np.mean([sc.score(f, pp, width) for f, pp in ps]))

                q0 = f_height(scale0)
                s, qs, _ = golden_max(f_height, 1.0 - c.height_span, 1.0 + c.height_span, 0.004)
                best = s if qs > q0 else scale0
                p.height_scale, p.height_m = best, base * best
                pl.update_key_frames(pl.heading())
                frames = [(f, self.timeline.timing(f.stamp, pl.heading())) for f, _ in frames]
            if c.tune_width:
                width, _, _ = yield from drive_gen(golden_ask(*bracket('width', width, c.width_min, c.width_max, 0.5),
                                                              c.search_tol), f_width)
            knee, _, _ = yield from drive_gen(golden_ask(*bracket('knee', knee, c.knee_min, c.knee_max), c.search_tol),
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
            x, _, _ = yield from drive_gen(nelder_mead_ask(x0, 0.25 * (hi - lo), lo, hi, max_evals=c.arm_max_evals,
                                                           xtol=c.search_tol), f_arm)
            new = {'width': width, 'knee': knee, 'shoulder': float(x[0]), 'elbow': float(x[1]),
                   'shoulder_offset': float(x[2]) if len(x) > 2 else off}
            old = {'width': p.width, 'knee': p.knee, 'shoulder': p.shoulder, 'elbow': p.elbow,
                   'shoulder_offset': p.shoulder_offset}
            # (The offset's span is in rad, 0.35 rad = 20 deg, at least refine_span_min = 6 deg.)
            self._spans = {k: c.refine_span if first else
                           min(c.refine_span, max(c.refine_span_min, 3.0 * abs(new[k] - old[k]))) for k in new}
            p.width, p.knee, p.shoulder, p.elbow = width, knee, new['shoulder'], new['elbow']
            p.shoulder_offset = new['shoulder_offset']
            self.searched = True
            if first:
                self.refine_key_instants(redo=True)
        finally:
            self._factor_queued = False
        if self._factor_wanted:  # a key frame came while this search ran: refine again
            self._factor_wanted = False
            self._factor_queued = True
            self.scheduler.queue(FACTORS, self._factor_job(full=False))


__all__ = ['Tuner']
