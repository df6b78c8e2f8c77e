"""The rolling tire: gyroscopic band, convected cavity air, hub-frame peaks (issue 11)."""

from dataclasses import replace

from conftest import SEED
import numpy as np
from numpy.polynomial import polynomial as P
import pytest

from tirecav_core.model import build_model
from tirecav_core.parameters import ModelConfig
from tirecav_core.rolling import (cavity_rotation_matrices, hoop_prestress,
                                  shell_rotation_matrices)
from tirecav_core.shell import dm_matrix, omega_scale, shell_modes
from tirecav_core.statespace import ModalStateSpace
from tirecav_core.studies import cavity_frequency, frf_peaks, window

KMH = 1.0 / 3.6
#: Lossless, in vacuo, free real tire with few modes: the ring-law and energy checks.
RING = ModelConfig.default().with_values({
    'contact.enabled': False, 'cavity.enabled': False, 'tire.loss_factor': 0.0,
    'model.max_circ_order': 4, 'model.max_axial_order': 2})
#: The seed's free tire, lossless, few modes, with its cavity: the coupled checks.
SMALL_SEED = SEED.with_values({
    'tire.loss_factor': 0.0, 'model.max_circ_order': 6, 'model.max_axial_order': 3,
    'model.structure_fmax_hz': 1500.0, 'model.cavity_fmax_hz': 700.0,
    'model.cavity_max_circ_order': 3, 'model.residual_axial_order': 200})


