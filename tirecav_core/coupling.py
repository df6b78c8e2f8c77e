"""
Shell-cavity coupling, the hub-motion source and the rim pressure path.

Acoustic modal pressures P_k (``p = sum_k psi_k P_k``, ``cavity.py``) obey, from the
wave equation and the wall condition ``dp/dn = -rho_0 (a_rel . n + z_h'' n_z)`` in the
frame of the hub (seed 3.22-3.36 in modal form; Fahy and Gardonio, *Sound and
Structural Vibration*, 2007, ch. 7)::

    N_k / (rho_0 c^2) (P_k'' + omega_k^2 P_k) + sum_j S_jk q_j'' = -z_h'' int psi_k n_z dS

and the shell modes feel the pressure as ``q_j'' + omega_j^2 q_j - sum_k S_jk P_k = f_j``,
with ``S_jk = int_shell psi_k(a, x, th) w_j(x, th) dS`` (w outward, the pressure pushes the
shell outward). The (0,0,0) mode (omega = 0) is the gas spring of the volume change:
``P_0 = -(rho_0 c^2 / V) int w dS``, eliminated as a static stiffness
``(rho_0 c^2 / V) S_0 S_0^T`` (model-notes item 6).

Selection rules (seed Tables 3.1-3.2): the circumferential integral vanishes unless
n = p and both have the same orientation; the axial integral
``int cos(q pi x / L) sin(m pi x / L) dx`` vanishes unless m + q is odd, so the (0,1,0)
mode meets only n = 1 and odd m.

Rim path (model-notes item 10, beyond the seed): the pressure on the rigid rim r = b and
on the rigid side plates x = 0, L loads the wheel directly: ``F = int p n_out dS`` with
n_out the wall normal out of the air, moments about the spindle point.
"""

from __future__ import annotations

from dataclasses import dataclass
import functools
from typing import Optional

import numpy as np
from numpy.typing import NDArray

from tirecav_core.assembly import Builder
from tirecav_core.cavity import cavity_modes, CavityModes
from tirecav_core.parameters import ModelConfig
from tirecav_core.shell import ShellModes
from tirecav_core.structure import Structure

GAUSS_POINTS = 48


def coupling_matrix(shell: ShellModes, cavity: CavityModes) -> NDArray:
    """
    Return S_jk = int_shell psi_k w_j dS [m^2 per unit coordinates].

    Parameters
    ----------
    shell : ShellModes
        Shell modes (rows).
    cavity : CavityModes
        Cavity modes (columns).

    Returns
    -------
    ndarray, shape (n_shell, n_cavity)

    """
    a = cavity.outer_radius                 # the liner: the band's mid-surface for the seed
    R_a = cavity.radial(np.array([a]))[0]                       # (n_cav,)
    ax = cavity.axial_factor(shell.m, sliding=shell.sliding)    # (n_shell, n_cav)
    same_order = shell.n[:, None] == cavity.p[None, :]
    same_orient = shell.family[:, None] == cavity.orientation[None, :]
    circ = np.where(shell.n[:, None] == 0, 2.0 * np.pi, np.pi)
    # n = 0: only the cos family has w; p = 0: only the cos orientation exists.
    circ = np.where(same_order & same_orient, circ, 0.0)
    return a * shell.W[:, None] * ax * circ * R_a[None, :]


def _radial_moments(cavity: CavityModes):
    """Return (int_b^a R r dr, int_b^a R r^2 dr) per mode by Gauss-Legendre."""
    b, a = cavity.inner_radius, cavity.outer_radius
    x, w = np.polynomial.legendre.leggauss(GAUSS_POINTS)
    r = 0.5 * (a - b) * x + 0.5 * (a + b)
    w = 0.5 * (a - b) * w
    R = cavity.radial(r)                                        # (n_r, n_cav)
    return (w * r) @ R, (w * r ** 2) @ R


