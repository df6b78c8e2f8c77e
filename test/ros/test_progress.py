"""
Progress bars of the long commands (issue 13): on a terminal only, never with --quiet.

The console script runs as a user runs it, its standard error on a pseudo-terminal
(the ``pty`` module) or on a pipe; its standard output is a pipe in both cases, so the
results never carry a bar.
"""

import fcntl
import os
import pty
import struct
import subprocess
import termios

import pytest

from ros_harness import SMALL
from tirecav_cli import EXE, ROOT

SMALL_ARGS = [a for k, v in SMALL.items() for a in ('-p', f'{k}:={v}')]


def run_on(stderr_kind, args, timeout=300):
    """Run ``tirecav ARGS`` with standard error on a pty or a pipe; return (out, err)."""
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', MPLBACKEND='Agg',
               COLUMNS='100')
    if stderr_kind == 'pipe':
        proc = subprocess.run([EXE, *args], capture_output=True, env=env, timeout=timeout,
                              cwd=ROOT)
        assert proc.returncode == 0, proc.stderr
        return proc.stdout.decode(), proc.stderr.decode()
    master, slave = pty.openpty()
    # A terminal of 24 rows and 120 columns (a new pty has no size).
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack('HHHH', 24, 120, 0, 0))
    proc = subprocess.Popen([EXE, *args], stdout=subprocess.PIPE, stderr=slave, env=env,
                            cwd=ROOT)
    os.close(slave)
    chunks = []
    while True:
        try:
            data = os.read(master, 65536)
        except OSError:                 # EIO: every writer of the terminal has gone
            break
        if not data:
            break
        chunks.append(data)
    os.close(master)
    out = proc.stdout.read().decode()
    assert proc.wait(timeout) == 0, b''.join(chunks)
    return out, b''.join(chunks).decode(errors='replace')


@pytest.fixture(scope='module')
def road_bag(tmp_path_factory):
    """Write a one-second input bag with ``tirecav road``; return its path."""
    path = str(tmp_path_factory.mktemp('progress') / 'road')
    run_on('pipe', ['road', '--iso-class', 'B', '--speed-kmh', '50', '--duration', '1',
                    '--rate-hz', '2000', '--out', path])
    return path


def commands(tmp_path, road_bag):
    return {
        'road': (['road', '--iso-class', 'C', '--speed-kmh', '60', '--duration', '1',
                  '--rate-hz', '2000', '--out', str(tmp_path / 'bag')],
                 ['profile', 'hub', 'bag'], 'wrote'),
        'replay': (['replay', road_bag, '--out', str(tmp_path / 'out'), *SMALL_ARGS],
                   ['read', 'model /road_height', 'run /road_height', 'write'], 'wrote'),
    }


@pytest.mark.parametrize('command', ['road', 'replay'])
def test_a_terminal_shows_every_stage(tmp_path, road_bag, command):
    """On a pty: the bar names each stage and counts them; stdout has only the results."""
    args, stages, result = commands(tmp_path, road_bag)[command]
    out, err = run_on('pty', args)
    for k, stage in enumerate(stages):
        assert f'tirecav {command}: {stage}: {k}/{len(stages)} stages' in err, err
    assert result in out and 'stages' not in out


@pytest.mark.parametrize('command', ['road', 'replay'])
def test_a_pipe_or_quiet_shows_none(tmp_path, road_bag, command):
    """On a pipe nothing is written to stderr; on a pty with --quiet neither."""
    args, _, result = commands(tmp_path, road_bag)[command]
    out, err = run_on('pipe', args)
    assert err == '' and result in out
    quiet = [a.replace(str(tmp_path / 'bag'), str(tmp_path / 'bag2'))
             .replace(str(tmp_path / 'out'), str(tmp_path / 'out2')) for a in args]
    out, err = run_on('pty', [*quiet, '--quiet'])
    assert 'stages' not in err and err.strip() == '' and result in out


def test_study_and_report_accept_quiet():
    """``--quiet`` is an option of study and report too (argparse would refuse it)."""
    for command in ('study', 'report'):
        proc = subprocess.run([EXE, command, '--help'], capture_output=True, text=True,
                              cwd=ROOT, timeout=60)
        assert proc.returncode == 0 and '--quiet' in proc.stdout
