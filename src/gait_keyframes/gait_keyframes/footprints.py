"""Static silhouette points and footprints, Sappa et al. 2005 s3.3, frame by frame.

Paper: a *static point* of frame F is a silhouette boundary pixel that remains a boundary point in at
least three consecutive frames; the static points within F +- 3 frames of a trajectory peak
(mid-stance: one foot planted) are clustered into one footprint.

Here, per frame (:meth:`FootprintDetector.step`):

- the **boundary** is the inner boundary of the person mask (mask pixels with a 4-neighbour outside);
  only its **foot region** is kept -- the bottom ``foot_region_fraction`` (default 15 %) of the mask's
  bounding box, where the feet are; points higher up (arms, a carried bag, the swing leg) never make
  footprints;
- the points are mapped to stabilised coordinates with the frame's homography (image -> reference,
  from the tracker; identity if None), so a panning camera does not move them.

For a peak at frame P (:meth:`FootprintDetector.add_peak`):

- a boundary point of a frame F in ``[P - w, P + w]`` (``w = peak_window_frames``) is **static** when
  some run of ``min_static_frames`` consecutive frames that contains F and ends no later than ``P + w``
  has a boundary point within ``static_tolerance_px`` (stabilised px) of it in every frame of the run
  (a dropped frame or a frame without a mask breaks runs);
- the static points are split into clusters along x (gaps larger than ``cluster_gap_px``); the
  footprint is the cluster that reaches lowest in the image (the planted foot's sole is on the floor,
  the swing foot is lifted), ties broken by the most points in frame P, then the most points;
- its **contact point** is the centroid of that cluster's points within ``contact_band_px`` of its
  lowest point, in stabilised coordinates, mapped back into the peak frame's image.

As in the paper, a boundary segment sliding along itself (a horizontal edge moving horizontally) keeps
its pixels on the boundary and so counts as static; choosing the lowest cluster is what singles out the
planted foot, whose sole is on the floor while the swing foot is lifted.

A footprint therefore needs the frames up to ``P + w`` only: it is returned by ``add_peak`` when they
have already been seen (the usual case, since the peak is confirmed ``lag_frames`` later), else by the
first ``step`` whose frame index reaches ``P + w``. A peak with no static point in its window, or whose
own frame is not in the buffer (dropped, or older than ``buffer_frames``), gives no footprint. Buffers are bounded (``buffer_frames`` frames of foot-region boundary points).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import cv2
import numpy as np

from gait_common.errors import ConfigError
from gait_common.validate import ranged, validate
from gait_keyframes.events import PEAK, GaitEvent


@dataclass(frozen=True)
class FootprintConfig:
    """Parameters of :class:`FootprintDetector` (pixels are stabilised image pixels).

    Parameters
    ----------
    min_static_frames : int
        Consecutive frames a boundary point must persist to be static (paper: 3).
    peak_window_frames : int
        Half-width of the window around a peak whose static points form its footprint (paper: 3).
    foot_region_fraction : float
        Bottom fraction of the mask's bounding box searched for static points (the feet).
    static_tolerance_px : float
        A boundary point "remains" when the other frame has a boundary point this close.
    cluster_gap_px : float
        Static points further apart than this along x belong to different clusters (feet).
    contact_band_px : float
        Height above the cluster's lowest point of the points averaged into the contact point.
    buffer_frames : int
        Frames of boundary points kept; a peak older than this when added gives no footprint. Must
        cover the event detector's ``lag_frames + peak_window_frames + min_static_frames``.
    max_points_per_frame : int
        Cap on the foot-region boundary points kept per frame (evenly subsampled beyond it).
    """

    min_static_frames: int = ranged(3, 1, 100)
    peak_window_frames: int = ranged(3, 0, 100)
    foot_region_fraction: float = ranged(0.15, 0.0, 1.0, lo_open=True)
    static_tolerance_px: float = ranged(1.0, 0.0, 100.0)
    cluster_gap_px: float = ranged(6.0, 0.0, 10000.0)
    contact_band_px: float = ranged(3.0, 0.0, 10000.0)
    buffer_frames: int = ranged(40, 1, 100000)
    max_points_per_frame: int = ranged(4000, 1, 10**7)

    def __post_init__(self) -> None:
        validate(self)
        need = 2 * self.peak_window_frames + self.min_static_frames
        if self.buffer_frames < need:
            msg = (f'FootprintConfig.buffer_frames must be >= 2 * peak_window_frames + min_static_frames = {need}, '
                   f'got {self.buffer_frames}')
            raise ConfigError(msg)


@dataclass(frozen=True)
class Footprint:
    """One planted foot around a mid-stance peak.

    Attributes
    ----------
    peak_frame_index, peak_stamp_ns : int
        The peak (mid-stance) frame and its stamp (ns).
    image_point : (2,) float64
        Contact point in the peak frame's image (px; x = column, y = row).
    stabilised_point : (2,) float64
        The same point in stabilised reference px.
    first_frame_index, last_frame_index : int
        Frame interval of the footprint's static points.
    n_points : int
        Static points clustered into the footprint.
    """

    peak_frame_index: int
    peak_stamp_ns: int
    image_point: np.ndarray
    stabilised_point: np.ndarray
    first_frame_index: int
    last_frame_index: int
    n_points: int


def foot_boundary(mask: np.ndarray, *, foot_region_fraction: float = 0.15) -> np.ndarray:
    """Inner-boundary pixels of ``mask`` in the bottom ``foot_region_fraction`` of its bounding box.

    Parameters
    ----------
    mask : (H, W) bool
    foot_region_fraction : float, keyword-only

    Returns
    -------
    (N, 2) float64
        Pixel centres (x = column, y = row), row-major order; empty for an empty mask.
    """
    m = np.asarray(mask)
    if m.ndim != 2:
        raise ValueError(f'mask must have shape (H, W), got {m.shape}')
    m = m.astype(bool, copy=False)
    rows = np.nonzero(m.any(axis=1))[0]
    if rows.size == 0:
        return np.zeros((0, 2))
    top, bottom = int(rows[0]), int(rows[-1])
    y0 = bottom + 1 - foot_region_fraction * (bottom - top + 1)
    r0 = max(top, int(math.floor(y0)))
    sub = np.zeros((bottom - r0 + 3, m.shape[1] + 2), np.uint8)
    sub[1:-1, 1:-1] = m[r0:bottom + 1]
    # Rows above r0 are inside the person too: do not call the region's top cut a boundary.
    if r0 > 0:
        sub[0, 1:-1] = m[r0 - 1]
    cross = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))
    inner = (sub > 0) & (cv2.erode(sub, cross, borderType=cv2.BORDER_CONSTANT, borderValue=0) == 0)
    ys, xs = np.nonzero(inner[1:-1, 1:-1])
    return np.stack([xs.astype(np.float64), (ys + r0).astype(np.float64)], axis=1)


def _apply_h(H: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Points through a homography; a point mapped to infinity (w = 0) comes out NaN, without a warning."""
    q = pts @ H[:, :2].T + H[:, 2]
    with np.errstate(divide='ignore', invalid='ignore'):
        out: np.ndarray = q[:, :2] / q[:, 2:3]
    return out


