#!/usr/bin/env python3
"""`process --jobs`: the speed-up from 1 to N jobs on a folder of bags, and that the outputs do not change.

    tools/in_env python -m gait_eval.bench_jobs              # the mocap_renders walks, jobs 1 and 2, 2 rounds
    tools/in_env python -m gait_eval.bench_jobs --jobs 1,2,4 --rounds 3

The walks of ``DATA/mocap_renders`` are imported once (the project's own ``import``) into a folder of bags;
then ``process FOLDER -o OUT --jobs J`` runs for each J, the settings interleaved round by round so that the
machine's drift falls on all of them alike. Prints the wall time of each run, the speed-up of each J against
1 job from the same rounds (median), the cores, and whether every J wrote the same messages as 1 job. Wall
times on a shared machine move from run to run; the ratios measured side by side are the figures to quote.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

from gait_eval.paths import data_root


def _messages(folder: Path) -> dict[str, list]:
    from gait_bringup.bagio import read_raw

    return {d.name: list(read_raw(d)) for d in sorted(folder.iterdir()) if d.is_dir() and not d.name.endswith('.logs')}


def main(argv=None) -> int:
    from gait_bringup.import_footage import import_footage

    ap = argparse.ArgumentParser(prog='bench_jobs', description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--data', default=None, help='walking data, read only (default: $GAIT_DATA, else ../shared/data)')
    ap.add_argument('--jobs', default='1,2', help='comma-separated job counts (1 is always included)')
    ap.add_argument('--rounds', type=int, default=2)
    ap.add_argument('--work', default='out/bench_jobs', help='work folder (default out/bench_jobs)')
    args = ap.parse_args(argv)
    data = data_root(args.data)
    walks = sorted(p for p in (data / 'mocap_renders').glob('*') if (p / 'frames').is_dir())
    if not walks:
        print(f'bench_jobs: no walks in {data / "mocap_renders"} (see the README, Data)', file=sys.stderr)
        return 2
    jobs = sorted({1, *(int(j) for j in args.jobs.split(','))})
    work = Path(args.work)
    bags = work / 'bags'
    bags.mkdir(parents=True, exist_ok=True)
    frames = 0
    for w in walks:
        imp = import_footage(w / 'frames', bags / w.name, masks=w / 'masks', camera_info=w / 'camera.yaml',
                             fps=30.0, overwrite=True)  # the renders' rate (their README)
        frames += imp.frames
    print(f'{len(walks)} bags, {frames} frames; {os.cpu_count()} cores; jobs {jobs}, {args.rounds} rounds')
    walls: dict[int, list[float]] = {j: [] for j in jobs}
    for rnd in range(args.rounds):
        for j in jobs:
            out = work / f'out-j{j}'
            t0 = time.perf_counter()
            r = subprocess.run([sys.executable, '-m', 'gait_bringup.process', str(bags), '-o', str(out), '--jobs',
                                str(j), '--overwrite', '--no-progress'], capture_output=True, text=True, check=False)
            wall = time.perf_counter() - t0
            if r.returncode != 0:
                print(f'bench_jobs: process --jobs {j} failed:\n{r.stdout}\n{r.stderr}', file=sys.stderr)
                return 1
            walls[j].append(wall)
            print(f'round {rnd + 1}  --jobs {j}: {wall:6.1f} s  ({frames / wall:5.1f} frames/s)', flush=True)
    ref = _messages(work / 'out-j1')
    for j in jobs[1:]:
        ratios = [a / b for a, b in zip(walls[1], walls[j], strict=True)]
        same = _messages(work / f'out-j{j}') == ref
        print(f'--jobs {j}: {statistics.median(ratios):.2f}x the rate of --jobs 1 (per round: '
              + ', '.join(f'{x:.2f}' for x in ratios) + '); outputs ' + ('the same' if same else 'DIFFER'))
        if not same:
            return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
