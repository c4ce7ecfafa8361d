"""Shared fixtures: ``ros_launch`` (test/harness.py), a launcher of ROS node processes on a
domain of their own, always shut down after the test."""
from harness import ros_launch  # noqa: F401  (registers the fixture for every test module)
