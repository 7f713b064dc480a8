"""The person being fitted: standing height, girth and the motion model's factors (shared by the fitter's parts)."""

from __future__ import annotations

from dataclasses import dataclass, field

from gait_fitter.body import BodyShape

#: What a body is built from: height, width factor, girth factors, leg scale, trunk lean.
ShapeKey = tuple[float, float, tuple[float, ...], float, float]


@dataclass
class Person:
    """What the fitter knows of the person; every part reads it, the searches write it.

    ``height_m`` is measured at the key frames (:mod:`gait_fitter.placement`) times ``height_scale`` (the
    whole-sequence search's correction of that measurement); ``width`` is the girth factor
    (``BodyShape.from_height(width_scale=...)``); ``knee``, ``shoulder``, ``elbow`` scale the motion model's
    curves and ``shoulder_offset``, ``hip_offset``, ``knee_offset`` (rad) shift theirs. ``girth`` (torso, arms,
    legs, times ``width``), ``leg_scale`` and ``trunk_lean`` (rad) are the build measured before the angles
    (``BodyShape.from_height``). ``factor_sd`` holds the posterior SD of each searched factor / offset (factor
    units; offsets in rad), from the curvature of the search's objective.
    """

    height_m: float
    width: float = 1.0
    knee: float = 1.0
    shoulder: float = 1.0
    elbow: float = 1.0
    shoulder_offset: float = 0.0
    height_scale: float = 1.0
    hip_offset: float = 0.0
    knee_offset: float = 0.0
    girth: tuple[float, float, float] = (1.0, 1.0, 1.0)
    leg_scale: float = 1.0
    trunk_lean: float = 0.0
    factor_sd: dict[str, float] = field(default_factory=dict)
    _body: BodyShape | None = field(default=None, repr=False)
    _body_key: ShapeKey | None = field(default=None, repr=False)

    @property
    def body(self) -> BodyShape:
        """The body of the current height and girth (rebuilt when either changes)."""
        key = self.shape_key
        if self._body is None or self._body_key != key:
            self._body = self._make_body(self.width)
            self._body_key = key
        return self._body

    @property
    def shape_key(self) -> ShapeKey:
        """Everything the body depends on (for caches of renderers and tables)."""
        return self.height_m, self.width, tuple(self.girth), self.leg_scale, self.trunk_lean

    def _make_body(self, width: float) -> BodyShape:
        return BodyShape.from_height(self.height_m, width_scale=width, girth=self.girth,
                                     leg_scale=self.leg_scale, trunk_lean_rad=self.trunk_lean)

    def body_of_width(self, width: float) -> BodyShape:
        """The body of the current build with girth factor ``width`` (a candidate of the width search)."""
        return self.body if width == self.width else self._make_body(width)

    @property
    def factors(self) -> tuple[float, float, float]:
        """(knee, shoulder, elbow) factors."""
        return self.knee, self.shoulder, self.elbow


__all__ = ['Person']
