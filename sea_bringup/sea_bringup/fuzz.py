"""Fuzz and fault campaigns against the node processes, through the interfaces users have.

Parameters through the parameter services (:func:`parameter_fuzz`), odd messages at the
topics (:func:`odd_measurements`, :func:`odd_references`, :func:`odd_commands`), and kill -9
of either node (:func:`fault_campaign`). The tests run them with a few hundred cases in
bounded time; ``sea_bench`` runs the long campaigns (tens of thousands) and the fault campaign.
"""

from __future__ import annotations

import math
import random
import time

from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from sensor_msgs.msg import JointState

from sea_msgs.msg import ImpedanceReference, JointTorque, MotorCurrentCommand

__all__ = ['ROS2_TOPIC_PUB_QOS', 'EDGE_FLOATS', 'parameter_cases', 'parameter_fuzz',
           'odd_measurements', 'odd_references', 'odd_commands', 'values_equal', 'fresh_pair',
           'controller_message_campaign', 'simulator_command_campaign', 'fault_campaign']

#: What ``ros2 topic pub`` offers by default (ros2cli, ros2topic/verb/pub.py: the 'default'
#: preset, rmw_qos_profile_default): reliable, volatile, keep-last 10.
ROS2_TOPIC_PUB_QOS = QoSProfile(depth=10)

#: Floats at the edges of what a double can be.
EDGE_FLOATS = (0.0, -0.0, 5e-324, -5e-324, 1e-300, -1e-300, 1.0, -1.0, 1e308, -1e308,
               math.inf, -math.inf, math.nan)
_EDGE_INTS = (0, 1, -1, 2 ** 31, 2 ** 63 - 1, -2 ** 63)
_EDGE_STRINGS = ('', ' ', 'x', 'events', 'lockstep', 'realtime', 'nan', '1e-300', 'é' * 300)
_FAR_FUTURE_SEC = 2 ** 31 - 1      # the largest builtin_interfaces/Time.sec


def values_equal(a, b) -> bool:
    """Equality that treats NaN as equal to NaN (a parameter may hold none, but a bug could)."""
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(values_equal(x, y) for x, y in zip(a, b))
    return type(a) is type(b) and a == b


def _typed(name: str, value) -> Parameter:
    return Parameter(name, value=value)


def parameter_cases(name: str, descriptor) -> list[Parameter]:
    """Edge values of every parameter type for one parameter.

    Parameters
    ----------
    name : str
        The parameter.
    descriptor : rcl_interfaces.msg.ParameterDescriptor
        Its descriptor (``describe_parameters``); its range adds the bounds and the doubles
        just outside them.
    """
    cases = [_typed(name, True), _typed(name, False)]
    cases += [_typed(name, v) for v in _EDGE_INTS]
    floats = list(EDGE_FLOATS)
    for bounds in descriptor.floating_point_range:
        low, high = bounds.from_value, bounds.to_value
        floats += [low, high, math.nextafter(low, -math.inf), math.nextafter(high, math.inf),
                   0.5 * (low + high)]
    for bounds in descriptor.integer_range:
        cases += [_typed(name, v) for v in (bounds.from_value, bounds.to_value,
                                            bounds.from_value - 1, bounds.to_value + 1)]
    cases += [_typed(name, float(v)) for v in floats]
    cases += [_typed(name, s) for s in _EDGE_STRINGS]
    cases += [Parameter(name, Parameter.Type.BYTE_ARRAY, [b'\x00', b'\xff']),
              Parameter(name, Parameter.Type.BOOL_ARRAY, [True, False]),
              Parameter(name, Parameter.Type.INTEGER_ARRAY, [1, -2 ** 63]),
              Parameter(name, Parameter.Type.DOUBLE_ARRAY, [1.0, math.nan]),
              Parameter(name, Parameter.Type.DOUBLE_ARRAY, []),
              Parameter(name, Parameter.Type.STRING_ARRAY, ['a', '']),
              Parameter(name, Parameter.Type.NOT_SET)]     # an attempt to undeclare it
    return cases


