"""Double-support refinement: move a trajectory valley to the frame where the feet are furthest apart.

The paper's key frame is the valley of a head/shoulder trajectory. On real walks the body's lowest point
comes a little after heel strike (the double support the closed leg chain needs): on the CASIA-B and
DAVIS walks the valleys trail the hand-labelled double-support frames by 0-3 frames (docs/keyframes.md).
The trajectory still finds the key frames; the silhouette then checks them: within
``+-window_frames`` of the valley, the key frame becomes the frame whose feet region (the lowest
``foot_region_fraction`` of the silhouette's height) is widest. With no usable silhouette near the
valley the valley is kept.

Double support is, by definition, where the feet are furthest apart, and mid-stance where they pass each
other, so the feet spread is itself a gait-event signal, independent of how the head moves: a walker
bent forward (a tired or a stooped gait) can bob its head at the stride rather than the step frequency,
and the trajectory then misses double supports and finds spurious ones. With ``detect_events`` on, the
feet spread runs through the same online extremum detector as the trajectory (maxima = key frames, minima
= mid-stance peaks, the same smoothing, prominence and lag); wherever silhouettes exist those events are
the key frames and peaks, and the trajectory's events are used only where there are none.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, replace

import numpy as np

from gait_common.errors import ConfigError
from gait_common.validate import ranged, validate
from gait_keyframes.events import EventConfig, GaitEvent, GaitEventDetector


@dataclass(frozen=True)
class SupportConfig:
    """Parameters of :class:`DoubleSupportRefiner`.

    Parameters
    ----------
    window_frames : int
        Search half-window around the trajectory valley (frames); 0 turns the refinement off.
    foot_region_fraction : float
        Part of the silhouette's height, from its lowest row, that holds the feet (0..0.5].
    history_frames : int
        Frames of feet-spread values kept (bounded); must cover the confirmation lag plus the window.
    detect_events : bool
        Detect key frames (feet-spread maxima) and mid-stance peaks (minima) on the feet spread itself and
        prefer them to the trajectory's wherever silhouettes exist.
    """

    window_frames: int = ranged(3, 0, 10)
    foot_region_fraction: float = ranged(0.15, 0.0, 0.5, lo_open=True)
    history_frames: int = ranged(64, 1, 100000)
    detect_events: bool = True

    def __post_init__(self) -> None:
        validate(self)
        if self.history_frames < 2 * self.window_frames + 1:
            msg = (f'SupportConfig.history_frames must be >= 2 * window_frames + 1 = {2 * self.window_frames + 1}, '
                   f'got {self.history_frames}')
            raise ConfigError(msg)


def foot_spread(mask: np.ndarray, *, foot_region_fraction: float = 0.15) -> float:
    """Horizontal extent (px) of the lowest ``foot_region_fraction`` of a (H, W) bool silhouette; NaN if empty."""
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return float('nan')
    top, bottom = int(rows[0]), int(rows[-1])
    start = max(top, bottom - max(1, round(foot_region_fraction * (bottom - top + 1))) + 1)
    cols = np.flatnonzero(mask[start:bottom + 1].any(axis=0))
    return float(cols[-1] - cols[0] + 1)


class DoubleSupportRefiner:
    """Keeps a bounded history of feet spreads, refines confirmed key frames with it and detects events on it.

    Parameters
    ----------
    config : SupportConfig, optional
    events : EventConfig, optional
        Configuration of the feet-spread event detector (that of the trajectory detector, so both have
        the same lag).
    """

    def __init__(self, config: SupportConfig | None = None, events: EventConfig | None = None) -> None:
        self.config = config or SupportConfig()
        self.event_config = events or EventConfig()
        self._hist: deque[tuple[int, int, float]] = deque(maxlen=self.config.history_frames)
        self.detector = GaitEventDetector(self.event_config)

    def reset(self) -> None:
        self._hist.clear()
        self.detector.reset()

    def add(self, frame_index: int, stamp_ns: int, mask: np.ndarray | None) -> list[GaitEvent]:
        """Record one frame (``mask`` None: no silhouette for it); returns the feet-spread events it confirms.

        The events' ``value`` is the smoothed feet spread (px), not a trajectory row.
        """
        if self.config.window_frames == 0 and not self.config.detect_events:
            return []
        spread = float('nan') if mask is None else foot_spread(
            mask, foot_region_fraction=self.config.foot_region_fraction)
        self._hist.append((int(frame_index), int(stamp_ns), spread))
        if not self.config.detect_events:
            return []
        return self.detector.step(frame_index, stamp_ns, spread)

    def flush(self) -> list[GaitEvent]:
        """End of the stream: the feet-spread events the lag still held back (see GaitEventDetector.flush)."""
        if not self.config.detect_events:
            return []
        return self.detector.flush()

    def covers(self, frame_index: int) -> bool:
        """Whether feet-spread events stand for the trajectory's near ``frame_index``.

        True when feet-spread detection is on, a silhouette was measured within the extremum
        neighbourhood of the frame (``+-(min_separation_frames - 1)``, at least the refinement window),
        and the feet spread moves: its range over the history is at least twice the detector's
        prominence threshold (a static or merged feet region, or noise alone, leaves it to the trajectory).
        """
        if not self.config.detect_events:
            return False
        r = max(self.event_config.min_separation_frames - 1, self.config.window_frames)
        if not any(abs(f - frame_index) <= r and np.isfinite(v) for f, _, v in self._hist):
            return False
        v = np.asarray([v for _, _, v in self._hist], dtype=float)
        v = v[np.isfinite(v)]
        c = self.event_config
        thresh = max(c.min_prominence_px, c.noise_factor * self.detector.noise_px)
        return bool(v.max() - v.min() >= 2.0 * thresh)

    def refine(self, event: GaitEvent) -> GaitEvent:
        """The key-frame event moved to the widest-feet frame within the window (unchanged if none)."""
        w = self.config.window_frames
        if w == 0:
            return event
        near = [(f, s, v) for f, s, v in self._hist if abs(f - event.frame_index) <= w and np.isfinite(v)]
        if not near:
            return event
        # Widest feet; ties go to the frame nearest the valley.
        f, s, _ = max(near, key=lambda t: (t[2], -abs(t[0] - event.frame_index)))
        return replace(event, frame_index=f, stamp_ns=s)
