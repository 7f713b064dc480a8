"""`make demo` / `ros2 run gait_bringup demo`: the default bag through the three nodes over DDS."""

from __future__ import annotations

import argparse
import os
import statistics
import sys
from pathlib import Path

from gait_bringup.bagio import BagError


def repo_root() -> Path:
    """The workspace root: $GAIT_ROOT (set by env.sh), else the current directory."""
    return Path(os.environ.get('GAIT_ROOT') or os.getcwd())


def main(argv=None) -> int:
    from gait_bringup.live import run_live

    root = repo_root()
    ap = argparse.ArgumentParser(prog='demo', description=__doc__)
    ap.add_argument('--bag', default=str(root / 'bags' / 'default'), help='input bag (default: bags/default)')
    ap.add_argument('-o', '--output', default=str(root / 'out' / 'demo' / 'outputs'),
                    help='where the outputs are recorded (MCAP rosbag2 directory)')
    ap.add_argument('-r', '--rate', type=float, default=1.0, help='replay rate factor (0 = as fast as possible)')
    ap.add_argument('--params', help='ROS 2 parameters YAML for the nodes')
    args = ap.parse_args(argv)
    if not Path(args.bag).exists():
        print(f'demo: error: no bag at {args.bag} (regenerate it with `make bag`)', file=sys.stderr)
        return 2
    print(f'demo: playing {args.bag} through gait_tracker -> gait_keyframes -> gait_fitter '
          f'(separate processes, DDS, rate {args.rate})')
    try:
        res = run_live(args.bag, args.output, params_file=args.params, rate=args.rate)
    except (BagError, RuntimeError, FileNotFoundError) as err:
        print(f'demo: error: {err}', file=sys.stderr)
        return 2
    for line in res.summary.lines():
        print(line)
    def p50_p95(values: list[float]) -> str:
        lat = sorted(values)
        p95 = lat[min(len(lat) - 1, int(0.95 * len(lat)))]
        return f'p50 {1000 * statistics.median(lat):.1f} ms, p95 {1000 * p95:.1f} ms'

    if res.first_output_s is not None:
        print(f'first output:     {res.first_output_s:.2f} s after the first image (the wait for the first key '
              'frame and its searches)')
    if res.steady_latencies_s:
        print(f'latency:          image published -> JointState received, after the first output: '
              f'{p50_p95(res.steady_latencies_s)} ({len(res.steady_latencies_s)} frames)')
    if res.latencies_s:
        print(f'                  all fitted frames, the held ones included: {p50_p95(res.latencies_s)}')
    print(f'outputs:          {args.output} (MCAP), node logs in {args.output}.logs/')
    bad = {k: v for k, v in res.returncodes.items() if v not in (0, -2, 130)}
    if bad:
        print(f'demo: error: node processes exited with {bad}', file=sys.stderr)
        return 1
    if res.summary.frames_in == 0 or res.summary.unaccounted:
        print(f'demo: error: {res.summary.unaccounted} of {res.summary.frames_in} frames have no status',
              file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
