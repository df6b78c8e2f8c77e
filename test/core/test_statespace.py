"""Tests of tirecav_core.statespace: modal form, B_acc elimination, discretization."""

from conftest import SEED
import numpy as np
import pytest
from scipy import signal

from tirecav_core.assembly import Builder
from tirecav_core.errors import InputError, TirecavError
from tirecav_core.model import build_model
from tirecav_core.simulation import HOLD
from tirecav_core.statespace import (BAND_RTOL, continuous, CUBIC_LEBESGUE_MAX, lagrange_nodes,
                                     lebesgue_constant, ModalStateSpace, undamped_basis)

FS = 10000.0                     # sampling rate of the node [Hz]
BAND = np.linspace(10.0, 500.0, 491)


def synthetic(seed: int = 0, n_s: int = 6, n_a: int = 3, eta: float = 0.03,
              only_bacc: bool = False, stiff_hz: float = 0.0):
    """
    Random coupled system with known structure.

    Mass-normalised 'structural' modes (80-900 Hz, loss factor eta), 'acoustic' modes with
    small masses and viscous damping, an unsymmetric coupling (K one way, M the other, as
    in fluid-structure coupling), force and acceleration inputs and a feed-through.
    """
    rng = np.random.default_rng(seed)
    bld = Builder(input_names=('road', 'hub'))
    w_s = 2 * np.pi * rng.uniform(80.0, 900.0, n_s)
    if stiff_hz:
        w_s[-1] = 2 * np.pi * stiff_hz       # a mode above fs / 4 (trapezoidal rule)
    w_a = 2 * np.pi * rng.uniform(150.0, 800.0, n_a)
    bld.add_block('s', [f's{i}' for i in range(n_s)], M=np.eye(n_s), K=np.diag(w_s ** 2),
                  K_loss=np.diag(eta * w_s ** 2))
    ma = rng.uniform(0.5, 2.0, n_a) * 1e-6
    bld.add_block('a', [f'a{i}' for i in range(n_a)], M=np.diag(ma),
                  K=np.diag(ma * w_a ** 2), C=np.diag(2 * 0.01 * ma * w_a))
    S = rng.normal(size=(n_s, n_a)) * 1e-3
    bld.couple('K', 's', 'a', -S)
    bld.couple('M', 'a', 's', S.T * 1e-6)
    for name in ('road', 'hub'):
        force = None if only_bacc else rng.normal(size=n_s) * 1e5
        bld.add_input('s', name, force=force, acceleration=rng.normal(size=n_s) * 0.3)
    bld.add_output('s', rng.normal(size=(6, n_s)))
    bld.add_output('a', rng.normal(size=(6, n_a)) * 1e-2)
    if not only_bacc:
        bld.add_feedthrough(rng.normal(size=(6, 2)) * 1e3)
    return bld.build()


def rel_error(H, H_ref):
    """
    Largest error relative to the response scale of its channel group.

    ``validation.group_error``: the scale of an (output, input) pair is the largest
    |H_ref| over the band and over the outputs of its group (forces fx fy fz, moments
    mx my mz) for that input, so that structurally zero channels (e.g. fy of a symmetric
    tire) are judged against the forces they sit next to, not against their own rounding.
    """
    from tirecav_core.validation import group_error
    return group_error(H, H_ref)


def db_deg(H, H_ref, floor=1e-6):
    """Return the largest |dB| and |deg| differences over channels above ``floor`` x max."""
    mag = np.abs(H_ref)
    keep = mag.max(axis=0) > floor * mag.max()
    ratio = H[:, keep] / H_ref[:, keep]
    return (float(np.max(np.abs(20 * np.log10(np.abs(ratio))))),
            float(np.max(np.abs(np.degrees(np.angle(ratio))))))


@pytest.fixture(scope='module')
def default_model():
    """Return the default deformed tire (cavity on, controls off)."""
    return build_model(SEED)


@pytest.fixture(scope='module')
def controlled_model():
    """Return the default deformed tire with both controls on."""
    cfg = SEED.replace(controls__secondary_cavities__enabled=True,
                       controls__acoustic_damping__enabled=True)
    return build_model(cfg)


@pytest.fixture(scope='module')
def default_modal(default_model):
    """Return the complete modal form of the default tire."""
    return ModalStateSpace.from_system(default_model.system)


@pytest.fixture(scope='module')
def controlled_modal(controlled_model):
    """Return the complete modal form of the tire with both controls on."""
    return ModalStateSpace.from_system(controlled_model.system)


@pytest.mark.parametrize('seed', [0, 1, 2], ids=['seed0', 'seed1', 'seed2'])
def test_modal_frf_equals_frequency_domain_synthetic(seed):
    """The modal FRF equals the dense frequency-domain solve of the viscous system."""
    system = synthetic(seed)
    ref = system.viscous_equivalent().frf(BAND, method='direct')
    modal = ModalStateSpace.from_system(system)
    # both are exact; 1e-9 leaves room for eigenvector conditioning (measured ~1e-15)
    assert rel_error(modal.frf(BAND), ref) < 1e-9
    # the first-order (A, B, C, D) itself, solved densely, with no input derivative
    A, B, C, D = continuous(system)
    H = np.array([C @ np.linalg.solve(2j * np.pi * f * np.eye(A.shape[0]) - A, B) + D
                  for f in BAND])
    assert rel_error(H, ref) < 1e-9


