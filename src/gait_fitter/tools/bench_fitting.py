#!/usr/bin/env python3
"""Moved to :mod:`gait_fitter.bench_fitting` (importable and tested); this path keeps working.

    make bench-fitting
    tools/in_env python -m gait_fitter.bench_fitting [--quick] [--casia DIR] [--deepmimic DIR] [--variant ...]
"""

import sys

from gait_fitter.bench_fitting import main

if __name__ == '__main__':
    sys.exit(main())
