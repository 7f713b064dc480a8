"""Person segmentation by background subtraction: per-pixel background model, gain and white-balance compensation,
shadow removal, blob clean-up and a mask quality report.

**Background model** (:class:`Background`): per pixel, a BGR mean (a temporal median) and one noise variance
(isotropic over the channels, from the median absolute deviation; scaled by each frame's gain and clamped to
``[min_noise, max_noise]`` squared in the frame's units). Three ways to get it (:class:`Segmenter`):

- *empty-scene clip* (:meth:`Segmenter.learn_background`, e.g. CASIA-B's ``001-bkgrd-090.avi``): median
  and MAD of its frames; then frozen, so a person who slows down or stands is never absorbed;
- *from the footage itself* (:meth:`Segmenter.background_from_footage`, offline: ``import`` reads the clip
  twice): per pixel, the median over the frames in which the pixel is **stable** (no change beyond the
  foreground threshold against the previous and the next frame; the changing pixels dilated by
  ``stable_dilate_px``), refined once without the frames that still differ from it. A person seen in the
  first frames leaves no ghost as long as each pixel shows the background in more than half its stable
  frames: a walker's moving edges and textured clothes are unstable and drop out, so even a pixel he covers
  in most frames gets its background; the inside of a uniformly coloured body is stable, and a *still*
  person stays in the background where he stands for more than half the clip (nothing in the footage shows
  what is behind him). :func:`camera_shift` checks that the camera did not move;
- *rolling* (no background given, the live node): the median of a ring buffer of ``rolling_frames`` frames,
  one taken every ``rolling_period`` frames, recomputed at each new sample. A ghost of a person in the first
  frames fades once more than half the buffer has seen the place empty; a person standing still for more
  than half the buffer's span (``rolling_frames * rolling_period / 2`` frames) is absorbed.

Medians are computed with a pruned Batcher sorting network of element-wise min/max over whole frames
(:func:`temporal_median`): 3 ms for 15 frames and 8 ms for 25 at 320x240 (measured on the project's 2-core
machine), 20-30 times less than ``np.partition`` along the time axis.

Per frame (:meth:`Segmenter.step`):

1. **Gain and white balance** (``compensate_gain``): a per-channel gain ``g`` with ``frame ~ g * background``,
   from a grid of pixels (``gain_sample_px``) that are neither dark nor saturated: first the median of
   ``frame / background`` over all of them, then the median over the pixels that match the background within
   ``gain_confident_fraction`` of the foreground threshold at that gain (background with high confidence).
   The comparison is against ``g * background`` (clipped to 255) with the noise scaled by the mean gain. It
   absorbs an empty-scene clip recorded with other exposure or white balance, and auto-exposure while the
   person walks. Gains are clamped to ``[1 / max_gain, max_gain]``.
2. **Foreground**: squared colour distance to the (compensated) background mean above ``var_threshold`` x
   the pixel's noise variance (as OpenCV's MOG2: 16 = 4 standard deviations).
3. **Shadows** (``detect_shadows``): a foreground pixel that is the background darkened by a factor in
   ``[shadow_threshold, 1)`` with the same chromaticity (distance to the scaled background within the
   threshold scaled by the factor, MOG2's test) is background. On CASIA-B the walker darkens a halo of wall
   and floor around himself, and his reflection on the floor below the feet.
4. **Morphology**: an opening with an elliptical ``open_px`` kernel removes speckle (XviD block artefacts),
   a closing with ``close_px`` joins parts split by thin gaps (collar, belt, a hand over a similar wall).
5. **Person blob(s)** (:func:`select_person`): connected components (8-connected). The largest is the
   person if at least ``min_area_fraction`` of the image (else the mask is empty). Other components are
   kept when at least ``part_area_fraction`` of the largest and their bounding box comes within
   ``part_margin_fraction`` x (the largest's height) of the kept ones' box (a head above a white collar,
   feet cut off at thin ankles, a carried bag), or, when at least ``band_area_fraction`` of the largest,
   when their centre column lies in the kept blobs' column band and the vertical gap is at most
   ``band_gap_fraction`` x the largest's height (light clothes on a light wall split the body into a
   head and legs). Everything else (other movers, noise) is dropped: one person per image is assumed.
6. **Holes** of at most ``max_hole_fraction`` of the mask's area are filled.

**Quality** (:class:`MaskQuality`): per frame, whether the mask is exactly one person-sized blob (the
selected person group is between ``PERSON_MIN_FRACTION`` and ``PERSON_MAX_FRACTION`` of the frame and no
other person-sized component was dropped), and the mean mask area; :meth:`MaskQuality.warnings` says what
looks wrong and what to try.

Measured by ``python -m gait_eval.bench_segmentation`` (docs/segmentation.md): on the ten CASIA-B 001 walks an
empty-room clip brightened or darkened by 15 % or colour-shifted gives masks at mean IoU 0.993-0.995 with the
clip as recorded (per-channel gains 0.84-0.87 and 1.14-1.18: 1 / 1.15 and 1 / 0.85 times the walks' own
0.97-1.00 against the clip), no clip 0.987; key-frame F1 1.00 on every walk in every setting and the walk's
mean RQI within 0.023 of the reference import. Under DAVIS lucia's panning camera the background built from
the footage is meaningless (IoU 0.06 with the hand masks) and the mask quality report says so. About
3.3-3.6 ms per 320x240 frame with a clip or a footage background, 4.8 ms with a rolling one (CPU, best of five
interleaved rounds on a loaded 2-core machine).

No rclpy, no messages. :func:`read_video` is the one I/O helper (used by the node and ``import``).
"""

from __future__ import annotations

import functools
import math
from collections import deque
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from gait_common.errors import ConfigError, ImageError
from gait_common.validate import ranged, validate