def _eig_hz(M, C, K):
    """Return the positive frequencies Im(lam) / 2 pi [Hz] of M x'' + C x' + K x = 0, sorted."""
    n = M.shape[0]
    A = np.block([[np.zeros((n, n)), np.eye(n)],
                  [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])
    lam = np.linalg.eigvals(A)
    return lam, np.sort(lam.imag[lam.imag > 0]) / (2.0 * np.pi)


def ring_law_hz(tire, n, spin):
    """
    Return the four fixed-frame frequencies [Hz] of the (m = 0, n) ring turning at spin.

    Huang and Soedel (J. Sound Vib. 115(2), 1987) in the rotating frame, for the model's
    own ring: the m = 0 Donnell-Mushtari stiffness with the sidewall foundation and the
    inflation prestress per unit area (rows v, w of ``dm_matrix``), the centrifugal hoop
    prestress N_0, and the rotating-frame inertia of v, w ~ exp(i (n th + omega t)):
    tangential ``mu (-omega^2 v + 2 i Omega omega w - Omega^2 v)``, radial
    ``mu (-omega^2 w - 2 i Omega omega v - Omega^2 w)``. The determinant
    ``(k_vv - s)(k_ww - s) - (k_vw - 2 mu Omega omega)^2`` with ``s = mu (omega^2 +
    Omega^2)`` is a quartic in omega; a wave exp(i (n th_rot + omega t)) is
    exp(i (n th_fixed + (omega - n Omega) t)) at the hub, so ``f = |omega - n Omega|``.
    """
    mu = tire.density * tire.thickness
    a = tire.outer_radius
    k = mu * omega_scale(tire) * dm_matrix(tire, 0, n)
    n0 = hoop_prestress(tire, spin)
    kvv, kww = k[1, 1] + n0 / a ** 2, k[2, 2] + n0 * n * n / a ** 2
    kvw = k[1, 2] + n0 * n / a ** 2
    s = np.array([mu * spin ** 2, 0.0, mu])
    c = np.array([kvw, -2.0 * mu * spin])
    poly = P.polysub(P.polymul(P.polysub([kvv], s), P.polysub([kww], s)), P.polymul(c, c))
    roots = np.roots(poly[::-1])
    assert np.all(np.abs(roots.imag) < 1e-9 * np.abs(roots))      # real: stable ring
    return np.sort(np.abs(roots.real - n * spin)) / (2.0 * np.pi)


@pytest.fixture(scope='module')
def seed_free():
    """Return the seed's lossless free tire with its cavity at 0, +80 and -80 km/h."""
    return {v: build_model(SMALL_SEED.with_values({'rolling.speed': v * KMH}), 'free',
                           prune=False) for v in (0.0, 80.0, -80.0)}


@pytest.fixture(scope='module')
def real_80():
    """Return the real-tire default on the road at 40 and 80 km/h."""
    return {v: build_model(ModelConfig.default().with_values({'rolling.speed': v * KMH}))
            for v in (40.0, 80.0)}


def test_standstill_is_bit_identical():
    """rolling.speed 0 adds nothing: the matrices equal those of a config without it."""
    base = build_model(SMALL_SEED, 'free')
    zero = build_model(SMALL_SEED.with_values({'rolling.speed': 0.0}), 'free')
    assert zero.spin_rad_s == 0.0
    for name in ('M', 'C', 'K', 'K_loss', 'B', 'B_acc', 'Cx', 'D'):
        assert np.array_equal(getattr(base.system, name), getattr(zero.system, name)), name
    assert not np.any(base.system.C)


def test_rotation_matrices_are_skew_and_symmetric():
    """S and A are skew (gyroscopic), K_w and K_N symmetric; a rigid translation feels none."""
    modes = shell_modes(RING.tire, RING.model)
    S, K_w, K_N = shell_rotation_matrices(modes)
    scale = np.max(np.abs(S))
    # round-off of products of unit-normalised amplitudes
    assert np.max(np.abs(S + S.T)) <= 1e-12 * scale
    assert np.max(np.abs(K_w - K_w.T)) <= 1e-12 * np.max(np.abs(K_w))
    assert np.max(np.abs(K_N - K_N.T)) <= 1e-12 * np.max(np.abs(K_N))
    # the band's rigid z translation (v = sin th, w = -cos th) in the m = 0, n = 1 cos pair
    from tirecav_core.structure import rigid_projection
    gamma = rigid_projection(modes)[2]                   # int rho h phi . e_z dA
    assert np.max(np.abs(S @ gamma)) <= 1e-12 * scale * np.max(np.abs(gamma))
    assert np.max(np.abs(K_w @ gamma)) <= 1e-12 * np.max(np.abs(K_w)) * np.max(np.abs(gamma))
    cav = build_model(SMALL_SEED, 'free').cavity
    A, _ = cavity_rotation_matrices(cav)
    assert np.max(np.abs(A + A.T)) <= 1e-12 * np.max(np.abs(A))


def test_rigid_wall_annulus_splits_by_p_times_rotation(seed_free):
    """The cavity block alone (rigid walls) at 80 km/h: each (q, p, l) pair at f_k -+ p f_rot."""
    tm = seed_free[80.0]
    s, sl = tm.system, [i for i, lab in enumerate(tm.system.state_labels)
                        if lab.startswith('a:')]
    sub = np.ix_(sl, sl)
    lam, f = _eig_hz(s.M[sub], s.C[sub], s.K[sub])
    f_rot = tm.spin_rad_s / (2.0 * np.pi)
    cav = tm.cavity.select(np.flatnonzero(~tm.cavity.is_static))
    # one entry per mode: a cos mode at f_k - p f_rot, its sin partner at f_k + p f_rot
    expected = np.sort(np.abs(cav.freq_hz + np.where(cav.orientation == 0, -1.0, 1.0)
                              * cav.p * f_rot))
    # exact in the modal basis: eigenvalue round-off of the balanced pencil
    np.testing.assert_allclose(f, expected, rtol=1e-9)
    assert np.max(np.abs(lam.real)) <= 1e-9 * np.max(np.abs(lam))


def test_rigid_wall_limit_of_the_coupled_model():
    """A band 1e3 times stiffer: the coupled p = 1 modes at f_c -+ f_rot within 1 % (issue 11)."""
    cfg = SMALL_SEED.with_values({'tire.youngs_modulus': 75.0e9, 'model.structure_fmax_hz':
                                  2.0e4, 'rolling.speed': 80.0 * KMH})
    tm = build_model(cfg, 'free', prune=False)
    s = tm.system
    _, f = _eig_hz(s.M, s.C, s.K)
    f_rot = tm.spin_rad_s / (2.0 * np.pi)
    f_c = cavity_frequency(cfg)
    for p_order, target in ((1, f_c - f_rot), (1, f_c + f_rot)):
        assert np.min(np.abs(f / target - 1.0)) < 0.01, (p_order, target)
    # and the p-th: (0, 2, 0) at f_2 -+ 2 f_rot
    cav = tm.cavity
    f2 = float(cav.freq_hz[(cav.q == 0) & (cav.p == 2) & (cav.l == 0)][0])
    for target in (f2 - 2.0 * f_rot, f2 + 2.0 * f_rot):
        assert np.min(np.abs(f / target - 1.0)) < 0.01, target


@pytest.mark.parametrize('n', (1, 2, 3), ids=('n1', 'n2', 'n3'))
def test_ring_modes_follow_the_huang_soedel_law(n):
    """The m = 0 band modes against the closed-form rotating-ring quartic, 0 to 130 km/h."""
    for v in (0.0, 40.0, 80.0, 130.0):
        tm = build_model(RING.with_values({'rolling.speed': v * KMH}), 'free', prune=False)
        s = tm.system
        idx = [i for i, lab in enumerate(s.state_labels)
               if lab.startswith('s:') and f':m0:n{n}:' in lab]
        rest = np.setdiff1d(np.arange(s.n_states), idx)
        # d/dtheta keeps (m, n): the (m = 0, n) block is decoupled exactly
        for X in (s.C, s.K):
            assert not np.any(X[np.ix_(idx, rest)]) and not np.any(X[np.ix_(rest, idx)])
        sub = np.ix_(idx, idx)
        _, f = _eig_hz(s.M[sub], s.C[sub], s.K[sub])
        # modal projection of the continuous ring: exact, eigenvalue round-off
        np.testing.assert_allclose(f, ring_law_hz(RING.tire, n, tm.spin_rad_s), rtol=1e-9)


def test_n1_at_the_hub_follows_the_ring_law():
    """The free tire's hub F_z / z_hub structural peaks sit on the ring law's n = 1 pairs."""
    for v in (40.0, 80.0, 130.0):
        cfg = RING.with_values({'tire.loss_factor': 0.03, 'rolling.speed': v * KMH})
        tm = build_model(cfg, 'free')
        law = ring_law_hz(cfg.tire, 1, tm.spin_rad_s)     # translation pair, in-plane pair
        peaks = frf_peaks(tm.system, 'hub', 'fz', 30.0, 200.0, 4, df=0.25)
        f = np.array([p[0] for p in peaks])
        # the upper (mostly tangential) n = 1 pair splits by ~4 f_rot: both peaks show
        for target in law[2:]:
            # peak of a mode with loss factor 0.03 sits within eta^2 / 8 ~ 1e-4 of f_n,
            # plus the pull of the neighbouring modes: 1 %
            assert np.min(np.abs(f / target - 1.0)) < 0.01, (v, target, f)
        # the translation pair: a rigid translation feels no rotation, so it splits by
        # far less than 2 f_rot and stays at its standstill frequency
        f0 = ring_law_hz(cfg.tire, 1, 0.0)[0]
        assert law[1] - law[0] < 0.1 * 2.0 * tm.spin_rad_s / (2.0 * np.pi)
        assert np.min(np.abs(f - f0)) < (law[1] - law[0]) + 0.01 * f0


def test_lossless_rolling_tire_is_stable_and_gyroscopically_reciprocal(seed_free):
    """No loss: purely imaginary eigenvalues; the spectrum at -V equals that at +V."""
    lam_p, f_p = _eig_hz(seed_free[80.0].system.M, seed_free[80.0].system.C,
                         seed_free[80.0].system.K)
    lam_m, f_m = _eig_hz(seed_free[-80.0].system.M, seed_free[-80.0].system.C,
                         seed_free[-80.0].system.K)
    scale = np.max(np.abs(lam_p))
    # round-off of the first-order eigenproblem (balanced scales 1e-6 .. 1e4)
    assert np.max(np.abs(lam_p.real)) <= 1e-8 * scale
    np.testing.assert_allclose(f_p, f_m, rtol=1e-8)


def test_band_receptance_is_gyroscopically_reciprocal():
    """In vacuo band: Z(omega, Omega)^T = Z(omega, -Omega), so H(Omega) = H(-Omega)^T."""
    p = build_model(RING.with_values({'rolling.speed': 80.0 * KMH}), 'free', prune=False)
    m = build_model(RING.with_values({'rolling.speed': -80.0 * KMH}), 'free', prune=False)
    idx = [i for i, lab in enumerate(p.system.state_labels) if lab.startswith('s:')]
    sub = np.ix_(idx, idx)
    forces = np.eye(p.system.n_states)[:, idx]
    Hp = p.system.transfer([37.0, 90.0], forces, forces.T)
    Hm = m.system.transfer([37.0, 90.0], forces, forces.T)
    assert np.any(np.abs(Hp - np.transpose(Hp, (0, 2, 1))) > 1e-3 * np.max(np.abs(Hp)))
    np.testing.assert_allclose(Hp, np.transpose(Hm, (0, 2, 1)), rtol=0,
                               atol=1e-10 * np.max(np.abs(Hp)))
    assert np.array_equal(p.system.C[sub], -m.system.C[sub])


def test_state_space_matches_frequency_domain_at_speed():
    """The gyroscopic C goes through viscous_equivalent and the modal state-space unchanged."""
    s = build_model(SMALL_SEED.with_values({'rolling.speed': 80.0 * KMH,
                                            'tire.loss_factor': 0.03}), 'free').system
    v = s.viscous_equivalent()
    # the mapped loss is added to the gyroscopic C, which it leaves alone
    still = replace(s, C=np.zeros_like(s.C)).viscous_equivalent()
    np.testing.assert_allclose(v.C, s.C + still.C, rtol=0, atol=1e-12 * np.max(np.abs(v.C)))
    f = np.linspace(150.0, 300.0, 61)
    H = v.frf(f, method='direct')
    Hs = ModalStateSpace.from_system(v).frf(f)
    # modal sum against dense solves: conditioning of the eigenvectors (~1e2) x 1e-12
    np.testing.assert_allclose(Hs, H, rtol=0, atol=1e-8 * np.max(np.abs(H)))


def test_real_tire_cavity_pair_is_the_free_pair_opened_by_the_patch(real_80):
    """
    Default tire on the road: the F_z cavity pair is the free turning pair and the patch's split.

    Rigid walls put the p = 1 pair at f_c -+ f_rot exactly
    (``test_rigid_wall_annulus_splits_by_p_times_rotation``). The band's modes pull the
    coupled pair (they lift the free tire's cavity peak 18 Hz above the rigid-wall f_010)
    and, turning, pull its two members apart further: the free, axisymmetric tire turning
    at the loaded tire's spin gives that pair, ``s`` (an independent computation, no patch;
    24.3 Hz at 80 km/h against 2 f_rot = 22.6 Hz on the default). The patch adds the
    standing split ``Delta`` of the pair (``validation.cavity_split``: vertical minus
    fore-aft at rest), which the turning gas couples with ``s`` as two standing modes Delta
    apart coupled by a gyroscopic term s / 2: ``sqrt(Delta^2 + s^2)``. Bound: the patch's
    own change of the band's pull on each member is first order in the patch's coupling,
    which at rest moves the two members apart by Delta: the pair lies within Delta of the
    prediction. The pair grows with speed.
    """
    from tirecav_core.validation import cavity_split
    cfg = ModelConfig.default()
    f010 = cavity_frequency(cfg)
    # the pair at 40 and 80 km/h stays within f_010 (1 + 15 %): 224-250 Hz
    lo, hi = f010, window(f010)[1]
    delta = cavity_split(cfg)['cavity_split_hz']
    assert delta > 0.0
    seps = []
    for v in (40.0, 80.0):
        tm = real_80[v]
        # 1 Hz grid: the rolling pair is ~2 Hz wide and 10 Hz or more apart; 0.01 Hz is
        # 0.1 % of the smallest separation checked
        peaks = frf_peaks(tm.system, 'road', 'fz', lo, hi, 2, df=1.0, xtol=0.01)
        sep = peaks[1][0] - peaks[0][0]
        seps.append(sep)
        if v == 80.0:
            free = build_model(cfg.with_values(
                {'rolling.speed': tm.spin_rad_s * cfg.tire.outer_radius}), 'free')
            assert free.spin_rad_s == pytest.approx(tm.spin_rad_s, rel=1e-12)
            pair = frf_peaks(free.system, 'hub', 'fz', lo, hi, 2, df=1.0, xtol=0.01)
            s = pair[1][0] - pair[0][0]
            assert abs(sep - np.hypot(delta, s)) < delta, (peaks, pair, delta)
    assert seps[0] < seps[1]


def test_speed_form_reproduces_the_build_at_any_speed():
    """C = C_0 + Omega C_1, K = K_0 + Omega^2 K_2: two builds give every speed."""
    from tirecav_core.rolling import SpeedForm
    form = SpeedForm.build(SMALL_SEED, 'deformed')
    for v in (0.0, 55.0, 130.0):
        direct = build_model(SMALL_SEED.with_values({'rolling.speed': v * KMH})).system
        fast = form.at_speed(v * KMH)
        assert fast.state_labels == direct.state_labels
        for name in ('M', 'C', 'K', 'K_loss', 'B', 'B_acc', 'Cx', 'D'):
            a, b = getattr(fast, name), getattr(direct, name)
            # a difference quotient at 1 rad/s of terms exactly linear / quadratic in
            # Omega: round-off of the sums, relative to the largest entry
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-10 * max(np.max(np.abs(b)), 1.0),
                                       err_msg=name)


