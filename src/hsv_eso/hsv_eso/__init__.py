"""Third-order linear extended state observer (paper eq. 15), discrete forms, and the ESO node.

The math lives in :mod:`hsv_eso.eso` (ROS-free).
"""
from hsv_eso.eso import (EsoConfig, EsoGains, EsoState, design_pole, error_matrix, error_poles,
                         eso_gains, eso_init, eso_step, eso_update, spectral_radius)

__all__ = ['EsoConfig', 'EsoGains', 'EsoState', 'design_pole', 'error_matrix', 'error_poles',
           'eso_gains', 'eso_init', 'eso_step', 'eso_update', 'spectral_radius']
