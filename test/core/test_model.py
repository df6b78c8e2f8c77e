"""The coupled tire-cavity model: coupling, oracle, passivity, reciprocity, seed findings."""

from conftest import SEED
import numpy as np
import pytest

from tirecav_core.cavity import cavity_modes
from tirecav_core.coupling import coupling_matrix, rim_wrench
from tirecav_core.errors import ParameterError
from tirecav_core.model import build_model
from tirecav_core.shell import dm_modes
from tirecav_core.validation import cavity_peak

CFG = SEED


@pytest.fixture(scope='module')
def free():
    return build_model(CFG, 'free')


@pytest.fixture(scope='module')
def deformed():
    return build_model(CFG, 'deformed')


def local_maxima(f, H):
    i = np.flatnonzero((H[1:-1] > H[:-2]) & (H[1:-1] > H[2:])) + 1
    return f[i], H[i]


def _quadrature_coupling(shell, cav):
    """S_jk = int psi_k(a) w_j dS by Gauss (x) and uniform (theta) quadrature."""
    a, L = CFG.tire.outer_radius, CFG.tire.width
    gx, wx = np.polynomial.legendre.leggauss(64)
    x = 0.5 * L * (gx + 1)
    wx = 0.5 * L * wx
    n_t = 96
    th = np.arange(n_t) * 2 * np.pi / n_t
    X, T = np.meshgrid(x, th, indexing='ij')
    W = (np.outer(wx, np.full(n_t, 2 * np.pi / n_t)) * a).ravel()
    psi = cav.shape(a, X.ravel(), T.ravel())
    w = shell.radial(X.ravel(), T.ravel())
    return (w * W[:, None]).T @ psi


def test_coupling_matrix_and_selection_rules():
    """Closed-form S equals quadrature; (0,1,0) meets only n = 1 and odd m (Tables 3.1-3.2)."""
    mm, nn = np.meshgrid(np.arange(1, 7), np.arange(0, 5), indexing='ij')
    shell = dm_modes(CFG.tire, mm, nn)
    cav = cavity_modes(CFG.tire, CFG.cavity, 1500.0, 4)
    S = coupling_matrix(shell, cav)
    S_q = _quadrature_coupling(shell, cav)
    scale = np.max(np.abs(S_q))
    # 64 Gauss points integrate sin(m pi x/L) cos(q pi x/L) to round-off.
    np.testing.assert_allclose(S / scale, S_q / scale, atol=1e-11)
    k010 = [i for i, lab in enumerate(cav.labels()) if lab == 'a:q0:p1:l0:cos'][0]
    nonzero = np.abs(S_q[:, k010]) > 1e-9 * scale
    assert np.all(shell.n[nonzero] == 1)
    assert np.all(shell.m[nonzero] % 2 == 1)
    assert np.all(shell.family[nonzero] == 0)
    assert np.any(nonzero)


def test_engine_matches_alpha_form_oracle(free):
    """
    The engine equals the acoustic-eliminated alpha form (seed 3.43-3.44) to 1e-8.

    The oracle eliminates the cavity analytically,
    ``P_k = omega^2 rho c^2 S_k^T q / (N_k (omega_k^2 - omega^2))`` (the k = 0 term is the
    gas spring), and solves the structural equation with the coupling by quadrature.
    """
    st = free.structure
    shell = st.retained
    cav = free.cavity
    rc2 = CFG.cavity.density * CFG.cavity.speed_of_sound ** 2
    S = _quadrature_coupling(shell, cav)
    S_basis = coupling_matrix(st.basis, cav)
    out_p = st.residual_output(S_basis)
    dyn = ~cav.is_static
    out_p[:, dyn] += rim_wrench(cav.select(np.flatnonzero(dyn)), CFG.tire.spindle_offset)
    f_point = st.point_force(0.5 * CFG.tire.width, 0.0)
    b = st.dynamic_load(f_point)
    D = st.residual_output(f_point)
    C = st.dynamic_output()
    k = shell.stiffness * (1 + 1j * CFG.tire.loss_factor)
    freq = np.array([5.0, 80.0, 121.0, 200.0, 214.0, 219.0, 221.1, 230.0, 300.0, 450.0])
    engine = free.system.frf(freq, inputs=['force'])[:, :, 0]
    for i, fr in enumerate(freq):
        w2 = (2 * np.pi * fr) ** 2
        g = w2 * rc2 / (cav.norm * (cav.omega ** 2 - w2))             # (n_cav,)
        Z = np.diag(k - w2) - (S * g) @ S.T
        q = np.linalg.solve(Z, b)
        P = g * (S.T @ q)
        y = C @ q + D + out_p @ P
        np.testing.assert_allclose(engine[i], y, rtol=1e-8, atol=1e-8 * np.max(np.abs(y)))


