"""Per-stream stamp checks: duplicates, out-of-order frames and backward clock jumps."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from gait_common.validate import ranged, validate

OK = 'ok'
DUPLICATE = 'duplicate_stamp'
OUT_OF_ORDER = 'out_of_order'
CLOCK_JUMP = 'clock_jump'


@dataclass(frozen=True)
class StampCheckConfig:
    """A stamp older than the previous one by more than ``clock_jump_ns`` is a clock jump (a bag replayed
    again, a simulated clock reset): the stream restarts. A smaller step back is an out-of-order frame and
    is skipped."""

    clock_jump_ns: int = ranged(1_000_000_000, 0, lo_open=True)

    def __post_init__(self) -> None:
        validate(self)


class StampCheck:
    """Classifies each new stamp of a stream against the last accepted one."""

    def __init__(self, config: StampCheckConfig | None = None) -> None:
        self.config = config or StampCheckConfig()
        self.last_ns: int | None = None
        self.resets = 0

    def check(self, stamp_ns: int) -> str:
        """Return OK, DUPLICATE, OUT_OF_ORDER or CLOCK_JUMP. OK and CLOCK_JUMP accept the stamp."""
        last = self.last_ns
        if last is None or stamp_ns > last:
            self.last_ns = stamp_ns
            return OK
        if stamp_ns == last:
            return DUPLICATE
        if last - stamp_ns > self.config.clock_jump_ns:
            self.last_ns = stamp_ns
            self.resets += 1
            return CLOCK_JUMP
        return OUT_OF_ORDER

    def reset(self) -> None:
        self.last_ns = None


class FrameClock:
    """Frame numbers on the stream's own time base, so dropped frames leave gaps instead of closing up.

    The nominal frame period is a low quantile of the recent stamp steps (drops only lengthen steps),
    and each frame's number advances by ``round(step / period)``. Smoothing windows and event spacing
    downstream then stay in real time when a camera or a network drops frames.
    """

    def __init__(self, *, window: int = 32) -> None:
        self._steps: deque[int] = deque(maxlen=window)
        self._last_ns: int | None = None
        self._n = -1

    def reset(self) -> None:
        self._steps.clear()
        self._last_ns = None
        self._n = -1

    @property
    def period_ns(self) -> float | None:
        if not self._steps:
            return None
        return float(np.quantile(np.asarray(self._steps, dtype=float), 0.25))

    def index(self, stamp_ns: int) -> int:
        """The frame number of the next (newer) stamp."""
        if self._last_ns is None:
            self._n = 0
        else:
            step = int(stamp_ns) - self._last_ns
            if step > 0:
                self._steps.append(step)
            period = self.period_ns or step or 1
            self._n += max(1, round(step / period))
        self._last_ns = int(stamp_ns)
        return self._n
