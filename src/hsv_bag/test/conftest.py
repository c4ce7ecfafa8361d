"""Run bags for the bag tools' tests, made with the contract's codecs (no physics needed)."""
from __future__ import annotations

import numpy as np
import pytest
import yaml

from hsv_bag.runbag import PARAMS_KEY, RUN_KEY, SCENARIO_KEY, RunBagWriter
from hsv_msgs_py import topics as T

SAMPLES = 201                      # 2 s at 100 Hz
PERIOD_NS = 10_000_000
ADRC_INTERNALS = ('e_rad', 'e_dot_radps', 'kp_ps2', 'kd_ps', 'b0_radps2', 'fin_unsat_rad')


def synthetic_run(path, samples: int = SAMPLES, compression: str = 'zstd') -> dict:
    """A run bag holding every contract topic, values k-dependent; returns its arrays."""
    rng = np.random.default_rng(1)
    t = np.arange(samples, dtype=np.int64) * PERIOD_NS
    values = {
        T.MEASURED.name: rng.standard_normal((samples, 4)),
        T.TRUE_STATE.name: rng.standard_normal((samples, len(T.TRUE_STATE_FIELDS))),
        T.REFERENCE.name: rng.standard_normal((samples, 3)),
        T.ESTIMATE.name: rng.standard_normal((samples, len(T.ESTIMATE_FIELDS))),
        T.FIN_CMD.name: rng.standard_normal((samples, 1)),
        T.INTERNALS.name: rng.standard_normal((samples, len(ADRC_INTERNALS))),
    }
    codecs = {T.MEASURED.name: T.MEASURED_CODEC, T.TRUE_STATE.name: T.TRUE_STATE_CODEC,
              T.REFERENCE.name: T.REFERENCE_CODEC, T.ESTIMATE.name: T.ESTIMATE_CODEC,
              T.FIN_CMD.name: T.FIN_CMD_CODEC, T.INTERNALS.name: T.internals_codec(ADRC_INTERNALS)}
    messages = [(T.CLOCK.name, T.CLOCK_CODEC.encode_many(t))]
    messages += [(topic.name, codecs[topic.name].encode_many(t, values[topic.name]))
                 for topic in T.RECORDED if topic is not T.CLOCK]
    info = {'scenario': 'nominal', 'controller': 'adrc', 'source': 'offline',
            'law': 'adrc (synthetic)', 'fin_limit_deg': 30.0}
    custom = {SCENARIO_KEY: 'name: nominal\nduration_s: 2.0\n',
              RUN_KEY: yaml.safe_dump(info), PARAMS_KEY: yaml.safe_dump(
                  {'/eso': {'ros__parameters': {'sample_rate_hz': 100.0}}})}
    with RunBagWriter(path, custom, compression=compression) as bag:
        bag.write_run(t, messages)
    return {'t_ns': t, **values}


@pytest.fixture(scope='module')
def run_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp('inspect')
    synthetic_run(d / 'bag')
    return d


@pytest.fixture(scope='module')
def bag(run_dir):
    return run_dir / 'bag'


@pytest.fixture(scope='module')
def plain_bag(tmp_path_factory):
    d = tmp_path_factory.mktemp('plain') / 'bag'
    synthetic_run(d, compression='')
    return d
