"""Tests of tirecav_core.secondary: tubes, pistons, screens, couplings, passivity, errors."""

from dataclasses import fields, replace
import math
import warnings

from conftest import SEED, SEED_PRESET_PATH
import numpy as np
import pytest
from scipy import linalg
from scipy.optimize import brentq

from tirecav_cli import run_tirecav
from tirecav_core.coupling import CavityBlock
from tirecav_core.errors import ParameterError, TirecavWarning
from tirecav_core.model import build_model
from tirecav_core.parameters import ScreenParameters
from tirecav_core.secondary import (AIR_VISCOSITY, FLANGED_END_CORRECTION,
                                    screen_impedance, tubes)

SC = 'controls.secondary_cavities.'
BASE = SEED
TUBES_ON = BASE.with_values({SC + 'enabled': True})
PERFORATE = TUBES_ON.with_values({SC + 'screen.model': 'perforate'})
RHO = BASE.cavity.density
C0 = BASE.cavity.speed_of_sound


def _tube(config=TUBES_ON, **changes):
    values = {SC + k.replace('__', '.'): v for k, v in changes.items()}
    return tubes(config.with_values(values))[0]


def _resonances_hz(tube):
    """Undamped resonances of the tube against a zero-pressure mouth (scipy eig of K, M)."""
    M, _, K = tube.matrices()
    lam = linalg.eigvals(K, M)
    return np.sort(np.sqrt(lam.real)) / (2.0 * math.pi)


def _exact_quarter_wave_hz(tube, count):
    """
    Roots of the continuous tube with the end mass rho delta at an open mouth.

    Closed at xi = L, p(0) + rho delta u'(0) = 0 with p = cos(k (L - xi)): the mouth
    condition is cot(kL) = kL delta / L (the end-corrected quarter-wave tube); one root
    in each (i pi, (i + 1/2) pi).
    """
    d, L = tube.end_correction, tube.length
    roots = [brentq(lambda x: 1.0 / math.tan(x) - x * d / L, i * math.pi + 1e-12,
                    (i + 0.5) * math.pi) for i in range(count)]
    return np.array(roots) * tube.speed_of_sound / (2.0 * math.pi * L)


# --------------------------------------------------------------------------------------
# The tube alone
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize('modes,count', [(4, 2), (16, 4)], ids=['4-modes', '16-modes'])
def test_tube_alone_is_a_quarter_wave_resonator(modes, count):
    """
    Closed tube, open mouth (no screen, mouth pressure 0): f_i = c (2i+1) / (4 (L + delta)).

    The end correction delta = 8 r / (3 pi) is on (the piston needs the mouth's air
    mass), so the ideal formula is tested with L + delta (seed 4.14 has L alone).
    """
    tube = _tube(screen__model='none', modes=modes)
    f = _resonances_hz(tube)
    i = np.arange(count)
    ideal = tube.speed_of_sound * (2 * i + 1) / (4.0 * (tube.length + tube.end_correction))
    print(f'\nN = {modes}: resonances {np.round(f[:count], 3)} Hz, '
          f'c (2i+1) / (4 (L + delta)) = {np.round(ideal, 3)} Hz, '
          f'delta = {1e3 * tube.end_correction:.2f} mm')
    # Tolerance of the issue (Cavity-resonance controls): 0.5 %. The lumped end mass
    # differs from L + delta at O((k delta)^2): 0.02 % for i = 0, 0.3 % for i = 3 here.
    np.testing.assert_allclose(f[:count], ideal, rtol=5e-3)
    # Against the exact continuous solution with the same end mass: after the
    # residual-mass correction the truncation error is of relative order
    # (omega / omega_{N+1})^2 times the tail's share; measured 0.016 % (i = 0) and 0.15 %
    # (i = 1) at N = 4, below 0.1 % for i <= 3 at N = 16.
    exact = _exact_quarter_wave_hz(tube, count)
    print(f'exact continuous tube: {np.round(exact, 3)} Hz')
    np.testing.assert_allclose(f[0], exact[0], rtol=3e-4)
    np.testing.assert_allclose(f[:count], exact, rtol=2e-3)


