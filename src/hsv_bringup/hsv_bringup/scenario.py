"""Scenarios: one YAML file per run setup, and what each node needs derived from it.

A scenario file (``hsv_bringup/scenarios/NAME.yaml`` or any path) holds the sections below;
every key is validated (unknown keys and out-of-range values are rejected with the key's name),
and ``--set section.key=value`` overrides any of them. :func:`node_configs` turns a scenario into
the configuration of each node (the trim pitch φ0 for the reference, the b0 = a4 schedule for the
observer, ...), the same for the offline runner and for the node graph.
"""
from __future__ import annotations

import copy
import dataclasses
import functools
import math
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import yaml

from hsv_controller.core import controller_config
from hsv_controller.registry import LawSections, get_law
from hsv_design.initial import InitialCondition, initial_state
from hsv_design.schedule import DesignConfig, DesignSchedule
from hsv_design.trim import TrimPoint
from hsv_eso.core import EsoNodeConfig
from hsv_eso.eso import EsoConfig
from hsv_msgs_py import topics as T
from hsv_msgs_py.config import (
    ConfigError,
    duration_param,
    flatten,
    from_mapping,
    param,
    parse_override,
    read_named_yaml,
    sample_rate_param,
    to_mapping,
    validate,
)
from hsv_plant.core import PlantNodeConfig
from hsv_plant.dynamics import PlantConfig
from hsv_reference.core import ReferenceNodeConfig
from hsv_reference.profiles import ReferenceConfig, make_profile

NO_CONTROLLER = 'none'     # the user's own controller node flies the run (docs/own-controller.md)


@dataclasses.dataclass(frozen=True)
class Scenario:
    name: str = param('custom', doc='scenario name (shown in results)')
    description: str = param('', doc='one line on what the scenario is for')
    duration_s: float = duration_param()
    sample_rate_hz: float = sample_rate_param()       # the paper's: 100 Hz
    initial: InitialCondition = param(InitialCondition(), doc='initial flight condition')
    plant: PlantConfig = param(PlantConfig(), doc='vehicle, uncertainty, disturbance, noise')
    design: DesignConfig = param(DesignConfig(), doc='design points and b0 source')
    reference: ReferenceConfig = param(ReferenceConfig(), doc='pitch reference')
    eso: EsoConfig = param(EsoConfig(), doc='extended state observer, eq. (15)')
    controller: LawSections = param(LawSections(), doc='control laws: one section per law '
                                    '(controller.<law>.<parameter>)')

    def __post_init__(self) -> None:
        validate(self)
        from hsv_msgs_py.topics import check_timing
        check_timing(self.sample_rate_hz, self.duration_s)

    def to_yaml(self) -> str:
        return yaml.safe_dump(to_mapping(self), sort_keys=False)


def _read_yaml(name_or_path: str) -> tuple[dict[str, Any], str]:
    data, where = read_named_yaml(name_or_path, 'hsv_bringup', 'scenarios', 'scenario')
    data = data or {}
    if not isinstance(data, dict):
        raise ConfigError(f'scenario {where} must be a mapping of sections')
    return data, where


def _set(data: dict[str, Any], key: str, value: Any) -> None:
    node = data
    *parents, leaf = key.split('.')
    for p in parents:
        child = node.setdefault(p, {})
        if not isinstance(child, dict):
            raise ConfigError(f'override {key}: {p} is not a section')
        node = child
    node[leaf] = value


_DESIGN_FROM_INITIAL = ('altitude_m', 'speed_mps', 'flight_path_deg')


def _design_defaults_from_initial(data: dict[str, Any]) -> None:
    """The nominal trajectory of the design starts at the initial condition unless the
    scenario says otherwise (``design.altitude_m`` ...); the resolved scenario shows both."""
    initial = data.get('initial')
    design = data.get('design')
    if not isinstance(initial, dict) or (design is not None and not isinstance(design, dict)):
        return                                 # from_mapping reports the malformed section
    design = data.setdefault('design', {})
    for key in _DESIGN_FROM_INITIAL:
        if key not in design and key in initial:
            design[key] = initial[key]


def load_scenario(name_or_path: str, overrides: Iterable[str] = ()) -> Scenario:
    """A scenario by shipped name or path, with ``key=value`` overrides applied."""
    return scenario_of(*scenario_mapping(name_or_path, overrides))


def scenario_of(data: dict[str, Any], where: str = 'scenario',
                values: Mapping[str, Any] | None = None) -> Scenario:
    """The validated scenario of a mapping as a scenario file holds it, with dotted keys of
    ``values`` set on a copy (a campaign's draws: no YAML parsed per run). The design start
    is filled from ``initial`` *before* the values are set: a drawn initial altitude or speed
    moves the plant, never the controller's design (it stays the scenario's nominal one)."""
    data = copy.deepcopy(data)
    _design_defaults_from_initial(data)
    for key, value in (values or {}).items():
        _set(data, key, value)
    try:
        return from_mapping(Scenario, data)
    except ConfigError as exc:
        raise ConfigError(f'scenario {where}: {exc}') from None


