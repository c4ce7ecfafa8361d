"""Rebuild a readable bag from whatever complete data a broken one holds.

``hsv-bag-recover BAG [--out NEW]``, what ``ros2 bag reindex`` and ``mcap recover`` give: a bag
whose writer was killed (SIGKILL, a power cut) has no summary and maybe no final metadata; a bag
with corrupt bytes has chunks whose CRC fails. The MCAP file is scanned from its start
(:func:`hsv_bag.mcap_recover.scan`): every chunk whose CRC checks out is kept, a corrupt region is
skipped up to the next intact chunk, and a new, closed bag with a rebuilt ``metadata.yaml``
(custom data from the bag's own MCAP metadata record; a new ``rosbag2`` record of what the new
file holds in place of the old ones) is written to ``NEW`` (default
``<BAG>-recovered``). The original is never changed. Exit codes: 0 recovered, 2 nothing to
recover or a usage error (one line on stderr).
"""
from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import yaml

from hsv_bag.mcap_format import McapError
from hsv_bag.mcap_recover import rewrite, scan
from hsv_bag.rosbag2 import (
    CUSTOM_METADATA,
    MCAP_NAME,
    METADATA_NAME,
    ROSBAG2_METADATA,
    BagError,
    BagTopic,
    metadata_info,
    metadata_yaml,
    read_metadata,
    rosbag2_record,
    write_atomic,
)
from hsv_msgs_py import topics as T
from hsv_msgs_py.status import ArgumentParser, console_entry


@dataclasses.dataclass(frozen=True)
class Recovered:
    path: Path
    chunks: int
    messages: int
    dropped: tuple[str, ...]
    start_ns: int
    end_ns: int


def recover(path: Path | str, out: Path | str | None = None) -> Recovered:
    """Rebuild a closed bag from every intact chunk of ``path`` into ``out`` (default
    ``<bag>-recovered``); the original is left untouched."""
    p = Path(path)
    bag = p.parent if p.is_file() else (p / 'bag' if (p / 'bag').is_dir() else p)
    source = bag / MCAP_NAME
    if not source.is_file():
        candidates = sorted(bag.glob('*.mcap'))
        if not candidates:
            raise BagError(f'{bag} holds no MCAP file to recover')
        source = candidates[0]
    target = Path(out) if out is not None else bag.with_name(bag.name + '-recovered')
    if target.exists():
        raise BagError(f'{target} exists already: choose another --out (nothing is overwritten)')
    try:
        found = scan(source)
    except McapError as exc:
        raise BagError(str(exc)) from None
    custom = dict(next((items for name, items in found.metadata if name == CUSTOM_METADATA), {}))
    try:
        old = read_metadata(bag)
        custom.update({str(k): str(v) for k, v in (old.get('custom_data') or {}).items()})
        qos = {t['topic_metadata']['name']: t['topic_metadata'].get('offered_qos_profiles', [])
               for t in old.get('topics_with_message_count', [])}
    except (BagError, KeyError, TypeError):
        qos = {}
    target.mkdir(parents=True)
    writer = rewrite(found, target / MCAP_NAME, 'zstd', drop_metadata=(ROSBAG2_METADATA,),
                     close=False)
    schemas = {s.id: s.name for s in found.schemas}
    topics = []
    for c in found.channels:
        q = qos.get(c.topic)
        if q is None:
            try:
                q = yaml.safe_load(c.metadata.get('offered_qos_profiles', '')) or []
            except yaml.YAMLError:
                q = []
        topics.append(BagTopic(c.topic, schemas.get(c.schema_id, '?'), q))
    counts = [writer.channel_count(c.id) for c in found.channels]
    custom['hsv.recovered_from'] = str(source)
    writer.close([rosbag2_record(metadata_info(topics, counts, writer.start_time_ns,
                                               writer.end_time_ns, custom))])
    write_atomic(target / METADATA_NAME,
                 metadata_yaml(topics, counts, writer.start_time_ns, writer.end_time_ns, custom,
                               'zstd'))
    return Recovered(target, len(found.chunks), int(sum(counts)), tuple(found.dropped),
                     writer.start_time_ns, writer.end_time_ns)


def main(argv: list[str] | None = None) -> int:
    ap = ArgumentParser(prog='hsv-bag-recover', description=__doc__.split('\n\n')[0])
    ap.add_argument('bag', metavar='BAG', help='bag directory, run directory or .mcap file')
    ap.add_argument('--out', default=None, metavar='NEW',
                    help='the recovered bag directory (default: BAG-recovered; must not exist)')
    args = ap.parse_args(argv)
    try:
        r = recover(args.bag, args.out)
    except (BagError, OSError) as exc:
        print(f'hsv-bag-recover: error: {exc}', file=sys.stderr)
        return 2
    span = (f't = {r.start_ns / T.NS_PER_S:.2f} .. {r.end_ns / T.NS_PER_S:.2f} s' if r.messages
            else 'no messages')
    print(f'hsv-bag-recover: {r.path}: {r.chunks} intact chunks, {r.messages} messages, {span}')
    for d in r.dropped:
        print(f'hsv-bag-recover: skipped {d}', file=sys.stderr)
    return 0


cli = console_entry(main)     # the console script; a closed pipe ends it quietly (status)

if __name__ == '__main__':
    cli()
