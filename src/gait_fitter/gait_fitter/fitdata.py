"""What goes into the fitter and what comes out, and the admitted frame its parts work on.

:class:`FitInput` (one frame: mask, status, what the key-frame stage knew) goes into
:meth:`gait_fitter.fitting.GaitFitter.step`; :class:`FitResult` (pose, model mask, RQI, timing, factors) comes
out, one per frame. :func:`admit` turns an input into a :class:`Frame`: its :class:`Silhouette` summary (box,
area, centroid, feet and head rows) or the reason it is skipped.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np

from gait_common.camera import CameraModel

#: ``FitResult.timing`` of a key-frame fit: between two key frames, after the last one, before the first one;
#: and of a per-frame fit.
TIMING_BETWEEN = 'between_key_frames'
TIMING_AFTER = 'after_last_key_frame'
TIMING_BEFORE = 'before_first_key_frame'
TIMING_PER_FRAME = 'per_frame'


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
    """One frame for :meth:`gait_fitter.fitting.GaitFitter.step`."""

    frame_index: int
    stamp_ns: int
    mask: np.ndarray | None
    cycle: CycleInfo = field(default_factory=CycleInfo)
    status: str = 'ok'
    detail: str = ''


@dataclass
class FitResult:
    """Outcome of one frame (see :mod:`gait_fitter.fitting`)."""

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
    #: Hip and knee curve offsets in use (rad).
    hip_offset: float = math.nan
    knee_offset: float = math.nan
    #: Forward lean of the upper body about the hip line (rad; the build, ``Person.trunk_lean``).
    trunk_lean: float = math.nan
    #: Posterior SD of each factor / offset (factor units; offsets in rad) from the factor search's curvature:
    #: near the prior SD the silhouette did not determine it; NaN before a search (or with prior_only).
    knee_scale_sd: float = math.nan
    shoulder_scale_sd: float = math.nan
    elbow_scale_sd: float = math.nan
    shoulder_offset_sd: float = math.nan
    hip_offset_sd: float = math.nan
    knee_offset_sd: float = math.nan
    trunk_lean_sd: float = math.nan
    #: Posterior SD of kappa (footprint steps and the prior); NaN where a silhouette estimate enters.
    kappa_sd: float = math.nan


@dataclass(frozen=True)
class SmallSilhouette:
    """The silhouette at 1/``factor`` resolution: a pixel is set when at least half of its block is."""

    factor: int
    crop: np.ndarray
    x0: int
    y0: int
    area: int

    @functools.cached_property
    def crop_f32(self) -> np.ndarray:
        """``crop`` as float32 0 / 1 (the template alignment's window is filled from it)."""
        return self.crop.astype(np.float32)


@dataclass
class Silhouette:
    """Summary of a person mask (pixels; ``roi`` = x0, y0, width, height of its bounding box)."""

    roi: tuple[int, int, int, int]
    #: The mask inside ``roi``.
    crop: np.ndarray
    area: int
    cx: float
    cy: float
    #: Row below the lowest pixel, row of the highest.
    bottom_v: float
    top_v: float
    #: Feet (the lowest 8 % of the silhouette): middle, left and right end columns; head (top 3 %): mean column.
    feet_u: float
    feet_lo_u: float
    feet_hi_u: float
    head_u: float
    _small: SmallSilhouette | None = field(default=None, repr=False)

    @staticmethod
    def of(mask: np.ndarray) -> Silhouette | None:
        """The summary of a boolean mask; None if it is empty."""
        rows = np.flatnonzero(mask.any(axis=1))
        if rows.size == 0:
            return None
        cols = np.flatnonzero(mask.any(axis=0))
        y0, y1, x0, x1 = int(rows[0]), int(rows[-1]), int(cols[0]), int(cols[-1])
        crop = np.ascontiguousarray(mask[y0:y1 + 1, x0:x1 + 1])
        ys, xs = np.nonzero(crop)
        h = y1 - y0 + 1
        low = ys >= h - max(2, round(0.08 * h))
        top = ys <= max(1, round(0.03 * h))
        return Silhouette(
            roi=(x0, y0, x1 - x0 + 1, h), crop=crop, area=int(ys.size),
            cx=float(xs.mean() + x0 + 0.5), cy=float(ys.mean() + y0 + 0.5),
            bottom_v=float(y1 + 1), top_v=float(y0),
            feet_u=float(0.5 * (xs[low].min() + xs[low].max() + 1) + x0),
            feet_lo_u=float(xs[low].min() + x0), feet_hi_u=float(xs[low].max() + 1 + x0),
            head_u=float(xs[top].mean() + x0 + 0.5))

    def small(self, f: int) -> SmallSilhouette:
        """The silhouette at 1/``f`` resolution (the last one asked for is kept)."""
        s = self._small
        if s is not None and s.factor == f:
            return s
        x0, y0, w, h = self.roi
        if f == 1:
            s = SmallSilhouette(1, self.crop, x0, y0, self.area)
        else:
            X0, Y0 = x0 // f, y0 // f
            X1, Y1 = -(-(x0 + w) // f), -(-(y0 + h) // f)
            pad = np.zeros(((Y1 - Y0) * f, (X1 - X0) * f), np.uint8)
            pad[y0 - Y0 * f:y0 - Y0 * f + h, x0 - X0 * f:x0 - X0 * f + w] = self.crop
            crop = pad.reshape(Y1 - Y0, f, X1 - X0, f).sum(axis=(1, 3)) * 2 >= f * f
            s = SmallSilhouette(f, crop, X0, Y0, int(np.count_nonzero(crop)))
        self._small = s
        return s


@dataclass
class Frame:
    """An admitted frame: its silhouette, or the reason it is skipped (``reason`` non-empty)."""

    index: int
    stamp: int
    shape: tuple[int, int] | None = None
    sil: Silhouette | None = None
    reason: str = ''
    detail: str = ''

    @property
    def valid(self) -> bool:
        return self.sil is not None and not self.reason

    @property
    def silhouette(self) -> Silhouette:
        """The silhouette of a frame with a person mask (``ValueError`` for one without)."""
        if self.sil is None:
            msg = f'frame {self.index} has no silhouette ({self.reason})'
            raise ValueError(msg)
        return self.sil

    @property
    def partial(self) -> bool:
        """The silhouette touches the image border (the person is cut)."""
        x0, y0, w, h = self.silhouette.roi
        shape = self.shape if self.shape is not None else (0, 0)
        return x0 == 0 or y0 == 0 or x0 + w >= shape[1] or y0 + h >= shape[0]

    def skipped(self, reason: str | None = None, detail: str | None = None) -> FitResult:
        """The result of this frame not fitted (its own reason, or the one given)."""
        return FitResult(self.index, self.stamp, False, reason or self.reason,
                         detail if detail is not None else self.detail)


def admit(inp: FitInput, camera: CameraModel | None, *, camera_fixed: bool,
          min_person_px: int) -> tuple[Frame, CameraModel | None]:
    """The frame of ``inp`` and the camera to use from now on.

    Without a camera, or with a default one of another size (``camera_fixed`` False), the default camera of
    the mask's size; a mask of another size than a set camera is ``bad_mask``.
    """
    fr = Frame(int(inp.frame_index), int(inp.stamp_ns))
    if inp.status != 'ok':
        fr.reason, fr.detail = inp.status or 'error', inp.detail
        return fr, camera
    if inp.mask is None:
        fr.reason, fr.detail = 'no_mask', inp.detail or 'no mask for this frame'
        return fr, camera
    mask = np.asarray(inp.mask)
    if mask.ndim != 2 or mask.size == 0:
        fr.reason, fr.detail = 'bad_mask', f'mask must be a non-empty 2-D array, got shape {mask.shape}'
        return fr, camera
    mask = mask.astype(bool, copy=False)
    h, w = mask.shape
    if camera is None or (not camera_fixed and (camera.width, camera.height) != (w, h)):
        camera = CameraModel.default(w, h)
    elif (camera.width, camera.height) != (w, h):
        fr.reason = 'bad_mask'
        fr.detail = f'mask is {w}x{h} but the camera is {camera.width}x{camera.height}'
        return fr, camera
    fr.shape = (h, w)
    area = int(np.count_nonzero(mask))
    if area < min_person_px:
        fr.reason, fr.detail = 'no_person', f'mask has {area} px < min_person_px={min_person_px}'
        return fr, camera
    fr.sil = Silhouette.of(mask)
    return fr, camera


__all__ = ['TIMING_AFTER', 'TIMING_BEFORE', 'TIMING_BETWEEN', 'TIMING_PER_FRAME', 'CycleInfo', 'FitInput', 'FitResult',
           'FootprintInfo', 'Frame', 'KeyFrameInfo', 'Silhouette', 'SmallSilhouette', 'admit']
