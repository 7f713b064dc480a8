"""Declarative validation (gait_common.validate), config classes from parameter dicts, node-level ParamSpecs."""

import math
import re
from dataclasses import dataclass, field

import numpy as np
import pytest

from gait_common.config import config_from_params, param_names
from gait_common.errors import ConfigError
from gait_common.params import CAMERA_PITCH, INPUT_QOS, MAX_BACKLOG, SYNC_WINDOW, ParamSpec
from gait_common.validate import (
    Range,
    check_keys,
    check_value,
    choice,
    describe_limits,
    field_choices,
    field_range,
    limits,
    ranged,
    validate,
)


@dataclass(frozen=True)
class Cfg:
    a: float = ranged(0.5, 0.0, 1.0, lo_open=True)
    n: int = ranged(3, 1, 10)
    lo_px: float = ranged(1.0, 0.0)
    hi_px: float = ranged(2.0, 0.0)
    mode: str = choice('merge', ('merge', 'single'))
    flag: bool = True
    tiles: tuple[int, int] = ranged((2, 2), 1, 64)
    gains: tuple[float, ...] = (1.0,)
    limit: float | None = None
    name: str = 'x'

    def __post_init__(self) -> None:
        validate(self)
        if self.lo_px > self.hi_px:
            msg = f'Cfg.lo_px must be <= hi_px = {self.hi_px}, got {self.lo_px}'
            raise ConfigError(msg)


# -- Range ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize(('rng', 'text', 'inside', 'outside'), [
    (Range(0, 1), '[0, 1]', [0, 0.5, 1], [-1e-9, 1.000001, math.nan]),
    (Range(0, 1, lo_open=True), '(0, 1]', [1e-300, 1], [0, 2]),
    (Range(0, 1, hi_open=True), '[0, 1)', [0, 0.999], [1]),
    (Range(0, None, lo_open=True), '(0, inf)', [1e-9, 1e300], [0, -1]),
    (Range(None, 5), '(-inf, 5]', [-1e300, 5], [5.5]),
    (Range(-math.pi / 2, math.pi / 2, lo_open=True, hi_open=True), '(-1.5708, 1.5708)', [0, 1.57], [math.pi / 2]),
    (Range(0.3, 10.0), '[0.3, 10]', [0.3, 10.0], [0.2999]),
])
def test_range_contains_and_describe(rng, text, inside, outside):
    assert rng.describe() == text
    assert all(rng.contains(v) for v in inside)
    assert not any(rng.contains(v) for v in outside)


def test_range_and_field_definitions_are_checked():
    with pytest.raises(ValueError, match='lower bound 2 is above its upper bound 1'):
        Range(2, 1)
    with pytest.raises(ValueError, match=r'default 0.0 is outside its range \(0, 1\]'):
        ranged(0.0, 0.0, 1.0, lo_open=True)
    with pytest.raises(ValueError, match=r"default \(0, 2\) is outside its range \[1, 64\]"):
        ranged((0, 2), 1, 64)
    with pytest.raises(ValueError, match="default 'median' is not one of"):
        choice('median', ('merge', 'single'))


# -- validate: good values ---------------------------------------------------------------------------------

def test_defaults_and_good_values_pass():
    c = Cfg()
    assert (c.a, c.n, c.mode, c.tiles, c.limit) == (0.5, 3, 'merge', (2, 2), None)
    c = Cfg(a=1, n=10, mode='single', flag=False, tiles=[64, 1], gains=[1, 2.5], limit=3)
    assert c.a == 1.0 and type(c.a) is float, 'an int for a float field is stored as a float'
    assert c.tiles == (64, 1) and c.gains == (1.0, 2.5) and type(c.gains[0]) is float
    assert c.limit == 3.0 and type(c.limit) is float
    c = Cfg(a=np.float32(0.25), n=np.int64(4), flag=np.bool_(False))
    assert (type(c.a), type(c.n), type(c.flag)) == (float, int, bool), 'numpy scalars become Python ones'


# -- validate: bad values, each refused for its own reason ----------------------------------------------------

