"""The stage timers of ``bench_stages`` and the there-and-back helpers of ``bench_passes`` (no process run)."""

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


def test_the_way_back_is_the_mirror_image_and_each_way_is_scored_on_its_own():
    """``bench_passes``: an image and its camera mirrored left-right; a way scored on the truth of its own frames."""
    import math
    from types import SimpleNamespace

    import numpy as np

    from gait_eval.bench_passes import _mirror, pass_errors

    px = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3)
    img = SimpleNamespace(encoding='rgb8', height=2, width=3, step=10, data=np.pad(px.reshape(2, 9), ((0, 0), (0, 1))).tobytes())
    m = _mirror(img, 'sensor_msgs/msg/Image')
    assert m.step == 9 and np.array_equal(np.frombuffer(m.data, np.uint8).reshape(2, 3, 3), px[:, ::-1])
    info = SimpleNamespace(width=640, k=[500.0, 0, 300.0, 0, 500.0, 240.0, 0, 0, 1], p=[500.0, 0, 300.0, 0] + [0] * 8)
    assert _mirror(info, 'sensor_msgs/msg/CameraInfo').k[2] == 340.0 and info.p[2] == 340.0
    truth = np.zeros((4, 8))
    poses = {i: np.zeros(12) for i in range(8)}
    for i in range(4, 8):
        poses[i][4:8] = math.radians(2.0)  # the way back 2 deg off at the hips and knees
    there, back = pass_errors(poses, truth, 4)
    assert there == 0.0 and back == pytest.approx(2.0)