#: Labels of :func:`classify` (as OpenCV's subtractors).
BACKGROUND = 0
SHADOW = 127
FOREGROUND = 255

#: Where the background came from (:attr:`Segmenter.source`).
SOURCE_NONE = 'none'
SOURCE_CLIP = 'clip'
SOURCE_FOOTAGE = 'footage'
SOURCE_ROLLING = 'rolling'
#: :meth:`MaskQuality.warnings`: the masks are the user's files, not segmented.
MASK_FILES = 'files'

#: Median absolute deviation -> standard deviation of a normal distribution.
_MAD_TO_SIGMA = 1.4826
#: Pixels darker or brighter than this (any channel, frame or background) do not enter the gain estimate.
_GAIN_DARK = 12
_GAIN_BRIGHT = 245
#: Fewest grid pixels for a gain estimate (else the previous gain, or 1, is kept).
_GAIN_MIN_PIXELS = 50
#: Sums the three channels of a (H, W, 3) float32 image (cv2.transform).
_ONES_1X3 = np.ones((1, 3), np.float32)
#: Gray levels and their squares (look-up tables).
_LEVELS = np.arange(256, dtype=np.float32)
_SQUARES = _LEVELS**2

#: A mask blob is "person-sized" between these fractions of the frame area (:class:`MaskQuality`).
PERSON_MIN_FRACTION = 0.004
PERSON_MAX_FRACTION = 0.30
#: :meth:`MaskQuality.warnings`: mean mask area (fraction of the frame) above which masks look wrong ...
WARN_MEAN_AREA_FRACTION = 0.30
#: ... and the fraction of frames with a mask that are one person-sized blob below which they do ...
WARN_ONE_PERSON_FRACTION = 0.6
#: ... and the median image shift between frames (px) above which the camera is taken to move.
WARN_CAMERA_SHIFT_PX = 1.0


@dataclass(frozen=True)
class SegmenterConfig:
    """Parameters of :class:`Segmenter` (pixel sizes in image pixels, intensities in gray levels 0..255).

    Parameters
    ----------
    var_threshold : float
        A pixel is foreground when its squared colour distance to the background exceeds this many times
        its noise variance (16 = 4 standard deviations, OpenCV MOG2's default).
    min_noise : float
        Floor of the per-pixel noise standard deviation (a clean clip has a MAD of 0 or 1).
    max_noise : float
        Cap of the per-pixel noise standard deviation (flickering or moving background).
    detect_shadows : bool
        Label shadows (darker, same chromaticity) and treat them as background.
    shadow_threshold : float
        A pixel darker than the background by a factor in ``[shadow_threshold, 1)`` with the same
        chromaticity is shadow (OpenCV's ``tau``, default 0.5).
    compensate_gain : bool
        Per frame, estimate a per-channel gain (exposure and white balance) between the frame and the
        background from pixels that are background with high confidence, and compare against the scaled
        background.
    gain_confident_fraction : float
        Pixels whose squared distance to the scaled background is below this fraction of the foreground
        threshold are the high-confidence background of the gain's second estimate.
    gain_sample_px : int
        Grid step (px) of the pixels used for the gain estimate.
    max_gain : float
        Gains are clamped to ``[1 / max_gain, max_gain]``.
    background_max_frames : int
        At most this many frames (evenly spaced) are used to build a background from a clip or footage.
    stable_dilate_px : int
        Building the background from the footage: the unstable (changing) pixels of a frame are dilated by
        an elliptical kernel of this side before they are left out (0 or 1 = none; else odd).
    rolling_frames : int
        Rolling background (no background given): frames in its ring buffer.
    rolling_period : int
        Rolling background: a frame enters the buffer every this many frames (and the median is recomputed).
    blur_px : int
        Odd side of a Gaussian pre-blur of the input (0 or 1 = none); damps compression noise.
    open_px : int
        Side of the elliptical opening kernel (0 or 1 = none; else odd).
    close_px : int
        Side of the elliptical closing kernel (0 or 1 = none; else odd).
    min_area_fraction : float
        Smallest person blob as a fraction of the image area; a smaller largest blob = nobody in view.
    part_area_fraction : float
        Other blobs are kept when at least this fraction of the largest ...
    part_margin_fraction : float
        ... and their bounding box is within this fraction of the largest's height of the kept blobs'
        bounding box (a head above a collar, feet cut off at thin ankles, a carried bag).
    band_area_fraction : float
        Blobs of at least this fraction of the largest are also kept when their centre column is within the
        kept blobs' column band ...
    band_gap_fraction : float
        ... and their vertical gap to the kept blobs is at most this fraction of the largest's height
        (light clothes split the body).
    max_hole_fraction : float
        Holes of at most this fraction of the mask's area are filled (0 = none, 1 = all).
    """

    var_threshold: float = ranged(16.0, 0.0, 1e6, lo_open=True)
    min_noise: float = ranged(2.5, 0.0, 255.0, lo_open=True)
    max_noise: float = ranged(20.0, 0.0, 255.0, lo_open=True)
    detect_shadows: bool = True
    shadow_threshold: float = ranged(0.5, 0.0, 1.0, lo_open=True, hi_open=True)
    compensate_gain: bool = True
    gain_confident_fraction: float = ranged(0.25, 0.0, 1.0, lo_open=True)
    gain_sample_px: int = ranged(4, 1, 64)
    max_gain: float = ranged(2.0, 1.0, 100.0)
    background_max_frames: int = ranged(120, 1, 1000)
    stable_dilate_px: int = ranged(7, 0, 99)
    rolling_frames: int = ranged(15, 1, 255)
    rolling_period: int = ranged(5, 1, 100_000)
    blur_px: int = ranged(0, 0, 99)
    open_px: int = ranged(3, 0, 99)
    close_px: int = ranged(7, 0, 99)
    min_area_fraction: float = ranged(0.002, 0.0, 1.0)
    part_area_fraction: float = ranged(0.005, 0.0, 1.0)
    part_margin_fraction: float = ranged(0.1, 0.0, 10.0)
    band_area_fraction: float = ranged(0.02, 0.0, 1.0)
    band_gap_fraction: float = ranged(1.0, 0.0, 10.0)
    max_hole_fraction: float = ranged(0.1, 0.0, 1.0)

    def __post_init__(self) -> None:
        validate(self)
        if self.max_noise < self.min_noise:
            raise ConfigError(f'SegmenterConfig.max_noise ({self.max_noise}) must be >= min_noise ({self.min_noise})')
        for name in ('stable_dilate_px', 'blur_px', 'open_px', 'close_px'):
            side = getattr(self, name)
            if side > 1 and side % 2 != 1:
                raise ConfigError(f'SegmenterConfig.{name} must be 0, 1 or odd, got {side}')


