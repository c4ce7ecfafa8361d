"""Run bags: the fast MCAP append writes what rosbags writes; broken bags give clear errors."""
import pytest
from broken_bags import broken_copy

from hsv_bringup.bag import BagError, RunBagWriter, iter_raw, load_run
from hsv_bringup.offline import simulate
from hsv_bringup.scenario import load_scenario
from hsv_msgs_py import topics as T


def _write(path, fast):
    msgs = []
    with RunBagWriter(path, {'k': 'v'}, fast_append=fast) as bag:
        for k in range(40_000):   # > 1 MiB: several chunks
            t_ns = k * 10_000_000
            raw = T.TRUE_STATE_CODEC.encode(t_ns, [k * 0.5] * len(T.TRUE_STATE_FIELDS))
            topic = (T.TRUE_STATE.name, T.CLOCK.name)[k % 2]
            raw = raw if k % 2 == 0 else T.CLOCK_CODEC.encode(t_ns)
            bag.write(topic, t_ns, raw)
            msgs.append((topic, t_ns, raw))
    return msgs


def test_fast_append_is_byte_identical_to_rosbags_writer(tmp_path):
    fast, slow = tmp_path / 'fast' / 'bag', tmp_path / 'slow' / 'bag'
    fast.parent.mkdir()
    slow.parent.mkdir()
    msgs = _write(fast, True)
    assert msgs == _write(slow, False)
    assert (fast / 'bag.mcap').read_bytes() == (slow / 'bag.mcap').read_bytes()
    assert (fast / 'metadata.yaml').read_text() == (slow / 'metadata.yaml').read_text()
    assert list(iter_raw(fast)) == msgs


@pytest.mark.parametrize('fast', [True, False])
def test_write_sample_writes_what_single_writes_write(tmp_path, fast):
    """The offline runner's one-call-per-sample path: same bytes as rosbags' writer, chunks
    closing at the same message (3 topics per stamp, > 1 MiB)."""
    topics = (T.CLOCK.name, T.TRUE_STATE.name, T.FIN_CMD.name)
    batched, single = tmp_path / 'batched' / 'bag', tmp_path / 'single' / 'bag'
    with RunBagWriter(batched, {'k': 'v'}, fast_append=fast) as a, \
            RunBagWriter(single, {'k': 'v'}, fast_append=False) as b:
        for k in range(12_000):
            t_ns = k * 10_000_000
            items = [(T.CLOCK.name, T.CLOCK_CODEC.encode(t_ns)),
                     (T.TRUE_STATE.name, T.TRUE_STATE_CODEC.encode(
                         t_ns, [k * 0.25] * len(T.TRUE_STATE_FIELDS))),
                     (T.FIN_CMD.name, T.FIN_CMD_CODEC.encode(t_ns, [k * 1e-3]))]
            a.write_sample(t_ns, items)
            for topic, raw in items:
                b.write(topic, t_ns, raw)
    assert a.count == b.count == 36_000
    assert (batched / 'bag.mcap').stat().st_size > 2 ** 21
    assert (batched / 'bag.mcap').read_bytes() == (single / 'bag.mcap').read_bytes()
    assert (batched / 'metadata.yaml').read_text() == (single / 'metadata.yaml').read_text()
    assert {topic for topic, _, _ in iter_raw(batched)} == set(topics)


def test_writer_refuses_an_existing_path(tmp_path):
    (tmp_path / 'bag').mkdir()
    with pytest.raises(BagError, match='exists already'):
        RunBagWriter(tmp_path / 'bag', {})


@pytest.fixture(scope='module')
def run_bag(tmp_path_factory):
    bag = tmp_path_factory.mktemp('run') / 'bag'
    simulate(load_scenario('nominal', ['duration_s=1']), 'adrc', bag)
    return bag


def test_truncated_bag_gives_one_line_error(run_bag, tmp_path):
    broken, _ = broken_copy('truncated', run_bag, tmp_path / 'broken')
    with pytest.raises(BagError) as err:
        load_run(broken)
    assert '\n' not in str(err.value) and str(broken) in str(err.value)


def test_not_a_run_bag_names_missing_topics(tmp_path):
    with RunBagWriter(tmp_path / 'bag', {}, topics=(T.CLOCK, T.MEASURED)) as bag:
        bag.write(T.CLOCK.name, 0, T.CLOCK_CODEC.encode(0))
    with pytest.raises(BagError, match='not a run bag: missing topics hsv/true_state, '
                                       'hsv/reference, hsv/eso/estimate, hsv/fin_cmd'):
        load_run(tmp_path / 'bag')


def test_missing_bag(tmp_path):
    with pytest.raises(BagError, match='does not exist'):
        load_run(tmp_path / 'nope')
