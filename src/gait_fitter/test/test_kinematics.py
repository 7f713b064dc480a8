"""Tests of the 12-DOF forward kinematics, the pivot-foot placement and the closed-chain geometry."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gait_common.names import JOINT_INDEX as J
from gait_fitter.body import PART_NAMES, BodyShape
from gait_fitter.kinematics import (
    closed_chain_hip_angle,
    forward_kinematics,
    place_on_foot,
    sole_offsets,
    step_length,
)

BODY = BodyShape.from_height(1.75)


def pose(**kw):
    p = np.zeros(12)
    p[J['torso_z']] = BODY.leg_length_m
    for k, v in kw.items():
        p[J[k]] = v
    return p


def heading(yaw):
    return np.array([math.cos(yaw), math.sin(yaw), 0.0])


def test_standing_pose_points():
    s = forward_kinematics(pose(), BODY)
    for side in 'lr':
        assert s[f'{side}_sole'][2] == pytest.approx(0.0, abs=1e-12)
        assert s[f'{side}_ankle'][2] == pytest.approx(BODY.ankle_height_m)
        assert s[f'{side}_knee'][2] == pytest.approx(BODY.leg_length_m - BODY.thigh_m)
        assert s[f'{side}_shoulder'][2] == pytest.approx(BODY.leg_length_m + BODY.torso_length_m)
        assert s[f'{side}_heel'][0] == pytest.approx(-BODY.heel_m)
        assert s[f'{side}_toe'][0] == pytest.approx(BODY.foot_length_m - BODY.heel_m)
    assert s['head_top'][2] == pytest.approx(BODY.height_m)
    # Left of the walking direction (+x) is +y.
    assert s['l_hip'][1] == pytest.approx(BODY.hip_width_m / 2)
    assert s['r_shoulder'][1] == pytest.approx(-BODY.shoulder_width_m / 2)


@pytest.mark.parametrize('yaw', [0.0, math.pi, 0.7])
@pytest.mark.parametrize('side', 'lr')
def test_straight_leg_hand_computed(yaw, side):
    a = 0.4
    p = pose(torso_yaw=yaw, **{f'{side}_p_hip': a})
    p[J['torso_x']], p[J['torso_y']] = 1.0, 3.0
    s = forward_kinematics(p, BODY)
    d = s[f'{side}_ankle'] - s[f'{side}_hip']
    L = BODY.hip_ankle_m
    np.testing.assert_allclose(d @ heading(yaw), L * math.sin(a), atol=1e-12)
    np.testing.assert_allclose(d[2], -L * math.cos(a), atol=1e-12)
    # The knee is ahead of the hip in the walking direction.
    assert (s[f'{side}_knee'] - s[f'{side}_hip']) @ heading(yaw) > 0


@pytest.mark.parametrize('yaw', [0.0, math.pi])
def test_joint_signs(yaw):
    fwd = heading(yaw)
    s0 = forward_kinematics(pose(torso_yaw=yaw), BODY)
    # + knee flexion: the shank turns backward, the ankle goes behind the knee.
    s = forward_kinematics(pose(torso_yaw=yaw, l_knee=0.5, r_knee=0.5), BODY)
    for side in 'lr':
        assert (s[f'{side}_ankle'] - s[f'{side}_knee']) @ fwd == pytest.approx(-BODY.shank_m * math.sin(0.5))
    # + shoulder: elbow ahead of the shoulder.
    s = forward_kinematics(pose(torso_yaw=yaw, l_p_shoulder=0.3, r_p_shoulder=0.3), BODY)
    for side in 'lr':
        assert (s[f'{side}_elbow'] - s[f'{side}_shoulder']) @ fwd == pytest.approx(BODY.upper_arm_m * math.sin(0.3))
    # + elbow flexion: the forearm turns forward and up.
    s = forward_kinematics(pose(torso_yaw=yaw, l_elbow=0.6, r_elbow=0.6), BODY)
    for side in 'lr':
        d = s[f'{side}_wrist'] - s[f'{side}_elbow']
        assert d @ fwd == pytest.approx(BODY.forearm_m * math.sin(0.6))
        assert s[f'{side}_wrist'][2] > s0[f'{side}_wrist'][2]
    # Left of the walking direction.
    left = np.cross([0.0, 0.0, 1.0], fwd)
    assert (s0['l_hip'] - s0['r_hip']) @ left == pytest.approx(BODY.hip_width_m)
    assert (s0['l_shoulder'] - s0['r_shoulder']) @ left == pytest.approx(BODY.shoulder_width_m)


def test_feet_stay_level():
    s = forward_kinematics(pose(l_p_hip=0.4, l_knee=0.9, r_p_hip=-0.3, r_knee=0.2, torso_yaw=1.0), BODY)
    for side in 'lr':
        assert s[f'{side}_heel'][2] == pytest.approx(s[f'{side}_toe'][2])
        R = s.segment_transforms[f'{side}_foot'][:3, :3]
        np.testing.assert_allclose(R[:, 2], [0, 0, 1], atol=1e-12)


def test_part_transforms_are_rigid_and_complete():
    s = forward_kinematics(pose(l_p_hip=0.3, r_knee=0.6, l_elbow=1.0, torso_yaw=2.0), BODY)
    assert set(s.part_transforms) == set(PART_NAMES)
    for T in s.part_transforms.values():
        R = T[:3, :3]
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)
        np.testing.assert_array_equal(T[3], [0, 0, 0, 1])


def test_vectorised_matches_single():
    rng = np.random.default_rng(1234)
    P = rng.uniform(-0.8, 0.8, size=(5, 12))
    s = forward_kinematics(P, BODY)
    assert s['l_toe'].shape == (5, 3) and s.part_transforms['head'].shape == (5, 4, 4)
    for i in range(5):
        si = forward_kinematics(P[i], BODY)
        for k in si.points:
            np.testing.assert_allclose(s[k][i], si[k], atol=1e-12)


def test_pose_shape_error():
    with pytest.raises(ValueError, match=r'\(12,\)'):
        forward_kinematics(np.zeros(11), BODY)


def test_place_on_foot_puts_sole_on_floor():
    rng = np.random.default_rng(1234)
    for _ in range(20):
        angles = rng.uniform(-0.6, 0.9, size=8)
        side = rng.choice(['l', 'r'])
        xy = rng.uniform(-3, 3, size=2)
        yaw = rng.uniform(-math.pi, math.pi)
        xyz = place_on_foot(angles, BODY, stance_side=side, foot_xy=xy, yaw=yaw)
        s = forward_kinematics(np.r_[xyz, yaw, angles], BODY)
        np.testing.assert_allclose(s[f'{side}_sole'], [xy[0], xy[1], 0.0], atol=1e-12)


def test_place_on_foot_vectorised():
    rng = np.random.default_rng(1)
    A = rng.uniform(-0.5, 0.5, size=(6, 8))
    sides = np.array(list('lrlrrl'))
    xy = rng.uniform(-1, 1, size=(6, 2))
    yaw = rng.uniform(-3, 3, size=6)
    xyz = place_on_foot(A, BODY, stance_side=sides, foot_xy=xy, yaw=yaw)
    s = forward_kinematics(np.column_stack([xyz, yaw, A]), BODY)
    for i, side in enumerate(sides):
        np.testing.assert_allclose(s[f'{side}_sole'][i, :2], xy[i], atol=1e-12)
        assert s[f'{side}_sole'][i, 2] == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ValueError, match='stance_side'):
        place_on_foot(A[0], BODY, stance_side='x', foot_xy=(0, 0), yaw=0.0)


def test_sole_offsets_and_step_length():
    angles = np.array([0.3, -0.2, 0.0, 0.0, 0, 0, 0, 0])
    off = sole_offsets(angles, BODY)
    assert off.shape == (2, 3)
    L = BODY.hip_ankle_m
    assert step_length(angles, BODY) == pytest.approx(L * (math.sin(0.3) + math.sin(0.2)))


@pytest.mark.parametrize('step', [0.0, 0.3, 0.7, 1.2])
def test_closed_chain_straight_legs(step):
    L = BODY.hip_ankle_m
    lead, trail = closed_chain_hip_angle(step, L)
    assert lead == pytest.approx(math.asin(step / (2 * L)))
    assert trail == pytest.approx(-lead)
    xyz = place_on_foot(np.array([trail, lead, 0, 0, 0, 0, 0, 0]), BODY, stance_side='l', foot_xy=(0, 0), yaw=0.0)
    s = forward_kinematics(np.r_[xyz, 0.0, trail, lead, 0, 0, 0, 0, 0, 0], BODY)
    assert s['r_sole'][2] == pytest.approx(0.0, abs=1e-12)  # the chain closes on the floor
    assert s['r_sole'][0] - s['l_sole'][0] == pytest.approx(step)


def test_closed_chain_with_knee_flexion_matches_fk():
    k, step = 0.35, 0.6
    lead, trail = closed_chain_hip_angle(step, BODY.hip_ankle_m, knee_flex_rad=k, thigh_m=BODY.thigh_m)
    assert lead > -trail  # the flexed knee moves both thighs forward
    angles = np.array([lead, trail, k, k, 0, 0, 0, 0])
    xyz = place_on_foot(angles, BODY, stance_side='r', foot_xy=(0, 0), yaw=math.pi)
    s = forward_kinematics(np.r_[xyz, math.pi, angles], BODY)
    assert s['l_sole'][2] == pytest.approx(0.0, abs=1e-12)
    assert s['r_sole'][0] - s['l_sole'][0] == pytest.approx(step)  # left leads toward -x


def test_closed_chain_errors():
    with pytest.raises(ValueError, match='exceeds'):
        closed_chain_hip_angle(2.0, 0.9)
    with pytest.raises(ValueError, match='leg_length_m'):
        closed_chain_hip_angle(0.5, 0.0)
    with pytest.raises(ValueError, match='step_length_m'):
        closed_chain_hip_angle(-0.1, 0.9)
    with pytest.raises(ValueError, match='thigh_m'):
        closed_chain_hip_angle(0.5, 0.9, knee_flex_rad=0.2)


@settings(max_examples=60, deadline=None)
@given(angles=st.lists(st.floats(-1.2, 1.2), min_size=8, max_size=8), yaw=st.floats(-4, 4),
       side=st.sampled_from('lr'), x=st.floats(-5, 5), y=st.floats(-5, 5))
def test_place_on_foot_property(angles, yaw, side, x, y):
    a = np.array(angles)
    xyz = place_on_foot(a, BODY, stance_side=side, foot_xy=(x, y), yaw=yaw)
    s = forward_kinematics(np.r_[xyz, yaw, a], BODY)
    np.testing.assert_allclose(s[f'{side}_sole'], [x, y, 0.0], atol=1e-9)
    # Limb lengths are preserved whatever the pose.
    assert np.linalg.norm(s[f'{side}_knee'] - s[f'{side}_hip']) == pytest.approx(BODY.thigh_m)
    assert np.linalg.norm(s[f'{side}_wrist'] - s[f'{side}_elbow']) == pytest.approx(BODY.forearm_m)


def test_sole_offsets_of_one_pose_equal_the_array_path_bit_for_bit():
    rng = np.random.default_rng(8)
    A = rng.uniform(-1.5, 1.5, size=(200, 8))
    many = sole_offsets(A, BODY)
    for a, ref in zip(A, many, strict=True):
        np.testing.assert_array_equal(sole_offsets(a, BODY), ref)
    np.testing.assert_array_equal(sole_offsets(list(A[0]), BODY), many[0])  # not an array: the general path
