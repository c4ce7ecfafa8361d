"""Scenarios, the offline closed-loop runner, the recorder and run orchestration, metrics and bag tools."""