def _plausible(rng: random.Random, name: str, descriptor, cases: list) -> Parameter:
    """A value a user might really give: within the range, log-uniform where it can be
    (else one of ``cases``, the parameter's edge cases)."""
    for bounds in descriptor.floating_point_range:
        low, high = bounds.from_value, bounds.to_value
        if low > 0.0:
            value = math.exp(rng.uniform(math.log(low), math.log(high)))
        elif rng.random() < 0.2:
            value = rng.choice((low, high, 0.0 if low <= 0.0 <= high else low))
        else:
            top = max(abs(low), abs(high))
            value = math.copysign(math.exp(rng.uniform(math.log(top * 1e-6), math.log(top))),
                                  1.0 if low >= 0.0 else rng.choice((-1.0, 1.0)))
            value = min(max(value, low), high)
        return _typed(name, float(value))
    for bounds in descriptor.integer_range:
        return _typed(name, rng.randint(bounds.from_value, bounds.to_value))
    if descriptor.type == Parameter.Type.BOOL.value:
        return _typed(name, rng.random() < 0.5)
    return rng.choice(cases)


def _expected(parameter: Parameter, before):
    """What an accepted set reads back: the value, an integer as float for a float one and
    a whole float as integer for an integer one."""
    value = parameter.value
    if isinstance(before, float) and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if (isinstance(before, int) and not isinstance(before, bool) and isinstance(value, float)
            and value.is_integer()):
        return int(value)
    if isinstance(value, (list, tuple)) or hasattr(value, 'tolist'):
        return list(value)
    return value


def parameter_fuzz(params, alive, rng: random.Random, batches: int = 0,
                   sets_at_least: int = 0, plausible_share: float = 0.5) -> dict:
    """Fuzz one node's parameters through its parameter services.

    Every declared parameter of a node with edge values of every parameter type
    (:func:`parameter_cases`), one by one (``set_parameters``, what ``ros2 param set``
    calls) and in atomic batches (``set_parameters_atomically``); after each call every
    parameter is read back: a refused set must leave every value as it was, an accepted one
    must read back, and the process must live.

    Parameters
    ----------
    params : sea_bringup.client.Parameters
        Client of the node's parameter services.
    alive : callable
        ``alive()`` is False once the node's process has ended.
    rng : random.Random
        Seeded source of the batches and of the order.
    batches : int
        Atomic batches of 2 to 5 parameters to send after the single sets (every edge case
        of every parameter, one by one).
    sets_at_least : int
        Send more batches if needed for this many sets in all.
    plausible_share : float
        Share of the values in a batch drawn within the range instead of from the edges.

    Returns
    -------
    dict
        ``sets``, ``accepted``, ``refused``, ``seconds`` and ``violations`` (one line each:
        a refused set that changed something, an accepted one that does not read back, a
        dead node).
    """
    names = sorted(params.list_names())
    descriptors = dict(zip(names, params.describe(*names)))
    stats = {'sets': 0, 'accepted': 0, 'refused': 0, 'violations': []}
    started = time.monotonic()
    before = dict(zip(names, params.get(*names)))

    def check(sent: list[Parameter], ok: bool, reason: str) -> bool:
        nonlocal before
        stats['sets'] += 1
        if not alive():
            stats['violations'].append(f'node died after {_show(sent)}')
            return False
        after = dict(zip(names, params.get(*names)))
        if ok:
            stats['accepted'] += 1
            expected = dict(before)
            expected.update({p.name: _expected(p, before.get(p.name)) for p in sent})
        else:
            stats['refused'] += 1
            expected = before
            if not reason:
                stats['violations'].append(f'refused without a reason: {_show(sent)}')
        wrong = [n for n in names if not values_equal(after[n], expected[n])]
        if wrong:
            stats['violations'].append(
                f'{"accepted" if ok else "refused"} {_show(sent)} ({reason!r}) left '
                + ', '.join(f'{n} = {after[n]!r} (expected {expected[n]!r})' for n in wrong))
        before = after
        return True

    cases = {name: parameter_cases(name, descriptors[name]) for name in names}
    singles = [case for name in names for case in cases[name]]
    rng.shuffle(singles)
    batches = max(batches, sets_at_least - len(singles))
    for case in singles:
        result = params.set_raw([case])[0]
        if not check([case], result.successful, result.reason):
            break
    else:
        dynamic = [n for n in names if not descriptors[n].read_only] or names
        for _ in range(batches):
            chosen = rng.sample(dynamic, min(len(dynamic), rng.randint(2, 5)))
            batch = [_plausible(rng, n, descriptors[n], cases[n])
                     if rng.random() < plausible_share else rng.choice(cases[n])
                     for n in chosen]
            result = params.set_atomically_raw(batch)
            if not check(batch, result.successful, result.reason):
                break
    stats['seconds'] = time.monotonic() - started
    return stats