def _point_io(model, points):
    """Force columns and radial-displacement rows of shell points, full state layout."""
    st = model.structure
    n = model.system.n_states
    cols = []
    for x, th in points:
        col = np.zeros(n)
        col[:st.n_dynamic] = st.dynamic_load(st.point_force(x, th))
        cols.append(col)
    return np.array(cols).T


def _receptance(system, F, freq):
    """Direct dense solves of the dynamic stiffness (the reference path)."""
    Kc = system.K + 1j * system.K_loss
    out = []
    for fr in freq:
        w = 2 * np.pi * fr
        Z = Kc + 1j * w * system.C - w * w * system.M
        out.append(F.T @ np.linalg.solve(Z, F))
    return np.array(out)


@pytest.mark.parametrize('case', ['free', 'deformed'])
def test_reciprocity_and_passivity(case):
    """H12 = H21 for two shell points; Re of the driving-point mobility >= 0, 1-1000 Hz."""
    model = build_model(CFG, case, prune=False)
    L = CFG.tire.width
    F = _point_io(model, [(0.5 * L, np.pi / 2), (0.3 * L, 2.0)])
    freq = np.linspace(1.0, 1000.0, 1000)
    H = model.system.transfer(freq, F, F.T)
    # the eigen-decomposition path agrees with dense solves where they are affordable, to
    # the round-off its eigenvector basis amplifies: cond(V) * machine epsilon, x10
    H_direct = _receptance(model.system, F, freq[::100])
    lam, V_top, W = model.system._eig()
    rtol = max(1e-10, 10 * np.linalg.cond(W) * np.finfo(float).eps)
    np.testing.assert_allclose(H[::100], H_direct, rtol=rtol, atol=rtol * np.abs(H).max())
    scale = np.max(np.abs(H))
    # Reciprocity of the coupled (unsymmetric) system holds to round-off.
    np.testing.assert_allclose(H[:, 0, 1] / scale, H[:, 1, 0] / scale, atol=1e-10)
    mobility = 1j * 2 * np.pi * freq * H[:, 0, 0]
    assert np.all(mobility.real >= -1e-12 * np.abs(mobility))


@pytest.mark.parametrize('case, inp', [('free', 'force'), ('deformed', 'road')])
def test_cavity_peak_converges(case, inp):
    """|F_z| at the cavity peak moves < 1 % when every mode set grows by half."""
    base = build_model(CFG, case)
    grown = CFG.with_values({
        'model.max_axial_order': 14, 'model.max_circ_order': 68,
        'model.structure_fmax_hz': 2700.0, 'model.residual_axial_order': 3000,
        'model.cavity_fmax_hz': 2250.0, 'model.cavity_max_circ_order': 18,
        'model.contact_points': 36})
    big = build_model(grown, case)
    f010 = base.cavity.freq_hz[1]
    _, h0 = cavity_peak(base.system, inp, f010)
    _, h1 = cavity_peak(big.system, inp, f010)
    assert abs(h1 / h0 - 1) < 0.01


