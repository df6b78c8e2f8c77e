"""
Bags cut short (issue 13): MCAP files without footer and summary, read as a stream.

A real input bag is written with several chunks and cut at byte offsets inside each
part of the file. What must be recovered is found independently of the reader: the
test walks the file's top-level records itself (opcode, uint64 length) to find the
chunks that end before the cut, and takes the full bag's samples whose log time is at
most the last complete chunk's ``message_end_time`` (chunks of a bag written in order
do not overlap in time).
"""

import os
import shutil
import struct
import warnings

import numpy as np
import pytest

from ros_harness import SMALL
from tirecav_core.errors import InputError, TirecavWarning
from tirecav_ros import bags
from tirecav_ros.cli import main

#: 10000 samples x 3 topics: about 2.7 MB, so three chunks (closed past 1 MiB).
N = 10000
RATE_HZ = 2000.0
_OP_CHUNK, _OP_FOOTER = 0x06, 0x02


@pytest.fixture(scope='module')
def full_bag(tmp_path_factory):
    """Write the reference bag; return (directory, mcap path, its inputs, chunk ends)."""
    root = tmp_path_factory.mktemp('truncated')
    path = str(root / 'full')
    t = np.arange(N) / RATE_HZ
    stamps = (t * 1e9).round().astype(np.int64) + 1_000_000_000
    rng = np.random.default_rng(13)
    road = 1e-3 * np.sin(2 * np.pi * 30.0 * t) + 1e-4 * rng.standard_normal(N)
    hub = 1e-4 * np.cos(2 * np.pi * 3.0 * t)
    angle = 50.0 * t
    bags.write_input_bag(path, stamps, road, hub=hub, wheel_angle=angle)
    mcap = os.path.join(path, 'full.mcap')
    return path, mcap, bags.read_inputs(path), chunk_ends(mcap)


def chunk_ends(mcap):
    """Return ``[(end offset, message_end_time)]`` of every chunk, from the framing."""
    data = open(mcap, 'rb').read()
    pos, out = 8, []
    while pos + 9 <= len(data):
        op, length = struct.unpack_from('<BQ', data, pos)
        if op == _OP_CHUNK:
            (end_time,) = struct.unpack_from('<Q', data, pos + 9 + 8)
            out.append((pos + 9 + length, end_time))
        if op == _OP_FOOTER:
            break
        pos += 9 + length
    return out


def cut_copy(full_bag, tmp_path, offset, metadata=True):
    """Return a bag directory whose MCAP file holds the first ``offset`` bytes."""
    path, mcap, _, _ = full_bag
    out = tmp_path / f'cut{offset}'
    out.mkdir()
    if metadata:
        shutil.copy(os.path.join(path, 'metadata.yaml'), out / 'metadata.yaml')
    with open(mcap, 'rb') as f:
        (out / 'full.mcap').write_bytes(f.read(offset))
    return str(out)


def test_the_reference_bag_has_three_chunks(full_bag):
    """The cut points below need a bag of several chunks."""
    assert len(full_bag[3]) == 3


# Fractions of the way through the 2nd and 3rd chunk, and just before the end (inside
# the summary, after the last chunk).
@pytest.mark.parametrize('where', [('chunk', 1, 0.5), ('chunk', 2, 0.1), ('chunk', 2, 0.9),
                                   ('end', None, 40)],
                         ids=['mid-chunk-2', 'early-chunk-3', 'late-chunk-3', 'summary'])
def test_a_cut_bag_is_read_up_to_its_last_complete_chunk(full_bag, tmp_path, where):
    """The samples of the complete chunks come back exactly; the warning says how many."""
    _, mcap, full, ends = full_bag
    size = os.path.getsize(mcap)
    kind, k, frac = where
    if kind == 'chunk':
        offset = int(ends[k - 1][0] + frac * (ends[k][0] - ends[k - 1][0]))
    else:
        offset = size - frac
    complete = [end_time for end, end_time in ends if end <= offset]
    keep = full.log_ns <= complete[-1]
    path = cut_copy(full_bag, tmp_path, offset)
    with pytest.warns(TirecavWarning, match=f'recovered {3 * keep.sum()} complete messages'
                      f' up to log time {complete[-1] / 1e9:.6f} s') as record:
        got = bags.read_inputs(path)
    assert f'of {offset} bytes' in str(record[0].message)
    for field in ('stamp_ns', 'log_ns', 'road', 'hub', 'wheel_angle'):
        np.testing.assert_array_equal(getattr(got, field), getattr(full, field)[keep],
                                      err_msg=field)


def test_a_cut_file_without_metadata_is_found_in_its_directory(full_bag, tmp_path):
    """A recorder killed before it wrote metadata.yaml: the directory's .mcap is read."""
    _, _, full, ends = full_bag
    path = cut_copy(full_bag, tmp_path, ends[1][0] + 10, metadata=False)
    with pytest.warns(TirecavWarning, match='cut short'):
        got = bags.read_inputs(path)
    np.testing.assert_array_equal(got.road, full.road[full.log_ns <= ends[1][1]])


@pytest.mark.parametrize('offset', [0, 5, 8, 200, 500_000],
                         ids=['empty', 'inside-magic', 'magic-only', 'header', 'chunk-1'])
def test_a_file_cut_inside_its_first_chunk_is_refused(full_bag, tmp_path, offset):
    """No complete message: a clear InputError naming the bag, no warning."""
    path = cut_copy(full_bag, tmp_path, offset)
    with warnings.catch_warnings():
        warnings.simplefilter('error', TirecavWarning)
        with pytest.raises(InputError, match=f'{os.path.basename(path)}: '):
            bags.read_inputs(path)


def test_the_cli_refuses_a_file_cut_in_its_first_chunk_in_one_line(full_bag, tmp_path,
                                                                   capsys):
    """``tirecav replay`` on it: exit status 2, one line saying there is no message."""
    path = cut_copy(full_bag, tmp_path, 500_000)
    assert main(['replay', path, '--out', str(tmp_path / 'out')]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'no complete message' in err[0] and 'first chunk' in err[0]


def test_replay_of_a_cut_bag_answers_every_recovered_sample(full_bag, tmp_path, capsys):
    """
    ``tirecav replay`` of a bag cut in its 3rd chunk: one warning, a wrench per sample.

    The output bag holds one wrench per recovered road sample, stamped like it, and the
    recovered inputs copied.
    """
    _, _, full, ends = full_bag
    path = cut_copy(full_bag, tmp_path, (ends[1][0] + ends[2][0]) // 2)
    keep = full.log_ns <= ends[1][1]
    out = str(tmp_path / 'out')
    small = [a for k, v in SMALL.items() for a in ('-p', f'{k}:={v}')]
    assert main(['replay', path, '--out', out, *small]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'warning' in err[0] and 'cut short' in err[0], err
    stamps, wrench, _ = bags.read_wrenches(out)
    assert np.all(np.isfinite(wrench))
    np.testing.assert_array_equal(stamps, full.stamp_ns[keep])
    assert bags.read_inputs(out).road.tolist() == full.road[keep].tolist()
