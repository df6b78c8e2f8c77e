"""`tirecav import-csv` on the files real profilometers write; the bags read by both readers."""

from independent_bags import read_mcap, read_rosbags
import numpy as np
import pytest

from tirecav_core.road import hub_following
from tirecav_ros.cli import main

# 0.05 m spacing at 36 km/h (10 m/s): 5 ms steps, 200 Hz.
ELEV_MM = [0.12, 0.31, -0.08, 0.4]
CASES = {
    'semicolon-decimal-comma': ('distance_m;z_mm\n0,00;0,12\n0,05;0,31\n0,10;-0,08\n'
                                '0,15;0,4\n', []),
    'whitespace': ('# x z\n0.00  0.00012\n0.05 \t 0.00031\n0.10  -0.00008\n0.15 0.0004\n',
                   ['--elevation-unit', 'm']),
    'three-columns-by-name': ('station [m],z_left [mm],z_right [mm]\n0,9,0.12\n0.05,9,0.31\n'
                              '0.1,9,-0.08\n0.15,9,0.4\n', ['--z-column', 'z_right']),
    'three-columns-by-index': ('s,a,b\n0,9,0.12\n0.05,9,0.31\n0.1,9,-0.08\n0.15,9,0.4\n',
                               ['--x-column', '1', '--z-column', '3',
                                '--elevation-unit', 'mm']),
    'bom': ('\ufeffdistance_m,z_mm\n0,0.12\n0.05,0.31\n0.1,-0.08\n0.15,0.4\n', []),
    'micrometres': ('distance [m]\televation [um]\n0\t120\n0.05\t310\n0.1\t-80\n0.15\t400\n',
                    []),
}


def _bag_elevations(path):
    """Return road_height point.z read by rosbags and by the mcap library (equal)."""
    both = [[m.point.z for t, _, m in reader(path) if t == '/road_height']
            for reader in (read_rosbags, read_mcap)]
    assert both[0] == both[1]
    return np.array(both[0])


@pytest.mark.parametrize('case', list(CASES), ids=list(CASES))
def test_real_profilometer_files_import(tmp_path, case):
    """Each layout gives the same elevations [m] (unit factors of 1e-3, 1e-6: 1 ulp)."""
    text, extra = CASES[case]
    src = tmp_path / 'p.csv'
    src.write_text(text, encoding='utf-8')
    out = tmp_path / 'bag'
    assert main(['import-csv', str(src), '--out', str(out), '--speed-kmh', '36',
                 '--enveloping', 'none', *extra]) == 0
    # mm -> m and um -> m are one multiplication each: within 2 ulp of the exact value.
    np.testing.assert_allclose(_bag_elevations(out), 1e-3 * np.array(ELEV_MM), rtol=1e-15,
                               atol=0)


def test_latin1_header_needs_its_encoding(tmp_path, capsys):
    """A Latin-1 file is refused with the hint; --encoding latin-1 reads it."""
    src = tmp_path / 'p.csv'
    src.write_bytes('Weg [m];Höhe [mm]\n0;1\n0,05;2\n'.encode('latin-1'))
    capsys.readouterr()
    assert main(['import-csv', str(src), '--out', str(tmp_path / 'a'),
                 '--speed-kmh', '36']) == 2
    assert '--encoding' in capsys.readouterr().err
    assert main(['import-csv', str(src), '--out', str(tmp_path / 'b'), '--speed-kmh', '36',
                 '--encoding', 'latin-1', '--no-envelope']) == 0
    np.testing.assert_allclose(_bag_elevations(tmp_path / 'b'), [1e-3, 2e-3], rtol=1e-15)


