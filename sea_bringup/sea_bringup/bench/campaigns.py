"""The fuzz and faults sections: no input stops the loop (the long fuzz and fault campaigns)."""

from __future__ import annotations

from sea_core.params import controller_from_mapping, load_parameter_file

from ..processes import NodeProcess
from .defaults import COMMAND_WATCHDOG

__all__ = ['fuzz_campaign', 'fault_campaign']


def fuzz_campaign(params_file: str, log_dir: str, parameter_sets: int,
                  messages: int) -> tuple[list[str], dict]:
    """The fuzz campaigns of test_fuzz.py at length (sea_bringup.fuzz), against both nodes.

    Returns the printed lines and the numbers (bench JSON key ``fuzz``).
    """
    import random

    from .. import fuzz
    from ..client import Parameters, client_node

    args = ['--params-file', params_file]
    lines, numbers = [], {'parameter_sets': 0, 'parameter_violations': 0, 'messages': 0,
                          'bad_commands': 0, 'node_deaths': 0}
    for node, share in (('sea_control_node', 0.9), ('sea_plant_sim_node', 0.1)):
        with client_node() as client, NodeProcess(node, node, args, log_dir,
                                                  tag=f'fuzz_{node}') as process:
            stats = fuzz.parameter_fuzz(Parameters(client, f'/{node}'), process.is_running,
                                        random.Random(1),
                                        sets_at_least=int(share * parameter_sets))
            died = not process.is_running()
        violations = stats['violations']
        numbers['parameter_sets'] += stats['sets']
        numbers['parameter_violations'] += len(violations)
        numbers['node_deaths'] += died
        lines.append(f'fuzz: {node:18s} {stats["sets"]:6d} parameter sets '
                     f'({stats["accepted"]} accepted) in {stats["seconds"]:.0f} s: '
                     f'{len(violations)} violations, {"died" if died else "alive"}')
        lines += [f'  violation: {v}' for v in violations[:5]]
    # Each odd pair costs 2 messages, a valid pair after every tenth 0.2 more, plus the
    # references (a fifth of the pairs): 2.4 messages a pair toward the controller; a tenth
    # of the total goes to the simulator as odd commands.
    pairs = int(0.9 * messages / 2.4) + 1
    with client_node() as client, NodeProcess('sea_control_node', 'sea_control_node', args,
                                              log_dir, tag='fuzz_messages') as process:
        stats = fuzz.controller_message_campaign(
            client, process.is_running, random.Random(3), pairs,
            pairs // 5, current_limit=controller_from_mapping(
                load_parameter_file(params_file, 'sea_control_node')).current_limit)
    bad = stats['nonfinite_commands'] + stats['commands_over_limit']
    numbers['messages'] += stats['messages']
    numbers['bad_commands'] += bad
    numbers['node_deaths'] += not stats['alive']
    lines.append(f'fuzz: sea_control_node   {stats["messages"]:6d} odd measurements and '
                 f'references: {stats["commands"]} commands, {bad} not finite or over the '
                 f'limit, {"alive" if stats["alive"] else "died"}, '
                 f'{"still answering" if stats["answered_after"] else "NOT answering"}')
    limit = 30.0
    with client_node() as client, NodeProcess(
            'sea_plant_sim_node', 'sea_plant_sim_node',
            args + ['-p', 'time_mode:=realtime', '-p', 'rate_hz:=1000.0',
                    '-p', f'nonideal.amplifier_current_limit:={limit}'],
            log_dir, tag='fuzz_commands') as process:
        stats = fuzz.simulator_command_campaign(
            client, process.is_running, random.Random(4),
            max(messages - numbers['messages'], 1000), limit, COMMAND_WATCHDOG)
    bad = stats['nonfinite_applied'] + stats['applied_over_limit']
    numbers['messages'] += stats['messages']
    numbers['bad_commands'] += bad
    numbers['node_deaths'] += not stats['alive']
    numbers['watchdog_zero_after_s'] = stats['zero_after_s']
    zero = ('never' if stats['zero_after_s'] is None
            else f'{1e3 * stats["zero_after_s"]:.0f} ms after the last')
    lines.append(f'fuzz: sea_plant_sim_node {stats["messages"]:6d} odd commands: '
                 f'{stats["steps"]} steps, {bad} applied currents not finite or over the '
                 f'limit, {"alive" if stats["alive"] else "died"}; zero current {zero} '
                 f'(command_watchdog {1e3 * COMMAND_WATCHDOG:.0f} ms)')
    return lines, numbers


def fault_campaign(params_file: str, log_dir: str, rounds: int) -> tuple[list[str], dict]:
    """kill -9 of either node at random moments in realtime at 1 kHz, then its restart
    (sea_bringup.fuzz.fault_campaign). Returns the lines and the numbers (JSON ``faults``:
    ``random`` and ``settled``, each per node)."""
    import random

    from .. import fuzz
    from ..client import client_node

    sensor_timeout, watchdog = 0.1, COMMAND_WATCHDOG
    args = ['--params-file', params_file]
    count = {'controller': 0, 'simulator': 0}

    def start(name, package, extra):
        def started():
            count[name] += 1
            return NodeProcess(package, package, args + extra, log_dir,
                               tag=f'faults_{name}_{count[name]}').start()
        return started
    lines, results = [], {}
    # At random moments (0-0.5 s after the loop runs again), then with 3 s more after each
    # restart: a simulator killed soon after the controller's restart can block the
    # controller in a synchronous Fast DDS publish (sea_bringup.fuzz.fault_campaign).
    for case, settle in (('random', 0.0), ('settled', 3.0)):
        with client_node() as client:
            result = fuzz.fault_campaign(
                client,
                start('controller', 'sea_control_node', [
                    '-p', 'control_rate_hz:=1000.0', '-p', f'sensor_timeout:={sensor_timeout}']),
                start('simulator', 'sea_plant_sim_node', [
                    '-p', 'time_mode:=realtime', '-p', 'rate_hz:=1000.0',
                    '-p', 'environment.torque_profile:=step',
                    '-p', 'environment.torque_amplitude:=1.0',
                    '-p', f'command_watchdog:={watchdog}']),
                random.Random(5), rounds, watchdog, sensor_timeout, settle=settle)
        for name, limit, what in (('controller', watchdog, 'applied current zero (ground truth)'),
                                  ('simulator', sensor_timeout, 'zero current commanded')):
            stats = result[name]
            delays = [d for d in stats['zero_delays_s'] if d is not None]
            stats['zero_within_limit'] = sum(d <= limit for d in delays)
            stats['zero_delay_max_s'] = max(delays) if delays else None
            worst = f'{1e3 * max(delays):.0f} ms' if delays else '-'
            lines.append(f'faults ({case}): kill -9 of the {name:10s} x {stats["kills"]:2d}: '
                         f'{what} after {len(delays)} (within {1e3 * limit:.0f} ms: '
                         f'{stats["zero_within_limit"]}, worst {worst}); control resumed '
                         f'after {stats["resumed"]} restarts')
        results[case] = result
    return lines, results
