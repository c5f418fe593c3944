"""sea_bench: the stack's speed on this machine, as numbers (a benchmark, not a test).

Speed targets live here, never in a timed pass/fail test: each section measures one part of
the stack (the bare rclpy ping-pong as the yardstick, the controller's compute time, many
joints, lockstep and realtime loops, the analyser, the recorder's losses, a soak, fuzz,
faults, the stability map, bag playback, the Foxglove bridge) and prints its numbers;
``--json`` writes them. What each section measures and how is in ``sea_bench --help``
(``SECTIONS_HELP`` in :mod:`.cli`).

One module per section: :mod:`.pingpong`, :mod:`.compute`, :mod:`.many_joints`,
:mod:`.loops` (the lockstep and realtime runs the other sections start), :mod:`.cpu`,
:mod:`.analysis`, :mod:`.recorder`, :mod:`.soak`, :mod:`.campaigns` (fuzz and faults),
:mod:`.map_speed`, :mod:`.play` (``sea_bag play``'s pacing), :mod:`.foxglove` (the
bridge's cost on the loop); :mod:`.cli` holds ``main`` (the ``sea_bench`` entry point) and
:mod:`.defaults` the node defaults the sections fall back on. The names other code used from
the single ``sea_bringup.bench`` module are imported here.
"""

from .analysis import (GROUND_TRUTH_TOPIC, SIM_TOPICS, STEP_TOPICS, analysis_references,
                       analysis_speed, controller_state, current_command, synthesize_bag)
from .campaigns import fault_campaign, fuzz_campaign
from .cli import REALTIME_RATES, SECTIONS, SECTIONS_HELP, main
from .compute import compute_times
from .defaults import COMMAND_WATCHDOG, sim_default
from .loops import _reaction_reports, lockstep_line, lockstep_run, realtime_line, realtime_run
from .many_joints import (JOINT_COUNTS, PER_JOINT, joints_params_file, many_joints,
                          many_joints_loops)
from .map_speed import map_speed
from .pingpong import pingpong_rate
from .recorder import recorder_lockstep, recorder_realtime
from .soak import SOAK_SAMPLE_PERIOD, late_per_minute, soak

__all__ = ['main', 'GROUND_TRUTH_TOPIC', 'SIM_TOPICS', 'STEP_TOPICS', 'analysis_references',
           'analysis_speed', 'controller_state', 'current_command', 'synthesize_bag',
           'fault_campaign', 'fuzz_campaign', 'REALTIME_RATES', 'SECTIONS', 'SECTIONS_HELP',
           'compute_times', 'COMMAND_WATCHDOG', 'sim_default', '_reaction_reports',
           'lockstep_line', 'lockstep_run', 'realtime_line', 'realtime_run', 'JOINT_COUNTS',
           'PER_JOINT', 'joints_params_file', 'many_joints', 'many_joints_loops', 'map_speed',
           'pingpong_rate', 'recorder_lockstep', 'recorder_realtime', 'SOAK_SAMPLE_PERIOD',
           'late_per_minute', 'soak']
