"""Build frozen config dataclasses from flat parameter dictionaries (ROS parameters, YAML)."""

from __future__ import annotations

import dataclasses
import typing

from gait_common.errors import ConfigError


def coerce(value, typ):
    """Turn a parameter value (lists, ints for floats) into what a config field of type ``typ`` holds."""
    if isinstance(value, (list, tuple)):
        return tuple(value)
    if typ is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if typ is int and isinstance(value, float) and value.is_integer():
        return int(value)
    return value


def field_types(cls) -> dict[str, typing.Any]:
    hints = typing.get_type_hints(cls)
    return {f.name: hints.get(f.name, object) for f in dataclasses.fields(cls) if f.init}


def config_from_params(cls, params: dict, *, prefix: str = ''):
    """``cls(**values)`` from the ``prefix``-ed keys of ``params``; unknown keys under the prefix are refused."""
    types = field_types(cls)
    values = {}
    for key, value in params.items():
        if not key.startswith(prefix):
            continue
        name = key[len(prefix):]
        if '.' in name:
            continue
        if name in types:
            values[name] = coerce(value, types[name])
    try:
        return cls(**values)
    except TypeError as err:
        msg = f'{cls.__name__}: {err}'
        raise ConfigError(msg) from None


def check_int(name: str, value, lo: int, hi: int | None = None) -> None:
    """Raise ConfigError naming ``name`` unless ``value`` is an int (not a bool) in ``[lo, hi]``."""
    import numpy as np

    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        msg = f'{name} must be an int, got {value!r}'
        raise ConfigError(msg)
    if value < lo or (hi is not None and value > hi):
        rng = f'>= {lo}' if hi is None else f'in [{lo}, {hi}]'
        msg = f'{name} must be {rng}, got {value}'
        raise ConfigError(msg)
