"""Tests of the DeepMimic mocap loader: frames, signs, forward kinematics, key frames, synthetic walks.

The synthetic cases use a made-up DeepMimic-style skeleton (round numbers) and need no data; the
``data`` cases read ``../shared/data/deepmimic_walk`` and skip when it is absent.
"""

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest

from gait_common.camera import CameraModel
from gait_common.names import JOINT_INDEX
from gait_fitter.body import BodyShape
from gait_fitter.kinematics import forward_kinematics
from gait_fitter.motion import MotionModel
from gait_sim.mocap import (
    DEEPMIMIC_TO_GROUND,
    DeepMimicSkeleton,
    estimate_key_frames,
    identity_frame,
    load_deepmimic,
    mocap_to_synthetic,
    quat_from_axis_angle,
    quat_to_matrix,
    resample,
    walk_from_frames,
)
from gait_sim.synthesis import SyntheticWalk, render_frames

DATA = Path(__file__).resolve().parents[3].parent / 'shared' / 'data' / 'deepmimic_walk'
needs_data = pytest.mark.skipif(not (DATA / 'humanoid3d_walk.txt').is_file(),
                                reason=f'DeepMimic walk data not found at {DATA} (optional real-data tests)')
Z = (0.0, 0.0, 1.0)  # DeepMimic lateral axis (points to the walker's right)
Y = (0.0, 1.0, 0.0)  # DeepMimic up
DEG = math.pi / 180


# ------------------------------------------------------------------------------------------------------
# A made-up skeleton with the DeepMimic humanoid's structure (not the data's numbers).

def _joint(i, name, typ, parent, x, y, z):
    return {'ID': i, 'Name': name, 'Type': typ, 'Parent': parent, 'AttachX': x, 'AttachY': y, 'AttachZ': z,
            'AttachThetaX': 0, 'AttachThetaY': 0, 'AttachThetaZ': 0}


def _skeleton_dict():
    j = [_joint(0, 'root', 'none', -1, 0, 0, 0), _joint(1, 'chest', 'spherical', 0, 0, 0.25, 0),
         _joint(2, 'neck', 'spherical', 1, 0, 0.2, 0)]
    i = 3
    for side, sz in (('right', 1.0), ('left', -1.0)):
        j += [_joint(i, f'{side}_hip', 'spherical', 0, 0, 0, 0.1 * sz),
              _joint(i + 1, f'{side}_knee', 'revolute', i, 0, -0.4, 0),
              _joint(i + 2, f'{side}_ankle', 'spherical', i + 1, 0, -0.4, 0),
              _joint(i + 3, f'{side}_shoulder', 'spherical', 1, 0, 0.25, 0.2 * sz),
              _joint(i + 4, f'{side}_elbow', 'revolute', i + 3, 0, -0.3, 0),
              _joint(i + 5, f'{side}_wrist', 'fixed', i + 4, 0, -0.25, 0)]
        i += 6
    bodies = [{'Name': f'{s}_ankle', 'Shape': 'box', 'AttachX': 0.05, 'AttachY': -0.025, 'AttachZ': 0,
               'Param0': 0.2, 'Param1': 0.05, 'Param2': 0.1} for s in ('right', 'left')]
    bodies.append({'Name': 'neck', 'Shape': 'sphere', 'AttachX': 0, 'AttachY': 0.15, 'AttachZ': 0, 'Param0': 0.2})
    return {'Skeleton': {'Joints': j}, 'BodyDefs': bodies}


@pytest.fixture(scope='module')
def skel():
    return DeepMimicSkeleton.from_json(_skeleton_dict())


def _frame(skel, *, root=(0.0, 0.9, 0.0), root_q=None, **joints):
    f = identity_frame(skel)
    sl = skel.dof_slices()
    f[sl['root_pos']] = root
    if root_q is not None:
        f[sl['root']] = root_q
    for name, v in joints.items():
        f[sl[name]] = v
    return f


def _one(skel, **kw):
    w = walk_from_frames(_frame(skel, **kw)[None], skel, dt=1 / 30, heading_window_s=0.0)
    return w, w.poses[0]


