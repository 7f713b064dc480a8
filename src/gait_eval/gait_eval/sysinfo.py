"""Machine facts the benchmark reports record: CPU model, load average, git state. Never raise."""

from __future__ import annotations

import subprocess
from pathlib import Path


def git(root, *args: str) -> str:
    """Output of ``git ARGS`` run in ``root`` ('' when git or the repository is not there)."""
    try:
        return subprocess.run(['git', *args], cwd=root, capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ''


def cpu_model() -> str:
    """'model name' of /proc/cpuinfo, '' if unknown."""
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                return line.split(':', 1)[1].strip()
    except OSError:
        pass
    return ''


def loadavg() -> str:
    """The 1, 5 and 15 minute load averages, or 'n/a'."""
    try:
        return ' '.join(Path('/proc/loadavg').read_text().split()[:3])
    except OSError:
        return 'n/a'
