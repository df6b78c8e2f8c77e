"""
One bag of ``tirecav fleet replay``: the task a worker runs, its record, its summary row.

A task replays one bag through :func:`tirecav_ros.cli.cmd_replay.replay`, the code path
of ``tirecav replay``, into ``DIR/<name>/`` (``<name>``: the bag directory's name, or the
``.mcap`` file's without the extension), so that directory is byte for byte what
``tirecav replay BAG --out DIR/<name>`` writes. The worker reads the bag where it is and
writes the output bag where ``DIR`` is; only the summary rows travel back.

**Complete.** After the output bag is in place (written to a temporary directory and
renamed, :class:`tirecav_ros.mcap_writer.BagWriter`) the task writes ``DIR/<name>.json``
(temporary file + rename): the input's fingerprint (path, and the size and modification
time [ns] of each of its files), the digest of the replay options (with the content of
``--config``), the package version, the output's file sizes and the summary rows. A bag
is *complete* when that record exists, all four match, and the output's files have the
recorded sizes; a later run returns the recorded rows without replaying it. Anything
else (no record, a record of other options or of a changed bag, a half-written output
left by a worker that died) is replayed from scratch: the task first removes the
bag's output, record and temporary directories. Size and modification time are what
``make`` and ``rsync`` compare; a bag rewritten in place with the same size within the
file system's time resolution is not noticed.

**Summary row** (one per bag and wheel; :data:`COLUMNS`):

``samples``
    road messages of the wheel; ``rejected`` of them gave no wrench (non-finite, stamp
    not increasing), ``loss_of_contact`` were integrated with the patch just touching.
``fz_rms_n``
    RMS of F_z over the published wrenches [N] (the perturbation about the preload).
``cavity_band_db``, ``cavity_peak_hz``
    The cavity band is the window of the design studies, +-15 % of f_010, the (0,1,0)
    frequency of the rigid cavity of the wheel's configuration
    (:func:`tirecav_core.studies.window`, 186.8-252.7 Hz for the default tire). The
    PSD of F_z is Welch's (:func:`tirecav_ros.analysis.welch_psd`: Hann, segments of the
    largest power of two <= N / 4 and <= 4096 samples, 50 % overlap, mean removed) at
    the rate ``(N - 1) / (t_N - t_1)`` of the published samples; the level is that PSD
    integrated over the band, ``10 log10(P / 1 N^2)`` [dB re 1 N]
    (:func:`tirecav_ros.analysis.band_power_db`), and the peak is the PSD bin of the
    largest value in the band [Hz]. Both are NaN when the band does not lie below the
    Nyquist frequency or fewer than 8 wrenches were published.
``status``
    ``ok``; ``rejected``: the output is written but more than ``--max-rejected`` of the
    samples were rejected (``tirecav replay`` exits 1 then); ``failed``: no output, the
    reason in ``error``.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import re
import shutil
import tempfile
from typing import Any, Dict, List, Optional, Sequence

import numpy as np

from tirecav_core.errors import InputError, TirecavError

#: Columns of ``summary.csv``, in order.
COLUMNS = ('bag', 'wheel', 'status', 'samples', 'rejected', 'loss_of_contact', 'fz_rms_n',
           'cavity_band_db', 'cavity_peak_hz', 'error')
#: Row status of a replay whose output is written and within ``--max-rejected``.
OK = 'ok'
#: Row status of a replay whose output is written but which rejected too many samples.
REJECTED = 'rejected'
#: Row status of a bag that gave no output.
FAILED = 'failed'
#: Version of the record layout: a record of another layout is not complete.
RECORD_VERSION = 1
#: The replay options a record depends on (see :func:`options_digest`).
OPTION_NAMES = ('case', 'namespace', 'remap', 'wheels', 'stamps', 'max_rejected',
                'config', 'params')


def bag_name(path: str) -> str:
    """Return the name of a bag's outputs: its directory's name, or its file's stem."""
    base = os.path.basename(os.path.normpath(path))
    return base[:-len('.mcap')] if base.endswith('.mcap') else base


