"""Where the evaluation tools find the workspace and the real walking data, with or without --symlink-install."""

from __future__ import annotations

import os
from pathlib import Path

#: Environment variable naming the workspace root (the folder with ``src/`` and ``bags/``).
ROOT_ENV = 'GAIT_ROOT'
#: Environment variable naming the real-data folder (CASIA-B, DAVIS, DeepMimic, mocap renders, ...).
DATA_ENV = 'GAIT_DATA'


def _is_workspace(p: Path) -> bool:
    return (p / 'src' / 'gait_msgs' / 'package.xml').is_file()


def workspace_root() -> Path:
    """The workspace root: ``$GAIT_ROOT``, else the nearest ancestor of the current folder, else of this file.

    An installed (non-symlink) package lives under ``install/``, whose parents still hold the workspace
    when it was built in place; the current folder covers an install elsewhere. Falls back to the
    current folder.
    """
    env = os.environ.get(ROOT_ENV)
    if env:
        return Path(env).resolve()
    cwd = Path.cwd().resolve()
    for p in (cwd, *cwd.parents, *Path(__file__).resolve().parents):
        if _is_workspace(p):
            return p
    return cwd


def data_root(arg: str | os.PathLike[str] | None = None) -> Path:
    """The real-data folder: ``arg`` (a ``--data`` option), else ``$GAIT_DATA``, else ``../shared/data``.

    The last is taken from the workspace root. The folder need not exist: callers skip what is absent.
    """
    if arg:
        return Path(arg)
    env = os.environ.get(DATA_ENV)
    if env:
        return Path(env)
    return workspace_root().parent / 'shared' / 'data'
