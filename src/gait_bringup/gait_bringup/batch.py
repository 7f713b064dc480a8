"""`process` over several bags: one child process per bag, ``jobs`` at a time, each bag's failure its own.

Each bag runs as ``python -m gait_bringup.process BAG -o OUT/NAME`` (the same command a single bag runs, with
the same options), so a bag that crashes, hangs on damaged data or runs out of memory stops only itself. Its
standard output and error go to ``OUT/NAME.log``; the batch prints one line per bag when it ends and a summary
at the end. Each output holds the same messages as a single run of the same bag (the pipeline is
deterministic and the children share nothing).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO

from gait_bringup.bagio import BagError


def is_bag(path: Path) -> bool:
    """A bare ``.mcap`` file or a rosbag2 directory (its ``metadata.yaml`` and ``.mcap`` files).

    A directory without ``metadata.yaml`` is a folder of bags: each ``.mcap`` file in it is a bag of its own."""
    return (path.is_file() and path.suffix == '.mcap') or (path.is_dir() and (path / 'metadata.yaml').is_file())


def expand_inputs(inputs: Sequence[str | os.PathLike]) -> list[Path]:
    """The bags named by ``inputs``: each a bag, or a folder whose entries (one level down) are bags.

    Raises BagError for an input that does not exist, a folder without bags, or two bags that would write to
    the same output name."""
    bags: list[Path] = []
    for item in inputs:
        p = Path(item)
        if not p.exists():
            msg = f'bag {p} does not exist'
            raise BagError(msg)
        if is_bag(p):
            bags.append(p)
            continue
        if not p.is_dir():
            msg = f'{p} is not an .mcap file, a rosbag2 directory or a folder of bags'
            raise BagError(msg)
        found = sorted(q for q in p.iterdir() if is_bag(q))
        if not found:
            msg = f'{p} holds no bags (rosbag2 directories with metadata.yaml, or .mcap files)'
            raise BagError(msg)
        bags.extend(found)
    seen: dict[str, Path] = {}
    for b in bags:
        name = output_name(b)
        if name in seen:
            msg = f'{seen[name]} and {b} would both write {name}: give bags distinct names'
            raise BagError(msg)
        seen[name] = b
    return bags


def output_name(bag: Path) -> str:
    """The name of a bag's output under the output folder: its directory name, or its file name without .mcap."""
    return bag.stem if bag.is_file() else bag.name


@dataclass
class BagRun:
    """One bag of a batch: where it went and how it ended (``returncode`` None while it runs)."""

    bag: Path
    output: Path
    log: Path
    returncode: int | None = None
    wall_s: float = 0.0
    frames: int | None = None
    error: str = ''

    @property
    def ok(self) -> bool:
        return self.returncode == 0


def _frames_of(log_text: str) -> int | None:
    for line in log_text.splitlines():
        if line.startswith('frames in:'):
            try:
                return int(line.split(':', 1)[1].split()[0])
            except (ValueError, IndexError):
                return None
    return None


def _last_error(log_text: str) -> str:
    lines = [ln.strip() for ln in log_text.splitlines() if ln.strip()]
    for ln in reversed(lines):
        if 'error' in ln.lower() or ln.startswith(('Traceback', 'process:')):
            return ln
    return lines[-1] if lines else 'no output'


def run_batch(bags: Sequence[Path], out_dir: Path, child_args: Sequence[str], *, jobs: int = 1,
              on_done: Callable[[BagRun, int, int], None] | None = None, poll_s: float = 0.05) -> list[BagRun]:
    """Process ``bags`` into ``out_dir/NAME``, at most ``jobs`` child processes at a time.

    ``child_args`` are the options passed to every child (``--params``, ``--online``, ...). ``on_done(run, done,
    total)`` is called as each bag ends. Returns the runs in the order of ``bags``; a failed bag has a non-zero
    ``returncode`` and ``error`` (the last error line of its log), and the others are unaffected."""
    if jobs < 1:
        msg = f'jobs must be >= 1, got {jobs}'
        raise ValueError(msg)
    out_dir.mkdir(parents=True, exist_ok=True)
    runs = [BagRun(b, out_dir / output_name(b), out_dir / f'{output_name(b)}.log') for b in bags]
    todo = list(runs)
    running: dict[int, tuple[BagRun, subprocess.Popen[bytes], IO[str], float]] = {}
    done = 0
    try:
        while todo or running:
            while todo and len(running) < jobs:
                r = todo.pop(0)
                fh: IO[str] = open(r.log, 'w')  # noqa: SIM115 - closed when the child ends
                cmd = [sys.executable, '-m', 'gait_bringup.process', str(r.bag), '-o', str(r.output), '--no-progress',
                       *child_args]
                proc = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
                running[proc.pid] = (r, proc, fh, time.perf_counter())
            for pid, (r, proc, fh, t0) in list(running.items()):
                rc = proc.poll()
                if rc is None:
                    continue
                fh.close()
                del running[pid]
                r.returncode, r.wall_s = rc, time.perf_counter() - t0
                text = r.log.read_text(errors='replace')
                r.frames = _frames_of(text)
                if rc != 0:
                    r.error = _last_error(text)
                done += 1
                if on_done is not None:
                    on_done(r, done, len(runs))
            if running:
                time.sleep(poll_s)
    finally:
        for r, proc, fh, _ in running.values():  # interrupted: stop the children still running
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            fh.close()
            r.returncode = proc.returncode
            r.error = 'interrupted'
    return runs
