#!/usr/bin/env python3
"""Repoint the include paths that the ROS 2 Jazzy PyPI wheels hard-code to their build machine.

Every ``<venv>/share/*/cmake/*__rosidl_generator_pyExport.cmake`` names
``/opt/python/cp311-cp311/include/python3.11`` and the numpy include directory of the wheel builder;
cmake's generate step fails on them. This rewrites them to this interpreter's paths. Idempotent.
"""

import pathlib
import sys
import sysconfig

import numpy

OLD_PY_INCLUDE = '/opt/python/cp311-cp311/include/python3.11'
OLD_NP_INCLUDE = '/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include'


def main() -> int:
    prefix = pathlib.Path(sys.prefix)
    new_py = sysconfig.get_paths()['include']
    new_np = numpy.get_include()
    changed = 0
    for path in sorted((prefix / 'share').glob('*/cmake/*.cmake')):
        text = path.read_text()
        if OLD_PY_INCLUDE not in text and OLD_NP_INCLUDE not in text:
            continue
        # numpy's path first: it contains the python prefix as a substring.
        text = text.replace(OLD_NP_INCLUDE, new_np).replace(OLD_PY_INCLUDE, new_py)
        path.write_text(text)
        changed += 1
    print(f'fix_ros_wheels: repointed include paths in {changed} cmake file(s) under {prefix}/share')
    return 0


if __name__ == '__main__':
    sys.exit(main())
