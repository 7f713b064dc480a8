"""Corner selection, KLT tracking, camera-motion compensation and the head/shoulder trajectory (Sappa 2005 s3.2).

Per frame (:meth:`FeatureTracker.step`):

1. **Track** the live points from the previous frame with pyramidal Lucas-Kanade
   (``cv2.calcOpticalFlowPyrLK``), keeping a point only if tracking it back lands within ``fb_max_px``
   of where it started (forward-backward check) and it stays inside the image.
2. **Stabilise** (``stabilize=True``): a homography current -> previous frame is fitted to the
   background points -- the tracks outside the dilated person mask, with ``cv2.findHomography``
   RANSAC (``ransac_px``) then a least-squares refit on the points well inside the band; without a
   mask, to all tracks with least-median-of-squares (the walker is a minority of outliers, which a
   pixel band cannot reject while the walker has moved less than it). The frame-to-frame
   homographies are chained into ``H`` = this frame -> the reference (first) frame. With too few
   background points, a degenerate fit, or a still background (median shift below ``still_px``),
   the frame-to-frame homography is the identity. Measured on a synthetic pan of (1.5, 0.4) px/frame
   over 100 frames: <= 0.13 px error at the image centre, <= 1.4 px at the corners.
3. **Static points**: a track whose stabilised position has moved less than ``static_px`` over the
   last ``static_frames`` frames is background (paper: "trajectories after removing static points").
4. **Re-detect** corners (away from the live tracks) when the live, non-static tracks on the person
   fall below ``redetect_fraction`` of their number ``static_frames`` frames after the last detection
   (when the new tracks' static/moving status is first known), or below ``redetect_min_tracks``: leg
   and arm points are lost after a few frames, head points survive. Detections are at least
   ``static_frames + 1`` frames apart. Background corners (outside the dilated mask) are topped up the
   same way for the camera-motion estimate.
5. **Head/shoulder trajectory**: the head tracks are the person tracks in the top ``head_fraction`` of
   the mask's bounding box (inside the mask, or in its dilation if not static). Without a mask: the
   previous head tracks while they live, else the topmost moving tracks (top ``head_fraction`` of the
   bounding box of the non-static tracks). ``mode='merge'`` (default; the paper's suggested
   improvement) gives, per frame, the median over the head tracks of their stabilised position minus
   a per-track offset fixed when the track joined the head set, so that tracks dying or being born do
   not make the trajectory jump. ``mode='single'`` follows one head track (the longest-lived, kept until
   it is lost, as in the paper), with the same offset on each hand-over.

Corner selection (paper s3.2.1). The image is normalised to [0, 1]; ``Ix, Iy`` are its convolutions
with the derivatives of a Gaussian of ``gradient_sigma_px``; ``G`` is the mean of
``[[Ix^2, IxIy], [IxIy, Iy^2]]`` over a ``window_px`` square; its smallest singular value (= smallest
eigenvalue, G being symmetric positive semi-definite) is the corner strength ``lambda_min`` in
(intensity/px)^2. A pixel is a corner when ``lambda_min`` exceeds the threshold at *all* pixels of the
``window_px`` window around it, and it is a local maximum of ``lambda_min``. On that scale the paper's
absolute sigma = 0.05 is never reached by real images (DAVIS lucia: 99.9th percentile of
``lambda_min`` 0.003; CASIA-B: 0.0006), and summing instead of averaging over the 5x5 window
(x25) still leaves almost no pixel above it, so the paper's value only makes sense as a *relative*
threshold: ``min_singular`` is a fraction of the best corner's strength in each tile's search region
(the largest window-minimum of ``lambda_min``), as in Shi-Tomasi/OpenCV's ``qualityLevel``, with an
absolute floor ``min_singular_abs``.

No rclpy, no messages; deterministic (the output depends only on the sequence of frames and masks).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from gait_common.errors import ConfigError
from gait_common.validate import choice, ranged, validate

#: Trajectory modes.
MODE_MERGE = 'merge'
MODE_SINGLE = 'single'


@dataclass(frozen=True)
class TrackerConfig:
    """Parameters of :class:`FeatureTracker` (all pixel sizes in image pixels).

    Parameters
    ----------
    gradient_sigma_px : float
        Scale of the Gaussian-derivative gradient filters.
    window_px : int
        Odd side of the window over which ``G`` is averaged and over which ``lambda_min`` must exceed
        the threshold at every pixel (paper: 5).
    min_singular : float
        Corner threshold on ``lambda_min`` as a fraction of the best corner's in the tile's search
        region (paper: 0.05; see the module docstring for why it is relative).
    min_singular_abs : float
        Absolute floor of the corner threshold ((intensity/px)^2, image in [0, 1]); keeps flat tiles
        from yielding noise corners.
    tiles : (int, int)
        Rows x columns of the regular tiling for homogeneous sampling (paper: 2 x 2).
    max_corners_per_tile : int
        Most corners selected in one tile at one detection.
    min_distance_px : float
        Least distance between two selected corners, and between a new corner and a live track.
    mask_dilate_px : int
        Dilation radius of the person mask that bounds person corners (0 = the mask itself).
    max_background_corners : int
        Corners detected outside the dilated mask for the camera-motion estimate (mask given and
        ``stabilize``); 0 disables them.
    background_min_distance_px : float
        Least distance between background corners.
    redetect_fraction : float
        Re-detect when the live person tracks fall below this fraction of their number after the
        last detection.
    redetect_min_tracks : int
        ... or below this number.
    klt_window_px : int
        Odd side of the Lucas-Kanade window. Measured on DAVIS lucia (854x480, panning): with the
        paper's 3x3, 133 live tracks on average and head tracks living 17 frames; 5: 191 / 21.5;
        9: 198 / 23.5; 15: 198 / 24.3; 21: 200 / 24.2. 15 is the default.
    klt_levels : int
        Pyramid levels above the base image (0 = no pyramid).
    klt_iterations : int
        Iteration limit of each Lucas-Kanade solve.
    fb_max_px : float
        Forward-backward error (px) above which a track is dropped.
    static_frames : int
        Number of frames over which a static track must stay within ``static_px``.
    static_px : float
        Largest stabilised displacement over ``static_frames`` frames of a static (background) track.
    stabilize : bool
        Estimate the camera motion (homography) from the background; False = identity.
    ransac_px : float
        RANSAC reprojection threshold of the homography (px).
    min_background_points : int
        Fewest background correspondences (and RANSAC inliers) for a homography; else identity.
    still_px : float
        When the median background shift between two frames is below this, the camera is taken as
        still and the frame-to-frame homography is the identity (avoids chaining tracking noise).
    head_fraction : float
        Top fraction of the person's bounding box that holds the head/shoulder tracks.
    mode : str
        ``'merge'`` (robust median over the head tracks) or ``'single'`` (one longest-lived track).
    max_height_px : int
        Working resolution: a taller image (and its mask) is area-downscaled to this height before
        tracking, and the outputs are scaled back to image pixels, so the cost stops growing with the
        resolution (0 = always the full resolution). The pixel parameters above apply at the working
        resolution.
    """

    gradient_sigma_px: float = ranged(1.0, 0.3, 10.0)
    window_px: int = ranged(5, 1, 31)
    min_singular: float = ranged(0.05, 0.0, 1.0)
    min_singular_abs: float = ranged(1e-5, 0.0)
    tiles: tuple[int, int] = ranged((2, 2), 1, 64)
    max_corners_per_tile: int = ranged(150, 1, 100000)
    min_distance_px: float = ranged(5.0, 0.0, 1000.0)
    mask_dilate_px: int = ranged(5, 0, 1000)
    max_background_corners: int = ranged(100, 0, 100000)
    background_min_distance_px: float = ranged(12.0, 0.0, 1000.0)
    redetect_fraction: float = ranged(0.7, 0.0, 1.0)
    redetect_min_tracks: int = ranged(20, 0, 100000)
    klt_window_px: int = ranged(15, 3, 101)
    klt_levels: int = ranged(3, 0, 8)
    klt_iterations: int = ranged(30, 1, 1000)
    fb_max_px: float = ranged(1.0, 0.0, lo_open=True)
    static_frames: int = ranged(4, 1, 1000)
    static_px: float = ranged(1.0, 0.0)
    stabilize: bool = True
    ransac_px: float = ranged(1.0, 0.0, lo_open=True)
    min_background_points: int = ranged(12, 4, 100000)
    still_px: float = ranged(0.1, 0.0)
    head_fraction: float = ranged(0.25, 0.0, 1.0, lo_open=True)
    mode: str = choice(MODE_MERGE, (MODE_MERGE, MODE_SINGLE))
    max_height_px: int = ranged(360, 0, 100000)

    def __post_init__(self) -> None:
        validate(self)
        for name in ('window_px', 'klt_window_px'):
            if getattr(self, name) % 2 != 1:
                msg = f'TrackerConfig.{name} must be odd, got {getattr(self, name)}'
                raise ConfigError(msg)
        if 0 < self.max_height_px < 64:
            msg = f'TrackerConfig.max_height_px must be 0 (full resolution) or >= 64, got {self.max_height_px}'
            raise ConfigError(msg)


@dataclass
class TrackerOutput:
    """What the tracker knows after one frame; arrays of length N (live tracks), in id order.

    Attributes
    ----------
    frame_index : int
        Frames processed since the last reset, 0-based.
    points : (N, 2) float32
        Track positions in this image (px; x = column, y = row).
    ids : (N,) int64
        Stable track ids (unique since construction, never reused).
    ages : (N,) int32
        Frames since each track was born (0 = detected in this frame).
    static : (N,) bool
        Background: static in the stabilised frame (excluded from the trajectory).
    head : (N,) bool
        Head/shoulder tracks merged into the trajectory point.
    homography : (3, 3) float64
        This image's pixels -> stabilised reference pixels (identity for a still camera).
    trajectory_xy : (2,) float64
        Head/shoulder trajectory point in stabilised px (y down); NaN when there is no head track.
    n_head : int
        Number of head tracks (``head.sum()``).
    """

    frame_index: int
    points: np.ndarray
    ids: np.ndarray
    ages: np.ndarray
    static: np.ndarray
    head: np.ndarray
    homography: np.ndarray
    trajectory_xy: np.ndarray
    n_head: int


# -- corner selection (pure functions) ----------------------------------------------------------------

def _gaussian_derivative_kernels(sigma: float) -> tuple[np.ndarray, np.ndarray]:
    r = max(1, int(math.ceil(3.0 * sigma)))
    x = np.arange(-r, r + 1, dtype=np.float64)
    g = np.exp(-0.5 * (x / sigma) ** 2)
    g /= g.sum()
    dg = -x / sigma**2 * g
    dg -= dg.mean()  # exact zero response to a constant
    dg /= -(x * dg).sum()  # unit response to a unit ramp
    return g.astype(np.float32), dg.astype(np.float32)


def corner_strength(image: np.ndarray, *, sigma: float = 1.0, window_px: int = 5) -> np.ndarray:
    """Smallest singular value of the gradient matrix G at every pixel.

    Parameters
    ----------
    image : (H, W) array
        Gray image; uint8 is normalised to [0, 1] (divided by 255), floats are used as they are.
    sigma : float, keyword-only
        Scale (px) of the Gaussian-derivative filters giving ``Ix, Iy``.
    window_px : int, keyword-only
        Side (px) of the square over which ``G`` is averaged.

    Returns
    -------
    (H, W) float32
        ``lambda_min(G)`` in (intensity/px)^2, >= 0.
    """
    img = np.asarray(image)
    if img.ndim != 2:
        raise ValueError(f'image must have shape (H, W), got {img.shape}')
    f = img.astype(np.float32) / 255.0 if img.dtype == np.uint8 else img.astype(np.float32)
    g, dg = _gaussian_derivative_kernels(sigma)
    ix = cv2.sepFilter2D(f, cv2.CV_32F, dg, g, borderType=cv2.BORDER_REFLECT)
    iy = cv2.sepFilter2D(f, cv2.CV_32F, g, dg, borderType=cv2.BORDER_REFLECT)
    k = (window_px, window_px)
    a = cv2.boxFilter(ix * ix, cv2.CV_32F, k, borderType=cv2.BORDER_REFLECT)
    b = cv2.boxFilter(ix * iy, cv2.CV_32F, k, borderType=cv2.BORDER_REFLECT)
    c = cv2.boxFilter(iy * iy, cv2.CV_32F, k, borderType=cv2.BORDER_REFLECT)
    lam = 0.5 * (a + c) - np.sqrt(0.25 * (a - c) ** 2 + b * b)
    strength: np.ndarray = np.maximum(lam, 0.0)
    return strength


def select_corners(strength: np.ndarray, region: np.ndarray | None = None, *, window_px: int = 5,
                   min_singular: float = 0.05, min_singular_abs: float = 1e-5,
                   tiles: tuple[int, int] = (2, 2), max_per_tile: int = 150, min_distance_px: float = 5.0,
                   exclude: np.ndarray | None = None) -> np.ndarray:
    """Pick corners from a :func:`corner_strength` map, tile by tile, strongest first.

    A pixel qualifies when the strength exceeds ``max(min_singular_abs, min_singular * best)`` at
    every pixel of its ``window_px`` window and it is a local (3x3) maximum; ``best`` is the largest
    window-minimum strength in the tile (inside ``region``), i.e. the strength the best corner of the
    tile reaches over its whole window. Within each tile at most ``max_per_tile`` are kept, no two (and none and an
    ``exclude`` point) closer than ``min_distance_px``.

    Parameters
    ----------
    strength : (H, W) float array
    region : (H, W) bool array, optional
        Where corners may be; the whole image if None.
    exclude : (M, 2) float array, optional
        Existing points (x, y) that new corners must keep away from.

    Returns
    -------
    (K, 2) float32
        Corners (x = column, y = row), tile by tile, strongest first in each tile.
    """
    s = np.asarray(strength, dtype=np.float32)
    if s.ndim != 2:
        raise ValueError(f'strength must have shape (H, W), got {s.shape}')
    h, w = s.shape
    if region is not None:
        region = np.asarray(region, dtype=bool)
        if region.shape != s.shape:
            raise ValueError(f'region must have shape {s.shape}, got {region.shape}')
    kernel = np.ones((window_px, window_px), np.uint8)
    eroded = cv2.erode(s, kernel, borderType=cv2.BORDER_REPLICATE)
    local_max = s >= cv2.dilate(s, np.ones((3, 3), np.uint8), borderType=cv2.BORDER_REPLICATE)
    cand = local_max & (s > 0)
    if region is not None:
        cand &= region
    r = max(0.0, float(min_distance_px))
    ri = int(math.ceil(r))
    blocked = np.zeros((h, w), dtype=bool)
    disk = None
    if ri > 0:
        yy, xx = np.mgrid[-ri:ri + 1, -ri:ri + 1]
        disk = (xx * xx + yy * yy) < r * r

    def block(x: int, y: int) -> None:
        if disk is None:
            blocked[y, x] = True
            return
        y0, y1, x0, x1 = y - ri, y + ri + 1, x - ri, x + ri + 1
        dy0, dx0 = max(0, -y0), max(0, -x0)
        dy1, dx1 = disk.shape[0] - max(0, y1 - h), disk.shape[1] - max(0, x1 - w)
        blocked[max(0, y0):min(h, y1), max(0, x0):min(w, x1)] |= disk[dy0:dy1, dx0:dx1]

    if exclude is not None and len(exclude):
        ex = np.asarray(exclude, dtype=np.float64).reshape(-1, 2)
        for x, y in np.rint(ex).astype(np.int64):
            if 0 <= x < w and 0 <= y < h:
                block(int(x), int(y))
    rows, cols = tiles
    out: list[tuple[float, float]] = []
    ys = np.linspace(0, h, rows + 1).round().astype(int)
    xs = np.linspace(0, w, cols + 1).round().astype(int)
    for ti in range(rows):
        for tj in range(cols):
            sl = (slice(ys[ti], ys[ti + 1]), slice(xs[tj], xs[tj + 1]))
            st = s[sl]
            reg = region[sl] if region is not None else None
            ev = eroded[sl]
            vals = ev[reg] if reg is not None else ev
            if vals.size == 0:
                continue
            thr = max(float(min_singular_abs), float(min_singular) * float(vals.max()))
            ok = cand[sl] & (eroded[sl] > thr)
            py, px = np.nonzero(ok)
            if py.size == 0:
                continue
            score = st[py, px]
            order = np.lexsort((px, py, -score))  # strongest first; ties by row, column
            n = 0
            for k in order:
                y, x = int(py[k] + ys[ti]), int(px[k] + xs[tj])
                if blocked[y, x]:
                    continue
                out.append((float(x), float(y)))
                block(x, y)
                n += 1
                if n >= max_per_tile:
                    break
    return np.asarray(out, dtype=np.float32).reshape(-1, 2)


def _box(mask: np.ndarray) -> tuple[int, int, int, int] | None:
    """Bounding box ``(y0, y1, x0, x1)`` (end exclusive) of the True pixels of a (H, W) bool mask, None if none."""
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(mask[rows[0]:rows[-1] + 1].any(axis=0))
    return int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1


def _dilate(mask: np.ndarray, radius: int) -> np.ndarray:
    if radius <= 0:
        return mask.copy()
    out = np.zeros(mask.shape, bool)
    box = _box(mask)
    if box is None:
        return out
    # Only the mask's box grown by the radius can change: dilate that window (same pixels as the whole frame).
    h, w = mask.shape
    y0, y1, x0, x1 = max(0, box[0] - radius), min(h, box[1] + radius), max(0, box[2] - radius), min(w, box[3] + radius)
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
    out[y0:y1, x0:x1] = cv2.dilate(mask[y0:y1, x0:x1].astype(np.uint8), k) > 0
    return out


def _apply_h(H: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """(N, 2) points through the 3x3 homography ``H`` -> (N, 2) float64."""
    p = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
    q = p @ H[:, :2].T + H[:, 2]
    out: np.ndarray = q[:, :2] / q[:, 2:3]
    return out


def _largest_blob(mask: np.ndarray) -> np.ndarray:
    """The largest 8-connected component of a (H, W) bool mask (the mask itself if it has one)."""
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    if n <= 2:
        return mask
    biggest = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    blob: np.ndarray = labels == biggest
    return blob


def _inside(pts: np.ndarray, mask: np.ndarray) -> np.ndarray:
    h, w = mask.shape
    xi = np.clip(np.rint(pts[:, 0]).astype(np.int64), 0, w - 1)
    yi = np.clip(np.rint(pts[:, 1]).astype(np.int64), 0, h - 1)
    inside: np.ndarray = mask[yi, xi]
    return inside


# -- the tracker ------------------------------------------------------------------------------------------

class FeatureTracker:
    """Frame-by-frame corner tracker that outputs the head/shoulder trajectory point.

    Memory is bounded: at most ``tiles[0] * tiles[1] * max_corners_per_tile + max_background_corners``
    live tracks, each with ``static_frames + 1`` stabilised positions, and the previous image.

    Parameters
    ----------
    config : TrackerConfig, optional
    """

    def __init__(self, config: TrackerConfig | None = None) -> None:
        self.config = config if config is not None else TrackerConfig()
        c = self.config
        self._max_tracks = c.tiles[0] * c.tiles[1] * c.max_corners_per_tile + c.max_background_corners
        self._next_id = 0
        self.reset()

    def reset(self) -> None:
        """Forget all tracks, the reference frame and the trajectory (ids keep increasing)."""
        k = self.config.static_frames + 1
        self._prev: np.ndarray | None = None
        self._prev_region: np.ndarray | None = None
        self._frame = -1
        self._H = np.eye(3)
        self._pts = np.zeros((0, 2), np.float32)
        self._ids = np.zeros(0, np.int64)
        self._ages = np.zeros(0, np.int32)
        self._hist = np.zeros((0, k, 2), np.float64)  # stabilised positions, [:, -1] = now
        self._member = np.zeros(0, bool)  # in the head set in the previous frame
        self._anchor = np.zeros((0, 2), np.float64)  # per-track offset of the merged trajectory
        self._selected: int | None = None  # track id followed in single mode
        self._traj_prev: np.ndarray | None = None
        self._n_person_at_detection = 0
        self._detect_frame = -10**9
        self._n_bg_at_detection = 0
        self._strength: np.ndarray | None = None

    # -- public -------------------------------------------------------------------------------------

    def step(self, gray: np.ndarray, mask: np.ndarray | None = None) -> TrackerOutput:
        """Track one frame (at the working resolution, ``max_height_px``; outputs in image pixels)."""
        gray = np.asarray(gray)
        cap = self.config.max_height_px
        if not cap or gray.ndim != 2 or gray.shape[0] <= cap:
            return self._step(gray, mask)
        s = cap / gray.shape[0]
        size = (max(8, round(gray.shape[1] * s)), cap)
        small = cv2.resize(gray, size, interpolation=cv2.INTER_AREA)
        small_mask = None
        if mask is not None:
            mask = np.asarray(mask)
            if mask.shape != gray.shape:
                raise ValueError(f'mask must have shape {gray.shape} like the image, got {mask.shape}')
            small_mask = cv2.resize(mask.astype(np.uint8), size, interpolation=cv2.INTER_NEAREST).astype(bool)
        out = self._step(small, small_mask)
        sx, sy = gray.shape[1] / size[0], gray.shape[0] / size[1]
        S = np.diag([sx, sy, 1.0])  # working -> image pixels
        out.points = (out.points * np.array([sx, sy], np.float32)).astype(np.float32)
        out.trajectory_xy = out.trajectory_xy * np.array([sx, sy])
        out.homography = S @ out.homography @ np.linalg.inv(S)
        return out

    def _step(self, gray: np.ndarray, mask: np.ndarray | None = None) -> TrackerOutput:
        """Track one frame at its own resolution.

        Parameters
        ----------
        gray : (H, W) uint8
            The image. A size different from the previous frame's resets the tracker.
        mask : (H, W) bool, optional
            Person mask (True = person) of this frame, or None when there is none.

        Returns
        -------
        TrackerOutput
        """
        gray = np.asarray(gray)
        if gray.ndim != 2 or gray.dtype != np.uint8:
            raise ValueError(f'gray must be an (H, W) uint8 array, got shape {gray.shape} dtype {gray.dtype}')
        if gray.shape[0] < 8 or gray.shape[1] < 8:
            raise ValueError(f'gray must be at least 8x8, got {gray.shape}')
        if mask is not None:
            mask = np.asarray(mask)
            if mask.shape != gray.shape:
                raise ValueError(f'mask must have shape {gray.shape} like the image, got {mask.shape}')
            mask = mask.astype(bool, copy=False)
        if self._prev is not None and self._prev.shape != gray.shape:
            self.reset()
        cfg = self.config
        self._frame += 1
        region = _dilate(mask, cfg.mask_dilate_px) if mask is not None else None

        if self._prev is not None and len(self._pts):
            self._track(self._prev, gray, region)
        self._strength = None

        # Person tracks: inside the dilated mask and not static; without a mask, not static. Whether a
        # new track is static is known static_frames frames after its detection, so the count it is
        # compared with is taken then, and detections are at least static_frames + 1 frames apart.
        person = self._person_flags(region)
        n_person = int(person.sum())
        since = self._frame - self._detect_frame
        if since == cfg.static_frames:
            self._n_person_at_detection = n_person
        floor = max(cfg.redetect_min_tracks, cfg.redetect_fraction * self._n_person_at_detection)
        if not len(self._pts) or (since > cfg.static_frames and n_person < floor):
            self._detect(gray, region, person_region=True)
            self._detect_frame = self._frame
            person = self._person_flags(region)
        if cfg.stabilize and region is not None and cfg.max_background_corners > 0:
            # Background corners for the camera motion, topped up as a pan carries them out of view.
            n_bg = int((~_inside(self._pts, region)).sum()) if len(self._pts) else 0
            if n_bg < max(2 * cfg.min_background_points, cfg.redetect_fraction * self._n_bg_at_detection):
                self._detect(gray, region, person_region=False)
                self._n_bg_at_detection = int((~_inside(self._pts, region)).sum())
                person = self._person_flags(region)

        head = self._head_flags(mask, region, person)
        traj, head = self._trajectory(head)
        self._prev = gray.copy()
        self._prev_region = region
        return TrackerOutput(
            frame_index=self._frame,
            points=self._pts.astype(np.float32, copy=True),
            ids=self._ids.copy(),
            ages=self._ages.copy(),
            static=self._static_flags(),
            head=head,
            homography=self._H.copy(),
            trajectory_xy=traj,
            n_head=int(head.sum()),
        )

    # -- steps ----------------------------------------------------------------------------------------

    def _track(self, prev: np.ndarray, gray: np.ndarray, region: np.ndarray | None) -> None:
        cfg = self.config
        h, w = gray.shape
        p0 = self._pts.reshape(-1, 1, 2).astype(np.float32)
        win = (cfg.klt_window_px, cfg.klt_window_px)
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, cfg.klt_iterations, 0.01)
        p1, st1, _ = cv2.calcOpticalFlowPyrLK(prev, gray, p0, None, winSize=win,
                                              maxLevel=cfg.klt_levels, criteria=crit)
        p0b, st2, _ = cv2.calcOpticalFlowPyrLK(gray, prev, p1, None, winSize=win,
                                               maxLevel=cfg.klt_levels, criteria=crit)
        p1 = p1.reshape(-1, 2)
        fb = np.linalg.norm(p0b.reshape(-1, 2) - p0.reshape(-1, 2), axis=1)
        ok = (st1.ravel() == 1) & (st2.ravel() == 1) & np.isfinite(fb) & (fb <= cfg.fb_max_px)
        ok &= (p1[:, 0] >= 0) & (p1[:, 0] <= w - 1) & (p1[:, 1] >= 0) & (p1[:, 1] <= h - 1)

        # Camera motion from the background correspondences (previous -> current).
        if cfg.stabilize:
            prev_pts, cur_pts = p0.reshape(-1, 2)[ok], p1[ok]
            bg = np.ones(len(prev_pts), bool)
            if self._prev_region is not None:
                bg &= ~_inside(prev_pts, self._prev_region)
            if region is not None:
                bg &= ~_inside(cur_pts, region)
            # Without a mask the walker's points are among the correspondences: least-median-of-squares
            # rejects them from the first frame on (RANSAC's pixel band cannot while the walker has
            # moved less than it relative to the background).
            robust = cv2.RANSAC if (self._prev_region is not None or region is not None) else cv2.LMEDS
            self._H = self._camera_motion(cur_pts[bg], prev_pts[bg], robust)

        keep = np.nonzero(ok)[0]
        self._pts = p1[keep].astype(np.float32)
        self._ids = self._ids[keep]
        self._ages = self._ages[keep] + 1
        self._member = self._member[keep]
        self._anchor = self._anchor[keep]
        hist = np.roll(self._hist[keep], -1, axis=1)
        hist[:, -1] = _apply_h(self._H, self._pts)
        self._hist = hist

    def _camera_motion(self, cur: np.ndarray, prev: np.ndarray, method: int) -> np.ndarray:
        """This frame -> reference homography: the previous one chained with a frame-to-frame fit.

        ``cur``/``prev`` are the background points in this and the previous frame. With too few of
        them, a failed fit, or a still background (median shift below ``still_px``), ``H`` is kept.
        """
        cfg = self.config
        H_prev = self._H
        if len(cur) < cfg.min_background_points:
            return H_prev
        if float(np.median(np.linalg.norm(cur - prev, axis=1))) < cfg.still_px:
            return H_prev
        H_step = self._fit_homography(cur, prev, method)
        if H_step is None:
            return H_prev
        H = H_prev @ H_step
        H_new: np.ndarray = H / H[2, 2]
        return H_new

    def _fit_homography(self, src: np.ndarray, dst: np.ndarray, method: int) -> np.ndarray | None:
        cfg = self.config
        H: np.ndarray | None
        if method == cv2.LMEDS:
            H, inl = cv2.findHomography(src.astype(np.float64), dst.astype(np.float64), cv2.LMEDS)
        else:
            H, inl = cv2.findHomography(src.astype(np.float64), dst.astype(np.float64), cv2.RANSAC,
                                        cfg.ransac_px, maxIters=2000, confidence=0.995)
        if H is None or inl is None or int(inl.sum()) < cfg.min_background_points:
            return None
        if not np.all(np.isfinite(H)) or abs(H[2, 2]) < 1e-12:
            return None
        H = H / H[2, 2]
        # Least-squares refit on the points well inside the RANSAC band, for a steadier estimate.
        keep = np.linalg.norm(_apply_h(H, src) - dst, axis=1) < 0.5 * cfg.ransac_px
        if int(keep.sum()) >= cfg.min_background_points:
            H2, _ = cv2.findHomography(src[keep].astype(np.float64), dst[keep].astype(np.float64), 0)
            if H2 is not None and np.all(np.isfinite(H2)) and abs(H2[2, 2]) > 1e-12:
                H = H2 / H2[2, 2]
        # Reject degenerate fits (a strong scale change or perspective between nearby views).
        det = np.linalg.det(H[:2, :2])
        if not (0.5 < det < 2.0) or np.abs(H[2, :2]).max() > 1e-2:
            return None
        return H

    def _static_flags(self) -> np.ndarray:
        cfg = self.config
        if not len(self._pts):
            return np.zeros(0, bool)
        d = np.linalg.norm(self._hist - self._hist[:, -1:, :], axis=2).max(axis=1)
        static: np.ndarray = (self._ages >= cfg.static_frames) & (d < cfg.static_px)
        return static

    def _person_flags(self, region: np.ndarray | None) -> np.ndarray:
        if not len(self._pts):
            return np.zeros(0, bool)
        static = self._static_flags()
        if region is None:
            return ~static
        person: np.ndarray = _inside(self._pts, region) & ~static
        return person

    def _detect(self, gray: np.ndarray, region: np.ndarray | None, *, person_region: bool) -> None:
        cfg = self.config
        if self._strength is None:  # once per frame
            self._strength = corner_strength(gray, sigma=cfg.gradient_sigma_px, window_px=cfg.window_px)
        strength = self._strength
        if person_region:
            where, per_tile, dist, tiles = region, cfg.max_corners_per_tile, cfg.min_distance_px, cfg.tiles
        else:
            assert region is not None  # background corners are looked for only around a person mask
            where, per_tile, dist, tiles = ~region, cfg.max_background_corners, cfg.background_min_distance_px, (1, 1)
        new = select_corners(strength, where, window_px=cfg.window_px, min_singular=cfg.min_singular,
                             min_singular_abs=cfg.min_singular_abs, tiles=tiles, max_per_tile=per_tile,
                             min_distance_px=dist, exclude=self._pts)
        new = new[:max(0, self._max_tracks - len(self._pts))]  # hard bound on the live tracks
        n = len(new)
        if n == 0:
            return
        k = cfg.static_frames + 1
        ids = np.arange(self._next_id, self._next_id + n, dtype=np.int64)
        self._next_id += n
        stab = _apply_h(self._H, new)
        self._pts = np.concatenate([self._pts, new.astype(np.float32)])
        self._ids = np.concatenate([self._ids, ids])
        self._ages = np.concatenate([self._ages, np.zeros(n, np.int32)])
        self._hist = np.concatenate([self._hist, np.repeat(stab[:, None, :], k, axis=1)])
        self._member = np.concatenate([self._member, np.zeros(n, bool)])
        self._anchor = np.concatenate([self._anchor, np.zeros((n, 2))])

    def _head_flags(self, mask: np.ndarray | None, region: np.ndarray | None,
                    person: np.ndarray) -> np.ndarray:
        cfg = self.config
        n = len(self._pts)
        head: np.ndarray = np.zeros(n, bool)
        if n == 0:
            return head
        static = self._static_flags()
        if mask is not None:
            # The head region is the top of the person's (largest) blob: a stray blob of noise above
            # or beside the walker must not move it off the person.
            box = _box(mask)
            if box is None:
                return head
            body = _largest_blob(mask[box[0]:box[1], box[2]:box[3]])  # the blobs all lie in the mask's box
            ys, xs = np.nonzero(body)
            ys, xs = ys + box[0], xs + box[2]
            top, bottom = float(ys.min()), float(ys.max())
            limit = top + cfg.head_fraction * (bottom - top + 1)
            # Inside the mask itself; in the dilation ring only if moving (not background).
            on = _inside(self._pts, mask) | person
            x0, x1 = float(xs.min()), float(xs.max())
            within = (self._pts[:, 0] >= x0 - cfg.mask_dilate_px) & (self._pts[:, 0] <= x1 + cfg.mask_dilate_px)
            head = on & within & (self._pts[:, 1] <= limit) & (self._pts[:, 1] >= top - cfg.mask_dilate_px)
            return head
        # No mask: keep the previous head tracks while they live and move ...
        head = self._member & ~static
        if head.any():
            return head
        # ... else the topmost moving tracks (known to be moving: old enough to have been tested).
        moving = ~static & (self._ages >= cfg.static_frames)
        if not moving.any():
            return head
        y = self._pts[moving, 1]
        top, bottom = float(y.min()), float(y.max())
        limit = top + cfg.head_fraction * max(bottom - top, 1.0)
        return moving & (self._pts[:, 1] <= limit)

    def _trajectory(self, head: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Trajectory point of this frame and the head tracks actually used (one in single mode)."""
        nan = np.full(2, np.nan)
        if not head.any():
            self._member[:] = False
            self._selected = None
            self._traj_prev = None
            return nan, head
        pos = self._hist[:, -1, :]  # stabilised positions now
        cont = head & self._member
        new = head & ~self._member
        if self.config.mode == MODE_SINGLE:
            eligible, head = head, np.zeros_like(head)
            idx = None
            if self._selected is not None:
                hit = np.nonzero((self._ids == self._selected) & eligible)[0]
                idx = int(hit[0]) if hit.size else None
            if idx is None:
                cand = np.nonzero(eligible)[0]
                # Longest-lived first; ties by the smaller id (older).
                idx = int(cand[np.lexsort((self._ids[cand], -self._ages[cand]))[0]])
                self._selected = int(self._ids[idx])
                base = self._traj_prev if self._traj_prev is not None else pos[idx]
                self._anchor[idx] = pos[idx] - base
            self._member[:] = False
            self._member[idx] = True
            head[idx] = True
            value = pos[idx] - self._anchor[idx]
        else:
            if cont.any():
                value = np.median(pos[cont] - self._anchor[cont], axis=0)
            elif self._traj_prev is not None:
                value = self._traj_prev.copy()  # hand-over without continuing tracks: hold
            else:
                value = np.median(pos[new], axis=0)
            self._anchor[new] = pos[new] - value
            self._member = head.copy()
        self._traj_prev = np.asarray(value, dtype=np.float64)
        return self._traj_prev.copy(), head
