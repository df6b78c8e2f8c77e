"""
Tests of ``tirecav fleet``: bags and design points as tasks of a real Dask cluster.

A scheduler and two workers (each with its nanny) run as processes of this test module,
on 127.0.0.1 only, without dashboards; the commands run as a user runs them (the console
script, ``--scheduler ADDRESS``); every result is compared with the serial reference
(``--workers 0``: every task in the test process), byte for byte for the bags.
"""

import filecmp
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from ros_harness import SMALL, write_params
from tirecav_cli import run_tirecav

from tirecav_ros import bags
from tirecav_ros.cli import main

pytestmark = pytest.mark.slow

#: Bags of the fleet: short ISO class C roads (1 s at 1 kHz, a replay of about a second
#: with the coarse SMALL model: the kill test needs tasks that last while it watches).
SEEDS = tuple(range(1, 7))
#: Seconds allowed for the cluster to come up and for a run (a loaded 2-core machine).
TIMEOUT_S = 120.0
DASK = os.path.join(os.path.dirname(sys.executable), 'dask')


@pytest.fixture(scope='module')
def small(tmp_path_factory):
    """Return the SMALL parameters file (every wheel)."""
    return write_params(str(tmp_path_factory.mktemp('params') / 'small.yaml'), SMALL)


@pytest.fixture(scope='module')
def fleet_bags(tmp_path_factory):
    """Return the input bags: roads of six seeds, then a bag without a road topic."""
    root = tmp_path_factory.mktemp('bags')
    paths = []
    for seed in SEEDS:
        path = root / f'road{seed}'
        assert main(['road', '--iso-class', 'C', '--speed-kmh', '72', '--duration', '1',
                     '--rate-hz', '1000', '--seed', str(seed), '--hub-follow-hz', '12',
                     '--quiet', '--out', str(path)]) == 0
        paths.append(str(path))
    from rosbags.rosbag2 import StoragePlugin, Writer
    hub_only = root / 'hub_only'
    w = Writer(hub_only, version=9, storage_plugin=StoragePlugin.MCAP)
    w.open()
    c = w.add_connection('/' + bags.HUB_TOPIC, bags.VECTOR3_STAMPED,
                         typestore=bags.typestore())
    rows = bags.encode_point_stamped(np.arange(5), np.zeros((5, 3)))
    for i in range(5):
        w.write(c, i, rows[i].tobytes())
    w.close()
    return paths + [str(hub_only)]


@pytest.fixture(scope='module')
def serial(fleet_bags, small, tmp_path_factory):
    """Return the output directory of the serial reference run (in this process)."""
    out = tmp_path_factory.mktemp('serial') / 'fleet'
    missing = str(out.parent / 'no_such_bag')
    rc = main(['fleet', 'replay', *fleet_bags, missing, '--out', str(out), '--config', small,
               '--workers', '0', '--quiet'])
    assert rc == 1                   # two bags fail
    return out


def _env(tmp):
    return dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', OMP_NUM_THREADS='1',
                OPENBLAS_NUM_THREADS='1', MPLBACKEND='Agg', ROS_HOME=str(tmp / 'ros'),
                TIRECAV_VARIANT_CACHE=str(tmp / 'variants'))


@pytest.fixture(scope='module')
def cluster(tmp_path_factory):
    """Yield (address, client, log directory) of a scheduler and two workers (processes)."""
    from distributed import Client
    tmp = tmp_path_factory.mktemp('cluster')
    env = _env(tmp)
    procs = []
    logs = []

    def start(argv, name):
        log = open(tmp / f'{name}.log', 'w')
        logs.append(log)
        procs.append(subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, env=env,
                                      cwd=str(tmp)))
    sched_file = tmp / 'scheduler.json'
    # --dashboard-address: the HTTP server (health, metrics) binds every interface
    # unless told otherwise, even with --no-dashboard.
    loopback = ['--host', '127.0.0.1', '--no-dashboard', '--dashboard-address', '127.0.0.1:0']
    start([DASK, 'scheduler', '--port', '0', *loopback, '--scheduler-file', str(sched_file)],
          'scheduler')
    deadline = time.monotonic() + TIMEOUT_S
    while not sched_file.exists():
        assert time.monotonic() < deadline, (tmp / 'scheduler.log').read_text()
        assert procs[0].poll() is None, (tmp / 'scheduler.log').read_text()
        time.sleep(0.1)
    import json
    address = json.loads(sched_file.read_text())['address']
    assert address.startswith('tcp://127.0.0.1:')
    for k in range(2):
        start([DASK, 'worker', address, '--nthreads', '1', '--nworkers', '1', *loopback,
               '--name', f'w{k}', '--local-directory', str(tmp / f'w{k}')], f'worker{k}')
    client = Client(address, set_as_default=False, timeout=TIMEOUT_S)
    client.wait_for_workers(2, timeout=TIMEOUT_S)
    yield address, client, tmp
    client.shutdown()                   # the scheduler closes the workers and itself
    for p in reversed(procs):
        try:
            p.wait(timeout=30)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
    for log in logs:
        log.close()


