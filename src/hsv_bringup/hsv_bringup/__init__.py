"""Running a scenario: scenarios, the compiled loop and batch engine, the offline runner, the
node graph (orchestrator, recorder, live view), metrics and the run's results."""
