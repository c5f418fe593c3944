#!/usr/bin/env python3
"""Point the ROS wheels' exported CMake targets at this venv's include dirs.

The ``ros-*`` wheels on PyPI were built in a manylinux container, and their exported CMake
targets name that machine's Python and numpy include dirs, so CMake stops building any
interface package ("Imported target ... includes non-existent path"). This tool rewrites
them in the venv (:func:`fix_venv`); ``make venv`` runs it. Usage::

    python tools/fix_cmake_include_paths.py [VENV]
"""

import argparse
import os
import pathlib
import re
import subprocess
import sys

# Build-machine paths as they appear in the wheels (manylinux: /opt/python/cpXY-cpXY).
_PYTHON_INCLUDE = re.compile(r'/opt/python/cp3\d+-cp3\d+t?/include/python3\.\d+t?')
_NUMPY_INCLUDE = re.compile(
    r'/opt/python/cp3\d+-cp3\d+t?/lib/python3\.\d+t?/site-packages/numpy/(?:_core|core)/include')

_QUERY = ('import sysconfig, numpy; '
          "print(sysconfig.get_paths()['include']); print(numpy.get_include())")


class VenvError(RuntimeError):
    """The venv is missing or its interpreter cannot report its include dirs."""


def venv_include_dirs(venv):
    """Return ``(python_include, numpy_include)`` of the venv's interpreter.

    Parameters
    ----------
    venv : pathlib.Path
        Root of a virtual environment (holds ``pyvenv.cfg`` and ``bin/python``).

    Returns
    -------
    tuple of str
        The interpreter's C include dir and numpy's include dir, both existing.

    Raises
    ------
    VenvError
        If the venv, its python or numpy is missing.
    """
    python = venv / 'bin' / 'python'
    if not (venv / 'pyvenv.cfg').is_file() or not python.exists():
        raise VenvError(f'no virtual environment at {venv} '
                        '(expected pyvenv.cfg and bin/python; run `make venv`)')
    result = subprocess.run([str(python), '-c', _QUERY],
                            capture_output=True, text=True, check=False)
    lines = result.stdout.split()
    if result.returncode != 0 or len(lines) != 2:
        last = (result.stderr.strip().splitlines() or ['no output'])[-1]
        raise VenvError(f'{python} cannot report its include dirs '
                        f'(is numpy installed?): {last}')
    for path in lines:
        if not os.path.isdir(path):
            raise VenvError(f'include dir reported by {python} does not exist: {path}')
    return lines[0], lines[1]


def fix_file(path, python_include, numpy_include):
    """Rewrite the build-machine include paths in one file.

    Returns
    -------
    bool
        True if the file was changed.
    """
    text = path.read_text(encoding='utf-8')
    # numpy's path first: both start with /opt/python/cpXY-cpXY/, neither contains
    # the other, but keep the order explicit.
    new = _NUMPY_INCLUDE.sub(numpy_include, text)
    new = _PYTHON_INCLUDE.sub(python_include, new)
    if new == text:
        return False
    path.write_text(new, encoding='utf-8')
    return True


def fix_venv(venv):
    """Fix every ``share/**/*.cmake`` file of the venv.

    The exported targets (``share/<pkg>/cmake/*rosidl_generator_pyExport.cmake``) name the
    build machine's Python include dir and numpy include dir, e.g.::

        /opt/python/cp311-cp311/include/python3.11
        /opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include

    and CMake then stops with "Imported target
    builtin_interfaces::builtin_interfaces__rosidl_generator_py includes non-existent path".
    Those two paths become the venv interpreter's ``sysconfig.get_paths()['include']`` and
    ``numpy.get_include()``. Only files inside the venv change, and it is idempotent: a
    second run changes nothing.

    Returns
    -------
    tuple of int
        ``(changed, scanned)``: files rewritten and ``.cmake`` files looked at.
    """
    python_include, numpy_include = venv_include_dirs(venv)
    changed = scanned = 0
    for path in sorted((venv / 'share').rglob('*.cmake')):
        if not path.is_file():
            continue
        scanned += 1
        changed += fix_file(path, python_include, numpy_include)
    return changed, scanned


def main(argv=None):
    """Command line: VENV defaults to ``$VIRTUAL_ENV``, else to ``.venv`` at the repository root.

    Returns
    -------
    int
        0 on success (also when nothing needed a change), 2 when the venv is missing or
        unusable.
    """
    repo_root = pathlib.Path(__file__).resolve().parent.parent
    default = os.environ.get('VIRTUAL_ENV') or str(repo_root / '.venv')
    parser = argparse.ArgumentParser(
        description="Rewrite the ROS wheels' build-machine Python/numpy include "
                    'paths in VENV/share/**/*.cmake to this venv\'s own.')
    parser.add_argument('venv', nargs='?', default=default,
                        help='virtual environment to fix (default: %(default)s)')
    args = parser.parse_args(argv)
    venv = pathlib.Path(args.venv).absolute()
    try:
        changed, scanned = fix_venv(venv)
    except VenvError as err:
        print(f'fix_cmake_include_paths: error: {err}', file=sys.stderr)
        return 2
    print(f'fix_cmake_include_paths: changed {changed} of {scanned} .cmake files '
          f'in {venv / "share"}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