def test_residual_mass_makes_few_tube_modes_converge():
    """The truncated-mode mass: 4 modes give the first resonance of 64 modes to 0.02 %."""
    tube4 = _tube(screen__model='none', modes=4)
    f4 = _resonances_hz(tube4)[0]
    f64 = _resonances_hz(_tube(screen__model='none', modes=50))[0]
    M, _, K = tube4.matrices()
    M[-1, -1] -= tube4.area * tube4.residual_mass          # the same 4 modes, no correction
    f4_plain = np.sort(np.sqrt(linalg.eigvals(K, M).real))[0] / (2.0 * math.pi)
    print(f'\nfirst resonance: 4 modes {f4:.3f} Hz, 50 modes {f64:.3f} Hz, 4 modes without '
          f'the residual mass {f4_plain:.3f} Hz ({100 * (f4_plain / f64 - 1):+.2f} %)')
    # Without the correction 4 modes miss by several % (the tail of 2 x^2 / (x^2 - i^2
    # pi^2) at x = pi / 2); with it the error is the next order (measured 1e-4).
    assert f4 == pytest.approx(f64, rel=3e-4)
    assert abs(f4_plain / f64 - 1.0) > 0.01
    tube = _tube(modes=4)
    head = sum(1.0 / i ** 2 for i in range(1, 5))
    # Closed form: the whole column has rho L / 3 = (2 rho L / pi^2) pi^2 / 6.
    assert tube.residual_mass == pytest.approx(
        2.0 * RHO * tube.length / math.pi ** 2 * (math.pi ** 2 / 6.0 - head), rel=1e-14)


# --------------------------------------------------------------------------------------
# Couplings and signs
# --------------------------------------------------------------------------------------


@pytest.fixture(scope='module')
def tube_model():
    """Free tire with the default two tubes (0 and 90 deg), every state kept."""
    return build_model(TUBES_ON, 'free', prune=False)


def _index(system, prefix):
    return np.array([i for i, lab in enumerate(system.state_labels) if lab.startswith(prefix)])


def test_quasi_static_piston_push_moves_both_gas_springs(tube_model):
    """
    A piston pushed into the tube lowers P_0 by rho c^2 A zeta / V, raises T_0 by / V_j.

    The generalised forces of the unit piston displacement (column of K) are read back:
    shell rows are ``-s0 P_0``, the piston row is ``A (T_0 - P_0)``. V = pi (a^2 - b^2) L_T
    and V_j = pi r^2 L_j are computed here from the geometry.
    """
    s = tube_model.system
    tire = TUBES_ON.tire
    V = math.pi * (tire.outer_radius ** 2 - tire.rim_radius ** 2) * tire.width
    tube = tubes(TUBES_ON)[0]
    A = math.pi * tube.radius ** 2
    V_j = A * tube.length
    z = _index(s, 't:0:zeta')[0]
    n_s = tube_model.structure.n_dynamic
    column = s.K[:, z]
    # s0 = int w dS per shell coordinate, rebuilt from the coupling matrix of the model.
    from tirecav_core.coupling import coupling_matrix
    S = coupling_matrix(tube_model.structure.basis, tube_model.cavity)
    s0 = tube_model.structure.dynamic_load(S[:, tube_model.cavity.is_static][:, 0])
    p0 = -float(np.linalg.lstsq(s0[:, None], column[:n_s], rcond=None)[0][0])
    rc2 = RHO * C0 ** 2
    # Volumes to 1e-12: the cavity norm of the (0,0,0) mode is (a^2 - b^2)/2 * 2 pi L_T.
    assert p0 == pytest.approx(-rc2 * A / V, rel=1e-10)
    t0 = column[z] / A + p0
    assert t0 == pytest.approx(rc2 * A / V_j, rel=1e-10)
    # Both tubes share the main cavity: pushing piston 0 lowers the pressure at mouth 1.
    z1 = _index(s, 't:1:zeta')[0]
    assert s.K[z1, z] == pytest.approx(-A * p0, rel=1e-10)


