"""Person segmentation by background subtraction (OpenCV MOG2 / KNN), shadow removal and blob clean-up.

Per frame (:meth:`Segmenter.step`):

1. **Background model**: OpenCV's own subtractor (``cv2.createBackgroundSubtractorMOG2`` or
   ``cv2.createBackgroundSubtractorKNN``) labels each pixel background (0), shadow (127) or
   foreground (255). Two regimes:

   - *learned background* (:meth:`Segmenter.learn_background`, e.g. CASIA-B's empty-room clip
     ``001-bkgrd-090.avi``): the model is learned from the empty scene with
     ``background_learning_rate`` (-1 = OpenCV's automatic ``1 / min(2 n, history)`` at frame n)
     and then **frozen** (learning rate 0 while the person is in view) when ``freeze_background`` is
     set, so a person who slows down or stands is never absorbed into the background;
   - *running model* (no clip): updated on every frame with ``learning_rate``. The first frame
     initialises it, so whatever is in it is background at first: a person present in frame 0 leaves
     a "ghost", and a person standing still is absorbed, after about ``ln(0.9) / ln(1 - rate)``
     frames (MOG2's background ratio is 0.9): 35 frames at the default 0.003. Measured on the ten
     CASIA-B 001 walks (no clip; frames with > 1500 px of person), the masks agree with the
     learned-background ones at mean IoU 0.95-0.96 for rates 0.002-0.005 (worst frame 0.88), 0.91-0.93
     at 0.01, 0.66-0.76 at 0.02; OpenCV's automatic rate gives 0.92-0.95 but down to 0.72 on single
     frames, its early rate being high. Only for a **static camera**: under a
     panning camera (DAVIS lucia) the whole background moves and the mask is the moving background,
     not the person (IoU with the hand masks 0.05 for MOG2 and KNN alike).

2. **Shadows**: pixels labelled shadow (darker than the model by a factor in
   ``[shadow_threshold, 1)`` with the same chromaticity; ``detect_shadows``) are background. On
   CASIA-B the walker darkens a wide halo of wall and floor around himself (and his reflection on the
   floor below the feet); without this step the feet region of the mask is meaningless.
3. **Morphology**: an opening with an elliptical ``open_px`` kernel removes speckle noise (XviD block
   artefacts), then a closing with ``close_px`` joins parts split by thin gaps (collar, belt, a hand
   over a similar-coloured wall).
4. **Person blob(s)**: connected components (8-connected). The largest is the person if its area is
   at least ``min_area_fraction`` of the image (else the mask is empty: nobody in view). Other
   components are kept too when they are at least ``part_area_fraction`` of the largest and their
   bounding box comes within ``part_margin_fraction`` x (the largest's height) of the largest's
   bounding box: the parts of one person that the closing did not join (a head above a white collar,
   feet cut off at thin ankles, a carried bag). Everything else (other movers, noise, lighting
   changes away from the person) is dropped. One person per image is assumed.
5. **Holes**: holes of the kept mask (background regions not connected to the image border) of at
   most ``max_hole_fraction`` of the mask's area are filled (parts of the clothing that match the
   background); larger holes (a real gap, e.g. between an arm touching the hip and the body) stay.

Measured (no ground truth exists for CASIA-B here; checked by eye on all ten walks of subject 001):
with the empty-room clip the silhouettes are clean, feet and head included, no halo; KNN agrees with
MOG2 at mean IoU 0.93 (it marks parts of the rear trouser leg as shadow), so MOG2 is the default.
Steps 3-5 applied to the DAVIS lucia hand masks leave them at mean IoU 0.98 (worst 0.95: feet
separated from the dress at thin ankles are kept, the gaps between the legs partly closed).
About 2.5-4 ms per 320x240 frame and 18 ms per 854x480 frame (MOG2, on a loaded 2-CPU machine).

No rclpy, no messages. :func:`read_video` is the one I/O helper (used by the node and ``import``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from gait_common.config import check_int as _check_int
from gait_common.errors import ConfigError, ImageError

#: Background subtraction methods.
METHOD_MOG2 = 'mog2'
METHOD_KNN = 'knn'
METHODS = (METHOD_MOG2, METHOD_KNN)

#: "Frozen" learning rate of KNN. OpenCV's KNN turns the rate into sample-update periods
#: ``log(0.7) / log(1 - rate)`` (int), which for rate 0 is -inf cast to int: it then updates on every
#: frame and absorbs a still person. 1e-8 gives periods of 3.6e7..2.3e8 frames (within int): no update.
_KNN_FROZEN_RATE = 1e-8

#: Labels of OpenCV's subtractors.
_FOREGROUND = 255
_SHADOW = 127


def _check_float(name: str, value, lo: float, hi: float, *, lo_open: bool = False, hi_open: bool = False) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ConfigError(f'{name} must be a number, got {value!r}')
    ok = math.isfinite(value) and (value > lo if lo_open else value >= lo) and (value < hi if hi_open else value <= hi)
    if not ok:
        rng = f'{"(" if lo_open else "["}{lo}, {hi}{")" if hi_open else "]"}'
        raise ConfigError(f'{name} must be finite and in {rng}, got {value}')


def _check_bool(name: str, value) -> None:
    if not isinstance(value, (bool, np.bool_)):
        raise ConfigError(f'{name} must be a bool, got {value!r}')


def _check_rate(name: str, value) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ConfigError(f'{name} must be a number, got {value!r}')
    if not (value == -1 or (math.isfinite(value) and 0.0 <= value <= 1.0)):
        raise ConfigError(f'{name} must be -1 (automatic) or in [0, 1], got {value}')


def _check_kernel(name: str, value) -> None:
    _check_int(name, value, 0, 99)
    if value > 1 and value % 2 != 1:
        raise ConfigError(f'{name} must be 0, 1 or odd, got {value}')


@dataclass(frozen=True)
class SegmenterConfig:
    """Parameters of :class:`Segmenter` (pixel sizes in image pixels).

    Parameters
    ----------
    method : str
        ``'mog2'`` (Zivkovic's Gaussian mixture, ``cv2.createBackgroundSubtractorMOG2``) or ``'knn'``
        (``cv2.createBackgroundSubtractorKNN``).
    history : int
        Frames of history of the model (OpenCV's ``history``).
    var_threshold : float
        MOG2: squared Mahalanobis distance above which a pixel is foreground (OpenCV default 16).
    knn_dist2_threshold : float
        KNN: squared distance (gray levels^2) to the nearest samples above which a pixel is
        foreground (OpenCV default 400).
    detect_shadows : bool
        Label shadows and treat them as background.
    shadow_threshold : float
        A pixel darker than the model by a factor in ``[shadow_threshold, 1)`` (same chromaticity) is
        shadow (OpenCV's ``tau``, default 0.5).
    learning_rate : float
        Learning rate of the running model (no background clip, or ``freeze_background`` off);
        -1 = OpenCV's automatic rate ``1 / min(2 n, history)`` at frame n (see the module docstring).
    background_learning_rate : float
        Learning rate while learning from an empty-scene clip (-1 = OpenCV's automatic rate).
    freeze_background : bool
        After :meth:`Segmenter.learn_background`, stop learning (rate 0) so the person is never
        absorbed; off = keep learning with ``learning_rate`` from the learned model.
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
        ... and their bounding box is within this fraction of the largest's height of the largest's
        bounding box (scales with the person: feet cut off at thin ankles, a head above a collar).
    max_hole_fraction : float
        Holes of at most this fraction of the mask's area are filled (0 = none, 1 = all).
    """

    method: str = METHOD_MOG2
    history: int = 500
    var_threshold: float = 16.0
    knn_dist2_threshold: float = 400.0
    detect_shadows: bool = True
    shadow_threshold: float = 0.5
    learning_rate: float = 0.003
    background_learning_rate: float = -1.0
    freeze_background: bool = True
    blur_px: int = 0
    open_px: int = 3
    close_px: int = 7
    min_area_fraction: float = 0.002
    part_area_fraction: float = 0.005
    part_margin_fraction: float = 0.1
    max_hole_fraction: float = 0.1

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ConfigError(f'method must be one of {", ".join(METHODS)}, got {self.method!r}')
        _check_int('history', self.history, 1, 1_000_000)
        _check_float('var_threshold', self.var_threshold, 0.0, 1e6, lo_open=True)
        _check_float('knn_dist2_threshold', self.knn_dist2_threshold, 0.0, 1e7, lo_open=True)
        _check_bool('detect_shadows', self.detect_shadows)
        _check_float('shadow_threshold', self.shadow_threshold, 0.0, 1.0, lo_open=True, hi_open=True)
        _check_rate('learning_rate', self.learning_rate)
        _check_rate('background_learning_rate', self.background_learning_rate)
        _check_bool('freeze_background', self.freeze_background)
        _check_kernel('blur_px', self.blur_px)
        _check_kernel('open_px', self.open_px)
        _check_kernel('close_px', self.close_px)
        _check_float('min_area_fraction', self.min_area_fraction, 0.0, 1.0)
        _check_float('part_area_fraction', self.part_area_fraction, 0.0, 1.0)
        _check_float('part_margin_fraction', self.part_margin_fraction, 0.0, 10.0)
        _check_float('max_hole_fraction', self.max_hole_fraction, 0.0, 1.0)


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


def clean_mask(foreground: np.ndarray, config: SegmenterConfig = SegmenterConfig()) -> np.ndarray:
    """Morphology, person blob selection and hole filling (steps 3-5 of the module docstring).

    Parameters
    ----------
    foreground : (H, W) bool or uint8 array
        Raw foreground (non-zero = foreground; shadows already removed).
    config : SegmenterConfig
        Uses ``open_px``, ``close_px``, ``min_area_fraction``, ``part_area_fraction``,
        ``part_margin_fraction`` and ``max_hole_fraction``.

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
    n, labels, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
    h, w = m.shape
    if n <= 1:
        return np.zeros((h, w), dtype=bool)
    areas = stats[1:, cv2.CC_STAT_AREA]
    big = int(np.argmax(areas)) + 1
    if stats[big, cv2.CC_STAT_AREA] < config.min_area_fraction * h * w:
        return np.zeros((h, w), dtype=bool)
    x0, y0 = stats[big, cv2.CC_STAT_LEFT], stats[big, cv2.CC_STAT_TOP]
    x1, y1 = x0 + stats[big, cv2.CC_STAT_WIDTH], y0 + stats[big, cv2.CC_STAT_HEIGHT]
    g = config.part_margin_fraction * (y1 - y0)
    keep = np.zeros(n, dtype=bool)
    keep[big] = True
    for i in range(1, n):
        if i == big or stats[i, cv2.CC_STAT_AREA] < config.part_area_fraction * stats[big, cv2.CC_STAT_AREA]:
            continue
        a0, b0 = stats[i, cv2.CC_STAT_LEFT], stats[i, cv2.CC_STAT_TOP]
        a1, b1 = a0 + stats[i, cv2.CC_STAT_WIDTH], b0 + stats[i, cv2.CC_STAT_HEIGHT]
        if a0 < x1 + g and a1 > x0 - g and b0 < y1 + g and b1 > y0 - g:
            keep[i] = True
    mask = keep[labels]
    return fill_holes(mask, max_fraction=config.max_hole_fraction)


def fill_holes(mask: np.ndarray, *, max_fraction: float = 1.0) -> np.ndarray:
    """Fill the holes (background not connected to the border) of a (H, W) bool mask.

    Only holes of at most ``max_fraction`` of the mask's area are filled. Returns a new bool array.
    """
    m = np.asarray(mask, dtype=bool)
    if max_fraction <= 0 or not m.any():
        return m.copy()
    # Background components of the padded mask; the one touching the padding is the outside.
    bg = np.pad(~m, 1, constant_values=True).astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(bg, connectivity=4)
    outside = labels[0, 0]
    limit = max_fraction * m.sum()
    holes = np.zeros(n, dtype=bool)
    for i in range(1, n):
        if i != outside and stats[i, cv2.CC_STAT_AREA] <= limit:
            holes[i] = True
    return m | holes[labels[1:-1, 1:-1]]


class Segmenter:
    """Person masks from a static camera's frames (see the module docstring).

    Parameters
    ----------
    config : SegmenterConfig
        The parameters.

    Notes
    -----
    Deterministic: the masks depend only on the configuration, the background clip and the sequence of
    frames. Frames are (H, W, 3) BGR or (H, W) gray uint8 (gray is treated as BGR with equal channels).
    """

    def __init__(self, config: SegmenterConfig = SegmenterConfig()) -> None:
        self.config = config
        self.reset()

    def reset(self) -> None:
        """Forget the model (learned background included)."""
        c = self.config
        if c.method == METHOD_MOG2:
            model = cv2.createBackgroundSubtractorMOG2(history=c.history, varThreshold=c.var_threshold,
                                                       detectShadows=c.detect_shadows)
        else:
            model = cv2.createBackgroundSubtractorKNN(history=c.history, dist2Threshold=c.knn_dist2_threshold,
                                                      detectShadows=c.detect_shadows)
        model.setShadowThreshold(c.shadow_threshold)
        self._model = model

        self._shape: tuple[int, int] | None = None
        #: Frames the background was learned from (0 = running model).
        self.background_frames = 0
        #: Raw labels of the last frame (0 background, 127 shadow, 255 foreground); None before the first.
        self.last_labels: np.ndarray | None = None

    def _rate(self, rate: float) -> float:
        return _KNN_FROZEN_RATE if rate == 0 and self.config.method == METHOD_KNN else rate

    @property
    def frozen(self) -> bool:
        """True when the model was learned from a background clip and is no longer updated."""
        return self.background_frames > 0 and self.config.freeze_background

    def _prepare(self, image: np.ndarray) -> np.ndarray:
        a = _as_bgr(image)
        if self.config.blur_px > 1:
            a = cv2.GaussianBlur(a, (self.config.blur_px, self.config.blur_px), 0)
        return a

    def _check_shape(self, shape: tuple[int, int], what: str) -> None:
        if self._shape is None:
            self._shape = shape
        elif shape != self._shape:
            msg = (f'{what} is {shape[1]}x{shape[0]} but the background model is '
                   f'{self._shape[1]}x{self._shape[0]}')
            raise ValueError(msg)

    def learn_background(self, frames: Iterable[np.ndarray]) -> int:
        """Learn the background from frames of the empty scene (replacing any model); returns their number.

        Raises ValueError for no frames or frames of different sizes.
        """
        self.reset()
        n = 0
        for frame in frames:
            a = self._prepare(frame)
            self._check_shape(a.shape[:2], f'background frame {n}')
            self._model.apply(a, learningRate=self._rate(self.config.background_learning_rate))
            n += 1
        if n == 0:
            msg = 'the background clip has no frames'
            raise ValueError(msg)
        self.background_frames = n
        return n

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
            For a bad dtype/shape, or a size other than the learned background's. A running model
            (no background clip) restarts instead when the size changes.
        """
        a = self._prepare(image)
        shape = a.shape[:2]
        if self._shape is not None and shape != self._shape and self.background_frames == 0:
            self.reset()
        self._check_shape(shape, 'image')
        rate = self._rate(0.0 if self.frozen else self.config.learning_rate)
        labels = self._model.apply(a, learningRate=rate)
        self.last_labels = labels
        return clean_mask(labels == _FOREGROUND, self.config)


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
        frames = []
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