def test_coupled_point_receptance_is_gyroscopically_reciprocal():
    """Band and air: w_i / F_j at +V equals w_j / F_i at -V (two space-fixed points)."""
    cfg = SMALL_SEED.with_values({'tire.loss_factor': 0.03})
    models = {v: build_model(cfg.with_values({'rolling.speed': v * KMH}), 'free', prune=False)
              for v in (80.0, -80.0)}
    L = cfg.tire.width
    points = [(0.5 * L, np.pi / 2), (0.3 * L, 2.0), (0.7 * L, 0.4)]
    f = np.linspace(20.0, 600.0, 117)
    H = {}
    for v, tm in models.items():
        st = tm.structure
        F = np.zeros((tm.system.n_states, len(points)))
        for j, (x, th) in enumerate(points):
            F[:st.n_dynamic, j] = st.dynamic_load(st.point_force(x, th))
        H[v] = tm.system.transfer(f, F, F.T)
    scale = np.max(np.abs(H[80.0]))
    # the rotation breaks plain reciprocity at its own size ...
    assert np.max(np.abs(H[80.0] - np.transpose(H[80.0], (0, 2, 1)))) > 1e-3 * scale
    # ... and keeps the gyroscopic one; 1e-9: round-off through the eigenvector basis
    np.testing.assert_allclose(H[80.0] / scale, np.transpose(H[-80.0], (0, 2, 1)) / scale,
                               rtol=0, atol=1e-9)