@pytest.mark.parametrize('phi_deg', [0.0, 30.0], ids=['phi0', 'phi30'])
def test_mouth_source_is_the_mode_shape_at_the_turned_mouth(phi_deg):
    """
    M coupling (cavity row, piston column) = A psi_k(b, x_j, th_j0 + phi).

    Checked on the (0,1,0) pair: psi = R(b) cos th (cos) and R(b) sin th (sin), with
    R(b) = 0.9786 of the scaled radial shape (docs/cavity.md), here re-evaluated by the
    cavity modes themselves.
    """
    model = build_model(TUBES_ON, 'free', wheel_angle_rad=math.radians(phi_deg), prune=False)
    s = model.system
    cav = model.cavity
    dyn = np.flatnonzero(~cav.is_static)
    k_cos = [i for i, lab in enumerate(s.state_labels) if lab == 'a:q0:p1:l0:cos'][0]
    k_sin = [i for i, lab in enumerate(s.state_labels) if lab == 'a:q0:p1:l0:sin'][0]
    R_b = cav.radial([TUBES_ON.tire.rim_radius])[0, dyn[0]]
    A = math.pi * TUBES_ON.secondary_cavities.radius ** 2
    for j, th0 in enumerate(TUBES_ON.secondary_cavities.angles_deg):
        z = _index(s, f't:{j}:zeta')[0]
        th = math.radians(th0 + phi_deg)
        # 1e-12: the same Bessel evaluation, products of O(1) numbers.
        assert s.M[k_cos, z] == pytest.approx(A * R_b * math.cos(th), abs=1e-12 * A)
        assert s.M[k_sin, z] == pytest.approx(A * R_b * math.sin(th), abs=1e-12 * A)
        # The piston feels the mode's pressure: K (piston row, mode column) = -A psi.
        assert s.K[z, k_cos] == pytest.approx(-A * R_b * math.cos(th), abs=1e-12 * A)


def test_tube_rows_see_the_piston_with_the_opposite_sign(tube_model):
    """The piston moves into the tube air: tube rows -A zeta'' (M), piston row +A T_i (K)."""
    s = tube_model.system
    tube = tubes(TUBES_ON)[0]
    z = _index(s, 't:0:zeta')[0]
    modes = _index(s, 't:0:')[:-1]
    assert np.all(s.M[modes, z] == -tube.area)
    assert np.all(s.K[z, modes] == tube.area)