BAD = [
    ('a', 0.0, 'a finite number in (0, 1]'),         # the open bound
    ('a', 1.5, 'a finite number in (0, 1]'),
    ('a', math.nan, 'a finite number in (0, 1]'),
    ('lo_px', math.inf, 'a finite number in [0, inf)'),
    ('a', True, 'a finite number in (0, 1]'),        # a bool is not a number
    ('a', '0.5', 'a finite number in (0, 1]'),       # nor is a string
    ('n', 0, 'an int in [1, 10]'),
    ('n', 11, 'an int in [1, 10]'),
    ('n', 3.0, 'an int in [1, 10]'),                 # no float -> int coercion
    ('n', False, 'an int in [1, 10]'),
    ('mode', 'median', "one of 'merge', 'single'"),
    ('mode', 1, "one of 'merge', 'single'"),
    ('flag', 1, 'true or false'),
    ('flag', 'yes', 'true or false'),
    ('tiles', (0, 2), 'a list of 2 ints in [1, 64]'),
    ('tiles', (2,), 'a list of 2 ints in [1, 64]'),
    ('tiles', (2, 2.5), 'a list of 2 ints in [1, 64]'),
    ('tiles', 'ab', 'a list of 2 ints in [1, 64]'),
    ('gains', (1.0, math.nan), 'a list of floats'),
    ('limit', 'none', 'float | None'),
    ('name', 3, 'a string'),
]


@pytest.mark.parametrize(('field', 'value', 'expected'), BAD, ids=[f'{f}={v!r}' for f, v, _ in BAD])
def test_bad_value_is_refused_naming_field_expectation_and_value(field, value, expected):
    with pytest.raises(ConfigError, match=f'^{re.escape(f"Cfg.{field} must be {expected}, got {value!r}")}$'):
        Cfg(**{field: value})


def test_the_first_bad_field_is_named_and_good_neighbours_do_not_matter():
    Cfg(a=1.0, n=1)
    with pytest.raises(ConfigError, match=r'^Cfg\.n must be'):
        Cfg(a=1.0, n=0)


def test_cross_field_rule_runs_after_the_field_checks():
    with pytest.raises(ConfigError, match=r'^Cfg\.lo_px must be <= hi_px = 2.0, got 3.0$'):
        Cfg(lo_px=3.0)
    with pytest.raises(ConfigError, match=r'^Cfg\.lo_px must be a finite number in \[0, inf\), got -1.0$'):
        Cfg(lo_px=-1.0)


def test_required_ranged_field():
    @dataclass(frozen=True)
    class Size:
        width: int = field(metadata=limits(1))

        def __post_init__(self) -> None:
            validate(self)

    assert Size(3).width == 3
    with pytest.raises(ConfigError, match=r'^Size\.width must be an int in \[1, inf\), got 0$'):
        Size(0)
    with pytest.raises(TypeError):
        Size()


def test_field_metadata_is_readable_for_descriptors_and_docs():
    assert field_range(Cfg, 'a') == Range(0.0, 1.0, lo_open=True)
    assert field_range(Cfg(), 'n').describe() == '[1, 10]'
    assert field_range(Cfg, 'mode') is None and field_range(Cfg, 'flag') is None
    assert field_choices(Cfg, 'mode') == ('merge', 'single')
    assert field_choices(Cfg, 'a') is None
    with pytest.raises(KeyError, match="Cfg has no field 'b'"):
        field_range(Cfg, 'b')
    assert describe_limits(field_range(Cfg, 'a'), None) == '(0, 1]'
    assert describe_limits(field_range(Cfg, 'a'), None, spell_open=True) == '(0, 1] (0 excluded)'
    assert describe_limits(None, ('merge', 'single')) == "one of 'merge', 'single'"
    assert describe_limits(None, None) == ''


def test_check_value_for_a_single_parameter():
    assert check_value('sync_window_s', 0, float, rng=Range(0, None)) == 0.0
    with pytest.raises(ConfigError, match=r'^sync_window_s must be a finite number in \[0, inf\), got -0.5$'):
        check_value('sync_window_s', -0.5, float, rng=Range(0, None))
    with pytest.raises(ConfigError, match=r'^history must be an int in \[1, 10\], got 0$'):
        check_value('history', 0, int, rng=Range(1, 10))


# -- unknown keys --------------------------------------------------------------------------------------

def test_unknown_key_names_the_nearest_valid_one():
    names = ['min_track_px', 'max_track_px', 'window_px']
    with pytest.raises(ConfigError, match=re.escape(
            "unknown parameter 'min_trak_px' in gait.yaml (tracker): did you mean 'min_track_px'?")):
        check_keys(names, ['window_px', 'min_trak_px'], where='gait.yaml (tracker)')
    check_keys(names, ['window_px', 'min_track_px'], where='gait.yaml (tracker)')


