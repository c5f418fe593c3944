#!/usr/bin/env python3
"""Print the README's parameter tables (Markdown) from sea_core's parameter table.

Usage: tools/param_table.py   (with sea_core importable). test_readme.py checks that the
README holds exactly this output, so the README cannot drift from the code.
"""

import sys

from sea_core.params import CONTROLLER_TABLE, PLANT_TABLE


def markdown(table, prefix=''):
    lines = ['| name | type | default | unit | range | runtime | description |',
             '| --- | --- | --- | --- | --- | --- | --- |']
    for spec in table:
        kind = spec.type.__name__
        default = str(spec.default).lower() if spec.type is bool else f'{spec.default:g}'
        rng = 'true / false' if spec.type is bool else spec.range_text().replace(
            f' {spec.unit}', '')
        runtime = 'read-only' if spec.read_only else 'dynamic'
        lines.append(f'| `{prefix}{spec.name}` | {kind} | {default} | {spec.unit} | {rng} | '
                     f'{runtime} | {spec.description} |')
    return '\n'.join(lines)


def main():
    print('sea_control_node (controller, Fig. 4):\n')
    print(markdown(CONTROLLER_TABLE))
    print('\nPlant, as `nominal.<name>` in sea_control_node (the model Pn^-1 inverts, eq. 9) '
          'and as `plant.<name>` in sea_plant_sim_node (the simulated actuator, eqs. 1-2):\n')
    print(markdown(PLANT_TABLE, '<group>.'))
    return 0


if __name__ == '__main__':
    sys.exit(main())
