"""Wall time of the pipeline's stages inside `process`: `python -m gait_eval.bench_stages BAG [--online] [-p K=V]`.

Runs ``process_bag`` on BAG twice in this process (the first run warms imports and caches up) and reports, for
the second, the wall milliseconds spent in each timed function (inclusive: a function's time holds the time of
the timed functions it calls), their calls, and the fitter's render counts. ``-p key=value`` overrides a fitter
parameter (YAML value), e.g. ``-p amortise_passes=false``. Figures only: this machine is shared, so nothing here
is a pass/fail threshold. ``docs/profiling.md`` quotes its output.
"""

from __future__ import annotations

import argparse
import collections
import functools
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

#: (module, class, method) of the functions timed.
TIMED = (
    ('gait_tracker.processor', 'TrackerProcessor', 'on_image'),
    ('gait_tracker.tracking', 'FeatureTracker', 'step'),
    ('gait_tracker.tracking', 'FeatureTracker', '_track'),
    ('gait_tracker.tracking', 'FeatureTracker', '_detect'),
    ('gait_tracker.tracking', 'FeatureTracker', '_head_flags'),
    ('gait_keyframes.processor', 'KeyframeProcessor', 'on_tracks'),
    ('gait_fitter.fitting', 'GaitFitter', 'step'),
    ('gait_fitter.fitting', 'GaitFitter', 'flush'),
    ('gait_fitter.fitting', 'GaitFitter', '_fit'),
    ('gait_fitter.tuning', 'Tuner', 'whole_search'),
    ('gait_fitter.scoring', 'Scorer', 'align'),
    ('gait_fitter.render', 'SilhouetteRenderer', 'render_in_box'),
    ('gait_fitter.render', 'SilhouetteRenderer', 'render'),
    ('gait_fitter.render', 'SilhouetteRenderer', '__init__'),
    ('gait_fitter.placement', 'Placement', 'pose_at'),
)


class Timers:
    """Inclusive wall time and calls of wrapped methods (put back by :meth:`restore`)."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = collections.defaultdict(float)
        self.calls: collections.Counter[str] = collections.Counter()
        self._saved: list[tuple[Any, str, Callable[..., Any]]] = []

    def wrap(self, cls: Any, name: str) -> None:
        f = getattr(cls, name)
        label = f'{cls.__name__}.{name}'

        @functools.wraps(f)
        def timed(*args: Any, **kwargs: Any) -> Any:
            t = time.perf_counter()
            try:
                return f(*args, **kwargs)
            finally:
                self.seconds[label] += time.perf_counter() - t
                self.calls[label] += 1
        self._saved.append((cls, name, f))
        setattr(cls, name, timed)

    def restore(self) -> None:
        for cls, name, f in reversed(self._saved):
            setattr(cls, name, f)
        self._saved.clear()

    def clear(self) -> None:
        self.seconds.clear()
        self.calls.clear()


def with_fitter_overrides(params: dict, pairs: list[str], ap: argparse.ArgumentParser) -> dict:
    """``params`` (node parameters by node) with each ``KEY=VALUE`` of ``pairs`` (YAML values) set on the fitter;
    a pair without ``=`` is refused through ``ap``."""
    import yaml

    for kv in pairs:
        key, sep, value = kv.partition('=')
        if not sep:
            ap.error(f'-p wants KEY=VALUE, got {kv!r}')
        params.setdefault('gait_fitter', {})[key] = yaml.safe_load(value)
    return params


def main(argv: list[str] | None = None) -> int:
    import importlib

    from gait_bringup.pipeline import load_params
    from gait_bringup.process import process_bag

    ap = argparse.ArgumentParser(prog='bench_stages', description=__doc__.splitlines()[0])
    ap.add_argument('bag', help='input bag (rosbag2 MCAP directory)')
    ap.add_argument('--online', action='store_true', help='the fitter as the live node runs it')
    ap.add_argument('-p', '--param', action='append', default=[], metavar='KEY=VALUE',
                    help='a fitter parameter override (repeatable)')
    args = ap.parse_args(argv)
    params = with_fitter_overrides(load_params(), args.param, ap)
    timers = Timers()
    for mod, cls, name in TIMED:
        timers.wrap(getattr(importlib.import_module(mod), cls), name)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            process_bag(args.bag, Path(tmp) / 'warm', params=params, online=args.online)
            timers.clear()
            w0, c0 = time.perf_counter(), time.process_time()
            summary, _ = process_bag(args.bag, Path(tmp) / 'out', params=params, online=args.online)
            wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    finally:
        timers.restore()
    renders, frame_renders, fitted = summary.fitter_renders or (0, 0, 0)
    frames = max(1, summary.frames_in)
    print(f'{args.bag}: {summary.frames_in} frames, {wall:.3f} s wall ({1e3 * wall / frames:.1f} ms a frame), '
          f'{cpu:.3f} s CPU; fitter renders {renders} ({frame_renders} of the {fitted} fitted frames)')
    print('| function | wall s | share | calls | ms a call |')
    print('|---|---|---|---|---|')
    for label, s in sorted(timers.seconds.items(), key=lambda kv: -kv[1]):
        n = timers.calls[label]
        print(f'| {label} | {s:.3f} | {100 * s / wall:.1f} % | {n} | {1e3 * s / n:.3f} |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
