"""The defaults the bench falls back on where a params file leaves a value out.

One place: every section that needs a node's default reads it here (from the simulator's
parameter tables: sea_core's, and the node's realtime rows).
"""

from __future__ import annotations

from sea_plant_sim_node.node import NODE_TABLE as SIM_NODE_TABLE

__all__ = ['sim_default', 'COMMAND_WATCHDOG']


def sim_default(name: str):
    """The default of the simulator's parameter ``name`` (its ``NODE_TABLE`` row).

    Raises
    ------
    KeyError
        When the table has no parameter ``name``.
    """
    for spec in SIM_NODE_TABLE:
        if spec.name == name:
            return spec.default
    raise KeyError(f'sea_plant_sim_node has no parameter {name!r} in its NODE_TABLE')


#: [s] The simulator's amplifier watchdog, its default.
COMMAND_WATCHDOG = sim_default('command_watchdog')
