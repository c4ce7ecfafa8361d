"""Imported first by a node started as a program: from here on a Ctrl-C (or SIGTERM) only sets
the flag of :mod:`hsv_msgs_py.stop_signals`, so one that arrives while the process is still
importing ends it quietly (exit code 0, no ``KeyboardInterrupt`` traceback) once
:func:`hsv_msgs_py.rosnode.run_node` starts, before ROS does."""
from hsv_msgs_py import stop_signals

stop_signals.defer()