def test_input_acceleration_only_system():
    """
    B_acc alone is handled exactly (z = x - M^-1 B_acc u).

    With B = 0 and D = 0 the response is ``-omega^2 Cx Z^-1 B_acc``: zero at DC and the
    mass-line ``Cx M^-1 B_acc`` at high frequency, both recovered by the first-order form.
    """
    system = synthetic(3, only_bacc=True)
    assert not np.any(system.B) and not np.any(system.D)
    modal = ModalStateSpace.from_system(system)
    ref = system.viscous_equivalent().frf(BAND, method='direct')
    assert rel_error(modal.frf(BAND), ref) < 1e-9
    # exact zero static gain: the static correction of pure inertia loads is zero
    visc = system.viscous_equivalent()
    mass_line = visc.Cx @ np.linalg.solve(visc.M, visc.B_acc)
    assert np.max(np.abs(modal.dc_gain())) < 1e-9 * np.max(np.abs(mass_line))
    # far above every mode the response tends to the mass line; at 1e9 Hz the leading
    # correction, the damping term ~ 2 zeta f_n / f, is below 1e-8
    H_inf = modal.frf([1e9])[0]
    assert np.max(np.abs(H_inf - mass_line)) < 1e-6 * np.max(np.abs(mass_line))


def test_modes_sorted_and_paired():
    """One modal coordinate per conjugate pair, sorted by frequency, with s = Re(V w q)."""
    system = synthetic(4)
    modal = ModalStateSpace.from_system(system)
    A, _, _, _ = continuous(system)
    assert modal.n_states == A.shape[0]
    assert np.all(np.diff(np.abs(modal.lam)) >= 0)
    # physical round trip: q -> (x, x') -> q is the identity (rounding only)
    rng = np.random.default_rng(5)
    q = rng.normal(size=modal.n_modes) + 1j * rng.normal(size=modal.n_modes)
    u, du = rng.normal(size=2), rng.normal(size=2)
    x, xd = modal.to_physical(q, u, du)
    assert np.allclose(modal.from_physical(x, xd, u, du), q, rtol=0, atol=1e-12 * abs(q).max())


def sdof(zeta=0.02, f_n=120.0):
    """Single mode ``x'' + 2 zeta w x' + w^2 x = w^2 u`` (unit static gain), y = x."""
    w = 2 * np.pi * f_n
    bld = Builder(input_names=('road', 'hub'))
    bld.add_block('s', ['s0'], M=np.eye(1), K=np.eye(1) * w * w, C=np.eye(1) * 2 * zeta * w)
    bld.add_input('s', 'road', force=np.array([w * w]))
    out = np.zeros((6, 1))
    out[2, 0] = 1.0
    bld.add_output('s', out)
    return bld.build(), w, zeta


def test_foh_exact_for_ramp():
    """
    FOH reproduces the closed-form response of a damped oscillator to a ramp.

    For ``x'' + 2 zeta w x' + w^2 x = w^2 r t`` from rest, ``x = r (t - 2 zeta / w) +
    r e^{-zeta w t} [(2 zeta / w) cos(w_d t) + (2 zeta^2 - 1) / w_d sin(w_d t)]``
    (Rao, *Mechanical Vibrations*, 5th ed., sec. 4.5). A ramp is piecewise linear, so the
    first-order hold is exact: agreement to rounding (1e-12 of the response).
    """
    system, w, zeta = sdof()
    disc = ModalStateSpace.from_system(system).discretize(1.0 / FS)
    n = 3000
    t = np.arange(n) / FS
    r = 1e-3
    u = np.column_stack([r * t, np.zeros(n)])
    y = disc.simulate(u, q0=np.zeros(1, dtype=complex))[:, 2]
    wd = w * np.sqrt(1 - zeta ** 2)
    exact = r * (t - 2 * zeta / w) + r * np.exp(-zeta * w * t) * (
        2 * zeta / w * np.cos(wd * t) + (2 * zeta ** 2 - 1) / wd * np.sin(wd * t))
    assert np.max(np.abs(y - exact)) < 1e-12 * np.max(np.abs(exact))


def test_zoh_half_sample_delay():
    """
    ZOH lags by half a sample; FOH does not.

    A zero-order hold delays the input by dt / 2 on average, a phase of -omega dt / 2
    (9 degrees at 500 Hz and 10 kHz); the FOH phase error stays below 0.1 degrees.
    """
    system, w, zeta = sdof(f_n=300.0)
    modal = ModalStateSpace.from_system(system)
    f = np.array([100.0, 300.0, 500.0])
    H = modal.frf(f)[:, 2, 0]
    zoh = modal.discretize(1.0 / FS, method='zoh').frf(f)[:, 2, 0]
    foh = modal.discretize(1.0 / FS).frf(f)[:, 2, 0]
    lag = np.degrees(np.angle(zoh / H))
    # the half-sample delay, to 2 % (the hold's amplitude droop does not change phase
    # to first order; aliasing adds < 1 % at these frequencies)
    assert np.allclose(lag, -180.0 * f / FS, rtol=0.02)
    assert np.max(np.abs(np.degrees(np.angle(foh / H)))) < 0.1


