"""Declarative validation of frozen config dataclasses: ranges and choices as field metadata, one checker.

A config class declares its limits beside its defaults::

    @dataclass(frozen=True)
    class TrackerConfig:
        window_px: int = ranged(5, 1, 31)
        redetect_fraction: float = ranged(0.7, 0.0, 1.0, lo_open=True)
        mode: str = choice('merge', ('merge', 'background', 'foreground'))

        def __post_init__(self) -> None:
            validate(self)
            # cross-field rules that a Range cannot express follow here

:func:`validate` checks every field's type (``bool``, ``int``, ``float``, ``str``, ``tuple[...]``; an int is
accepted for a float and converted, nothing else is coerced), its :class:`Range` (element-wise for tuples) and
its choices. :func:`field_range` and :func:`field_choices` expose the limits to ROS parameter descriptors and the
parameter docs; :func:`check_keys` refuses unknown parameter names, naming the nearest valid one.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import numbers
import types
import typing
from collections.abc import Iterable
from typing import Any

from gait_common.errors import ConfigError

__all__ = ['Range', 'check_keys', 'choice', 'field_choices', 'field_range', 'ranged', 'validate']

#: Metadata keys under which :func:`ranged` and :func:`choice` store their limits.
RANGE_KEY = 'gait_range'
CHOICES_KEY = 'gait_choices'


def _fmt(v: float) -> str:
    if isinstance(v, float):
        if math.isinf(v):
            return 'inf' if v > 0 else '-inf'
        if v.is_integer() and abs(v) < 1e15:
            return str(int(v))
        return f'{v:g}'
    return str(v)


@dataclasses.dataclass(frozen=True)
class Range:
    """A closed, open or half-open interval; ``None`` for a side without a bound."""

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False

    def __post_init__(self) -> None:
        if self.lo is not None and self.hi is not None and self.lo > self.hi:
            msg = f'Range lower bound {self.lo} is above its upper bound {self.hi}'
            raise ValueError(msg)

    def contains(self, v: float) -> bool:
        """True if ``v`` lies inside the interval (NaN never does)."""
        if isinstance(v, float) and math.isnan(v):
            return False
        if self.lo is not None and (v < self.lo or (self.lo_open and v == self.lo)):
            return False
        return not (self.hi is not None and (v > self.hi or (self.hi_open and v == self.hi)))

    def describe(self) -> str:
        """Interval notation, e.g. ``'(0, 1]'``, ``'[0, inf)'``."""
        lo = '(-inf' if self.lo is None else ('(' if self.lo_open else '[') + _fmt(self.lo)
        hi = 'inf)' if self.hi is None else _fmt(self.hi) + (')' if self.hi_open else ']')
        return f'{lo}, {hi}'


def ranged(default: Any, lo: float | None = None, hi: float | None = None, *,
           lo_open: bool = False, hi_open: bool = False) -> Any:
    """A dataclass field with ``default`` whose value (each element, for a tuple) must lie in the given range."""
    rng = Range(lo, hi, lo_open, hi_open)
    for v in default if isinstance(default, tuple) else (default,):
        if not rng.contains(v):
            msg = f'default {default!r} is outside its range {rng.describe()}'
            raise ValueError(msg)
    return dataclasses.field(default=default, metadata={RANGE_KEY: rng})


def choice(default: str, options: Iterable[str]) -> Any:
    """A dataclass field with ``default`` whose value must be one of ``options``."""
    opts = tuple(options)
    if default not in opts:
        msg = f'default {default!r} is not one of {opts}'
        raise ValueError(msg)
    return dataclasses.field(default=default, metadata={CHOICES_KEY: opts})


def _field(cls: Any, name: str) -> dataclasses.Field[Any]:
    for f in dataclasses.fields(cls):
        if f.name == name:
            return f
    msg = f'{getattr(cls, "__name__", cls)} has no field {name!r}'
    raise KeyError(msg)


def field_range(cls: Any, name: str) -> Range | None:
    """The :class:`Range` declared for field ``name`` of config class (or instance) ``cls``, if any."""
    return _field(cls, name).metadata.get(RANGE_KEY)


def field_choices(cls: Any, name: str) -> tuple[str, ...] | None:
    """The allowed values declared for field ``name`` of config class (or instance) ``cls``, if any."""
    return _field(cls, name).metadata.get(CHOICES_KEY)


_HINTS: dict[type, dict[str, Any]] = {}


def _hints(cls: type) -> dict[str, Any]:
    if cls not in _HINTS:
        _HINTS[cls] = typing.get_type_hints(cls)
    return _HINTS[cls]


def _type_name(typ: Any) -> str:
    return getattr(typ, '__name__', None) or str(typ).replace('typing.', '')


def _check_type(value: Any, typ: Any) -> tuple[bool, Any]:
    """``(ok, value)``: whether ``value`` fits the annotation ``typ``, and the value to store (int -> float)."""
    origin = typing.get_origin(typ)
    if origin is typing.Union or origin is types.UnionType:
        for arg in typing.get_args(typ):
            ok, v = _check_type(value, arg)
            if ok:
                return True, v
        return False, value
    if typ is type(None):
        return value is None, value
    if typ is bool:
        return isinstance(value, (bool, _np_bool())), bool(value) if isinstance(value, _np_bool()) else value
    if typ is int:
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            return False, value
        return True, int(value)
    if typ is float:
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            return False, value
        return math.isfinite(value), float(value)
    if typ is str:
        return isinstance(value, str), value
    if origin is tuple:
        if not isinstance(value, tuple):
            return False, value
        args = typing.get_args(typ)
        if len(args) == 2 and args[1] is Ellipsis:
            args = (args[0],) * len(value)
        elif args and len(args) != len(value):
            return False, value
        out = []
        for v, a in zip(value, args, strict=False):
            ok, v2 = _check_type(v, a)
            if not ok:
                return False, value
            out.append(v2)
        return True, tuple(out) if args else value
    return True, value  # other annotations (arrays, nested dataclasses, dicts) are the class's own business


def _np_bool() -> type:
    try:
        import numpy as np
    except ImportError:  # pragma: no cover - numpy is a dependency of every gait package
        return bool
    return np.bool_


def _expected(typ: Any, rng: Range | None, opts: tuple[str, ...] | None) -> str:
    if opts is not None:
        return 'one of ' + ', '.join(repr(o) for o in opts)
    origin = typing.get_origin(typ)
    if typ is float:
        what = 'a finite number'
    elif typ is int:
        what = 'an int'
    elif typ is bool:
        what = 'true or false'
    elif typ is str:
        what = 'a string'
    elif origin is tuple:
        args = typing.get_args(typ)
        elems = _type_name(args[0]) + 's' if args else 'values'
        n = '' if not args or (len(args) == 2 and args[1] is Ellipsis) else f'{len(args)} '
        what = f'a list of {n}{elems}'
    else:
        what = _type_name(typ)
    return what if rng is None else f'{what} in {rng.describe()}'


def validate(obj: Any) -> None:
    """Check every init field of config dataclass instance ``obj``; raise :class:`ConfigError` on the first bad one.

    Ints given for float fields are stored as floats (also on frozen instances), numpy scalars as Python ones.
    """
    cls = type(obj)
    hints = _hints(cls)
    for f in dataclasses.fields(obj):
        if not f.init:
            continue
        value = getattr(obj, f.name)
        typ = hints.get(f.name, Any)
        rng: Range | None = f.metadata.get(RANGE_KEY)
        opts: tuple[str, ...] | None = f.metadata.get(CHOICES_KEY)
        ok, stored = _check_type(value, typ)
        if ok and opts is not None:
            ok = stored in opts
        if ok and rng is not None:
            ok = all(rng.contains(v) for v in (stored if isinstance(stored, tuple) else (stored,)))
        if not ok:
            msg = f'{cls.__name__}.{f.name} must be {_expected(typ, rng, opts)}, got {value!r}'
            raise ConfigError(msg)
        if stored is not value:
            object.__setattr__(obj, f.name, stored)


def check_keys(cls_or_names: Any, keys: Iterable[str], *, where: str) -> None:
    """Raise :class:`ConfigError` for the first of ``keys`` that is not a field of ``cls_or_names``.

    ``cls_or_names`` is a dataclass (its init fields are the valid names) or an iterable of names; ``where`` says
    where the keys came from, e.g. ``'gait.yaml (tracker)'``. The message names the nearest valid name.
    """
    if dataclasses.is_dataclass(cls_or_names):
        names = [f.name for f in dataclasses.fields(cls_or_names) if f.init]
    else:
        names = list(cls_or_names)
    valid = set(names)
    for key in keys:
        if key in valid:
            continue
        near = difflib.get_close_matches(key, names, n=1, cutoff=0.6)
        hint = f"did you mean '{near[0]}'?" if near else 'valid: ' + ', '.join(sorted(names))
        msg = f"unknown parameter '{key}' in {where}: {hint}"
        raise ConfigError(msg)
