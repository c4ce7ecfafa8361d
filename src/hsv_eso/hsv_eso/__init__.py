"""Third-order linear extended state observer (paper eq. 15), discrete forms, and the ESO node.

The equations are the kernels of :mod:`hsv_eso.kernels`; gains, configuration and the pole
analysis are in :mod:`hsv_eso.eso` (ROS-free). Nothing is imported here.
"""
