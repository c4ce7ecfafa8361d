"""Public test helpers of the HSV pitch autopilot: what the project's own tests use, for your
tests too (a law or a node of yours checked the way ours are).

* :mod:`hsv_testing.kernels`  a compiled kernel equals its plain-Python ``.py_func``, bit for
                              bit, on every case (:func:`~hsv_testing.kernels.kernels_of`,
                              :func:`~hsv_testing.kernels.assert_compiled_equals_py_func`)
* :mod:`hsv_testing.bags`     broken copies of a good bag, with the text every tool's one-line
                              error must contain (:func:`~hsv_testing.bags.broken_copy`)
* :mod:`hsv_testing.launch`   launch_testing habits for pytest on the process supervisor:
                              processes on a domain of their own, bounded waits on their output
                              and on topics, SIGINT -> SIGTERM -> SIGKILL, exit codes
                              (:class:`~hsv_testing.launch.Launcher`,
                              :func:`~hsv_testing.launch.launch_fixture`)
* :mod:`hsv_testing.printed`  computed values against printed ones (within half a unit of the
                              last digit)
* :mod:`hsv_testing.laws`     conformance of a control law: kernel against ``.py_func``, the
                              signature, the output, bad parameters refused, one sample through
                              the controller node (:func:`~hsv_testing.laws.check_law`,
                              docs/own-law.md)

This package depends on none of the project's packages (rclpy only inside the probe), so every
package's tests can depend on it without a cycle. :mod:`hsv_testing.laws` alone imports
hsv_controller and hsv_msgs_py, when a check runs: it is given a law of theirs, so its caller
has them.
"""
