"""Double-support refinement: move a trajectory valley to the frame where the feet are furthest apart.

The paper's key frame is the valley of a head/shoulder trajectory. On real walks the body's lowest point
comes a little after heel strike (the double support the closed leg chain needs): on the CASIA-B and
DAVIS walks the valleys trail the hand-labelled double-support frames by 0-3 frames (docs/keyframes.md).
The trajectory still finds the key frames; the silhouette then checks them: within
``+-window_frames`` of the valley, the key frame becomes the frame whose feet region (the lowest
``foot_region_fraction`` of the silhouette's height) is widest. With no usable silhouette near the
valley the valley is kept.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, replace

import numpy as np

from gait_common.errors import ConfigError
from gait_common.validate import ranged, validate
from gait_keyframes.events import GaitEvent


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
    """

    window_frames: int = ranged(3, 0, 10)
    foot_region_fraction: float = ranged(0.15, 0.0, 0.5, lo_open=True)
    history_frames: int = ranged(64, 1, 100000)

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
    """Keeps a bounded history of feet spreads and refines confirmed key frames with it."""

    def __init__(self, config: SupportConfig | None = None) -> None:
        self.config = config or SupportConfig()
        self._hist: deque[tuple[int, int, float]] = deque(maxlen=self.config.history_frames)

    def reset(self) -> None:
        self._hist.clear()

    def add(self, frame_index: int, stamp_ns: int, mask: np.ndarray | None) -> None:
        """Record one frame (``mask`` None: no silhouette for it)."""
        if self.config.window_frames == 0:
            return
        spread = float('nan') if mask is None else foot_spread(
            mask, foot_region_fraction=self.config.foot_region_fraction)
        self._hist.append((int(frame_index), int(stamp_ns), spread))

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