def _deg(pose, name):
    return math.degrees(pose[JOINT_INDEX[name]])


# ------------------------------------------------------------------------------------------------------
# Conventions (no data needed)

def test_frame_change_is_a_proper_rotation():
    C = DEEPMIMIC_TO_GROUND
    np.testing.assert_allclose(C @ C.T, np.eye(3))
    assert np.linalg.det(C) == pytest.approx(1.0)
    np.testing.assert_allclose(C @ [0, 1, 0], [0, 0, 1])   # their up -> our z
    np.testing.assert_allclose(C @ [0, 0, 1], [0, -1, 0])  # their z (the right hip side) -> our -y (right)


def test_quaternion_matrix():
    R = quat_to_matrix(quat_from_axis_angle(Z, 0.3))
    np.testing.assert_allclose(R @ [1, 0, 0], [math.cos(0.3), math.sin(0.3), 0], atol=1e-12)
    np.testing.assert_allclose(quat_to_matrix(np.array([2.0, 0, 0, 0])), np.eye(3))  # normalised
    with pytest.raises(ValueError, match='non-zero'):
        quat_to_matrix(np.zeros(4))


def test_skeleton_layout(skel):
    assert skel.frame_size == 43  # as the humanoid3d frames: 44 numbers with dt
    assert skel.names[3] == 'right_hip' and skel.parents[4] == 3
    bad = _skeleton_dict()
    bad['Skeleton']['Joints'][4]['Type'] = 'planar'
    with pytest.raises(ValueError, match='unsupported'):
        DeepMimicSkeleton.from_json(bad)


def test_identity_pose_handedness_and_position(skel):
    w, p = _one(skel, root=(1.0, 0.9, 0.3))
    np.testing.assert_allclose(p[:4], [1.0, -0.3, 0.9, 0.0], atol=1e-12)   # their z -> our -y
    np.testing.assert_allclose(p[4:], 0.0, atol=1e-12)
    assert w.points['l_hip'][0, 1] > w.points['r_hip'][0, 1]             # left is +y
    assert w.points['l_hip'][0, 1] - p[1] == pytest.approx(0.1)
    assert w.points['head'][0, 2] > w.points['neck'][0, 2] > p[2]


@pytest.mark.parametrize('side', ['right', 'left'])
def test_hip_flexion_about_the_lateral_axis_is_positive(skel, side):
    s = side[0]
    _, p = _one(skel, **{f'{side}_hip': quat_from_axis_angle(Z, 20 * DEG)})
    assert _deg(p, f'{s}_p_hip') == pytest.approx(20.0)
    assert _deg(p, f'{s}_knee') == pytest.approx(0.0, abs=1e-9)
    other = 'l' if s == 'r' else 'r'
    assert _deg(p, f'{other}_p_hip') == pytest.approx(0.0, abs=1e-9)


def test_knee_and_elbow_signs(skel):
    w, p = _one(skel, right_knee=-0.5, left_elbow=0.4)
    assert p[JOINT_INDEX['r_knee']] == pytest.approx(0.5)
    assert p[JOINT_INDEX['r_p_hip']] == pytest.approx(0.0, abs=1e-12)
    assert p[JOINT_INDEX['l_elbow']] == pytest.approx(0.4)
    np.testing.assert_allclose(w.knee_flexion[0], [0.0, 0.5])
    np.testing.assert_allclose(w.elbow_flexion[0], [0.4, 0.0])
    # The shank swings back when the knee flexes (ankle behind the knee).
    assert w.points['r_ankle'][0, 0] < w.points['r_knee'][0, 0]


def test_shoulder_sign(skel):
    _, p = _one(skel, right_shoulder=quat_from_axis_angle(Z, 20 * DEG), right_elbow=0.5)
    assert _deg(p, 'r_p_shoulder') == pytest.approx(20.0)
    assert p[JOINT_INDEX['r_elbow']] == pytest.approx(0.5)