def test_unknown_key_far_from_every_name_lists_them():
    with pytest.raises(ConfigError, match=re.escape(
            "unknown parameter 'zzz' in p.yaml: valid: a, flag, gains, hi_px, limit, lo_px, mode, n, name, tiles")):
        check_keys(Cfg, ['zzz'], where='p.yaml')


# -- config_from_params -------------------------------------------------------------------------------------

def test_prefix_and_coercion():
    c = config_from_params(Cfg, {'x.a': 1, 'x.n': 4, 'x.tiles': [5, 6], 'other': 1}, prefix='x.')
    assert c == Cfg(a=1.0, n=4, tiles=(5, 6))
    assert type(c.a) is float and type(c.tiles) is tuple


def test_config_from_params_refuses_unknown_keys_under_its_prefix():
    with pytest.raises(ConfigError, match=re.escape(
            "unknown parameter 'mdoe' in gait.yaml (gait_tracker): did you mean 'mode'?")):
        config_from_params(Cfg, {'mdoe': 'single'}, where='gait.yaml (gait_tracker)')
    with pytest.raises(ConfigError, match=re.escape("unknown parameter 'x.tile' in parameters: did you mean 'x.tiles'?")):
        config_from_params(Cfg, {'x.tile': [1, 1]}, prefix='x.')
    with pytest.raises(ConfigError, match=re.escape("unknown parameter 'x.sub.zz' in parameters: valid: x.a, x.flag")):
        config_from_params(Cfg, {'x.sub.zz': 1}, prefix='x.')
    # Parameters of the same node read elsewhere are passed as ``others``.
    c = config_from_params(Cfg, {'n': 5, 'input_qos': 'reliable'}, others={'input_qos'})
    assert c.n == 5


def test_config_from_params_validation_message_names_the_value():
    with pytest.raises(ConfigError, match=r'^Cfg\.a must be a finite number in \(0, 1\], got -1.0$'):
        config_from_params(Cfg, {'a': -1.0})
    with pytest.raises(ConfigError, match=r'^Cfg\.n must be an int in \[1, 10\], got 4.0$'):
        config_from_params(Cfg, {'n': 4.0})


def test_param_names():
    assert param_names(Cfg, 'x.')[:3] == ['x.a', 'x.n', 'x.lo_px']


# -- node-level parameters ---------------------------------------------------------------------------------

def test_param_spec_values_and_defaults():
    assert SYNC_WINDOW.value({}) == 0.1
    assert SYNC_WINDOW.value({'sync_window_s': 0}) == 0.0 and type(SYNC_WINDOW.value({'sync_window_s': 0})) is float
    assert INPUT_QOS.value({'input_qos': 'reliable'}) == 'reliable'
    assert MAX_BACKLOG.value({'max_backlog_frames': 1}) == 1


@pytest.mark.parametrize(('spec', 'value', 'message'), [
    (SYNC_WINDOW, -0.1, 'sync_window_s must be a finite number in [0, inf), got -0.1'),
    (SYNC_WINDOW, 'x', "sync_window_s must be a finite number in [0, inf), got 'x'"),
    (CAMERA_PITCH, math.pi / 2, 'camera_pitch_rad must be a finite number in (-1.5708, 1.5708), got 1.5707963267948966'),
    (INPUT_QOS, 'fast', "input_qos must be one of 'sensor_data', 'reliable', got 'fast'"),
    (MAX_BACKLOG, 0, 'max_backlog_frames must be an int in [1, inf), got 0'),
    (MAX_BACKLOG, 2.0, 'max_backlog_frames must be an int in [1, inf), got 2.0'),
])
def test_param_spec_refuses_bad_values(spec, value, message):
    with pytest.raises(ConfigError, match=f'^{re.escape(message)}$'):
        spec.value({spec.name: value})


def test_param_spec_extra_check_runs_after_the_type_check():
    calls = []

    def no_spaces(v):
        calls.append(v)
        if ' ' in v:
            msg = f'path must not contain spaces, got {v!r}'
            raise ConfigError(msg)

    spec = ParamSpec('path', '', 'a path', no_spaces)
    assert spec.check('a/b') == 'a/b'
    with pytest.raises(ConfigError, match='path must not contain spaces'):
        spec.check('a b')
    with pytest.raises(ConfigError, match="^path must be a string, got 3$"):
        spec.check(3)
    assert calls == ['a/b', 'a b'], 'the extra check sees only values of the right type'