@pytest.mark.parametrize('text,extra,match', [
    ('distance_m,z\n0,1\n1,2\n', [], 'stated nowhere'),
    ('distance_m,z_mm\n0,1\n1,2\n', ['--elevation-unit', 'm'], 'contradicts'),
    ('s,a,b\n0,1,2\n1,2,3\n', ['--elevation-unit', 'm'], 'no single elevation column'),
], ids=['unit-unknown', 'unit-contradicted', 'column-ambiguous'])
def test_ambiguous_files_are_refused(tmp_path, capsys, text, extra, match):
    """Units and columns that cannot be decided: exit 2, one line that says so, no bag."""
    src = tmp_path / 'p.csv'
    src.write_text(text, encoding='utf-8')
    capsys.readouterr()
    assert main(['import-csv', str(src), '--out', str(tmp_path / 'bag'), '--speed-kmh',
                 '36', *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and match in err[0]
    assert not (tmp_path / 'bag').exists()


def test_warnings_for_implausible_elevation_and_coarse_sampling(tmp_path, capsys):
    """Millimetres stated as m and a 278 Hz profile: warnings; the bag is written."""
    src = tmp_path / 'p.csv'
    # 50 mm spacing at 50 km/h: 277.8 Hz, content up to 139 Hz, below the cavity band.
    src.write_text('distance_m,z_m\n0,0.12\n0.05,0.31\n0.1,-0.08\n0.15,0.4\n',
                   encoding='utf-8')
    capsys.readouterr()
    assert main(['import-csv', str(src), '--out', str(tmp_path / 'bag'),
                 '--speed-kmh', '50']) == 0
    err = capsys.readouterr().err
    assert 'more than a kerb' in err and 'check the elevation unit' in err
    assert 'sample rate 277.8 Hz' in err and 'cavity band' in err
    assert (tmp_path / 'bag').is_dir()


def test_hub_follow_hz_as_in_road(tmp_path):
    """--hub-follow-hz writes the low-passed road as hub_displacement (needs uniform t)."""
    n = 400
    z = 1e-3 * np.sin(np.arange(n) * 0.2)
    src = tmp_path / 'p.csv'
    rows = ''.join(f'{i / 2000:.6f},{float(v)!r}\n' for i, v in enumerate(z))
    src.write_text('t_s,z_m\n' + rows, encoding='utf-8')
    out = tmp_path / 'bag'
    assert main(['import-csv', str(src), '--out', str(out), '--columns', 'time,elevation',
                 '--rate-hz', '2000', '--hub-follow-hz', '12', '--enveloping', 'none']) == 0
    hub = [m.vector.z for t, _, m in read_rosbags(out) if t == '/hub_displacement']
    road = _bag_elevations(out)
    # The same core filter on the same (resampled) samples: equal to round-off of the
    # resampling (linear interpolation at the file's own times: exact up to 1 ulp).
    np.testing.assert_allclose(hub, hub_following(road, 2000.0, 12.0), rtol=0, atol=1e-15)


def test_imported_profile_is_enveloped_by_the_cams(tmp_path):
    """
    By default the bag holds the cams' effective height of the file's profile.

    Independent: the core enveloping of the same distances and elevations (the import
    adds only the unit factor, exact for metres), to round-off.
    """
    from tirecav_core.enveloping import cams, CamParameters
    from tirecav_core.parameters import ModelConfig
    s = 0.002 * np.arange(400)
    z = np.where((s >= 0.3) & (s < 0.32), 0.01, 0.0)            # a 10 mm x 20 mm cleat
    src = tmp_path / 'cleat.csv'
    src.write_text('distance_m,z_m\n' + ''.join(f'{a:.17g},{b:.17g}\n' for a, b in zip(s, z)),
                   encoding='utf-8')
    out = tmp_path / 'bag'
    assert main(['import-csv', str(src), '--out', str(out), '--speed-kmh', '36']) == 0
    want = cams(s, z, CamParameters.from_config(ModelConfig.default())).height
    got = _bag_elevations(out)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-15)
    # enveloped: the cleat's sharp edges are gone, its height is not reached
    assert got.max() < 0.01 and np.max(np.abs(np.diff(got))) < 0.2 * 0.01


def test_time_profile_without_speed_cannot_be_enveloped(tmp_path, capsys):
    """A time-elevation file without a speed: one line naming the fix, no bag."""
    src = tmp_path / 'p.csv'
    src.write_text('t_s,z_m\n0,0\n0.001,0.001\n', encoding='utf-8')
    capsys.readouterr()
    assert main(['import-csv', str(src), '--out', str(tmp_path / 'bag'), '--columns',
                 'time,elevation']) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and '--speed-kmh' in err[0] and '--enveloping none' in err[0]
    assert not (tmp_path / 'bag').exists()
