"""The shared layer of the HSV pitch autopilot: the topic contract (names, standard message
types, QoS, codecs), validated configuration, the kernels several packages share, the ROS node
base, the environment rules and the process supervisor."""