@pytest.mark.parametrize('seed', [0, 1], ids=['seed0', 'seed1'])
@pytest.mark.parametrize('method', ['foh', 'cubic'])
def test_discrete_frf_within_tolerance_synthetic(seed, method):
    """The discretized FRF stays within 0.2 dB / 2 deg of the continuous one."""
    modal = ModalStateSpace.from_system(synthetic(seed))
    d_db, d_deg = db_deg(modal.discretize(1.0 / FS, method).frf(BAND), modal.frf(BAND))
    assert d_db < 0.2 and d_deg < 2.0


def _against_step_and_dlsim(disc, ue):
    """
    Simulate ``ue`` (its first P - 2 rows the history) blocked; check it and return it.

    The blocked result equals the per-sample step to 1e-12 of the output scale and
    scipy.signal.dlsim on the real form to 1e-9 (rounding of three evaluation orders).
    Returns ``(y, history, u, scale)``.
    """
    n_hist = disc.n_hold - 2
    hist, u = ue[:n_hist], ue[n_hist:]
    y = disc.simulate(u, history=hist)
    q = disc.equilibrium(u[0])
    ys = [disc.output(q, u[0])]
    for k in range(1, u.shape[0]):
        q, yk = disc.step(q, *ue[k - 1:k + n_hist + 1])
        ys.append(yk)
    ys = np.array(ys)
    scale = np.abs(ys).max()
    assert np.max(np.abs(y - ys)) < 1e-12 * scale
    Ad, Bd, Cd, Dd = disc.to_real()
    x0 = disc.real_state(disc.equilibrium(u[0]), u[0], history=hist)
    _, yl, _ = signal.dlsim((Ad, Bd, Cd, Dd, 1.0 / FS), u, x0=x0)
    assert np.max(np.abs(y - yl)) < 1e-9 * scale
    return y, hist, u, scale


@pytest.mark.parametrize('method', ['foh', 'cubic'])
def test_simulate_equals_step_and_dlsim(method):
    """
    The blocked batch simulation equals the per-sample step and scipy.signal.dlsim.

    Same discrete system, three evaluation orders: differences are rounding, bounded by
    1e-12 of the output scale (1e-9 required against dlsim). The record starts from
    rest with a history of earlier inputs (the cubic hold weighs two of them).
    """
    modal = ModalStateSpace.from_system(synthetic(6, stiff_hz=3000.0))
    disc = modal.discretize(1.0 / FS, method)
    assert np.any(np.abs(modal.lam) / FS > np.pi / 2)
    rng = np.random.default_rng(7)
    ue = np.cumsum(rng.normal(size=(5000 + disc.n_hold - 2, 2)), axis=0) * 1e-5
    y, hist, u, scale = _against_step_and_dlsim(disc, ue)
    # block size is a tuning knob only
    assert np.max(np.abs(disc.simulate(u, block=17, history=hist) - y)) < 1e-12 * scale


