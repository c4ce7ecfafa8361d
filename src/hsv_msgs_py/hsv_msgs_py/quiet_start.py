"""Imported first by a node started as a program: a Ctrl-C (or SIGTERM) that arrives while the
process is still importing and building its node ends it quietly with exit code 0 instead of a
KeyboardInterrupt traceback. rclpy installs its own handling when the node starts."""
import os
import signal


def _quiet(_signum, _frame):
    os._exit(0)


signal.signal(signal.SIGINT, _quiet)
signal.signal(signal.SIGTERM, _quiet)
