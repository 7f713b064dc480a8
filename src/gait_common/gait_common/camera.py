"""Pinhole camera over a flat floor: projection of ground-frame points and back-projection to the floor."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from gait_common.errors import ConfigError
from gait_common.validate import limits, ranged, validate

#: Focal length of the documented default camera, as a multiple of the image width (about 45 deg FOV).
DEFAULT_FOCAL_PER_WIDTH = 1.2
#: Default height of the optical centre above the floor (m).
DEFAULT_CAMERA_HEIGHT_M = 1.0


@dataclass(frozen=True)
class CameraModel:
    """An undistorted pinhole camera above the floor of the ground frame ``gait_ground``.

    The ground frame has its origin on the floor below the optical centre, x along the floor to the
    image right, y along the floor away from the camera, z up. The camera is pitched down by
    ``pitch_rad`` about its x axis.

    Parameters
    ----------
    K : (3, 3) array
        Intrinsic matrix (pixels).
    width, height : int
        Image size (pixels).
    height_m : float
        Optical centre above the floor (m).
    pitch_rad : float
        Downward pitch of the optical axis (rad); 0 = horizontal.
    """

    K: NDArray[np.float64]
    width: int = field(metadata=limits(1))
    height: int = field(metadata=limits(1))
    height_m: float = ranged(DEFAULT_CAMERA_HEIGHT_M, 0.0, lo_open=True)
    pitch_rad: float = ranged(0.0, -math.pi / 2, math.pi / 2, lo_open=True, hi_open=True)
    R_cw: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    t_cw: NDArray[np.float64] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        validate(self)
        K = np.asarray(self.K, dtype=float).reshape(3, 3)
        fx, fy = K[0, 0], K[1, 1]
        if not (math.isfinite(fx) and math.isfinite(fy) and fx > 0 and fy > 0):
            msg = f'CameraModel.K focal lengths must be finite and > 0, got fx={fx}, fy={fy}'
            raise ConfigError(msg)
        if not np.all(np.isfinite(K)):
            msg = f'CameraModel.K must be finite, got {K.tolist()}'
            raise ConfigError(msg)
        object.__setattr__(self, 'K', K)
        # World -> camera for a level camera: x_c = x_w, y_c = -z_w, z_c = y_w; then pitch down.
        level = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
        c, s = math.cos(self.pitch_rad), math.sin(self.pitch_rad)
        pitch = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
        R = pitch @ level
        centre = np.array([0.0, 0.0, self.height_m])
        object.__setattr__(self, 'R_cw', R)
        object.__setattr__(self, 't_cw', -R @ centre)

    @classmethod
    def default(cls, width: int, height: int, *, height_m: float = DEFAULT_CAMERA_HEIGHT_M,
                pitch_rad: float = 0.0) -> CameraModel:
        """The documented default camera: fx = fy = 1.2 * width, principal point at the centre."""
        f = DEFAULT_FOCAL_PER_WIDTH * width
        K = np.array([[f, 0.0, width / 2.0], [0.0, f, height / 2.0], [0.0, 0.0, 1.0]])
        return cls(K, width, height, height_m=height_m, pitch_rad=pitch_rad)

    def scaled(self, factor: float) -> CameraModel:
        """The same camera for an image resized by ``factor``."""
        K = self.K.copy()
        K[:2] *= factor
        return CameraModel(K, round(self.width * factor), round(self.height * factor),
                           height_m=self.height_m, pitch_rad=self.pitch_rad)

    def to_camera(self, points_world: np.ndarray) -> np.ndarray:
        """Ground-frame points ``(..., 3)`` to camera coordinates ``(..., 3)`` (m)."""
        p = np.asarray(points_world, dtype=np.float64)
        return p @ self.R_cw.T + self.t_cw

    def project(self, points_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project ground-frame points ``(..., 3)``.

        Returns
        -------
        uv : (..., 2) array
            Pixel coordinates (x = column, y = row).
        depth : (...) array
            Camera z (m); points with depth <= 0 are behind the camera and their uv is meaningless.
        """
        pc = self.to_camera(points_world)
        z = pc[..., 2]
        zs = np.where(z > 1e-9, z, 1e-9)
        u = self.K[0, 0] * pc[..., 0] / zs + self.K[0, 1] * pc[..., 1] / zs + self.K[0, 2]
        v = self.K[1, 1] * pc[..., 1] / zs + self.K[1, 2]
        return np.stack([u, v], axis=-1), z

    def ray(self, uv: np.ndarray) -> NDArray[np.float64]:
        """Unit viewing rays ``(..., 3)`` in the ground frame through pixels ``(..., 2)``."""
        uv = np.asarray(uv, dtype=np.float64)
        ones = np.ones(uv.shape[:-1] + (1,))
        d_cam = np.concatenate([uv, ones], axis=-1) @ np.linalg.inv(self.K).T
        d = d_cam @ self.R_cw  # camera -> world rotation is R_cw.T; row-vector form
        rays: NDArray[np.float64] = d / np.linalg.norm(d, axis=-1, keepdims=True)
        return rays

    @property
    def centre(self) -> NDArray[np.float64]:
        """Optical centre in the ground frame (m)."""
        return np.array([0.0, 0.0, self.height_m])

    def floor_point(self, uv: np.ndarray) -> np.ndarray:
        """Back-project pixels ``(..., 2)`` onto the floor z = 0.

        Returns ``(..., 3)`` ground-frame points; NaN where the ray does not meet the floor in front of
        the camera (at or above the horizon).
        """
        d = self.ray(uv)
        dz = d[..., 2]
        with np.errstate(divide='ignore', invalid='ignore'):
            t = np.where(dz < -1e-9, -self.height_m / dz, np.nan)
        return self.centre + d * t[..., None]

    def plane_point(self, uv: np.ndarray, depth_y: float) -> np.ndarray:
        """Back-project pixels ``(..., 2)`` onto the vertical plane y = ``depth_y`` (m)."""
        d = self.ray(uv)
        with np.errstate(divide='ignore', invalid='ignore'):
            t = np.where(d[..., 1] > 1e-9, depth_y / d[..., 1], np.nan)
        return self.centre + d * t[..., None]
