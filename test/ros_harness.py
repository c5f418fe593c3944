"""Helpers for tests that run the nodes as separate processes over DDS.

Executables are found the way ``ros2 run <package> <executable>`` finds them: the package's
prefix from the ament index, then ``lib/<package>/<executable>``. Processes are always ended by
their id (SIGINT, then SIGKILL if they hang), even when the test fails. The test process talks
to them with its own rclpy node spun in a background thread.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import threading
import time

import rclpy
from ament_index_python.packages import get_package_prefix
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), '..'))
CONFIG = os.path.join(ROOT, 'config', 'valkyrie_hip.yaml')


def executable(package: str, name: str) -> str:
    """Path of ``name`` in ``package``, as ``ros2 run`` resolves it."""
    path = os.path.join(get_package_prefix(package), 'lib', package, name)
    if not os.access(path, os.X_OK):
        raise FileNotFoundError(f'no executable {name!r} in package {package!r}: {path}')
    return path


class NodeProcess:
    """A node started as its own process; use as a context manager.

    Parameters
    ----------
    package, name : str
        Package and executable.
    ros_args : list of str
        Arguments after ``--ros-args`` (``--params-file``, ``-p``, ``-r``).
    log_dir : path-like
        Folder for the process's stdout/stderr.
    """

    def __init__(self, package: str, name: str, ros_args=(), log_dir='.', tag=None):
        self.command = [executable(package, name), '--ros-args', *ros_args]
        tag = tag or name
        self.stdout_path = os.path.join(log_dir, f'{tag}.stdout')
        self.stderr_path = os.path.join(log_dir, f'{tag}.stderr')
        self.process = None

    def start(self) -> 'NodeProcess':
        self._stdout = open(self.stdout_path, 'wb')
        self._stderr = open(self.stderr_path, 'wb')
        self.process = subprocess.Popen(self.command, stdout=self._stdout, stderr=self._stderr,
                                        stdin=subprocess.DEVNULL, env=os.environ.copy())
        return self

    def stop(self, sig=signal.SIGINT, timeout=15.0) -> int:
        """End the process (by its id) and return its exit code."""
        if self.process is None:
            return 0
        if self.process.poll() is None:
            self.process.send_signal(sig)
            try:
                self.process.wait(timeout)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self._stdout.close()
        self._stderr.close()
        return self.process.returncode

    def kill(self) -> None:
        """SIGKILL, as a crash would."""
        self.process.kill()
        self.process.wait()

    def wait(self, timeout: float) -> int:
        return self.process.wait(timeout)

    def output(self) -> str:
        with open(self.stdout_path, 'rb') as out, open(self.stderr_path, 'rb') as err:
            return (out.read() + err.read()).decode(errors='replace')

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()


class ClientNode:
    """An rclpy node of the test process, spun in a background thread."""

    def __init__(self, name='sea_test_client'):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = Node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._running = True
        self.lock = threading.Lock()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self):
        while self._running and self.context.ok():
            self.executor.spin_once(timeout_sec=0.02)

    def collect(self, msg_type, topic, qos=10):
        """Subscribe and return the list the messages are appended to."""
        received = []

        def callback(msg):
            with self.lock:
                received.append(msg)
        self.node.create_subscription(msg_type, topic, callback, qos)
        return received

    def close(self):
        self._running = False
        self.thread.join(5.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def wait_for(condition, timeout: float, what: str, period=0.01):
    """Wait until ``condition()`` is true; fail with ``what`` after ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return
        time.sleep(period)
    raise AssertionError(f'timed out after {timeout} s waiting for {what}')


class Parameters:
    """Blocking wrapper of rclpy's AsyncParameterClient (the services ros2 param calls)."""

    def __init__(self, test_node: ClientNode, remote: str):
        self.client = AsyncParameterClient(test_node.node, remote)
        if not self.client.wait_for_services(timeout_sec=30.0):
            raise AssertionError(f'parameter services of {remote} did not appear')

    @staticmethod
    def _result(future, timeout=10.0):
        deadline = time.monotonic() + timeout
        while not future.done():
            if time.monotonic() > deadline:
                raise AssertionError('parameter service call timed out')
            time.sleep(0.002)
        return future.result()

    def get(self, *names):
        values = self._result(self.client.get_parameters(list(names))).values
        return [parameter_value_to_python(value) for value in values]

    def set(self, **values):
        """set_parameters (what ``ros2 param set`` calls): one result per parameter."""
        return self._result(self.client.set_parameters(
            [Parameter(k, value=v) for k, v in values.items()])).results

    def set_raw(self, parameters):
        return self._result(self.client.set_parameters(parameters)).results

    def set_atomically(self, **values):
        return self._result(self.client.set_parameters_atomically(
            [Parameter(k, value=v) for k, v in values.items()])).result

    def describe(self, *names):
        return self._result(self.client.describe_parameters(list(names))).descriptors


@contextlib.contextmanager
def client_node():
    node = ClientNode()
    try:
        yield node
    finally:
        node.close()
