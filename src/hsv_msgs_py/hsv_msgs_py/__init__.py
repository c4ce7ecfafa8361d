"""Topic contract (names, standard message types, QoS, conversions) and shared ROS-free config helpers for the HSV pitch autopilot."""
