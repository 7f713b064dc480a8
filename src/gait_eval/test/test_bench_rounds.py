"""The bench's choice among interleaved rounds (pure functions: no runs)."""

from __future__ import annotations

from gait_eval.bench import best_round, merge_mediapipe


def _run(cpu_s: float, fps: float) -> dict:
    return {'cpu_total_s': cpu_s, 'cpu_ms_per_frame': cpu_s * 10, 'fps': fps, 'out': f'o{cpu_s}'}


def test_best_round_is_the_lowest_cpu_and_keeps_every_round():
    b = best_round([_run(3.0, 20.0), _run(2.0, 30.0), {'error': 'crashed'}])
    assert b['out'] == 'o2.0'
    assert b['rounds_cpu_ms'] == [30.0, 20.0] and b['rounds_fps'] == [20.0, 30.0]


def test_best_round_of_failed_runs_is_the_failure():
    assert 'error' in best_round([{'error': 'x'}])


def test_merge_mediapipe_takes_the_fastest_pass_per_sequence():
    p1 = {'versions': {}, 'sequences': [{'name': 'a', 'fps': 40.0}, {'name': 'b', 'fps': 50.0}]}
    p2 = {'versions': {}, 'sequences': [{'name': 'a', 'fps': 45.0}, {'name': 'b', 'fps': 30.0}]}
    m = merge_mediapipe([p1, p2])
    assert [s['fps'] for s in m['sequences']] == [45.0, 50.0]
    assert m['sequences'][0]['fps_rounds'] == [40.0, 45.0]
    assert merge_mediapipe([]) is None
