"""The recorder section: sea_record's lost messages beside a lockstep and a realtime run."""

from __future__ import annotations

import re

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray

from sea_ros_common import interfaces as io

from .analysis import SIM_TOPICS, STEP_TOPICS

__all__ = ['recorder_lockstep', 'recorder_realtime']


_COUNT_LINE = re.compile(r'\]:\s+(/\S+) \[(\S+)\]: (\d+) received, (\d+) written'
                         r'(?:, (\d+) not written)?(?:, (\d+) lost in transport)?\s*$')
_BAG_LINE = re.compile(r'bag (\S+): (\d+) messages? on (\d+) topics?, (\d+) bytes')


def _recorder_report(output: str) -> tuple[dict, str]:
    """``({topic: (received, written, not written, lost in transport)}, bag line)`` from the
    recorder's final log lines (sea_bag.recorder.SeaRecorder.stop)."""
    counts, bag_line = {}, ''
    for line in output.splitlines():
        match = _COUNT_LINE.search(line)
        if match:
            topic, _, received, written, failed, lost = match.groups()
            counts[topic] = (int(received), int(written), int(failed or 0), int(lost or 0))
        match = _BAG_LINE.search(line)
        if match:
            bag_line = f'{match.group(2)} messages, {int(match.group(4)) / 1e6:.1f} MB'
    return counts, bag_line


def _read_stamps(folder: str, topics) -> tuple[dict, list]:
    """``({topic: [stamp ns or None, ...]}, [(stamp ns, DiagnosticArray), ...])`` of a bag,
    in file order: the leading stamps read in bulk by the bag library
    (``sea_bagfile.reader.read_file``, ``sea_bagfile.stamps``)."""
    from rclpy.serialization import deserialize_message

    from sea_bagfile.reader import locate_bag, read_file
    from sea_bagfile.stamps import stamp_ns, stamps_ns
    stamps = {topic: [] for topic in topics}
    diagnostics = []
    for path in locate_bag(folder).files:
        contents = read_file(path, [*topics, io.DIAGNOSTICS])
        for payloads in contents.payloads.values():
            topic = payloads.channel.topic
            if topic in stamps:
                found = stamps_ns(payloads.buffer, payloads.starts, payloads.lengths).tolist()
                stamps[topic] += [s if s >= 0 else None for s in found]
            else:
                diagnostics += [(stamp_ns(data), deserialize_message(data, DiagnosticArray))
                                for data in payloads]
    return stamps, diagnostics


def _recorder_columns(counts: dict, topic: str) -> str:
    if topic not in counts:
        return 'not in the report'
    received, written, failed, lost = counts[topic]
    return f'{received:8d} {written:8d} {failed:5d} {lost:5d}'


_RECORDER_HEADER = 'recorder: received  written  not-w  lost-in-transport'


def recorder_lockstep(run: dict) -> list[str]:
    """Lost messages of sea_record beside a lockstep run: ``run`` from
    ``lockstep_run(..., record=True)``, its bag read back."""
    rate, steps, wall, codes = run['rate'], run['steps'], run['wall'], run['codes']
    period = 1.0 / rate
    counts, bag_line = _recorder_report(run['recorder_output'])
    stamps, _ = _read_stamps(run['bag'], STEP_TOPICS)
    expected = {round(k * period * 1e9) for k in range(steps)}
    lines = [f'recorder, lockstep {rate:g} Hz, {steps * period:g} s ({steps} steps) with '
             f'sea_record beside the nodes: {wall:.1f} s wall, {steps / wall:.0f} steps/s; '
             f'exit codes {codes}; bag {bag_line or "?"}',
             '  expected per topic: one message with each step\'s stamp, steps 0..'
             f'{steps - 1}; lost = steps - distinct step stamps in the bag (read with '
             'sea_bagfile.reader)',
             f'  {"topic":34s} {"in bag":>7s} {"steps":>7s} {"lost":>5s} {"repeats":>7s} '
             f'{"other":>5s}   {_RECORDER_HEADER}']
    total = 0
    for topic in STEP_TOPICS:
        found = stamps[topic]
        on_steps = [s for s in found if s in expected]
        distinct = len(set(on_steps))
        lost = steps - distinct
        total += lost
        lines.append(f'  {topic:34s} {len(found):7d} {distinct:7d} {lost:5d} '
                     f'{len(on_steps) - distinct:7d} {len(found) - len(on_steps):5d}   '
                     f'{_recorder_columns(counts, topic)}')
    lines.append(f'  lost in all: {total} (repeats: step 0 re-sent until the controller '
                 'answered, and its answers; other: the controller\'s zero-current commands '
                 'after the run, stamped with its own clock)')
    return lines


