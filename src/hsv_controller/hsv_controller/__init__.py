"""Adaptive backstepping (eqs. 21-26) and ADRC (eq. 36) pitch laws and the controller node.

ROS-free math: :mod:`hsv_controller.backstepping` (eqs. 21-26, bounded adaptation),
:mod:`hsv_controller.adrc` (eq. 36, 'standard' and 'printed' forms), :mod:`hsv_controller.gains`
(time-scheduled kp, kd tables; shipped 'paper' = Table 1 and 'tuned', made by ``hsv-tune-adrc``
of :mod:`hsv_design.tuning`). Nothing is imported here, so ``import hsv_controller`` stays cheap.
"""