def test_heading_is_a_yaw_about_our_z_and_the_angles_follow_it(skel):
    _, p = _one(skel, root_q=quat_from_axis_angle(Y, 30 * DEG), right_hip=quat_from_axis_angle(Z, 20 * DEG))
    assert math.degrees(p[3]) == pytest.approx(30.0)
    assert _deg(p, 'r_p_hip') == pytest.approx(20.0)


def test_root_tilt_counts_in_the_thigh_angle_from_the_world_vertical(skel):
    _, p = _one(skel, root_q=quat_from_axis_angle(Z, 10 * DEG))
    for name in ('l_p_hip', 'r_p_hip', 'l_p_shoulder', 'r_p_shoulder'):
        assert _deg(p, name) == pytest.approx(10.0)
    assert math.degrees(p[3]) == pytest.approx(0.0, abs=1e-9)  # a pitch is no heading change
    for name in ('l_knee', 'r_knee', 'l_elbow', 'r_elbow'):
        assert _deg(p, name) == pytest.approx(0.0, abs=1e-9)


def test_chest_twist_leaves_legs_and_heading_alone(skel):
    _, p0 = _one(skel, right_hip=quat_from_axis_angle(Z, 15 * DEG))
    _, p1 = _one(skel, right_hip=quat_from_axis_angle(Z, 15 * DEG), chest=quat_from_axis_angle(Y, 30 * DEG))
    np.testing.assert_allclose(p1[:8], p0[:8], atol=1e-12)


def _walk_frames(skel, n=120, fps=30.0, half_period_s=0.55, speed=1.2, yaw=0.0):
    """DeepMimic frames of a walk with known sagittal angles (the normative curves)."""
    motion = MotionModel.default()
    t = np.arange(n) / fps
    a = motion.angles(t / (2 * half_period_s))
    frames = []
    for i in range(n):
        kw = {'root': (speed * t[i] * math.cos(yaw), 0.9, -speed * t[i] * math.sin(yaw)),
              'root_q': quat_from_axis_angle(Y, yaw)}
        for s, side in (('l', 'left'), ('r', 'right')):
            k = 0 if s == 'l' else 1
            kw[f'{side}_hip'] = quat_from_axis_angle(Z, a[i, k])
            kw[f'{side}_knee'] = -a[i, 2 + k]
            kw[f'{side}_shoulder'] = quat_from_axis_angle(Z, a[i, 4 + k])
            kw[f'{side}_elbow'] = a[i, 6 + k]
        frames.append(_frame(skel, **kw))
    return np.array(frames), a


@pytest.mark.parametrize('yaw', [0.0, 0.7])
def test_sagittal_walk_round_trip(skel, yaw):
    frames, a = _walk_frames(skel, yaw=yaw)
    w = walk_from_frames(frames, skel, dt=1 / 30)
    np.testing.assert_allclose(w.angles, a, atol=1e-9)
    np.testing.assert_allclose(w.poses[:, 3], yaw, atol=1e-9)
    assert w.fps == pytest.approx(30.0)


def test_hip_key_frames_of_the_normative_walk(skel):
    frames, _ = _walk_frames(skel, n=120)
    w = walk_from_frames(frames, skel, dt=1 / 30)
    k = estimate_key_frames(w, 'hip')
    assert len(k.times) >= 6
    assert all(a != b for a, b in itertools.pairwise(k.sides))
    # Phase 0 = right heel strike: the keys sit at multiples of 0.5 of the generating phase.
    true_phase = k.times / (2 * 0.55)
    off = true_phase - np.round(true_phase * 2) / 2
    assert np.abs(off).max() < 0.03
    assert all((s == 'r') == (round(2 * p) % 2 == 0) for s, p in zip(k.sides, np.round(true_phase * 2) / 2, strict=True))
    assert k.half_period_s == pytest.approx(0.55, rel=0.03)
    assert np.all(np.diff(k.phases) > 0) and 0 <= k.phases[0] < 1
    np.testing.assert_allclose(np.interp(k.times, w.times, k.phases), k.key_phases, atol=1e-3)
    with pytest.raises(ValueError, match='method'):
        estimate_key_frames(w, 'nope')


