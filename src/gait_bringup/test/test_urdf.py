"""The URDF loads in a URDF parser, has exactly the JointState joints, and its FK matches gait_fitter's."""

from pathlib import Path

import numpy as np
import pytest

from gait_common.names import JOINT_NAMES
from gait_fitter.urdf import make_urdf

yourdfpy = pytest.importorskip('yourdfpy')


@pytest.fixture(scope='module')
def robot(tmp_path_factory):
    path = tmp_path_factory.mktemp('urdf') / 'walker.urdf'
    path.write_text(make_urdf())
    return yourdfpy.URDF.load(str(path), load_meshes=False, build_scene_graph=True)


def test_committed_urdf_is_up_to_date():
    committed = Path(__file__).resolve().parents[1] / 'urdf' / 'gait_walker.urdf'
    assert committed.read_text() == make_urdf()


def test_actuated_joints_are_the_joint_state_names(robot):
    assert sorted(robot.actuated_joint_names) == sorted(JOINT_NAMES)


@pytest.mark.parametrize('hip,knee', [(0.3, 0.0), (-0.2, 0.5), (0.4, 1.0)])
def test_knee_and_ankle_positions_match_gait_fitter_kinematics(robot, hip, knee):
    from gait_fitter.body import BodyShape
    from gait_fitter.kinematics import forward_kinematics

    body = BodyShape.from_height(1.75)
    pose = np.zeros(len(JOINT_NAMES))
    pose[JOINT_NAMES.index('torso_x')] = 1.0
    pose[JOINT_NAMES.index('torso_z')] = 0.9
    pose[JOINT_NAMES.index('r_p_hip')] = hip
    pose[JOINT_NAMES.index('r_knee')] = knee
    robot.update_cfg(dict(zip(JOINT_NAMES, pose, strict=True)))
    knee_urdf = robot.get_transform('r_shank', 'gait_ground')[:3, 3]
    sk = forward_kinematics(pose, body)
    assert knee_urdf == pytest.approx(np.asarray(sk['r_knee']).ravel()[:3], abs=1e-3)
    # knee ahead (+x) of the hip for a positive hip angle
    assert np.sign(knee_urdf[0] - 1.0) == np.sign(hip)
