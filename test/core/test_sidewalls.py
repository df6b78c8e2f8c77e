"""The real tire: sidewalls, inflation prestress, load-set contact, gas state, split (issue 14)."""

from conftest import SEED, SEED_PRESET_PATH
import numpy as np
import pytest

from tirecav_core.cavity import gas_properties
from tirecav_core.contact import vertical_stiffness
from tirecav_core.coupling import loaded_cavity
from tirecav_core.model import _structure, build_model
from tirecav_core.parameters import ModelConfig, SEED_PRESET
from tirecav_core.shell import shell_modes

#: Fewer modes, same code path: keeps the real-tire builds within seconds.
SMALL = {'model.structure_fmax_hz': 700.0, 'model.cavity_fmax_hz': 700.0,
         'model.residual_axial_order': 300, 'model.max_circ_order': 30}
REAL = ModelConfig.default().with_values(SMALL)
REAL_FULL = ModelConfig.default()


@pytest.fixture(scope='module')
def loaded():
    """Return the loaded real tire (4000 N) and its static state."""
    return _structure(REAL.tire, REAL.model, REAL.contact)


def test_seed_preset_file_is_the_seed():
    """The seed preset file and ModelConfig.seed() are the same model."""
    assert ModelConfig.seed() == SEED
    assert SEED.tire.sidewall_model == 'none' and SEED.contact.mode == 'depth'
    for name, value in SEED_PRESET.items():
        assert SEED.values[name] == value, name
    assert SEED_PRESET_PATH.endswith('seed_molisani_2004.yaml')


def test_gas_state_from_inflation_and_temperature():
    """The speed of sound and density follow the ideal gas at 2.2 bar; explicit values win."""
    c, rho = gas_properties(20.0, 2.2e5)
    assert REAL.cavity.speed_of_sound == pytest.approx(c, rel=1e-12)
    assert REAL.cavity.density == pytest.approx(rho, rel=1e-12)
    assert 3.7 < rho < 3.9                       # issue 14: about 3.8 kg/m^3
    assert REAL.with_values({'cavity.density': 1.21}).cavity.density == 1.21
    # the liner is the band's inner surface, a - h / 2
    assert REAL.cavity.outer_radius == pytest.approx(
        REAL.tire.outer_radius - 0.5 * REAL.tire.thickness, rel=1e-15)


def test_static_equilibrium_of_the_loaded_tire(loaded):
    """The patch resultant equals the load and the hub preload to 0.1 %."""
    structure, c = loaded
    W = REAL.contact.static_load
    # 0.1 % (issue 14); Brent's root to 1e-10 rad gives the load to ~1e-9
    assert c.contact_force[2] == pytest.approx(W, rel=1e-3)
    # the hub wrench is the band's momentum balance: equal to round-off in statics
    assert c.preload[2] == pytest.approx(c.contact_force[2], rel=1e-3)
    assert abs(c.preload[0]) < 1e-9 * W


@pytest.mark.parametrize('tread', [0.0, 0.14, 0.145, 0.15],
                         ids=['whole-band', '140mm', '145mm', '150mm'])
def test_contact_pressure_is_compressive_everywhere(tread):
    """
    Unilateral: pressure >= 0 on the whole patch, zero where it is lowest on its ends.

    The whole band's patch is lowest at its corners (the band's edges leave the road
    first); a tread narrower than the band presses harder at its edges, so the end line
    is lowest at its middle: the condition holds wherever that minimum falls.
    """
    cfg = REAL.with_values({'tire.tread_width': tread})
    _, c = _structure(cfg.tire, cfg.model, cfg.contact)
    p = c.pressure_on_grid()
    # round-off of the end condition, relative to the mean pressure
    assert p.min() >= -1e-9 * c.mean_pressure
    assert abs(p[0].min()) < 1e-9 * c.mean_pressure
    assert abs(p[-1].min()) < 1e-9 * c.mean_pressure