def rim_wrench(cavity: CavityModes, spindle_offset: float) -> NDArray:
    """
    Return the wrench on the wheel per unit modal pressure from the rim and side plates.

    Returns
    -------
    ndarray, shape (6, n_cavity)
        [N/Pa, N m/Pa], about the spindle point.

    """
    b, L, d = cavity.inner_radius, cavity.width, spindle_offset
    R_b = cavity.radial(np.array([b]))[0]
    q, p, ori = cavity.q, cavity.p, cavity.orientation
    first, second = _radial_moments(cavity)
    out = np.zeros((6, len(cavity)))
    q0 = q == 0
    odd = (q % 2 == 1)
    # int_0^L (d + x) cos(q pi x / L) dx
    lever = np.where(q0, d * L + 0.5 * L ** 2,
                     (L / (np.pi * np.maximum(q, 1))) ** 2 * ((-1.0) ** q - 1.0))
    cos1 = (p == 1) & (ori == 0)
    sin1 = (p == 1) & (ori == 1)
    # rim: dF = -p e_r b dth dx, dM = -(d + x) p b e_th dth dx
    out[2] += np.where(cos1 & q0, np.pi * b * L * R_b, 0.0)
    out[0] += np.where(sin1 & q0, np.pi * b * L * R_b, 0.0)
    out[3] += np.where(cos1, np.pi * b * R_b * lever, 0.0)
    out[5] += np.where(sin1, -np.pi * b * R_b * lever, 0.0)
    # side plates: F_y = ((-1)^q - 1) int R r dr int T dth; moments (1 - (-1)^q) ...
    p0 = p == 0
    out[1] += np.where(p0 & odd, -2.0 * 2.0 * np.pi * first, 0.0)
    out[3] += np.where(cos1 & odd, -np.pi * 2.0 * second, 0.0)
    out[5] += np.where(sin1 & odd, np.pi * 2.0 * second, 0.0)
    return out


def hub_source(cavity: CavityModes, axis: str = 'z') -> NDArray:
    """
    Return ``int psi_k n_e dS`` over the cavity walls [m^2] (n out of the air), e = z or x.

    n_z is ``-cos th`` on the shell (r = a, n = e_r), ``+cos th`` on the rim (r = b,
    n = -e_r) and 0 on the side plates: only (0, 1, l, cos) modes are driven. n_x is
    ``-sin th`` on the shell and ``+sin th`` on the rim (e_r . x = -sin th, the angle from
    the patch, x forward): only (0, 1, l, sin) modes, the same integral.
    """
    a, b, L = cavity.outer_radius, cavity.inner_radius, cavity.width
    R = cavity.radial(np.array([a, b]))
    orientation = {'z': 0, 'x': 1}[axis]
    sel = (cavity.q == 0) & (cavity.p == 1) & (cavity.orientation == orientation)
    return np.where(sel, np.pi * L * (b * R[1] - a * R[0]), 0.0)


@dataclass(frozen=True)
class CavityBlock:
    """
    What ``add_cavity`` put into the builder, for contributions that join the cavity.

    Attributes
    ----------
    modes : CavityModes
        All kept cavity modes (the static (0,0,0) mode first).
    dynamic : CavityModes
        The modes of the builder block ``cavity`` (the static mode excluded), in order.
    gas_stiffness : float
        rho_0 c^2 / V [Pa/m^3]: uniform pressure per unit volume decrease of the air.
    s0 : ndarray, shape (n_dyn,)
        ``int w dS`` per dynamic structural coordinate [m^2]: P_0 = -gas_stiffness
        (s0 . q + ...) for the volume pushed out by the shell.
    uniform_output : ndarray, shape (6,)
        Static-correction wrench per unit uniform pressure [N/Pa, N m/Pa].
    volume : float
        Air volume V [m^3].
    uniform_input : ndarray, shape (n_in,)
        Uniform pressure per unit input from the held patch's volume change [Pa/m], in
        the builder's input order: ``P_0 = -gas_stiffness (s0 . q) + uniform_input . u``
        (zeros for the free tire).
    coupling : ndarray, shape (n_dyn, n_cav_dyn)
        ``S_jk = int psi_k w_j dS`` of the dynamic structural coordinates and the
        dynamic cavity modes [m^2] (the convective terms of ``rolling.py`` use it).

    """

    modes: CavityModes
    dynamic: CavityModes
    gas_stiffness: float
    s0: NDArray
    uniform_output: NDArray
    volume: float
    uniform_input: NDArray = None
    coupling: NDArray = None


@functools.lru_cache(maxsize=8)
def _coupling_terms(structure: Structure, gas, fmax_hz: float, max_circ_order: int):
    """
    Return (modes, S on the static basis, S on the dynamic coordinates, static outputs).

    Cached per structure object (itself cached by ``model._structure``) and gas: the
    variants of a simulator share them. The arrays are treated as read-only.
    """
    modes = cavity_modes(structure.tire, gas, fmax_hz, max_circ_order)
    S_basis = coupling_matrix(structure.basis, modes)            # (N_basis, n_cav)
    S_dyn = structure.dynamic_load(S_basis)                      # (n_dyn, n_cav)
    R = structure.residual_output(S_basis)                       # (6, n_cav)
    return modes, S_basis, S_dyn, R