def fingerprint(path: str) -> Dict[str, Any]:
    """
    Return the identity of an input bag: its real path and each file's size and mtime.

    Raises
    ------
    InputError
        The bag does not exist.

    """
    real = os.path.realpath(path)
    if os.path.isdir(real):
        names = sorted(n for n in os.listdir(real) if os.path.isfile(os.path.join(real, n)))
        files = [os.path.join(real, n) for n in names]
    elif os.path.isfile(real):
        files = [real]
    else:
        raise InputError(f'{path}: no such bag (directory or .mcap file)')
    stats = []
    for f in files:
        st = os.stat(f)
        stats.append([os.path.relpath(f, real) if f != real else os.path.basename(f),
                      st.st_size, st.st_mtime_ns])
    return {'path': real, 'files': stats}


def options_digest(options: Dict[str, Any]) -> str:
    """Return the SHA-256 of the replay options and of the ``--config`` file's content."""
    h = hashlib.sha256()
    h.update(json.dumps({k: options.get(k) for k in OPTION_NAMES}, sort_keys=True).encode())
    if options.get('config'):
        try:
            with open(options['config'], 'rb') as f:
                h.update(f.read())
        except OSError as exc:
            raise InputError(f'--config {options["config"]}: {exc.strerror}') from None
    return h.hexdigest()


def _version() -> str:
    from tirecav_ros.cli import version
    return version()


def _output_sizes(path: str) -> Dict[str, int]:
    return {n: os.path.getsize(os.path.join(path, n)) for n in sorted(os.listdir(path))}


def _read_record(path: str) -> Optional[dict]:
    try:
        with open(path, encoding='utf-8') as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


def _write_record(path: str, record: dict) -> None:
    """Write the record atomically: a temporary file in the same directory, renamed."""
    fd, tmp = tempfile.mkstemp(prefix='.' + os.path.basename(path) + '.', suffix='.partial',
                               dir=os.path.dirname(path))
    try:
        with os.fdopen(fd, 'w', encoding='utf-8') as f:
            json.dump(record, f, indent=1)
            f.write('\n')
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def _remove_leftovers(out_dir: str, name: str) -> None:
    """Remove a bag's output, record and temporary files left by an earlier attempt."""
    # The temporaries of the bag writer and of the record: '.NAME.' or '.NAME.json.', the
    # eight characters of tempfile, '.partial' (not those of a bag named NAME.other).
    temporary = re.compile(rf'\.{re.escape(name)}(\.json)?\.[a-z0-9_]{{8}}\.partial')
    for entry in os.listdir(out_dir):
        if entry in (name, name + '.json') or temporary.fullmatch(entry):
            path = os.path.join(out_dir, entry)
            if os.path.isdir(path) and not os.path.islink(path):
                shutil.rmtree(path, ignore_errors=True)
            else:
                try:
                    os.unlink(path)
                except FileNotFoundError:
                    pass


def complete_rows(bag: str, out_dir: str, options: Dict[str, Any]) -> Optional[list]:
    """Return the recorded rows of a bag whose output is complete (see above), or None."""
    name = bag_name(bag)
    record = _read_record(os.path.join(out_dir, name + '.json'))
    output = os.path.join(out_dir, name)
    if not record or record.get('record_version') != RECORD_VERSION:
        return None
    try:
        same = (record.get('input') == fingerprint(bag)
                and record.get('options') == options_digest(options)
                and record.get('version') == _version()
                and os.path.isdir(output) and record.get('output') == _output_sizes(output))
    except (InputError, OSError):
        return None
    return record.get('rows') if same else None


def cavity_band_features(t_s, fz, config) -> tuple:
    """
    Return (level [dB re 1 N], peak frequency [Hz]) of F_z in the cavity band.

    Parameters
    ----------
    t_s : ndarray, shape (N,)
        Times of the published samples [s], increasing.
    fz : ndarray, shape (N,)
        F_z of those samples [N].
    config : ModelConfig
        The wheel's configuration (its f_010 sets the band).

    """
    from tirecav_core.studies import cavity_frequency, window
    from tirecav_ros.analysis import band_power_db, welch_psd
    if fz.size < 8 or t_s[-1] <= t_s[0]:
        return math.nan, math.nan
    fs = (t_s.size - 1) / (t_s[-1] - t_s[0])
    lo, hi = window(cavity_frequency(config))
    if hi >= fs / 2:
        return math.nan, math.nan
    f, pxx, _ = welch_psd(fz, fs)
    inside = np.flatnonzero((f >= lo) & (f <= hi))
    if inside.size == 0:
        return math.nan, math.nan
    peak = float(f[inside[int(np.argmax(pxx[inside]))]])
    return band_power_db(f, pxx, (lo, hi)), peak


