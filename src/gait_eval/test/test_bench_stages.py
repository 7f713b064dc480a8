"""The stage timers of ``bench_stages`` (no process run: a toy class)."""

from __future__ import annotations

import pytest

from gait_eval.bench_stages import Timers, main


class _Toy:
    def outer(self, n: int) -> int:
        return sum(self.inner(i) for i in range(n))

    def inner(self, i: int) -> int:
        return i


def test_timers_count_calls_inclusively_and_put_the_methods_back():
    t = Timers()
    before = _Toy.__dict__['inner']
    t.wrap(_Toy, 'outer')
    t.wrap(_Toy, 'inner')
    assert _Toy().outer(5) == 10
    assert t.calls['_Toy.outer'] == 1 and t.calls['_Toy.inner'] == 5
    assert t.seconds['_Toy.outer'] >= t.seconds['_Toy.inner'] > 0
    t.restore()
    assert _Toy.__dict__['inner'] is before


def test_a_parameter_without_a_value_is_refused():
    with pytest.raises(SystemExit):
        main(['some/bag', '-p', 'amortise_passes'])
