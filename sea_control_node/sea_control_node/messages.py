"""The controller's messages, filled from a tick's numbers: ControllerState and the command.

Apart from the node so that the node and the bench (which writes bags of controller ticks
without DDS) fill them one way. The node keeps each message serialized
(:class:`sea_ros_common.cdr.FixedLayout`): a tick writes the numbers and the stamp into its
bytes, which it publishes as they are.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from std_msgs.msg import Header

from sea_msgs.msg import ControllerState, MotorCurrentCommand
from sea_ros_common.cdr import FixedLayout

__all__ = ['STATE_INPUTS', 'STATE_OUTPUTS', 'STATE_DOUBLES', 'StateMessage', 'CommandMessage',
           'controller_state']

#: ControllerState's float64[] fields of the tick's inputs, in the order of a tick's
#: ``inputs`` (sea_core.supervisor.CommandSink.state), and those named as the tick's output
#: fields (ControllerOutput, BankOutput).
STATE_INPUTS = ('reference_position', 'reference_velocity', 'position', 'velocity',
                'spring_torque')
STATE_OUTPUTS = ('position_error', 'impedance_torque', 'disturbance_estimate',
                 'torque_command', 'current_unlimited')
#: All ControllerState's float64[] fields, in the order of its FixedLayout's views.
STATE_DOUBLES = STATE_INPUTS + STATE_OUTPUTS + ('current_command', 'kpi', 'kdi')


class StateMessage:
    """ControllerState of N joints, laid out once with their names, filled each tick.

    Parameters
    ----------
    joints : sequence of str
        The joints, in the order of the arrays.
    time_step : float > 0
        The control period [s].
    """

    def __init__(self, joints: Sequence[str], time_step: float):
        n = len(joints)
        self.layout = FixedLayout(
            ControllerState(name=list(joints), time_step=time_step,
                            **{field: [0.0] * n for field in STATE_DOUBLES},
                            saturated=[False] * n, dob_enabled=[False] * n),
            STATE_DOUBLES, bools=('saturated', 'dob_enabled'))
        views = self.layout.views
        self._inputs, self._outputs = views[:5], views[5:10]
        self._current, self._kpi, self._kdi = views[10:]
        self._saturated, self._dob = self.layout.bool_views

    def set_gains(self, kpi, kdi) -> None:
        """The active gains Kpi [N*m/rad] and Kdi [N*m*s/rad] of each joint."""
        self._kpi[...] = kpi
        self._kdi[...] = kdi

    def fill(self, key: int, inputs: tuple, out, current, saturated, dob_enabled) -> bytes:
        """The serialized state of one tick stamped ``key`` [ns].

        Parameters
        ----------
        key : int
            Stamp [ns] (the sample's).
        inputs : tuple
            Reference position [rad] and velocity [rad/s], position [rad], velocity [rad/s],
            spring torque [N*m].
        out : BankOutput or ControllerOutput
            The tick's output (its fields of :data:`STATE_OUTPUTS`).
        current, saturated, dob_enabled
            The current sent [A] and the flags.

        Arrays of N, or one joint's floats and bools.
        """
        for view, value in zip(self._inputs, inputs):
            view[...] = value
        for view, field in zip(self._outputs, STATE_OUTPUTS):
            view[...] = getattr(out, field)
        self._current[...] = current
        self._saturated[...] = saturated
        self._dob[...] = dob_enabled
        return self.layout.payload(key)


class CommandMessage:
    """MotorCurrentCommand of N joints, laid out once with their names."""

    def __init__(self, joints: Sequence[str]):
        self.layout = FixedLayout(
            MotorCurrentCommand(name=list(joints), current=[0.0] * len(joints)), ('current',))
        self._current, = self.layout.views

    def fill(self, key: int, current) -> bytes:
        """The serialized command ``current`` [A] stamped ``key`` [ns]."""
        self._current[...] = current
        return self.layout.payload(key)


def controller_state(header: Header, joints: Sequence[str], time_step: float, inputs: tuple,
                     out, kpi, kdi, current=None, saturated=None) -> ControllerState:
    """A ControllerState message of one tick (what the node publishes, as a message).

    Parameters
    ----------
    header : std_msgs.msg.Header
        Its stamp (and frame).
    joints : sequence of str
        The joints' names.
    time_step : float > 0
        The control period [s].
    inputs, out
        As :meth:`StateMessage.fill`.
    kpi, kdi : float or sequence of float
        The active gains.
    current, saturated : optional
        The current sent [A] and the saturated flag (default: ``out.current``,
        ``out.saturated``).

    Returns
    -------
    ControllerState
    """
    def listed(value):
        return [value] if np.ndim(value) == 0 else list(value)
    values = dict(zip(STATE_INPUTS, inputs))
    values.update({field: getattr(out, field) for field in STATE_OUTPUTS})
    values.update(current_command=out.current if current is None else current,
                  kpi=kpi, kdi=kdi)
    msg = ControllerState(header=header, name=list(joints), time_step=time_step,
                          **{field: [float(v) for v in listed(values[field])]
                             for field in STATE_DOUBLES})
    msg.saturated = [bool(v) for v in listed(out.saturated if saturated is None else saturated)]
    msg.dob_enabled = [bool(v) for v in listed(out.dob_enabled)]
    return msg