def test_laminated_band_contact_is_in_equilibrium_and_conforms_further():
    """
    A band softer in bending (``tire.bending_modulus``): the same laws, a longer patch.

    Equilibrium (patch resultant = load = hub preload to 0.1 %) and pressure >= 0 hold for
    bands of E_b 60, 20 and 4 MPa (stated, not derived from the default's E: from a band
    stiffer in bending than any membrane modulus of the calibration down to a belted
    band's, docs/model.md 7). A band that bends more easily conforms further to the flat
    road (Johnson, *Contact Mechanics*, 1985, 5.9: the contact of a beam spreads as its
    flexural rigidity falls), so the patch grows as E_b falls, and it never reaches the
    chord of a fully conforming band at its depth, ``2 sqrt(2 a h)``. Far stiffer bands
    bridge the middle of their patch, which one connected patch cannot represent: that
    state is named (``contact.pull_warning``, test_cli_analysis), not solved.
    """
    W = REAL.contact.static_load
    lengths = []
    for e_b in (60e6, 20e6, 4e6):
        cfg = REAL.with_values({'tire.bending_modulus': e_b})
        _, c = _structure(cfg.tire, cfg.model, cfg.contact)
        assert c.contact_force[2] == pytest.approx(W, rel=1e-3)
        assert c.preload[2] == pytest.approx(c.contact_force[2], rel=1e-3)
        assert c.pressure_on_grid().min() >= -1e-9 * c.mean_pressure
        chord = 2.0 * np.sqrt(2.0 * cfg.tire.outer_radius * c.static_depth)
        assert c.patch_length < chord
        lengths.append(c.patch_length)
    assert lengths[0] < lengths[1] < lengths[2]


@pytest.mark.parametrize('tread', [0.14, 0.15], ids=['140mm', '150mm'])
def test_tread_patch_equilibrium(tread):
    """A tread narrower than the band: patch resultant = load = hub preload to 0.1 %."""
    cfg = REAL.with_values({'tire.tread_width': tread})
    _, c = _structure(cfg.tire, cfg.model, cfg.contact)
    W = cfg.contact.static_load
    # 0.1 % (issue 14); Brent's root to 1e-10 rad gives the load to ~1e-9
    assert c.contact_force[2] == pytest.approx(W, rel=1e-3)
    assert c.preload[2] == pytest.approx(c.contact_force[2], rel=1e-3)
    # the patch covers the tread, centred on the band, and nothing beyond it
    L = cfg.tire.width
    x = c.patch.x
    assert np.all(x > 0.5 * (L - tread)) and np.all(x < 0.5 * (L + tread))
    assert c.patch.x_weights.sum() == pytest.approx(tread, rel=1e-12)
    # the field is symmetric about the band's middle: the odd axial pressures vanish
    lam = c.pressure_coefficients.reshape(6, 3)
    assert np.abs(lam[:, 1]).max() < 1e-9 * np.abs(lam).max()


def test_whole_band_tread_is_the_band():
    """tire.tread_width = L_T builds bit for bit the patch of tread_width 0 (the seed's)."""
    a = _structure(REAL.tire, REAL.model, REAL.contact)[1]
    cfg = REAL.with_values({'tire.tread_width': REAL.tire.width})
    b = _structure(cfg.tire, cfg.model, cfg.contact)[1]
    zero = REAL.with_values({'tire.tread_width': 0.0})
    c = _structure(zero.tire, zero.model, zero.contact)[1]
    np.testing.assert_array_equal(b.patch.x, c.patch.x)
    np.testing.assert_array_equal(b.patch.area, c.patch.area)
    np.testing.assert_array_equal(b.pressure_coefficients, c.pressure_coefficients)
    assert a.patch.x_weights.sum() == pytest.approx(REAL.tire.tread_width, rel=1e-12)
    assert SEED.tire.contact_width == SEED.tire.width