def _as_bgr(image: np.ndarray) -> np.ndarray:
    a = np.asarray(image)
    if a.dtype != np.uint8:
        msg = f'image must be uint8, got {a.dtype}'
        raise ValueError(msg)
    if a.ndim == 2:
        return cv2.cvtColor(a, cv2.COLOR_GRAY2BGR)
    if a.ndim == 3 and a.shape[2] == 3:
        return np.ascontiguousarray(a)
    msg = f'image must have shape (H, W) or (H, W, 3), got {a.shape}'
    raise ValueError(msg)


def _kernel(side: int) -> np.ndarray | None:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (side, side)) if side > 1 else None


# ---------------------------------------------------------------------------------------------------------------
# Temporal medians


@functools.lru_cache(maxsize=64)
def _median_network(n: int) -> tuple[tuple[tuple[int, int], ...], int, int, int]:
    """Comparators of a Batcher odd-even merge sort network for ``n`` inputs, pruned to the median output.

    Returns (comparators, size, low pads, output index): the inputs are padded to ``size`` (a power of two)
    with ``low pads`` zeros first and the rest 255, so the median of the ``n`` inputs (the upper one for
    even ``n``) is output ``output index``.
    """
    size = 1
    while size < n:
        size *= 2
    comps = []
    p = 1
    while p < size:
        k = p
        while k >= 1:
            for j in range(k % p, size - k, 2 * k):
                for i in range(min(k, size - j - k)):
                    if (i + j) // (2 * p) == (i + j + k) // (2 * p):
                        comps.append((i + j, i + j + k))
            k //= 2
        p *= 2
    pad = size - n
    lo = pad // 2
    target = lo + n // 2
    need = {target}
    kept = []
    for a, b in reversed(comps):
        if a in need or b in need:
            kept.append((a, b))
            need |= {a, b}
    return tuple(reversed(kept)), size, lo, target


def temporal_median(frames: Sequence[np.ndarray]) -> np.ndarray:
    """Per-element median of equally shaped uint8 arrays (the upper median for an even number).

    A sorting network of element-wise min/max over whole arrays (exact). Raises ValueError for no frames.
    """
    n = len(frames)
    if n == 0:
        msg = 'temporal_median needs at least one frame'
        raise ValueError(msg)
    if n == 1:
        return np.array(frames[0], dtype=np.uint8, copy=True)
    comps, size, lo, target = _median_network(n)
    first = np.asarray(frames[0])
    zeros, full = np.zeros_like(first, dtype=np.uint8), np.full_like(first, 255, dtype=np.uint8)
    a = [np.asarray(f, dtype=np.uint8) for f in frames]
    a = [zeros] * lo + a + [full] * (size - n - lo)
    for i, j in comps:
        x, y = a[i], a[j]
        a[i], a[j] = np.minimum(x, y), np.maximum(x, y)
    return a[target]


