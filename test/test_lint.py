"""Lint: pyflakes over every Python file of the workspace's packages, the tests and tools
(unused imports and names, undefined names, redefinitions), as ament_flake8 does for ROS
packages. A finding fails with the file, line and message."""

import io
import os

from pyflakes.api import checkPath
from pyflakes.reporter import Reporter

from ros_harness import ROOT

FOLDERS = ('sea_core', 'sea_ros_common', 'sea_control_node', 'sea_plant_sim_node',
           'sea_bringup', 'sea_bagfile', 'sea_bag', 'sea_analysis', 'test', 'tools')


def _python_files():
    for folder in FOLDERS:
        for base, dirs, files in os.walk(os.path.join(ROOT, folder)):
            dirs[:] = [d for d in dirs if d not in ('__pycache__', 'build', 'install')
                       and not d.endswith('.egg-info')]
            yield from (os.path.join(base, name) for name in sorted(files)
                        if name.endswith('.py'))


def test_pyflakes_finds_nothing():
    paths = list(_python_files())
    assert len(paths) > 50, paths
    out, err = io.StringIO(), io.StringIO()
    reporter = Reporter(out, err)
    found = sum(checkPath(path, reporter) for path in paths)
    report = (out.getvalue() + err.getvalue()).replace(ROOT + os.sep, '')
    assert found == 0 and not err.getvalue(), report