def test_free_cavity_peak_present_only_coupled(free):
    """In vacuo: no peak of |F_z| within 10 % of f_010; coupled: the largest one there."""
    f010 = free.cavity.freq_hz[1]
    vacuo = build_model(CFG.replace(cavity__enabled=False), 'free')
    f = np.arange(20.0, 400.0, 0.05)
    window = (f > 0.9 * f010) & (f < 1.1 * f010)
    H0 = np.abs(vacuo.system.frf(f, inputs=['force'], outputs=['fz'])[:, 0, 0])
    f0, _ = local_maxima(f[window], H0[window])
    assert f0.size == 0
    fc, hc = cavity_peak(free.system, 'force', f010)
    assert abs(fc / f010 - 1) < 0.1
    assert hc > H0[window].max()


def test_deformed_cavity_peak_dominates(deformed):
    """
    Deformed tire: the cavity peak of |F_z| exceeds every structural peak in 20-400 Hz.

    The seed (Figs. 3.14-3.15) says it dominates. In vacuo the patch-held tire has weak
    structural maxima inside +-10 % of f_010 (198 and 235 Hz, 1.1 x the static level),
    so the in vacuo check is a level one: the coupled peak stands 20 dB above them.
    """
    f010 = deformed.cavity.freq_hz[1]
    f = np.arange(20.0, 400.0, 0.05)
    H = np.abs(deformed.system.frf(f, inputs=['road'], outputs=['fz'])[:, 0, 0])
    fp, hp = local_maxima(f, H)
    outside = (fp < 0.9 * f010) | (fp > 1.1 * f010)
    fc, hc = cavity_peak(deformed.system, 'road', f010)
    assert abs(fc / f010 - 1) < 0.1
    assert hc > hp[outside].max()
    vacuo = build_model(CFG.replace(cavity__enabled=False), 'deformed')
    window = (f > 0.9 * f010) & (f < 1.1 * f010)
    H0 = np.abs(vacuo.system.frf(f[window], inputs=['road'], outputs=['fz'])[:, 0, 0])
    assert 20 * np.log10(hc / H0.max()) > 20.0


@pytest.mark.parametrize('case, inp', [('free', 'force'), ('deformed', 'road')])
def test_structural_damping_effect_on_cavity_peak(case, inp):
    """
    Raising the shell loss factor 0.03 -> 0.06 lowers the cavity peak (seed disagrees).

    With undamped gas the shell is the only loss at the coupled cavity resonance, so the
    peak follows 1 / eta like a structural one: the computed drop is 5.5-6.0 dB, not the
    'barely' of the seed (docs/validation.md). The test pins the physics: the drop lies
    between 3 dB and the 6.02 dB of a pure 1/eta law.
    """
    a = build_model(CFG, case)
    b = build_model(CFG.replace(tire__loss_factor=0.06), case)
    f010 = a.cavity.freq_hz[1]
    drop = 20 * np.log10(cavity_peak(a.system, inp, f010)[1]
                         / cavity_peak(b.system, inp, f010)[1])
    assert 3.0 < drop < 20 * np.log10(2.0) + 0.05


def test_rim_path_is_switchable_and_separate(free):
    """Output with the rim path minus output without it is the rim wrench alone."""
    no_rim = build_model(CFG.replace(output__rim_pressure_path=False), 'free')
    f = np.linspace(150.0, 300.0, 301)
    H = free.system.frf(f, inputs=['force'])
    H0 = no_rim.system.frf(f, inputs=['force'])
    diff = np.abs(H - H0)[:, 2, 0]
    assert diff.max() > 1e-3 * np.abs(H[:, 2, 0]).max()       # the path matters
    # and it acts through the p = 1 cavity modes only: nothing far below the cavity band
    low = no_rim.system.frf([5.0], inputs=['force'])[0, 2, 0]
    assert abs(free.system.frf([5.0], inputs=['force'])[0, 2, 0] - low) < 1e-4 * abs(low)