def _green_driving_point(model, freq_hz, kept):
    """
    Driving-point displacement of the free tire from the seed's Green's-function form.

    The acoustic states are eliminated as in seed 4.3-4.13 (signs of this model): with
    ``G(y|y0) = sum_k psi_k(y) psi_k(y0) / (N_k (k_k^2 (1 + i eta_A) - k^2))`` (uniform
    mode included, k = omega / c), the pressure is ``p = rho omega^2 (int G w dS + sum_j A_j
    G(y|m_j) zeta_j)``; the tube's mouth pressure is the closed form of seed 4.5,
    ``p_j(0) = rho c^2 k cot(k L_j) zeta_j`` (all tube modes); the piston balance
    ``A (-omega^2 rho delta + i omega R) zeta_j + A p_j(0) - A p(m_j) = 0`` gives the
    z-matrix of 4.7-4.8, and the shell's alpha terms (4.13) follow. Only the coupling
    integrals S and the mode shapes come from the model. ``kept``: the shell coordinates
    the pruned system retains (the others have no cavity coupling, S = 0).
    """
    from tirecav_core.coupling import coupling_matrix
    cfg = model.config
    st, cav = model.structure, model.cavity
    tl = tubes(cfg)
    rho, c = cfg.cavity.density, cfg.cavity.speed_of_sound
    eta = cfg.tire.loss_factor
    eta_a = cfg.acoustic_damping.loss_factor if cfg.acoustic_damping.enabled else 0.0
    S = st.dynamic_load(coupling_matrix(st.basis, cav))[kept]
    psi = cav.shape(np.full(len(tl), cfg.tire.rim_radius),
                    np.array([t.axial_position for t in tl]),
                    np.array([t.angle_rad for t in tl]))
    A = np.array([t.area for t in tl])
    length, m, R = tl[0].length, RHO * tl[0].end_correction, tl[0].resistance
    g = st.dynamic_load(st.point_force(cfg.excitation.axial_fraction * cfg.tire.width,
                                       math.radians(cfg.excitation.angle_deg)))[kept]
    omega_s = st.omega[kept]
    loss = np.where(cav.is_static, 1.0, 1.0 + 1j * eta_a)
    n_s, n_t = g.size, A.size
    out = []
    for fr in freq_hz:
        w = 2 * math.pi * fr
        k = w / c
        D = cav.norm * ((cav.omega / c) ** 2 * loss - k ** 2)
        Gss, Gsm, Gmm = (S / D) @ S.T, (S / D) @ psi.T, (psi / D) @ psi.T
        Z = np.zeros((n_s + n_t, n_s + n_t), dtype=complex)
        Z[:n_s, :n_s] = np.diag(omega_s ** 2 * (1 + 1j * eta) - w * w) - rho * w * w * Gss
        Z[:n_s, n_s:] = -rho * w * w * Gsm * A
        Z[n_s:, :n_s] = Z[:n_s, n_s:].T
        Z[n_s:, n_s:] = (np.diag(A * (-w * w * m + 1j * w * R) + A * rho * c * c * k
                                 / np.tan(k * length))
                         - rho * w * w * np.outer(A, A) * Gmm)
        x = np.linalg.solve(Z, np.concatenate([g, np.zeros(n_t)]))
        out.append(g @ x[:n_s])
    return np.array(out), g


@pytest.mark.parametrize('modes,rtol', [(50, 5e-6), (4, 5e-3)], ids=['50-modes', '4-modes'])
def test_assembled_system_equals_the_seed_greens_function_form(modes, rtol):
    """
    The assembled matrices and the seed's eliminated form (4.7-4.13) give the same shell.

    Driving-point displacement (of the shell coordinates that couple) over 20-400 Hz,
    tubes at 20/110 deg, acoustic loss 0.03.
    The two differ only by the tube's truncated modes (closed form vs N modes plus the
    residual mass): measured 7e-7 with 50 modes, 1e-3 with 4 (the default).
    """
    cfg = TUBES_ON.with_values({SC + 'modes': modes, SC + 'angles_deg': [20.0, 110.0],
                                'controls.acoustic_damping.enabled': True,
                                'controls.acoustic_damping.loss_factor': 0.03})
    model = build_model(cfg, 'free')
    s = model.system
    kept = [i for i, lab in enumerate(model.structure.labels) if lab in s.state_labels]
    f = np.linspace(20.0, 400.0, 39)
    w_green, g = _green_driving_point(model, f, kept)
    idx = [s.state_labels.index(model.structure.labels[i]) for i in kept]
    w_model = s.response(f, [1.0, 0.0])[:, idx] @ g
    err = np.abs(w_model - w_green) / np.abs(w_green)
    print(f'\n{modes} tube modes: largest relative difference {err.max():.2e}')
    assert err.max() < rtol


def test_tubes_add_no_wrench_except_through_the_cavity(tube_model):
    """Only the pistons' P_0 reaches the wrench, as the static correction uniform_output."""
    s = tube_model.system
    rows = _index(s, 't:')
    pistons = _index(s, 't:0:zeta').tolist() + _index(s, 't:1:zeta').tolist()
    others = [i for i in rows if i not in pistons]
    assert np.all(s.Cx[:, others] == 0.0)
    assert np.all(s.Cx[:, pistons[0]] == s.Cx[:, pistons[1]])


