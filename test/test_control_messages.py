"""sea_control_node.messages: the serialized ControllerState a tick fills, and the same as a
message (what the bench writes to its bags)."""

import numpy as np
from rclpy.serialization import deserialize_message
from std_msgs.msg import Header

from sea_control_node.messages import STATE_DOUBLES, CommandMessage, StateMessage, controller_state
from sea_core.controller import DobImpedanceController
from sea_core.controller_bank import ControllerBank
from sea_core.params import ControllerConfig
from sea_msgs.msg import ControllerState, MotorCurrentCommand

KEY = 12_345_000_000_007


def _fields(msg):
    return {field: list(getattr(msg, field)) for field in
            STATE_DOUBLES + ('name', 'saturated', 'dob_enabled')}


def test_one_joint_state_filled_in_place_equals_the_message():
    config = ControllerConfig(current_limit=0.5)
    out = DobImpedanceController(config).step(0.0, 1.0, 0.3, tau_ff=0.5)   # saturated
    inputs = (0.3, 0.1, 0.0, 0.2, 1.0)
    layout = StateMessage(['sea_joint'], config.period)
    layout.set_gains([config.Kpi], [config.Kdi])
    filled = deserialize_message(layout.fill(KEY, inputs, out, out.current, out.saturated,
                                             out.dob_enabled), ControllerState)
    header = Header()
    header.stamp.sec, header.stamp.nanosec = divmod(KEY, 1_000_000_000)
    built = controller_state(header, ['sea_joint'], config.period, inputs, out, config.Kpi,
                             config.Kdi)
    assert _fields(filled) == _fields(built)
    assert (filled.header.stamp, filled.time_step) == (built.header.stamp, built.time_step)
    assert list(built.saturated) == [True] and list(built.current_command) == [0.5]
    assert list(built.reference_velocity) == [0.1] and list(built.kpi) == [config.Kpi]


def test_several_joints_and_the_command():
    configs = [ControllerConfig(), ControllerConfig(dob_enabled=False)]
    bank = ControllerBank(configs)
    out = bank.step(np.zeros(2), np.ones(2), np.array([0.01, -0.02]))
    inputs = (np.array([0.01, -0.02]), np.zeros(2), np.zeros(2), np.zeros(2), np.ones(2))
    layout = StateMessage(['a', 'b'], configs[0].period)
    layout.set_gains([c.Kpi for c in configs], [c.Kdi for c in configs])
    filled = deserialize_message(layout.fill(KEY, inputs, out, out.current, out.saturated,
                                             out.dob_enabled), ControllerState)
    built = controller_state(Header(), ['a', 'b'], configs[0].period, inputs, out,
                             [c.Kpi for c in configs], [c.Kdi for c in configs])
    assert _fields(filled) == _fields(built)
    assert list(built.dob_enabled) == [True, False]
    command = deserialize_message(CommandMessage(['a', 'b']).fill(KEY, out.current),
                                  MotorCurrentCommand)
    assert list(command.current) == out.current.tolist() and list(command.name) == ['a', 'b']