def _names(fleet_bags):
    return [os.path.basename(b) for b in fleet_bags]


def _same_tree(a, b):
    """Assert that two directories hold the same files with the same bytes."""
    cmp = filecmp.dircmp(a, b)
    assert sorted(os.listdir(a)) == sorted(os.listdir(b))
    for name in cmp.common_files:
        assert filecmp.cmp(os.path.join(a, name), os.path.join(b, name), shallow=False), name
    for sub in cmp.common_dirs:
        _same_tree(os.path.join(a, sub), os.path.join(b, sub))


def _summary_rows(path, names):
    lines = path.read_text().splitlines()
    return [lines[0]] + [line for line in lines[1:] if line.split(',')[0] in names]


def _assert_equals_serial(out, serial, fleet_bags):
    """Output bags byte-equal to the serial run's, the same summary rows, nothing else."""
    good = [n for n in _names(fleet_bags) if n != 'hub_only']
    for name in good:
        _same_tree(out / name, serial / name)
    names = set(_names(fleet_bags)) | {'no_such_bag'}
    assert (out / 'summary.csv').read_text().splitlines() == \
        _summary_rows(serial / 'summary.csv', names)
    assert set(os.listdir(out)) == {'summary.csv'} | {n for name in good
                                                      for n in (name, name + '.json')}


def test_serial_fleet_writes_what_replay_writes(serial, fleet_bags, small, tmp_path):
    """DIR/<name>/ is byte for byte what `tirecav replay BAG --out DIR/<name>` writes."""
    first = fleet_bags[0]
    name = os.path.basename(first)
    assert main(['replay', first, '--out', str(tmp_path / name), '--config', small,
                 '--quiet']) == 0
    _same_tree(tmp_path / name, serial / name)


def test_summary_has_one_row_per_bag_and_failed_rows(serial, fleet_bags):
    """One row per bag in command-line order; a bag without a road and a missing one fail."""
    import csv
    with open(serial / 'summary.csv', newline='') as f:
        rows = list(csv.DictReader(f))
    assert [r['bag'] for r in rows] == _names(fleet_bags) + ['no_such_bag']
    for r in rows[:len(SEEDS)]:
        assert r['status'] == 'ok' and r['error'] == ''
        assert int(r['samples']) == 1000 and int(r['rejected']) == 0
        # F_z rms of a class C road at 72 km/h with the hub following below 12 Hz: kN.
        assert 100.0 < float(r['fz_rms_n']) < 1e5
        # Welch bins of 1000 / 128 Hz: the peak sits on a bin inside the cavity band.
        assert 180.0 < float(r['cavity_peak_hz']) < 260.0
        assert np.isfinite(float(r['cavity_band_db']))
    hub_only, missing = rows[-2:]
    assert hub_only['status'] == 'failed' and 'road_height' in hub_only['error']
    assert missing['status'] == 'failed' and 'no such bag' in missing['error']


def test_cluster_run_equals_serial(cluster, serial, fleet_bags, small, tmp_path):
    """Through a scheduler and worker processes: the same bags, bytes and summary."""
    address, client, _ = cluster
    client.wait_for_workers(2, timeout=TIMEOUT_S)
    out = tmp_path / 'fleet'
    missing = str(serial.parent / 'no_such_bag')
    fleet_bags = fleet_bags[:2] + fleet_bags[-1:]      # two roads and the bag without one
    r = run_tirecav('fleet', 'replay', *fleet_bags, missing, '--out', str(out), '--config',
                    small, '--scheduler', address, timeout=TIMEOUT_S)
    assert r.returncode == 1, r.stderr
    assert 'Traceback' not in r.stderr
    assert 'failed: hub_only:' in r.stderr and 'failed: no_such_bag:' in r.stderr
    assert f'of {address}' in r.stdout
    _assert_equals_serial(out, serial, fleet_bags)