def test_tread_wider_than_the_band_is_refused():
    """The tread lies on the band: a wider one names the parameter and both widths."""
    from tirecav_core.errors import ParameterError
    with pytest.raises(ParameterError, match=r'tire.tread_width: must not exceed .*0.195'):
        REAL.with_values({'tire.tread_width': 0.2})


def test_tread_patch_converges_as_every_set_grows_by_half():
    """Modes and contact points grown by half move the tread patch and stiffness < 2 %."""
    _, c0 = _structure(REAL.tire, REAL.model, REAL.contact)
    k0 = vertical_stiffness(REAL.tire, REAL.model, c0.patch.half_angle)
    big = REAL.with_values(GROWN)
    _, c1 = _structure(big.tire, big.model, big.contact)
    k1 = vertical_stiffness(big.tire, big.model, c1.patch.half_angle)
    # 2 %: as test_stiffness_converges_as_every_set_grows_by_half (the pressure basis is
    # not among these sets: docs/validation.md, "The pressure basis")
    assert k1 == pytest.approx(k0, rel=0.02)
    assert c1.patch_length == pytest.approx(c0.patch_length, rel=0.02)


def test_stiffness_rises_with_pressure():
    """Vertical stiffness grows with inflation (Rhyne 2005: k(2.6)/k(1.8) in 1.1-1.7)."""
    ks = []
    for p in (1.8e5, 2.6e5):
        cfg = REAL.with_values({'tire.inflation_pressure': p})
        _, c = _structure(cfg.tire, cfg.model, cfg.contact)
        ks.append(vertical_stiffness(cfg.tire, cfg.model, c.patch.half_angle))
    assert 1.1 < ks[1] / ks[0] < 1.7


def test_stiffness_converges_as_every_set_grows_by_half(loaded):
    """Modes and contact points grown by half move the tangent stiffness by < 2 %."""
    _, c = loaded
    k0 = vertical_stiffness(REAL.tire, REAL.model, c.patch.half_angle)
    big = REAL.with_values({'model.structure_fmax_hz': 1050.0, 'model.max_circ_order': 45,
                            'model.contact_points': 36})
    _, c1 = _structure(big.tire, big.model, big.contact)
    k1 = vertical_stiffness(big.tire, big.model, c1.patch.half_angle)
    # 2 %: the patch size is fixed by a corner condition on a truncated pressure basis
    assert k1 == pytest.approx(k0, rel=0.02)


@pytest.mark.parametrize('bulge', [0.02, 0.04, 0.06])
def test_band_prestress_balances_pressure_and_sidewall_pull(bulge):
    """
    The hoop prestress is the band's radial equilibrium with the sidewalls' pull.

    Independent geometry: the circle through the bead (radius b, axial 0) and the belt
    edge (a, 0) whose arc bulges s axially, its tangent at the belt edge by finite
    differences of points on it; the membrane tension p R along that tangent pulls the
    edge inward by ``p R cos(angle to the radial)``. Per unit circumference the band's
    width L carries p L outward and two such pulls inward, so
    ``N_th0 / a = p - 2 p R cos / L`` (to 1e-8 p: the finite difference's round-off, 1e-9
    of the tangent, and the difference of two terms of the order of p), and the
    prestress stiffness ``(p_net / a)(n^2 - 1)`` of ``dm_matrix`` vanishes for the
    rigid translation (n = 1) of the band.
    """
    from tirecav_core.shell import dm_matrix, Sidewall
    tire = ModelConfig.default().with_values({'tire.sidewall.bulge': bulge}).tire
    a, b, p, L = tire.outer_radius, tire.rim_radius, tire.inflation_pressure, tire.width
    c = a - b
    R = (c ** 2 / 4.0 + bulge ** 2) / (2.0 * bulge)          # chord c, sagitta s
    centre = np.array([(a + b) / 2.0, bulge - R])             # (radial, axial)
    start = np.arctan2(0.0 - centre[1], a - centre[0])        # the belt edge on the circle
    eps = 1e-7

    def point(t):
        return centre + R * np.array([np.cos(t), np.sin(t)])
    tangent = (point(start + eps) - point(start - eps)) / (2 * eps)
    tangent /= np.linalg.norm(tangent)
    assert point(start + 1e-3)[1] > 0.0                       # toward the bulge
    cos_radial = abs(tangent[0])
    side = Sidewall.of(tire)
    assert side.tension == pytest.approx(p * R, rel=1e-12)
    assert side.net_pressure == pytest.approx(p - 2 * p * R * cos_radial / L, abs=1e-8 * p)
    assert side.hoop_prestress == pytest.approx(side.net_pressure * a, rel=1e-12)
    assert side.axial_prestress == pytest.approx(p * c / 2.0, rel=1e-9)
    # the prestress terms of the radial row cancel for n = 1 (foundation and DM aside)
    bare = ModelConfig.default().with_values({'tire.sidewall.bulge': bulge,
                                              'tire.inflation_pressure': 0.0}).tire
    unit = tire.youngs_modulus * tire.thickness / ((1 - tire.poisson_ratio ** 2) * a ** 2)
    extra = (dm_matrix(tire, 0, 1)[2, 2] - dm_matrix(bare, 0, 1)[2, 2]) * unit
    # what is left at n = 1, m = 0 is the pressure part of the radial foundation
    assert extra == pytest.approx((side.radial - Sidewall.of(bare).radial) / L, rel=1e-9)


