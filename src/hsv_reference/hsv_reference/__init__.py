"""Reentry pitch reference trajectories with analytic derivatives, and the reference node.

The math lives in :mod:`hsv_reference.profiles` (ROS-free; scipy is imported only when a CSV
profile is built).
"""
from hsv_reference.profiles import (CsvProfile, Profile, ProfileError, ReentryProfile,
                                    ReferenceConfig, ReferenceSample, WaypointProfile,
                                    cosine_blend, csv_profile, make_profile, reentry_profile,
                                    waypoint_profile)

__all__ = ['CsvProfile', 'Profile', 'ProfileError', 'ReentryProfile', 'ReferenceConfig',
           'ReferenceSample', 'WaypointProfile', 'cosine_blend', 'csv_profile', 'make_profile',
           'reentry_profile', 'waypoint_profile']
