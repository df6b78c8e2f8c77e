"""
``tirecav frf``: frequency lists, one frequency, UFF 58 and MATLAB files (issue 13).

The files are read back with the libraries NVH tools use (pyuff, scipy.io) and every
value is compared with the engine's FRF computed in the test.
"""

import json
import subprocess
import sys

import numpy as np
import pytest

from tirecav_cli import EXE, ROOT, run_tirecav
from tirecav_core.assembly import WRENCH
from tirecav_core.model import build_model
from tirecav_core.parameters import ModelConfig

#: The CLI process and the test compute the FRF with the same code, but possibly on
#: another BLAS path: agreement to round-off of the solve, as test_cli_analysis checks.
ENGINE_RTOL = 1e-9
#: UFF 58 writes ordinates in E20.11 (12 significant digits): a rounding error of at most
#: half a unit in the 12th digit, 5e-12 of each component.
UFF_VALUE_RTOL = 5e-12
#: ... and the abscissa in E13.5 (6 significant digits): half a unit in the 6th digit.
UFF_FREQ_RTOL = 5e-6


def run(*args):
    proc = run_tirecav(*args)
    assert proc.returncode == 0, proc.stderr
    return proc


def engine(freq, inputs, case='free'):
    """Return the engine's FRF (n_f, 6, n_in) of the default tire."""
    return build_model(ModelConfig.default(), case).system.frf(np.asarray(freq),
                                                               inputs=list(inputs))


def assert_close(got, want, rtol):
    """Compare real and imaginary parts, each to rtol of the largest value."""
    scale = np.abs(want).max()
    np.testing.assert_allclose(got.real, want.real, rtol=rtol, atol=rtol * scale)
    np.testing.assert_allclose(got.imag, want.imag, rtol=rtol, atol=rtol * scale)


