"""Reentry pitch reference trajectories with analytic derivatives, and the reference node.

The equations are the kernel :func:`hsv_reference.kernels.reference_sample`; the profiles and
their configuration are built in :mod:`hsv_reference.profiles` (ROS-free; scipy is imported
only when a CSV profile is built). Nothing is imported here, so the package import stays cheap.
"""