def recorder_realtime(run: dict) -> tuple[list[str], bool]:
    """Lost messages of sea_record beside a realtime run: ``run`` from
    ``realtime_run(..., record=True)``, its bag read back.

    Returns the lines and whether the bag is complete: on each of the simulator's topics
    every step it published between its first and its last ``/diagnostics`` in the bag
    (what came before the recorder subscribed is startup, not a loss), and a
    ``controller_state`` message for each of the controller's ticks.
    """
    rate_hz, steps, codes = run['rate'], run['steps'], run['codes']
    sim_final, ticks = run['sim_final'], run['ticks']
    counts, bag_line = _recorder_report(run['recorder_output'])
    topics = SIM_TOPICS + (f'/{io.CONTROLLER_STATE}', f'/{io.MOTOR_CURRENT_COMMAND}')
    stamps, diagnostics = _read_stamps(run['bag'], topics)

    def published(reported: int) -> int:
        """joint_states published by the time the simulator reported ``reported`` steps:
        step 0, then one after each step but the last (sea_plant_sim_node._advance)."""
        return reported + 1 if reported < steps else steps

    reports = sorted((stamp, int(v.value)) for stamp, msg in diagnostics for status in msg.status
                     if 'sea_plant_sim_node' in status.name
                     for v in status.values if v.key == 'steps' and int(v.value) >= 1)
    lines = [f'recorder, realtime {rate_hz:g} Hz, {run["duration"]:g} s with sea_record beside '
             f'the nodes: the simulator took {steps} steps, one message a step on each of its '
             f'topics (its final /diagnostics: {sim_final.get("steps")} steps, '
             f'{sim_final.get("late_commands")} late commands); '
             f'exit codes {codes}; bag {bag_line or "?"}']
    if len(reports) < 2:
        lines.append(f'  only {len(reports)} simulator /diagnostics in the bag: no window to '
                     'compare over')
        return lines, False
    (t_first, x_first), (t_last, x_last) = reports[0], reports[-1]
    window = published(x_last) - published(x_first)
    lines += [
        '  simulator topics: the distinct stamps in the bag between the first and the last of '
        'the simulator\'s /diagnostics in the bag, against the steps it published between '
        f'them by its own counts (steps {x_first}..{x_last}, {len(reports)} reports: '
        f'{window} messages per topic); the first step waits for the recorder\'s readers '
        '(wait_for_recorders), and the steps before the first report are shown apart '
        '(startup), not as lost',
        f'  {"topic":34s} {"compared":>8s} {"in bag":>7s} {"lost":>5s} {"startup":>15s}   '
        f'{_RECORDER_HEADER}']
    total = 0
    for topic in SIM_TOPICS:
        values = np.unique(np.asarray([s for s in stamps[topic] if s is not None],
                                      dtype=np.int64))
        before = int(np.searchsorted(values, t_first, side='right'))
        inside = int(np.searchsorted(values, t_last, side='right')) - before
        lost = window - inside
        total += lost
        lines.append(f'  {topic:34s} {window:8d} {inside:7d} {lost:5d} '
                     f'{f"{before} of {published(x_first)}":>15s}   '
                     f'{_recorder_columns(counts, topic)}')
    lines.append(f'  lost in all (simulator topics): {total}')
    # The controller's: one controller_state and one command per tick; the recorder reads them
    # before the simulator starts, so every tick counts.
    expected = ticks[-1]
    states = set(stamps[f'/{io.CONTROLLER_STATE}'])
    samples = states | set(stamps['/joint_states'])
    commands = stamps[f'/{io.MOTOR_CURRENT_COMMAND}']
    answers = len({s for s in commands if s in samples})
    lines += [f'  controller topics: against its tick count ({expected} ticks at its last '
              f'/diagnostics after the run{"" if ticks[0] == ticks[-1] else ", still moving"}'
              '); commands counted are the answers to a sample (stamped with a sample\'s '
              'stamp), not its zero-current commands after the run',
              f'  {"/" + io.CONTROLLER_STATE:34s} {expected:8d} {len(states):7d} '
              f'{expected - len(states):5d} {"":15s}   '
              f'{_recorder_columns(counts, "/" + io.CONTROLLER_STATE)}',
              f'  {"/" + io.MOTOR_CURRENT_COMMAND:34s} {expected:8d} {answers:7d} '
              f'{expected - answers:5d} {"":15s}   '
              f'{_recorder_columns(counts, "/" + io.MOTOR_CURRENT_COMMAND)}']
    # Complete: no step lost on the simulator's topics, a controller_state for every tick
    # (counted as messages: ticks on the same sample share its stamp).
    return lines, total <= 0 and len(stamps[f'/{io.CONTROLLER_STATE}']) >= expected
