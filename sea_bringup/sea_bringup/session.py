"""A lockstep run of the two nodes, driven as a user would drive it.

:class:`LockstepSession` starts ``sea_control_node`` and a lockstep ``sea_plant_sim_node`` as
separate processes with ``--params-file`` and ``-p`` arguments, subscribes to the joint state,
publishes impedance references stamped with the sim time they apply from, and reaches the
controller's parameter services, then waits for the simulator to end at its ``duration``.
"""

from __future__ import annotations

import os

import numpy as np
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from sea_core.simulator import SIMULATOR_DEFAULTS
from sea_msgs.msg import ImpedanceReference
from sea_ros_common import interfaces as io

from .client import ClientNode, Parameters, wait_for
from .processes import NodeProcess

__all__ = ['LockstepSession', 'KEEP_ALL', 'stamp_seconds', 'wait_recorder_subscribed']

#: What a recorder asks for: every sample, none dropped by the reader.
KEEP_ALL = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)


def wait_subscribed(node, topics, subscriber: str, timeout: float = 60.0) -> None:
    """Block until the node named ``subscriber`` has subscribed to each of ``topics`` (the
    ROS graph)."""
    def subscribed():
        return all(any(info.node_name == subscriber
                       for info in node.get_subscriptions_info_by_topic(topic))
                   for topic in topics)
    wait_for(subscribed, timeout, f'{subscriber} to subscribe to {", ".join(topics)}')


def wait_recorder_subscribed(node, topics, timeout: float = 60.0,
                             recorder: str = 'sea_recorder') -> None:
    """Block until the recorder node has subscribed to each of ``topics``.

    A reliable, volatile writer does not keep what it sent before a reader matched: the
    controller publishes from its first tick, so a recorder must be subscribed before the
    simulator starts, or the bag misses the first ticks (and the first step with them).
    """
    wait_subscribed(node, topics, recorder, timeout)