def test_dependent_outputs_are_computed_as_their_combination():
    """
    An output whose row is a combination of others' is computed from them, to rounding.

    The synthetic system's last output is made 2.5 x the first minus 0.5 x the second
    (modal row and feed-through): ``output_basis`` keeps five outputs and finds the two
    coefficients (to 1e-12); the blocked simulation, which computes five, equals the
    per-sample step, which uses every row, to 1e-12 of the output scale, and dlsim to
    1e-9, as in test_simulate_equals_step_and_dlsim.
    """
    from dataclasses import replace
    disc = ModalStateSpace.from_system(synthetic(3)).discretize(1.0 / FS, HOLD)
    cw, D = disc.cw.copy(), disc.D.copy()
    cw[5] = 2.5 * cw[0] - 0.5 * cw[1]
    D[5] = 2.5 * D[0] - 0.5 * D[1]
    disc = replace(disc, cw=cw, D=D, _blocked={})
    E, cz, Dz = disc.output_basis()
    assert E.shape == (6, 5) and cz.shape[0] == 5 and Dz.shape == (5, 2)
    np.testing.assert_allclose(E[5], [2.5, -0.5, 0.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_array_equal(E[:5], np.eye(5))
    rng = np.random.default_rng(3)
    ue = np.cumsum(rng.normal(size=(4000 + disc.n_hold - 2, 2)), axis=0) * 1e-5
    _against_step_and_dlsim(disc, ue)


def test_an_input_zero_over_the_record_is_left_out_exactly():
    """
    An input zero over the whole record is left out of the blocked products, exactly.

    The hub input is zero throughout (and in the history): the blocked simulation
    leaves its rows out; it equals the per-sample step to 1e-12 of the output scale, and
    the same record with the input's rows kept (a hub motion of 1e-300 m at the last
    sample, whose response lies far below rounding) to 1e-12, as in
    test_simulate_equals_step_and_dlsim (and dlsim to 1e-9).
    """
    disc = ModalStateSpace.from_system(synthetic(4)).discretize(1.0 / FS, HOLD)
    rng = np.random.default_rng(5)
    ue = np.zeros((3000 + disc.n_hold - 2, 2))
    ue[:, 0] = np.cumsum(rng.normal(size=ue.shape[0])) * 1e-5
    y, hist, u, scale = _against_step_and_dlsim(disc, ue)
    kept = u.copy()
    kept[-1, 1] = 1e-300
    assert np.max(np.abs(disc.simulate(kept, history=hist) - y)) < 1e-12 * scale


def test_seed_tire_moment_about_x_is_fz_times_the_lever_arm(default_modal):
    """
    At rest the seed tire's M_x is F_z times spindle offset plus half the band width.

    Every bead reaction of the centred patch's modes is symmetric across the width, so
    ``M_x = (d + L / 2) F_z`` (``spindle.bead_wrench``: the arm is ``d + x``) mode by
    mode: it is the one output computed as a multiple of another, the multiple equal to
    the arm to 1e-12 (measured: the combination meets M_x's row to 1.5e-12 of its
    response bound, below OUTPUT_RANK_RTOL).
    """
    from tirecav_core.variants import SILENT_RTOL
    tire = SEED.tire
    disc = default_modal.reduce(SEED.values['reduction.fmax_hz'], rtol=SILENT_RTOL
                                ).discretize(1.0 / FS, HOLD)
    assert list(disc.active_outputs) == [2, 3]
    E, _, _ = disc.output_basis()
    np.testing.assert_allclose(E, [[1.0], [tire.spindle_offset + 0.5 * tire.width]],
                               rtol=1e-12)


@pytest.mark.parametrize('irregular', [False, True], ids=['regular', 'irregular'])
def test_cubic_hold_exact_for_cubic_inputs(irregular):
    """
    The cubic hold integrates a cubic input exactly, on any spacing of the samples.

    Per mode ``q' = lam q + b u(t)`` with ``u`` a cubic polynomial: ``q(t) = r(t) +
    (q(0) - r(0)) exp(lam t)`` with the particular solution ``r = -sum_k b u^(k) /
    lam^(k+1)``, k = 0..3 (substitution: r' - lam r = b u). The hold interpolates the
    last four samples with the one cubic through them, which is ``u`` itself, so the
    discrete states equal the closed form at every sample to rounding (1e-12 of the
    state scale), for stamps 1/FS apart and for stamps jittered by up to 20 % (every
    stencil then keeps the cubic: its Lebesgue constant stays below CUBIC_LEBESGUE_MAX).
    The first-order hold, exact only for linear inputs, is off by far more.
    """
    modal = ModalStateSpace.from_system(synthetic(2))
    assert np.all(np.abs(modal.lam) / FS <= np.pi / 2)
    rng = np.random.default_rng(11)
    n = 400
    steps = np.full(n + 2, 1.0 / FS)
    if irregular:
        steps *= rng.uniform(0.8, 1.2, n + 2)
    t = np.concatenate([[0.0], np.cumsum(steps)]) - steps[0] - steps[1]   # t[2] = 0
    c = np.array([[1e-4, -3e-5], [2e-1, 5e-2], [-4e2, 1e2], [3e5, -2e5]])  # u = sum c_j t^j
    u = np.stack([sum(c[j] * tt ** j for j in range(4)) for tt in t])
    derivs = [c[1] + 2 * c[2] * t[:, None] + 3 * c[3] * t[:, None] ** 2,
              2 * c[2] + 6 * c[3] * t[:, None], np.broadcast_to(6 * c[3], u.shape)]
    lam = modal.lam[:, None]
    r = -sum((np.stack([u] + derivs)[k] @ modal.b.T).T / lam ** (k + 1) for k in range(4))
    q0 = np.zeros(modal.n_modes, dtype=complex)
    exact = r + (q0 - r[:, 2])[:, None] * np.exp(modal.lam[:, None] * (t[None, :] - t[2]))
    errors = {}
    for method in ('cubic', 'foh'):
        q = q0.copy()
        worst = 0.0
        for k in range(3, t.size):
            h = t[k] - t[k - 1]
            if method == 'cubic':
                previous = (t[k - 2] - t[k - 3], t[k - 1] - t[k - 2])
                assert lebesgue_constant(lagrange_nodes(h, previous)) < CUBIC_LEBESGUE_MAX
                disc = modal.discretize(h, 'cubic', previous=previous)
                q, _ = disc.step(q, *u[k - 3:k + 1])
            else:
                q, _ = modal.discretize(h, 'foh').step(q, u[k - 1], u[k])
            worst = max(worst, np.max(np.abs(q - exact[:, k])))
        errors[method] = worst / np.max(np.abs(exact))
    assert errors['cubic'] < 1e-12
    assert errors['foh'] > 1e3 * errors['cubic']


def test_cubic_hold_falls_back_to_linear_on_very_uneven_stamps():
    """
    Stamps too uneven for a cubic through them: that interval takes the first-order hold.

    The cubic's Lebesgue constant on the interval bounds how far the held input can
    swing beyond the samples: 1.63 for regular stamps, 1.94 for intervals 1.4, 0.6, 1 dt
    (cubic kept), 386 when two stamps are 1e-3 dt apart and 3.05 when the interval is
    twice the two before it (a lost sample): above CUBIC_LEBESGUE_MAX (2.5) the weights
    are the first-order hold's, placed on the last two samples (the same numbers as
    ``discretize(dt, 'foh')``), and the two older samples weigh nothing.
    """
    modal = ModalStateSpace.from_system(synthetic(3))
    dt = 1.0 / FS
    assert lebesgue_constant(lagrange_nodes(dt, (dt, dt))) == pytest.approx(1.631, abs=1e-3)
    kept = modal.discretize(dt, 'cubic', previous=(1.4 * dt, 0.6 * dt))
    assert np.all(np.abs(kept.beta[0]) > 0.0)
    foh = modal.discretize(dt, 'foh')
    for previous in ((dt, 1e-3 * dt), (0.5 * dt, 0.5 * dt)):
        assert lebesgue_constant(lagrange_nodes(dt, previous)) > CUBIC_LEBESGUE_MAX
        disc = modal.discretize(dt, 'cubic', previous=previous)
        assert disc.n_hold == 4 and np.all(disc.beta[:2] == 0.0)
        np.testing.assert_array_equal(disc.beta[2:], foh.beta)
        np.testing.assert_array_equal(disc.phi, foh.phi)


def test_equilibrium_start_has_no_transient():
    """A constant input from the static equilibrium gives the constant static output."""
    modal = ModalStateSpace.from_system(synthetic(8))
    disc = modal.discretize(1.0 / FS)
    u = np.tile([2e-3, -1e-3], (400, 1))
    y = disc.simulate(u)
    static = modal.dc_gain() @ u[0]
    # the fixed point of every mode is exact to rounding
    assert np.max(np.abs(y - static)) < 1e-10 * np.max(np.abs(static))


def test_discretize_cache_and_errors():
    """Discretizations are cached by dt; bad arguments raise with the name."""
    modal = ModalStateSpace.from_system(synthetic(9))
    assert modal.discretize(1e-4) is modal.discretize(1e-4)
    assert modal.discretize(1e-4) is not modal.discretize(1e-4, method='zoh')
    with pytest.raises(InputError, match='dt'):
        modal.discretize(0.0)
    with pytest.raises(InputError, match='dt'):
        modal.discretize(float('nan'))
    with pytest.raises(TirecavError, match='method'):
        modal.discretize(1e-4, method='tustin')
    with pytest.raises(TirecavError, match='fmax_hz'):
        modal.reduce(-1.0)
    disc = modal.discretize(1e-4)
    with pytest.raises(InputError, match='shape'):
        disc.simulate(np.zeros((10, 3)))
    with pytest.raises(InputError, match='NaN'):
        disc.simulate(np.full((10, 2), np.nan))


def test_reduction_keeps_static_gain_synthetic():
    """Dropped modes' static contribution moves into D: the DC gain is unchanged."""
    modal = ModalStateSpace.from_system(synthetic(10))
    red = modal.reduce(400.0, band_rtol=None)
    assert red.n_modes < modal.n_modes
    dc = modal.dc_gain()
    # static correction is exact; only rounding remains
    assert np.max(np.abs(red.dc_gain() - dc)) < 1e-12 * np.max(np.abs(dc))


@pytest.mark.parametrize('seed', [0, 1, 2], ids=['seed0', 'seed1', 'seed2'])
def test_undamped_basis_with_every_mode_is_the_exact_decomposition(seed):
    """
    With no mode residualized the undamped-mode basis is a change of coordinates.

    The first-order matrix in undamped modal coordinates is similar to the physical
    one, so FRF, static gain, eigenvalues and the physical-state maps equal the exact
    decomposition's to rounding: 1e-9 of the channel-group scale (two different
    eigen-solvers on a pencil whose masses span 1e-6 to 1).
    """
    system = synthetic(seed)
    exact = ModalStateSpace.from_system(system)
    basis = ModalStateSpace.from_system(system, basis_fmax_hz=1e9)
    assert basis.n_modes == exact.n_modes
    assert rel_error(basis.frf(BAND), exact.frf(BAND)) < 1e-9
    np.testing.assert_allclose(np.sort_complex(basis.lam), np.sort_complex(exact.lam),
                               rtol=1e-9)
    np.testing.assert_allclose(basis.G2, exact.G2, rtol=0, atol=1e-12 * np.abs(exact.G2).max())
    np.testing.assert_allclose(basis.G3, exact.G3, rtol=0, atol=1e-9 * np.abs(exact.G3).max())
    rng = np.random.default_rng(seed)
    x = rng.normal(size=system.n_states) * 1e-6
    xd = rng.normal(size=system.n_states) * 1e-3
    u = np.array([1e-3, -2e-3])
    y, ye = (m.output(m.from_physical(x, xd, u), u) for m in (basis, exact))
    assert np.max(np.abs(y - ye)) < 1e-9 * np.max(np.abs(ye))
    xb, xdb = basis.to_physical(basis.from_physical(x, xd, u), u)
    np.testing.assert_allclose(xb, x, rtol=0, atol=1e-9 * np.abs(x).max())
    np.testing.assert_allclose(xdb, xd, rtol=0, atol=1e-9 * np.abs(xd).max())


def _general_modes(Ms, Ks):
    """Return the sorted eigenvalues of ``M^-1 K`` by the general (unsymmetric) solver."""
    from scipy import linalg
    return np.sort(linalg.eigvals(linalg.solve(Ms, Ks)).real)


def _symmetric_modes_checked(Ms, Ks):
    """
    Return ``_undamped_modes`` of a u-p pencil after checking it took the symmetric way.

    Its eigenvalues against the general solver's (1e-10) and every pair's residual
    ``|K v - w2 M v|`` at rounding (1e-12 of ``|K v|``).
    """
    from tirecav_core import assembly
    assert assembly._symmetric_pencil(Ms, Ks) is not None
    assembly._undamped_cache.clear()
    w2, V, Vinv, Y = assembly._undamped_modes(Ms, Ks)
    np.testing.assert_allclose(np.sort(w2), _general_modes(Ms, Ks), rtol=1e-10)
    KV = Ks @ V
    assert np.max(np.abs(KV - (Ms @ V) * w2[None, :])) < 1e-12 * np.max(np.abs(KV))
    return w2, V, Vinv, Y


def up_pencil(seed: int, n_u: int = 9, n_a: int = 4):
    """
    Return ``Ms, Ks`` of a random displacement-pressure pencil, unit mass diagonal.

    ``M = [[M_uu, 0], [S^T, M_aa]]``, ``K = [[K_uu, -S], [0, K_aa]]``: structure 80-900 Hz
    and pressures 150-800 Hz with symmetric couplings of their own, S the coupling.
    """
    rng = np.random.default_rng(seed)
    n = n_u + n_a
    Ms = np.eye(n)
    Ks = np.zeros((n, n))
    for sl, lo, hi in ((slice(0, n_u), 80.0, 900.0), (slice(n_u, n), 150.0, 800.0)):
        size = sl.stop - sl.start
        w = 2 * np.pi * rng.uniform(lo, hi, size)
        G = rng.normal(size=(size, size)) * 0.05
        Ks[sl, sl] = np.diag(w ** 2) + 0.5 * (G + G.T) * np.outer(w, w)
        H = rng.normal(size=(size, size)) * 0.02
        Ms[sl, sl] += 0.5 * (H + H.T) - np.diag(np.diag(H))
    S = rng.normal(size=(n_u, n_a)) * 2e-2
    Ks[:n_u, n_u:] = -S
    Ms[n_u:, :n_u] = S.T
    return Ms, Ks


@pytest.mark.parametrize('seed', [0, 1, 2], ids=['seed0', 'seed1', 'seed2'])
def test_symmetric_pencil_has_the_eigenpairs_of_the_fluid_structure_pencil(seed):
    """
    The symmetric-definite pencil of a displacement-pressure system has its eigenpairs.

    Independent computation: the general eigen-solver of ``M^-1 K`` (the unsymmetric
    pencil as assembled). Eigenvalues equal to 1e-10 (two backward-stable solvers:
    rounding times the pencil's condition), every pair a residual ``|K v - w2 M v|`` at
    rounding (1e-12 of ``|K v|``), ``V^-1 V = I`` and ``Y M = V^-1`` to 1e-12 and
    ``V V^-1 = I`` to 1e-14 times cond(V) (``V^-1`` and ``Y`` come from products, not
    inverses: rounding, amplified by the basis' condition on the right).
    """
    Ms, Ks = up_pencil(seed)
    w2, V, Vinv, Y = _symmetric_modes_checked(Ms, Ks)
    assert np.max(np.abs(Vinv @ V - np.eye(w2.size))) < 1e-12
    # the right inverse to rounding times the basis' condition (M-orthonormal vectors
    # of a pencil whose pressure rows are small: cond(V) ~ 1e3 to 1e5 here)
    assert np.max(np.abs(V @ Vinv - np.eye(w2.size))) < 1e-14 * np.linalg.cond(V)
    assert np.max(np.abs(Y @ Ms - Vinv)) < 1e-12 * np.max(np.abs(Vinv))


def test_symmetric_pencil_of_the_real_tire_with_tubes_and_where_it_does_not_apply():
    """
    The real tire with tubes takes the symmetric pencil; a pencil not of its form does not.

    The tire at 15 deg (cavity and tubes coupled to the shell): frequencies equal to
    1e-10 (measured 1.4e-12; the two solvers see the same 1144-coordinate pencil),
    residuals at rounding (1e-12). Not of the form, so left to the general solver: the
    same pencil with one coupling entry of M off its mirror in K (no longer a u-p
    pencil), and the turning tire (its centrifugal coupling puts the structure into the
    cavity rows of K).
    """
    from tirecav_core import assembly
    from tirecav_core.parameters import ModelConfig
    from tirecav_core.statespace import _mass_scaling
    cfg = ModelConfig.default().with_values({'controls.secondary_cavities.enabled': True})
    system = build_model(cfg, wheel_angle_rad=np.deg2rad(15.0)).system
    sc = _mass_scaling(system)
    Ms = system.M * sc[:, None] * sc[None, :]
    Ks = system.K * sc[:, None] * sc[None, :]
    _symmetric_modes_checked(Ms, Ks)
    i, j = np.argwhere((Ms != 0) & (Ms.T == 0))[0]
    bent = Ms.copy()
    bent[i, j] *= 1.0 + 1e-9
    assert assembly._symmetric_pencil(bent, Ks) is None
    turning = build_model(ModelConfig.default().with_values({'rolling.speed': 20.0}),
                          'deformed').system
    sc = _mass_scaling(turning)
    S = sc[:, None] * sc[None, :]
    assert assembly._symmetric_pencil(turning.M * S, turning.K * S) is None


def test_undamped_basis_residualization_keeps_the_static_gain():
    """
    Residualized undamped modes keep their static part: the DC gain is exact.

    Half the modes of the synthetic system lie above 500 Hz; with ``band_rtol=inf`` all of
    them are residualized (singular perturbation keeps the static gain exactly: only
    rounding remains, 1e-12 of the largest entry), and the physical state at rest
    under a constant input is the exact one's.
    """
    system = synthetic(4, n_s=10, n_a=4)
    exact = ModalStateSpace.from_system(system)
    basis = undamped_basis(system, 500.0, band_rtol=np.inf)
    assert 0 < np.sum(basis.kept) < basis.kept.size
    reduced = ModalStateSpace.from_system(system, basis_fmax_hz=500.0, band_rtol=np.inf)
    assert reduced.n_modes < exact.n_modes
    dc = exact.dc_gain()
    assert np.max(np.abs(reduced.dc_gain() - dc)) < 1e-12 * np.max(np.abs(dc))
    u = np.array([1e-3, 2e-3])
    x_r, _ = reduced.to_physical(reduced.equilibrium(u), u)
    x_e, _ = exact.to_physical(exact.equilibrium(u), u)
    np.testing.assert_allclose(x_r, x_e, rtol=0, atol=1e-12 * np.abs(x_e).max())


def test_undamped_basis_clusters_equal_one_eigen_problem(monkeypatch):
    """
    Decomposing the damping-coupled clusters one by one equals one eigen-problem of all.

    The small tire with tubes (153 coordinates, 152 kept modes) splits into 66 clusters
    at CLUSTER_RTOL; with CLUSTER_RTOL = 0 only exact zeros separate them (3 clusters).
    The couplings left out are below 1e-10 of the frequency gap plus the damping, so
    the modes mix by less than that: FRF equal to 1e-9 of the largest entry (measured
    1.3e-12).
    """
    from tirecav_core import statespace
    from tirecav_core.parameters import ModelConfig
    cfg = ModelConfig.default().with_values({
        'model.structure_fmax_hz': 500.0, 'model.cavity_fmax_hz': 900.0,
        'controls.secondary_cavities.enabled': True})
    system = build_model(cfg, wheel_angle_rad=0.3).system
    clustered = ModalStateSpace.from_system(system, basis_fmax_hz=600.0)
    assert len(undamped_basis(system, 600.0).clusters) > 10
    monkeypatch.setattr(statespace, 'CLUSTER_RTOL', 0.0)
    assert len(undamped_basis(system, 600.0).clusters) < 10
    whole = ModalStateSpace.from_system(system, basis_fmax_hz=600.0)
    H, Hw = clustered.frf(BAND), whole.frf(BAND)
    assert np.max(np.abs(H - Hw)) < 1e-9 * np.max(np.abs(Hw))


@pytest.mark.slow
def test_undamped_basis_of_the_real_tire_with_tubes_against_the_exact_decomposition():
    """
    The real tire's tube grid in the undamped-mode basis against the exact decomposition.

    The tubes at 0 deg (the mirror-symmetric case) without the acoustic damping and at
    15 deg (a general angle, neither its own mirror image nor the other's) with it, the
    case of the largest error measured (15 deg without the damping and 105 deg are left to
    the measurement, ``validation.tube_basis_errors``, docs/validation.md command (14):
    each case costs an exact decomposition of 1360 coordinates). Bound of the FRF
    over 10-500 Hz: the summed remainder of the residualized modes
    (``validation.residualized_remainder``, the dynamics the basis leaves out, to first
    order), its largest share of the channel-group scale over the band; measured (2026-12-18)
    on the default, the laminated band: errors 2.3e-7 to 1.04e-6 against bounds of 1.2e-6
    to 1.4e-6 (the isotropic band: 3.3e-7 to 8.8e-7 against 9.5e-7 to 1.3e-6).
    The bound is a norm, not channel by channel: the band's loss couples the
    residualized modes to the kept ones (second order in the loss factors) and moves
    some of the error into channels whose own remainder is small. The factory's
    variant (``reduce``) is then as close to the complete system as the exact
    decomposition reduced the same way, within the same bound. Eigenvalues below 400 Hz:
    1e-7 (the residualized modes' damping coupling moves an eigenvalue by about
    |Gamma_kd|^2 / (omega_d^2 - omega_k^2), second order; measured 3e-9 to 9e-9).
    """
    from tirecav_core.parameters import ModelConfig
    from tirecav_core.validation import tube_basis_errors
    cases = [(0.0, False), (15.0, True)]
    for case in tube_basis_errors(ModelConfig.default(), cases=cases, freq_hz=BAND):
        key = (case['angle_deg'], case['damping'])
        assert case['coordinates'] > 1000          # the two families coupled by the tubes
        assert 1e-9 < case['bound'] < 1e-4, key    # small, and not rounding alone
        assert case['basis'] < case['bound'], key
        assert case['basis_reduced'] < case['exact_reduced'] + case['bound'], key
        assert case['modes_below_400_hz'] > 50
        assert case['eig'] < 1e-7, key
        assert case['basis_modes_below_400_hz'] == case['modes_below_400_hz'], key


# ---------------------------------------------------------------- the real tire model


def test_real_model_modal_frf_equals_frequency_domain(default_model, controlled_model,
                                                      default_modal, controlled_modal):
    """
    The state-space FRF of the tire equals the frequency-domain engine (viscous).

    Tolerance 2e-9 of the channel-group scale against the dense solve: nearly
    degenerate pairs (cos/sin families split by the tubes) and the nearly undamped
    acoustic modes (damping ratio ~3e-6 without screens) amplify eigenvector rounding;
    measured 2e-10 to 1.2e-9 depending on the BLAS threading. The engine's own
    eigen-solver path differs from the dense solve by up to 1.1e-9 (measured), hence
    3e-9 against it.
    """
    coarse = np.linspace(10.0, 500.0, 50)          # dense solves are ~0.1 s each
    for model, modal in ((default_model, default_modal),
                         (controlled_model, controlled_modal)):
        visc = model.system.viscous_equivalent()
        assert rel_error(modal.frf(coarse), visc.frf(coarse, method='direct')) < 2e-9
        assert rel_error(modal.frf(BAND), visc.frf(BAND)) < 3e-9


def test_real_model_discrete_frf_within_tolerance(controlled_model, controlled_modal):
    """
    The node's discrete model at 10 kHz: within 0.2 dB and 2 deg of the engine, 10-500 Hz.

    Both sides use the viscous equivalent (the continuous side is the complete modal
    FRF, equal to the frequency-domain engine by the test above); the discrete side is
    the reduced model with the Simulator's hold (cubic; the trapezoidal rule above
    fs / 4). dB and degrees are judged on every channel above 1e-3 of its group's scale,
    wherever the response is within 40 dB of the channel's peak (measured: 0.12 dB and
    1.1 deg, ``bench/discrete_accuracy.py``); deeper in antiresonances a ratio is
    ill-posed, and there the complex error is bounded by the first-order hold's droop
    law instead: at most 1.1 (1 - sinc^2(0.05)) of the group scale (the cubic hold's own
    interpolation error is 30 times smaller; what remains is the trapezoidal rule on the
    stiff pseudo-modes).
    """
    cfg = controlled_model.config
    modal = controlled_modal.reduce(cfg.values['reduction.fmax_hz'])
    H = controlled_modal.frf(BAND)
    Hd = modal.discretize(1.0 / FS, HOLD).frf(BAND)
    assert rel_error(Hd, H) < 1.1 * (1.0 - np.sinc(500.0 / FS) ** 2)
    sc = np.abs(H).max(axis=0)
    group = np.zeros_like(sc)
    group[:3] = sc[:3].max(axis=0)
    group[3:] = sc[3:].max(axis=0)
    checked = 0
    for o, a in zip(*np.nonzero(sc > 1e-3 * group)):
        judged = np.abs(H[:, o, a]) >= 0.01 * sc[o, a]
        ratio = Hd[judged, o, a] / H[judged, o, a]
        assert np.max(np.abs(20 * np.log10(np.abs(ratio)))) < 0.2, (o, a)
        assert np.max(np.abs(np.degrees(np.angle(ratio)))) < 2.0, (o, a)
        checked += 1
    assert checked >= 4          # fz and mx of both inputs at least


def test_real_model_reduction_error(default_model, default_modal, controlled_modal):
    """
    Reduction to reduction.fmax_hz with static correction: small error in 10-500 Hz.

    Measured 3.5e-6 (default) and 3.0e-6 (both controls) of the channel-group scale; the
    bound is BAND_RTOL (1e-5), the in-band remainder that decides which modes above fmax
    stay. The DC gain is exact to rounding.
    """
    fmax = default_model.config.values['reduction.fmax_hz']
    for modal in (default_modal, controlled_modal):
        red = modal.reduce(fmax)
        assert red.n_modes < modal.n_modes
        assert rel_error(red.frf(BAND), modal.frf(BAND)) < BAND_RTOL
        dc = modal.dc_gain()
        assert np.max(np.abs(red.dc_gain() - dc)) < 1e-9 * np.max(np.abs(dc))


def test_real_model_steady_state_sine(controlled_model, controlled_modal):
    """
    A sampled sine through the discrete tire settles to |H| of the continuous FRF.

    The road input is a 10 kHz sampled sine at the frequency of the largest fz peak
    between 150 and 300 Hz (the cavity resonance region). The simulation starts from
    rest and runs 8 time constants 1 / (zeta w) of the slowest mode that carries output
    near that frequency, after which its transient is below e^-8 = 3e-4; the amplitude
    is then fitted by least squares over 40 periods, with the Simulator's hold.
    Tolerance 0.5 %: the first-order hold's droop 1 - sinc^2(f / fs), below 0.3 %, bounds
    the cubic hold's error too, and the residual transient is 0.03 %.
    """
    cfg = controlled_model.config
    modal = controlled_modal.reduce(cfg.values['reduction.fmax_hz'], rtol=1e-9)
    f = np.linspace(150.0, 300.0, 301)
    H = modal.frf(f)[:, 2, 0]
    f0 = float(f[np.argmax(np.abs(H))])
    disc = modal.discretize(1.0 / FS, HOLD)
    share = np.abs(disc.cw[2] * modal.b[:, 0]) / np.abs(1j * 2 * np.pi * f0 - modal.lam)
    relevant = share > 1e-3 * share.max()
    tau = 1.0 / np.min(-modal.lam.real[relevant])
    n_settle = int(8 * tau * FS)
    n_fit = int(round(40 * FS / f0))
    t = np.arange(n_settle + n_fit) / FS
    u = np.column_stack([np.sin(2 * np.pi * f0 * t), np.zeros(t.size)])
    y = disc.simulate(u, q0=np.zeros(modal.n_modes, dtype=complex))[n_settle:, 2]
    tt = t[n_settle:]
    basis = np.column_stack([np.cos(2 * np.pi * f0 * tt), np.sin(2 * np.pi * f0 * tt),
                             np.ones_like(tt)])
    coef = np.linalg.lstsq(basis, y, rcond=None)[0]
    amplitude = np.hypot(coef[0], coef[1])
    expected = np.abs(modal.frf([f0])[0, 2, 0])
    assert abs(amplitude / expected - 1) < 5e-3, (amplitude, expected, tau)
