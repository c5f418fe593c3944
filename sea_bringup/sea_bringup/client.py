"""A client node of the stack, spun in a background thread: topics and parameter services.

What ``ros2 topic pub/echo`` and ``ros2 param get/set/describe`` would do, through the same
rclpy APIs (``AsyncParameterClient`` calls the services ``ros2 param`` calls).
"""

from __future__ import annotations

import contextlib
import threading
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient

__all__ = ['ClientNode', 'Parameters', 'wait_for', 'client_node']


class ClientNode:
    """An rclpy node with its own context, spun in a background thread."""

    def __init__(self, name='sea_client'):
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
        # A service shows as available once its request topic matched; the response topic
        # can match later, and a response sent before that is dropped (rmw_fastrtps: "failed
        # to send response (timeout)"). A read-only call answered shows the response side
        # matched too; the node's other parameter services come in the same discovery
        # exchange (seen once in a loaded `make test`: the first set_parameters timed out).
        for attempt in range(3):
            try:
                self._result(self.client.list_parameters(), timeout=3.0)
                break
            except AssertionError:
                if attempt == 2:
                    raise AssertionError(f'parameter services of {remote} never answered')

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

    def set_atomically_raw(self, parameters):
        """set_parameters_atomically with Parameter objects: one result for the batch."""
        return self._result(self.client.set_parameters_atomically(parameters)).result

    def list_names(self):
        """Every parameter the node has declared (list_parameters, as ``ros2 param list``)."""
        return list(self._result(self.client.list_parameters()).result.names)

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
