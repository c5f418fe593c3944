#!/usr/bin/env python3
"""Write the Foxglove layout for tuning the SEA stack, a tab of panels per joint of a params file.

Usage: tools/foxglove_layout.py [PARAMS_FILE] [-o OUT.json]
  (default config/valkyrie_hip.yaml, one joint, to stdout). The shipped layout is
  tools/foxglove_layout.py config/valkyrie_hip.yaml -o config/foxglove/sea_tuning.json;
  test_foxglove_layout.py checks it equals this output and that every message path it plots
  exists in the messages. For a leg: tools/foxglove_layout.py config/valkyrie_leg.yaml -o leg.json.

The file is in the app's own layout format (what its Layouts menu exports and "Import from
file..." reads: ``configById``, ``globalVariables``, ``userNodes``, ``playbackConfig`` and the
``layout`` split tree of panel ids), as Lichtblick's and Foxglove Studio's defaultLayout.ts
write it. (``foxglove.layouts`` of the SDK builds another JSON, the layout its notebook widget
and the embedded app take, not the one the app imports.)

Each joint's tab: reference against measured position; spring torque, impedance torque and
the DOB estimate; the current command before and after the limit and the limit itself (from
/parameter_events); saturation and the DOB switch as state transitions. Beside the tabs: the
Parameters panel (the gains and ``dob_enabled``, set live through sea_foxglove) and the
diagnostics. Joint k is element k of the message arrays: the order of the params file's
``joints``, which both nodes serve in.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), '..'))
DEFAULT_PARAMS = os.path.join(ROOT, 'config', 'valkyrie_hip.yaml')
SHIPPED = os.path.join(ROOT, 'config', 'foxglove', 'sea_tuning.json')

STATE = '/controller_state'
#: The controller's parameter events (the simulator's go to the same topic).
EVENTS = '/parameter_events{node=="/sea_control_node"}'


def joints_of(params_file: str) -> list[str]:
    """The controller's joints in a params file (its ``joints``; one ``sea_joint`` without)."""
    from sea_core.params import joints_spec, load_parameter_file
    values = load_parameter_file(params_file, 'sea_control_node')
    return list(values.get('joints') or joints_spec().default)


def _series(value: str, label: str) -> dict:
    return {'value': value, 'enabled': True, 'timestampMethod': 'receiveTime', 'label': label}


def _plot(title: str, series: list[dict], y_label: str) -> dict:
    return {'foxglovePanelTitle': title, 'paths': series, 'showXAxisLabels': True,
            'showYAxisLabels': True, 'showLegend': True, 'legendDisplay': 'floating',
            'showPlotValuesInLegend': True, 'isSynced': True, 'xAxisVal': 'timestamp',
            'yAxisLabel': y_label, 'followingViewWidth': 5, 'sidebarDimension': 240}


def _parameter(name: str) -> str:
    """The value of parameter ``name`` in a /parameter_events message, declared or changed."""
    return f'{{name=="{name}"}}.value.double_value'


def joint_panels(joint: str, index: int, prefix: str) -> dict[str, dict]:
    """The panels of one joint (element ``index`` of the arrays; parameters ``prefix<name>``),
    by panel id, in the order they stack."""
    k = f'[{index}]'
    tag = joint.replace('.', '_')
    limit = f'{prefix}current_limit'
    return {
        f'Plot!position_{tag}': _plot(f'{joint}: position', [
            _series(f'{STATE}.reference_position{k}', 'theta_ref, reference [rad]'),
            _series(f'{STATE}.position{k}', 'theta_L, measured [rad]'),
        ], 'rad'),
        f'Plot!torque_{tag}': _plot(f'{joint}: torques', [
            _series(f'{STATE}.spring_torque{k}', 'tau_k, spring (measured) [N*m]'),
            _series(f'{STATE}.impedance_torque{k}', 'impedance torque, eq. (11) [N*m]'),
            _series(f'{STATE}.disturbance_estimate{k}', 'd_hat, DOB estimate [N*m]'),
        ], 'N*m'),
        f'Plot!current_{tag}': _plot(f'{joint}: motor current', [
            _series(f'{STATE}.current_command{k}', 'i_m, after the limit [A]'),
            _series(f'{STATE}.current_unlimited{k}', 'before the limit [A]'),
            _series(f'{EVENTS}.new_parameters[:]{_parameter(limit)}',
                    f'{limit} (declared) [A]'),
            _series(f'{EVENTS}.changed_parameters[:]{_parameter(limit)}',
                    f'{limit} (set) [A]'),
        ], 'A'),
        f'StateTransitions!switches_{tag}': {
            'foxglovePanelTitle': f'{joint}: saturation and DOB switch', 'isSynced': True,
            'paths': [{'value': f'{STATE}.saturated{k}', 'timestampMethod': 'receiveTime',
                       'label': 'current limit clipped'},
                      {'value': f'{STATE}.dob_enabled{k}', 'timestampMethod': 'receiveTime',
                       'label': 'DOB in the loop'}]},
    }


def _column(ids: list, sizes: list[float] | None = None, direction: str = 'column'):
    """The app's split tree of ``ids`` one after the other (equal shares unless ``sizes``)."""
    sizes = sizes or [1.0] * len(ids)
    if len(ids) == 1:
        return ids[0]
    return {'first': ids[0], 'second': _column(ids[1:], sizes[1:], direction),
            'direction': direction,
            'splitPercentage': round(100.0 * sizes[0] / sum(sizes), 3)}


def layout(joints: list[str]) -> dict:
    """The layout (the app's layout file format) for a controller serving ``joints``."""
    joints = list(joints)
    prefixes = [''] if len(joints) == 1 else [f'{joint}.' for joint in joints]
    config: dict[str, dict] = {}
    tabs = []
    for index, (joint, prefix) in enumerate(zip(joints, prefixes)):
        panels = joint_panels(joint, index, prefix)
        config.update(panels)
        tabs.append({'title': joint, 'layout': _column(list(panels), [3, 3, 3, 1])})
    config['Tab!joints'] = {'activeTabIdx': 0, 'tabs': tabs}
    config['Parameters!gains'] = {'title': 'Gains and DOB switch (live: sea_foxglove)'}
    config['DiagnosticSummary!nodes'] = {'minLevel': 0, 'pinnedIds': [],
                                         'hardwareIdFilter': '', 'topicToRender': '/diagnostics',
                                         'sortByLevel': True}
    side = _column(['Parameters!gains', 'DiagnosticSummary!nodes'], [3, 2])
    return {'configById': config, 'globalVariables': {}, 'userNodes': {},
            'playbackConfig': {'speed': 1}, 'layout': _column(['Tab!joints', side], [7, 3], 'row')}


def render(joints: list[str]) -> str:
    """The layout as the file holds it (indented JSON, keys in insertion order, a newline)."""
    return json.dumps(layout(joints), indent=2, ensure_ascii=False) + '\n'


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('params_file', nargs='?', default=DEFAULT_PARAMS,
                        help='ROS 2 params file whose sea_control_node joints get a tab each '
                             '(default: config/valkyrie_hip.yaml)')
    parser.add_argument('-o', '--output', help='write here instead of stdout')
    args = parser.parse_args(argv)
    try:
        text = render(joints_of(args.params_file))
    except (OSError, ValueError) as error:
        print(f'foxglove_layout: error: {error}', file=sys.stderr)
        return 2
    if args.output:
        with open(args.output, 'w', encoding='utf-8') as stream:
            stream.write(text)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
