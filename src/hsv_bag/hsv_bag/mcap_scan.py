"""The compiled record scanner: a chunk's Message records as arrays, no Python object each.

The fast path of :meth:`hsv_bag.mcap_reader.McapReader.message_arrays` (and so of
:func:`hsv_bag.runbag.load_run`): one pass of :func:`scan_messages` over a chunk's
uncompressed records finds every Message record's channel, log time and payload, and
:func:`chunk_messages` cuts the payloads out per channel with one numpy gather. Record layout
in :mod:`hsv_bag.mcap_format`.
"""
from __future__ import annotations

import numpy as np

from hsv_bag.mcap_format import KNOWN_OPS, MESSAGE_FIXED, OP_MESSAGE, McapError
from hsv_msgs_py.kernels import njit


@njit
def scan_messages(buf, known_ops):
    """The Message records of one chunk's uncompressed records ``buf`` (uint8): (channel ids,
    log times, payload starts, payload sizes, bad) where ``bad`` is the byte of the first
    malformed record (-1: none). Record layout: opcode u8, length u64, body."""
    n = buf.shape[0]
    cap = n // (9 + MESSAGE_FIXED) + 1
    cids = np.empty(cap, np.int64)
    logs = np.empty(cap, np.int64)
    starts = np.empty(cap, np.int64)
    sizes = np.empty(cap, np.int64)
    m, pos = 0, 0
    while pos < n:
        if pos + 9 > n:
            return cids[:m], logs[:m], starts[:m], sizes[:m], pos
        op = buf[pos]
        length = 0
        for b in range(8):
            length |= np.int64(buf[pos + 1 + b]) << (8 * b)
        if not known_ops[op] or length < 0 or pos + 9 + length > n:
            return cids[:m], logs[:m], starts[:m], sizes[:m], pos
        if op == OP_MESSAGE:
            if length < MESSAGE_FIXED:
                return cids[:m], logs[:m], starts[:m], sizes[:m], pos
            body = pos + 9
            cids[m] = np.int64(buf[body]) | (np.int64(buf[body + 1]) << 8)
            t = 0
            for b in range(8):
                t |= np.int64(buf[body + 6 + b]) << (8 * b)
            logs[m], starts[m], sizes[m] = t, body + MESSAGE_FIXED, length - MESSAGE_FIXED
            m += 1
        pos += 9 + length
    return cids[:m], logs[:m], starts[:m], sizes[:m], -1


KNOWN_OPCODES = np.zeros(256, dtype=np.bool_)   # KNOWN_OPS as a table for the kernel
KNOWN_OPCODES[list(KNOWN_OPS)] = True


def chunk_messages(records: bytes, channel_ids: set[int] | None, where: str
                   ) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """{channel: (log times, payloads)} of one chunk's records (see McapReader.message_arrays)."""
    buf = np.frombuffer(records, dtype=np.uint8)
    cids, logs, starts, sizes, bad = scan_messages(buf, KNOWN_OPCODES)
    if bad >= 0:
        raise McapError(f'{where}: malformed record at byte {bad}')
    out = {}
    for cid in np.unique(cids):
        if channel_ids is not None and int(cid) not in channel_ids:
            continue
        sel = cids == cid
        st, sz = starts[sel], sizes[sel]
        if sz.size and np.all(sz == sz[0]):
            blocks = buf[st[:, None] + np.arange(sz[0], dtype=np.int64)]
        else:
            blocks = np.empty(len(st), dtype=object)
            blocks[:] = [records[a:a + b] for a, b in zip(st.tolist(), sz.tolist())]
        out[int(cid)] = (logs[sel], blocks)
    return out