def stamp_seconds(stamp) -> float:
    """builtin_interfaces/Time as seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


class LockstepSession:
    """Controller + lockstep simulator + a client node; use as a context manager.

    Parameters
    ----------
    params_file : str or sequence of str
        ROS parameter file(s) for both nodes; later files override earlier ones, as repeated
        ``--params-file`` arguments do.
    duration : float > 0
        Simulated time [s] after which the simulator ends by itself.
    log_dir : str
        Folder for the processes' output.
    controller_args, sim_args : sequence of str
        Extra ``--ros-args`` arguments (``-p name:=value``, ``-r ...``).
    tag : str
        Prefix of the log files.
    recorders : int >= 0
        Recorders that must have every step of every topic (``sea_record`` beside the
        session): the simulator waits for them on each topic it publishes
        (``wait_for_recorders``) and for them among the joint_states readers.
    """

    def __init__(self, params_file: str, duration: float, log_dir: str, controller_args=(),
                 sim_args=(), tag: str = 'run', recorders: int = 0):
        self.duration = duration
        files = [params_file] if isinstance(params_file, (str, os.PathLike)) else params_file
        file_args = [arg for path in files for arg in ('--params-file', os.fspath(path))]
        self.controller = NodeProcess('sea_control_node', 'sea_control_node',
                                      [*file_args, *controller_args], log_dir,
                                      tag=f'{tag}_controller')
        # The client subscribes to joint_states too: the simulator waits for both readers, and
        # for each recorder's on every topic, so that step 0 is seen by everyone (sim_args
        # come later: rcl takes the last -p of a name).
        self.sim = NodeProcess('sea_plant_sim_node', 'sea_plant_sim_node',
                               [*file_args, '-p', f'duration:={duration}',
                                '-p', f'wait_for_subscribers:={2 + recorders}',
                                '-p', f'wait_for_recorders:={recorders}',
                                # Free-running lockstep (the simulator's default paces at
                                # real time, for a pair run by hand).
                                '-p', 'real_time_factor:=0.0', *sim_args], log_dir,
                               tag=f'{tag}_sim')
        self.client = None
        self.states = []
        self.codes = {}

    def __enter__(self) -> 'LockstepSession':
        try:
            self.controller.start()
            self.client = ClientNode()
            self.states = self.client.collect(JointState, io.JOINT_STATES, KEEP_ALL)
            self._reference_pub = self.client.node.create_publisher(
                ImpedanceReference, io.IMPEDANCE_REFERENCE, io.REFERENCE_QOS)
            wait_for(lambda: self._reference_pub.get_subscription_count() > 0, 60.0,
                     'the controller to subscribe to impedance_reference')
            self.parameters = Parameters(self.client, '/sea_control_node')
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def start_simulator(self) -> None:
        """Start the simulator (after the references known in advance are published)."""
        self.sim.start()

    def publish_reference(self, at: float, position, velocity=0.0, feedforward_torque=0.0,
                          joints=()) -> None:
        """A reference that applies from sim time ``at`` [s] on (0: at once).

        Parameters
        ----------
        at : float
            Sim time [s] from which it holds.
        position, velocity, feedforward_torque : float or sequence of float
            [rad], [rad/s], [N*m]: one entry per joint of ``joints`` (a number: one joint).
        joints : sequence of str
            The joints addressed (sea_msgs/ImpedanceReference ``name``); empty: the
            controller's joints in the order of its ``joints`` parameter.
        """
        def entries(value):
            return [float(v) for v in np.atleast_1d(np.asarray(value, dtype=float))]
        msg = ImpedanceReference(name=list(joints), position=entries(position),
                                 velocity=entries(velocity),
                                 feedforward_torque=entries(feedforward_torque))
        msg.header.stamp.sec = int(at)
        msg.header.stamp.nanosec = int(round((at - int(at)) * 1e9))
        self._reference_pub.publish(msg)

    def received(self) -> int:
        """Number of joint states received so far (step 0 may count more than once)."""
        with self.client.lock:
            return len(self.states)

    def sim_time(self) -> float:
        """Stamp of the newest joint state received [s] (0 before the first)."""
        with self.client.lock:
            return stamp_seconds(self.states[-1].header.stamp) if self.states else 0.0

    def wait_until(self, sim_time: float, timeout: float = 600.0) -> None:
        """Block until the simulation has passed ``sim_time`` [s]."""
        wait_for(lambda: self.sim_time() >= sim_time, timeout, f'sim time {sim_time:g} s',
                 period=0.002)

    def wait_done(self, timeout: float = 600.0) -> dict:
        """Wait for the simulator to end, then stop the controller; return the exit codes."""
        self.codes['sim'] = self.sim.wait(timeout)
        # The simulator's own rule (sea_plant_sim_node: round(duration / period)).
        steps = int(round(self.duration / (1.0 / self.rate())))
        wait_for(lambda: len(self.states) >= steps, 30.0, f'{steps} joint states')
        self.codes['controller'] = self.controller.stop()
        return self.codes

    def rate(self) -> float:
        """Step rate of the simulation [Hz], from the first joint states' stamps."""
        with self.client.lock:
            stamps = [stamp_seconds(m.header.stamp) for m in self.states[:20]]
        # Step 0 may come more than once (re-sent until a controller answered): the median of
        # the positive differences.
        steps = [b - a for a, b in zip(stamps, stamps[1:]) if b > a]
        return (1.0 / float(np.median(steps)) if steps
                else float(SIMULATOR_DEFAULTS['rate_hz']))

    def samples(self, joint: str | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(time [s], theta_L [rad], tau_k [N*m])`` of one joint (by name; the first of
        each message when None) in every joint state received."""
        with self.client.lock:
            states = list(self.states)
        time = np.array([stamp_seconds(m.header.stamp) for m in states])
        index = [0 if joint is None else list(m.name).index(joint) for m in states]
        return (time, np.array([m.position[i] for m, i in zip(states, index)]),
                np.array([m.effort[i] for m, i in zip(states, index)]))

    def output(self) -> str:
        """Both processes' output (for error messages)."""
        return self.controller.output() + self.sim.output()

    def __exit__(self, *exc) -> None:
        self.sim.stop()
        self.controller.stop()
        if self.client is not None:
            self.client.close()
