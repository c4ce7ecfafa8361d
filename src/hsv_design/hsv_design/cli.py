"""``hsv-trim``: print the trim point and, with ``--schedule``, the design (a4) schedule.

    hsv-trim --altitude-m 33528 --speed-mps 4590 [--flight-path-deg 0]
             [--earth flat|spherical] [--schedule [--transition-s 10]]

The schedule is taken along the nominal trajectory of the reentry reference of
``hsv_reference.profiles.reentry_profile`` (φ0 = the nominal trim pitch, T_r = --transition-s),
exactly as a scenario's design schedule is computed. Bad inputs: one line on stderr, exit
code 2.
"""
from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence

from hsv_msgs_py.status import console_entry

__all__ = ['main']

_PROG = 'hsv-trim'


def _parser() -> argparse.ArgumentParser:
    from hsv_msgs_py.status import ArgumentParser
    p = ArgumentParser(prog=_PROG, description='Trim point and design schedule of the '
                                               'winged-cone pitch-plane model (US Standard '
                                               'Atmosphere 1976).')
    p.add_argument('--altitude-m', type=float, default=33528.0, help='geometric altitude [m]')
    p.add_argument('--speed-mps', type=float, default=4590.0, help='speed [m/s]')
    p.add_argument('--flight-path-deg', type=float, default=0.0, help='flight-path angle [deg]')
    p.add_argument('--earth', choices=('flat', 'spherical'), default='flat',
                   help='gravity model (flat: the paper\'s eq. 1)')
    p.add_argument('--schedule', action='store_true',
                   help='also print the a4 schedule along the nominal reentry trajectory')
    p.add_argument('--transition-s', type=float, default=10.0,
                   help='reference transition time T_r [s] (10 smooth, 1 abrupt)')
    return p


def _print_trim(tp, coeffs, out) -> None:
    print(f'trim point ({tp.earth} Earth, US Standard Atmosphere 1976, omega = 0)', file=out)
    rows = [('altitude', f'{tp.altitude_m:.1f} m'),
            ('speed', f'{tp.speed_mps:.3f} m/s  (Mach {tp.mach:.4f})'),
            ('flight path', f'{tp.flight_path_deg:.4f} deg'),
            ('alpha', f'{tp.alpha_deg:.4f} deg'),
            ('fin', f'{tp.fin_deg:.4f} deg'),
            ('pitch', f'{tp.pitch_deg:.4f} deg'),
            ('dynamic pressure', f'{tp.dynamic_pressure_pa:.1f} Pa'),
            ('speed rate', f'{tp.speed_dot_mps2:.4f} m/s^2 (untrimmed, thrust 0)'),
            ('a1 = Mz_w/Jz', f'{coeffs.a1:.6g} 1/s'),
            ('a2 = Mz_alpha/Jz', f'{coeffs.a2:.6g} 1/s^2'),
            ('a3 = Mz_alphadot/Jz', f'{coeffs.a3:.6g} 1/s (no alpha-dot term in the fits)'),
            ('a4 = Mz_delta/Jz', f'{coeffs.a4:.6g} 1/s^2'),
            ('a5 = g sin(theta)/V', f'{coeffs.a5:.6g} 1/s'),
            ('a6 = Y_alpha/(m V)', f'{coeffs.a6:.6g} 1/s'),
            ('a7 = Y_delta/(m V)', f'{coeffs.a7:.6g} 1/s (no fin term in the lift fit)'),
            ('residual theta_dot', f'{tp.theta_dot_residual_radps:.3e} rad/s'),
            ('residual omega_dot', f'{tp.omega_dot_residual_radps2:.3e} rad/s^2')]
    for name, value in rows:
        print(f'  {name:<22}{value}', file=out)


def _print_schedule(schedule, transition_s: float, out) -> None:
    print(f'\ndesign schedule along the nominal trajectory (reentry reference, T_r = '
          f'{transition_s:g} s; nominal mass and inertia)', file=out)
    head = (f'{"t[s]":>6} {"h[m]":>9} {"V[m/s]":>8} {"Mach":>7} {"qbar[Pa]":>9} '
            f'{"alpha[deg]":>10} {"fin[deg]":>9} {"a1[1/s]":>9} {"a2[1/s2]":>9} '
            f'{"a4[1/s2]":>9} {"a5[1/s]":>10} {"a6[1/s]":>9}')
    print(head, file=out)
    for r in schedule.table():
        c = r.coefficients
        print(f'{r.t_s:6.1f} {r.altitude_m:9.1f} {r.speed_mps:8.2f} {r.mach:7.3f} '
              f'{r.dynamic_pressure_pa:9.1f} {math.degrees(r.alpha_rad):10.4f} '
              f'{math.degrees(r.fin_trim_rad):9.4f} {c.a1:9.5f} {c.a2:9.5f} {c.a4:9.5f} '
              f'{c.a5:10.3e} {c.a6:9.6f}', file=out)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``hsv-trim``; returns the exit code (0 ok, 2 bad input)."""
    try:
        args = _parser().parse_args(argv)
    except SystemExit as exc:          # --help (0), or a usage error printed on one line (2)
        return exc.code
    try:
        if args.schedule and not (math.isfinite(args.transition_s) and args.transition_s > 0):
            raise ValueError(f'--transition-s {args.transition_s!r} must be positive')
        from hsv_design.linearize import linear_coefficients
        from hsv_design.trim import trim
        from hsv_plant.vehicle import validity_violations
        tp = trim(args.altitude_m, args.speed_mps, math.radians(args.flight_path_deg),
                  earth=args.earth)
        coeffs = linear_coefficients(tp.altitude_m, tp.speed_mps, tp.flight_path_rad,
                                     tp.alpha_rad, 0.0, earth=args.earth)
        _print_trim(tp, coeffs, sys.stdout)
        for v in validity_violations(tp.alpha_rad, tp.mach, tp.altitude_m):
            print(f'{_PROG}: warning: {v}: outside the winged-cone fits\' validity box',
                  file=sys.stderr)
        if args.schedule:
            from hsv_design.schedule import DesignConfig, DesignSchedule
            from hsv_reference.profiles import reentry_profile
            design = DesignConfig(altitude_m=tp.altitude_m, speed_mps=tp.speed_mps,
                                  flight_path_deg=args.flight_path_deg)
            profile = reentry_profile(tp.pitch_rad, args.transition_s)
            schedule = DesignSchedule(design, profile.params, earth=args.earth)
            _print_schedule(schedule, args.transition_s, sys.stdout)
    except ValueError as exc:
        print(f'{_PROG}: error: ' + ' '.join(str(exc).split()), file=sys.stderr)  # one line
        return 2
    return 0


cli = console_entry(main)     # the console script; a closed pipe ends it quietly (status)

if __name__ == '__main__':
    cli()
