"""The rolling tire on the command line: frf at speed and the speed study (issue 11)."""

import csv
import json
import os

import numpy as np

from tirecav_cli import run_tirecav
from tirecav_core.model import build_model
from tirecav_core.parameters import ModelConfig

SEED_FILE = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', '..', 'config',
                         'seed_molisani_2004.yaml')
#: Fewer modes, same code path: seconds per model.
SMALL = ['model.max_circ_order:=6', 'model.max_axial_order:=3',
         'model.cavity_fmax_hz:=700.0', 'model.residual_axial_order:=200']


def _params(extra=()):
    out = []
    for p in SMALL + list(extra):
        out += ['-p', p]
    return out


def test_frf_at_speed_is_the_engine_frf():
    """``-p rolling.speed:=V`` reaches the model: the JSON FRF is the engine's at speed."""
    v = 80.0 / 3.6
    proc = run_tirecav('frf', '--config', SEED_FILE, '--case', 'free', '--fmin', '200',
                       '--fmax', '240', '--df', '10', '--json',
                       *_params([f'rolling.speed:={v!r}']))
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    cfg = ModelConfig.from_yaml(SEED_FILE, SMALL + [f'rolling.speed:={v!r}'])
    H = build_model(cfg, 'free').system.frf(np.array(data['freq_hz']),
                                            inputs=['force'])[:, 2, 0]
    still = build_model(cfg.with_values({'rolling.speed': 0.0}), 'free').system.frf(
        np.array(data['freq_hz']), inputs=['force'])[:, 2, 0]
    got = np.array(data['fz'])
    # the same computation in two processes: round-off of one eigen-decomposition
    np.testing.assert_allclose(got[:, 0] + 1j * got[:, 1], H, rtol=1e-9,
                               atol=1e-9 * np.abs(H).max())
    assert np.max(np.abs(H - still)) > 1e-2 * np.max(np.abs(still))


