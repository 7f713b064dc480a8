"""Tests of the silhouette renderer and the RQI."""

import math
from dataclasses import replace

import numpy as np
import pytest

from gait_common.camera import CameraModel
from gait_fitter.body import PART_ID, BodyShape, Superquadric
from gait_fitter.kinematics import place_on_foot
from gait_fitter.motion import MotionModel
from gait_fitter.render import SilhouetteRenderer, rqi

BODY = BodyShape.from_height(1.75)
DEPTH = 6.0


def lone_part_body(shape: Superquadric) -> BodyShape:
    """A body whose thorax is ``shape`` centred on the torso root; every other part behind the camera."""
    parts = []
    for p in BODY.parts:
        if p.name == 'thorax':
            parts.append(replace(p, shape=shape, centre=(0.0, 0.0, 0.0)))
        else:
            parts.append(replace(p, centre=(0.0, 100.0, 0.0)))  # +y of the torso = -y of ground at yaw 0
    return replace(BODY, parts=tuple(parts))


def lone_pose():
    p = np.zeros(12)
    p[1], p[2] = DEPTH, 1.0  # on the optical axis of the default camera (1.0 m high, level)
    return p


@pytest.mark.parametrize('shape, n_phi', [
    (Superquadric(0.20, 0.45, 0.02, 1.0, 1.0), 24),     # thin ellipsoid: ellipse pi a1 a2
    (Superquadric(0.25, 0.40, 0.02, 0.1, 0.1), 64),     # thin box-like: superellipse of e = 0.1
    (Superquadric(0.20, 0.45, 0.02, 1.0, 0.5), 32),
])
def test_face_on_area_matches_analytic(shape, n_phi):
    cam = CameraModel.default(640, 480)
    r = SilhouetteRenderer(lone_part_body(shape), cam, n_theta=9, n_phi=n_phi)
    mask = r.render(lone_pose())
    f = cam.K[0, 0]
    # The part's x-y plane faces the camera (part z = toward the camera); near face at DEPTH - a3.
    expected = shape.section_area() * (f / DEPTH) ** 2
    assert mask.sum() == pytest.approx(expected, rel=0.02)
    # Centred on the principal point.
    ys, xs = np.nonzero(mask)
    assert xs.mean() + 0.5 == pytest.approx(cam.K[0, 2], abs=0.5)
    assert ys.mean() + 0.5 == pytest.approx(cam.K[1, 2], abs=0.5)


def test_projected_extent_of_a_box():
    cam = CameraModel.default(640, 480)
    shape = Superquadric(0.3, 0.5, 0.01, 0.05, 0.05)
    r = SilhouetteRenderer(lone_part_body(shape), cam, n_theta=5, n_phi=64)
    ys, xs = np.nonzero(r.render(lone_pose()))
    f = cam.K[0, 0]
    assert xs.max() - xs.min() + 1 == pytest.approx(2 * 0.3 * f / DEPTH, abs=2)
    assert ys.max() - ys.min() + 1 == pytest.approx(2 * 0.5 * f / DEPTH, abs=2)


def walking_pose(phase=0.1, yaw=0.0, x=0.0):
    m = MotionModel.default()
    a = m.angles(phase)
    xyz = place_on_foot(a, BODY, stance_side='r', foot_xy=(x, 4.0), yaw=yaw)
    return np.r_[xyz, yaw, a]


def test_body_silhouette_height_and_feet_on_floor():
    cam = CameraModel.default(640, 480)
    r = SilhouetteRenderer(BODY, cam)
    mask = r.render(walking_pose(0.25))
    ys, xs = np.nonzero(mask)
    f = cam.K[1, 1]
    # The stance sole is on the floor at depth ~4 m (the near foot): its image row is below the horizon.
    floor_row = cam.K[1, 2] + f * 1.0 / (4.0 - BODY.hip_width_m / 2)
    assert ys.max() + 1 == pytest.approx(floor_row, abs=3)
    assert (ys.max() - ys.min()) == pytest.approx(f * BODY.height_m / 4.0, rel=0.06)


def test_labels_cover_mask_and_painter_order():
    cam = CameraModel.default(640, 480)
    r = SilhouetteRenderer(BODY, cam)
    p = walking_pose(0.1)
    mask, lab = r.render(p), r.render_labels(p)
    assert lab.dtype == np.uint8 and mask.dtype == bool
    np.testing.assert_array_equal(lab > 0, mask)
    assert set(np.unique(lab)) <= set(range(17))
    # Walking toward +x the right side (-y) is nearer the camera: the right thigh overwrites the pelvis
    # and the left thigh where they overlap, and the left arm is hidden behind the torso where they overlap.
    assert (lab == PART_ID['r_thigh']).sum() > (lab == PART_ID['l_thigh']).sum()
    p_left = walking_pose(0.1, yaw=math.pi, x=0.0)
    lab2 = r.render_labels(p_left)
    assert (lab2 == PART_ID['l_thigh']).sum() > (lab2 == PART_ID['r_thigh']).sum()


def test_roi_render_matches_full_render():
    cam = CameraModel.default(320, 240)
    r = SilhouetteRenderer(BODY, cam)
    p = walking_pose(0.3)
    full = r.render(p)
    x0, y0, w, h = r.bbox(p, margin_px=3)
    sub = r.render(p, roi=(x0, y0, w, h))
    assert sub.shape == (h, w)
    ys, xs = np.nonzero(full)
    assert ys.min() >= y0 and xs.min() >= x0
    np.testing.assert_array_equal(full[max(y0, 0):y0 + h, max(x0, 0):x0 + w],
                                  sub[max(-y0, 0):, max(-x0, 0):][:full.shape[0] - max(y0, 0), :full.shape[1] - max(x0, 0)])
    with pytest.raises(ValueError, match='roi'):
        r.render(p, roi=(0, 0, 0, 5))


def test_walker_behind_camera_renders_empty():
    cam = CameraModel.default(320, 240)
    p = walking_pose(0.0)
    p[1] = -3.0
    assert not SilhouetteRenderer(BODY, cam).render(p).any()


def test_rqi_edge_cases():
    a = np.zeros((4, 5), bool)
    assert rqi(a, a) == 0.0
    b = a.copy()
    b[1:3, 1:3] = True
    assert rqi(b, b) == 1.0
    assert rqi(a, b) == 0.0
    c = a.copy()
    c[1:3, 2:4] = True
    assert rqi(b, c) == pytest.approx(2 / 6)
    assert rqi(b.astype(np.uint8) * 255, c) == pytest.approx(2 / 6)
    with pytest.raises(ValueError, match=r'\(4, 5\)'):
        rqi(a, np.zeros((5, 4), bool))


def test_render_in_box_matches_render_with_bbox_roi():
    cam = CameraModel.default(320, 240)
    r = SilhouetteRenderer(BODY, cam)
    a = MotionModel.load().angles(0.3)
    pose = np.r_[0.3, 5.0, 0.9, 0.0, a]
    m, x0, y0 = r.render_in_box(pose)
    assert (x0, y0, m.shape[1], m.shape[0]) == r.bbox(pose, margin_px=1)
    assert np.array_equal(m, r.render(pose, roi=(x0, y0, m.shape[1], m.shape[0])))
    assert m.sum() == r.render(pose).sum()