def test_tube_air_momentum_is_small():
    """
    The neglected force of the tube air on the wheel is a few % of the controlled peak.

    For a straight tube the air's momentum balance gives the force on the wheel exactly:
    ``A (p(L) - p(0))`` along the axis (closed end minus mouth: Euler's equation
    integrated over the tube air), plus the slug at the mouth ``A rho delta
    omega^2 zeta``. It is evaluated from the tube states (``p(0) - p(L) = sum_i (1 -
    (-1)^i) T_i`` plus the residual-mode term ``m_res zeta''``) against max |F_z| in the
    window of the tubes' own response. Measured: 4.3 % (tube at 0 deg), 1.6 % (90 deg).
    """
    model = build_model(TUBES_ON, 'free')
    s = model.system
    labels = list(s.state_labels)
    tube = tubes(TUBES_ON)[0]
    f = np.linspace(190.0, 250.0, 301)
    w = 2 * math.pi * f
    x = s.response(f, [1.0, 0.0])
    fz = np.abs(s.frf(f, inputs=['force'], outputs=['fz'])[:, 0, 0])
    odd = 1.0 - (-1.0) ** np.arange(1, tube.modes + 1)
    for j in (0, 1):
        modes = [labels.index(f't:{j}:{i}') for i in range(1, tube.modes + 1)]
        z = labels.index(f't:{j}:zeta')
        dp = x[:, modes] @ odd - tube.residual_mass * w ** 2 * x[:, z]
        force = tube.area * (np.abs(dp) + RHO * tube.end_correction * w ** 2
                             * np.abs(x[:, z]))
        share = force[np.argmax(fz)] / fz.max()
        print(f'\ntube {j}: tube-air force / |F_z| at the controlled peak {share:.3%}, '
              f'largest tube-air force / largest |F_z| {force.max() / fz.max():.3%}')
        # A model-form estimate (a straight tube, the worst direction); 10 % bounds what
        # the neglect may cost the quoted reductions (< 1 dB).
        assert force.max() / fz.max() < 0.1


def test_deformed_case_uniform_pressure_at_the_mouths():
    """
    The held patch's volume change raises P_0 at the mouths: A_j P_0(u) on the pistons.

    P_0 per unit input is ``-+ (rho c^2 / V) dv`` (road, hub) with dv = int w dS of the
    patch field per unit eps, computed here from the contact solution and the coupling
    matrix. With ``CavityBlock.uniform_input`` the piston rows must carry ``A_j P_0``;
    without it a TirecavWarning says the term is missing (never silently), and its size is
    printed: the FRF with the term added by hand against the model's.
    """
    from tirecav_core.coupling import coupling_matrix
    has_field = 'uniform_input' in {f.name for f in fields(CavityBlock)}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        model = build_model(TUBES_ON, 'deformed')
    ours = [w for w in caught if issubclass(w.category, TirecavWarning)
            and 'uniform' in str(w.message)]
    assert bool(ours) != has_field
    s = model.system
    cav = model.cavity
    S0 = coupling_matrix(model.structure.basis, cav)[:, cav.is_static][:, 0]
    dv = float(S0 @ model.contact.unit_field)
    g = RHO * C0 ** 2 / cav.norm[cav.is_static][0]
    A = tubes(TUBES_ON)[0].area
    pistons = [_index(s, f't:{j}:zeta')[0] for j in (0, 1)]
    expected = np.array([-g * dv * A, g * dv * A])            # per m of road, of hub
    if has_field:
        np.testing.assert_allclose(s.B[pistons], np.tile(expected, (2, 1)), rtol=1e-10)
        return
    assert np.all(s.B[pistons] == 0.0)
    B = s.B.copy()
    B[pistons] += expected
    f = np.linspace(184.0, 249.0, 651)
    H = np.abs(s.frf(f, inputs=['road'], outputs=['fz'])[:, 0, 0])
    H_full = np.abs(replace(s, B=B).frf(f, inputs=['road'], outputs=['fz'])[:, 0, 0])
    change = 20 * np.log10(H_full / H)
    print(f'\ndeformed tire: P_0 per m of road {-g * dv:.4g} Pa/m; the missing mouth term '
          f'changes |F_z| by at most {np.abs(change).max():.3f} dB in 184-249 Hz and the '
          f'cavity peak by {20 * np.log10(H_full.max() / H.max()):+.3f} dB')
    assert np.all(np.isfinite(change))


