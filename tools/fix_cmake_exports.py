"""Rewrite build-machine paths in the ROS wheels' exported CMake targets.

The PyPI ROS 2 message wheels export CMake targets ``*__rosidl_generator_py`` whose
INTERFACE_INCLUDE_DIRECTORIES hard-code the Python and numpy include directories of the
machine that built the wheels (``/opt/python/cp311-cp311/...``). ``colcon build`` of our own
interface package links against those targets and fails with "non-existent path" unless the
paths point at this machine's Python and numpy. This script rewrites them in place; it is
idempotent (a second run finds nothing to change).
"""

import pathlib
import re
import sys
import sysconfig

import numpy


def local_paths():
    return {
        "python_include": sysconfig.get_paths()["include"],
        "numpy_include": numpy.get_include(),
    }


PATTERNS = {
    # /opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include
    "numpy_include": re.compile(r"/opt/python/[^;\"]*?/site-packages/numpy/[^;\"]*?include"),
    # /opt/python/cp311-cp311/include/python3.11
    "python_include": re.compile(r"/opt/python/[^;\"/]+/include/python[0-9.]+"),
}


def rewrite(prefix: pathlib.Path) -> int:
    paths = local_paths()
    changed = 0
    for export in sorted(prefix.glob("share/*/cmake/*Export.cmake")):
        text = export.read_text()
        new = text
        for key, pattern in PATTERNS.items():
            new = pattern.sub(paths[key], new)
        if new != text:
            export.write_text(new)
            changed += 1
    return changed


if __name__ == "__main__":
    prefix = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else sys.prefix)
    n = rewrite(prefix)
    print(f"fix_cmake_exports: rewrote {n} export file(s) under {prefix}")
