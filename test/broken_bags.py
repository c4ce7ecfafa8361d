"""Broken copies of a good run bag, shared by the bag-tool tests (test only)."""
import shutil

# kind -> text every tool's one-line error must contain
BROKEN_KINDS = {'truncated': 'not a readable rosbag2 bag', 'no_metadata': 'no metadata.yaml',
                'garbage': 'not a readable rosbag2 bag'}


def broken_copy(kind, good_bag, path):
    """Copy ``good_bag`` to ``path`` and break it; returns (path, expected error text)."""
    shutil.copytree(good_bag, path)
    (mcap,) = path.glob('*.mcap')
    if kind == 'truncated':
        mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    elif kind == 'no_metadata':
        (path / 'metadata.yaml').unlink()
    elif kind == 'garbage':
        mcap.write_bytes(bytes(range(256)) * 20)
    else:
        raise ValueError(kind)
    return path, BROKEN_KINDS[kind]