def add_cavity(builder: Builder, structure: Structure, config: ModelConfig, case: str,
               unit_field: Optional[NDArray] = None,
               static_field: Optional[NDArray] = None) -> CavityModes:
    """
    Add the acoustic block, its coupling, sources and outputs to the builder.

    Parameters
    ----------
    builder : Builder
        Holds the structural block ``structure`` already.
    structure : Structure
        The structural block.
    config : ModelConfig
        Gas, truncation, acoustic damping and rim-path switches.
    case : str
        ``free`` or ``deformed``.
    unit_field : ndarray, optional
        Static-basis field of the held patch per unit eps (deformed case).
    static_field : ndarray, optional
        Static-basis field of the loaded tire (deformed case, ``cavity.loaded_geometry``).

    Returns
    -------
    CavityBlock
        The modes and the gas-spring data, for the secondary cavities.

    """
    gas = config.cavity
    modes, S_basis, S_dyn, R = _coupling_terms(structure, gas, config.model.cavity_fmax_hz,
                                               config.model.cavity_max_circ_order)
    rc2 = gas.density * gas.speed_of_sound ** 2
    drive = builder.input_names[0]
    static = modes.is_static

    # Gas spring of the (0,0,0) mode: stiffness on the shell, plus the patch-driven part.
    uniform_input = np.zeros(len(builder.input_names))
    for k in np.flatnonzero(static):
        volume = modes.norm[k]
        g = rc2 / volume
        s0 = S_dyn[:, k]
        builder.couple('K', 'structure', 'structure', g * np.outer(s0, s0))
        builder.add_output('structure', -g * np.outer(R[:, k], s0))
        if unit_field is not None:
            dv = S_basis[:, k] @ unit_field                         # volume change per eps
            builder.add_input('structure', drive, force=-g * s0 * dv)
            builder.add_input('structure', 'hub', force=g * s0 * dv)
            d_col = -g * R[:, k] * dv
            builder.add_feedthrough_columns({drive: d_col, 'hub': -d_col})
            uniform_input[0] += -g * dv
            uniform_input[1] += g * dv

    dyn = ~static
    cav = modes.select(np.flatnonzero(dyn))
    S_d = S_dyn[:, dyn]
    Ma = cav.norm / rc2
    Ka = Ma * cav.omega ** 2
    damping = config.acoustic_damping
    eta_a = damping.loss_factor if damping.enabled else 0.0
    if gas.boundary_layer_losses:
        from tirecav_core.cavity import boundary_layer_loss_factors
        eta_a = eta_a + boundary_layer_loss_factors(cav, gas.temperature)
    Ma, Ka = np.diag(Ma), np.diag(Ka)
    if case == 'deformed' and gas.loaded_geometry and unit_field is not None:
        dM, dK = loaded_cavity(structure, cav, static_field, rc2, gas.density)
        Ma, Ka = Ma + dM, Ka + dK
    builder.add_block('cavity', cav.labels(), M=Ma, K=Ka,
                      K_loss=eta_a * np.diag(Ka)[:, None] * np.eye(len(Ka)))
    builder.couple('K', 'structure', 'cavity', -S_d)
    builder.couple('M', 'cavity', 'structure', S_d.T)
    # Static correction of the pressure loads on the truncated shell modes.
    builder.add_output('cavity', R[:, dyn])
    if config.rim_pressure_path:
        builder.add_output('cavity', rim_wrench(cav, config.tire.spindle_offset))
    builder.add_input('cavity', 'hub', acceleration=-hub_source(cav))
    if 'hub-x' in builder.input_names:
        builder.add_input('cavity', 'hub-x', acceleration=-hub_source(cav, 'x'))
    if unit_field is not None:
        src = S_basis[:, dyn].T @ unit_field                     # per unit eps''
        builder.add_input('cavity', drive, acceleration=-src)
        builder.add_input('cavity', 'hub', acceleration=src)
    k0 = int(np.flatnonzero(static)[0])
    return CavityBlock(modes=modes, dynamic=cav, gas_stiffness=rc2 / modes.norm[k0],
                       s0=S_dyn[:, k0].copy(), uniform_output=R[:, k0].copy(),
                       volume=float(modes.norm[k0]), uniform_input=uniform_input,
                       coupling=S_d)


#: Liner quadrature of the loaded-cavity perturbation: equispaced angles, Gauss points
#: across the width.
LOADED_ANGLES = 720
LOADED_AXIAL = 24


