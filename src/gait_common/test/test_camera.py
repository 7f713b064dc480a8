import math

import numpy as np
import pytest

from gait_common.camera import CameraModel
from gait_common.errors import ConfigError


def test_default_camera_projects_axis_point_to_centre():
    cam = CameraModel.default(320, 240)
    uv, depth = cam.project(np.array([0.0, 5.0, 1.0]))
    assert uv == pytest.approx([160.0, 120.0])
    assert depth == pytest.approx(5.0)


def test_image_axes_follow_ground_axes():
    cam = CameraModel.default(320, 240, height_m=1.0)
    right, _ = cam.project(np.array([1.0, 5.0, 1.0]))
    up, _ = cam.project(np.array([0.0, 5.0, 2.0]))
    assert right[0] > 160.0  # +x is image right
    assert up[1] < 120.0  # +z (up) is image up (row decreases)


@pytest.mark.parametrize('pitch', [0.0, 0.2, -0.1])
def test_floor_point_inverts_projection(pitch):
    cam = CameraModel.default(640, 480, height_m=1.3, pitch_rad=pitch)
    pts = np.array([[0.5, 4.0, 0.0], [-1.0, 6.0, 0.0], [2.0, 9.0, 0.0]])
    uv, _ = cam.project(pts)
    back = cam.floor_point(uv)
    assert back == pytest.approx(pts, abs=1e-9)


def test_floor_point_above_horizon_is_nan():
    cam = CameraModel.default(320, 240)
    assert np.all(np.isnan(cam.floor_point(np.array([160.0, 50.0]))))


def test_floor_depth_matches_similar_triangles():
    cam = CameraModel.default(320, 240, height_m=1.0)
    f = cam.K[1, 1]
    p = cam.floor_point(np.array([160.0, 120.0 + 48.0]))
    assert p[1] == pytest.approx(f * 1.0 / 48.0)


def test_plane_point():
    cam = CameraModel.default(320, 240)
    p = np.array([0.7, 5.0, 1.6])
    uv, _ = cam.project(p)
    assert cam.plane_point(uv, 5.0) == pytest.approx(p)


@pytest.mark.parametrize('f', [0.0, -1.0, math.nan, math.inf])
def test_bad_focal_length_is_refused(f):
    K = np.array([[f, 0, 160], [0, f, 120], [0, 0, 1]], dtype=float)
    with pytest.raises(ConfigError, match='focal'):
        CameraModel(K, 320, 240)


def test_bad_height_and_size_are_refused():
    K = CameraModel.default(320, 240).K
    with pytest.raises(ConfigError, match=r'CameraModel.height_m must be a finite number in \(0, inf\), got 0.0'):
        CameraModel(K, 320, 240, height_m=0.0)
    with pytest.raises(ConfigError, match=r'CameraModel.width must be an int in \[1, inf\), got 0'):
        CameraModel(K, 0, 240)


def test_scaled_camera_projects_scaled_pixels():
    cam = CameraModel.default(320, 240)
    big = cam.scaled(2.0)
    p = np.array([0.3, 4.0, 0.5])
    assert big.project(p)[0] == pytest.approx(2.0 * cam.project(p)[0])


def test_positive_pitch_looks_down():
    cam = CameraModel.default(320, 240, pitch_rad=0.3)
    axis = cam.ray(np.array([160.0, 120.0]))
    assert axis[2] == pytest.approx(-np.sin(0.3))
    level = CameraModel.default(320, 240)
    floor = np.array([0.0, 3.0, 0.0])
    assert cam.project(floor)[0][1] < level.project(floor)[0][1]