def test_static_contact(deformed):
    """Patch angle (seed 2.24), wheel load equals the integrated contact pressure."""
    c = deformed.contact
    a = CFG.tire.outer_radius
    assert c.half_angle_deg == pytest.approx(np.degrees(np.arccos((a - 0.01) / a)), rel=1e-12)
    # seed p. 27: boundary at 165.6 deg from the top, i.e. 14.4 deg from the patch centre
    assert c.half_angle_deg == pytest.approx(180.0 - 165.6, abs=0.05)
    # 0.5 %: the bead reactions of the static field against the patch pressure
    assert c.preload[2] == pytest.approx(c.contact_force[2], rel=0.005)
    assert c.wheel_load > 0 and c.peak_pressure > 0
    # loss of contact by force: W + k eps > 0 with k the held patch's vertical stiffness
    k = (deformed.structure.output_basis @ c.unit_field)[2]
    assert c.release_depth == pytest.approx(c.contact_force[2] / k, rel=0.005)
    assert c.in_contact(-0.999 * c.release_depth) and not c.in_contact(-c.release_depth)


@pytest.mark.parametrize('values, name', [
    ({'contact.static_depth': 0.2}, 'contact.static_depth'),
    ({'contact.static_depth': float('nan')}, 'contact.static_depth'),
    ({'cavity.speed_of_sound': -1.0}, 'cavity.speed_of_sound'),
    ({'cavity.density': -1.0}, 'cavity.density'),
], ids=['depth-over-section', 'nan-depth', 'negative-c', 'negative-density'])
def test_bad_input(values, name):
    """Bad values raise ParameterError naming the parameter."""
    with pytest.raises(ParameterError, match=name.replace('.', r'\.')):
        build_model(CFG.with_values(values), 'deformed')


def test_pruning_keeps_the_transfer_function():
    """Dropping unreachable states leaves every FRF unchanged."""
    for case in ('free', 'deformed'):
        full = build_model(CFG, case, prune=False).system
        pruned = build_model(CFG, case).system
        assert pruned.n_states < full.n_states
        f = np.linspace(1.0, 500.0, 12)
        H, H0 = pruned.frf(f), full.frf(f, method='direct')
        np.testing.assert_allclose(H, H0, atol=1e-9 * np.abs(H0).max())


@pytest.mark.parametrize('case, inp', [('free', 'force'), ('deformed', 'road')])
@pytest.mark.parametrize('controls', [{}, {'controls.acoustic_damping.enabled': True},
                                      {'controls.secondary_cavities.enabled': True}],
                         ids=['plain', 'acoustic-damping', 'tubes'])
def test_viscous_equivalent_keeps_the_cavity_peak(case, inp, controls):
    """
    The coupled-mode viscous form keeps the cavity peak of the hysteretic model (0.1 dB).

    The coupled cavity mode draws its loss from shell modes far below it; mapping each
    coordinate at its own resonance over-damps it (checked to be worse here), while the
    coupled-mode mapping matches the dissipation at every coupled resonance. 0.1 dB: half
    the time domain's 0.2 dB budget; a single mode differs by eta^2 / 8 (1e-3 dB).
    """
    model = build_model(CFG.with_values(controls), case)
    f010 = model.cavity.freq_hz[1]
    ref = cavity_peak(model.system, inp, f010)[1]
    coupled = cavity_peak(model.system.viscous_equivalent(), inp, f010)[1]
    uncoupled = cavity_peak(model.system.viscous_equivalent('uncoupled'), inp, f010)[1]
    assert abs(20 * np.log10(coupled / ref)) < 0.1
    assert abs(np.log(coupled / ref)) <= abs(np.log(uncoupled / ref))


@pytest.fixture(scope='module')
def sloped():
    """Return the default tire (sidewalls, load-set patch) with the road-slope input."""
    from tirecav_core.parameters import ModelConfig
    return build_model(ModelConfig.default(), 'deformed', road_slope=True)


