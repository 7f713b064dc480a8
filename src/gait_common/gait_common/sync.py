"""Pairing of a primary stream (images, tracks, cycle states) with person masks by exact stamp."""

from __future__ import annotations

from collections import OrderedDict, deque
from dataclasses import dataclass
from typing import Any

from gait_common.validate import ranged, validate


@dataclass(frozen=True)
class SyncConfig:
    """How long a primary item waits for its mask.

    A primary item with stamp ``s`` is released, in arrival order, as soon as
    - the mask with stamp ``s`` is there (before or after it), or
    - a mask newer than ``s + window_ns`` has arrived (masks come in order, so ``s``'s will not), or
    - more than ``max_pending`` primary items wait (the mask stream stalled), or
    - ``flush()`` is called (end of a bag; in a live node, a wall-clock timeout).
    The rule depends only on the order of the messages, so a live node and the offline path agree.
    """

    window_ns: int = ranged(100_000_000, 0)
    max_pending: int = ranged(30, 1)
    max_masks: int = ranged(120, 1)

    def __post_init__(self) -> None:
        validate(self)


class StampSync:
    """Matches each primary item with the mask of the same stamp, or with ``None`` when it will not come."""

    def __init__(self, config: SyncConfig | None = None) -> None:
        self.config = config or SyncConfig()
        self._pending: deque[tuple[int, Any]] = deque()
        self._masks: OrderedDict[int, Any] = OrderedDict()
        self._newest_mask_ns: int | None = None
        #: Masks dropped without ever matching a primary item (no image with their stamp).
        self.unmatched_masks = 0

    def reset(self, *, keep_near_ns: int | None = None, span_ns: int = 1_000_000_000) -> None:
        """Forget everything (after a clock jump).

        ``keep_near_ns``: the stamp the stream jumped to; masks of the new timeline (within ``span_ns``
        of it, which may have arrived before the frame carrying the jump) are kept.
        """
        self._pending.clear()
        if keep_near_ns is None:
            self._masks.clear()
        else:
            for s in [s for s in self._masks if abs(s - keep_near_ns) > span_ns]:
                del self._masks[s]
        self._newest_mask_ns = max(self._masks) if self._masks else None

    @property
    def pending(self) -> int:
        """Primary items waiting for their mask."""
        return len(self._pending)

    def add_primary(self, stamp_ns: int, item: Any) -> list[tuple[int, Any, Any]]:
        """Queue a primary item; returns the ``(stamp_ns, item, mask_or_None)`` released now."""
        self._pending.append((stamp_ns, item))
        return self._release()

    def add_mask(self, stamp_ns: int, mask: Any) -> list[tuple[int, Any, Any]]:
        """Store a mask; returns the ``(stamp_ns, item, mask_or_None)`` released now."""
        if stamp_ns in self._masks:
            self._masks.pop(stamp_ns)
            self.unmatched_masks += 1
        self._masks[stamp_ns] = mask
        if self._newest_mask_ns is None or stamp_ns > self._newest_mask_ns:
            self._newest_mask_ns = stamp_ns
        while len(self._masks) > self.config.max_masks:
            self._masks.popitem(last=False)
            self.unmatched_masks += 1
        return self._release()

    def flush(self) -> list[tuple[int, Any, Any]]:
        """Release every pending item, with whatever mask is there."""
        out = []
        while self._pending:
            stamp, item = self._pending.popleft()
            out.append((stamp, item, self._masks.pop(stamp, None)))
        return out

    def _release(self) -> list[tuple[int, Any, Any]]:
        out = []
        while self._pending:
            stamp, item = self._pending[0]
            if stamp in self._masks:
                mask = self._masks.pop(stamp)
            elif (self._newest_mask_ns is not None and self._newest_mask_ns > stamp + self.config.window_ns) \
                    or len(self._pending) > self.config.max_pending:
                mask = None
            else:
                break
            self._pending.popleft()
            out.append((stamp, item, mask))
        # Masks older than everything still pending can never match; drop them.
        if self._pending:
            oldest = min(s for s, _ in self._pending)
        elif out:
            oldest = out[-1][0] + 1
        else:
            return out
        for s in [s for s in self._masks if s < oldest - self.config.window_ns]:
            del self._masks[s]
            self.unmatched_masks += 1
        return out
