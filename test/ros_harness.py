"""Test helpers: the repository's paths and the two nodes as processes with its parameter
file; the rest lives in sea_bringup (used by the demo too)."""

import os

from sea_bringup.processes import NodeProcess

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), '..'))
CONFIG = os.path.join(ROOT, 'config', 'valkyrie_hip.yaml')


def controller_process(tmp_path, tag, *args):
    """``sea_control_node --ros-args --params-file CONFIG *args`` (not started yet)."""
    return NodeProcess('sea_control_node', 'sea_control_node',
                       ['--params-file', CONFIG, *args], tmp_path, tag=tag)


def sim_process(tmp_path, tag, *args):
    """``sea_plant_sim_node --ros-args --params-file CONFIG -p real_time_factor:=0.0 *args``
    (not started yet): lockstep as fast as the controller answers, as the tests expect (the
    node's default paces at real time; a later ``-p real_time_factor`` overrides it)."""
    return NodeProcess('sea_plant_sim_node', 'sea_plant_sim_node',
                       ['--params-file', CONFIG, '-p', 'real_time_factor:=0.0', *args],
                       tmp_path, tag=tag)