def scenario_mapping(name_or_path: str, overrides: Iterable[str] = ()) -> tuple[dict[str, Any],
                                                                                 str]:
    """The raw mapping of a scenario with overrides applied, and where it came from."""
    data, where = _read_yaml(name_or_path)
    for text in overrides:
        key, value = parse_override(text)
        _set(data, key, value)
    return data, where


@dataclasses.dataclass(frozen=True)
class NodeConfigs:
    """The configuration of every node of one run, derived from a scenario."""

    plant: PlantNodeConfig
    reference: ReferenceNodeConfig
    eso: EsoNodeConfig
    controller: Any | None               # controller_config_class(law) (None: 'none')
    initial_pitch_rad: float
    schedule: DesignSchedule
    trim_point: TrimPoint | None          # the plant's own trim (None: untrimmed start)
    standby: Any | None = None            # the law on standby of a run with hand-overs


def plant_trim(s: Scenario) -> TrimPoint | None:
    """The plant's trim for its own mass and inertia (None when the start is not trimmed)."""
    return initial_state(s.plant, s.initial)[1]


def initial_pitch_rad(s: Scenario, tp: TrimPoint | None = None) -> float:
    """φ0: the plant's initial pitch (its own trim for its mass and inertia when trimmed)."""
    return initial_state(s.plant, s.initial, trim_point=tp)[0].pitch_rad


@functools.lru_cache(maxsize=32)
def design_schedule(design: DesignConfig, reference: ReferenceConfig,
                    earth: str) -> DesignSchedule:
    """The design schedule of the nominal vehicle (cached: a campaign's runs share it)."""
    nominal = DesignSchedule.nominal_trim(design, earth)
    profile = make_profile(reference, nominal.pitch_rad)
    return DesignSchedule(design, profile.params, earth=earth)


def node_configs(s: Scenario, controller: str) -> NodeConfigs:
    """Everything the nodes (or the offline runner) need for ``controller`` in scenario ``s``."""
    law = None if controller == NO_CONTROLLER else get_law(controller)   # LawError: one line
    peer = _hand_over_peer(s, controller)
    times = tuple(e.at_s for e in s.controller.switch)
    standby = None if not peer else controller_config(
        peer, s.sample_rate_hz, s.controller.get(get_law(peer).name), peer=controller,
        starts_active=False, switch_at_s=times)
    n_ctrl = 2 if peer else 1
    initial, tp = initial_state(s.plant, s.initial)     # the run's trim, solved once
    phi0 = initial.pitch_rad
    schedule = design_schedule(s.design, s.reference, s.plant.earth)
    b0 = schedule.b0_config()
    eso = EsoNodeConfig(sample_rate_hz=s.sample_rate_hz, eso=s.eso, b0=b0, controllers=n_ctrl)
    # With controller 'none' the user's controller announces the role 'controller' itself.
    plant = PlantNodeConfig(sample_rate_hz=s.sample_rate_hz, duration_s=s.duration_s,
                            initial=initial, plant=s.plant,
                            true_state_subscribers=1 + eso.reads_true_state)  # recorder (+ ESO)
    if peer:                                 # the standby controller reads hsv/measured too
        plant = dataclasses.replace(
            plant, measured_subscribers=plant.measured_subscribers + 1,
            wait_for_roles=plant.wait_for_roles + ',' + T.STANDBY_ROLE)
    ctrl = None if law is None else controller_config(
        controller, s.sample_rate_hz, s.controller.get(law.name), peer=peer,
        switch_at_s=times)
    return NodeConfigs(plant=plant,
                       reference=ReferenceNodeConfig(sample_rate_hz=s.sample_rate_hz,
                                                     duration_s=s.duration_s,
                                                     reference=s.reference,
                                                     initial_pitch_rad=phi0,
                                                     controllers=n_ctrl),
                       eso=eso,
                       controller=ctrl, initial_pitch_rad=phi0, schedule=schedule,
                       trim_point=tp, standby=standby)


def _hand_over_peer(s: Scenario, controller: str) -> str:
    """The other law of ``controller.switch`` ('' without hand-overs), checked: hand-overs
    alternate between the run's law and one other law, each inside the run."""
    events = s.controller.switch
    if not events:
        return ''
    if controller == NO_CONTROLLER:
        raise ConfigError('controller.switch hands over between built-in laws: it is not '
                          "allowed with --controller none")
    names = [get_law(controller).name]
    for i, e in enumerate(events):
        to = get_law(e.to).name
        if to == names[-1]:
            raise ConfigError(f'controller.switch[{i}].to = {e.to!r}: that law is already '
                              'flying at that time (hand-overs alternate between two laws)')
        names.append(to)
        if e.at_s > s.duration_s:
            raise ConfigError(f'controller.switch[{i}].at_s = {e.at_s!r} is after the run\'s '
                              f'end: allowed (0, {s.duration_s:g}] s')
    if len(set(names)) > 2:
        raise ConfigError(f'controller.switch: {", ".join(dict.fromkeys(names))}: hand-overs '
                          'are between two laws (the run\'s and one other)')
    return next(e.to for e in events)