def test_resample_slerps(skel):
    frames = np.array([_frame(skel, right_hip=quat_from_axis_angle(Z, 0.0), root=(0.0, 0.9, 0.0)),
                       _frame(skel, right_hip=quat_from_axis_angle(Z, 40 * DEG), root=(0.1, 0.9, 0.0))])
    w = walk_from_frames(frames, skel, dt=0.1)
    r = resample(w, 20.0)
    assert r.n_frames == 3
    np.testing.assert_allclose(np.degrees(r.angle('r_p_hip')), [0.0, 20.0, 40.0], atol=1e-9)
    np.testing.assert_allclose(r.poses[:, 0], [0.0, 0.05, 0.1], atol=1e-12)
    with pytest.raises(ValueError):
        resample(w, 0.0)


def _write_motion(path, frames, dt, loop):
    rows = [[dt] + f.tolist() for f in frames]
    rows[-1][0] = 0.0
    path.write_text(json.dumps({'Loop': loop, 'Frames': rows}))


def test_wrap_loop_accumulates_the_root_advance(skel, tmp_path):
    frames = np.array([_frame(skel, root=(x, 0.9, z), right_knee=-q)
                       for x, z, q in ((0.0, 0.0, 0.1), (0.3, 0.05, 0.2), (0.6, 0.1, 0.3))])
    motion = tmp_path / 'loop.txt'
    _write_motion(motion, frames, 0.1, 'wrap')
    skel_file = tmp_path / 'humanoid3d.txt'
    skel_file.write_text(json.dumps(_skeleton_dict()))
    w = load_deepmimic(motion, loop_cycles=3)
    assert w.n_frames == 3 * 2 + 1 and w.cycle_period_s == pytest.approx(0.2)
    np.testing.assert_allclose(w.times, np.arange(7) * 0.1, atol=1e-12)
    # Ours: x = their x, y = -their z; each cycle advances by (0.6, -0.1) in x/y.
    np.testing.assert_allclose(w.poses[:, 0], [0.0, 0.3, 0.6, 0.9, 1.2, 1.5, 1.8], atol=1e-12)
    np.testing.assert_allclose(w.poses[:, 1], [0.0, -0.05, -0.1, -0.15, -0.2, -0.25, -0.3], atol=1e-12)
    np.testing.assert_allclose(w.poses[:, 2], 0.9)
    np.testing.assert_allclose(w.knee_flexion[:, 1], [0.1, 0.2, 0.1, 0.2, 0.1, 0.2, 0.3])  # last frame closes
    # Heading of a looping file: the per-cycle advance direction.
    np.testing.assert_allclose(w.poses[:, 3], math.atan2(-0.1, 0.6))
    once = tmp_path / 'once.txt'
    _write_motion(once, frames, 0.1, 'none')
    assert load_deepmimic(once, skeleton=skel).n_frames == 3
    with pytest.raises(ValueError, match='loop_cycles'):
        load_deepmimic(once, loop_cycles=2, skeleton=skel)


def test_mocap_to_synthetic_plants_the_feet(skel):
    frames, _ = _walk_frames(skel, n=100)
    w = walk_from_frames(frames, skel, dt=1 / 30)
    body = BodyShape.from_height(1.7)
    for direction in (1, -1):
        s = mocap_to_synthetic(w, body=body, direction=direction, depth_y_m=5.0, key_method='hip')
        assert isinstance(s, SyntheticWalk) and s.n_frames == 100 and s.direction == direction
        np.testing.assert_allclose(s.poses[:, 4:], w.angles)
        np.testing.assert_allclose(s.poses[:, 3], 0.0 if direction == 1 else math.pi)
        assert np.mean(s.poses[:, 1]) == pytest.approx(5.0)
        sk = forward_kinematics(s.poses, body)
        assert len(s.footprints) >= 5
        for fp in s.footprints:
            if fp.first_frame < 0:
                continue
            sole = sk[f'{fp.side}_sole'][fp.first_frame:fp.last_frame + 1]
            np.testing.assert_allclose(sole[:, :2], np.broadcast_to(fp.xy, sole[:, :2].shape), atol=1e-9)
        lowest = np.minimum(sk['l_sole'][:, 2], sk['r_sole'][:, 2])
        np.testing.assert_allclose(lowest, 0.0, atol=1e-9)
        assert np.all(np.diff(s.poses[:, 0]) * direction > 0)  # progresses
        assert s.scales['kappa'] == pytest.approx(1.0, abs=0.1)  # the normative curves: kappa ~ 1