def test_rigid_ring_modes_of_the_band():
    """Wind-up (n = 0 torsion) and translation (n = 1) of the band on the rim below 100 Hz."""
    modes = shell_modes(REAL.tire, REAL.model, fmax_hz=200.0)
    ring = modes.subset(modes.m == 0)
    windup = ring.freq_hz[(ring.n == 0) & (ring.family == 1)].min()
    translation = ring.freq_hz[(ring.n == 1)].min()
    assert 30.0 < windup < 50.0                  # issue 14: real tires near 35-45 Hz
    assert windup < translation < 100.0


def test_loaded_cavity_splits_fore_aft_below_vertical():
    """The flattened liner lowers the sin (fore-aft) p = 1 mode, raises cos; grows with load."""
    splits = []
    for W in (2000.0, 4000.0, 6000.0):
        cfg = REAL.with_values({'contact.static_load': W})
        structure, c = _structure(cfg.tire, cfg.model, cfg.contact)
        from tirecav_core.cavity import cavity_modes
        cav = cavity_modes(cfg.tire, cfg.cavity, 400.0, 3)
        cav = cav.select(np.flatnonzero(~cav.is_static))
        rc2 = cfg.cavity.density * cfg.cavity.speed_of_sound ** 2
        dM, dK = loaded_cavity(structure, cav, c.static_field, rc2, cfg.cavity.density)
        Ma = cav.norm / rc2
        i = np.flatnonzero((cav.p == 1) & (cav.q == 0) & (cav.l == 0))
        f = np.sqrt((Ma * cav.omega ** 2 + np.diag(dK))[i] / (Ma + np.diag(dM))[i]) / (
            2 * np.pi)
        vert, fore = f[cav.orientation[i] == 0][0], f[cav.orientation[i] == 1][0]
        splits.append(vert - fore)
    assert splits[0] > 0
    assert splits[0] < splits[1] < splits[2]


