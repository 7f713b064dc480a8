"""ROS parameter descriptors carry the config ranges and choices (what `ros2 param describe` shows)."""

import math
import sys
from dataclasses import dataclass

import pytest
import rclpy
from rclpy.parameter import Parameter

from gait_common.errors import ConfigError
from gait_common.node_util import ConfigParameters, declare_specs
from gait_common.params import CAMERA_PITCH, INPUT_QOS, MAX_BACKLOG, SYNC_WINDOW
from gait_common.validate import choice, ranged, validate


@dataclass(frozen=True)
class Cfg:
    """A config with every kind of limit."""

    closed: float = ranged(0.5, 0.0, 1.0)
    open_lo: float = ranged(1.0, 0.0, lo_open=True)
    count: int = ranged(3, 1, 10, hi_open=True)
    above: int = ranged(5, 2)
    tiles: tuple[int, int] = ranged((2, 2), 1, 64)
    mode: str = choice('a', ('a', 'b'))
    flag: bool = True

    def __post_init__(self) -> None:
        validate(self)


@pytest.fixture
def make_node():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    nodes = []

    def make(overrides=()):
        node = rclpy.create_node(f'descriptor_test_{len(nodes)}', context=ctx,
                                 parameter_overrides=[Parameter(k, value=v) for k, v in overrides])
        nodes.append(node)
        return node

    yield make
    for n in nodes:
        n.destroy_node()
    rclpy.shutdown(context=ctx)


def describe(node, name):
    return node.describe_parameter(name)


def test_config_fields_declare_their_ranges(make_node):
    node = make_node()
    ConfigParameters(node, Cfg, prefix='x.')
    closed = describe(node, 'x.closed').floating_point_range[0]
    assert (closed.from_value, closed.to_value) == (0.0, 1.0)
    assert describe(node, 'x.closed').additional_constraints == '[0, 1]'
    open_lo = describe(node, 'x.open_lo')
    r = open_lo.floating_point_range[0]
    assert r.from_value == math.nextafter(0.0, 1.0) and r.to_value == math.inf
    assert open_lo.additional_constraints == '(0, inf) (0 excluded)'
    count = describe(node, 'x.count')
    assert (count.integer_range[0].from_value, count.integer_range[0].to_value) == (1, 9)
    assert count.additional_constraints == '[1, 10) (10 excluded)'
    assert not count.floating_point_range
    above = describe(node, 'x.above').integer_range[0]
    assert (above.from_value, above.to_value) == (2, sys.maxsize)
    tiles = describe(node, 'x.tiles').integer_range[0]
    assert (tiles.from_value, tiles.to_value) == (1, 64)
    mode = describe(node, 'x.mode')
    assert mode.additional_constraints == "one of 'a', 'b'"
    assert not mode.integer_range and not mode.floating_point_range
    flag = describe(node, 'x.flag')
    assert flag.additional_constraints == '' and not flag.integer_range
    assert 'Cfg' in flag.description


def test_out_of_range_override_is_refused_naming_the_field(make_node):
    node = make_node([('count', 10)])
    with pytest.raises(ConfigError, match=r'Cfg\.count must be an int in \[1, 10\), got 10$'):
        ConfigParameters(node, Cfg)


def test_out_of_range_set_is_refused_and_config_kept(make_node):
    node = make_node()
    p = ConfigParameters(node, Cfg)
    bad = node.set_parameters([Parameter('closed', value=1.5)])[0]
    assert not bad.successful and 'out of range' in bad.reason
    bad = node.set_parameters([Parameter('mode', value='c')])[0]
    assert not bad.successful and "Cfg.mode must be one of 'a', 'b', got 'c'" in bad.reason
    ok = node.set_parameters([Parameter('closed', value=0.25), Parameter('tiles', value=[3, 1])])
    assert all(r.successful for r in ok)
    assert (p.config.closed, p.config.tiles) == (0.25, (3, 1))


def test_node_level_parameters_declare_their_ranges(make_node):
    node = make_node()
    values = declare_specs(node, (INPUT_QOS, SYNC_WINDOW, CAMERA_PITCH, MAX_BACKLOG))
    assert values == {'input_qos': 'sensor_data', 'sync_window_s': 0.1, 'camera_pitch_rad': 0.0,
                      'max_backlog_frames': 30}
    assert describe(node, 'input_qos').additional_constraints == "one of 'sensor_data', 'reliable'"
    sync = describe(node, 'sync_window_s').floating_point_range[0]
    assert (sync.from_value, sync.to_value) == (0.0, math.inf)
    pitch = describe(node, 'camera_pitch_rad')
    r = pitch.floating_point_range[0]
    assert r.from_value == math.nextafter(-math.pi / 2, 0.0) and r.to_value == math.nextafter(math.pi / 2, 0.0)
    assert pitch.additional_constraints.startswith('(-1.5708, 1.5708) (')
    backlog = describe(node, 'max_backlog_frames').integer_range[0]
    assert (backlog.from_value, backlog.to_value) == (1, sys.maxsize)


def test_node_level_choice_override_is_refused(make_node):
    node = make_node([('input_qos', 'best_effort')])
    with pytest.raises(ConfigError, match="input_qos must be one of 'sensor_data', 'reliable', got 'best_effort'"):
        declare_specs(node, (INPUT_QOS,))
