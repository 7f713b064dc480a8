"""Scoring a pose against a silhouette: renders, the RQI, and the slide that places the model on the silhouette.

The RQI is the overlap over the union of the model mask and the silhouette. The searches score at
1/``rqi_downsample`` resolution with ``rqi_samples`` surface samples per part, and only in the overlap of the
model's and the silhouette's boxes (``SilhouetteRenderer.render_in_box``); with ``rqi_downsample`` 0 the divisor
makes the person about ``rqi_person_px`` search pixels tall (at least 2), decided at the first whole (not
border-cut) silhouette, so the search cost does not grow with the image resolution. The output model mask and
``FitResult.rqi`` are full resolution.

Template alignment (:meth:`Scorer.align`): one search render, then ``cv2.matchTemplate`` gives the overlap of
every slide of the model along its heading at once, and the union follows from the areas (model pixels outside
the image excluded), so the best slide is exact at search resolution. :meth:`Scorer.score` is the RQI a
search candidate gets: after that slide (``correction='template'``), so that the factors are not bent to absorb
misplacement.

:class:`Correction` (not in the paper; ``correction='template'``; ``'none'`` is the paper's open loop) places each
fitted frame on its silhouette: the best slide along the heading within +-``position_search_m``, and a shift of
the motion model's phase (+-``phase_search``) that climbs from the previous frame's by three such alignments a
frame (a parabola through them, the step bounded by ``phase_step``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Generator, Hashable
from dataclasses import replace
from typing import TYPE_CHECKING

import cv2
import numpy as np

from gait_common.camera import CameraModel
from gait_fitter import raster
from gait_fitter.config import FitterConfig
from gait_fitter.fitdata import Frame
from gait_fitter.person import Person
from gait_fitter.render import SilhouetteRenderer

if TYPE_CHECKING:
    from gait_fitter.timeline import Timing

#: A generator that yields after each search render and returns the score.
Scoring = Generator[None, None, float]


class Scorer:
    """Renders of the person's body through the camera, and their RQI against a frame's silhouette.

    ``camera`` is the one camera of the fitter (the other parts read it here). Every search render counts in
    ``stats['renders']``, every alignment also in ``stats['position_evals']``.
    """

    def __init__(self, config: FitterConfig, person: Person, stats: dict[str, int],
                 camera: CameraModel | None = None) -> None:
        self.config = config
        self.person = person
        self.stats = stats
        self.camera = camera
        self._factor: int | None = None
        self._renderers: dict[tuple[Hashable, ...], tuple[CameraModel | None, SilhouetteRenderer]] = {}

    # -- resolution and renderers ------------------------------------------------------------------
    def note_frame(self, fr: Frame) -> None:
        """Fix the search resolution at the first whole silhouette (``rqi_downsample`` 0), or at once."""
        c = self.config
        if self._factor is None and fr.valid and (c.rqi_downsample or not fr.partial):
            self._factor = c.rqi_downsample or max(2, round(fr.silhouette.roi[3] / c.rqi_person_px))

    def iou_per_nat(self, fr: Frame) -> float:
        """How much of the frame's search RQI is one nat of evidence: one independent error cell (a square of side
        ``prior_cell_m`` at the walker) over the silhouette's area, at search resolution (0 with ``prior_cell_m``
        0: no prior)."""
        c = self.config
        if c.prior_cell_m <= 0:
            return 0.0
        small = fr.silhouette.small(self.rqi_factor)
        px_per_m = small.crop.shape[0] / max(0.5, self.person.height_m)
        return float((c.prior_cell_m * px_per_m) ** 2 / max(1, small.area))

    @property
    def cam(self) -> CameraModel:
        """The camera (``RuntimeError`` before there is one: set, or the default of the first mask's size)."""
        if self.camera is None:
            msg = 'no camera yet'
            raise RuntimeError(msg)
        return self.camera

    @property
    def rqi_factor(self) -> int:
        """Resolution divisor of the search RQIs (``rqi_downsample``, or the automatic choice)."""
        return self._factor or self.config.rqi_downsample or 2

    @property
    def rqi_factor_fixed(self) -> bool:
        """The automatic divisor has been decided (a whole silhouette was seen)."""
        return self._factor is not None

    def _cached(self, key: tuple[Hashable, ...], make: Callable[[], SilhouetteRenderer]) -> SilhouetteRenderer:
        hit = self._renderers.get(key)
        if hit is not None and hit[0] is self.camera:
            return hit[1]
        if len(self._renderers) > 32:
            self._renderers.clear()
        r = make()
        self._renderers[key] = (self.camera, r)
        return r

    @property
    def renderer(self) -> SilhouetteRenderer:
        """Full-resolution renderer of the person's current body."""
        body = self.person.body
        return self._cached(('full', self.person.shape_key, id(self.camera)),
                            lambda: SilhouetteRenderer(body, self.cam))

    def search_renderer(self, width: float | None = None) -> SilhouetteRenderer:
        """Renderer of the RQI searches (reduced resolution and sampling), optionally with another girth."""
        w = self.person.width if width is None else float(width)
        f = self.rqi_factor

        def make() -> SilhouetteRenderer:
            cam = self.cam if f == 1 else self.cam.scaled(1.0 / f)
            nt, nph = self.config.rqi_samples
            return SilhouetteRenderer(self.person.body_of_width(w), cam, n_theta=nt, n_phi=nph)

        return self._cached(('search', self.person.shape_key, w, id(self.camera), f), make)

    # -- scores --------------------------------------------------------------------------------------
    def render(self, pose: np.ndarray) -> np.ndarray:
        """Full-resolution model mask of ``pose`` (counted in ``stats['renders']``)."""
        self.stats['renders'] += 1
        return self.renderer.render(pose)

    @staticmethod
    def full_rqi(fr: Frame, model: np.ndarray) -> float:
        """Full-resolution RQI of a rendered (whole-image) model mask against the frame's silhouette."""
        x0, y0, w, h = fr.silhouette.roi
        inter = int(np.count_nonzero(model[y0:y0 + h, x0:x0 + w] & fr.silhouette.crop))
        union = int(np.count_nonzero(model)) + fr.silhouette.area - inter
        return inter / union if union else 0.0

    def rqi(self, fr: Frame, pose: np.ndarray, width: float | None = None) -> float:
        """Search RQI of ``pose`` against the frame's silhouette (reduced resolution, overlap boxes only)."""
        r = self.search_renderer(width)
        self.stats['renders'] += 1
        s = fr.silhouette.small(self.rqi_factor)
        m, bx, by = r.render_in_box(pose)
        H, W = r.shape
        # model pixels outside the image do not count (a person cut by the border)
        cx0, cy0 = max(0, -bx), max(0, -by)
        cx1, cy1 = min(m.shape[1], W - bx), min(m.shape[0], H - by)
        if cx1 <= cx0 or cy1 <= cy0:
            return 0.0
        m = m[cy0:cy1, cx0:cx1]
        bx, by = bx + cx0, by + cy0
        sc, sx, sy = s.crop, s.x0, s.y0
        ox0, oy0 = max(bx, sx), max(by, sy)
        ox1, oy1 = min(bx + m.shape[1], sx + sc.shape[1]), min(by + m.shape[0], sy + sc.shape[0])
        inter = 0
        if ox1 > ox0 and oy1 > oy0:
            inter = int(np.count_nonzero(m[oy0 - by:oy1 - by, ox0 - bx:ox1 - bx] & sc[oy0 - sy:oy1 - sy, ox0 - sx:ox1 - sx]))
        union = int(np.count_nonzero(m)) + s.area - inter
        return inter / union if union else 0.0

    def align(self, fr: Frame, pose: np.ndarray, range_m: float, width: float | None = None) -> tuple[float, float]:
        """Best slide of ``pose`` along its heading onto the frame's silhouette, within +-``range_m``.

        One search-resolution render; ``cv2.matchTemplate`` (TM_CCORR of the binary masks) gives the
        overlap for every horizontal pixel shift at once, and the union follows from the areas, so the
        shift with the highest RQI is exact at that resolution (refined by a parabola; a plateau of equal
        overlap is resolved to its middle). The model's pixels outside the image do not count (a person cut
        by the border). The window also reaches the slide that puts the model's centroid on the silhouette's:
        a camera that pans to follow the walker moves the person away from the open-loop placement by more
        than ``range_m`` over a few seconds. Returns ``(rqi, slide_m)``.
        """
        r = self.search_renderer(width)
        self.stats['renders'] += 1
        self.stats['position_evals'] += 1
        m, bx, by = r.render_in_box_u8(pose)
        s = fr.silhouette.small(self.rqi_factor)
        ppm = raster.slide_ppm(r.pose_array(pose), r.P)  # search pixels per metre of slide (signed)
        if not math.isfinite(ppm) or abs(ppm) < 1e-6 or not m.any():
            return self.rqi(fr, pose, width), 0.0
        cx = fr.silhouette.cx / self.rqi_factor if s.area > 0 else math.nan
        Lp, Rp = raster.slide_reach(m, bx, s.area, cx, math.ceil(range_m * abs(ppm)))
        mh, mw = m.shape
        sc, sx, sy = s.crop, s.x0, s.y0
        win = np.zeros((mh, mw + Lp + Rp), np.float32)
        # the silhouette's window: rows by .. by + mh, columns bx - Lp .. bx + mw + Rp (search pixels)
        wx0, wy0 = bx - Lp, by
        ox0, oy0 = max(wx0, sx), max(wy0, sy)
        ox1, oy1 = min(wx0 + win.shape[1], sx + sc.shape[1]), min(wy0 + mh, sy + sc.shape[0])
        if ox1 > ox0 and oy1 > oy0:
            win[oy0 - wy0:oy1 - wy0, ox0 - wx0:ox1 - wx0] = s.crop_f32[oy0 - sy:oy1 - sy, ox0 - sx:ox1 - sx]
        inter = cv2.matchTemplate(win, m.astype(np.float32), cv2.TM_CCORR)[0]
        best, k, sub = raster.best_slide(inter, m, wx0, r.shape[1], s.area)
        if best <= 0:
            return 0.0, 0.0
        return best, float((k + sub - Lp) / ppm)

    def score(self, fr: Frame, pose: np.ndarray, width: float | None = None) -> float:
        """RQI of a search candidate, after the slide the output will get (``correction='template'``)."""
        c = self.config
        if c.correction == 'template' and c.position_search_m > 0:
            return self.align(fr, pose, c.position_search_m, width)[0]
        return self.rqi(fr, pose, width)

    def mean_score(self, poses: list[tuple[Frame, np.ndarray]], width: float | None = None) -> Scoring:
        """Mean :meth:`score` of ``(frame, pose)`` pairs, yielding after each render (poses computed beforehand)."""
        tot = 0.0
        for f, p in poses:
            tot += self.score(f, p, width)
            yield
        return tot / max(1, len(poses))


#: ``retime(stamp) -> (timing, pose, kappa)``: the model's timing and pose at another instant of the frame.
Retime = Callable[[int], tuple['Timing', np.ndarray, float]]


class Correction:
    """Places each fitted frame on its silhouette (``correction='template'``): slide and phase shift."""

    def __init__(self, config: FitterConfig, scorer: Scorer) -> None:
        self.config = config
        self.scorer = scorer
        #: Phase shift (cycles) of the previous frame, where the next one's climb starts.
        self.phase_shift = 0.0
        self._frames = 0

    def reset(self) -> None:
        self.phase_shift = 0.0
        self._frames = 0

    def apply(self, fr: Frame, tm: Timing, pose: np.ndarray, kappa: float, cycle_ns: float,
              retime: Retime) -> tuple[np.ndarray, Timing, float, str]:
        """``(pose, timing, kappa, detail)`` of frame ``fr`` placed on its silhouette (unchanged with 'none')."""
        c = self.config
        r, rp = c.position_search_m, c.phase_search
        if c.correction != 'template' or not (r > 0 or rp > 0):
            return pose, tm, kappa, ''
        pose0, u0 = pose, np.array([math.cos(tm.yaw), math.sin(tm.yaw)])

        def aligned(dphase: float) -> tuple[float, np.ndarray, Timing, float]:
            t2, p, k = (tm, pose, kappa) if dphase == 0.0 else retime(fr.stamp + int(round(dphase * cycle_ns)))
            qa, dx = self.scorer.align(fr, p, r)
            p = p.copy()
            p[:2] += dx * np.array([math.cos(t2.yaw), math.sin(t2.yaw)])
            return qa, p, t2, k

        d = 0.0
        climb = self._frames % c.phase_climb_every == 0
        self._frames += 1
        if rp > 0 and not climb:
            d = min(rp, max(-rp, self.phase_shift))
            cand = aligned(d)
        elif rp > 0:
            h = c.phase_step
            # the shift's prior, 0 +- phase_shift_sd, in RQI units (one nat = iou_per_nat of this frame)
            w = 0.5 * self.scorer.iou_per_nat(fr) / c.phase_shift_sd ** 2 if c.phase_shift_sd > 0 else 0.0
            d0 = min(rp, max(-rp, self.phase_shift))
            pts = [min(rp, max(-rp, d0 + k * h)) for k in (-1, 0, 1)]
            res = [aligned(x) for x in pts]
            qs = [v[0] - w * x * x for v, x in zip(res, pts, strict=True)]
            best = int(np.argmax(qs))
            den = qs[0] - 2 * qs[1] + qs[2]
            d = pts[best]
            cand, q_best = res[best], qs[best]
            if best == 1 and den < 0:
                x = d0 + h * 0.5 * (qs[0] - qs[2]) / den
                if abs(x - d0) > 1e-4:
                    v = aligned(x)
                    if v[0] - w * x * x > q_best:
                        d, cand = x, v
            self.phase_shift = d
        else:
            cand = aligned(0.0)
        _, pose, tm2, kappa = cand
        detail = f'phase_offset={d:.3f} position_offset_m={float(np.dot(pose[:2] - pose0[:2], u0)):.3f}'
        return pose, replace(tm, phase_abs=tm2.phase_abs), kappa, detail


__all__ = ['Correction', 'Retime', 'Scorer', 'Scoring']