def _rows(name: str, results, max_rejected: float) -> List[dict]:
    rows = []
    for label, inputs, status, wrench, accepted, _, _, config in results:
        fz = wrench[accepted, 2]
        t = inputs.time_s()[accepted]
        rejected = int((~accepted).sum())
        level, peak = cavity_band_features(t, fz, config)
        share = rejected / max(1, accepted.size)
        rows.append({
            'bag': name, 'wheel': label, 'status': REJECTED if share > max_rejected else OK,
            'samples': int(accepted.size), 'rejected': rejected,
            'loss_of_contact': int(np.count_nonzero(status == 'loss_of_contact')),
            'fz_rms_n': float(np.sqrt(np.mean(fz ** 2))) if fz.size else math.nan,
            'cavity_band_db': level, 'cavity_peak_hz': peak, 'error': ''})
    return rows


def failed_row(name: str, error: str) -> dict:
    """Return the summary row of a bag that gave no output."""
    row = dict.fromkeys(COLUMNS, '')
    row.update(bag=name, status=FAILED, error=' '.join(str(error).split()))
    return row


def replay_task(bag: str, out_dir: str, options: Dict[str, Any]) -> dict:
    """
    Replay one bag into ``out_dir/<name>/`` unless its output is complete (a task).

    Parameters
    ----------
    bag : str
        Input bag (directory or ``.mcap`` file), as the worker sees it.
    out_dir : str
        The fleet's output directory, as the worker sees it.
    options : dict
        The replay options (:data:`OPTION_NAMES`, as ``tirecav replay`` parses them).

    Returns
    -------
    dict
        ``rows`` (the summary rows), ``skipped`` (the output was complete already) and
        ``worker`` (the worker's address, ``local`` in this process).

    """
    from tirecav_ros.cli import cmd_replay
    from tirecav_ros.fleet.cluster import worker_name

    name = bag_name(bag)
    out = {'worker': worker_name(), 'skipped': False}
    try:
        rows = complete_rows(bag, out_dir, options)
        if rows is not None:
            return dict(out, rows=rows, skipped=True)
        source = fingerprint(bag)
        digest = options_digest(options)
        target = os.path.join(out_dir, name)
        real = os.path.realpath(bag)
        if os.path.realpath(target) in (real, os.path.dirname(real)):
            raise InputError(f'{bag}: its output {target} would replace the input; '
                             'choose another --out')
        os.makedirs(out_dir, exist_ok=True)
        _remove_leftovers(out_dir, name)
        args = argparse.Namespace(bag=bag, out=target, csv=None, plot=None, quiet=True,
                                  **{k: options[k] for k in OPTION_NAMES})
        results, _, _ = cmd_replay.replay(args)
        rows = _rows(name, results, args.max_rejected)
        _write_record(os.path.join(out_dir, name + '.json'), {
            'record_version': RECORD_VERSION, 'bag': bag, 'input': source,
            'options': digest, 'version': _version(), 'output': _output_sizes(target),
            'rows': rows})
    except (TirecavError, OSError) as exc:
        text = f'{exc.strerror}: {exc.filename}' if isinstance(exc, OSError) \
            and exc.strerror else str(exc)
        return dict(out, rows=[failed_row(name, text)])
    return dict(out, rows=rows)


def duplicate_names(bags: Sequence[str]) -> Optional[str]:
    """Return a message naming two bags whose outputs would share a name, or None."""
    seen: Dict[str, str] = {}
    for bag in bags:
        name = bag_name(bag)
        if name in seen:
            return f'{seen[name]} and {bag} both write {name}/: give bags of distinct names'
        seen[name] = bag
    return None
