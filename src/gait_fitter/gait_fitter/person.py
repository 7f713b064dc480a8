"""The person being fitted: standing height, girth and the motion model's factors (shared by the fitter's parts)."""

from __future__ import annotations

from dataclasses import dataclass, field

from gait_fitter.body import BodyShape


@dataclass
class Person:
    """What the fitter knows of the person; every part reads it, the searches write it.

    ``height_m`` is measured at the key frames (:mod:`gait_fitter.placement`) times ``height_scale`` (the
    whole-sequence search's correction of that measurement); ``width`` is the girth factor
    (``BodyShape.from_height(width_scale=...)``); ``knee``, ``shoulder``, ``elbow`` scale the motion model's
    curves and ``shoulder_offset`` (rad) shifts the shoulder's.
    """

    height_m: float
    width: float = 1.0
    knee: float = 1.0
    shoulder: float = 1.0
    elbow: float = 1.0
    shoulder_offset: float = 0.0
    height_scale: float = 1.0
    _body: BodyShape | None = field(default=None, repr=False)
    _body_key: tuple[float, float] | None = field(default=None, repr=False)

    @property
    def body(self) -> BodyShape:
        """The body of the current height and girth (rebuilt when either changes)."""
        key = (self.height_m, self.width)
        if self._body is None or self._body_key != key:
            self._body = BodyShape.from_height(self.height_m, width_scale=self.width)
            self._body_key = key
        return self._body

    def body_of_width(self, width: float) -> BodyShape:
        """The body of the current height with girth factor ``width`` (a candidate of the width search)."""
        return self.body if width == self.width else BodyShape.from_height(self.height_m, width_scale=width)

    @property
    def factors(self) -> tuple[float, float, float]:
        """(knee, shoulder, elbow) factors."""
        return self.knee, self.shoulder, self.elbow


__all__ = ['Person']
