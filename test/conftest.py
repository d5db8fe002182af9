"""Test-wide settings: ROS discovery stays on this host, each run gets its own domain."""

import os

# Set before anything imports rclpy. A per-run domain keeps concurrent test runs (two
# developers, CI and a demo on one machine) from hearing each other.
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
if 'BCR_TEST_DOMAIN_ID' in os.environ:
    os.environ['ROS_DOMAIN_ID'] = os.environ['BCR_TEST_DOMAIN_ID']
else:
    os.environ['ROS_DOMAIN_ID'] = str(1 + os.getpid() % 100)

import pytest  # noqa: E402 - after the environment above, which rclpy reads at import


@pytest.fixture()
def context():
    """A private rclpy context (init, then shut down after the test)."""
    import rclpy
    context = rclpy.Context()
    rclpy.init(context=context)
    yield context
    rclpy.try_shutdown(context=context)
