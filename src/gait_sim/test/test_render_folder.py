"""gait_sim.render_folder: rendered walks as footage folders with a gt.json that gait_eval.fit_score reads."""

import json

import cv2
import numpy as np
import pytest
import yaml

from gait_common.camera import CameraModel
from gait_sim.render_folder import LIMB_JOINTS, camera_yaml, write_render_folder, write_synthetic_folder


def test_camera_yaml_is_ros_camera_calibration():
    cam = CameraModel(np.array([[600.0, 0, 321.5], [0, 601.0, 239.0], [0, 0, 1]]), 640, 480)
    d = yaml.safe_load(camera_yaml(cam, name='x'))
    assert (d['image_width'], d['image_height'], d['camera_name']) == (640, 480, 'x')
    np.testing.assert_allclose(np.reshape(d['camera_matrix']['data'], (3, 3)), cam.K)
    assert d['distortion_coefficients']['data'] == [0.0] * 5
    assert np.reshape(d['projection_matrix']['data'], (3, 4))[1, 1] == pytest.approx(601.0)


def test_folder_layout_and_person_frames(tmp_path):
    cam = CameraModel.default(64, 48)
    frames = []
    for i in range(4):
        m = np.zeros((48, 64), bool)
        m[10:30, 10 + 15 * i:20 + 15 * i] = True  # frame 3 touches the right border
        frames.append((np.full((48, 64, 3), 40 * i, np.uint8), m))
    angles = np.arange(32, dtype=float).reshape(4, 8) / 100
    gt = write_render_folder(tmp_path / 'seq', frames, cam, fps=30.0, angles=angles, key_frames=[1, 2],
                             key_frames_dontcare=[0], footprints=[{'frame': 1, 'x': 5.0, 'y': 30.0, 'foot': 'l'}],
                             name='seq', source='test', arms=False, double_support=np.array([1, 1, 0, 1], bool))
    d = tmp_path / 'seq'
    assert sorted(p.name for p in (d / 'frames').iterdir()) == [f'{i:05d}.jpg' for i in range(4)]
    assert np.array_equal(cv2.imread(str(d / 'masks' / '00002.png'), cv2.IMREAD_GRAYSCALE) > 127, frames[2][1])
    on_disk = json.loads((d / 'gt.json').read_text())
    assert on_disk == gt
    assert gt['person_frames'] == [0, 1, 2] and gt['person_height_px'] == 20.0
    assert gt['n_frames'] == 4 and gt['key_frames'] == [1, 2] and gt['key_frames_dontcare'] == [0]
    assert gt['double_support'] == [1, 1, 0, 1]
    assert set(gt['joints']) == {'frames', *LIMB_JOINTS[:4]}  # no arm truth
    assert gt['joints']['r_knee'] == pytest.approx(angles[:, 3].tolist())
    with pytest.raises(ValueError, match='angles'):
        write_render_folder(tmp_path / 'bad', frames, cam, fps=30.0, angles=angles[:3], key_frames=[],
                            key_frames_dontcare=[], footprints=[], name='bad', source='')


def test_synthetic_folder_holds_the_walk_as_its_truth(tmp_path):
    from gait_sim.synthesis import synthesize_walk

    cam = CameraModel.default(320, 240)
    walk = synthesize_walk(n_frames=30, fps=30.0, cadence_steps_per_min=110, depth_y_m=6.0, start_phase=0.1)
    gt = write_synthetic_folder(tmp_path / 'syn', walk, cam, name='syn')
    assert gt['key_frames'] == [int(k) for k in walk.key_frame_indices if 0 < k < 29]
    for f in gt['footprints']:
        assert 0 < f['frame'] < 29 and 150 < f['y'] < 240  # on the floor, below the horizon
    for k, name in enumerate(LIMB_JOINTS):
        np.testing.assert_allclose(gt['joints'][name], walk.poses[:, 4 + k], atol=1e-6)
    assert len(list((tmp_path / 'syn' / 'masks').glob('*.png'))) == 30