def test_version_and_python_m():
    """``tirecav --version`` and ``python -m tirecav_ros`` name the installed version."""
    from importlib.metadata import version
    want = f'tirecav {version("tirecav_ros")}'
    assert run('--version').stdout.strip() == want
    proc = subprocess.run([sys.executable, '-m', 'tirecav_ros', '--version'],
                          capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert proc.returncode == 0 and proc.stdout.strip() == want
    assert EXE.endswith('tirecav')


def test_frf_at_a_list_of_frequencies_in_the_order_given():
    """``--freqs 238,150,220.5``: the engine's FRF at exactly those frequencies."""
    data = json.loads(run('frf', '--freqs', '238,150,220.5', '--json').stdout)
    f = np.array(data['freq_hz'])
    assert f.tolist() == [238.0, 150.0, 220.5]
    H = engine(f, ['force'])[:, :, 0]
    for i, name in enumerate(WRENCH):
        pairs = np.array(data[name])
        assert_close(pairs[:, 0] + 1j * pairs[:, 1], H[:, i], ENGINE_RTOL)


def test_fmin_equal_to_fmax_is_one_frequency():
    """``--fmin 220 --fmax 220`` answers at 220 Hz only (was refused)."""
    data = json.loads(run('frf', '--fmin', '220', '--fmax', '220', '--json').stdout)
    assert data['freq_hz'] == [220.0]
    H = engine([220.0], ['force'])[:, :, 0]
    pairs = np.array(data['fz'])
    assert_close(pairs[:, 0] + 1j * pairs[:, 1], H[:, 2], ENGINE_RTOL)


@pytest.mark.parametrize('args, name', [
    (['--freqs', '150,abc'], '--freqs'),
    (['--freqs', '150,,238'], '--freqs'),
    (['--freqs', '150,-2'], '--freqs'),
    (['--freqs', '150,150'], '--freqs'),
    (['--freqs', '150', '--fmin', '100'], '--freqs'),
    (['--fmin', '200', '--fmax', '150'], '--fmax'),
    (['--input', 'road'], '--input'),
    (['--input', 'force,force'], '--input'),
], ids=['not-a-number', 'empty-entry', 'negative', 'twice', 'list-and-grid', 'fmax-below',
        'no-such-input', 'input-twice'])
def test_bad_frequencies_exit_2_with_one_line(args, name):
    """A bad list or grid is one line naming the argument, exit status 2."""
    proc = run_tirecav('frf', *args)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and name in lines[0], proc.stderr


def read_uff(path):
    import pyuff
    return pyuff.UFF(str(path)).read_sets()


@pytest.mark.parametrize('grid', [
    ['--fmin', '100', '--fmax', '300', '--df', '12.5'],
    ['--freqs', '150,220.5,238,231.25'],
    ['--fmin', '221.5', '--fmax', '221.5'],
], ids=['even-grid', 'list', 'one-frequency'])
def test_uff_and_mat_read_back_equal_the_engine(tmp_path, grid):
    """
    Every record of the UFF file and every value of the MAT file, read back.

    One UFF record per output channel and input (both inputs of the free tire), with the
    response and reference DOFs, the function type and the units; the MAT file holds the
    same matrix bit for bit (binary doubles) and the names and units.
    """
    import scipy.io

    uff, mat = tmp_path / 'frf.uff', tmp_path / 'out' / 'frf.mat'
    out = run('frf', *grid, '--input', 'all', '--uff', str(uff), '--mat', str(mat)).stdout
    assert '12 UFF dataset 58 records' in out
    m = scipy.io.loadmat(str(mat))
    f = m['freq_hz'].ravel()
    inputs = [str(a[0]) for a in m['inputs'].ravel()]
    assert inputs == ['force', 'hub']
    assert [str(a[0]) for a in m['input_units'].ravel()] == ['N', 'm']
    assert [str(a[0]) for a in m['outputs'].ravel()] == list(WRENCH)
    assert [str(a[0]) for a in m['output_units'].ravel()] == ['N'] * 3 + ['N m'] * 3
    assert str(m['case'][0]) == 'free' and int(m['cavity'][0, 0]) == 1
    H = engine(f, inputs)
    assert m['H'].shape == H.shape == (f.size, 6, 2)
    assert_close(m['H'], H, ENGINE_RTOL)

    records = read_uff(uff)
    assert len(records) == 12
    seen = set()
    for rec in records:
        assert rec['type'] == 58 and rec['func_type'] == 4
        k = {'force': 0, 'hub': 1}[rec['ref_ent_name']]
        i = rec['rsp_dir'] - 1
        seen.add((i, k))
        assert rec['rsp_node'] == 1 and rec['ordinate_axis_lab'] == WRENCH[i]
        assert rec['ordinate_axis_units_lab'] == ('N' if i < 3 else 'N m')
        assert rec['ordinate_len_unit_exp'] == (0 if i < 3 else 1)
        assert rec['orddenom_axis_units_lab'] == ['N', 'm'][k]
        assert rec['orddenom_spec_data_type'] == [13, 8][k]
        assert rec['abscissa_axis_units_lab'] == 'Hz'
        np.testing.assert_allclose(rec['x'], f, rtol=UFF_FREQ_RTOL, atol=0.0)
        want = m['H'][:, i, k]
        np.testing.assert_allclose(rec['data'].real, want.real, rtol=UFF_VALUE_RTOL,
                                   atol=1e-300)
        np.testing.assert_allclose(rec['data'].imag, want.imag, rtol=UFF_VALUE_RTOL,
                                   atol=1e-300)
    assert seen == {(i, k) for i in range(6) for k in range(2)}


def test_csv_with_several_inputs_names_each(tmp_path):
    """``--input all --csv``: columns ``<output>_<input>_re/_im`` equal the engine's FRF."""
    path = tmp_path / 'frf.csv'
    run('frf', '--freqs', '150,238', '--input', 'force,hub', '--csv', str(path))
    rows = np.genfromtxt(path, delimiter=',', names=True)
    H = engine(rows['freq_hz'], ['force', 'hub'])
    # The CSV holds 10 significant digits (write_csv's %.10g).
    for k, inp in enumerate(('force', 'hub')):
        got = rows[f'fz_{inp}_re'] + 1j * rows[f'fz_{inp}_im']
        assert_close(got, H[:, 2, k], 1e-9)


def test_plot_of_a_few_frequencies_has_magnitude_and_phase(tmp_path):
    """``--freqs ... --plot``: a PNG (markers for a few frequencies)."""
    png = tmp_path / 'frf.png'
    run('frf', '--freqs', '150,220.5,238', '--plot', str(png))
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
