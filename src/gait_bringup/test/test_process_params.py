"""`process` refuses a parameter file with a parameter the nodes do not have, naming the nearest one."""

import re

import pytest

from gait_bringup import process
from gait_bringup.pipeline import NODE_PARAMS, Pipeline, load_params, node_param_names
from gait_common.errors import ConfigError


def write_params(path, node, body):
    path.write_text(f'{node}:\n  ros__parameters:\n' + ''.join(f'    {line}\n' for line in body))
    return path


def test_shipped_parameter_file_loads():
    params = load_params()
    assert set(NODE_PARAMS) <= set(params)
    Pipeline(params)


@pytest.mark.parametrize(('node', 'body', 'key', 'nearest'), [
    ('gait_tracker', ['head_fractoin: 0.3'], 'head_fractoin', 'head_fraction'),
    ('gait_tracker', ['input_qso: reliable'], 'input_qso', 'input_qos'),
    ('gait_keyframes', ['events:', '  smooth_window_frame: 7'], 'events.smooth_window_frame',
     'events.smooth_window_frames'),
    ('gait_keyframes', ['footprint:', '  min_static_frames: 3'], 'footprint.min_static_frames',
     'footprints.min_static_frames'),
    ('gait_fitter', ['publish_marker: true'], 'publish_marker', 'publish_markers'),
])
def test_misspelt_parameter_is_refused_by_load_params(tmp_path, node, body, key, nearest):
    p = write_params(tmp_path / 'gait.yaml', node, body)
    msg = f"unknown parameter '{key}' in gait.yaml ({node}): did you mean '{nearest}'?"
    with pytest.raises(ConfigError, match=f'^{re.escape(msg)}$'):
        load_params(p)


def test_spelt_right_the_same_file_loads(tmp_path):
    p = write_params(tmp_path / 'gait.yaml', 'gait_tracker', ['head_fraction: 0.3', 'input_qos: reliable'])
    assert load_params(p)['gait_tracker'] == {'head_fraction': 0.3, 'input_qos': 'reliable'}


def test_pipeline_refuses_an_unknown_key_in_a_params_dict():
    params = load_params()
    params['gait_fitter']['mdoe'] = 'per_frame'
    with pytest.raises(ConfigError, match=r"^unknown parameter 'mdoe' in parameters \(gait_fitter\): did you mean "
                                          r"'mode'\?$"):
        Pipeline(params)


def test_no_parameter_name_is_declared_twice():
    for node in NODE_PARAMS:
        names = node_param_names(node)
        assert len(names) == len(set(names)), f'{node}: a parameter name is declared twice'


def test_process_exits_2_with_the_message_and_writes_nothing(tmp_path, capsys):
    p = write_params(tmp_path / 'gait.yaml', 'gait_tracker', ['min_distnace_px: 3.0'])
    out = tmp_path / 'out'
    code = process.main([str(tmp_path / 'in_bag'), '-o', str(out), '--params', str(p), '--no-progress'])
    err = capsys.readouterr().err
    assert code == 2
    assert ("process: error: unknown parameter 'min_distnace_px' in gait.yaml (gait_tracker): "
            "did you mean 'min_distance_px'?") in err
    assert not out.exists()


def test_misspelt_node_section_is_refused_and_other_nodes_are_allowed(tmp_path):
    p = write_params(tmp_path / 'gait.yaml', 'gait_trackr', ['head_fraction: 0.3'])
    with pytest.raises(ConfigError, match=re.escape("unknown node 'gait_trackr' in gait.yaml: did you mean 'gait_tracker'?")):
        load_params(p)
    other = write_params(tmp_path / 'other.yaml', 'robot_state_publisher', ['publish_frequency: 30.0'])
    assert load_params(other)['robot_state_publisher'] == {'publish_frequency': 30.0}