def test_speed_study_writes_campbell_plot_csv_and_json(tmp_path):
    """``tirecav study speed``: files, and the cavity peaks about 2 f_rot apart at 80 km/h."""
    proc = run_tirecav('study', 'speed', '--config', SEED_FILE, '--case', 'free',
                       '--speeds-kmh', '0:80:80', '--peak-df', '1.0', '--out',
                       str(tmp_path), '--quiet', *_params())
    assert proc.returncode == 0, proc.stderr
    stem = tmp_path / 'speed_free_force_fz'
    assert (tmp_path / 'speed_free_force_fz.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    summary = json.loads((tmp_path / 'speed_free_force_fz.json').read_text())
    speeds = [p['speed_kmh'] for p in summary['points']]
    assert speeds == [0.0, 80.0]
    p80 = summary['points'][1]
    # free seed tire: the p = 1 pair at f_c -+ f_rot, pulled by the band's n = 1 modes
    assert abs(p80['cavity_separation_hz'] / (2.0 * p80['rotation_hz']) - 1.0) < 0.1
    with open(str(stem) + '.csv', newline='') as f:
        rows = list(csv.DictReader(f))
    assert {r['band'] for r in rows} == {'cavity', 'structural'}
    assert {float(r['speed_kmh']) for r in rows} == {0.0, 80.0}


def test_variants_fills_the_store_a_node_reads(tmp_path):
    """``tirecav variants``: every grid speed up to V into the store, once; bad V refused."""
    from tirecav_core.variants import VariantFactory, VariantKey, VariantStore
    store = str(tmp_path / 'store')
    args = ['variants', '--config', SEED_FILE, '--store', store, '--up-to-kmh', '40',
            *_params(['reduction.speed_step_kmh:=20.0'])]
    proc = run_tirecav(*args)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.count('built in') == 3 and '3 built, 0 stored already' in proc.stdout
    cfg = ModelConfig.from_yaml(SEED_FILE, SMALL + ['reduction.speed_step_kmh:=20.0'])
    factory = VariantFactory(cfg, store=VariantStore(store))
    combo = factory.key((True, False, False, None)).combo
    for kmh in (0.0, 20.0, 40.0):
        key = VariantKey.of(combo, None, factory.speed_key(kmh / 3.6))
        assert factory.store.contains(factory.scope, key), kmh
    again = run_tirecav(*args)
    assert again.returncode == 0 and '0 built, 3 stored already' in again.stdout
    bad = run_tirecav('variants', '--config', SEED_FILE, '--store', store,
                      '--up-to-kmh', 'nan')
    assert bad.returncode == 2 and '--up-to-kmh' in bad.stderr
    bad = run_tirecav('variants', '--config', SEED_FILE, '--store', store, '--jobs', '0')
    assert bad.returncode == 2 and '--jobs' in bad.stderr


def test_variants_all_fills_the_tube_grids_a_node_builds_in_the_background(tmp_path):
    """
    ``tirecav variants --controls all``: every combination, the tube grids included.

    The seed tire, small, with a 90 deg grid: the six combinations that do not turn with
    the wheel at the standing speed, and both acoustic-damping states of the tubes on
    four wheel angles, each in the store a node of the same file reads; a second run
    builds nothing.
    """
    from tirecav_core.variants import Combo, VariantFactory, VariantStore
    store = str(tmp_path / 'store')
    extra = ['reduction.angle_step_deg:=90.0']
    args = ['variants', '--config', SEED_FILE, '--store', store, '--up-to-kmh', '0',
            '--controls', 'all', *_params(extra)]
    proc = run_tirecav(*args)
    assert proc.returncode == 0, proc.stderr
    assert '6 control combinations x 1 speeds' in proc.stdout
    assert '2 rotating-tube grids of 4 wheel angles' in proc.stdout
    assert '14 built, 0 stored already' in proc.stdout
    cfg = ModelConfig.from_yaml(SEED_FILE, SMALL + extra)
    factory = VariantFactory(cfg, store=VariantStore(store))
    loss = float(cfg.acoustic_damping.loss_factor)
    for damping in (False, True):
        combo = Combo(True, True, damping, loss if damping else None)
        keys = factory.grid_keys(combo)
        assert len(keys) == 4
        assert all(factory.store.contains(factory.scope, key) for key in keys), damping
    again = run_tirecav(*args)
    assert again.returncode == 0 and '0 built, 14 stored already' in again.stdout


def test_variants_on_several_processes_store_what_one_process_stores(tmp_path):
    """
    ``--jobs 3`` (more processes than this machine's cores) against ``--jobs 1``.

    The seed tire, small, every control on a 90 deg grid (its reflected wheel angles
    wait for their sources, built by another process): the same 14 variants, each built
    once (none reported stored already on an empty store), and every stored array
    equal to the one a single process stores, to 1e-12 of its largest entry (the same
    code and inputs, one BLAS thread each; only the memory layout of a process differs).
    """
    stores = {jobs: str(tmp_path / f'store-{jobs}') for jobs in (1, 3)}
    for jobs, store in stores.items():
        proc = run_tirecav('variants', '--config', SEED_FILE, '--store', store,
                           '--up-to-kmh', '0', '--controls', 'all', '--jobs', str(jobs),
                           *_params(['reduction.angle_step_deg:=90.0']))
        assert proc.returncode == 0, proc.stderr
        assert '14 built, 0 stored already' in proc.stdout, (jobs, proc.stdout)
    names = {jobs: sorted(os.path.relpath(os.path.join(folder, f), store)
                          for folder, _, files in os.walk(store) for f in files
                          if f.endswith('.npy'))
             for jobs, store in stores.items()}
    assert names[1] == names[3] and len(names[1]) >= 14
    for name in names[1]:
        one, three = (np.load(os.path.join(stores[j], name)) for j in (1, 3))
        scale = max(float(np.max(np.abs(one))), 1e-300)
        assert one.shape == three.shape and np.max(np.abs(one - three)) <= 1e-12 * scale, name


def test_the_default_number_of_build_processes_fits_cores_and_memory():
    """One per core, no more than one per WORKER_BYTES available, never none."""
    from tirecav_ros.cli.cmd_variants import default_jobs, WORKER_BYTES
    assert default_jobs(32, 64 * WORKER_BYTES) == 32            # cores bound it
    assert default_jobs(32, 3 * WORKER_BYTES + 1) == 3          # memory bounds it
    assert default_jobs(4, WORKER_BYTES // 2) == 1              # at least one
    assert 1 <= default_jobs() <= (os.cpu_count() or 1)         # this machine