# --------------------------------------------------------------------------------------
# Screens
# --------------------------------------------------------------------------------------


def test_perforate_is_seed_f1():
    """Z_s / (rho c) of seed F.1 (Ingard and Ising), written out here independently."""
    screen = ScreenParameters(model='perforate', thickness=0.00075, hole_radius=0.00075,
                              open_area=0.05)
    omega = 2 * math.pi * np.array([50.0, 130.0, 232.6, 1000.0])
    t, d, sigma, mu = 0.00075, 0.0015, 0.05, AIR_VISCOSITY
    f1 = (np.sqrt(8 * mu * RHO * omega) / (RHO * C0 * sigma) * (1 + t / d)
          + 1j * omega / (C0 * sigma) * (t + 8 * d / (3 * math.pi)))
    z = screen_impedance(screen, RHO, C0, omega) / (RHO * C0)
    # Same arithmetic in another order: 1e-13.
    np.testing.assert_allclose(z, f1, rtol=1e-13)
    # Resistance grows as sqrt(omega), reactance as omega (App. F, Figs. F.1-F.2).
    z4 = screen_impedance(screen, RHO, C0, 4 * omega)
    np.testing.assert_allclose(z4.real, 2 * (z * RHO * C0).real, rtol=1e-13)
    np.testing.assert_allclose(z4.imag, 4 * (z * RHO * C0).imag, rtol=1e-13)


def test_resistive_and_none_screens():
    """Resistive: R = 0.02 rho c, no reactance; none: 0. The piston keeps rho delta."""
    w = np.array([100.0, 1000.0])
    r = screen_impedance(ScreenParameters(model='resistive', resistance_rho_c=0.02),
                         RHO, C0, w)
    np.testing.assert_allclose(r, 0.02 * RHO * C0, rtol=1e-15)
    assert np.all(screen_impedance(ScreenParameters(model='none'), RHO, C0, w) == 0)
    tube = _tube(screen__model='none')
    assert tube.end_correction == pytest.approx(8 * tube.radius / (3 * math.pi), rel=1e-15)
    assert FLANGED_END_CORRECTION == pytest.approx(0.8488263631567751, rel=1e-15)
    assert tube.surface_mass == pytest.approx(RHO * tube.end_correction
                                              + tube.residual_mass, rel=1e-14)


def test_perforate_frequency_term_restores_the_exact_resistance():
    """C carries R(omega_t); g(omega) adds i omega A (R(omega) - R(omega_t)) exactly."""
    tube = tubes(PERFORATE)[0]
    g = tube.frequency_term()
    for f in (50.0, tube.tuning_omega / (2 * math.pi), 900.0):
        w = 2 * math.pi * f
        exact = 1j * w * tube.area * tube.screen_impedance(w).real
        total = 1j * w * tube.area * tube.resistance + g(w)
        assert total == pytest.approx(exact, rel=1e-13)
    assert g(tube.tuning_omega) == pytest.approx(0.0, abs=1e-12)


# --------------------------------------------------------------------------------------
# The coupled system: passivity and the two frequency-domain solvers
# --------------------------------------------------------------------------------------


def _driving_point_mobility(model, freq_hz):
    """Radial velocity / force at the point force, exact dynamic stiffness (extra terms)."""
    s = model.system
    st = model.structure
    cfg = model.config
    g = st.dynamic_load(st.point_force(cfg.excitation.axial_fraction * cfg.tire.width,
                                       math.radians(cfg.excitation.angle_deg)))
    row = np.zeros((1, s.n_states))
    for i, lab in enumerate(st.labels):
        if lab in s.state_labels:
            row[0, s.state_labels.index(lab)] = g[i]
    # a displacement readout: no loss share (Cx_loss is that of the wrench rows)
    w_sys = replace(s, Cx=row, Cx_loss=np.zeros_like(row), D=np.zeros((1, len(s.input_names))),
                    output_names=('w',))
    H = w_sys.frf(freq_hz, inputs=[s.input_names[0]])[:, 0, 0]
    return 1j * 2 * math.pi * freq_hz * H


