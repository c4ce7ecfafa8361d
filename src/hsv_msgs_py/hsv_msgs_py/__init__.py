"""The shared layer of the HSV pitch autopilot: the topic contract (names, standard message
types, QoS, codecs), validated configuration, the kernels several packages share, the ROS node
base, stop signals and the exit codes. (Running the nodes, the loopback DDS environment and
the process supervisor included, is the run role's: hsv_bringup.)"""