def liner_displacement(structure: Structure, field: NDArray, x: NDArray,
                       theta: NDArray) -> NDArray:
    """Return the radial displacement [m] of a static-basis field on a (x, theta) grid."""
    b = structure.basis
    keep = np.flatnonzero(np.abs(field * b.W) > 1e-12 * np.max(np.abs(field * b.W)))
    sub = b.subset(keep)
    _, ax = sub.axial(x)                                     # (n_x, n_keep)
    # sum the axial factors of the modes that share (n, family) first: the angular
    # factor cos(n th) or sin(n th) is then evaluated once per order, not per mode
    key = 2 * sub.n + sub.family
    orders, inverse = np.unique(key, return_inverse=True)
    A = np.zeros((orders.size, x.size))
    np.add.at(A, inverse, (ax * (field[keep] * sub.W)).T)
    nth = np.multiply.outer(theta, orders // 2)
    ang = np.where(orders % 2 == 1, np.sin(nth), np.cos(nth))   # (n_th, n_orders)
    return A.T @ ang.T                                       # (n_x, n_th)


def loaded_cavity(structure: Structure, cav: CavityModes, field: NDArray, rc2: float,
                  density: float):
    """
    Return (dM, dK) of the cavity modes in the statically flattened tire.

    Rayleigh-Ritz with the modes of the undeformed annulus on the deformed domain
    (Morse and Ingard, *Theoretical Acoustics*, 1968, sec. 9.4 on boundary
    perturbations): the acoustic mass ``int psi_k psi_l dV / (rho c^2)`` and stiffness
    ``int grad psi_k . grad psi_l dV / rho`` change by the thin layer the liner's static
    radial displacement w_s adds (w_s > 0) or removes (w_s < 0)::

        dM_kl = int_S psi_k psi_l w_s dS / (rho c^2)
        dK_kl = int_S grad psi_k . grad psi_l w_s dS / rho

    At the patch the p = 1 mode with its pressure antinode there (cos, vertical) loses
    potential energy and rises; the one with its node there (sin, fore-aft) loses
    kinetic energy and falls: fore-aft below vertical, the split of a loaded tire.
    """
    a = cav.outer_radius
    gx, gw = np.polynomial.legendre.leggauss(LOADED_AXIAL)
    x = 0.5 * cav.width * (gx + 1.0)
    wx = 0.5 * cav.width * gw
    theta = np.arange(LOADED_ANGLES) * (2.0 * np.pi / LOADED_ANGLES)
    wt = 2.0 * np.pi / LOADED_ANGLES
    w_s = liner_displacement(structure, field, x, theta)    # (n_x, n_th)
    R = cav.radial(np.array([a]))[0]                         # (n,)
    kq = cav.q * np.pi / cav.width
    X = np.cos(np.multiply.outer(x, kq))                     # (n_x, n)
    dX = -kq * np.sin(np.multiply.outer(x, kq))
    pt = np.multiply.outer(theta, cav.p)
    T = np.where(cav.orientation == 1, np.sin(pt), np.cos(pt))          # (n_th, n)
    dT = cav.p * np.where(cav.orientation == 1, np.cos(pt), -np.sin(pt))
    wgt = w_s * (wx[:, None] * wt * a)                      # (n_x, n_th) dS w_s

    # psi_k psi_l = R_k R_l X_k X_l T_k T_l: sum over the grid by two contractions
    def pair(Fx, Ft, Gx, Gt):
        # optimize: pairwise BLAS contractions, a fifth of the time of the plain loops
        A = np.einsum('ij,ik,il->jkl', wgt, Fx, Gx, optimize=True)          # (n_th, n, n)
        return np.einsum('jkl,jk,jl->kl', A, Ft, Gt, optimize=True)
    RR = np.outer(R, R)
    dM = RR * pair(X, T, X, T) / rc2
    grad = pair(dX, T, dX, T) + pair(X, dT, X, dT) / a ** 2
    dK = RR * grad / density
    return _even(0.5 * (dM + dM.T), cav), _even(0.5 * (dK + dK.T), cav)


#: Largest cos-sin entry of a loaded-cavity matrix, relative to the geometric mean of its
#: diagonal, that is taken for quadrature round-off (measured ~1e-17 on the default tire).
EVEN_RTOL = 1e-12


def _even(D: NDArray, cav: CavityModes) -> NDArray:
    """
    Return ``D`` with its cos-sin entries zero when they are round-off.

    The static liner displacement of a tire on a flat road is even about the patch
    centre, so ``int psi_k psi_l w_s dS`` vanishes between a cos-type and a sin-type
    mode; the quadrature leaves ~1e-17 of the diagonal there, which would couple the
    symmetric and the antisymmetric families and keep the whole antisymmetric family
    (that no road input drives) out of :meth:`AssembledSystem.pruned`: twice the states
    and about eight times the cost of each eigen-decomposition. Entries that are not
    round-off (an asymmetric liner) are kept.
    """
    cross = cav.orientation[:, None] != cav.orientation[None, :]
    diag = np.sqrt(np.abs(np.diag(D)))
    scale = np.outer(diag, diag)
    if np.all(np.abs(D[cross]) <= EVEN_RTOL * np.max(scale)):
        D = D.copy()
        D[cross] = 0.0
    return D