def run_info(s: Scenario, controller: str, source: str, describe: str,
             initial_pitch: float | None = None) -> dict[str, Any]:
    """The run description stored with every bag (YAML in custom_data); ``internals``: the
    unit of each field of the law's ``hsv/controller/internals`` (shown by inspect, compare)."""
    phi0 = initial_pitch if initial_pitch is not None else initial_pitch_rad(s)
    info = {'scenario': s.name, 'controller': controller, 'law': describe, 'source': source,
            'duration_s': s.duration_s, 'sample_rate_hz': s.sample_rate_hz,
            'fin_limit_deg': s.plant.fin_limit_deg,
            'disturbance_amplitude_nm': s.plant.disturbance_amplitude_nm,
            'mass_scale': s.plant.mass_scale, 'inertia_scale': s.plant.inertia_scale,
            'initial_pitch_deg': math.degrees(phi0), **hand_overs(s)}
    if controller != NO_CONTROLLER:
        law = get_law(controller)
        if 'switch' in info:                   # both laws' internals, as internals_fields
            other = get_law(s.controller.switch[0].to)
            info['internals'] = {f'{x.name}.{n}': u for x in (law, other)
                                 for n, u in x.internals}
        else:
            info['internals'] = dict(law.internals)     # name -> unit
    return info


def hand_overs(s: Scenario) -> dict[str, Any]:
    """The run record of ``controller.switch``: each hand-over's time, law and sample."""
    if not s.controller.switch:
        return {}
    from hsv_controller.core import switch_step
    period = T.sample_time_ns(s.sample_rate_hz)
    return {'switch': [{'at_s': e.at_s, 'to': e.to, 'sample': switch_step(e.at_s, period)}
                       for e in s.controller.switch]}


def parameters_yaml(nodes: dict[str, Any], namespace: str = '/') -> str:
    """The ROS parameter file of nodes (``/<node>: ros__parameters: ...`` with use_sim_time),
    the form ``--params-file`` reads; stored in every run bag too (in the root namespace's
    form). ``namespace``: the nodes' namespace (``/<ns>/<node>:``, their fully qualified
    names, which is what a parameter file matches)."""
    prefix = namespace.rstrip('/')
    doc = {f'{prefix}/{role}': {'ros__parameters': {'use_sim_time': True, **flatten(cfg)}}
           for role, cfg in nodes.items()}
    return yaml.safe_dump(doc, sort_keys=False)


def eso_params_file(bag: Path | str, path: Path | str, node_name: str | None = None) -> Path:
    """Write the ROS parameter file of a live ESO node (named ``node_name``, default the ESO's
    role) for the run in ``bag``: the ESO's parameters as the run's nodes had them, read back
    from :func:`parameters_yaml`'s copy in the bag (custom_data ``PARAMS_KEY``). Raises
    BagError when the bag holds none."""
    from hsv_bag.rosbag2 import BagError, open_bag
    from hsv_bag.runbag import PARAMS_KEY
    from hsv_msgs_py import topics as T

    b = open_bag(bag)
    text = b.custom_data.get(PARAMS_KEY, '')
    try:
        params = (yaml.safe_load(text) or {}).get(f'/{T.ESO_ROLE}', {}).get('ros__parameters')
    except (yaml.YAMLError, AttributeError):
        params = None
    if not params:
        raise BagError(f'{b.path} has no ESO parameters in its custom_data ({PARAMS_KEY}): '
                       'cannot configure a live ESO for it')
    doc = {f'/{node_name or T.ESO_ROLE}': {'ros__parameters': {**params, 'use_sim_time': True}}}
    out = Path(path)
    out.write_text(f'# ESO parameters for a live re-estimation of {b.path} (hsv-replay).\n'
                   + yaml.safe_dump(doc, sort_keys=False))
    return out


def loop_nodes(cfgs: NodeConfigs) -> dict[str, Any]:
    """The loop's nodes of a run (the recorder aside) and their configurations."""
    nodes: dict[str, Any] = {'reference': cfgs.reference, 'eso': cfgs.eso, 'plant': cfgs.plant}
    if cfgs.controller is not None:
        nodes['controller'] = cfgs.controller
    if cfgs.standby is not None:
        nodes[T.STANDBY_ROLE] = cfgs.standby
    return nodes