def test_road_slope_static_limit(sloped):
    """
    A constant slope beta: the turned contact traction's resultant, docs/model.md 10.

    Laws (independent quadratures over the patch): the band's momentum balance puts on
    the hub every load on the band, the tangential traction ``beta p_c e_th`` (x
    resultant ``-beta W`` exactly) plus the held patch's radial reaction R_x
    (``Structure.contact_forces`` of the same load); the radial reaction has no moment
    about the spin axis, so ``M_y = a beta int p_c dA``; the force line lies in the band's
    mid-plane, ``y_c = d + L_T / 2`` from the spindle point, so ``M_z = -y_c F_x``.
    """
    from tirecav_core.contact import radial_force
    from tirecav_core.model import slope_load
    c, st, tire = sloped.contact, sloped.structure, sloped.config.tire
    W = c.contact_force[2]
    p, area = c.pressure(), c.patch.area
    react = radial_force(c.patch, st.contact_forces(slope_load(st, c)) @ c.patch.basis)
    H = sloped.system.frf(np.array([0.5]), inputs=['road-slope'])[0, :, 0]
    fx, fy, fz, mx, my, mz = H.real
    # 0.5 Hz against statics: the inertia of the lowest antisymmetric mode (~ 50 Hz)
    # enters as (f / f_1)^2 = 1e-4; 1e-3 leaves room for the residual pseudo-modes.
    assert fx == pytest.approx(-W + react[0], rel=1e-3)
    assert my == pytest.approx(tire.outer_radius * np.sum(-p * area), rel=1e-3)
    assert mz == pytest.approx(-(tire.spindle_offset + 0.5 * tire.width) * fx, rel=1e-3)
    # the even pressure turned gives no vertical, lateral or roll resultant
    assert max(abs(fy), abs(fz), abs(mx)) < 1e-9 * W
    # Against the rigid-contact idealisation F_x = -beta W, M_y = (a - h) beta W: the held
    # patch takes back R_x (4.4 % of W on this tire, it pushes forward), and the traction
    # acts on the band's mid-surface at radius a: M_y / W = a <1 / cos th>_p lies between
    # a and a / cos th_p, at most a (1 / cos th_p - 1) + h above the road line a - h.
    a, h, th_p = tire.outer_radius, c.static_depth, c.patch.half_angle
    assert 0.0 < react[0] / W < 0.1
    assert fx / -W == pytest.approx(1.0 - react[0] / W, rel=1e-3)
    assert 0.0 < my / W - (a - h) <= a * (1.0 / np.cos(th_p) - 1.0) + h


def test_road_slope_leaves_the_vertical_inputs_alone(sloped):
    """Adding road-slope changes no FRF of road and hub (the antisymmetric family added)."""
    from tirecav_core.parameters import ModelConfig
    plain = build_model(ModelConfig.default(), 'deformed').system
    f = np.array([5.0, 150.0, 215.0, 230.0, 400.0])
    H0 = plain.frf(f, inputs=['road', 'hub'])
    H1 = sloped.system.frf(f, inputs=['road', 'hub'])
    # the same matrices block for block; the added states are unreachable from road/hub
    np.testing.assert_allclose(H1, H0, rtol=1e-9, atol=1e-9 * np.abs(H0).max())


def test_road_slope_reciprocal_and_passive():
    """
    The slope load and a shell point force: H12 = H21; Re of the slope's mobility >= 0.

    The collocated output of the slope input is its work-conjugate, ``f_slope . q`` (the
    patch's tangential displacement weighted by the static pressure), 1-1000 Hz.
    """
    from tirecav_core.model import slope_load
    model = build_model(CFG, 'deformed', prune=False, road_slope=True)
    st = model.structure
    col = np.zeros(model.system.n_states)
    col[:st.n_dynamic] = st.dynamic_load(slope_load(st, model.contact))
    point = _point_io(model, [(0.3 * CFG.tire.width, 2.0)])[:, 0]
    F = np.column_stack([col, point])
    freq = np.linspace(1.0, 1000.0, 1000)
    H = model.system.transfer(freq, F, F.T)
    scale = np.max(np.abs(H))
    np.testing.assert_allclose(H[:, 0, 1] / scale, H[:, 1, 0] / scale, atol=1e-10)
    mobility = 1j * 2 * np.pi * freq * H[:, 0, 0]
    assert np.all(mobility.real >= -1e-12 * np.abs(mobility))


def test_road_slope_needs_the_patch():
    """The free tire has no patch to turn: refused, naming road_slope."""
    with pytest.raises(ParameterError, match='road_slope'):
        build_model(CFG, 'free', road_slope=True)