def _show(parameters: list[Parameter]) -> str:
    return ', '.join(f'{p.name} = {p.value!r} ({p.type_.name})' for p in parameters)


# -- odd messages ---------------------------------------------------------------------------

_ODD_NUMBERS = (math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, -5e-324, 0.0, 1e6,
                -1e6, 4.0, -4.0)


def _number(rng: random.Random, sane: float = 0.5) -> float:
    """An odd number, or (with probability ``sane``) one a sensor could give."""
    if rng.random() < sane:
        return rng.uniform(-0.5, 0.5)
    return rng.choice(_ODD_NUMBERS)


def _stamp(msg, rng: random.Random, previous: list[int]) -> None:
    roll = rng.random()
    if roll < 0.15:
        sec, nanosec = 0, 0
    elif roll < 0.25:
        sec, nanosec = _FAR_FUTURE_SEC, 999_999_999
    elif roll < 0.4 and previous:
        sec, nanosec = divmod(rng.choice(previous), 1_000_000_000)     # a repeat
    elif roll < 0.45:
        sec, nanosec = -rng.randint(1, 2 ** 31), rng.randint(0, 999_999_999)
    else:
        sec, nanosec = divmod(int(time.time() * 1e9) + rng.randint(-10 ** 9, 10 ** 9),
                              1_000_000_000)
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    previous.append(sec * 1_000_000_000 + nanosec)
    del previous[:-20]


def odd_measurements(rng: random.Random, joint_name: str, count: int):
    """``count`` pairs ``(JointState, JointTorque)`` of odd measurements (seeded).

    Like :func:`odd_references` and :func:`odd_commands`: messages that no sane sensor, user
    or controller sends (NaN, +-inf, +-1e308, 5e-324, empty and mismatched arrays, stamps at
    0, far in the future or repeated); the campaigns publish them with the QoS that
    ``ros2 topic pub`` uses by default.
    """
    previous: list[int] = []
    for _ in range(count):
        names = rng.choice(([joint_name], [], ['other'], ['other', joint_name],
                            [joint_name, joint_name]))
        size = len(names) + rng.choice((0, 0, 0, -1, 1)) if names else rng.choice((0, 1))
        size = max(size, 0)
        joint = JointState(name=names, position=[_number(rng) for _ in range(size)],
                           velocity=[_number(rng) for _ in range(rng.choice((size, 0, 1)))],
                           effort=[_number(rng) for _ in range(rng.choice((size, 0)))])
        _stamp(joint, rng, previous)
        torque_names = rng.choice((names, names, [joint_name], [], ['other']))
        torque_size = max(len(torque_names) + rng.choice((0, 0, 0, -1, 1)), 0)
        torque = JointTorque(name=torque_names,
                             torque=[_number(rng) for _ in range(torque_size)])
        if rng.random() < 0.7:
            torque.header.stamp = joint.header.stamp      # a pair, mostly
        else:
            _stamp(torque, rng, previous)
        yield joint, torque


def odd_references(rng: random.Random, count: int, joint_name: str = 'sea_joint'):
    """``count`` odd impedance references (seeded)."""
    previous: list[int] = []
    for _ in range(count):
        # Empty names (the controller's joints in order), its joint, an unknown one; arrays
        # of the right length mostly, else one too many or too few, or empty.
        names = rng.choice(([], [], [joint_name], ['other'], [joint_name, 'other']))
        size = len(names) or 1

        def values(scale):
            length = rng.choice((size, size, size, size + 1, max(size - 1, 0), 0))
            return [_number(rng, scale) for _ in range(length)]
        msg = ImpedanceReference(name=names, position=values(0.6), velocity=values(0.6),
                                 feedforward_torque=values(0.6))
        _stamp(msg, rng, previous)
        yield msg


def odd_commands(rng: random.Random, count: int, joint_name: str = 'sea_joint'):
    """``count`` odd motor current commands (seeded): odd values, names and lengths."""
    previous: list[int] = []
    for _ in range(count):
        names = rng.choice(([joint_name], [joint_name], [], ['other'], [joint_name, 'other']))
        size = max(len(names) + rng.choice((0, 0, 0, -1, 1)), 0)
        msg = MotorCurrentCommand(name=names, current=[_number(rng, 0.5) for _ in range(size)])
        _stamp(msg, rng, previous)
        yield msg


