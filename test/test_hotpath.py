"""sea_ros_common.hotpath: the control thread's wait set, against real rclpy subscriptions."""

import time

import pytest

pytestmark = pytest.mark.process  # a DDS participant


def test_a_backlog_is_taken_one_message_of_each_subscription_in_turn():
    """Two topics with five messages waiting each (a controller behind its simulator): one
    spin takes them all, alternating, so that each joint state meets its spring torque."""
    import rclpy
    from rclpy.node import Node
    from rclpy.qos import QoSProfile
    from std_msgs.msg import Float64

    from sea_ros_common.hotpath import HotPath

    context = rclpy.Context()
    rclpy.init(context=context)
    node = Node('hotpath_test', context=context)
    try:
        hot = HotPath(node)
        order = []
        qos = QoSProfile(depth=10)
        for topic in ('first', 'second'):
            hot.subscribe(Float64, topic, lambda msg, topic=topic: order.append((topic, msg.data)),
                          qos)
        publishers = [node.create_publisher(Float64, topic, qos) for topic in ('first', 'second')]
        deadline = time.monotonic() + 30.0
        while any(p.get_subscription_count() == 0 for p in publishers):
            assert time.monotonic() < deadline, 'the subscriptions never matched'
            time.sleep(0.01)
        for publisher in publishers:
            for k in range(5):
                publisher.publish(Float64(data=float(k)))
        time.sleep(0.5)                 # delivered (in one process, at once in practice)
        assert hot.spin_once(1_000_000_000) == 10
        assert order == [(topic, float(k)) for k in range(5) for topic in ('first', 'second')]
        # Nothing left: the next wait times out.
        assert hot.spin_once(10_000_000) == 0
        hot.destroy()
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