# ------------------------------------------------------------------------------------------------------
# Real data

@pytest.fixture(scope='module')
def walk3():
    return load_deepmimic(DATA / 'humanoid3d_walk.txt', loop_cycles=3)


@pytest.mark.data
@needs_data
def test_real_skeleton_and_cycle():
    sk = DeepMimicSkeleton.load(DATA / 'humanoid3d.txt')
    assert len(sk.names) == 15 and sk.frame_size == 43
    assert sk.offsets[sk.index['right_hip'], 2] > 0  # right hip at +z: their z points right
    w = load_deepmimic(DATA / 'humanoid3d_walk.txt')
    assert w.n_frames == 39 and w.fps == pytest.approx(30.0, rel=1e-3)
    assert w.cycle_period_s == pytest.approx(38 * 0.033332, rel=1e-6)
    # Walks along +x with the hips ~0.85 m up, left hip on +y, feet on the floor (z = 0).
    assert w.poses[-1, 0] - w.poses[0, 0] == pytest.approx(1.24, abs=0.01)
    assert np.all(np.abs(w.poses[:, 1]) < 0.03) and np.all(np.abs(w.poses[:, 2] - 0.86) < 0.03)
    assert np.all(w.points['l_hip'][:, 1] > w.points['r_hip'][:, 1])
    assert np.abs(w.foot_heights.min(axis=0)).max() < 0.01
    np.testing.assert_allclose(w.poses[:, 3], 0.0, atol=1e-9)
    assert np.ptp(np.degrees(w.pelvis_yaw)) < 20  # the raw pelvis heading swings a few degrees


@pytest.mark.data
@needs_data
def test_real_angles_are_plausible_walking_ranges(walk3):
    d = {n: np.degrees(walk3.angle(n)) for n in ('l_p_hip', 'r_p_hip', 'l_knee', 'r_knee', 'l_p_shoulder',
                                                  'r_p_shoulder', 'l_elbow', 'r_elbow')}
    for s in 'lr':
        hip, knee = d[f'{s}_p_hip'], d[f'{s}_knee']
        assert -20 < hip.min() < -8 and 22 < hip.max() < 35
        assert 0 <= knee.min() < 10 and 55 < knee.max() < 80
        assert -35 < d[f'{s}_p_shoulder'].min() < -10 and 5 < d[f'{s}_p_shoulder'].max() < 25
        assert d[f'{s}_elbow'].min() > 0 and d[f'{s}_elbow'].max() < 60
    # The sagittal knee is the DeepMimic knee (it is a hinge in the leg's plane), up to the leg's tilt.
    np.testing.assert_allclose(walk3.angles[:, 2:4], walk3.knee_flexion, atol=3 * DEG)
    # Periodic: cycle c+1 repeats cycle c; left = right half a cycle later (the file is symmetric).
    n = 38
    np.testing.assert_allclose(walk3.angles[n:2 * n], walk3.angles[:n], atol=1e-9)
    np.testing.assert_allclose(d['l_p_hip'][:2 * n], d['r_p_hip'][19:19 + 2 * n], atol=2.0)
    # The seam of the loop (the last frame against the first) is small.
    assert np.abs(np.degrees(walk3.angles[n] - walk3.angles[n - 1])).max() < 10