# -- campaigns against live processes ---------------------------------------------------------

#: The simulator's private ground truth, as seen from the root namespace.
GROUND_TRUTH_TOPIC = '/sea_plant_sim_node/ground_truth'


def _stamp_seconds(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def fresh_pair(joint_name: str, position: float = 0.0, torque: float = 0.0):
    """A valid joint state and spring torque of one sample, stamped now (wall clock)."""
    joint = JointState(name=[joint_name], position=[position], velocity=[0.0], effort=[torque])
    joint.header.stamp.sec, joint.header.stamp.nanosec = divmod(time.time_ns(), 1_000_000_000)
    return joint, JointTorque(header=joint.header, name=[joint_name], torque=[torque])


def controller_message_campaign(client, alive, rng: random.Random, pairs: int,
                                references: int, current_limit: float,
                                joint_name: str = 'sea_joint') -> dict:
    """Odd measurements and references at a live controller; every command it sends checked.

    ``pairs`` odd (joint state, spring torque) pairs and ``references`` odd references go
    out with ``ros2 topic pub``'s default QoS, with a valid pair after every tenth. At the
    end one more valid sample must still be answered.

    Returns
    -------
    dict
        ``messages`` sent, ``commands`` received, ``nonfinite_commands``,
        ``commands_over_limit`` (beyond ``current_limit``), ``alive`` and ``answered_after``.
    """
    from sea_ros_common import interfaces as io
    from .client import wait_for
    from .session import KEEP_ALL

    commands = client.collect(MotorCurrentCommand, io.MOTOR_CURRENT_COMMAND, KEEP_ALL)
    joint_pub = client.node.create_publisher(JointState, io.JOINT_STATES, ROS2_TOPIC_PUB_QOS)
    torque_pub = client.node.create_publisher(JointTorque, io.SPRING_TORQUE,
                                              ROS2_TOPIC_PUB_QOS)
    reference_pub = client.node.create_publisher(ImpedanceReference, io.IMPEDANCE_REFERENCE,
                                                 ROS2_TOPIC_PUB_QOS)
    wait_for(lambda: min(p.get_subscription_count()
                         for p in (joint_pub, torque_pub, reference_pub)) > 0, 30.0,
             'the controller to subscribe (with ros2 topic pub\'s default QoS)')
    wait_for(lambda: client.node.count_publishers(io.MOTOR_CURRENT_COMMAND) > 0, 30.0,
             'the controller\'s command publisher')
    time.sleep(0.5)          # the command subscription matched on both sides
    sent = 0
    odd_refs = odd_references(rng, references, joint_name)
    share = references / max(pairs, 1)
    owed = 0.0
    for k, (joint, torque) in enumerate(odd_measurements(rng, joint_name, pairs)):
        joint_pub.publish(joint)
        torque_pub.publish(torque)
        sent += 2
        owed += share
        while owed >= 1.0:
            reference_pub.publish(next(odd_refs))
            sent += 1
            owed -= 1.0
        if k % 10 == 9:
            for msg in fresh_pair(joint_name, rng.uniform(-0.1, 0.1), rng.uniform(-5.0, 5.0)):
                (joint_pub if isinstance(msg, JointState) else torque_pub).publish(msg)
            sent += 2
            time.sleep(0.002)        # a sensor's pace, roughly: the reader keeps up
    time.sleep(0.5)
    joint, torque = fresh_pair(joint_name)
    joint_pub.publish(joint)
    torque_pub.publish(torque)
    sent += 2
    key = (joint.header.stamp.sec, joint.header.stamp.nanosec)

    def answered():
        with client.lock:
            return any((c.header.stamp.sec, c.header.stamp.nanosec) == key for c in commands)
    try:
        wait_for(answered, 10.0, 'the answer to a valid sample after the fuzz')
        answered_after = True
    except AssertionError:
        answered_after = False
    with client.lock:
        currents = [value for c in commands for value in c.current]
    for publisher in (joint_pub, torque_pub, reference_pub):
        client.node.destroy_publisher(publisher)
    return {'messages': sent, 'commands': len(currents),
            'nonfinite_commands': sum(not math.isfinite(c) for c in currents),
            'commands_over_limit': sum(math.isfinite(c) and abs(c) > current_limit
                                       for c in currents),
            'alive': alive(), 'answered_after': answered_after}


def simulator_command_campaign(client, alive, rng: random.Random, count: int,
                               amplifier_limit: float, watchdog: float,
                               joint_name: str = 'sea_joint') -> dict:
    """Odd current commands at a live realtime simulator; every applied current checked.

    The stream ends with one valid, nonzero command; then nothing: the amplifier watchdog
    must bring the applied current (ground truth) to zero within ``watchdog``.

    Returns
    -------
    dict
        ``messages`` sent, ``steps`` seen, ``nonfinite_applied``, ``applied_over_limit``,
        ``alive`` and ``zero_after_s``: wall time from the last command to the first step
        from which the applied current stays zero (None if it never did).
    """
    from sea_msgs.msg import PlantGroundTruth
    from sea_ros_common import interfaces as io
    from .client import wait_for
    from .session import KEEP_ALL

    truths = client.collect(PlantGroundTruth, GROUND_TRUTH_TOPIC, KEEP_ALL)
    publisher = client.node.create_publisher(MotorCurrentCommand, io.MOTOR_CURRENT_COMMAND,
                                             ROS2_TOPIC_PUB_QOS)
    wait_for(lambda: publisher.get_subscription_count() > 0, 30.0,
             'the simulator to subscribe to motor_current_command')
    wait_for(lambda: len(truths) > 10, 30.0, 'the simulator\'s ground truth')
    for k, msg in enumerate(odd_commands(rng, count, joint_name)):
        publisher.publish(msg)
        if k % 10 == 9:
            time.sleep(0.002)
    last = MotorCurrentCommand(name=[joint_name], current=[min(1.0, amplifier_limit)])
    last.header.stamp.sec, last.header.stamp.nanosec = divmod(time.time_ns(), 1_000_000_000)
    publisher.publish(last)
    ended = time.time()
    time.sleep(watchdog + 0.5)
    with client.lock:
        seen = [(_stamp_seconds(t), t.applied_current[0]) for t in truths]
    client.node.destroy_publisher(publisher)
    applied = [a for _, a in seen]
    after = [(t, a) for t, a in seen if t >= ended]
    zero_from = None
    for t, a in reversed(after):
        if a != 0.0:
            break
        zero_from = t
    return {'messages': count + 1, 'steps': len(seen),
            'nonfinite_applied': sum(not math.isfinite(a) for a in applied),
            'applied_over_limit': sum(math.isfinite(a) and abs(a) > amplifier_limit
                                      for a in applied),
            'alive': alive(),
            'zero_after_s': None if zero_from is None else zero_from - ended}


def fault_campaign(client, start_controller, start_simulator, rng: random.Random,
                   rounds: int, watchdog: float, sensor_timeout: float,
                   resume_timeout: float = 60.0, settle: float = 0.0) -> dict:
    """kill -9 of either node at random moments of a realtime run, then its restart.

    Each round waits until the loop runs (the applied current follows nonzero commands),
    waits a random 0-0.5 s, and kills one node with SIGKILL: the controller (the amplifier
    watchdog must zero the applied current within ``watchdog``, seen in the ground truth),
    then, next round, the simulator (the controller must send zero current within
    ``sensor_timeout``). The killed node is started again and control must resume.

    Parameters
    ----------
    start_controller, start_simulator : callable
        Start the node's process and return it (a started ``NodeProcess``), the simulator in
        realtime with an external torque that keeps the command away from zero.
    settle : float
        Wait this long [s] more once the loop runs before each kill. A simulator killed
        within a couple of seconds of the controller's (re)start blocked the controller in
        ``Publisher.publish`` (py-spy) for 0.3-3 s in about a third of such kills, so its
        zero came late; Fast DDS's synchronous publication mode (rmw_fastrtps' default) does
        that, ``RMW_FASTRTPS_PUBLICATION_MODE=ASYNCHRONOUS`` did not, but made realtime at
        1 kHz 58 % late instead of 13-19 %. ``settle`` = 0 measures that case too.

    Returns
    -------
    dict
        Per node (``controller``, ``simulator``): ``kills``, ``zero_delays_s`` (kill to zero
        current, one per kill, None where it never came), ``late_answers`` (per kill: what
        came after it stamped before it, a backlog still being worked through), ``resumed``
        (restarts after which control resumed), and per kill ``samples_after`` (how many
        samples stamped after it came), ``last_value`` (the last one's current [A]) and
        ``stall_s`` (the survivor's longest silence from the kill to its zero).
    """
    from sea_msgs.msg import PlantGroundTruth
    from sea_ros_common import interfaces as io
    from .session import KEEP_ALL

    truths, commands = [], []

    def on_truth(msg):
        with client.lock:
            truths.append((time.time(), _stamp_seconds(msg), msg.applied_current[0]))
            del truths[:-5000]

    def on_command(msg):
        with client.lock:
            commands.append((time.time(), _stamp_seconds(msg), msg.current[0]))
            del commands[:-5000]
    client.node.create_subscription(PlantGroundTruth, GROUND_TRUTH_TOPIC, on_truth, KEEP_ALL)
    client.node.create_subscription(MotorCurrentCommand, io.MOTOR_CURRENT_COMMAND, on_command,
                                    KEEP_ALL)
    result = {name: {'kills': 0, 'zero_delays_s': [], 'late_answers': [], 'resumed': 0,
                     'samples_after': [], 'last_value': [], 'stall_s': []}
              for name in ('controller', 'simulator')}
    processes = {'controller': start_controller(), 'simulator': start_simulator()}
    starts = {'controller': start_controller, 'simulator': start_simulator}

    def running(since: float) -> bool:
        with client.lock:
            recent = [a for rx, _, a in truths if rx > since]
        return len(recent) >= 50 and all(a != 0.0 for a in recent[-20:])

    def wait_running(since: float) -> bool:
        deadline = time.monotonic() + resume_timeout
        while time.monotonic() < deadline:
            if running(since):
                return True
            time.sleep(0.05)
        return False

    try:
        if not wait_running(time.time()):
            raise RuntimeError('the loop never ran (no nonzero applied current)')
        for k in range(rounds):
            victim = 'controller' if k % 2 == 0 else 'simulator'
            time.sleep(settle + rng.uniform(0.0, 0.5))
            processes[victim].kill()
            killed = time.time()
            result[victim]['kills'] += 1
            # Times are the stamps, on the clock of the node that survived (the wall clock of
            # this machine): a client that lags behind its subscriptions would misread receive
            # times. It waits until it has what was stamped well past the limit.
            series = truths if victim == 'controller' else commands
            until = killed + (watchdog if victim == 'controller' else sensor_timeout) + 0.3
            deadline = time.monotonic() + 10.0
            while time.monotonic() < deadline:
                with client.lock:
                    if series and series[-1][1] >= until:
                        break
                time.sleep(0.02)
            with client.lock:
                # The applied current at the simulator's steps; the controller's commands
                # (the watchdog's zeros carry the controller's own time).
                after = [(stamp, value) for _, stamp, value in series if stamp >= killed]
                # Answers to samples stamped before the kill that came after it: a backlog
                # the controller was still working through.
                stale = sum(rx >= killed and stamp < killed for rx, stamp, _ in series)
            result[victim]['late_answers'].append(stale)
            zero_from = None
            for t, value in reversed(after):
                if value != 0.0:
                    break
                zero_from = t
            result[victim]['zero_delays_s'].append(
                None if zero_from is None else zero_from - killed)
            # Where no zero came: were there samples after the kill at all (a survivor
            # stalled), and what did the last one carry?
            result[victim]['samples_after'].append(len(after))
            result[victim]['last_value'].append(after[-1][1] if after else None)
            # The survivor's own longest silence from the kill to its zero [s]: a survivor
            # stalled in a Fast DDS publish (0.3-3 s, see ``settle``) shows as a gap here.
            until_zero = [stamp for stamp, _ in after
                          if zero_from is None or stamp <= zero_from]
            edges = [killed, *until_zero]
            result[victim]['stall_s'].append(
                max(b - a for a, b in zip(edges, edges[1:])) if until_zero else None)
            processes[victim].stop()
            processes[victim] = starts[victim]()
            if wait_running(time.time()):
                result[victim]['resumed'] += 1
    finally:
        for process in processes.values():
            process.stop()
    return result