@pytest.mark.parametrize('case', ['free', 'deformed'])
def test_passivity_with_sidewalls(case):
    """
    The hub's driving point, free and loaded, absorbs power from 1 Hz to 1 kHz.

    On the shipped mode sets: with the reduced sets of the other tests (shell modes to
    700 Hz) a loaded tire with E 40 MPa and bulge 0.05 m (a calibration tried and not
    kept) gives Im(H) = +1.8e-4 |H|max at 188 Hz, where
    the static correction of the pressure loads on the truncated shell (an output) and the
    hub's constraint-mode source of the cavity (an input) are not each other's transpose;
    it is gone with the shell to 1800 Hz (docs/validation.md, "Passivity and the mode sets").
    """
    s = build_model(REAL_FULL, case).system
    f = np.geomspace(1.0, 1000.0, 400)
    H = s.frf(f, inputs=['hub'], outputs=['fz'])[:, 0, 0]
    # H is the tire's force on the hub per unit hub displacement; the power the hub puts
    # in is -omega Im(H) |z|^2 / 2 >= 0, so Im(H) <= 0. Bound: round-off of the eigen-path
    # (~1e-12 of max |H|, x1000); the missing loss share of the sidewall force gave
    # Im(H) = +4e-4 |H| at 5 Hz on the loaded tire.
    assert np.all(H.imag <= 1e-9 * np.abs(H).max())
    if case == 'free':
        # Below the ring modes the band follows the rim rigidly and its supports hardly
        # deform: a base-driven mass on a spring k (1 + i eta) transmits
        # Im/Re = -eta (f/f_n)^2 (1e-5 at 1 Hz, f_n = 54 Hz), not -eta (the elastic part
        # alone). eta / 10 separates the two by a factor of 300.
        assert abs(H[0].imag / H[0].real) < 0.1 * REAL.tire.loss_factor


def _point_columns(model, points):
    """Generalised-force columns of unit radial point forces at (x, theta), all states."""
    st = model.structure
    cols = np.zeros((model.system.n_states, len(points)))
    for j, (x, th) in enumerate(points):
        cols[:st.n_dynamic, j] = st.dynamic_load(st.point_force(x, th))
    return cols


def test_reciprocity_with_sidewalls():
    """Free tire with sidewalls and gas: w_1 / F_2 = w_2 / F_1 (Maxwell-Betti), 1-1000 Hz."""
    model = build_model(REAL, 'free', prune=False)
    L = REAL.tire.width
    F = _point_columns(model, [(0.5 * L, np.pi / 2), (0.3 * L, 2.0), (0.7 * L, 0.4)])
    f = np.linspace(1.0, 1000.0, 600)
    H = model.system.transfer(f, F, F.T)
    scale = np.abs(H).max()
    # The coupled system is unsymmetric (M has S^T below, K has -S above) but its
    # transfer is reciprocal; a sign or factor slip in a sidewall, prestress or gas term
    # shows at its own size. 1e-9: round-off amplified by the eigenvector basis.
    for i in range(3):
        for j in range(i):
            np.testing.assert_allclose(H[:, i, j] / scale, H[:, j, i] / scale, atol=1e-9)
    # and the driving points absorb power: Re of the mobility i omega H_ii >= 0
    for i in range(3):
        mobility = 1j * 2 * np.pi * f * H[:, i, i]
        assert np.all(mobility.real >= -1e-9 * np.abs(mobility).max())


def test_fore_aft_hub_of_the_free_tire_is_the_vertical_one_turned():
    """Axisymmetry: F_x per x_hub equals F_z per z_hub at every frequency (free tire)."""
    s = build_model(REAL, 'free', fore_aft=True).system
    f = np.geomspace(1.0, 1000.0, 300)
    H = s.frf(f, inputs=['hub', 'hub-x'])
    Hz, Hx = H[:, 2, 0], H[:, 0, 1]
    # a quarter turn maps the one onto the other: cos and sin families, same frequencies;
    # 1e-9: round-off of the eigen-path
    np.testing.assert_allclose(Hx, Hz, rtol=0, atol=1e-9 * np.abs(Hz).max())
    # the vertical input drives no fore-aft force and the fore-aft none vertical
    assert np.abs(H[:, 0, 0]).max() < 1e-9 * np.abs(Hz).max()
    assert np.abs(H[:, 2, 1]).max() < 1e-9 * np.abs(Hz).max()


