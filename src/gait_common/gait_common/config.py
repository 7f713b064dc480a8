"""Build frozen config dataclasses from flat parameter dictionaries (ROS parameters, YAML); refuse unknown keys."""

from __future__ import annotations

import dataclasses
from collections.abc import Collection, Mapping
from typing import Any, TypeVar

from gait_common.errors import ConfigError
from gait_common.validate import check_keys

__all__ = ['check_keys', 'config_from_params', 'param_names']

T = TypeVar('T')


def param_names(cls: type, prefix: str = '') -> list[str]:
    """The parameter names of config class ``cls``: ``prefix`` + each init field."""
    return [prefix + f.name for f in dataclasses.fields(cls) if f.init]


def config_from_params(cls: type[T], params: Mapping[str, Any], *, prefix: str = '', where: str = 'parameters',
                       others: Collection[str] = ()) -> T:
    """``cls(**values)`` from the ``prefix``-ed keys of ``params``, validated by the class.

    Every key under ``prefix`` must name a field of ``cls``, except the names in ``others`` (parameters of the
    same node read elsewhere, e.g. node-level ones); any other is refused with a :class:`ConfigError` naming it,
    the nearest field and ``where`` (e.g. ``'gait.yaml (gait_tracker)'``).
    """
    mine = {key: value for key, value in params.items() if key.startswith(prefix) and key not in others}
    check_keys(param_names(cls, prefix), mine, where=where)
    values = {key[len(prefix):]: value for key, value in mine.items()}
    try:
        return cls(**values)
    except TypeError as err:
        msg = f'{cls.__name__}: {err}'
        raise ConfigError(msg) from None
