"""Placement of the body: heading, walking-line depth, feet and step at the key frames, height, torso.

Hip (closed chain). At key frame i both feet are on the floor: the two footprints of that double support (the
trailing one, planted at key frame i - 1, and the leading one, planted at i) give the step length on the
floor, and the inverse of the body model (``MotionModel.kappa_for_step``; here a tabulated version of it, so
kappa follows the knee factor cheaply) gives a measurement of kappa, its SD the step's (``footprint_step_sd_m``)
through the step's slope in kappa. The kappa of every such key frame is the posterior mean of those measurements
and the prior 1 +- ``kappa_sd`` (:meth:`Placement.kappa_posterior`; one factor per person, as steps vary less
within a walk than a step is measured). A footprint step far outside the prior, or against the mask's feet
spread at the key frame, is rejected (:meth:`Placement.implausible_step`, the reason kept in
``step_rejections``) for the silhouette's estimate. When the leading footprint is not confirmed yet
(online it comes about a quarter cycle after the key frame) the step is measured from the silhouette: first
the quick estimate from the extent of the mask's feet region (source 'quick'), then the kappa (and, without any
anchor, the feet midpoint) maximising the RQI at the key frame, then jointly with the key instant over the
frames around it (Nelder-Mead; a search queued with the scheduler); the footprint value replaces it once it
arrives. With ``prior_only`` kappa is held at 1: the search then only places the feet (and the key instant).

Pivot foot (Fig. 7). Between key frames i and i + 1 the foot that led at i stays planted; the torso follows
from it and the leg angles (``place_on_foot`` geometry), its height such that the lower sole is on the floor
(the model has no ankle: the stance heel rises late in stance, as in ``synthesis``). Feet: the sole points
(below the ankle) of the footprints (``floor_xy`` or the back-projected ``image_point``, shifted from the point
on the foot, ``footprint_foot_fraction``, to the sole point) along the walking line; their depth (ground y) is
the walking line +- half the hip width, the line from the masks' feet row (a footprint contact point a pixel
above the floor contact is ~6 cm of depth at 5 m; the footprints' mean ground y when the masks give none). The
foot planted at i is, by continuity, the trailing foot of i + 1. Heading: 0 toward the image right, pi toward
the left, from the footprint progression, else from the silhouette centroid motion. Height: at each key frame
from the mask's head-top row at the walking-line depth, divided by the model's head-top height in the key
frame posture; median over the remembered key frames (``height_window``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TypeVar, cast

import numpy as np

from gait_common.camera import CameraModel
from gait_fitter.body import BodyShape
from gait_fitter.config import FitterConfig
from gait_fitter.fitdata import FootprintInfo, Frame
from gait_fitter.kinematics import sole_offsets
from gait_fitter.motion import MotionModel
from gait_fitter.optimize import drive_gen, golden_ask, nelder_mead_ask
from gait_fitter.person import Person, ShapeKey
from gait_fitter.scheduler import PLACEMENT, Job, Scheduler
from gait_fitter.scoring import Scorer, Scoring
from gait_fitter.timeline import KeyFrame, Timeline, Timing

_T = TypeVar('_T')
#: What a memo depends on: the timeline's version, its footprint count, the height and the camera.
_MemoKey = tuple[int, int, float, int]

_KAPPA_GRID = np.linspace(0.0, 3.0, 301)


class Placement:
    """Where the body is: heading, depth, feet and step at each key frame, height, and each frame's pose."""

    def __init__(self, config: FitterConfig, model: MotionModel, person: Person, timeline: Timeline,
                 scorer: Scorer, scheduler: Scheduler) -> None:
        self.config = config
        self.model = model
        self.person = person
        self.timeline = timeline
        self.scorer = scorer
        self.scheduler = scheduler
        self.stats = scorer.stats
        self._memos: dict[str, tuple[_MemoKey, object]] = {}
        self._kappa_tables: dict[tuple[ShapeKey, float, float, float], np.ndarray] = {}
        #: kappa_posterior by (build, knee, offsets, the footprint steps).
        self._kappa_posteriors: dict[tuple[ShapeKey, float, tuple[float, float], tuple[float, ...]],
                                     tuple[float, float]] = {}
        #: Key frames (frame index) whose footprint step was rejected, and why (:meth:`implausible_step`).
        self.step_rejections: dict[int, str] = {}

    @property
    def camera(self) -> CameraModel | None:
        return self.scorer.camera

    # -- heading and depth -----------------------------------------------------------------------------
    def _memo(self, name: str, fn: Callable[[], _T]) -> _T:
        key = (self.timeline.version, len(self.timeline.footprints), self.person.height_m, id(self.camera))
        hit = self._memos.get(name)
        if hit is not None and hit[0] == key:
            return cast(_T, hit[1])  # stored by fn of the same name: one type per name
        v = fn()
        self._memos[name] = (key, v)
        return v

    def heading(self) -> float:
        """Walking direction: 0 toward the image right, pi toward the left."""
        return self._memo('yaw', self._heading)

    def _floor_points(self) -> list[np.ndarray]:
        """Floor points of the pass's footprints, in frame order (those that have one)."""
        pts = [self.footprint_floor(fp) for _, fp in sorted(self.timeline.footprints.items())]
        return [p for p in pts if p is not None]

    def _heading(self) -> float:
        pts = self._floor_points()
        if len(pts) >= 2:
            dx = pts[-1][0] - pts[0][0]
            if abs(dx) > 1e-3:
                return 0.0 if dx > 0 else math.pi
        valid = self.timeline.valid_frames()
        if len(valid) >= 2:
            du = valid[-1].silhouette.cx - valid[0].silhouette.cx
            if abs(du) > 2.0:
                return 0.0 if du > 0 else math.pi
        return 0.0

    def walking_line(self) -> float | None:
        """Depth (ground y) of the walker's mid-sagittal plane (lateral walk: constant).

        The near foot's floor contact, i.e. a high percentile (``feet_row_percentile``) of the masks' bottom row
        over the buffered frames, back-projected on the floor, plus half the hip width; else the mean ground y
        of an even number of recent footprints (left/right cancel).
        """
        return self._memo('line', lambda: self._silhouette_line() or self._footprint_line())

    def _footprint_line(self) -> float | None:
        pts = self._floor_points()[-6:]
        if len(pts) >= 2:
            pts = pts[len(pts) % 2:]
            return float(np.mean([p[1] for p in pts]))
        return None

    def _silhouette_line(self) -> float | None:
        valid = self.timeline.valid_frames()
        if not valid or self.camera is None:
            return None
        v = float(np.percentile([f.silhouette.bottom_v for f in valid], self.config.feet_row_percentile))
        u = float(np.median([f.silhouette.feet_u for f in valid]))
        foot = self.camera.floor_point(np.array([u, v]))
        if not np.all(np.isfinite(foot)):
            return None
        return float(foot[1] + self.person.body.hip_width_m / 2)

    def footprint_floor(self, fp: FootprintInfo) -> np.ndarray | None:
        """Floor point (x, y) of a footprint: its ``floor_xy``, else its image point back-projected."""
        if fp.floor_xy is not None and all(math.isfinite(v) for v in fp.floor_xy):
            return np.asarray(fp.floor_xy, float)
        if self.camera is None:
            return None
        p = self.camera.floor_point(np.asarray(fp.image_point, float))
        return p[:2] if np.all(np.isfinite(p)) else None

    def footprint_sole(self, fp: FootprintInfo, yaw: float) -> np.ndarray | None:
        """Sole point (below the ankle) of the foot of footprint ``fp``."""
        p = self.footprint_floor(fp)
        if p is None:
            return None
        b = self.person.body
        off = self.config.footprint_foot_fraction * b.foot_length_m - b.heel_m
        return p - off * np.array([math.cos(yaw), math.sin(yaw)])

    # -- kappa (hip factor) and step ----------------------------------------------------------------
    def _kappa_table(self, knee: float, offsets: tuple[float, float] | None = None) -> np.ndarray:
        ho, ko = self._offsets(offsets)
        key = (self.person.shape_key, round(knee, 6), round(ho, 6), round(ko, 6))
        t = self._kappa_tables.get(key)
        if t is None:
            if len(self._kappa_tables) > 256:
                self._kappa_tables.clear()
            a = self.model.angles(np.zeros(_KAPPA_GRID.size), hip_scale=_KAPPA_GRID, knee_scale=knee,
                                  hip_offset=ho, knee_offset=ko)
            off = sole_offsets(a, self.person.body)
            t = off[:, 1, 0] - off[:, 0, 0]  # right sole ahead of the left at phase 0
            t = np.maximum.accumulate(t)
            self._kappa_tables[key] = t
        return t

    def _offsets(self, offsets: tuple[float, float] | None) -> tuple[float, float]:
        """(hip, knee) curve offsets (rad): the given ones, else the person's."""
        return (self.person.hip_offset, self.person.knee_offset) if offsets is None else offsets

    def kappa_for_step(self, step_m: float, knee: float, offsets: tuple[float, float] | None = None) -> float:
        """The hip factor whose double support has a step of ``step_m`` (current body, knee factor ``knee``,
        (hip, knee) curve ``offsets`` in rad, default the person's)."""
        return float(np.interp(step_m, self._kappa_table(knee, offsets), _KAPPA_GRID))

    def step_for_kappa(self, kappa: float, knee: float) -> float:
        """The step length (m) of the double support with hip factor ``kappa``."""
        return float(np.interp(kappa, _KAPPA_GRID, self._kappa_table(knee)))

    def kappa_of(self, kf: KeyFrame, knee: float, offsets: tuple[float, float] | None = None) -> float:
        """Hip factor of key frame ``kf`` (1 without a step, and with ``prior_only``): the posterior mean of
        :meth:`kappa_posterior` where the step comes from footprints, the silhouette's estimate elsewhere."""
        if self.config.prior_only or not math.isfinite(kf.step_m):
            return 1.0
        if kf.source == 'footprints':
            return self.kappa_posterior(knee, offsets)[0]
        return self.kappa_for_step(kf.step_m, knee, offsets)

    def footprint_kappa(self, step_m: float, knee: float, offsets: tuple[float, float] | None = None
                        ) -> tuple[float, float]:
        """A footprint step as a measurement of kappa: ``(kappa, sd)``, the SD the step's (``footprint_step_sd_m``)
        through the slope of the step in kappa."""
        table = self._kappa_table(knee, offsets)
        k = float(np.interp(step_m, table, _KAPPA_GRID))
        h = 0.05
        slope = (float(np.interp(k + h, _KAPPA_GRID, table)) - float(np.interp(k - h, _KAPPA_GRID, table))) / (2 * h)
        return k, self.config.footprint_step_sd_m / max(slope, 1e-3)

    def kappa_posterior(self, knee: float, offsets: tuple[float, float] | None = None) -> tuple[float, float]:
        """``(mean, sd)`` of the person's hip factor: the Gaussian prior ``1 +- kappa_sd`` times one Gaussian
        measurement per key frame whose step comes from the footprints (:meth:`footprint_kappa`; steps vary by
        a few per cent within a walk, less than a step's measurement error, so they measure one factor)."""
        steps = tuple(kf.step_m for kf in self.timeline.key_frames
                      if kf.source == 'footprints' and math.isfinite(kf.step_m))
        key = (self.person.shape_key, knee, self._offsets(offsets), steps)
        hit = self._kappa_posteriors.get(key)
        if hit is not None:
            return hit
        if len(self._kappa_posteriors) > 1024:
            self._kappa_posteriors.clear()
        sd0 = self.config.kappa_sd
        prec, acc = 1.0 / sd0 ** 2, 1.0 / sd0 ** 2
        for step in steps:
            k, sd = self.footprint_kappa(step, knee, offsets)
            prec += 1.0 / sd ** 2
            acc += k / sd ** 2
        out = acc / prec, 1.0 / math.sqrt(prec)
        self._kappa_posteriors[key] = out
        return out

    def kappa_sd_at(self, tm: Timing, knee: float) -> float:
        """Posterior SD of the kappa :meth:`pose_at` gives at timing ``tm``: :meth:`kappa_posterior`'s where every
        key frame it blends has a footprint step; NaN where a silhouette estimate enters, and with ``prior_only``."""
        if self.config.prior_only or not tm.kappa_w:
            return math.nan
        if all(k.source == 'footprints' and math.isfinite(k.step_m) for k, w in tm.kappa_w if w > 0):
            return self.kappa_posterior(knee)[1]
        return math.nan

    def implausible_step(self, fr: Frame | None, step_m: float) -> str:
        """Why a footprint step of ``step_m`` is not believed ('' if it is): its kappa lies more than
        ``footprint_reject_sds`` SDs (prior and measurement) from the prior, or (with the key frame's silhouette
        ``fr``) it differs from the feet spread of the mask by more than ``footprint_spread_tol_m``."""
        c = self.config
        if c.prior_only:
            return ''  # kappa held at 1: every footprint is kept (the reference placement)
        k, sd = self.footprint_kappa(step_m, self.person.knee)
        z = (k - 1.0) / math.hypot(c.kappa_sd, sd)
        if abs(z) > c.footprint_reject_sds:
            return f'footprint step {step_m:.2f} m: kappa {k:.2f} is {z:+.1f} SD from the prior'
        if fr is not None and c.footprint_spread_tol_m > 0:
            spread = self.silhouette_step(fr)
            if spread is not None and abs(step_m - spread) > c.footprint_spread_tol_m:
                return f'footprint step {step_m:.2f} m against {spread:.2f} m from the mask\'s feet spread'
        return ''

    # -- poses ---------------------------------------------------------------------------------------
    def _key_frame_angles(self, kf: KeyFrame, kappa: float, knee: float) -> np.ndarray:
        p = self.person
        return self.model.angles(kf.phase, hip_scale=kappa, knee_scale=knee, shoulder_scale=p.shoulder,
                                 elbow_scale=p.elbow, shoulder_offset=p.shoulder_offset, hip_offset=p.hip_offset,
                                 knee_offset=p.knee_offset)

    def key_frame_pose(self, kf: KeyFrame, kappa: float, yaw: float, trail: np.ndarray | None, x_mid: float,
                       depth_root: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Key-frame pose for ``kappa``: trailing foot at ``trail`` (or feet centred on ``x_mid``); returns the
        pose and the leading and trailing sole points."""
        a = self._key_frame_angles(kf, kappa, self.person.knee)
        off = sole_offsets(a, self.person.body)  # (2, 3) l, r in the torso frame
        c, s = math.cos(yaw), math.sin(yaw)
        R = np.array([[c, -s], [s, c]])
        w = off[:, :2] @ R.T  # ground-frame offsets of l, r soles
        li, ti = (1, 0) if kf.lead_side == 'r' else (0, 1)
        if trail is not None:
            root_xy = trail - w[ti]
        else:
            root_xy = np.array([x_mid, depth_root]) - 0.5 * (w[0] + w[1]) * np.array([1.0, 0.0])
            root_xy[1] = depth_root
        root_z = -float(off[:, 2].min())
        pose = np.concatenate([[root_xy[0], root_xy[1], root_z, yaw], a])
        return pose, root_xy + w[li], root_xy + w[ti]

    def pose_at(self, tm: Timing, fr: Frame, knee: float, shoulder: float, elbow: float,
                shoulder_offset: float | None = None,
                offsets: tuple[float, float] | None = None) -> tuple[np.ndarray, float]:
        """Pose of frame ``fr`` at timing ``tm`` with the given factors and shoulder / (hip, knee) curve offsets
        (rad; None: the person's); and its kappa."""
        ho, ko = self._offsets(offsets)
        kappa = sum(w * self.kappa_of(k, knee, (ho, ko)) for k, w in tm.kappa_w)
        a = self.model.angles(tm.phase_abs % 1.0, hip_scale=kappa, knee_scale=knee, shoulder_scale=shoulder,
                              elbow_scale=elbow,
                              shoulder_offset=self.person.shoulder_offset if shoulder_offset is None else shoulder_offset,
                              hip_offset=ho, knee_offset=ko)
        b = self.person.body
        off = sole_offsets(a, b)
        yaw = tm.yaw
        c, s = math.cos(yaw), math.sin(yaw)
        R = np.array([[c, -s], [s, c]])
        w = off[:, :2] @ R.T
        si = 0 if tm.stance_side == 'l' else 1
        if tm.stance_xy is not None:
            stance_xy = np.array(tm.stance_xy, float)
            line = self.walking_line()
            if line is not None:  # feet on the walking line (a symmetric gait: left/right mirror exactly)
                stance_xy[1] = line + (1.0 if si == 0 else -1.0) * math.cos(yaw) * b.hip_width_m / 2
            root_xy = stance_xy - w[si]
        else:  # no feet known: silhouette bottom-centre on the floor
            foot = self.scorer.cam.floor_point(np.array([fr.silhouette.feet_u, fr.silhouette.bottom_v]))
            if not np.all(np.isfinite(foot)):
                foot = np.array([0.0, 5.0, 0.0])
            line = self.walking_line()
            root_xy = np.array([foot[0] - 0.5 * (w[0, 0] + w[1, 0]), foot[1] + b.hip_width_m / 2 if line is None else line])
        root_z = -float(off[:, 2].min())  # the lower sole on the floor (heel rise: no ankle DOF)
        return np.concatenate([[root_xy[0], root_xy[1], root_z, yaw], a]), kappa

    def frame_pose(self, fr: Frame, knee: float, shoulder: float, elbow: float,
                   shoulder_offset: float | None = None) -> np.ndarray:
        """Pose of frame ``fr`` at its own timing (the timeline's current key frames)."""
        return self.pose_at(self.timeline.timing(fr.stamp, self.heading()), fr, knee, shoulder, elbow,
                            shoulder_offset)[0]

    # -- key frames: height, feet, step ------------------------------------------------------------------
    def update_key_frames(self, yaw: float, *, quick: bool = False) -> None:
        """Height and the feet of every key frame (twice: the height follows the key-frame posture); queues a
        silhouette step search for key frames without footprints (not with ``quick``)."""
        for _ in range(2):
            self.update_height()
            for i, kf in enumerate(self.timeline.key_frames):
                self._key_frame_feet(i, kf, yaw, quick=quick)

    def update_height(self) -> None:
        """Person height: median over the key frames of the mask height at the walking-line depth."""
        line = self.walking_line()
        for kf in self.timeline.key_frames:
            fr = self.timeline.frame(kf.index)
            if fr is not None and line is not None and not fr.partial:
                kf.height_m = self.measure_height(fr, kf, line)
        hs = [k.height_m for k in self.timeline.key_frames if math.isfinite(k.height_m)][-self.config.height_window:]
        if hs:
            self.person.height_m = float(np.median(hs)) * self.person.height_scale

    def measure_height(self, fr: Frame, kf: KeyFrame, depth_root: float) -> float:
        """Standing height from the key-frame mask: head-top row at the walker's depth -> metres."""
        cam = self.scorer.cam
        H = self.person.height_m
        knee = self.person.knee
        kappa = self.kappa_of(kf, knee) if math.isfinite(kf.step_m) else 1.0
        for _ in range(3):
            b = BodyShape.from_height(H)
            off = sole_offsets(self._key_frame_angles(kf, kappa, knee), b)
            root_z = -float(off[:, 2].min())  # lowest foot on the floor
            ratio = (root_z + b.torso_length_m + b.neck_m + b.head_m) / H
            top = cam.plane_point(np.array([fr.silhouette.head_u, fr.silhouette.top_v]), depth_root)
            if not np.all(np.isfinite(top)) or top[2] <= 0:
                return math.nan
            H_new = float(top[2]) / ratio
            if not 0.5 < H_new < 2.6:
                return math.nan
            if abs(H_new - H) < 1e-4:
                break
            H = H_new
        return H_new

    def _key_frame_feet(self, i: int, kf: KeyFrame, yaw: float, *, quick: bool = False) -> None:
        """Leading / trailing sole points and step length of key frame ``kf`` (footprints or silhouette)."""
        if kf.source == 'footprints':
            return
        kfs = self.timeline.key_frames
        u = np.array([math.cos(yaw), math.sin(yaw)])
        trail_fp, lead_fp = self.timeline.key_frame_footprints(i)
        trail = self.footprint_sole(trail_fp, yaw) if trail_fp is not None else None
        lead = self.footprint_sole(lead_fp, yaw) if lead_fp is not None else None
        prev = kfs[i - 1] if i > 0 else None
        if trail is None and prev is not None and prev.lead_xy is not None and kf.half - prev.half == 1:
            trail = prev.lead_xy  # pivot foot continuity: planted at i - 1, trailing at i
        if trail is not None and lead is not None:
            step = float(np.dot(lead - trail, u))
            if step > 0.05:
                why = self.implausible_step(self.timeline.frame(kf.index), step)
                if not why:
                    kf.step_m, kf.lead_xy, kf.trail_xy = step, lead, trail
                    kf.source = 'footprints'
                    self.step_rejections.pop(kf.index, None)
                    return
                self.step_rejections[kf.index] = why  # the silhouette's estimate instead, unanchored
                trail = None
        if kf.sil_pending or (kf.source == 'silhouette' and not (trail is not None and kf.trail_xy is None)):
            return
        if kf.source == 'quick' and quick:
            return
        fr = self.timeline.frame(kf.index)
        if fr is None:
            if prev is not None and prev.lead_xy is not None and math.isfinite(prev.step_m):
                k = kf.half - prev.half
                kf.step_m = prev.step_m
                kf.trail_xy = trail if trail is not None else prev.lead_xy + (k - 1) * prev.step_m * u
                kf.lead_xy = kf.trail_xy + kf.step_m * u
                kf.source = 'predicted'
            return
        setup = self._quick_step(fr, kf, yaw, trail)
        if setup is not None and not quick:
            kf.sil_pending = True
            self.scheduler.queue(PLACEMENT, self._step_search(fr, kf, yaw, *setup))

    def _feet_ends(self, fr: Frame, depth_root: float) -> np.ndarray:
        """Floor points (2, 3) of the two ends of the mask's feet region at the near foot's depth."""
        st, b = fr.silhouette, self.person.body
        return self.scorer.cam.plane_point(np.array([[st.feet_lo_u, st.bottom_v], [st.feet_hi_u, st.bottom_v]]),
                                           depth_root - b.hip_width_m / 2)

    def silhouette_step(self, fr: Frame) -> float | None:
        """Step (m) from the extent of the mask's feet region at key frame ``fr`` (trailing heel .. leading toe,
        less a foot), None where the mask's feet are not on the floor."""
        b = self.person.body
        foot = self.scorer.cam.floor_point(np.array([fr.silhouette.feet_u, fr.silhouette.bottom_v]))
        if not np.all(np.isfinite(foot)):
            return None
        line = self.walking_line()
        depth_root = float(foot[1] + b.hip_width_m / 2) if line is None else line
        ends = self._feet_ends(fr, depth_root)
        if not np.all(np.isfinite(ends)):
            return None
        return float(abs(ends[1, 0] - ends[0, 0]) - b.foot_length_m)

    def _quick_step(self, fr: Frame, kf: KeyFrame, yaw: float, trail: np.ndarray | None
                    ) -> tuple[np.ndarray | None, float, float, float] | None:
        """Quick step of key frame ``kf`` from the extent of the mask's feet region (source 'quick'), the
        starting point of the RQI search; returns ``(trail, x_mid, depth_root, kappa0)`` or None."""
        cam, b, st = self.scorer.cam, self.person.body, fr.silhouette
        knee = self.person.knee
        foot = cam.floor_point(np.array([st.feet_u, st.bottom_v]))
        if not np.all(np.isfinite(foot)):
            return None
        line = self.walking_line()
        depth_root = float(foot[1] + b.hip_width_m / 2) if line is None else line
        if trail is not None and abs(trail[1] - (depth_root - b.hip_width_m / 2)) > 0.5:
            trail = None  # footprint inconsistent with the silhouette
        lo, hi = self.config.kappa_min, self.config.kappa_max
        # initial guess from the extent of the feet region: trailing heel .. leading toe
        ends = self._feet_ends(fr, depth_root)
        fwd = math.cos(yaw)
        toe_minus_heel = b.foot_length_m - 2 * b.heel_m
        x_mid = float(0.5 * (ends[0, 0] + ends[1, 0]) - 0.5 * toe_minus_heel * fwd)
        step0 = float(abs(ends[1, 0] - ends[0, 0]) - b.foot_length_m)
        k0 = float(np.clip(self.kappa_for_step(max(step0, 0.0), knee), lo, hi)) if np.all(np.isfinite(ends)) \
            else 1.0
        if not math.isfinite(x_mid):
            x_mid = float(foot[0])
        if self.config.prior_only:
            k0 = 1.0  # the hip held at its prior: the step is the one kappa 1 gives
        _, lead_xy, trail_xy = self.key_frame_pose(kf, k0, yaw, trail, x_mid, depth_root)
        kf.step_m = self.step_for_kappa(k0, knee)
        kf.lead_xy, kf.trail_xy = lead_xy, trail_xy
        kf.source = 'quick'
        return trail, x_mid, depth_root, k0

    def _step_search(self, fr: Frame, kf: KeyFrame, yaw: float, trail: np.ndarray | None, x_mid: float,
                     depth_root: float, k0: float) -> Job:
        """Step of key frame ``kf`` from its silhouette: the kappa that maximises the RQI (a queued search)."""
        try:
            c = self.config
            lo, hi = c.kappa_min, c.kappa_max
            sc = self.scorer
            person = self.person

            def f_kappa(k: float) -> Scoring:
                self.stats['kappa_evals'] += 1
                return (yield from sc.mean_score([(fr, self.key_frame_pose(kf, k, yaw, trail, x_mid, depth_root)[0])]))

            if c.prior_only:  # kappa held at 1: only the horizontal position (if unanchored) is searched
                kappa = 1.0
                if trail is None:
                    def f1(x: float) -> Scoring:
                        self.stats['kappa_evals'] += 1
                        return (yield from sc.mean_score([(fr, self.key_frame_pose(kf, 1.0, yaw, None, x,
                                                                                   depth_root)[0])]))

                    x_mid, _, _ = yield from drive_gen(golden_ask(x_mid - 0.25, x_mid + 0.25, 0.004), f1)
            elif trail is not None:
                kappa, _, _ = yield from drive_gen(golden_ask(lo, hi, c.search_tol), f_kappa)
            else:  # kappa and the horizontal position together
                def f2(x: np.ndarray) -> Scoring:
                    self.stats['kappa_evals'] += 1
                    return (yield from sc.mean_score([(fr, self.key_frame_pose(kf, float(x[0]), yaw, None, float(x[1]),
                                                                               depth_root)[0])]))

                x, _, _ = yield from drive_gen(nelder_mead_ask(np.array([k0, x_mid]), np.array([0.15, 0.04]),
                                                               np.array([lo, x_mid - 0.25]), np.array([hi, x_mid + 0.25]),
                                                               max_evals=c.kappa_max_evals, xtol=0.004), f2)
                kappa, x_mid = float(x[0]), float(x[1])
            _, lead_xy, trail_xy = self.key_frame_pose(kf, kappa, yaw, trail, x_mid, depth_root)
            best = (self.step_for_kappa(kappa, person.knee), kf.t, trail_xy, lead_xy)
            near = self.timeline.near_frames(kf)[::-1][::c.search_subsample][::-1]
            if c.key_frame_time_range_s > 0 and len(near) >= 2:
                # joint refinement over the frames around the key frame: kappa, time (and position if unanchored)
                u = np.array([math.cos(yaw), math.sin(yaw)])
                r = c.key_frame_time_range_s
                mid = 0.5 * (lead_xy + trail_xy)

                def state_of(x: np.ndarray) -> tuple[float, int, np.ndarray, np.ndarray]:
                    if c.prior_only:
                        x = np.r_[1.0, x]
                    step = self.step_for_kappa(float(x[0]), person.knee)
                    t = kf.stamp + int(round(float(x[1]) * 1e9))
                    if trail is not None:
                        return step, t, trail, trail + step * u
                    m = mid + float(x[2]) * u
                    return step, t, m - 0.5 * step * u, m + 0.5 * step * u

                def f3(x: np.ndarray) -> Scoring:
                    old = (kf.step_m, kf.t, kf.trail_xy, kf.lead_xy)
                    kf.step_m, kf.t, kf.trail_xy, kf.lead_xy = state_of(x)
                    poses = [(f, self.frame_pose(f, person.knee, person.shoulder, person.elbow)) for f in near]
                    kf.step_m, kf.t, kf.trail_xy, kf.lead_xy = old
                    self.stats['kappa_evals'] += 1
                    return (yield from sc.mean_score(poses))

                if trail is not None:
                    x0, st0 = np.array([kappa, 0.0]), np.array([0.08, r / 2])
                    lo_, hi_ = np.array([lo, -r]), np.array([hi, r])
                else:
                    x0, st0 = np.array([kappa, 0.0, 0.0]), np.array([0.08, r / 2, 0.02])
                    lo_, hi_ = np.array([lo, -r, -0.1]), np.array([hi, r, 0.1])
                if c.prior_only:
                    x0, st0, lo_, hi_ = x0[1:], st0[1:], lo_[1:], hi_[1:]
                x, _, _ = yield from drive_gen(nelder_mead_ask(x0, st0, lo_, hi_, max_evals=c.kappa_max_evals // 4 * x0.size,
                                                               xtol=0.003), f3)
                best = state_of(x)
            if kf.source == 'quick' and kf in self.timeline.key_frames:  # not replaced by footprints meanwhile
                kf.step_m, kf.t, kf.trail_xy, kf.lead_xy = best
                kf.source = 'silhouette'
                self.timeline.dirty = True
        finally:
            kf.sil_pending = False


__all__ = ['Placement']