def _rotating_frame_block(tm0, n, spin):
    """
    Return (M, C, K, labels) of the (n, p = n) block of the free tire in the rotating frame.

    An independent statement of the same physics: in the frame turning with the wheel the
    air is at rest against the walls (the plain wave equation, no convective and no
    convected-coupling term) and the band feels only the turning basis: its velocity is
    ``r' + Omega e_y x (a e_r + r)``, components ``(u', v' + Omega w, w' - Omega v)``
    (Huang and Soedel 1987), so Coriolis ``2 Omega int rho h phi_i . J phi_j`` and
    centrifugal ``-Omega^2 int rho h J phi_i . J phi_j`` with ``J (u, v, w) = (0, w, -v)``,
    and the hoop prestress ``N_0 K_N``. J maps a cos mode (V, W) onto the sin shape with
    ``(V', W') = (-W, -V)`` and a sin mode onto the cos shape with ``(W, V)``.
    """
    s = tm0.system
    modes = tm0.structure.retained
    idx = [i for i, lab in enumerate(s.state_labels)
           if (lab.startswith('s:') and f':n{n}:' in lab) or lab.startswith(f'a:q0:p{n}:')
           or (lab.startswith('a:') and f':p{n}:' in lab)]
    idx = sorted(set(idx))
    sub = np.ix_(idx, idx)
    M, K = s.M[sub].copy(), s.K[sub].copy()
    C = np.zeros_like(M)
    t = tm0.config.tire
    mu = t.density * t.thickness
    c = mu * t.outer_radius * np.pi * modes.axial_mass()
    sgn = np.where(modes.family == 0, -1.0, 1.0)
    Vd, Wd = sgn * modes.W, sgn * modes.V                 # J phi_j as the other family
    same = (modes.m[:, None] == modes.m[None, :]) & (modes.n[:, None] == modes.n[None, :])
    other = same & (modes.family[:, None] != modes.family[None, :])
    alike = same & (modes.family[:, None] == modes.family[None, :])
    S = np.where(other, c[None, :] * (np.outer(modes.V, Vd) + np.outer(modes.W, Wd)), 0.0)
    Kw = np.where(alike, c[None, :] * (np.outer(Vd, Vd) + np.outer(Wd, Wd)), 0.0)
    # the hoop prestress as in the fixed frame: a potential, the same in either frame
    _, _, K_N = shell_rotation_matrices(modes)
    n0 = hoop_prestress(t, spin)
    pos = {lab: k for k, lab in enumerate(s.state_labels[i] for i in idx)}
    shell = [pos[lab] for lab in modes.labels() if lab in pos]
    keep = [j for j, lab in enumerate(modes.labels()) if lab in pos]
    blk = np.ix_(shell, shell)
    kk = np.ix_(keep, keep)
    C[blk] += 2.0 * spin * S[kk]
    K[blk] += n0 * K_N[kk] - spin ** 2 * Kw[kk]
    return M, C, K, [s.state_labels[i] for i in idx], idx


