from dataclasses import dataclass

import pytest

from gait_common.config import config_from_params
from gait_common.errors import ConfigError


@dataclass(frozen=True)
class Cfg:
    a: float = 1.0
    n: int = 2
    t: tuple = (1, 2)

    def __post_init__(self):
        if self.a <= 0:
            raise ConfigError(f'a must be > 0, got {self.a}')


def test_prefix_and_coercion():
    c = config_from_params(Cfg, {'x.a': 3, 'x.n': 4.0, 'x.t': [5, 6], 'other': 1, 'x.sub.z': 1}, prefix='x.')
    assert c == Cfg(a=3.0, n=4, t=(5, 6))
    assert isinstance(c.a, float) and isinstance(c.n, int)


def test_validation_message_names_value():
    with pytest.raises(ConfigError, match='a must be > 0, got -1'):
        config_from_params(Cfg, {'a': -1.0})
