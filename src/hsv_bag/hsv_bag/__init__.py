"""Run bags as rosbag2 writes them, and the tools that read them (ROS-free but for replay).

* :mod:`hsv_bag.mcap`     the MCAP records: chunked writer with CRCs, checking reader, recovery
* :mod:`hsv_bag.rosbag2`  bag directories: metadata.yaml (version 9), crash-safe writer, open,
                          verify, recover
* :mod:`hsv_bag.runbag`   run bags: the contract's topics written per sample or per run, and
                          read back onto the sample grid (:class:`~hsv_bag.runbag.RunData`)
* :mod:`hsv_bag.inspect`, :mod:`hsv_bag.replay`, :mod:`hsv_bag.recover`: the command-line tools
"""
