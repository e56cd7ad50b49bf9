"""Point the ROS 2 wheels' exported CMake targets at this interpreter's headers.

The ros-jazzy-* wheels were built in a manylinux container, and their *Export.cmake files name
that container's Python include directory (/opt/python/cp311-cp311/...). CMake refuses an
imported target whose include directory does not exist, so building any interface package
against the wheels fails until those paths name this venv's Python and numpy headers.
Idempotent: a second run finds nothing to change.
"""

import pathlib
import re
import sys
import sysconfig

import numpy

BUILD_PYTHON = re.compile(r'/opt/python/cp3\d+-cp3\d+')


def main() -> int:
    prefix = pathlib.Path(sys.prefix)
    python_include = sysconfig.get_paths()['include']
    numpy_include = numpy.get_include()
    changed = 0
    for path in sorted(prefix.glob('share/*/cmake/*.cmake')):
        text = path.read_text()
        if not BUILD_PYTHON.search(text):
            continue
        text = re.sub(BUILD_PYTHON.pattern + r'/lib/python3\.\d+/site-packages/numpy/_core/include',
                      numpy_include, text)
        text = re.sub(BUILD_PYTHON.pattern + r'/include/python3\.\d+', python_include, text)
        path.write_text(text)
        changed += 1
    print(f'patch_ros_wheels: {changed} CMake export files now use {python_include}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
