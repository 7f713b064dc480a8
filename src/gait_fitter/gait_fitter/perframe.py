"""The per-frame baseline: a pose search at every frame, no key frames and no motion-model timing.

Every frame independently: the 8 limb angles plus the torso x / z are optimised by a compass (pattern) search
on the RQI (``per_frame_max_evals`` evaluations, initial angle step ``per_frame_step_rad``), starting from the
previous frame's solution (shifted with the silhouette's bottom centre on the floor), or from the prior at
phase 0.25 when the heading changes or a whole silhouette follows a border-cut one. The height is measured on
the silhouette at each restart.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from gait_fitter.body import BodyShape
from gait_fitter.config import FitterConfig
from gait_fitter.fitdata import TIMING_PER_FRAME, FitResult, Frame
from gait_fitter.kinematics import sole_offsets
from gait_fitter.motion import MotionModel
from gait_fitter.optimize import optimize_pose
from gait_fitter.person import Person
from gait_fitter.scoring import Scorer

#: Bounds of the limb angles in per-frame mode (rad), ANGLE_NAMES order.
ANGLE_LO = np.array([-0.9, -0.9, 0.0, 0.0, -1.2, -1.2, 0.0, 0.0])
ANGLE_HI = np.array([1.0, 1.0, 1.5, 1.5, 1.2, 1.2, 2.0, 2.0])


class PerFrameFitter:
    """Fits each frame on its own (``mode='per_frame'``)."""

    def __init__(self, config: FitterConfig, model: MotionModel, person: Person, scorer: Scorer) -> None:
        self.config = config
        self.model = model
        self.person = person
        self.scorer = scorer
        self.stats = scorer.stats
        self._window: deque[Frame] = deque(maxlen=config.window_frames)
        self._state: np.ndarray | None = None
        self._frame: Frame | None = None
        self._yaw = 0.0
        self._partial = False

    def fit(self, fr: Frame) -> FitResult:
        """The result of valid frame ``fr``."""
        self._window.append(fr)
        cam, st = self.scorer.cam, fr.silhouette
        foot = cam.floor_point(np.array([st.feet_u, st.bottom_v]))
        if not np.all(np.isfinite(foot)):
            return fr.skipped('no_floor', 'the silhouette bottom is above the horizon')
        yaw = self._heading()
        partial = fr.partial
        if self._state is None or yaw != self._yaw or (self._partial and not partial):
            # (re)start from the prior; a silhouette cut by the image border says nothing of the height
            self._partial = partial
            a0 = self.model.angles(0.25)
            H = self._height(fr, a0, foot)
            if math.isfinite(H) and (not partial or self._state is None):
                self.person.height_m = H
            off = sole_offsets(a0, self.person.body)
            state = np.concatenate([[foot[0], -float(off[:, 2].min())], a0])
        else:
            state = self._state.copy()
            prev = self._frame
            assert prev is not None  # a state comes with its frame
            # follow the silhouette: shift by the bottom-centre motion on the floor
            p_prev = cam.floor_point(np.array([prev.silhouette.feet_u, prev.silhouette.bottom_v]))
            if np.all(np.isfinite(p_prev)):
                state[0] += float(foot[0] - p_prev[0])
        body = self.person.body
        depth_root = float(foot[1] + body.hip_width_m / 2)

        def pose_of(x: np.ndarray) -> np.ndarray:
            return np.concatenate([[x[0], depth_root, x[1], yaw], x[2:]])

        best, q, evals = optimize_pose(lambda x: self.scorer.rqi(fr, pose_of(x)), state,
                                       np.r_[0.05, 0.03, np.full(8, self.config.per_frame_step_rad)],
                                       np.r_[state[0] - 1.0, 0.3 * body.leg_length_m, ANGLE_LO],
                                       np.r_[state[0] + 1.0, 1.1 * body.leg_length_m, ANGLE_HI],
                                       max_evals=self.config.per_frame_max_evals)
        self.stats['per_frame_evals'] += evals
        self._state, self._frame, self._yaw = best, fr, yaw
        pose = pose_of(best)
        model = self.scorer.renderer.render(pose)
        q = self.scorer.full_rqi(fr, model)
        return FitResult(fr.index, fr.stamp, True, 'none', f'evaluations={evals}', TIMING_PER_FRAME, pose, model, q,
                         math.nan, math.nan, math.nan, math.nan, math.nan, -1, -1, self.person.height_m)

    def _heading(self) -> float:
        valid = [f for f in self._window if f.valid]
        if len(valid) >= 2:
            du = valid[-1].silhouette.cx - valid[0].silhouette.cx
            if abs(du) > 2.0:
                return 0.0 if du > 0 else math.pi
        return self._yaw if self._state is not None else 0.0

    def _height(self, fr: Frame, a: np.ndarray, foot: np.ndarray) -> float:
        H = self.person.height_m
        for _ in range(3):
            b = BodyShape.from_height(H)
            off = sole_offsets(a, b)
            ratio = (-float(off[:, 2].min()) + b.torso_length_m + b.neck_m + b.head_m) / H
            top = self.scorer.cam.plane_point(np.array([fr.silhouette.head_u, fr.silhouette.top_v]), foot[1] + b.hip_width_m / 2)
            if not np.all(np.isfinite(top)) or top[2] <= 0:
                return math.nan
            H = float(np.clip(top[2] / ratio, 0.5, 2.6))
        return H


__all__ = ['ANGLE_HI', 'ANGLE_LO', 'PerFrameFitter']
