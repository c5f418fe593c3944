"""The control loop's subscriptions, served by a thread of their own instead of the executor.

An executor round (wake-up, readiness scan, a task per message) cost more than the control
law itself (measured in docs/performance.md). A :class:`HotPath` waits on the loop's few
subscriptions with an rcl wait set and takes each message straight from its handle, the way
rclpy's own ``wait_for_message`` does; the node's executor keeps everything else (parameter
services, timers, the reference topic). A node that owns a hot path (as ``self._hot``)
derives from :class:`HotPathOwner` first, which hides the hot path's subscriptions from the
executor.

The wait set is rclpy's ``_rclpy.WaitSet``, the internal API ``wait_for_message`` uses (the
rclpy version is pinned in constraints.txt). ``WaitSet.wait`` releases the GIL, so the executor
runs while the loop waits.
"""

from __future__ import annotations

import threading
from typing import Callable, Iterable

from rclpy.guard_condition import GuardCondition
# rclpy Jazzy has no public wait set; wait_for_message and the executors use this one.
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.subscription import Subscription

__all__ = ['HotPath', 'HotPathOwner']


class HotPath:
    """Subscriptions waited on and dispatched by the calling thread.

    Parameters
    ----------
    node : rclpy.node.Node
        Owner of the subscriptions (they show in the graph as the node's, and go with it).
    """

    def __init__(self, node: Node):
        self._node = node
        self._subscriptions: list[Subscription] = []
        # Wakes a waiting loop at once (a stop, a new setting); not the node's, so no
        # executor ever calls it.
        self._guard = GuardCondition(None, None, context=node.context)
        self._wait_set = None
        self._thread = None
        self.stopping = False
        """True once :meth:`stop` was called: the loop's thread ends."""
        self.lock = threading.Lock()
        """Held while a message is handled: the executor's callbacks take it too."""

    def start(self, loop: Callable[[], None], name: str) -> None:
        """Run ``loop`` (which calls :meth:`spin_once` until :attr:`stopping`) in a thread."""
        self._thread = threading.Thread(target=loop, name=name, daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """End the loop's thread: wake it and wait (briefly) for it."""
        self.stopping = True
        self.wake()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)

    def locked(self, callback: Callable) -> Callable:
        """``callback`` run under :attr:`lock` (for the executor's callbacks)."""
        def run_locked(*args):
            with self.lock:
                return callback(*args)
        return run_locked

    def subscribe(self, msg_type, topic: str, handler: Callable, qos,
                  raw: bool = False) -> Subscription:
        """A subscription of the node whose messages go to ``handler`` on the loop's thread
        (``raw``: as their serialized bytes, as rclpy's ``raw`` subscriptions)."""
        subscription = self._node.create_subscription(msg_type, topic, handler, qos, raw=raw)
        self._subscriptions.append(subscription)
        self._wait_set = None
        return subscription

    @property
    def subscriptions(self) -> tuple[Subscription, ...]:
        """The hot path's subscriptions."""
        return tuple(self._subscriptions)

    def wake(self) -> None:
        """End the present :meth:`spin_once` wait at once."""
        self._guard.trigger()

    def spin_once(self, timeout_ns: int) -> int:
        """Wait up to ``timeout_ns`` (-1: forever) for messages, then hand every message
        waiting to its handler, under :attr:`lock`.

        Returns
        -------
        int
            Messages handled (0: timed out or woken).
        """
        if self._wait_set is None:
            self._wait_set = _rclpy.WaitSet(len(self._subscriptions), 1, 0, 0, 0, 0,
                                            self._node.context.handle)
        wait_set = self._wait_set
        wait_set.clear_entities()
        for subscription in self._subscriptions:
            wait_set.add_subscription(subscription.handle)
        wait_set.add_guard_condition(self._guard.handle)
        wait_set.wait(timeout_ns)
        ready = wait_set.get_ready_entities('subscription')
        if not ready:
            return 0
        # All that waits, a burst after a stall too, taken one message of each subscription
        # in turn: the two halves of a sample (joint state, spring torque) stay together. (All
        # of one subscription, then all of the next, made a controller behind its simulator
        # tick each joint state with the last spring torque and drop the torques as older.)
        handled = 0
        waiting = [subscription for subscription in self._subscriptions
                   if subscription.handle.pointer in ready]
        while waiting:
            more = []
            for subscription in waiting:
                with subscription.handle:
                    taken = subscription.handle.take_message(subscription.msg_type,
                                                             subscription.raw)
                if taken is None:
                    continue
                with self.lock:
                    subscription.callback(taken[0])
                handled += 1
                more.append(subscription)
            waiting = more
        return handled

    def destroy(self) -> None:
        """Release the wait set and the guard condition (the node destroys the
        subscriptions).

        A loop thread still running (a handler blocked past :meth:`stop`'s wait, e.g. in a
        publish to a peer that just died) gets up to 10 s more; freeing the guard condition
        under its wait would crash the process, so one that outlives that keeps it (the
        process is ending anyway).
        """
        thread = self._thread
        if thread is not None and thread is not threading.current_thread() \
                and thread.is_alive():
            thread.join(timeout=10.0)
            if thread.is_alive():
                return
        self._wait_set = None
        self._guard.destroy()


class HotPathOwner:
    """Mixin of a node with a :class:`HotPath` as ``self._hot``: its ``subscriptions``, which
    rclpy's executors (the EventsExecutor too) wait on, leave out the hot path's."""

    @property
    def subscriptions(self) -> Iterable[Subscription]:
        """The node's subscriptions but the hot path's."""
        everything = Node.subscriptions.fget(self)
        hot = getattr(self, '_hot', None)
        if hot is None:
            return everything
        mine = {id(subscription) for subscription in hot.subscriptions}
        return (subscription for subscription in everything if id(subscription) not in mine)