def test_fore_aft_hub_rigid_body_and_momentum_balance():
    """
    Low frequency: F_x per x_hub is omega^2 times the band mass, less what the road holds.

    In vacuo the band follows the rim rigidly below its ring modes. Free: F_x =
    omega^2 m x_hub. Loaded: the band's momentum balance gives F_x = omega^2 m x_hub +
    the road's x force on the band; the frictionless flat road holds no static x force
    (a horizontal shift maps it onto itself: no feed-through), but the radial patch
    pressure that holds the inertia load has an x component of order theta_p^2.
    """
    cfg = REAL.replace(cavity__enabled=False)
    t = cfg.tire
    m_band = t.density * t.thickness * 2 * np.pi * t.outer_radius * t.width
    f = np.array([0.5])
    w2 = (2 * np.pi * f) ** 2
    free = build_model(cfg, 'free', fore_aft=True).system
    Hf = free.frf(f, inputs=['hub-x'], outputs=['fx'])[0, 0, 0]
    # dynamic correction (f / f_n)^2 with f_n ~ 55 Hz: 1e-4 at 0.5 Hz; x10
    assert Hf.real / w2[0] == pytest.approx(m_band, rel=1e-3)
    loaded = build_model(cfg, 'deformed', fore_aft=True)
    assert np.all(loaded.system.D[:, loaded.system.input_names.index('hub-x')] == 0.0)
    Hl = loaded.system.frf(f, inputs=['hub-x'], outputs=['fx'])[0, 0, 0]
    # independent: the static contact reaction to the inertia load Gamma_x per unit
    # omega^2 x_hub, with the static basis, resolved along x
    from tirecav_core.contact import radial_force
    st = loaded.structure
    lam = st.contact_forces(st.rigid_participation()[0])
    road_x = radial_force(st.patch, lam @ st.patch.basis)[0]
    assert abs(road_x) < 0.05 * m_band           # theta_p^2 ~ 1e-2: a small share
    assert Hl.real / w2[0] == pytest.approx(m_band + road_x, rel=1e-3)


#: Every mode set of SMALL grown by half (the issue's convergence rule).
GROWN = {'model.structure_fmax_hz': 1050.0, 'model.cavity_fmax_hz': 1050.0,
         'model.residual_axial_order': 450, 'model.max_circ_order': 45,
         'model.max_axial_order': 14, 'model.cavity_max_circ_order': 18,
         'model.contact_points': 36}


def test_coupled_cavity_split_converges():
    """The split of the coupled peaks (F_z per z_hub, F_x per x_hub) as every set grows."""
    from tirecav_core.validation import cavity_split
    s0 = cavity_split(REAL)
    s1 = cavity_split(REAL.with_values(GROWN))
    # the peaks to 0.1 %, the convergence rule being 1 % on a peak
    for key in ('cavity_peak_vertical_hz', 'cavity_peak_fore_aft_hz'):
        assert s1[key] == pytest.approx(s0[key], rel=1e-3)
    # 3 %: the split is set by the flattened liner, whose patch is found by a corner
    # condition on a truncated pressure basis (the stiffness converges to 2 %, above);
    # measured 1.1 %
    assert s1['cavity_split_hz'] == pytest.approx(s0['cavity_split_hz'], rel=0.03)


def test_coupled_cavity_split_grows_with_load():
    """Fore-aft below vertical, the split growing faster than the load (Sakata 1990)."""
    from tirecav_core.validation import cavity_split
    loads = (2000.0, 4000.0, 6000.0)
    split = [cavity_split(REAL.with_values({'contact.static_load': W}))['cavity_split_hz']
             for W in loads]
    assert split[0] > 0.0
    per_newton = np.array(split) / np.array(loads)
    assert np.all(np.diff(per_newton) > 0.0)
    # measured 2-14 Hz at rated load over many passenger tires (Choi and Bolton 2020)
    assert 2.0 < split[1] < 14.0