def test_fixed_frame_is_the_rotating_frame_seen_from_the_hub(seed_free):
    """
    Coupled free tire: fixed-frame eigenvalues = rotating-frame ones -+ i n Omega.

    The convected coupling terms (2 Omega T, Omega^2 U) and the air's convective terms
    are what turns the rotating-frame physics (air at rest against the walls) into the
    space-fixed description; this is the one law that pins them (reciprocity and
    stability hold for any such polynomial in d/dtheta).
    """
    tm, tm0 = seed_free[80.0], seed_free[0.0]
    spin = tm.spin_rad_s
    for n in (1, 2):
        M, C, K, labels, idx = _rotating_frame_block(tm0, n, spin)
        rest = np.setdiff1d(np.arange(tm.system.n_states), idx)
        for X in (tm.system.M, tm.system.C, tm.system.K):      # the n-block is decoupled
            assert not np.any(X[np.ix_(idx, rest)]) and not np.any(X[np.ix_(rest, idx)])
        sub = np.ix_(idx, idx)
        lam_f, _ = _eig_hz(tm.system.M[sub], tm.system.C[sub], tm.system.K[sub])
        nn = M.shape[0]
        A = np.block([[np.zeros((nn, nn)), np.eye(nn)],
                      [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])
        lam_r, vec = np.linalg.eig(A)
        # direction of each rotating-frame wave: x_sin = +i x_cos is exp(+i n theta)
        partner = {lab: labels.index(lab.replace(':cos', ':sin')) for lab in labels
                   if ':cos' in lab}
        shifted = []
        for k in np.flatnonzero(lam_r.imag > 0):
            x = vec[:nn, k]
            i_cos = max(partner, key=lambda lab: abs(x[labels.index(lab)]))
            ratio = x[partner[i_cos]] / x[labels.index(i_cos)]
            direction = 1.0 if ratio.imag > 0 else -1.0
            assert abs(abs(ratio) - 1.0) < 1e-6            # a travelling wave
            shifted.append(lam_r[k].imag - direction * n * spin)
        expected = np.sort(np.abs(shifted)) / (2.0 * np.pi)
        got = np.sort(lam_f.imag[lam_f.imag > 0]) / (2.0 * np.pi)
        # two eigenproblems of the same physics: round-off of the balanced pencils
        np.testing.assert_allclose(got, expected, rtol=1e-8)


@pytest.fixture(scope='module')
def real_family():
    """Return the SpeedForm and SpeedFamily of the real-tire default on the road."""
    from tirecav_core.rolling import SpeedFamily, SpeedForm
    form = SpeedForm.build(ModelConfig.default(), 'deformed')
    return form, SpeedFamily(form, 1000.0)


def test_speed_family_at_standstill_is_the_undamped_basis(real_family):
    """At 0 the fixed-basis algebra is undamped_basis itself: the same FRF, to round-off."""
    form, family = real_family
    a = family.at_speed(0.0)
    b = ModalStateSpace.from_system(form.base, basis_fmax_hz=1000.0)
    f = np.linspace(20.0, 400.0, 96)
    Hb = b.frf(f)
    # one algebra with a diagonal Kt (the solve of the residualized block is exact):
    # round-off of the products, against the largest entry
    np.testing.assert_allclose(a.frf(f), Hb, rtol=0, atol=1e-10 * np.max(np.abs(Hb)))


def test_speed_family_response_within_the_speed_grid_s_own_error(real_family):
    """
    The standing tire's basis at 130 km/h: its response errs less than the speed grid's.

    Reference: the FRF (10-500 Hz, every input and output, the channel-group scale) of
    the exact (complete) decomposition of the system assembled at the speed. Bound: the
    family's own FRF change over half a step of the speed grid it serves
    (``reduction.speed_step_kmh`` / 2 = 2.5 km/h), the smaller of the two directions: a
    node on the grid is that far off anyway (docs/time-domain.md 7a). The response, not
    each mode: the family's modes near 400-500 Hz lie closer together than their own
    half-power bandwidths (0.16 Hz apart, 19 Hz wide at 416 Hz on the laminated band),
    where single eigenvalues move at first order with the loss factors' viscous mapping
    while their summed response does not (docs/validation.md, the band's bending).
    Measured (2026-12-18, 130 km/h): 0.065 against 0.279 on the default (the laminated
    band), 0.036 against 0.539 on the isotropic band. Mode by mode the isotropic band's
    stays within 0.72 of each mode's shift, the laminated band's does not above 380 Hz
    (``validation.speed_family_errors``, reported, not asserted).
    """
    from tirecav_core.validation import speed_family_response_errors
    _, family = real_family
    e = speed_family_response_errors(family, 130.0, half_step_kmh=2.5)
    assert e['family_vs_exact'] < min(e['half_step_down'], e['half_step_up']), e


def test_speed_grid_points_and_the_configured_speed():
    """Grid: multiples of reduction.speed_step_kmh plus rolling.speed itself, in mm/s."""
    from tirecav_core.variants import VariantFactory
    f = VariantFactory(ModelConfig.default().with_values({'rolling.speed': 22.2}))
    assert f.speed_key() == 22200 and f.speed_key(22.0) == 22200
    assert f.speed_key(0.6) == 0 and f.speed_key(0.7) == 1389      # 5 km/h = 1.3889 m/s
    assert f.speed_key(-3.0) == -2778
    v = np.array([22.0, 0.6, 0.7, -3.0, 30.0])
    assert list(f.speed_keys(v)) == [f.speed_key(x) for x in v]


@pytest.fixture(scope='module')
def ramp():
    """Return a simulator of the real tire and its run through a speed ramp."""
    from tirecav_core.simulation import Simulator
    cfg = ModelConfig.default().with_values({'reduction.speed_step_kmh': 10.0})
    sim = Simulator(cfg, background=False, switchable=False)
    fs, T = 2000.0, 12.0
    t = np.arange(int(fs * T)) / fs
    road = 3e-4 * np.random.default_rng(7).standard_normal(t.size)
    speed = 130.0 * KMH * t / T
    return sim, t, road, speed, sim.run(t, road, speed=speed)


def test_a_speed_ramp_opens_the_cavity_pair_as_the_model_at_each_speed(ramp, real_family):
    """
    0 to 130 km/h: F_z's cavity pair opens with the speed as the speed grid switches.

    Over a window the speed sweeps, so the pair's separation lies between the model's
    own separations (its frequency response at a speed, ``rolling.SpeedFamily``: 2 f_rot
    to first order, wider by the static split and the band's pull) at the window's ends,
    widened by the grid (half a step each way) and the spectral resolution (2 bins of
    0.98 Hz). 2 f_rot itself bounds it from below.
    """
    from scipy import signal

    from tirecav_core.validation import model_pair_separation, pair_separation
    sim, t, road, speed, res = ramp
    _, family = real_family
    fs = 1.0 / (t[1] - t[0])
    assert np.all(np.isfinite(res.wrench)) and not np.any(res.status)
    ff = np.arange(190.0, 290.0, 0.05)
    half = 10.0 * KMH / 2.0
    seps = []
    for a, b in ((4.0, 8.0), (8.0, 12.0)):
        sl = slice(int(a * fs), int(b * fs))
        f, p = signal.welch(res.wrench[sl, 2], fs=fs, nperseg=2048)
        band = (f > 190.0) & (f < 290.0)
        sep = pair_separation(f[band], p[band])
        low = model_pair_separation(family, speed[sl][0] - half, ff)
        high = model_pair_separation(family, speed[sl][-1] + half, ff)
        assert low - 2.0 < sep < high + 2.0, (a, sep, low, high)
        rot = (speed[sl][0] - half) / (2.0 * np.pi * sim.rolling_radius)
        assert sep > 2.0 * rot - 2.0, (a, sep, rot)
        seps.append(sep)
    assert seps[0] < seps[1]
    assert sim.speed == pytest.approx(130.0 * KMH, abs=5.0 * KMH)


def test_a_speed_ramp_steps_as_it_runs(ramp):
    """step() sample by sample gives run()'s numbers through the grid switches."""
    from tirecav_core.simulation import Simulator
    sim, t, road, speed, res = ramp
    other = Simulator(sim._config, factory=sim.factory, background=False, switchable=False)
    n = 4000                       # 0 to 43 km/h: four grid speeds
    out = np.array([other.step(t[i], road[i], speed=speed[i]).wrench for i in range(n)])
    # the same discretizations and switches; blocked against per-sample arithmetic
    np.testing.assert_allclose(out, res.wrench[:n], rtol=0,
                               atol=1e-9 * np.max(np.abs(res.wrench[:n])))


def test_a_new_speed_is_built_in_the_background_and_counted_until_then():
    """missing_angle='nearest': the nearest built speed meanwhile, counted, then the own."""
    from tirecav_core.simulation import Simulator
    sim = Simulator(SMALL_SEED.with_values({'tire.loss_factor': 0.03}), missing_angle='nearest',
                    switchable=False)
    try:
        sim.step(0.0, 0.0)                  # no speed stated: nothing requested
        assert sim.factory.pending() == 0
        first = sim.step(1e-3, 1e-4, speed=80.0 * KMH)
        assert first.status == 'ok' and np.all(np.isfinite(first.wrench))
        assert sim.speed_requested == 80.0 * KMH
        # requested by that step, not built within it: the standing tire stood in
        assert sim.speed == 0.0 and sim.speed_substitutions == 1
        assert sim.speed_substitution_max == pytest.approx(80.0 * KMH, abs=2.5 * KMH)
        assert sim.wait_ready(120.0)
        count = sim.speed_substitutions
        sim.step(2e-3, 1e-4, speed=80.0 * KMH)
        assert sim.speed == pytest.approx(80.0 * KMH, abs=2.5 * KMH)
        assert sim.speed_substitutions == count
    finally:
        sim.close()


def _turning_pair(n: int, omega_rot: float, f0_hz: float = 100.0, eta: float = 0.03,
                  material: bool = True):
    """
    One cos/sin mode pair of order n turning at omega_rot, loss eta in the material.

    In the material frame an oscillator ``D^2 q + w0^2 (1 + i eta) q = f`` with ``D = d/dt
    + Omega S``, ``S = n J`` (J the quarter turn); in the fixed frame ``q'' + 2 Omega S q'
    + (w0^2 - n^2 Omega^2) q`` plus the loss. ``material``: the material rate ``Omega S``
    is stated (``Builder.couple('R', ...)``), else the loss acts on the fixed-frame rate.
    """
    from tirecav_core.assembly import Builder
    w0 = 2.0 * np.pi * f0_hz
    S = n * np.array([[0.0, -1.0], [1.0, 0.0]])
    bld = Builder(input_names=('road',))
    bld.add_block('structure', ['s:cos', 's:sin'], M=np.eye(2),
                  K=(w0 ** 2 - (n * omega_rot) ** 2) * np.eye(2),
                  K_loss=eta * w0 ** 2 * np.eye(2))
    bld.couple('C', 'structure', 'structure', 2.0 * omega_rot * S)
    if material:
        bld.couple('R', 'structure', 'structure', omega_rot * S)
    bld.add_input('structure', 'road', force=np.array([1.0, 0.0]))
    out = np.zeros((6, 2))
    out[2, 0] = 1.0
    bld.add_output('structure', out)
    return bld.build(), w0


@pytest.mark.parametrize('n', [1, 3])
def test_viscous_loss_on_the_material_rate_keeps_each_split_peak(n):
    """
    The time domain's split pair carries the loss of the complex stiffness.

    A pair of order n turning at Omega (``_turning_pair``, n Omega = 0.2 w0): in waves,
    the force on the cos coordinate drives each of the two with half its amplitude, and
    the material of each deforms at ``omega -+ n Omega``, so in closed form
    ``H = (h(omega - n Omega) + h(omega + n Omega)) / 2`` with the material's
    ``h(w) = 1 / (w0^2 - w^2 + i eta w0^2)`` (complex stiffness) or ``1 / (w0^2 - w^2 +
    i eta w0 w)`` (viscous at w0). The frequency domain equals the first and the modal
    time domain with the material rate the second, to round-off (1e-9); their peaks at
    ``w0 -+ n Omega`` then agree to O(eta^2) (1e-3: viscous and hysteretic peaks differ
    by eta^2 / 8 = 1e-4, the other wave's tail adds a few times that). With the loss on
    the fixed-frame rate instead the peaks are off by about ``-+ n Omega / w0`` (more
    than 15 % here).
    """
    eta, f0 = 0.03, 100.0
    omega_rot = 0.2 * 2.0 * np.pi * f0 / n
    for material in (True, False):
        system, w0 = _turning_pair(n, omega_rot, f0, eta, material)
        modal = ModalStateSpace.from_system(system)
        for sign in (-1.0, 1.0):
            fc = f0 + sign * n * omega_rot / (2.0 * np.pi)
            f = fc + np.arange(-3.0, 3.0, 0.01)
            w = 2.0 * np.pi * f
            wm = (w - n * omega_rot, w + n * omega_rot)
            hyst = sum(0.5 / (w0 ** 2 - x ** 2 + 1j * eta * w0 ** 2) for x in wm)
            visc = sum(0.5 / (w0 ** 2 - x ** 2 + 1j * eta * w0 * x) for x in wm)
            fd = system.frf(f)[:, 2, 0]
            td = modal.frf(f)[:, 2, 0]
            np.testing.assert_allclose(fd, hyst, rtol=1e-9)
            peak = np.abs(td).max() / np.abs(fd).max()
            if material:
                np.testing.assert_allclose(td, visc, rtol=1e-9)
                assert peak == pytest.approx(1.0, abs=1e-3), (n, sign)
            else:
                assert abs(peak - 1.0) > 0.15, (n, sign)