@pytest.mark.parametrize('screen', ['none', 'resistive', 'perforate'])
def test_passive_with_tubes(screen):
    """Re of the driving-point mobility >= 0 over 1-1000 Hz (model-notes item 7)."""
    cfg = TUBES_ON.with_values({SC + 'screen.model': screen,
                                SC + 'angles_deg': [20.0, 110.0]})
    model = build_model(cfg, 'free')
    f = np.concatenate([np.linspace(1.0, 1000.0, 2000), np.linspace(180.0, 260.0, 801)])
    Y = _driving_point_mobility(model, f)
    print(f'\n{screen}: min Re Y / max |Y| = {Y.real.min() / np.abs(Y).max():.3e}')
    # Round-off of the eigen-solution is ~1e-12 of max |Y|; a sign error in a coupling
    # gives Re Y < 0 of the order of the coupling itself.
    assert Y.real.min() >= -1e-10 * np.abs(Y).max()


def _balanced(system):
    """
    Return the system in coordinates x = T z, T = diag(|M_ii|^-1/2) (unit mass diagonal).

    ``T Z T z = T B u`` and ``y = Cx T z``: the transfer function is unchanged, the
    eigenvector basis of the first-order form is far better conditioned (the shell
    coordinates have M = 1, the acoustic states ~1e-7, the tube states ~1e-9).
    """
    t = 1.0 / np.sqrt(np.abs(np.diag(system.M)))
    T = np.diag(t)
    return replace(system, M=T @ system.M @ T, C=T @ system.C @ T, K=T @ system.K @ T,
                   K_loss=T @ system.K_loss @ T, B=T @ system.B, B_acc=T @ system.B_acc,
                   Cx=system.Cx @ T, Cx_loss=system.Cx_loss @ T,
                   extra=tuple((T @ P, Q @ T, g) for P, Q, g in system.extra))


def test_eig_and_direct_agree_with_the_perforate_term():
    """
    The 'eig' FRF (Woodbury for the sqrt(omega) term) equals 'direct' to 1e-8.

    Checked on the mass-balanced coordinates (same transfer function), where the
    eigenvector basis has a condition number ~1e7 and 1e-8 of a channel's largest value
    is within reach of double precision. In the model's own coordinates the condition
    number is ~1e11 (shell, cavity and tube states differ by 1e9 in mass; printed by
    ``bench/bench_controls.py``), and the
    agreement depends on the BLAS summation order: measured 3e-9 single-threaded, up to
    4e-6 of the small channels (fx, mz) with threaded BLAS; there 1e-6 of the largest
    channel is asserted (measured 4e-8).
    """
    s = build_model(PERFORATE, 'free').system
    assert len(s.extra) == 1
    f = np.concatenate([np.linspace(1.0, 1000.0, 60), np.linspace(195.0, 245.0, 26)])
    Hd = s.frf(f, method='direct')
    sb = _balanced(s)
    print()
    for system, what in ((sb, 'balanced'), (s, 'model')):
        He = system.frf(f, method='eig')
        worst = 0.0
        for k, name_in in enumerate(s.input_names):
            overall = np.abs(Hd[:, :, k]).max()
            for i, name in enumerate(s.output_names):
                scale = np.abs(Hd[:, i, k]).max()
                if scale < 1e-9 * overall:
                    continue      # zero by symmetry (fy, my of a midspan load): round-off
                err = np.abs(He[:, i, k] - Hd[:, i, k]).max()
                worst = max(worst, err / scale)
                if what == 'balanced':
                    assert err <= 1e-8 * scale, (what, name_in, name, err / scale)
                else:
                    assert err <= 1e-6 * overall, (what, name_in, name, err / overall)
        print(f'{what} coordinates: eig vs direct, largest difference {worst:.1e} of the '
              'channel')


