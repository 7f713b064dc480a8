"""The search scheduler: key-frame searches as generators, advanced a budget of renders per frame.

Every search (leg assignment, silhouette kappa, key instants, factors) is a generator that yields after each
RQI render; the fitter queues it with a priority (:data:`PLACEMENT`, then :data:`KEY_INSTANTS`, then
:data:`FACTORS`; first come first within one) and :meth:`Scheduler.run` advances the queue by ``search_budget``
renders per ``step()`` (with ``search_after_output``, the placement searches before the frames the step releases
and the others after them, so that they do not delay them). A search applies its result when it ends, and a
running factor search is preempted by a new key frame's placement search. The order depends only on the frame sequence, so offline == online and
``step()`` stays deterministic; ``flush()`` / ``refit()`` run every pending search to its end (budget 0). Once
the first factor search has ended, a step spends at most ``refine_budget`` renders on the factor refinements
(they only polish factors already in use), the rest of the budget on the placement searches.
"""

from __future__ import annotations

from collections.abc import Callable, Generator

#: Priorities: placement searches (leg assignment, silhouette kappa) first, then key instants, then factors.
PLACEMENT, KEY_INSTANTS, FACTORS = 0, 1, 2

#: A search: yields after each render, applies its result when it ends.
Job = Generator[None, None, None]


class Scheduler:
    """Budgeted FIFO-by-priority runner of search generators; ``on_done`` is called after each ends."""

    def __init__(self, stats: dict[str, int], on_done: Callable[[], None] | None = None) -> None:
        self.stats = stats
        self.on_done = on_done
        self._jobs: list[tuple[int, int, Job]] = []
        self._seq = 0

    def queue(self, priority: int, job: Job) -> None:
        """Add a search (it starts when it is the first of the lowest priority number)."""
        self._seq += 1
        self._jobs.append((priority, self._seq, job))

    def pending(self, below: int | None = None) -> bool:
        """Any search queued (of a priority number lower than ``below``)."""
        return any(below is None or j[0] < below for j in self._jobs)

    def run(self, budget: int, refine_limit: int = 0, below: int | None = None) -> int:
        """Advance the queued searches (of a priority number lower than ``below``) by ``budget`` renders (0: run
        them all to the end); at most ``refine_limit`` of them (0: no limit) on :data:`FACTORS` searches. Returns
        the renders spent."""
        start = self.stats['renders']
        while budget <= 0 or self.stats['renders'] - start < budget:
            jobs = [j for j in self._jobs if below is None or j[0] < below]
            if not jobs:
                break
            job = min(jobs, key=lambda j: (j[0], j[1]))
            if refine_limit and job[0] >= FACTORS and self.stats['renders'] - start >= refine_limit:
                break
            try:
                next(job[2])
            except StopIteration:
                self._jobs.remove(job)
                if self.on_done is not None:
                    self.on_done()
        return self.stats['renders'] - start

    def drop(self) -> None:
        """Close and forget every queued search."""
        for j in self._jobs:
            j[2].close()
        self._jobs.clear()


__all__ = ['FACTORS', 'KEY_INSTANTS', 'PLACEMENT', 'Job', 'Scheduler']
