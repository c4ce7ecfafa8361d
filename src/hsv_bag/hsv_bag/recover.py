"""Rebuild a readable bag from whatever complete data a broken one holds.

``hsv-bag-recover BAG [--out NEW]``, what ``ros2 bag reindex`` and ``mcap recover`` give: a bag
whose writer was killed (SIGKILL, a power cut) has no summary and maybe no final metadata; a bag
with corrupt bytes has chunks whose CRC fails. The MCAP file is scanned from its start
(:func:`hsv_bag.mcap.scan`): every chunk whose CRC checks out is kept, a corrupt region is
skipped up to the next intact chunk, and a new, closed bag with a rebuilt ``metadata.yaml``
(custom data from the bag's own MCAP metadata record) is written to ``NEW`` (default
``<BAG>-recovered``). The original is never changed. Exit codes: 0 recovered, 2 nothing to
recover or a usage error (one line on stderr).
"""
from __future__ import annotations

import sys

from hsv_bag.rosbag2 import BagError, recover
from hsv_msgs_py import topics as T
from hsv_msgs_py.status import ArgumentParser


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


if __name__ == '__main__':
    sys.exit(main())
