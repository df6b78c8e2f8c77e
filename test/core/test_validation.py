"""The measured-reference helpers of ``tirecav report`` (issue 14)."""

import numpy as np
import pytest

from tirecav_core import validation
from tirecav_core.parameters import ModelConfig
from tirecav_ros.cli.cmd_static import static_state


@pytest.fixture(scope='module')
def seed():
    return ModelConfig.from_yaml('config/seed_molisani_2004.yaml')


def test_hub_accelerance_low_frequency_limit(seed):
    """
    At omega -> 0 the in vacuo hub accelerance of the loaded tire is omega^2 / k_held.

    k_held is the static stiffness of the held patch from the static solve
    (``tirecav static``: the bead reactions of the static field per unit compression).
    The band's inertia adds a relative (f / f_1)^2 ~ (1 / 100)^2 = 1e-4 at 1 Hz, so
    1e-3 bounds it with margin. Coupled, the closed cavity's gas spring (the (0,0,0)
    mode, compressed by the volume the band gives up) stiffens the tire: the accelerance
    lies below.
    """
    f = np.array([0.5, 1.0])
    acc = validation.hub_accelerance(seed, f)
    k = abs(static_state(seed)['contact_stiffness_n_per_m'])
    expect = (2 * np.pi * f) ** 2 / k
    np.testing.assert_allclose(acc['vacuo'], expect, rtol=1e-3)
    assert np.all(acc['coupled'] < acc['vacuo'])


def test_measured_peak_rows_pick_the_nearest_maximum():
    """A synthetic curve with known maxima: the nearest one within the span, else none."""
    f = np.arange(20.0, 300.0, 0.5)
    curve = sum(1.0 / (1.0 + ((f - fk) / 2.0) ** 2) for fk in (40.0, 110.0, 150.0, 236.0))
    rows = validation.measured_peak_rows(f, curve, 'free')
    got = {r['measured_hz']: r['model_hz'] for r in rows}
    assert got == {107.0: 110.0, 142.0: 150.0}
    assert rows[0]['residual'] == pytest.approx(110.0 / 107.0 - 1.0)
    rows = validation.measured_peak_rows(f, curve, 'loaded')
    assert rows[0]['model_hz'] == 40.0
    # 40 Hz lies 14 % from 35 Hz: outside a 10 % span.
    rows = validation.measured_peak_rows(f, curve, 'loaded', span=0.1)
    assert rows[0]['model_hz'] is None and rows[0]['residual'] is None


#: Fewer modes, same code path (as test_sidewalls.SMALL): real-tire statics in seconds.
SMALL = {'model.structure_fmax_hz': 700.0, 'model.cavity_fmax_hz': 700.0,
         'model.residual_axial_order': 300, 'model.max_circ_order': 30}


def test_residual_of_points_and_bands():
    """A point reference gives value / ref - 1; a band 0 inside, the nearer bound outside."""
    assert validation.residual(107.0, (107.0, 107.0)) == 0.0
    assert validation.residual(105.0, (107.0, 107.0)) == pytest.approx(105.0 / 107.0 - 1.0)
    assert validation.residual(0.12, (0.10, 0.17)) == 0.0
    assert validation.residual(0.0618, (0.10, 0.17)) == pytest.approx(-0.382)
    assert validation.residual(302e3, (150e3, 300e3)) == pytest.approx(302.0 / 300.0 - 1.0)
    assert validation.residual(None, (1.0, 2.0)) is None


def test_calibration_grid_scores_the_whole_table(monkeypatch):
    """The grid is the product (first name slowest); every row is scored, a gap counts 1."""
    seen = []

    def fake_table(config):
        E, b = config.tire.youngs_modulus, config.tire.sidewall_bulge
        seen.append((E, b))
        table = {n: {'model': 1.0, 'measured': ref, 'residual': 0.0}
                 for n, ref in validation.MEASURED_TABLE.items()}
        table['patch_length_m']['residual'] = -0.1 * b / 0.04
        table['free_cavity_hz']['residual'] = None if E > 35e6 else 0.01
        return table
    monkeypatch.setattr(validation, 'measured_table', fake_table)
    rows = validation.calibration_grid(ModelConfig.default(), {
        'tire.youngs_modulus': [30e6, 40e6], 'tire.sidewall.bulge': [0.04, 0.05]})
    assert seen == [(30e6, 0.04), (30e6, 0.05), (40e6, 0.04), (40e6, 0.05)]
    assert rows[0]['score'] == pytest.approx({'frequency': 0.01, 'all': 0.11})
    assert rows[3]['score'] == pytest.approx({'frequency': 1.0, 'all': 1.125})