def masked_temporal_median(frames: Sequence[np.ndarray], excluded: Sequence[np.ndarray], *,
                           min_count: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel median of uint8 (H, W) or (H, W, C) frames over the frames where ``excluded`` (H, W) is False.

    The excluded samples of a pixel are replaced alternately by 0 and 255, which leaves the median of the
    rest in place (to half a rank when their number is odd). Returns (median, number of frames used per
    pixel); where fewer than ``min_count`` frames are used the plain median of all frames is returned.
    """
    if len(frames) != len(excluded):
        msg = f'{len(frames)} frames but {len(excluded)} exclusion masks'
        raise ValueError(msg)
    count = np.zeros(np.asarray(excluded[0]).shape, np.int32)
    filled = []
    for f, e in zip(frames, excluded, strict=True):
        e = np.asarray(e, dtype=bool)
        count += e
        fill = np.where(count % 2 == 1, np.uint8(0), np.uint8(255))
        if f.ndim == 3:
            filled.append(np.where(e[..., None], fill[..., None], f))
        else:
            filled.append(np.where(e, fill, f))
    med = temporal_median(filled)
    used = len(frames) - count
    few = used < min_count
    if few.any():
        plain = temporal_median(frames)
        med[few] = plain[few]
    return med, used


# ---------------------------------------------------------------------------------------------------------------
# Background model


@dataclass
class Background:
    """Per-pixel background: BGR median (H, W, 3) uint8 and noise variance (H, W) float32 (gray levels^2).

    ``var`` is that of the frames the background was built from; :func:`classify` scales it by the frame's
    gain and clamps it to ``[min_noise, max_noise]`` squared.
    """

    mean: np.ndarray
    var: np.ndarray
    frames: int
    source: str
    #: Built from footage: median image shift (px) between consecutive frames used (:func:`camera_shift`);
    #: a static camera gives ~0 px. None for an empty-scene clip or a rolling background.
    camera_shift_px: float | None = None
    _grid: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=dict, repr=False, compare=False)

    @property
    def shape(self) -> tuple[int, int]:
        return self.mean.shape[:2]

    def grid(self, step: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pixels on a grid of ``step`` px: mean (3, N) float32, var (N,), usable for a gain (N,) bool (cached)."""
        if step not in self._grid:
            b = np.ascontiguousarray(self.mean[::step, ::step].reshape(-1, 3).T, dtype=np.float32)
            ok = (b.min(axis=0) > _GAIN_DARK) & (b.max(axis=0) < _GAIN_BRIGHT)
            self._grid[step] = (b, self.var[::step, ::step].ravel().copy(), ok)
        return self._grid[step]


def _noise_var(mad: np.ndarray, config: SegmenterConfig) -> np.ndarray:
    """Isotropic variance (H, W) float32 from a per-channel MAD (H, W, 3) (the noise range is applied per frame)."""
    sigma2 = (_MAD_TO_SIGMA * mad.astype(np.float32)) ** 2
    return (sigma2.mean(axis=2) if sigma2.ndim == 3 else sigma2).astype(np.float32)


def _frame_var(var: np.ndarray, gain: float, config: SegmenterConfig) -> np.ndarray:
    """The background's noise variance scaled to a frame of mean ``gain``, clamped to the configured noise range.

    The range applies in the frame's units, so a background clip recorded darker or brighter gets the same
    thresholds as one recorded like the footage.
    """
    return np.clip(var * np.float32(gain * gain), np.float32(config.min_noise**2), np.float32(config.max_noise**2))


def _spread(frames: Sequence[np.ndarray], max_frames: int) -> list[np.ndarray]:
    n = len(frames)
    if n <= max_frames:
        return list(frames)
    idx = np.unique(np.round(np.linspace(0, n - 1, max_frames)).astype(int))
    return [frames[i] for i in idx]


def background_from_empty_clip(frames: Sequence[np.ndarray], config: SegmenterConfig = SegmenterConfig(),
                               *, source: str = SOURCE_CLIP) -> Background:
    """Background of BGR uint8 frames of the empty scene: per-pixel median and MAD noise."""
    frames = _spread(frames, config.background_max_frames)
    med = temporal_median(frames)
    mad = temporal_median([cv2.absdiff(f, med) for f in frames])
    return Background(med, _noise_var(mad, config), len(frames), source)


def _dist2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Squared colour distance (H, W) float32 of two BGR uint8 images."""
    return cv2.transform(cv2.LUT(cv2.absdiff(a, b), _SQUARES), _ONES_1X3)


def background_from_footage(frames: Sequence[np.ndarray], config: SegmenterConfig = SegmenterConfig()) -> Background:
    """Background of BGR uint8 frames of footage with a person in them (see the module docstring).

    Per pixel: the median over the frames in which the pixel is stable (within twice the foreground
    threshold of the previous and the next frame, at a noise level taken from all frame differences; the
    unstable pixels dilated by ``stable_dilate_px``), then once more without the frames in which it differs
    from that median. A pixel stable in no frame takes the median of all frames.
    """
    frames = _spread(frames, config.background_max_frames)
    n = len(frames)
    if n < 3:
        return background_from_empty_clip(frames, config, source=SOURCE_FOOTAGE)
    # Global noise level from frame-to-frame differences (a moving person is a small share of the pixels).
    step = max(1, config.gain_sample_px)
    diffs = np.concatenate([cv2.absdiff(frames[t], frames[t - 1])[::step, ::step].ravel() for t in range(1, n)])
    sigma = max(config.min_noise, _MAD_TO_SIGMA * float(np.median(diffs)) / math.sqrt(2.0))
    thr = config.var_threshold * sigma**2
    kernel = _kernel(config.stable_dilate_px)

    def grow(mask: np.ndarray) -> np.ndarray:
        m = mask.astype(np.uint8)
        return (cv2.dilate(m, kernel) if kernel is not None else m).astype(bool)

    change = [_dist2(frames[t], frames[t - 1]) > 2.0 * thr for t in range(1, n)]
    unstable = [grow(change[0])] + [grow(change[t - 1] | change[t]) for t in range(1, n - 1)] + [grow(change[-1])]
    min_count = 1
    med, _ = masked_temporal_median(frames, unstable, min_count=min_count)
    excluded = [u | grow(_dist2(f, med) > thr) for f, u in zip(frames, unstable, strict=True)]
    med, used = masked_temporal_median(frames, excluded, min_count=min_count)
    mad, _ = masked_temporal_median([cv2.absdiff(f, med) for f in frames], excluded, min_count=min_count)
    return Background(med, _noise_var(mad, config), n, SOURCE_FOOTAGE, camera_shift_px=camera_shift(frames))


def camera_shift(frames: Sequence[np.ndarray], *, width: int = 320, max_pairs: int = 20, cells: int = 4) -> float:
    """Median global image shift (px, full resolution) between consecutive BGR or gray uint8 frames.

    For up to ``max_pairs`` pairs of consecutive frames spread over the sequence: corners of the first frame
    (reduced to at most ``width`` px wide, weak corners included) tracked into the second (pyramidal
    Lucas-Kanade); the median displacement per cell of a ``cells`` x ``cells`` grid, then the median over the
    cells. A walker covers a few cells however many corners he has, so a fixed camera gives ~0 px and a panning
    one its pan. 0 for fewer than 2 frames; nan when no pair has corners in 3 cells (a blank scene).
    """
    n = len(frames)
    if n < 2:
        return 0.0
    h, w = frames[0].shape[:2]
    scale = min(1.0, width / w)
    size = (max(16, round(w * scale)), max(16, round(h * scale)))

    def gray(f: np.ndarray) -> np.ndarray:
        g = cv2.cvtColor(f, cv2.COLOR_BGR2GRAY) if f.ndim == 3 else f
        return cv2.resize(g, size, interpolation=cv2.INTER_AREA) if scale < 1.0 else g

    starts = np.unique(np.round(np.linspace(0, n - 2, min(max_pairs, n - 1))).astype(int))
    shifts = []
    for t in starts:
        a, b = gray(frames[t]), gray(frames[t + 1])
        p = cv2.goodFeaturesToTrack(a, maxCorners=400, qualityLevel=0.001, minDistance=5)
        if p is None:
            continue
        q, status, _ = cv2.calcOpticalFlowPyrLK(a, b, p, None, winSize=(15, 15), maxLevel=3)
        ok = status.ravel() == 1
        pts, d = p.reshape(-1, 2)[ok], (q - p).reshape(-1, 2)[ok]
        cx = np.minimum((pts[:, 0] * cells / size[0]).astype(int), cells - 1)
        cy = np.minimum((pts[:, 1] * cells / size[1]).astype(int), cells - 1)
        cell = cy * cells + cx
        ids, counts = np.unique(cell, return_counts=True)
        per_cell = [np.median(d[cell == c], axis=0) for c in ids[counts >= 2]]
        if len(per_cell) >= 3:
            shifts.append(math.hypot(*np.median(np.asarray(per_cell), axis=0)))
    return float(np.median(shifts)) / scale if shifts else math.nan


class RollingBackground:
    """The median of a ring buffer of frames, one every ``rolling_period`` frames (see the module docstring)."""

    def __init__(self, config: SegmenterConfig = SegmenterConfig()) -> None:
        self.config = config
        self.buffer: deque[np.ndarray] = deque(maxlen=config.rolling_frames)
        self.seen = 0
        self.background: Background | None = None

    def update(self, frame: np.ndarray) -> bool:
        """Offer a BGR uint8 frame; returns True when it entered the buffer and the background was recomputed."""
        take = self.seen % self.config.rolling_period == 0
        self.seen += 1
        if not take:
            return False
        self.buffer.append(frame.copy())
        frames = list(self.buffer)
        med = temporal_median(frames)
        mad = temporal_median([cv2.absdiff(f, med) for f in frames]) if len(frames) > 2 else np.zeros_like(med)
        self.background = Background(med, _noise_var(mad, self.config), len(frames), SOURCE_ROLLING)
        return True


# ---------------------------------------------------------------------------------------------------------------
# Per frame


def estimate_gain(frame: np.ndarray, background: Background, config: SegmenterConfig = SegmenterConfig(),
                  *, initial: np.ndarray | None = None) -> np.ndarray:
    """Per-channel gain ``g`` (3,) with ``frame ~ g * background`` from high-confidence background pixels.

    First the median of ``frame / background`` over a grid of pixels that are neither dark nor saturated,
    then the median over those matching ``g * background`` within ``gain_confident_fraction`` of the
    foreground threshold (one iteration). ``initial`` (or 1) is returned when too few pixels qualify.
    """
    s = config.gain_sample_px
    f = np.ascontiguousarray(frame[::s, ::s].reshape(-1, 3).T, dtype=np.float32)
    b, v, ok = background.grid(s)
    fallback = np.ones(3, np.float32) if initial is None else np.asarray(initial, np.float32)
    ok = ok & (f.min(axis=0) > _GAIN_DARK) & (f.max(axis=0) < _GAIN_BRIGHT)
    if np.count_nonzero(ok) < _GAIN_MIN_PIXELS:
        return fallback
    f, b, v = f[:, ok], b[:, ok], v[ok]
    ratio = f / b
    lo, hi = 1.0 / config.max_gain, config.max_gain
    g = np.clip(np.median(ratio, axis=1), lo, hi)
    d = f - g[:, None] * b
    conf = (d * d).sum(axis=0) < _frame_var(v, float(g.mean()), config) * np.float32(
        config.gain_confident_fraction * config.var_threshold)
    if np.count_nonzero(conf) >= _GAIN_MIN_PIXELS:
        g = np.clip(np.median(ratio[:, conf], axis=1), lo, hi)
    gain: np.ndarray = g.astype(np.float32)
    return gain


def classify(frame: np.ndarray, background: Background, config: SegmenterConfig = SegmenterConfig(), *,
             gain: np.ndarray | None = None) -> np.ndarray:
    """Labels (H, W) uint8 of a BGR uint8 frame: BACKGROUND (0), SHADOW (127) or FOREGROUND (255).

    ``gain`` (3,) scales the background first (saturating at 255; None = 1).
    """
    if gain is None:
        g, mu = 1.0, background.mean
    else:
        g = float(np.mean(gain))
        lut = np.clip(np.rint(_LEVELS[:, None] * np.asarray(gain, np.float32)[None, :]), 0, 255).astype(np.uint8)
        mu = cv2.LUT(background.mean, lut.reshape(256, 1, 3))
    d = cv2.absdiff(frame, mu)
    dist2 = cv2.transform(cv2.LUT(d, _SQUARES), _ONES_1X3)
    thr = _frame_var(background.var, g, config) * np.float32(config.var_threshold)
    fg = dist2 > thr
    labels = fg.astype(np.uint8) * np.uint8(FOREGROUND)
    if config.detect_shadows:
        idx = np.flatnonzero(fg)
        if idx.size:
            # (3, N) gathers from the channel planes: much faster than gathering (N, 3) pixel rows.
            fs = np.stack([p.ravel()[idx] for p in cv2.split(frame)]).astype(np.float32)
            ms = np.stack([p.ravel()[idx] for p in cv2.split(mu)]).astype(np.float32)
            a = (fs * ms).sum(axis=0) / np.maximum((ms * ms).sum(axis=0), 1e-6)
            r = fs - a * ms
            shadow = (a >= config.shadow_threshold) & (a < 1.0) & ((r * r).sum(axis=0) < thr.ravel()[idx] * a * a)
            labels.ravel()[idx[shadow]] = SHADOW
    return labels


@dataclass
class Selection:
    """What :func:`select_person` kept and dropped."""

    #: Pixels of the kept blobs.
    area: int = 0
    #: Bounding box (x0, y0, x1, y1) of the kept blobs, exclusive ends; None when nothing was kept.
    bbox: tuple[int, int, int, int] | None = None
    #: Dropped components that are person-sized themselves (a second mover, a ghost).
    other_person_sized: int = 0
    #: Components of the (cleaned) foreground.
    components: int = 0


def select_person(mask: np.ndarray, config: SegmenterConfig = SegmenterConfig()) -> tuple[np.ndarray, Selection]:
    """The person's blob(s) of a (H, W) bool mask (step 5 of the module docstring) and what was kept and dropped."""
    m = np.asarray(mask).astype(np.uint8)
    h, w = m.shape
    n, labels, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
    sel = Selection(components=n - 1)
    if n <= 1:
        return np.zeros((h, w), dtype=bool), sel
    areas = stats[1:, cv2.CC_STAT_AREA]
    big = int(np.argmax(areas)) + 1
    big_area = int(stats[big, cv2.CC_STAT_AREA])
    person_min = PERSON_MIN_FRACTION * h * w
    if big_area < config.min_area_fraction * h * w:
        sel.other_person_sized = int((areas >= person_min).sum())
        return np.zeros((h, w), dtype=bool), sel
    x0, y0, bw, bh = (int(stats[big, k]) for k in (cv2.CC_STAT_LEFT, cv2.CC_STAT_TOP, cv2.CC_STAT_WIDTH,
                                                    cv2.CC_STAT_HEIGHT))
    ux0, uy0, ux1, uy1 = x0, y0, x0 + bw, y0 + bh
    margin = config.part_margin_fraction * bh
    gap = config.band_gap_fraction * bh
    keep = np.zeros(n, dtype=bool)
    keep[big] = True
    cand = [i for i in range(1, n) if i != big and stats[i, cv2.CC_STAT_AREA] >= config.part_area_fraction * big_area]
    changed = True
    while changed:
        changed = False
        for i in cand:
            if keep[i]:
                continue
            a0, b0 = int(stats[i, cv2.CC_STAT_LEFT]), int(stats[i, cv2.CC_STAT_TOP])
            a1, b1 = a0 + int(stats[i, cv2.CC_STAT_WIDTH]), b0 + int(stats[i, cv2.CC_STAT_HEIGHT])
            near = a0 < ux1 + margin and a1 > ux0 - margin and b0 < uy1 + margin and b1 > uy0 - margin
            in_band = (stats[i, cv2.CC_STAT_AREA] >= config.band_area_fraction * big_area
                       and ux0 <= (a0 + a1) / 2 <= ux1 and max(uy0 - b1, b0 - uy1) <= gap)
            if near or in_band:
                keep[i] = True
                ux0, uy0, ux1, uy1 = min(ux0, a0), min(uy0, b0), max(ux1, a1), max(uy1, b1)
                changed = True
    sel.area = int(areas[keep[1:]].sum())
    sel.bbox = (ux0, uy0, ux1, uy1)
    sel.other_person_sized = int(((areas >= person_min) & ~keep[1:]).sum())
    return keep[labels], sel


def clean_mask(foreground: np.ndarray, config: SegmenterConfig = SegmenterConfig(), *,
               selection: list[Selection] | None = None) -> np.ndarray:
    """Morphology, person blob selection and hole filling (steps 4-6 of the module docstring).

    Parameters
    ----------
    foreground : (H, W) bool or uint8 array
        Raw foreground (non-zero = foreground; shadows already removed).
    config : SegmenterConfig
        Uses ``open_px``, ``close_px``, the blob selection fractions and ``max_hole_fraction``.
    selection : list, optional
        When given, the :class:`Selection` of the person's blobs is appended to it.

    Returns
    -------
    (H, W) bool array: the person (all False when no blob is large enough).
    """
    fg = np.asarray(foreground)
    if fg.ndim != 2:
        msg = f'foreground must have shape (H, W), got {fg.shape}'
        raise ValueError(msg)
    m = (fg != 0).astype(np.uint8)
    k = _kernel(config.open_px)
    if k is not None:
        m = cv2.morphologyEx(m, cv2.MORPH_OPEN, k)
    k = _kernel(config.close_px)
    if k is not None:
        # Pad so the closing does not glue the blob to the image border nor erode it there.
        pad = config.close_px
        m = cv2.morphologyEx(cv2.copyMakeBorder(m, pad, pad, pad, pad, cv2.BORDER_REPLICATE), cv2.MORPH_CLOSE, k)
        m = m[pad:-pad, pad:-pad]
    mask, sel = select_person(m, config)
    if selection is not None:
        selection.append(sel)
    if not mask.any():
        return mask
    return fill_holes(mask, max_fraction=config.max_hole_fraction)


def fill_holes(mask: np.ndarray, *, max_fraction: float = 1.0) -> np.ndarray:
    """Fill the holes (background not connected to the border) of a (H, W) bool mask.

    Only holes of at most ``max_fraction`` of the mask's area are filled. Returns a new bool array.
    """
    m = np.asarray(mask, dtype=bool)
    if max_fraction <= 0 or not m.any():
        return m.copy()
    # Holes lie inside the mask's bounding box: label the background of the box, padded by one pixel of
    # background all round; the component touching the padding is the outside.
    rows, cols = np.flatnonzero(m.any(axis=1)), np.flatnonzero(m.any(axis=0))
    r0, r1, c0, c1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
    bg = np.pad(~m[r0:r1, c0:c1], 1, constant_values=True).astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(bg, connectivity=4)
    outside = labels[0, 0]
    limit = max_fraction * m.sum()
    holes = np.zeros(n, dtype=bool)
    for i in range(1, n):
        if i != outside and stats[i, cv2.CC_STAT_AREA] <= limit:
            holes[i] = True
    out = m.copy()
    out[r0:r1, c0:c1] |= holes[labels[1:-1, 1:-1]]
    return out


class Segmenter:
    """Person masks from a static camera's frames (see the module docstring).

    Parameters
    ----------
    config : SegmenterConfig
        The parameters.

    Notes
    -----
    Deterministic: the masks depend only on the configuration, the background given (clip or footage) and
    the sequence of frames. Frames are (H, W, 3) BGR or (H, W) gray uint8 (gray is treated as BGR with equal
    channels). Without :meth:`learn_background` or :meth:`background_from_footage` the background is rolling.
    """

    def __init__(self, config: SegmenterConfig = SegmenterConfig()) -> None:
        self.config = config
        self.reset()

    def reset(self) -> None:
        """Forget the background (learned or rolling)."""
        self.background: Background | None = None
        self._rolling: RollingBackground | None = None
        self._shape: tuple[int, int] | None = None
        #: Where the background comes from: SOURCE_NONE, SOURCE_CLIP, SOURCE_FOOTAGE or SOURCE_ROLLING.
        self.source = SOURCE_NONE
        #: Raw labels of the last frame (0 background, 127 shadow, 255 foreground); None before the first.
        self.last_labels: np.ndarray | None = None
        #: Per-channel (B, G, R) gain of the last frame against the background (1 without compensation).
        self.last_gain = np.ones(3, np.float32)
        #: What the blob selection kept and dropped in the last frame.
        self.last_selection = Selection()

    @property
    def background_frames(self) -> int:
        """Frames the current background was built from (0 before any)."""
        return self.background.frames if self.background is not None else 0

    @property
    def frozen(self) -> bool:
        """True when the background was built from a clip or the footage and is no longer updated."""
        return self.source in (SOURCE_CLIP, SOURCE_FOOTAGE)

    def _prepare(self, image: np.ndarray) -> np.ndarray:
        a = _as_bgr(image)
        if self.config.blur_px > 1:
            a = cv2.GaussianBlur(a, (self.config.blur_px, self.config.blur_px), 0)
        return a

    def _collect(self, frames: Iterable[np.ndarray], what: str) -> list[np.ndarray]:
        out = []
        shape = None
        for n, frame in enumerate(frames):
            a = self._prepare(frame)
            if shape is None:
                shape = a.shape[:2]
            elif a.shape[:2] != shape:
                msg = f'{what} frame {n} is {a.shape[1]}x{a.shape[0]}, frame 0 is {shape[1]}x{shape[0]}'
                raise ValueError(msg)
            out.append(a)
        if not out:
            msg = f'the {what} clip has no frames'
            raise ValueError(msg)
        return out

    def learn_background(self, frames: Iterable[np.ndarray]) -> int:
        """Learn the background from frames of the empty scene (replacing any); returns their number.

        Raises ValueError for no frames or frames of different sizes.
        """
        frames = self._collect(frames, 'background')
        self.reset()
        self.background = background_from_empty_clip(frames, self.config)
        self._shape = self.background.shape
        self.source = SOURCE_CLIP
        return len(frames)

    def background_from_footage(self, frames: Iterable[np.ndarray]) -> int:
        """Build the background from the footage to segment itself (replacing any); returns the frames used.

        Raises ValueError for no frames or frames of different sizes.
        """
        frames = self._collect(frames, 'footage')
        self.reset()
        self.background = background_from_footage(frames, self.config)
        self._shape = self.background.shape
        self.source = SOURCE_FOOTAGE
        return self.background.frames

    def step(self, image: np.ndarray) -> np.ndarray:
        """Segment one frame.

        Parameters
        ----------
        image : (H, W, 3) BGR or (H, W) gray uint8 array

        Returns
        -------
        (H, W) bool array: True on the person.

        Raises
        ------
        ValueError
            For a bad dtype/shape, or a size other than the learned background's. A rolling background
            restarts instead when the size changes.
        """
        a = self._prepare(image)
        shape = a.shape[:2]
        if self._shape is not None and shape != self._shape:
            if self.frozen:
                msg = (f'image is {shape[1]}x{shape[0]} but the background model is '
                       f'{self._shape[1]}x{self._shape[0]}')
                raise ValueError(msg)
            self.reset()
        if not self.frozen:
            if self._rolling is None:
                self._rolling = RollingBackground(self.config)
                self._shape = shape
                self.source = SOURCE_ROLLING
            if self._rolling.update(a):
                self.background = self._rolling.background
        bg = self.background
        if bg is None:  # not reachable: a frozen source has a background, a rolling one took this frame
            msg = 'no background to segment against'
            raise RuntimeError(msg)
        gain = None
        if self.config.compensate_gain:
            gain = estimate_gain(a, bg, self.config, initial=self.last_gain)
            self.last_gain = gain
        labels = classify(a, bg, self.config, gain=gain)
        self.last_labels = labels
        selection: list[Selection] = []
        mask = clean_mask(labels == FOREGROUND, self.config, selection=selection)
        self.last_selection = selection[0]
        return mask


# ---------------------------------------------------------------------------------------------------------------
# Quality


@dataclass
class MaskQuality:
    """Accumulates how plausible a set of person masks looks (see the module docstring)."""

    frames: int = 0
    #: Frames with a non-empty mask.
    with_mask: int = 0
    #: Frames whose mask is exactly one person-sized blob (and nothing else person-sized was dropped).
    one_person: int = 0
    #: Sum over the frames with a mask of the mask area as a fraction of the frame.
    area_sum: float = 0.0
    #: Frames with a mask covering more than PERSON_MAX_FRACTION of the frame.
    too_large: int = 0
    #: Frames with a mask smaller than PERSON_MIN_FRACTION of the frame.
    too_small: int = 0
    #: Frames in which another person-sized blob was dropped (a second mover, a ghost).
    with_other_blob: int = 0

    def add(self, mask: np.ndarray, selection: Selection | None = None) -> None:
        """Count one frame's (H, W) bool mask; ``selection`` = what the segmenter dropped (else from the mask)."""
        m = np.asarray(mask, dtype=bool)
        h, w = m.shape
        if selection is None:
            _, selection = select_person(m, SegmenterConfig(part_area_fraction=0.0, band_area_fraction=0.0))
        self.frames += 1
        area = int(m.sum())
        if area == 0:
            return
        frac = area / (h * w)
        self.with_mask += 1
        self.area_sum += frac
        if frac > PERSON_MAX_FRACTION:
            self.too_large += 1
        elif frac < PERSON_MIN_FRACTION:
            self.too_small += 1
        elif selection.other_person_sized > 0:
            self.with_other_blob += 1
        else:
            self.one_person += 1

    @property
    def mean_area_fraction(self) -> float:
        """Mean mask area over the frames with a mask, as a fraction of the frame (0 when none)."""
        return self.area_sum / self.with_mask if self.with_mask else 0.0

    @property
    def one_person_fraction(self) -> float:
        """Fraction of the frames with a mask that are one person-sized blob (0 when none)."""
        return self.one_person / self.with_mask if self.with_mask else 0.0

    def lines(self) -> list[str]:
        pct = 100 * self.one_person / self.frames if self.frames else 0.0
        return [f'{self.with_mask}/{self.frames} frames with a person, mean mask area '
                f'{100 * self.mean_area_fraction:.1f} % of the frame',
                f'one person-sized blob in {self.one_person}/{self.frames} frames ({pct:.0f} %; '
                f'{100 * self.one_person_fraction:.0f} % of the frames with a mask)']

    def warnings(self, *, source: str = SOURCE_CLIP, camera_shift_px: float | None = None) -> list[str]:
        """What looks wrong, then (last item, starting ``'what to try: '``) what to do; empty when plausible.

        ``source``: where the masks came from: SOURCE_CLIP (background from an empty-scene clip),
        SOURCE_FOOTAGE (built from the footage), SOURCE_ROLLING, or MASK_FILES (the user's masks);
        ``camera_shift_px``: :attr:`Background.camera_shift_px` of a background built from the footage.
        """
        if self.frames == 0:
            return []
        problems = []
        moving = source != MASK_FILES and camera_shift_px is not None and camera_shift_px > WARN_CAMERA_SHIFT_PX
        if moving:
            problems.append(f'the camera seems to move (the image shifts by {camera_shift_px:.1f} px between frames)')
        if self.with_mask == 0:
            problems.append(f'none of the {self.frames} frames has a person in its mask')
        else:
            if self.mean_area_fraction > WARN_MEAN_AREA_FRACTION:
                problems.append(f'the masks cover {100 * self.mean_area_fraction:.0f} % of the frame on average (a '
                                f'person rarely covers more than {100 * WARN_MEAN_AREA_FRACTION:.0f} %)')
            if self.one_person_fraction < WARN_ONE_PERSON_FRACTION:
                why = [f'{n} {what}' for n, what in (
                    (self.too_large, 'larger than a person'), (self.too_small, 'smaller than a person'),
                    (self.with_other_blob, 'with a second person-sized blob: another mover, or a ghost of the '
                                           'person in the background')) if n]
                problems.append(f'only {self.one_person} of the {self.with_mask} frames with a mask '
                                f'({100 * self.one_person_fraction:.0f} %) hold one person-sized blob'
                                + (f' ({"; ".join(why)})' if why else ''))
        if not problems:
            return []
        if source == MASK_FILES:
            advice = ('check the mask files (non-zero = person, one PNG per frame, matched by name, else by sorted '
                      'order)')
        elif moving:
            advice = 'background subtraction needs a static camera: give masks with --masks'
        elif source == SOURCE_CLIP:
            advice = ('the --background clip must show the same place from the same camera position (its exposure '
                      'and white balance may differ); or leave --background out to build the background from the '
                      'footage itself; or give masks with --masks')
        else:
            advice = ('a background built from the footage fails where the person stands still for most of the clip '
                      'or the camera moves: give --background with a clip of the empty scene from the same camera '
                      'position, or masks with --masks')
        return [*problems, f'what to try: {advice}']


def read_video(path: str | Path, *, max_frames: int | None = None) -> list[np.ndarray]:
    """All frames (BGR uint8) of a video file that ``cv2.VideoCapture`` can read.

    Raises ImageError (reason ``unreadable``) when the file is missing or cannot be decoded, and
    (reason ``empty``) when it decodes to no frames.
    """
    p = Path(path)
    if not p.is_file():
        raise ImageError('unreadable', f'video {p} does not exist or is not a file')
    cap = cv2.VideoCapture(str(p))
    try:
        if not cap.isOpened():
            raise ImageError('unreadable', f'cannot open video {p} (not a video OpenCV can decode)')
        frames: list[np.ndarray] = []
        while max_frames is None or len(frames) < max_frames:
            ok, frame = cap.read()
            if not ok:
                break
            frames.append(frame)
    finally:
        cap.release()
    if not frames:
        raise ImageError('empty', f'video {p} has no frames')
    return frames
