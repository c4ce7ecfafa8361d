"""Run bags as rosbag2 writes them, and the tools that read them (ROS-free; the replay of a
bag is running it: :mod:`hsv_bringup.replay`).

* :mod:`hsv_bag.mcap_format`   the MCAP records both sides share: opcodes, layouts, CRC checks
* :mod:`hsv_bag.mcap_writer`   the chunked writer with CRCs (chunk ends chosen by the caller)
* :mod:`hsv_bag.mcap_reader`   the checking reader of a closed file
* :mod:`hsv_bag.mcap_scan`     the compiled record scanner of the fast array path
* :mod:`hsv_bag.mcap_recover`  a file read without its summary and rewritten closed
* :mod:`hsv_bag.rosbag2`       bag directories: metadata.yaml (version 9), crash-safe writer,
                               open, verify
* :mod:`hsv_bag.runbag`        run bags: the contract's topics written per sample or per run,
                               and read back onto the sample grid
                               (:class:`~hsv_bag.runbag.RunData`)
* :mod:`hsv_bag.inspect`, :mod:`hsv_bag.recover` (a broken bag rebuilt): the command-line tools
"""
