"""Release policies: when a held frame is fitted and comes out.

``release='immediate'`` (live default): each frame is fitted when it comes, its phase extrapolated from the
last key frame. ``'next_key_frame'``: it waits for the key frame after it (phase interpolated; the refined
output) and for the placement searches and the first factor search (not for later refinements, which,
refined at every key frame, would hold the frames for good). ``'end'`` (the offline default of ``process``):
every frame is held to the end of the stream (at most ``hold_max_frames``) and the factors are searched once,
over frames spread over the whole sequence, as the paper's offline mode does; an overflow releases the oldest
with the factors searched so far. Under every policy, frames before the first key frame wait for it (at most
``hold_max_frames``, then they go out ``no_gait_cycle``), and with ``hold_for_first_search`` the frames of the
first key frame wait until its searches end (off by default: in the live chain the budgeted searches keep
running, so it holds every frame until the stream's end, seconds of latency and one burst of output).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator

from gait_fitter.config import FitterConfig
from gait_fitter.fitdata import FitResult, Frame


class ReleasePolicy:
    """Frames held by the fitter, and which of them are due (base class: ``'immediate'``)."""

    name = 'immediate'
    #: Run the whole-sequence factor search (if none ran yet) before releasing a frame.
    search_first = False

    def __init__(self, hold_max_frames: int, hold_for_first_search: bool = False) -> None:
        self.hold_max = hold_max_frames
        self.hold_for_first_search = hold_for_first_search
        self.held: deque[Frame] = deque()
        self._warmup = False

    def hold(self, fr: Frame) -> None:
        self.held.append(fr)

    def expire_before_key_frames(self) -> list[FitResult]:
        """Before any key frame: skipped frames go out now, and the oldest beyond ``hold_max_frames``."""
        out = []
        while self.held and (not self.held[0].valid or len(self.held) > self.hold_max):
            h = self.held.popleft()
            out.append(h.skipped('no_gait_cycle', f'no key frame within hold_max_frames={self.hold_max}')
                       if h.valid else h.skipped())
        return out

    def first_key_frame(self) -> None:
        """The first key frame of a pass came: with ``hold_for_first_search``, hold until its searches end."""
        if self.hold_for_first_search:
            self._warmup = True

    def warming_up(self) -> bool:
        """Frames wait for the first key frame's searches (and fewer than ``hold_max_frames`` are held)."""
        if self._warmup and len(self.held) <= self.hold_max:
            return True
        self._warmup = False
        return False

    def end_warmup(self) -> None:
        self._warmup = False

    def searches_wait(self, searched: bool) -> bool:
        """The key-frame searches wait (for the whole pass) instead of running this step (``searched``: the factor
        search they wait for has ended, ``Tuner.searches_done``)."""
        return False

    def due(self, last_key_frame_stamp: int, busy: bool) -> Iterator[Frame]:
        """Pop the frames due now, oldest first (lazily: the caller may search between them).

        ``busy``: placement searches, or the first factor search, are pending."""
        while self.held:
            yield self.held.popleft()


class NextKeyFrame(ReleasePolicy):
    name = 'next_key_frame'

    def due(self, last_key_frame_stamp: int, busy: bool) -> Iterator[Frame]:
        while self.held and ((self.held[0].stamp < last_key_frame_stamp and not busy)
                             or len(self.held) > self.hold_max):
            yield self.held.popleft()


class AtEnd(ReleasePolicy):
    name = 'end'
    search_first = True

    def searches_wait(self, searched: bool) -> bool:
        return not searched and len(self.held) < self.hold_max

    def due(self, last_key_frame_stamp: int, busy: bool) -> Iterator[Frame]:
        while len(self.held) > self.hold_max:
            yield self.held.popleft()


def release_policy(config: FitterConfig) -> ReleasePolicy:
    """The policy of ``config.release``."""
    cls = {'immediate': ReleasePolicy, 'next_key_frame': NextKeyFrame, 'end': AtEnd}[config.release]
    return cls(config.hold_max_frames, config.hold_for_first_search and config.search_budget > 0)


__all__ = ['AtEnd', 'NextKeyFrame', 'ReleasePolicy', 'release_policy']