def test_frequency_term_matters_and_constant_part_is_close():
    """The sqrt(omega) term changes the FRF, yet the tuning-frequency constant is close."""
    s = build_model(PERFORATE, 'free').system
    f = np.linspace(190.0, 250.0, 121)
    exact = np.abs(s.frf(f, inputs=['force'], outputs=['fz'])[:, 0, 0])
    const = np.abs(replace(s, extra=()).frf(f, inputs=['force'], outputs=['fz'])[:, 0, 0])
    change = np.abs(20 * np.log10(const / exact))
    print(f'\nconstant (tuning-frequency) resistance vs exact: max {change.max():.3f} dB '
          'in 190-250 Hz')
    assert change.max() > 1e-3          # the term is really there
    assert change.max() < 1.5           # R off by <= 11 % in 190-250 Hz (sqrt(190 / 233))


# --------------------------------------------------------------------------------------
# Bad input
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize('changes,name', [
    ({SC + 'radius': 0.1}, SC + 'radius'),
    ({SC + 'axial_fraction': 0.05}, SC + 'axial_fraction'),
    ({SC + 'angles_deg': [0.0, 5.0]}, SC + 'angles_deg'),
    ({SC + 'angles_deg': []}, SC + 'angles_deg'),
    ({SC + 'screen.model': 'perforate', SC + 'screen.hole_radius': 0.05},
     SC + 'screen.hole_radius'),
], ids=['mouth-wider-than-rim', 'mouth-past-bead', 'overlapping-mouths', 'no-tubes',
        'holes-wider-than-mouth'])
def test_inconsistent_geometry_is_rejected(changes, name):
    """Geometry the tube model cannot hold: ParameterError naming the parameter."""
    cfg = TUBES_ON.with_values(changes)
    with pytest.raises(ParameterError, match=name.replace('.', r'\.')) as info:
        build_model(cfg, 'free')
    assert info.value.name == name


@pytest.mark.parametrize('name,value', [
    (SC + 'length', 0.0), (SC + 'radius', -0.01), (SC + 'screen.open_area', 0.0),
    (SC + 'screen.open_area', 1.5), (SC + 'angles_deg', [float('nan'), 90.0]),
    (SC + 'modes', 0),
], ids=['length-0', 'radius-negative', 'poa-0', 'poa-above-1', 'angle-nan', 'modes-0'])
def test_registry_rejects_bad_values(name, value):
    """Out-of-range values never reach the model (the registry names them)."""
    with pytest.raises(ParameterError) as info:
        TUBES_ON.with_values({name: value})
    assert info.value.name == name


def test_wheel_angle_must_be_finite():
    """A NaN wheel angle is refused, not propagated into the mouth shapes."""
    with pytest.raises(ParameterError, match='wheel_angle_rad'):
        tubes(TUBES_ON, float('nan'))


def _tirecav(command, *args):
    return run_tirecav(command, '--config', SEED_PRESET_PATH, *args)


@pytest.mark.parametrize('override,name', [
    (SC + 'radius:=0.1', SC + 'radius'),
    (SC + 'angles_deg:=[.nan, 90.0]', SC + 'angles_deg'),
    (SC + 'screen.open_area:=0', SC + 'screen.open_area'),
    (SC + 'length:=-0.3', SC + 'length'),
], ids=['mouth-wider-than-rim', 'angle-nan', 'poa-0', 'length-negative'])
def test_cli_bad_tube_exits_2(override, name, tmp_path):
    """The frf and study commands: exit 2, one line on stderr naming the parameter."""
    commands = (['frf', '-p', f'{SC}enabled:=true'], ['study', 'angle', '--out', str(tmp_path)])
    for cmd in commands:
        proc = _tirecav(*cmd, '-p', override)
        assert proc.returncode == 2, proc.stderr
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and name in lines[0], proc.stderr