def _has_neighbour(a: np.ndarray, b: np.ndarray, tol: float) -> np.ndarray:
    """For each point of ``a`` (N, 2), whether ``b`` (M, 2) has a point within ``tol``."""
    if len(a) == 0:
        return np.zeros(0, bool)
    if len(b) == 0:
        return np.zeros(len(a), bool)
    order = np.argsort(b[:, 0], kind='stable')
    bx, by = b[order, 0], b[order, 1]
    lo = np.searchsorted(bx, a[:, 0] - tol, side='left')
    hi = np.searchsorted(bx, a[:, 0] + tol, side='right')
    counts = hi - lo
    total = int(counts.sum())
    if total == 0:
        return np.zeros(len(a), bool)
    # All (a, b) candidate pairs within the x strip, vectorised.
    ia = np.repeat(np.arange(len(a)), counts)
    starts = np.cumsum(counts) - counts
    ib = np.repeat(lo, counts) + (np.arange(total) - np.repeat(starts, counts))
    d2 = (bx[ib] - a[ia, 0]) ** 2 + (by[ib] - a[ia, 1]) ** 2
    return np.bincount(ia, weights=(d2 <= tol * tol + 1e-9), minlength=len(a)) > 0


def step_lengths(footprints: list[Footprint]) -> np.ndarray:
    """Distances (stabilised px) between consecutive footprints, in peak-frame order.

    Parameters
    ----------
    footprints : list of Footprint

    Returns
    -------
    (max(0, N - 1),) float64
        One per pair of consecutive footprints (left/right alternating: a step length).
    """
    fp = sorted(footprints, key=lambda f: f.peak_frame_index)
    if len(fp) < 2:
        return np.zeros(0)
    p = np.array([f.stabilised_point for f in fp], dtype=np.float64)
    d: np.ndarray = np.linalg.norm(np.diff(p, axis=0), axis=1)
    return d


