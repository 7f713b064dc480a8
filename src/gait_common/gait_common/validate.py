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
accepted for a float and converted, a list or array for a tuple; nothing else is coerced), its :class:`Range`
(element-wise for tuples) and its choices. :func:`field_range` and :func:`field_choices` expose the limits to ROS
parameter descriptors and the parameter docs; :func:`check_keys` refuses unknown parameter names, naming the
nearest valid one.
"""

from __future__ import annotations

import array
import dataclasses
import difflib
import math
import numbers
import types
import typing
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np

from gait_common.errors import ConfigError

__all__ = ['Range', 'check_keys', 'check_value', 'choice', 'describe_limits', 'field_choices', 'field_range', 'limits',
           'ranged', 'validate']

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
    """A dataclass field with ``default`` whose value (each element, for a tuple) must lie in the given range.

    A field without a default takes the range as metadata: ``width: int = field(metadata=limits(1))``.
    """
    rng = Range(lo, hi, lo_open, hi_open)
    for v in default if isinstance(default, tuple) else (default,):
        if not rng.contains(v):
            msg = f'default {default!r} is outside its range {rng.describe()}'
            raise ValueError(msg)
    return dataclasses.field(default=default, metadata={RANGE_KEY: rng})


def limits(lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
           hi_open: bool = False) -> dict[str, Range]:
    """Field metadata holding a range, for a field without a default (``field(metadata=limits(0, lo_open=True))``)."""
    return {RANGE_KEY: Range(lo, hi, lo_open, hi_open)}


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


#: ``conv(value) -> (ok, value to store)`` for one annotation.
_Conv = Callable[[Any], tuple[bool, Any]]


def _type_name(typ: Any) -> str:
    return getattr(typ, '__name__', None) or str(typ).replace('typing.', '')


def _conv_bool(v: Any) -> tuple[bool, Any]:
    if v is True or v is False:
        return True, v
    if isinstance(v, np.bool_):
        return True, bool(v)
    return False, v


def _conv_int(v: Any) -> tuple[bool, Any]:
    t = type(v)
    if t is int:
        return True, v
    if t is not bool and isinstance(v, numbers.Integral):
        return True, int(v)
    return False, v


def _conv_float(v: Any) -> tuple[bool, Any]:
    t = type(v)
    if t is float:
        return math.isfinite(v), v
    if t is not bool and t is not np.bool_ and isinstance(v, numbers.Real):
        f = float(v)
        return math.isfinite(f), f
    return False, v


def _conv_str(v: Any) -> tuple[bool, Any]:
    return isinstance(v, str), v


def _conv_any(v: Any) -> tuple[bool, Any]:
    return True, v


def _converter(typ: Any) -> _Conv:
    """The checker of annotation ``typ``; annotations other than bool/int/float/str/tuple/None/unions pass."""
    origin = typing.get_origin(typ)
    if origin is typing.Union or origin is types.UnionType:
        convs = tuple(_converter(a) for a in typing.get_args(typ))

        def conv_union(v: Any) -> tuple[bool, Any]:
            for c in convs:
                ok, s = c(v)
                if ok:
                    return True, s
            return False, v
        return conv_union
    if typ is type(None):
        return lambda v: (v is None, v)
    simple = {bool: _conv_bool, int: _conv_int, float: _conv_float, str: _conv_str}
    if typ in simple:
        return simple[typ]
    if origin is tuple:
        args = typing.get_args(typ)
        variadic = len(args) == 2 and args[1] is Ellipsis
        elems = tuple(_field_check(a, None, None) for a in (args[:1] if variadic else args))

        def conv_tuple(v: Any) -> tuple[bool, Any]:
            # A YAML list or a ROS array parameter (rclpy gives array.array); the frozen config holds a tuple.
            seq = tuple(v) if isinstance(v, (list, array.array)) else v
            if not isinstance(seq, tuple):
                return False, v
            if not elems:
                return True, seq
            if not variadic and len(seq) != len(elems):
                return False, v
            out = []
            same = seq is v
            for x, c in zip(seq, elems * len(seq) if variadic else elems, strict=False):
                ok, s = c(x)
                if not ok:
                    return False, v
                same = same and s is x
                out.append(s)
            return True, v if same else tuple(out)  # unchanged: the same object, so nothing is stored again
        return conv_tuple
    return _conv_any  # arrays, nested dataclasses, dicts: the class's own business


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


def _range_test(rng: Range) -> Callable[[Any], bool]:
    """A fast membership test of ``rng`` for an already type-checked (finite) number."""
    lo = -math.inf if rng.lo is None else rng.lo
    hi = math.inf if rng.hi is None else rng.hi
    if rng.lo_open and rng.hi_open:
        return lambda v: lo < v < hi
    if rng.lo_open:
        return lambda v: lo < v <= hi
    if rng.hi_open:
        return lambda v: lo <= v < hi
    return lambda v: lo <= v <= hi


def _float_check(rng: Range | None, slow: _Conv) -> _Conv:
    """The check of a float field, one comparison chain for a Python float (NaN and +-inf fail it), else ``slow``."""
    lo = -math.inf if rng is None or rng.lo is None else float(rng.lo)
    hi = math.inf if rng is None or rng.hi is None else float(rng.hi)
    lo_open = rng is None or rng.lo is None or rng.lo_open  # an infinite bound is open: the value must be finite
    hi_open = rng is None or rng.hi is None or rng.hi_open
    if lo_open and hi_open:
        def check(v: Any) -> tuple[bool, Any]:
            return (lo < v < hi, v) if type(v) is float else slow(v)
    elif lo_open:
        def check(v: Any) -> tuple[bool, Any]:
            return (lo < v <= hi, v) if type(v) is float else slow(v)
    elif hi_open:
        def check(v: Any) -> tuple[bool, Any]:
            return (lo <= v < hi, v) if type(v) is float else slow(v)
    else:
        def check(v: Any) -> tuple[bool, Any]:
            return (lo <= v <= hi, v) if type(v) is float else slow(v)
    return check


def _field_check(typ: Any, rng: Range | None, opts: tuple[str, ...] | None) -> _Conv:
    """``check(value) -> (ok, value to store)``: type, range (element-wise for tuples) and choices."""
    conv = _converter(typ)
    in_range = None if rng is None else _range_test(rng)

    def check(v: Any) -> tuple[bool, Any]:
        ok, stored = conv(v)
        if ok and opts is not None:
            ok = stored in opts
        if ok and in_range is not None:
            ok = all(in_range(x) for x in stored) if type(stored) is tuple else in_range(stored)
        return ok, stored
    return _float_check(rng, check) if typ is float and opts is None else check


#: Per field: name, check, annotation, range, choices (the last three for the message).
_Rule = tuple[str, _Conv, Any, Range | None, tuple[str, ...] | None]
_PLANS: dict[type, tuple[_Rule, ...]] = {}


def _plan(cls: type) -> tuple[_Rule, ...]:
    plan = _PLANS.get(cls)
    if plan is None:
        hints = typing.get_type_hints(cls)
        rules = []
        for f in dataclasses.fields(cls):
            if not f.init:
                continue
            typ = hints.get(f.name, Any)
            rng, opts = f.metadata.get(RANGE_KEY), f.metadata.get(CHOICES_KEY)
            rules.append((f.name, _field_check(typ, rng, opts), typ, rng, opts))
        plan = _PLANS[cls] = tuple(rules)
    return plan


def validate(obj: Any) -> None:
    """Check every init field of config dataclass instance ``obj``; raise :class:`ConfigError` on the first bad one.

    Ints given for float fields are stored as floats, lists for tuple fields as tuples, numpy scalars as Python
    ones (also on frozen instances).
    """
    for name, check, typ, rng, opts in _plan(type(obj)):
        value = getattr(obj, name)
        ok, stored = check(value)
        if not ok:
            msg = f'{type(obj).__name__}.{name} must be {_expected(typ, rng, opts)}, got {value!r}'
            raise ConfigError(msg)
        if stored is not value:
            object.__setattr__(obj, name, stored)


def check_value(name: str, value: Any, typ: Any, *, rng: Range | None = None,
                choices: tuple[str, ...] | None = None) -> Any:
    """``value`` checked as :func:`validate` checks a field of annotation ``typ``; returns it as stored.

    For parameters outside a config class (node-level parameters); the message names ``name``.
    """
    ok, stored = _field_check(typ, rng, choices)(value)
    if not ok:
        msg = f'{name} must be {_expected(typ, rng, choices)}, got {value!r}'
        raise ConfigError(msg)
    return stored


def describe_limits(rng: Range | None, choices: tuple[str, ...] | None, *, spell_open: bool = False) -> str:
    """The allowed values in words: ``'(0, 1]'``, ``"one of 'merge', 'single'"``, or ``''`` without limits.

    ``spell_open`` adds the open bounds in words, ``'(0, 1] (0 excluded)'``, for readers who do not know the
    interval notation or see a closed range elsewhere (ROS descriptors).
    """
    if choices is not None:
        return 'one of ' + ', '.join(repr(c) for c in choices)
    if rng is None:
        return ''
    text = rng.describe()
    excluded = [_fmt(b) for b, o in ((rng.lo, rng.lo_open), (rng.hi, rng.hi_open)) if o and b is not None]
    if spell_open and excluded:
        text += f' ({" and ".join(excluded)} excluded)'
    return text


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
