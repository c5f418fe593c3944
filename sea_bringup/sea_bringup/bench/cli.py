"""sea_bench: the stack's speed on this machine, as numbers (a benchmark, not a test).

The command line: the options, their checks, and the sections run one after the other, each
in :func:`run_section` so that one that fails is reported and the others still run.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import platform
import shutil
import sys
import tempfile
import time

from .analysis import analysis_speed
from .campaigns import fault_campaign, fuzz_campaign
from .compute import compute_times
from .cpu import _cpu_line
from .foxglove import foxglove_cost
from .loops import lockstep_line, lockstep_run, realtime_line, realtime_run
from .many_joints import PER_JOINT, many_joints, many_joints_loops
from .map_speed import map_speed
from .pingpong import pingpong_rate
from .play import play_speed
from .recorder import recorder_lockstep, recorder_realtime
from .soak import soak

__all__ = ['main', 'SECTIONS', 'SECTIONS_HELP', 'REALTIME_RATES', 'run_section']


SECTIONS = ('pingpong', 'compute', 'many_joints', 'lockstep', 'realtime', 'analysis', 'play',
            'recorder', 'soak', 'fuzz', 'faults', 'map', 'foxglove')
#: What each section measures (the epilog of ``sea_bench --help``).
SECTIONS_HELP = '''\
sections:
- the yardstick (pingpong, run first): round trips per second of the bare rclpy
  ping-pong, two processes with one std_msgs/Float64 each way (sea_pingpong, the
  loop topics' QoS, SingleThreadedExecutor), median and p99 round trip;
- the controller's compute time per tick (sea_core, median and p99) and the simulated
  actuator's per step;
- many_joints: the tick time per sample of sea_core's ControllerBank for N = 1, 5, 25
  and 100 joints, and the step time of its ActuatorBank, in-process; then the
  two nodes with N copies of the params file's joint: lockstep steps per second and the
  late fraction in realtime at 1 kHz, per N;
- closed-loop steps per second in lockstep at 5 kHz between the two processes: every topic
  every step, the monitoring topics every 10th step (monitor_decimation,
  state_decimation), and every step with sea_record beside the nodes (as
  sea_experiment starts it); each rate also as a share of the ping-pong's;
- the share of late commands in realtime mode at 1, 2 and 5 kHz over 60 s, each without and
  with sea_record beside the nodes, and the controller's reaction time at 1 kHz;
- for each lockstep and realtime run the CPU time per step of each node process (user +
  system of /proc/<pid>/stat, over the run's steps: from its first joint state in
  lockstep, from the simulator's first /diagnostics in realtime, so that the processes'
  start-up, some 1.5 s of CPU for the controller, is not counted);
- the analyser's speed: messages per second of sea_analysis.analyze.analyse (the reading
  part alone, and the whole analysis) over a bag of 60 s of sim time at 5 kHz. The bag is
  synthesized offline, not recorded (a recorded run that long takes some 15 min in lockstep):
  the ROS-free closed loop (SimulatedActuator + DobImpedanceController, a few
  reference steps) fills the messages as the two nodes fill them, rclpy serializes them
  and the recorder's own writer (sea_bagfile.writer.BagWriter) writes the bag, with the
  schemas, the channels' QoS metadata and the times sea_record gives them
  (--analysis-bag reads a given bag instead); beside it the independent readers' rates on
  the same bag (mcap-ros2-support; rosbags when it is installed);
- play: sea_bag play of such a synthesized 5 kHz one-joint bag (--play-seconds; some 35,000
  messages/s of bag time on 8 topics) at rate 1 and 10: how late each publish is behind its
  due time (the player's own --report: p50, p99, max) and the messages per second it
  sustains; independently, /joint_states at a subscriber in the bench process, its receive
  times against the due times from the player's clock anchor;
- the recorder's lost messages (goal: none), sea_record beside the nodes: in lockstep at
  5 kHz, the distinct per-step stamps of each topic in the bag against the steps the
  simulator took; in realtime at 1 kHz, the stamps in the bag against the simulator's own
  step counts (window by window between its /diagnostics reports) and the controller's
  tick count; with the recorder's own received / written / lost in transport counts from its
  final report. These are the bags of the recorded lockstep run and of the recorded 1 kHz
  realtime run when those sections run (nothing is run twice), else runs of their own
  (--recorder-lockstep-seconds, --recorder-realtime-seconds);
- soak: 10 min realtime at 1 kHz with the recorder: the resident memory of the three
  processes every 10 s, the late commands minute by minute, and whether the bag is complete.

- no input stops the loop (fuzz): >= 10,000 parameter sets through the parameter
  services of both nodes and >= 100,000 odd messages at them (sea_bringup.fuzz, the
  campaigns of test_fuzz.py at length), with the violations counted;
- faults (faults): kill -9 of the controller and of the simulator at random moments of
  a realtime run at 1 kHz, the time to zero current, and whether control resumes after a
  restart.

- the stability and passivity map (map, sea_core.stability_map): gain sets per second
  of the continuous verdict over 200,000 random (Kpi, Kdi) of the default map ranges, DOB on
  and off, and apart from it the continuous poles (batch eigenvalues), the discrete verdict
  at the control rate and the passivity minimum over the default band; beside them the
  per-point check (ClosedLoopModel) the batch replaces.

- the live Foxglove bridge's cost (foxglove): the realtime 1 kHz late fraction and the
  lockstep rate without sea_foxglove and with it and one client subscribed to every
  channel, runs of each in ABBA order (goal: less than half a percentage point more late
  commands); and the late fraction with a client on the shipped layout's topics only.

--sections picks some of them; the durations and counts are options; --json writes
the numbers of the sections run (see its help for the keys).

A section that fails (an exception: a node process that did not exit 0, a timeout) does
not end the run: the printout shows "sea_bench: section <name> FAILED: <reason>" (one
line), the other sections still run, the JSON gets the key failed_sections (only then:
a list of {"section": <name>, "error": <reason>}) beside the numbers the section had
measured before it failed, and sea_bench exits 1 at the end.
'''
#: [Hz] The realtime section's rates.
REALTIME_RATES = (1000.0, 2000.0, 5000.0)




def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='sea_bench', description=__doc__.splitlines()[0],
                                     epilog=SECTIONS_HELP,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--params-file', required=True,
                        help='parameter file for both nodes (e.g. config/valkyrie_hip.yaml)')
    parser.add_argument('--pingpong-seconds', type=float, default=10.0,
                        help='length of the ping-pong measurement (default: %(default)s s)')
    parser.add_argument('--realtime-seconds', type=float, default=60.0,
                        help='length of each realtime run, %s Hz, each without and with the '
                             'recorder (default: %%(default)s s)'
                             % ', '.join(f'{r:g}' for r in REALTIME_RATES))
    parser.add_argument('--lockstep-seconds', type=float, default=4.0,
                        help='simulated time of each lockstep run (default: %(default)s s)')
    parser.add_argument('--many-joints-lockstep-seconds', type=float, default=6.0,
                        help='simulated time of each lockstep run of the many_joints section '
                             '(default: %(default)s s)')
    parser.add_argument('--many-joints-realtime-seconds', type=float, default=20.0,
                        help='length of each realtime 1 kHz run of the many_joints section '
                             '(default: %(default)s s)')
    parser.add_argument('--analysis-seconds', type=float, default=60.0,
                        help='simulated time of the synthesized bag the analyser reads '
                             '(default: %(default)s s)')
    parser.add_argument('--analysis-bag', metavar='PATH',
                        help='bag the analysis section reads instead of a synthesized one '
                             '(e.g. the Fig. 9 bag of make demo) (default: synthesize one)')
    parser.add_argument('--play-seconds', type=float, default=10.0,
                        help='bag time of the synthesized 5 kHz bag the play section plays '
                             '(default: %(default)s s)')
    parser.add_argument('--recorder-lockstep-seconds', type=float, default=10.0,
                        help='simulated time of the recorded lockstep run of the recorder '
                             'section when the lockstep section does not run (it shows the '
                             'bag of that section\'s recorded run) (default: %(default)s s)')
    parser.add_argument('--recorder-realtime-seconds', type=float, default=30.0,
                        help='length of the recorded realtime run at 1 kHz of the recorder '
                             'section when the realtime section does not run (it shows the '
                             'bag of that section\'s recorded 1 kHz run) (default: '
                             '%(default)s s)')
    parser.add_argument('--soak-seconds', type=float, default=600.0,
                        help='length of the soak run, realtime at 1 kHz with the recorder '
                             '(default: %(default)s s)')
    parser.add_argument('--fuzz-parameter-sets', type=int, default=10000,
                        help='parameter sets of the fuzz campaign, both nodes (default: '
                             '%(default)s)')
    parser.add_argument('--fuzz-messages', type=int, default=100000,
                        help='odd messages of the fuzz campaign (default: %(default)s)')
    parser.add_argument('--fault-rounds', type=int, default=20,
                        help='kill -9 rounds of the fault campaign, alternating the nodes '
                             '(default: %(default)s)')
    parser.add_argument('--map-gain-sets', type=int, default=200000,
                        help='random gain sets of the map section\'s continuous verdict '
                             '(default: %(default)s)')
    parser.add_argument('--foxglove-realtime-seconds', type=float, default=30.0,
                        help='length of each realtime 1 kHz run of the foxglove section, '
                             'without and with the bridge (default: %(default)s s)')
    parser.add_argument('--foxglove-lockstep-seconds', type=float, default=4.0,
                        help='simulated time of each lockstep run of the foxglove section '
                             '(default: %(default)s s)')
    parser.add_argument('--foxglove-rounds', type=int, default=2,
                        help='runs of each kind (without, with the bridge) of the foxglove '
                             'section, in ABBA order (default: %(default)s)')
    parser.add_argument('--json', metavar='PATH',
                        help='also write the numbers as JSON, those of the sections run: '
                             'pingpong_round_trips_per_s (pingpong); lockstep_steps_per_s, '
                             'lockstep_recorded_steps_per_s (lockstep); realtime_late_fraction, '
                             'realtime_recorded_late_fraction (by rate in Hz, "1000"), '
                             'reaction_time_us (1 kHz, no recorder) (realtime); '
                             'analysis_messages_per_s, analysis_decoded_per_s, '
                             'analysis_whole_messages_per_s, analysis_peer_messages_per_s '
                             '(analysis); play_lag_us, play_messages_per_s, '
                             'play_subscriber_lag_us (by rate, "1", "10"), play_messages '
                             '(play); '
                             'cpu_per_step_us (by run: lockstep, lockstep_recorded, '
                             'realtime_1000, realtime_1000_recorded, ..., soak) (lockstep, '
                             'realtime, recorder, soak); many_joints (by joint count, "25": '
                             'lockstep_steps_per_s, realtime_1khz_late_fraction, '
                             'tick_us, tick_us_half_dob_off, sim_step_us, '
                             'sim_step_us_friction_noise_hand); soak; fuzz; faults; '
                             'map_gain_sets_per_s (the continuous verdict, the slower DOB '
                             'case) and map (each part\'s rate per DOB case) (map); '
                             'foxglove_realtime_late_fraction, '
                             'foxglove_baseline_realtime_late_fraction, '
                             'foxglove_layout_realtime_late_fraction, '
                             'foxglove_lockstep_steps_per_s, '
                             'foxglove_baseline_lockstep_steps_per_s, foxglove_messages_per_s, '
                             'foxglove_bridge_cpu_fraction, foxglove_runs (foxglove); '
                             'failed_sections, only when a section failed (see below)')
    parser.add_argument('--sections', default=','.join(SECTIONS),
                        help='comma-separated sections to run, of ' + ', '.join(SECTIONS) +
                             ' (default: all; they run in this order whatever the order given; '
                             'pingpong first, as the yardstick of the lockstep rates)')
    return parser


def _check(args) -> str | None:
    """The first error of the options, as one line, or None."""
    if not os.path.isfile(args.params_file):
        return f'parameter file {args.params_file!r} does not exist'
    sections = _sections(args)
    unknown = sorted(set(sections) - set(SECTIONS))
    if unknown or not sections:
        return (f'--sections {args.sections!r}: unknown section(s) '
                f'{", ".join(unknown) or "none given"}; choose from {", ".join(SECTIONS)}')
    for name in ('pingpong_seconds', 'realtime_seconds', 'lockstep_seconds', 'analysis_seconds',
                 'play_seconds',
                 'many_joints_lockstep_seconds', 'many_joints_realtime_seconds',
                 'recorder_lockstep_seconds', 'recorder_realtime_seconds', 'soak_seconds',
                 'fuzz_parameter_sets', 'fuzz_messages', 'fault_rounds', 'map_gain_sets',
                 'foxglove_realtime_seconds', 'foxglove_lockstep_seconds', 'foxglove_rounds'):
        if not getattr(args, name) > 0:
            return f'--{name.replace("_", "-")} must be > 0'
    if args.analysis_bag is not None and not os.path.exists(args.analysis_bag):
        return f'--analysis-bag {args.analysis_bag!r} does not exist'
    if args.json and not os.path.isdir(os.path.dirname(os.path.abspath(args.json))):
        return f'--json {args.json!r}: its folder does not exist'
    return None


def _sections(args) -> list[str]:
    return [name.strip() for name in args.sections.split(',') if name.strip()]


class _Run:
    """What the sections of one ``sea_bench`` run share: the options, the log folder, the
    numbers for the JSON, the ping-pong rate (the lockstep lines' yardstick) and the recorded
    runs the recorder section shows."""

    def __init__(self, args, log_dir: str):
        self.args, self.log_dir = args, log_dir
        self.sections = _sections(args)
        self.numbers = {}
        self.cpu = {}           # bench JSON cpu_per_step_us: {run: {process: us}}
        self.pingpong = None    # [round trips/s], once the pingpong section measured it
        self.recorded = {}      # the recorded runs the recorder section shows: 'lockstep',
        #                         'realtime'

    def show_cpu(self, run_name: str, per_step: dict) -> None:
        self.cpu[run_name] = per_step
        print(_cpu_line(per_step), flush=True)


def _pingpong(run: _Run) -> None:
    line, result = pingpong_rate(run.log_dir, run.args.pingpong_seconds)
    print(line, flush=True)
    run.pingpong = run.numbers['pingpong_round_trips_per_s'] = float(
        result['round_trips_per_s'])


def _compute(run: _Run) -> None:
    for line in compute_times():
        print(line, flush=True)


def _many_joints(run: _Run) -> None:
    args = run.args
    lines, run.numbers['many_joints'] = many_joints()
    print('\n'.join(lines), flush=True)
    lines, loops = many_joints_loops(args.params_file, run.log_dir,
                                     args.many_joints_lockstep_seconds,
                                     args.many_joints_realtime_seconds, PER_JOINT)
    print('\n'.join(lines), flush=True)
    for n, figures in loops.items():
        run.numbers['many_joints'][n].update(figures)


def _lockstep(run: _Run) -> None:
    args, pingpong = run.args, run.pingpong
    runs = {}
    for name, record, decimation, label in (
            ('lockstep', False, 1, 'every topic every step'),
            ('lockstep_decimated', False, 10, 'monitoring every 10th step'),
            ('lockstep_recorded', True, 1, 'every step + sea_record')):
        result = runs[name] = lockstep_run(args.params_file, run.log_dir, args.lockstep_seconds,
                                           record, decimation=decimation)
        if not record and result['codes'] != {'sim': 0, 'controller': 0}:
            raise RuntimeError(f'{name}: exit codes {result["codes"]}')
        print(lockstep_line(result, label, pingpong), flush=True)
        run.show_cpu(name, result['cpu_per_step_us'])
    plain, with_recorder = runs['lockstep'], runs['lockstep_recorded']
    run.recorded['lockstep'] = with_recorder
    run.numbers['lockstep_steps_per_s'] = plain['steps_per_s']
    run.numbers['lockstep_recorded_steps_per_s'] = with_recorder['steps_per_s']
    ratios = ('' if pingpong is None else
              f'; of ping-pong {plain["steps_per_s"] / pingpong:.2f} and '
              f'{with_recorder["steps_per_s"] / pingpong:.2f}')
    print(f'lockstep: {plain["steps_per_s"]:.0f} steps/s without the '
          f'recorder, {with_recorder["steps_per_s"]:.0f} with it '
          f'({with_recorder["steps_per_s"] / plain["steps_per_s"]:.2f}){ratios}',
          flush=True)


def _realtime(run: _Run) -> None:
    args, numbers = run.args, run.numbers
    numbers['realtime_late_fraction'] = {}
    numbers['realtime_recorded_late_fraction'] = {}
    for rate in REALTIME_RATES:
        for record in (False, True):
            result = realtime_run(args.params_file, run.log_dir, rate, args.realtime_seconds,
                                  record=record)
            print(realtime_line(result), flush=True)
            run.show_cpu(f'realtime_{rate:g}{"_recorded" if record else ""}',
                         result['cpu_per_step_us'])
            key = 'realtime_recorded_late_fraction' if record else 'realtime_late_fraction'
            numbers[key][f'{rate:g}'] = result['late_fraction']
            if rate == 1000.0 and not record:
                numbers['reaction_time_us'] = result['reaction_time_us']
            if record and rate == 1000.0:
                run.recorded['realtime'] = result
            elif record:
                shutil.rmtree(result['bag'], ignore_errors=True)


def _analysis(run: _Run) -> None:
    args = run.args
    with tempfile.TemporaryDirectory(prefix='sea_bench_bag_') as bag_dir:
        lines, analysis = analysis_speed(args.params_file, bag_dir, args.analysis_seconds,
                                         args.analysis_bag)
        print('\n'.join(lines), flush=True)
        run.numbers.update(analysis)


def _play(run: _Run) -> None:
    lines, numbers = play_speed(run.args.params_file, run.log_dir, run.args.play_seconds)
    print('\n'.join(lines), flush=True)
    run.numbers.update(numbers)


def _recorder(run: _Run) -> None:
    """The recorded runs of the lockstep and realtime sections, or runs of its own when
    those did not run (or failed); the CPU per step of its own runs."""
    args, recorded = run.args, run.recorded
    if 'lockstep' not in recorded:
        own = recorded['lockstep'] = lockstep_run(
            args.params_file, run.log_dir, args.recorder_lockstep_seconds, record=True,
            tag='recorder_lockstep')
    else:
        own = None
        print('recorder, lockstep: the lockstep section\'s recorded run', flush=True)
    for line in recorder_lockstep(recorded['lockstep']):
        print(line, flush=True)
    if own is not None:
        run.show_cpu('recorder_lockstep', own['cpu_per_step_us'])
    if 'realtime' not in recorded:
        own = recorded['realtime'] = realtime_run(
            args.params_file, run.log_dir, 1000.0, args.recorder_realtime_seconds,
            record=True, tag='recorder_realtime_1000')
    else:
        own = None
        print('recorder, realtime: the realtime section\'s recorded 1 kHz run', flush=True)
    lines, _ = recorder_realtime(recorded['realtime'])
    print('\n'.join(lines), flush=True)
    if own is not None:
        run.show_cpu('recorder_realtime_1000', own['cpu_per_step_us'])


def _soak(run: _Run) -> None:
    lines, run.numbers['soak'], per_step = soak(run.args.params_file, run.log_dir,
                                                run.args.soak_seconds)
    print('\n'.join(lines), flush=True)
    run.show_cpu('soak', per_step)


def _fuzz(run: _Run) -> None:
    args = run.args
    lines, run.numbers['fuzz'] = fuzz_campaign(args.params_file, run.log_dir,
                                               args.fuzz_parameter_sets, args.fuzz_messages)
    print('\n'.join(lines), flush=True)


def _faults(run: _Run) -> None:
    lines, run.numbers['faults'] = fault_campaign(run.args.params_file, run.log_dir,
                                                  run.args.fault_rounds)
    print('\n'.join(lines), flush=True)


def _map(run: _Run) -> None:
    numbers = run.numbers
    lines, numbers['map'] = map_speed(run.args.params_file, run.args.map_gain_sets)
    numbers['map_gain_sets_per_s'] = min(
        numbers['map'][case]['continuous_verdict'] for case in ('dob_on', 'dob_off'))
    print('\n'.join(lines), flush=True)


def _foxglove(run: _Run) -> None:
    lines, numbers = foxglove_cost(run.args.params_file, run.log_dir,
                                   run.args.foxglove_realtime_seconds,
                                   run.args.foxglove_lockstep_seconds,
                                   run.args.foxglove_rounds)
    print('\n'.join(lines), flush=True)
    run.numbers.update(numbers)


#: Each section's function, in the order they run.
RUNNERS = {'pingpong': _pingpong, 'compute': _compute, 'many_joints': _many_joints,
           'lockstep': _lockstep, 'realtime': _realtime, 'analysis': _analysis, 'play': _play,
           'recorder': _recorder, 'soak': _soak, 'fuzz': _fuzz, 'faults': _faults, 'map': _map,
           'foxglove': _foxglove}


def one_line(error: BaseException) -> str:
    """``<type>: <message>`` of ``error`` on one line (its whitespace runs made one space)."""
    text = ' '.join(str(error).split())
    return f'{type(error).__name__}: {text}' if text else type(error).__name__


def run_section(name: str, function, failed: list) -> bool:
    """Run one section; on an exception print one line and append
    ``{'section': name, 'error': <one line>}`` to ``failed``. True if it ran through.

    Only ``Exception``: Ctrl-C (``KeyboardInterrupt``) still ends the whole run.
    """
    try:
        function()
    except Exception as error:     # noqa: BLE001 - any failure of a section is reported
        reason = one_line(error)
        failed.append({'section': name, 'error': reason})
        print(f'sea_bench: section {name} FAILED: {reason}', flush=True)
        return False
    return True


def main(argv=None) -> int:
    """Command line of ``sea_bench``.

    Returns
    -------
    int
        0 when every section ran through, 1 when one failed (``failed_sections``), 2 for bad
        options.
    """
    args = _parser().parse_args(argv)
    error = _check(args)
    if error is not None:
        print(f'sea_bench: error: {error}', file=sys.stderr)
        return 2
    failed = []
    started = time.monotonic()
    print(f'sea_bench on {platform.node()}: {os.cpu_count()} cores, '
          f'{platform.processor() or platform.machine()}, Python {platform.python_version()}; '
          'load average ' + ' '.join(f'{v:.2f}' for v in os.getloadavg()), flush=True)
    with tempfile.TemporaryDirectory(prefix='sea_bench_') as log_dir:
        run = _Run(args, log_dir)
        for name, function in RUNNERS.items():
            if name in run.sections:
                run_section(name, functools.partial(function, run), failed)
            if name == 'recorder':
                # The recorded runs' bags are shown (or not) by now.
                for recorded in run.recorded.values():
                    shutil.rmtree(recorded['bag'], ignore_errors=True)
    numbers = run.numbers
    if run.cpu:
        numbers['cpu_per_step_us'] = run.cpu
    if failed:
        numbers['failed_sections'] = failed
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as stream:
            json.dump(numbers, stream, indent=2)
            stream.write('\n')
    if failed:
        print(f'sea_bench: {len(failed)} section{"s" if len(failed) > 1 else ""} failed: '
              + ', '.join(item['section'] for item in failed), flush=True)
    print(f'sea_bench: {time.monotonic() - started:.0f} s in all; load average now '
          + ' '.join(f'{v:.2f}' for v in os.getloadavg()), flush=True)
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