def test_second_run_skips_complete_bags_only(serial, fleet_bags, small, tmp_path):
    """A run over a finished DIR replays nothing; a changed bag or a lost record is redone."""
    import shutil
    out = tmp_path / 'fleet'
    shutil.copytree(serial, out, copy_function=shutil.copy2)
    good = fleet_bags[:3]
    stamp = {n: os.stat(out / n / f'{n}.mcap').st_mtime_ns for n in _names(good)}
    assert main(['fleet', 'replay', *good, '--out', str(out), '--config', small,
                 '--workers', '0', '--quiet']) == 0
    assert {n: os.stat(out / n / f'{n}.mcap').st_mtime_ns for n in _names(good)} == stamp
    (out / 'road2.json').unlink()                  # as if a worker died before the record
    os.utime(os.path.join(good[2], 'road3.mcap'))  # the bag changed (its mtime)
    assert main(['fleet', 'replay', *good, '--out', str(out), '--config', small,
                 '--workers', '0', '--quiet']) == 0
    after = {n: os.stat(out / n / f'{n}.mcap').st_mtime_ns for n in _names(good)}
    assert after['road1'] == stamp['road1']
    assert after['road2'] != stamp['road2'] and after['road3'] != stamp['road3']
    for name in _names(good):
        _same_tree(out / name, serial / name)


def test_what_a_dead_attempt_left_is_replaced(serial, fleet_bags, small, tmp_path):
    """A half-written temporary and an output without its record are redone; others stay."""
    out = tmp_path / 'fleet'
    (out / '.road1.abcd1234.partial').mkdir(parents=True)   # the bag writer's, cut short
    (out / '.road1.abcd1234.partial' / 'road1.mcap').write_bytes(b'\x89MCAP0\r\n')
    (out / 'road1').mkdir()                                 # renamed, record not written
    (out / 'road1' / 'metadata.yaml').write_text('not a bag')
    other = out / '.road1.v2.abcd1234.partial'              # another bag's, in flight
    other.mkdir()
    assert main(['fleet', 'replay', fleet_bags[0], '--out', str(out), '--config', small,
                 '--workers', '0', '--quiet']) == 0
    _same_tree(out / 'road1', serial / 'road1')
    assert sorted(os.listdir(out)) == ['.road1.v2.abcd1234.partial', 'road1', 'road1.json',
                                       'summary.csv']


def test_worker_killed_mid_run_loses_no_result(cluster, serial, fleet_bags, small, tmp_path):
    """SIGKILL a worker with a task in flight: the run completes, equal to the serial one."""
    address, client, logs = cluster
    client.wait_for_workers(2, timeout=TIMEOUT_S)
    out = tmp_path / 'fleet'
    missing = str(serial.parent / 'no_such_bag')
    from tirecav_cli import EXE, ROOT
    run = subprocess.Popen([EXE, 'fleet', 'replay', *fleet_bags, missing, '--out', str(out),
                            '--config', small, '--scheduler', address],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                           cwd=ROOT, env=_env(tmp_path))
    deadline = time.monotonic() + TIMEOUT_S
    busy = {}
    # Wait until a bag is done and a worker holds a task that is not: kill that worker.
    while True:
        assert run.poll() is None, 'the run ended before a worker could be killed'
        assert time.monotonic() < deadline
        done = out.exists() and any(n.endswith('.json') for n in os.listdir(out))
        busy = {w: keys for w, keys in client.processing().items() if keys}
        if done and busy:
            break
        time.sleep(0.02)
    victim = sorted(busy)[0]
    pid = client.run(os.getpid, workers=[victim])[victim]
    os.kill(pid, signal.SIGKILL)
    stdout, stderr = run.communicate(timeout=TIMEOUT_S)
    assert run.returncode == 1, stderr
    assert 'Traceback' not in stderr
    _assert_equals_serial(out, serial, fleet_bags)
    # The nanny saw its worker die and started another; the cluster has two again.
    killed = f'Worker process {pid} was killed by signal 9'
    assert any(killed in (logs / f'worker{k}.log').read_text() for k in range(2))
    client.wait_for_workers(2, timeout=TIMEOUT_S)
    assert pid not in client.run(os.getpid).values()


#: Two tube lengths at one load (three models with the baseline, one structural block),
#: on a grid just covering the cavity window of the SMALL tire (f_010 = 219.8 Hz,
#: +-15 %: 186.8-252.7 Hz).
GRID = ('--grid', 'controls.secondary_cavities.length=0.34:0.39:2',
        '--grid', 'contact.static_load=4000:4000:1', '--fmin', '185', '--fmax', '255',
        '--df', '1')


