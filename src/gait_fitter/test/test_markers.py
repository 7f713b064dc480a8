"""Tests of the RViz body meshes (visualization_msgs/MarkerArray)."""

from collections import Counter

import cv2
import numpy as np
import pytest
from builtin_interfaces.msg import Time
from visualization_msgs.msg import Marker

from gait_common.camera import CameraModel
from gait_common.names import GROUND_FRAME
from gait_fitter.body import PART_ID, PART_NAMES, BodyShape, Superquadric
from gait_fitter.kinematics import forward_kinematics
from gait_fitter.markers import BodyMarkers, body_markers, superquadric_mesh
from gait_fitter.render import SilhouetteRenderer
from gait_sim.synthesis import synthesize_walk


@pytest.fixture(scope='module')
def walk():
    return synthesize_walk(n_frames=30, fps=25.0, height_m=1.75, depth_y_m=4.0, start_phase=0.1)


@pytest.fixture(scope='module')
def bm(walk):
    return BodyMarkers(walk.body)


def _pts(marker):
    return np.array([[p.x, p.y, p.z] for p in marker.points])


def test_sixteen_meshes_with_header_ids_and_colours(bm, walk):
    stamp = Time(sec=12, nanosec=345)
    arr = bm.make(walk.poses[0], stamp)
    assert len(arr.markers) == 16
    assert [m.id for m in arr.markers] == [PART_ID[n] for n in PART_NAMES]
    for m in arr.markers:
        assert m.header.frame_id == GROUND_FRAME == 'gait_ground'
        assert (m.header.stamp.sec, m.header.stamp.nanosec) == (12, 345)
        assert m.header.stamp is not stamp
        assert m.ns == 'gait_body' and m.type == Marker.TRIANGLE_LIST and m.action == Marker.ADD
        assert (m.scale.x, m.scale.y, m.scale.z) == (1.0, 1.0, 1.0) and m.pose.orientation.w == 1.0
        assert len(m.points) == 3 * bm.triangles_per_part and m.color.a == 1.0
    assert len({(m.color.r, m.color.g, m.color.b) for m in arr.markers}) == 16
    # Ids are stable from call to call, so each array replaces the previous meshes.
    arr2 = bm.make(walk.poses[5], Time(sec=13), frame_id='other')
    assert [m.id for m in arr2.markers] == [m.id for m in arr.markers]
    assert arr2.markers[0].header.frame_id == 'other' and arr2.markers[0].header.stamp.sec == 13
    assert not np.allclose(_pts(arr2.markers[10]), _pts(arr.markers[10]))


def test_one_shot_function_and_int_stamp(walk):
    arr = body_markers(walk.poses[0], walk.body, stamp=1_500_000_007, ns='fit', frame_id='gait_ground')
    assert len(arr.markers) == 16 and arr.markers[3].ns == 'fit'
    assert (arr.markers[3].header.stamp.sec, arr.markers[3].header.stamp.nanosec) == (1, 500_000_007)


def test_bad_pose_raises(bm):
    with pytest.raises(ValueError, match='pose'):
        bm.make(np.zeros(11), Time())
    with pytest.raises(ValueError, match='pose'):
        bm.make(np.full(12, np.nan), Time())


@pytest.mark.parametrize('sq', [Superquadric(0.1, 0.2, 0.15), Superquadric(0.05, 0.2, 0.04, 1.0, 0.6, 0.3, 0.3),
                                Superquadric(0.02, 0.08, 0.03, 0.5, 0.4, -0.2, 0.2)])
def test_mesh_is_closed_outward_and_has_the_volume(sq):
    v, t = superquadric_mesh(sq, 17, 32)
    # Closed: every edge is shared by exactly two triangles, in opposite directions.
    edges = Counter()
    for a, b, c in t:
        for e in ((a, b), (b, c), (c, a)):
            edges[e] += 1
    assert all(n == 1 for n in edges.values()) and all(edges[(b, a)] == 1 for a, b in edges)
    # Outward winding and the enclosed volume (divergence theorem) close to the analytic one.
    p0, p1, p2 = v[t[:, 0]], v[t[:, 1]], v[t[:, 2]]
    n = np.cross(p1 - p0, p2 - p0)
    assert np.all(np.einsum('ij,ij->i', n, (p0 + p1 + p2) / 3) > 0)
    vol = np.einsum('ij,ij->i', p0, np.cross(p1, p2)).sum() / 6
    assert vol == pytest.approx(sq.volume(), rel=0.05)
    # Vertices are on the surface.
    np.testing.assert_allclose(sq.inside_outside(v), 1.0, atol=1e-6)


def test_vertices_follow_the_kinematics_and_the_rendered_body(bm, walk):
    cam = CameraModel.default(640, 480)
    ren = SilhouetteRenderer(walk.body, cam)
    for i in (0, 7, 19):
        pose = walk.poses[i]
        arr = bm.make(pose, Time())
        T = forward_kinematics(pose, walk.body).part_transforms
        mask = cv2.dilate(ren.render(pose).astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
        x0, y0, w, h = ren.bbox(pose, margin_px=2)
        for name, m in zip(PART_NAMES, arr.markers, strict=True):
            pw = _pts(m)
            # Back in the part frame, every vertex is on the part's superquadric.
            local = (pw - T[name][:3, 3]) @ T[name][:3, :3]
            np.testing.assert_allclose(walk.body.part(name).shape.inside_outside(local), 1.0, atol=1e-6)
            uv, z = cam.project(pw)
            assert np.all(z > 0)
            assert np.all((uv[:, 0] >= x0) & (uv[:, 0] <= x0 + w) & (uv[:, 1] >= y0) & (uv[:, 1] <= y0 + h))
            px = np.clip(uv.astype(int), 0, [cam.width - 1, cam.height - 1])
            assert mask[px[:, 1], px[:, 0]].mean() > 0.99


def test_resolution_and_alpha(walk):
    b = BodyMarkers(BodyShape.from_height(1.6), n_theta=5, n_phi=8, alpha=0.5)
    assert b.triangles_per_part == 2 * 8 * 3
    arr = b.make(walk.poses[0], Time())
    assert all(m.color.a == 0.5 for m in arr.markers)
    with pytest.raises(ValueError):
        BodyMarkers(walk.body, alpha=2.0)
    with pytest.raises(ValueError):
        superquadric_mesh(Superquadric(0.1, 0.1, 0.1), 2, 8)