@pytest.mark.parametrize('tread', [0.0, 0.14, 0.15], ids=['whole-band', '140mm', '150mm'])
def test_patch_sweep_points_are_in_equilibrium(tread):
    """Each point of the static sweep: patch resultant = load to 0.1 %, pressure >= 0."""
    base = ModelConfig.default().with_values(SMALL)
    rows = validation.patch_sweep(base, {'tire.tread_width': [tread],
                                         'tire.youngs_modulus': [10e6, 40e6]})
    for r in rows:
        assert r['load_n'] == pytest.approx(base.contact.static_load, rel=1e-3)
        # round-off of the end condition, relative to the mean pressure
        assert r['min_pressure_pa'] >= -1e-9 * r['mean_pressure_pa']
        assert r['patch_length_m'] > 0.0


def test_stiffness_converges_as_the_pressure_basis_grows_by_half():
    """
    The pressure orders (6, 3) -> (9, 5) and the static basis n 120 -> 180.

    Equilibrium holds on every basis (0.1 %). The depth and the tangent stiffness are
    global quantities of the band on its sidewalls and must not depend on how the patch
    pressure is resolved: 1 %, the rule the other convergence tests apply to a peak
    (measured on the 145 mm tread: stiffness 0.3 %, depth 0.7 %). The patch length is not
    among them (docs/validation.md, "The pressure basis").
    """
    cfg = ModelConfig.default().with_values(SMALL)
    rows = validation.pressure_basis_study(cfg)
    W = cfg.contact.static_load
    for r in rows:
        assert r['load_n'] == pytest.approx(W, rel=1e-3)
    for r in rows[1:]:
        assert r['static_depth_m'] == pytest.approx(rows[0]['static_depth_m'], rel=0.01)
        assert r['vertical_stiffness_n_per_m'] == pytest.approx(
            rows[0]['vertical_stiffness_n_per_m'], rel=0.01)


def test_measured_table_rows_are_the_helpers_and_their_laws():
    """
    Each row is what its own helper gives, judged against its reference.

    On the reduced sets (the same code path): the patch length is the static state's,
    the split the one of ``cavity_split`` (exact: the same computation), and the laws the
    rows rest on hold: inflation stiffens the tire (k(2.6) > k(1.8)) and the fore-aft
    cavity peak lies below the vertical one.
    """
    from tirecav_core.model import _structure
    cfg = ModelConfig.default().with_values(SMALL)
    table = validation.measured_table(cfg)
    assert set(table) == set(validation.MEASURED_TABLE)
    for name, row in table.items():
        assert row['measured'] == validation.MEASURED_TABLE[name]
        assert row['residual'] == validation.residual(row['model'], row['measured'])
    _, c = _structure(cfg.tire, cfg.model, cfg.contact)
    assert table['patch_length_m']['model'] == c.patch_length
    assert table['cavity_split_hz']['model'] == validation.cavity_split(cfg)['cavity_split_hz']
    assert table['stiffness_ratio_2_6_to_1_8']['model'] > 1.0
    assert table['cavity_split_hz']['model'] > 0.0


def test_pointwise_unilateral_contact_confirms_the_patch_of_the_end_condition():
    """
    The default tire's static contact solved element by element, no patch assumed.

    ``validation.pointwise_contact`` (0.5 deg x 8 strips): the Signorini conditions hold
    (q >= 0 by construction; no element enters the road and the pressure does no work on
    the gaps, both to 1e-12 of the depth and of W h: the rounding of the non-negative
    least squares), and the load is carried (1e-8: Brent's 1e-10 m on the depth times
    the stiffness, 3e5 N/m, is 3e-5 N, 7.5e-9 of the 4 kN). Against
    the Legendre field with a vanishing end pressure (``contact.find_patch``): its end
    lies within one element of the pointwise end (the elements' constant pressures place
    the continuous end in the last loaded element or the first unloaded one: 6.5-7.5 deg
    here; measured 7.38 deg against a pointwise end at 7.0 deg with 1 and 0.5 deg
    elements), and the depth and the tangent stiffness, global quantities, agree to 1 %
    (measured 0.4 % and 0.3 %, docs/validation.md "Pointwise contact").
    """
    from tirecav_core.contact import find_patch, vertical_stiffness
    cfg = ModelConfig.default()
    t, m, c = cfg.tire, cfg.model, cfg.contact
    element = 0.5
    point = validation.pointwise_contact(cfg, element, 8, (40, 360))
    W, h = c.static_load, point['depth_m']
    assert point['load_n'] == pytest.approx(W, rel=1e-8)
    assert point['max_penetration_m'] <= 1e-12 * h
    assert point['complementarity_j'] <= 1e-12 * W * h
    theta_p, depth = find_patch(t, c, m)
    end = point['contact_end_deg']
    assert abs(np.degrees(theta_p) - end) <= element
    assert depth == pytest.approx(h, rel=0.01)
    assert vertical_stiffness(t, m, theta_p) == pytest.approx(point['stiffness_n_per_m'],
                                                              rel=0.01)