def stride_lengths(footprints: list[Footprint]) -> np.ndarray:
    """Distances (stabilised px) between each footprint and the one two before (same foot)."""
    fp = sorted(footprints, key=lambda f: f.peak_frame_index)
    if len(fp) < 3:
        return np.zeros(0)
    p = np.array([f.stabilised_point for f in fp], dtype=np.float64)
    d: np.ndarray = np.linalg.norm(p[2:] - p[:-2], axis=1)
    return d


@dataclass
class _Frame:
    index: int
    stamp_ns: int
    H: np.ndarray  # image -> stabilised
    points: np.ndarray | None  # (N, 2) stabilised foot-boundary points; None = no mask


class FootprintDetector:
    """Online footprint detector; call :meth:`step` every frame and :meth:`add_peak` for each peak.

    Parameters
    ----------
    config : FootprintConfig, optional
    """

    def __init__(self, config: FootprintConfig | None = None) -> None:
        self.config = config if config is not None else FootprintConfig()
        self.reset()

    def reset(self) -> None:
        """Forget all frames and pending peaks."""
        self._frames: deque[_Frame] = deque(maxlen=self.config.buffer_frames)
        self._pending: list[GaitEvent] = []
        self._done: deque[int] = deque(maxlen=64)  # peak frames already handled (exactly once)
        self._last: int | None = None

    def step(self, frame_index: int, stamp_ns: int, mask: np.ndarray | None,
             homography: np.ndarray | None = None) -> list[Footprint]:
        """Add one frame.

        Parameters
        ----------
        frame_index : int
            Must increase from call to call; a frame index that does not resets the detector (and
            the call returns ``[]``). Skipped indices are frames without data.
        stamp_ns : int
            Stamp of the frame (ns).
        mask : (H, W) bool or None
            Person mask; None = unknown for this frame.
        homography : (3, 3) array, optional
            This image -> stabilised reference (from the tracker); identity if None.

        Returns
        -------
        list of Footprint
            Footprints of pending peaks whose window is now complete.
        """
        frame_index = int(frame_index)
        if self._last is not None and frame_index <= self._last:
            self.reset()
            self._add_frame(frame_index, stamp_ns, mask, homography)
            return []
        self._add_frame(frame_index, stamp_ns, mask, homography)
        out: list[Footprint] = []
        w = self.config.peak_window_frames
        still: list[GaitEvent] = []
        for ev in self._pending:
            if ev.frame_index + w <= frame_index:
                fp = self._footprint(ev)
                if fp is not None:
                    out.append(fp)
            else:
                still.append(ev)
        self._pending = still
        return out

    def add_peak(self, event: GaitEvent) -> list[Footprint]:
        """Register a confirmed peak (mid-stance) event.

        Returns
        -------
        list of Footprint
            Its footprint if the frames up to ``peak + peak_window_frames`` were already seen (and it
            has static points), else ``[]`` and the footprint comes from a later :meth:`step`. A peak
            already added, or older than the buffer, gives ``[]``.
        """
        if event.kind != PEAK:
            raise ValueError(f"add_peak takes '{PEAK}' events, got kind {event.kind!r}")
        P = int(event.frame_index)
        if P in self._done or any(e.frame_index == P for e in self._pending):
            return []
        if self._last is not None and P + self.config.peak_window_frames <= self._last:
            fp = self._footprint(event)
            return [] if fp is None else [fp]
        if len(self._pending) < 64:
            self._pending.append(event)
        return []

    # -- internals --------------------------------------------------------------------------------

    def _add_frame(self, index: int, stamp: int, mask: np.ndarray | None, homography: np.ndarray | None) -> None:
        H = np.eye(3) if homography is None else np.asarray(homography, dtype=np.float64).reshape(3, 3)
        pts = None
        if mask is not None and np.all(np.isfinite(H)):
            b = foot_boundary(mask, foot_region_fraction=self.config.foot_region_fraction)
            cap = self.config.max_points_per_frame
            if len(b) > cap:
                b = b[np.linspace(0, len(b) - 1, cap).round().astype(int)]
            pts = _apply_h(H, b) if len(b) else b
            pts = pts[np.all(np.isfinite(pts), axis=1)]  # a degenerate homography sends some to infinity
        self._frames.append(_Frame(index, int(stamp), H, pts))
        self._last = index

    def _footprint(self, ev: GaitEvent) -> Footprint | None:
        cfg = self.config
        P, w, ms = int(ev.frame_index), cfg.peak_window_frames, cfg.min_static_frames
        self._done.append(P)
        by_index = {f.index: f for f in self._frames}
        if P not in by_index:
            return None
        lo, hi = P - w, P + w
        pts_all, frame_all = [], []
        for F in range(lo, hi + 1):
            fr = by_index.get(F)
            if fr is None or fr.points is None or len(fr.points) == 0:
                continue
            static = np.zeros(len(fr.points), bool)
            # Runs [a, a + ms - 1] containing F, ending no later than P + w.
            for a in range(F - ms + 1, F + 1):
                if a + ms - 1 > hi:
                    break
                ok = np.ones(len(fr.points), bool)
                for G in range(a, a + ms):
                    if G == F:
                        continue
                    g = by_index.get(G)
                    if g is None or g.points is None:
                        ok[:] = False
                        break
                    ok &= _has_neighbour(fr.points, g.points, cfg.static_tolerance_px)
                    if not ok.any():
                        break
                static |= ok
            if static.any():
                pts_all.append(fr.points[static])
                frame_all.append(np.full(int(static.sum()), F))
        if not pts_all:
            return None
        pts = np.concatenate(pts_all)
        frames = np.concatenate(frame_all)
        # Clusters along x.
        order = np.lexsort((pts[:, 1], pts[:, 0]))
        pts, frames = pts[order], frames[order]
        cuts = np.nonzero(np.diff(pts[:, 0]) > cfg.cluster_gap_px)[0] + 1
        best = None
        for idx in np.split(np.arange(len(pts)), cuts):
            key = (float(pts[idx, 1].max()), int((frames[idx] == P).sum()), len(idx), -float(pts[idx, 0].min()))
            if best is None or key > best[0]:
                best = (key, idx)
        assert best is not None  # pts is not empty: there is at least one cluster
        idx = best[1]
        cp, cf = pts[idx], frames[idx]
        band = cp[:, 1] >= cp[:, 1].max() - cfg.contact_band_px
        stab = cp[band].mean(axis=0)
        Hp = by_index[P].H
        try:
            img = _apply_h(np.linalg.inv(Hp), stab[None, :])[0]
        except np.linalg.LinAlgError:
            return None
        if not np.all(np.isfinite(img)):
            return None  # no image point for it: not published rather than published as NaN
        return Footprint(
            peak_frame_index=P,
            peak_stamp_ns=int(ev.stamp_ns),
            image_point=img,
            stabilised_point=stab,
            first_frame_index=int(cf.min()),
            last_frame_index=int(cf.max()),
            n_points=len(idx),
        )
