"""What the recorder records and whom its watchdog blames (hsv_bringup.recording, ROS-free)."""
import pytest

from hsv_bringup.recording import parse_selection, silent_topic
from hsv_msgs_py import topics as T
from hsv_msgs_py.config import ConfigError

P = 10_000_000          # 100 Hz
LOOP = [T.MEASURED.name, T.TRUE_STATE.name, T.REFERENCE.name, T.ESTIMATE.name, T.FIN_CMD.name]


def _at(step: int, **behind: int) -> dict[str, int]:
    last = {name: step * P for name in LOOP}
    last[T.REFERENCE.name] = (step + 1) * P            # one step ahead, as the node runs
    for key, value in behind.items():
        last[getattr(T, key).name] = value
    return last


def _publishers(**gone: int) -> dict[str, int]:
    pubs = dict.fromkeys(LOOP, 1)
    for key, value in gone.items():
        pubs[getattr(T, key).name] = value
    return pubs


def test_the_first_topic_behind_the_plant_is_blamed():
    text = silent_topic(_at(38, ESTIMATE=37 * P), _publishers(), P)
    assert text == ('hsv/eso/estimate (from eso) went silent: last step 37 (t = 0.37 s); the '
                    'plant is at step 38')


def test_a_gone_publisher_is_said_and_a_stopped_one_is_not():
    assert silent_topic(_at(38, ESTIMATE=37 * P), _publishers(ESTIMATE=0), P).endswith(
        '; its publisher is gone')
    assert 'gone' not in silent_topic(_at(38, ESTIMATE=37 * P), _publishers(), P)


def test_nobody_is_blamed_when_every_topic_reached_the_step():
    """A user's controller killed mid-publish: the recorder got the command, the plant maybe
    not. The recorder cannot tell a stalled plant from a lost command: it says both."""
    text = silent_topic(_at(123), _publishers(), P)
    assert text == ('the plant did not publish step 124 after hsv/fin_cmd for step 123 was '
                    'recorded: either the plant stalled or the command did not reach it')
    assert 'went silent' not in text
    assert silent_topic(_at(123), _publishers(FIN_CMD=0), P).startswith(
        'hsv/fin_cmd (from controller) has no publisher any more')


def test_a_loop_that_never_started():
    last = dict.fromkeys(LOOP, -1)
    assert silent_topic(last, _publishers(), P).startswith(
        'hsv/measured (from plant) never published: the loop did not start')


def test_selection_keeps_what_the_tools_need_unless_forced():
    sel = parse_selection('', 'hsv/controller/internals', False)
    assert T.INTERNALS not in sel.topics and sel.excluded == ('hsv/controller/internals',)
    with pytest.raises(ConfigError, match='the tools need hsv/true_state'):
        parse_selection('', 'hsv/true_state', False)
    assert T.TRUE_STATE not in parse_selection('', 'hsv/true_state', True).topics
    with pytest.raises(ConfigError, match="'hsv/nope' is not a recordable topic"):
        parse_selection('hsv/nope', '', False)
