"""Offline closed loop: reference → controller → plant → ESO → controller in one process.

It calls exactly the cores the nodes call (:class:`PlantCore`, :class:`ReferenceCore`,
:class:`EsoCore`, :class:`ControllerCore`), in the loop's causal order, and writes the same
serialized messages the node graph records, so its bag is equal to a node-graph bag of the same
scenario and controller, and every bag tool works on it.

``hsv-simulate --controller backstepping --scenario disturbed --out runs/x``
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Callable

import yaml

from hsv_msgs_py import topics as T
from hsv_msgs_py.config import ConfigError
from hsv_controller.core import LAWS, ControllerCore
from hsv_eso.core import EsoCore
from hsv_plant.core import PlantCore
from hsv_reference.core import ReferenceCore

from hsv_bringup.bag import RUN_KEY, SCENARIO_KEY, BagError, RunBagWriter
from hsv_bringup.results import new_run_dir, report
from hsv_bringup.scenario import Scenario, load_scenario, node_configs, run_info


class _NoBag:
    """Stands in for the bag when only the loop's speed is of interest (benchmarks)."""

    def write_sample(self, t_ns: int, items: object) -> None:
        pass

    def __enter__(self) -> '_NoBag':
        return self

    def __exit__(self, *exc: object) -> None:
        pass


def simulate(scenario: Scenario, controller: str, bag_path: Path | str | None,
             progress: Callable[[float], None] | None = None) -> int:
    """Run the closed loop for the whole scenario, writing a run bag (``None``: no bag).

    Returns the number of samples."""
    if controller not in LAWS:
        raise ConfigError(f'controller {controller!r} is not allowed offline: allowed '
                          + ', '.join(LAWS))
    cfgs = node_configs(scenario, controller)
    plant = PlantCore(cfgs.plant)
    reference = ReferenceCore(cfgs.reference)
    eso = EsoCore(cfgs.eso)
    ctrl = ControllerCore(cfgs.controller)
    live = eso.needs_flight_condition
    custom = {SCENARIO_KEY: scenario.to_yaml(),
              RUN_KEY: yaml.safe_dump(run_info(scenario, controller, 'offline', ctrl.describe()),
                                      sort_keys=False)}
    clock, true_state, measured = T.CLOCK.name, T.TRUE_STATE.name, T.MEASURED.name
    ref_topic, est_topic, fin_topic, int_topic = (T.REFERENCE.name, T.ESTIMATE.name,
                                                  T.FIN_CMD.name, T.INTERNALS.name)
    every = max(1, plant.final_step // 20)
    with RunBagWriter(bag_path, custom) if bag_path is not None else _NoBag() as bag:
        write_sample = bag.write_sample
        while True:
            p = plant.outputs()
            t_ns, s = p.t_ns, p.sample
            r = reference.on_sample(t_ns)
            e = eso.on_sample(t_ns, s.pitch_measured_rad, s.pitch_rate_measured_radps,
                              s.fin_applied_rad, s.speed_mps if live else 0.0,
                              s.altitude_m if live else 0.0)
            c = ctrl.on_sample(t_ns, r.sample.phi_rad, r.sample.phi_dot_radps,
                               r.sample.phi_ddot_radps2, s.pitch_measured_rad,
                               s.pitch_rate_measured_radps, e.x1_hat_rad, e.x2_hat_radps,
                               e.f_hat_radps2, e.b0_radps2)
            write_sample(t_ns, ((clock, p.clock_raw), (true_state, p.true_state_raw),
                                (measured, p.measured_raw), (ref_topic, r.raw),
                                (est_topic, e.raw), (fin_topic, c.fin_cmd_raw),
                                (int_topic, c.internals_raw)))
            if progress is not None and p.k % every == 0:
                progress(s.t_s)
            if plant.done:
                break
            plant.apply(c.fin_cmd_rad)
    for w in plant.new_warnings():
        print(f'warning: {w}', file=sys.stderr)
    return plant.final_step + 1


def build_parser(prog: str) -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog=prog, description=__doc__.split('\n\n')[0])
    ap.add_argument('--controller', default='backstepping', help='backstepping | adrc')
    ap.add_argument('--scenario', default='nominal', help='shipped name or path to a YAML file')
    ap.add_argument('--set', action='append', default=[], metavar='KEY=VALUE',
                    help='override a scenario value, e.g. plant.mass_scale=1.2 (repeatable)')
    ap.add_argument('--duration', type=float, default=None, metavar='S',
                    help='simulated seconds (overrides duration_s)')
    ap.add_argument('--out', default=None, metavar='DIR', help='run directory (new)')
    ap.add_argument('--quiet', action='store_true', help='print only the results')
    return ap


def overrides(args: argparse.Namespace) -> list[str]:
    extra = [] if args.duration is None else [f'duration_s={args.duration!r}']
    return list(args.set) + extra


def main(argv: list[str] | None = None) -> int:
    args = build_parser('hsv-simulate').parse_args(argv)
    try:
        scenario = load_scenario(args.scenario, overrides(args))
        if args.controller not in LAWS:
            raise ConfigError(f'--controller {args.controller!r} is not allowed offline: '
                              'allowed ' + ', '.join(LAWS))
        run_dir = new_run_dir(args.out, scenario.name, args.controller, 'offline')
    except (ConfigError, BagError, ValueError) as exc:
        print(f'hsv-simulate: error: {exc}', file=sys.stderr)
        return 2
    bag_path = run_dir / 'bag'
    (run_dir / 'scenario.yaml').write_text(scenario.to_yaml())
    start = time.perf_counter()

    def progress(t_s: float) -> None:
        if not args.quiet:
            wall = time.perf_counter() - start
            rtf = t_s / wall if wall > 0 else math.inf
            print(f'  t = {t_s:7.2f} / {scenario.duration_s:g} s   real-time factor {rtf:7.1f}',
                  file=sys.stderr, flush=True)

    try:
        samples = simulate(scenario, args.controller, bag_path, progress)
    except KeyboardInterrupt:
        print(f'hsv-simulate: interrupted; bag closed (readable): {bag_path}', file=sys.stderr)
        return 130
    except (ConfigError, ValueError) as exc:
        print(f'hsv-simulate: error: {exc}', file=sys.stderr)
        return 2
    wall = time.perf_counter() - start
    print(f'offline run: {samples} samples, {scenario.duration_s:g} s simulated in {wall:.2f} s '
          f'(real-time factor {scenario.duration_s / wall:.0f})', file=sys.stderr)
    print(report(run_dir, bag_path))
    return 0


if __name__ == '__main__':
    sys.exit(main())
