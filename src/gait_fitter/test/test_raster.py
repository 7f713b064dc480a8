"""Tests of the compiled render and alignment kernels against the numpy / OpenCV computations they replace."""

import cv2
import numpy as np
import pytest

from gait_common.camera import CameraModel
from gait_fitter import raster
from gait_fitter.body import BodyShape
from gait_fitter.kinematics import SEGMENT_ORDER, forward_kinematics
from gait_fitter.motion import MotionModel
from gait_fitter.render import _INSET_PX, _SCALE, SilhouetteRenderer

BODY = BodyShape.from_height(1.75, trunk_lean_rad=0.1)


def poses(n=6, seed=3):
    rng = np.random.default_rng(seed)
    m = MotionModel.load()
    for phase in rng.uniform(0, 1, n):
        a = m.angles(float(phase)) * rng.uniform(0.7, 1.3)
        yield np.r_[rng.uniform(-1, 1), rng.uniform(4, 6), 0.9, rng.uniform(-0.5, 0.5), a]


def inset_reference(V, sizes, d):
    """Every edge of each packed convex polygon moved inward by ``d``, one polygon at a time."""
    W, ok, e = np.empty_like(V), [], 0
    for n in sizes:
        P = V[e:e + n]
        area2 = np.sum(P[:, 0] * np.roll(P[:, 1], -1) - P[:, 1] * np.roll(P[:, 0], -1))
        edge = np.roll(P, -1, axis=0) - P
        edge /= np.maximum(np.hypot(edge[:, 0], edge[:, 1]), 1e-9)[:, None]
        n_out = np.sign(area2 if area2 else 1.0) * np.stack([-edge[:, 1], edge[:, 0]], axis=1)
        n_in = np.roll(n_out, 1, axis=0)
        k = d / np.maximum(1.0 + np.sum(n_in * n_out, axis=1), 0.2)
        Q = P + k[:, None] * (n_in + n_out)
        area2_q = np.sum(Q[:, 0] * np.roll(Q[:, 1], -1) - Q[:, 1] * np.roll(Q[:, 0], -1))
        W[e:e + n] = Q
        ok.append(n >= 3 and area2 * area2_q > 0 and abs(area2_q) < abs(area2))
        e += n
    return W, np.array(ok)


def test_segments_match_forward_kinematics():
    r = SilhouetteRenderer(BODY, CameraModel.default(320, 240))
    for p in poses():
        ref = forward_kinematics(p, BODY).segment_transforms
        T = raster.segments(p, r.dims)
        for i, name in enumerate(SEGMENT_ORDER):
            np.testing.assert_allclose(T[i], ref[name], atol=1e-12)


def test_projection_matches_the_camera_of_forward_kinematics():
    cam = CameraModel.default(320, 240)
    r = SilhouetteRenderer(BODY, cam)
    for p in poses():
        uv, z = r.project(p)
        segs = forward_kinematics(p, BODY).segment_transforms
        for i, part in enumerate(BODY.parts):
            T = segs[part.segment]
            world = r.points[i] @ T[:3, :3].T + T[:3, 3]
            uv0, z0 = cam.project(world)
            np.testing.assert_allclose(uv[i], uv0, atol=1e-8)
            np.testing.assert_allclose(z[i], z0, atol=1e-12)


@pytest.mark.parametrize('seed', range(8))
def test_hull_has_the_vertices_of_opencvs(seed):
    rng = np.random.default_rng(seed)
    pts = rng.normal(size=(60, 2)) * (30, 8)
    pts[:5] = pts[5]  # repeated points (a superquadric's pole)
    pts[10:14] = pts[20] + np.outer([1, 2, 3, 4], [3.0, 0.0])  # collinear runs
    p32 = pts.astype(np.float32).astype(float)
    idx = np.empty(len(p32) + 1, np.int64)
    n = raster.hull(p32[:, 0].copy(), p32[:, 1].copy(), idx)
    ours = {tuple(v) for v in p32[idx[:n]]}
    ref = {tuple(v) for v in cv2.convexHull(pts.astype(np.float32)).reshape(-1, 2).astype(float)}
    assert ours == ref
    assert len(ours) == n  # each vertex once


def test_hull_of_collinear_or_equal_points_is_degenerate():
    idx = np.empty(8, np.int64)
    u, v = np.arange(5.0), 2 * np.arange(5.0)
    assert raster.hull(u, v, idx) <= 2
    assert raster.hull(np.ones(4), np.ones(4), idx) == 1


def test_inset_fixed_matches_a_reference_inset():
    r = SilhouetteRenderer(BODY, CameraModel.default(320, 240))
    for p in poses():
        uv, z = r.project(p)
        V, sizes, parts = raster.hulls_packed(uv, z)
        assert list(parts) == list(range(16))
        fixed, ok = raster.inset_fixed(V, sizes, _INSET_PX, 10.5, 20.5, _SCALE)
        W, ok0 = inset_reference(V, sizes, _INSET_PX)
        np.testing.assert_array_equal(ok, ok0)
        ref = np.rint((W - (10.5, 20.5)) * _SCALE).astype(np.int32)
        assert np.abs(fixed.astype(int) - ref).max() <= 1  # one 1/16 pixel at most (a rounding tie)


def test_parts_behind_the_camera_are_not_hulled():
    r = SilhouetteRenderer(BODY, CameraModel.default(320, 240))
    p = next(poses())
    uv, z = r.project(p)
    z = z.copy()
    z[3, 0] = 0.0
    _, sizes, parts = raster.hulls_packed(uv, z)
    assert 3 not in parts and len(sizes) == 15


def test_best_slide_finds_a_known_shift():
    m = np.zeros((10, 6), np.uint8)
    m[2:8, 1:5] = 1  # a 6 x 4 block, at image column bx + 1
    bx, by, shift = 20, 5, 7
    sil = np.zeros((30, 60), np.uint8)
    sil[by + 2:by + 8, bx + 1 + shift:bx + 5 + shift] = 1
    lp, rp = raster.slide_reach(m, bx, int(sil.sum()), float(bx + 3 + shift), 3)
    assert lp == 3 and rp == 3 + shift  # the window reaches the centroid slide
    win = np.zeros((10, 6 + lp + rp), np.float32)
    win[:, :] = sil[by:by + 10, bx - lp:bx + 6 + rp]
    inter = cv2.matchTemplate(win, m.astype(np.float32), cv2.TM_CCORR)[0]
    best, k, sub = raster.best_slide(inter, m, bx - lp, 60, int(sil.sum()))
    assert best == pytest.approx(1.0)
    assert k - lp + sub == pytest.approx(shift)


def test_best_slide_counts_only_model_pixels_inside_the_image():
    m = np.ones((4, 4), np.uint8)
    inter = np.array([6, 7, 8], np.float32)
    # the model's first column at image columns -2, -1, 0 of a 10-wide image: 8, 12, 16 of its pixels inside, so
    # the RQIs are 6/10, 7/13, 8/16 (counting all 16 everywhere would pick the last slide)
    best, k, sub = raster.best_slide(inter, m, -2, 10, 8)
    assert (k, sub) == (0, 0.0)
    assert best == pytest.approx(0.6)