@pytest.mark.data
@needs_data
def test_real_key_frames(walk3):
    half = 19 * 0.033332
    found = {}
    for method in ('feet', 'hip', 'head'):
        k = estimate_key_frames(walk3, method)
        found[method] = k
        assert len(k.times) >= 5
        assert all(a != b for a, b in itertools.pairwise(k.sides))
        np.testing.assert_allclose(np.diff(k.times), half, atol=0.01)
        for i, s in zip(k.indices, k.sides, strict=True):  # the leading leg is the striking one
            lead, trail = ('r_p_hip', 'l_p_hip') if s == 'r' else ('l_p_hip', 'r_p_hip')
            assert walk3.angle(lead)[i] > 0.25 > walk3.angle(trail)[i] + 0.25
    # Heel strike ~1 frame before the widest step; the head is lowest ~1 frame after it.
    ft, hp, hd = found['feet'].times, found['hip'].times, found['head'].times
    for t in ft[ft < walk3.times[-1] - 0.1]:  # (the last head valley is past the end)
        assert np.min(np.abs(hp - t)) < 2 / 30 and np.min(np.abs(hd - t)) < 3 / 30


@pytest.mark.data
@needs_data
def test_real_long_walk_with_turns():
    w = load_deepmimic(DATA / 'humanoid3d_long_walk1.txt')
    assert w.n_frames == 3936 and w.fps == pytest.approx(120.0, rel=1e-3)
    assert np.ptp(w.poses[:, 3]) > math.pi  # it turns (unwrapped heading)
    lo, hi = np.percentile(np.degrees(w.angles), [1, 99], axis=0)
    assert np.all(lo[:2] > -20) and np.all(hi[:2] < 35)  # hips
    assert np.all(lo[2:4] > 0) and np.all(hi[2:4] < 80)  # knees
    k = estimate_key_frames(w, 'feet')
    assert 45 <= len(k.times) <= 55
    assert 0.55 < k.half_period_s < 0.75 and np.diff(k.times).max() < 1.0
    r = resample(w, 30.0)
    assert r.fps == pytest.approx(30.0) and abs(r.times[-1] - w.times[-1]) < 1 / 30
    j = np.searchsorted(w.times, r.times[120])  # near-coincident sample, within half a 120 Hz frame
    np.testing.assert_allclose(r.angles[120], w.angles[j], atol=3 * DEG)
    # Rendered with its turns: the planted feet still do not slide.
    body = BodyShape.from_height(1.75)
    s = mocap_to_synthetic(r, body=body, yaw='mocap', depth_y_m=6.0)
    sk = forward_kinematics(s.poses, body)
    assert np.ptp(s.poses[:, 3]) > math.pi
    for fp in s.footprints:
        if fp.first_frame >= 0:
            sole = sk[f'{fp.side}_sole'][fp.first_frame:fp.last_frame + 1, :2]
            np.testing.assert_allclose(sole, np.broadcast_to(fp.xy, sole.shape), atol=1e-9)


@pytest.mark.data
@needs_data
def test_real_walk_renders_with_planted_feet(walk3):
    body = BodyShape.from_height(1.75)
    s = mocap_to_synthetic(walk3, body=body, direction=-1, depth_y_m=5.0, fps=25.0)
    assert s.fps == pytest.approx(25.0) and s.n_frames == 95
    sk = forward_kinematics(s.poses, body)
    for fp in s.footprints:
        if fp.first_frame < 0:
            continue
        sole = sk[f'{fp.side}_sole'][fp.first_frame:fp.last_frame + 1]
        np.testing.assert_allclose(sole[:, :2], np.broadcast_to(fp.xy, sole[:, :2].shape), atol=1e-9)
        assert sole[:, 2].max() < 0.02  # planted: at most a slight heel-rise-like lift
    assert np.all(np.diff(s.poses[:, 0]) < 0)  # walks toward -x
    assert len(s.key_frame_indices) >= 5 and np.all(np.diff(s.key_frame_indices) > 0)
    cam = CameraModel.default(320, 240)
    frames = render_frames(s, cam, textured=False)
    for _ in range(2):
        img, mask = next(frames)
        assert img.shape == (240, 320, 3) and 500 < mask.sum() < 0.3 * mask.size
