"""Running a scenario: scenarios, the compiled loop and batch engine, the offline runner, the
node graph (orchestrator, process supervisor, loopback DDS environment, recorder, live view),
metrics and the run's results, and replaying a run's bag.

This file imports nothing: ``scripts/ros_env.sh`` runs :mod:`hsv_bringup.rosenv` from the
source tree with the standard library alone."""
