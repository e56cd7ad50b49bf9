"""A separate process for test_messages: publishes every sample message, latched, until stopped."""

import rclpy
from rclpy.executors import ExternalShutdownException
from weld_msgs.qos import LATCHED

from sample_messages import SAMPLES


def main():
    rclpy.init()
    node = rclpy.create_node('weld_msgs_sample_publisher')
    publishers = []
    for topic, factory in SAMPLES.items():
        msg = factory()
        pub = node.create_publisher(type(msg), topic, LATCHED)
        pub.publish(msg)
        publishers.append(pub)
    node.get_logger().info(f'published {len(publishers)} sample messages')
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
