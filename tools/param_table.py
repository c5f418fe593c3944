#!/usr/bin/env python3
"""Print the README's parameter tables (Markdown) from the parameter tables in the code.

Usage: tools/param_table.py   (in the workspace environment: it imports the node modules).
test_readme.py checks that the README holds exactly this output, so it cannot drift.
"""

import sys

from sea_control_node.node import NODE_TABLE as CONTROL_NODE_TABLE
from sea_core.actuator import ACTUATOR_TABLE, ENVIRONMENT_TABLE
from sea_core.params import CONTROLLER_TABLE, PLANT_TABLE
from sea_plant_sim_node.node import NODE_TABLE as SIM_NODE_TABLE


def _default(spec) -> str:
    if spec.type is list:                    # JointNamesSpec: a string array
        return f'`[{", ".join(spec.default)}]`'
    if spec.type is bool:
        return str(spec.default).lower()
    if spec.type is str:
        return f'`{spec.default}`'
    return f'{spec.default:g}'


def _range(spec) -> str:
    if spec.type is bool:
        return 'true / false'
    text = spec.range_text()
    return text[:-len(spec.unit)].rstrip() if text.endswith(' ' + spec.unit) else text


def markdown(table, prefix='', read_only=None) -> str:
    """One Markdown table; ``read_only`` overrides the rows' flag (e.g. dynamic nominal)."""
    lines = ['| name | type | default | unit | range | runtime | description |',
             '| --- | --- | --- | --- | --- | --- | --- |']
    for spec in table:
        fixed = spec.read_only if read_only is None else read_only
        kind = 'string[]' if spec.type is list else spec.type.__name__
        lines.append(f'| `{prefix}{spec.name}` | {kind} | {_default(spec)} | '
                     f'{spec.unit} | {_range(spec)} | {"read-only" if fixed else "dynamic"} | '
                     f'{spec.description} |')
    return '\n'.join(lines)


def main() -> int:
    sections = [
        ('sea_control_node: the control law (Fig. 4)', CONTROLLER_TABLE, '', None),
        ('sea_control_node: the nominal plant that Pn^-1 (eq. 9) and FF use, refinable at '
         'runtime', PLANT_TABLE, 'nominal.', False),
        ('sea_control_node: plumbing', CONTROL_NODE_TABLE, '', None),
        ('sea_plant_sim_node: the simulated actuator, eqs. (1)-(2)', PLANT_TABLE, 'plant.', None),
        ('sea_plant_sim_node: non-idealities (all off by default: the ideal plant)',
         ACTUATOR_TABLE, 'nonideal.', None),
        ('sea_plant_sim_node: the environment at the output', ENVIRONMENT_TABLE,
         'environment.', None),
        ('sea_plant_sim_node: plumbing', SIM_NODE_TABLE, '', None),
    ]
    print('\n\n'.join(f'{title}:\n\n{markdown(table, prefix, fixed)}'
                      for title, table, prefix, fixed in sections))
    return 0


if __name__ == '__main__':
    sys.exit(main())