def test_study_on_a_cluster_equals_serial(cluster, small, tmp_path):
    """A grid product through the cluster: the same table; shared parts once per worker."""
    address, client, _ = cluster
    client.wait_for_workers(2, timeout=TIMEOUT_S)
    ref = tmp_path / 'serial'
    assert main(['fleet', 'study', *GRID, '--config', small, '--out', str(ref),
                 '--workers', '0', '--quiet']) == 0
    r = run_tirecav('fleet', 'study', *GRID, '--config', small, '--out',
                    str(tmp_path / 'cluster'), '--scheduler', address, timeout=TIMEOUT_S)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / 'cluster' / 'study.csv').read_text() == \
        (ref / 'study.csv').read_text()
    assert (tmp_path / 'cluster' / 'study.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    lines = (ref / 'study.csv').read_text().splitlines()
    assert lines[0].split(',')[:2] == ['controls.secondary_cavities.length',
                                       'contact.static_load']
    assert len(lines) == 1 + 2
    import re
    m = re.search(r'built (\d+) times for (\d+) distinct on (\d+) worker', r.stdout)
    assert m, r.stdout
    built, distinct, workers = map(int, m.groups())
    # One load: one structural block, built at most once by each worker.
    assert distinct == 1 and workers <= 2 and built <= distinct * workers


def test_study_reduction_is_against_the_controls_off(small, tmp_path):
    """The tubes lower the cavity peak: reduction = baseline level - point level [dB]."""
    import csv
    assert main(['fleet', 'study', '--grid', 'controls.secondary_cavities.length=0.36:0.36:1',
                 '--config', small, '--out', str(tmp_path), '--workers', '0',
                 '--quiet']) == 0
    with open(tmp_path / 'study.csv', newline='') as f:
        (row,) = list(csv.DictReader(f))
    from tirecav_core.parameters import ModelConfig
    from tirecav_core.sweeps import point_features
    cfg = ModelConfig.from_params(SMALL).with_values(
        {'controls.secondary_cavities.enabled': False})
    base = point_features(cfg, 'deformed', np.arange(150.0, 300.0 + 1e-9, 0.5))
    # The CSV holds 10 significant digits.
    np.testing.assert_allclose(float(row['fz_reduction_db']),
                               base['fz_peak_db'] - float(row['fz_peak_db']), rtol=1e-8)
    assert float(row['fz_reduction_db']) > 3.0 and float(row['fx_reduction_db']) > 3.0


def test_progress_bar_counts_bags_on_a_terminal(fleet_bags, small, tmp_path):
    """On a terminal the bar counts the finished bags; on a pipe it never shows."""
    from test_progress import run_on
    args = ['fleet', 'replay', fleet_bags[0], '--out', str(tmp_path / 'a'), '--config',
            small, '--workers', '0']
    out, err = run_on('pty', args)
    assert '1/1 bags' in err and 'tirecav fleet replay: road1' in err
    assert '1/1 bags' not in out
    out, err = run_on('pipe', args[:3] + ['--out', str(tmp_path / 'b')] + args[5:])
    assert err == ''


@pytest.mark.parametrize('argv,text', [
    (['fleet', 'replay', 'a', '--out', 'x', '--scheduler', 'tcp://127.0.0.1:9'],
     'cannot connect'),
    (['fleet', 'replay', 'a', '--out', 'x', '--scheduler', 'localhost'],
     'expected tcp://HOST:PORT'),
    (['fleet', 'replay', 'one/road', 'two/road', '--out', 'x', '--workers', '0'],
     'both write road/'),
    (['fleet', 'study', '--grid', 'tire.width=0.2:0.1', '--out', 'x', '--workers', '0'],
     'NAME=START:STOP:COUNT'),
    (['fleet', 'study', '--grid', 'no.such=1:2:2', '--out', 'x', '--workers', '0'],
     'is not a parameter'),
], ids=['unreachable-scheduler', 'malformed-address', 'same-names', 'bad-grid',
        'unknown-parameter'])
def test_bad_input_is_one_line_and_exit_2(argv, text, tmp_path, capsys, monkeypatch):
    """Bad options and an unreachable scheduler: one line on stderr, exit status 2."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr('tirecav_ros.fleet.cluster.CONNECT_TIMEOUT_S', 1.0)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('tirecav fleet: error:') and text in err[0]
