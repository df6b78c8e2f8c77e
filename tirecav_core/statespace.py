"""
Modal state-space form of an AssembledSystem, its reduction and exact discretization.

Continuous system (time convention exp(+i omega t), see ``assembly.py``)::

    M x'' + C x' + K x = B u + B_acc u''          (viscous equivalent of the loss factors)
    y = Cx x + D u

Input accelerations are removed exactly by two changes of variables (derived in
``docs/time-domain.md``). With ``G2 = M^-1 B_acc`` and ``z = x - G2 u``::

    M z'' + C z' + K z = (B - K G2) u - C G2 u'

and with ``G3 = M^-1 C G2`` and ``v = z' + G3 u`` the input derivative cancels::

    z' = v - G3 u
    v' = -M^-1 K z - M^-1 C v + M^-1 (B - K G2 + C G3) u
    y  = Cx z + (D + Cx G2) u

so the first-order state ``s = [z; v]`` obeys ``s' = A s + Bs u``, ``y = Cs s + Ds u``
with no input derivative. The physical coordinates are recovered as ``x = z + G2 u``,
``x' = v - G3 u + G2 u'``.

Modal form: ``A = V diag(lambda) V^-1``. A is real, so eigenvalues are real or come in
conjugate pairs; one modal coordinate ``q_k = (V^-1 s)_k`` is kept per real eigenvalue
and per pair (the member with Im lambda > 0), and ``s = Re(V diag(w) q)`` with weight
``w = 2`` for a pair and 1 for a real mode. Every mode is an independent scalar complex
equation ``q_k' = lambda_k q_k + b_k u`` and ``y = Re(c diag(w) q) + D u``.

Discretization is exact per mode for an input interpolated between samples: a cubic
hold (the Lagrange cubic through the last four samples, causal), a first-order hold
(linear between the last two) or a zero-order hold; a discrete system simulates long
records with blocked matrix products (:meth:`DiscreteModal.simulate`) and single samples
with :meth:`DiscreteModal.step`.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field, replace
import math
import threading
from typing import NamedTuple, Optional, Sequence, Tuple

import numpy as np
from numpy.typing import NDArray
from scipy import linalg

from tirecav_core.assembly import AssembledSystem
from tirecav_core.errors import InputError, TirecavError

#: Samples per block of the blocked batch simulation (see :meth:`DiscreteModal.simulate`).
BLOCK = 96
#: Blocks processed per chunk (bounds the memory of the batch simulation).
CHUNK_BLOCKS = 2048
#: An output whose row is a combination of others' to this share of its response bound
#: is computed as that combination (:meth:`DiscreteModal.output_basis`). The seed tire's
#: M_x, exactly F_z times the lever arm in exact arithmetic, meets its combination to
#: 1.5e-12 of that bound (rounding of the small modal entries): 1e-10 leaves a factor of
#: 70 for rounding and is still 1e-4 of the reduction's own SILENT_RTOL.
OUTPUT_RANK_RTOL = 1e-10
#: Discretizations kept per ModalStateSpace (least recently used are dropped).
CACHE_SIZE = 256
#: Default in-band remainder above which a mode beyond the reduction limit stays
#: (:meth:`ModalStateSpace.reduce`). At 1e-5 the reduced tire (both controls on) differs
#: from the complete one by 3e-6 of the channel-group scale over 10-500 Hz, within
#: 0.03 dB / 0.2 degrees down to 40 dB below each channel's peak (1e-3: 5e-4 of the
#: scale, 2.8 dB / 14 degrees there) for 43 more modes (284 instead of 241).
BAND_RTOL = 1e-5
#: Damping coupling of two undamped modes below which :func:`undamped_basis` leaves it out,
#: relative to their frequency gap plus both modes' own damping (|Gamma_jk| against
#: |omega_j - omega_k| + |Gamma_jj| + |Gamma_kk|): the mixing of the two modes is about
#: half that ratio. The modes left coupled fall into clusters decomposed one by one; on
#: the real tire with tubes the couplings above 1e-13 of that scale are physical (the
#: rounding floor lies below), and at 1e-10 the 482 kept modes form 157 clusters, the
#: largest of 115 modes (a tenth of the cost of one eigen-problem of them all).
CLUSTER_RTOL = 1e-10
#: |lambda dt| above which a mode is integrated by the trapezoidal rule (f > fs / 4).
STIFF = np.pi / 2.0
#: |lambda dt| below which the hold integrals use their Taylor series.
_SERIES = 1e-3


def _first_order(system: AssembledSystem) -> Tuple[NDArray, ...]:
    """Return ``A, Bs, Cs, Ds, G2, G3`` of the viscous-equivalent first-order form."""
    visc = system.viscous_equivalent()
    n = visc.n_states
    try:
        sol = linalg.solve(visc.M, np.hstack([visc.K, visc.C, visc.B, visc.B_acc]))
    except linalg.LinAlgError as exc:
        raise TirecavError(f'statespace: the mass matrix M is singular ({exc})') from None
    n_in = visc.B.shape[1]
    MiK = sol[:, :n]
    MiC = sol[:, n:2 * n]
    MiB = sol[:, 2 * n:2 * n + n_in]
    G2 = sol[:, 2 * n + n_in:]
    G3 = MiC @ G2
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-MiK, -MiC]])
    Bs = np.vstack([-G3, MiB - MiK @ G2 + MiC @ G3])
    Cs = np.hstack([visc.Cx, np.zeros((visc.Cx.shape[0], n))])
    Ds = visc.D + visc.Cx @ G2
    return A, Bs, Cs, Ds, G2, G3


def _decompose(A: NDArray) -> Tuple[NDArray, NDArray, NDArray, NDArray]:
    """
    Return ``lam, V_bal, V_bal^-1, scale`` of a real state matrix, balanced.

    ``A = diag(scale) V_bal diag(lam) V_bal^-1 diag(scale)^-1``. Diagonal balancing
    (Parlett-Reinsch, as LAPACK dgebal): structural coordinates and acoustic pressures
    differ by many orders of magnitude, and the eigenvector matrix of the scaled problem
    is far better conditioned (~1e2 instead of ~1e8 for the tire), which keeps
    W = V^-1 and the FRF accurate to ~1e-12.
    """
    _, (scale, _) = linalg.matrix_balance(A, permute=False, separate=True)
    A_bal = A / scale[:, None] * scale[None, :]
    lam, V_bal = linalg.eig(A_bal, overwrite_a=True, check_finite=False)
    if not np.all(np.isfinite(lam)):
        raise TirecavError('statespace: non-finite eigenvalues of the state matrix')
    try:
        W_bal = linalg.inv(V_bal, check_finite=False)
    except linalg.LinAlgError:
        raise TirecavError('statespace: the state matrix is defective (no complete set '
                           'of eigenvectors)') from None
    return lam, V_bal, W_bal, scale


class UndampedBasis(NamedTuple):
    """
    The first-order system of :func:`undamped_basis` in kept undamped modal coordinates.

    ``s' = A s + B u``, ``y = C s + D u`` with ``s = [eta_k; v_k]``; the physical
    first-order state is ``[Vk eta_k + X v_k; Vk v_k] + S_static u`` and
    ``s = [Lk z; Lk v]`` of the physical ``[z; v]`` (``Lk Vk = I``, ``Lk X = 0``).
    """

    A: NDArray
    B: NDArray
    C: NDArray
    D: NDArray
    G2: NDArray
    G3: NDArray
    Vk: NDArray
    X: NDArray
    Lk: NDArray
    S_static: NDArray
    #: Index sets of the kept modes that the damping couples (:data:`CLUSTER_RTOL`).
    clusters: Tuple[NDArray, ...]
    #: Undamped frequencies of every mode [Hz] and which of them are kept.
    freq_hz: NDArray
    kept: NDArray
    #: Map of the kept coordinates eta_k to the physical z when it is not ``Vk``
    #: (:func:`fixed_basis`: residualized modes that the stiffness couples to the kept
    #: ones follow them); None: ``Vk``.
    Vz: Optional[NDArray] = None


def _sandwich(Y: NDArray, X: NDArray, V: NDArray) -> NDArray:
    """Return ``Y @ X @ V`` for a sparse ``X`` (diagonal, or few nonzero rows/columns)."""
    if not np.any(X - np.diag(np.diag(X))):
        return (Y * np.diag(X)[None, :]) @ V
    rows = np.flatnonzero(np.any(X != 0.0, axis=1))
    cols = np.flatnonzero(np.any(X != 0.0, axis=0))
    return Y[:, rows] @ X[np.ix_(rows, cols)] @ V[cols]


def _real_times(R: NDArray, Z: NDArray) -> NDArray:
    """Return ``R @ Z`` for real R and complex Z (two real products, not four)."""
    return R @ Z.real + 1j * (R @ Z.imag)


def _times_real(Z: NDArray, R: NDArray) -> NDArray:
    """Return ``Z @ R`` for complex Z and real R."""
    return Z.real @ R + 1j * (Z.imag @ R)


def _to_physical(basis: UndampedBasis, V: NDArray, W: NDArray,
                 mode_cluster: NDArray) -> Tuple[NDArray, NDArray]:
    """
    Return the modes ``V, W`` of the basis's state as modes of the physical state.

    ``V = [Vz top + X bottom; Vk bottom]`` and ``W = [W_z Lk, W_v Lk]``, cluster by
    cluster: the modes of one cluster (``mode_cluster``, per column of V) have nonzero
    basis coordinates only in that cluster's rows, so each product is taken over them
    alone (the same sums less their zero terms; on the tire with tubes, whose largest
    cluster holds half of the kept modes, about half the work of the whole products).
    """
    nk = basis.Vk.shape[1]
    n = basis.Vk.shape[0]
    m = V.shape[1]
    Vz = basis.Vk if basis.Vz is None else basis.Vz
    V_out = np.empty((2 * n, m), dtype=complex)
    W_out = np.empty((m, 2 * n), dtype=complex)
    order = np.argsort(mode_cluster, kind='stable')
    bounds = np.flatnonzero(np.diff(mode_cluster[order])) + 1
    for J in np.split(order, bounds):
        c = basis.clusters[mode_cluster[J[0]]]
        top, bottom = V[np.ix_(c, J)], V[np.ix_(c + nk, J)]
        V_out[:n, J] = _real_times(Vz[:, c], top) + _real_times(basis.X[:, c], bottom)
        V_out[n:, J] = _real_times(basis.Vk[:, c], bottom)
        Lk = basis.Lk[c]
        W_out[J, :n] = _times_real(W[np.ix_(J, c)], Lk)
        W_out[J, n:] = _times_real(W[np.ix_(J, c + nk)], Lk)
    return V_out, W_out


def undamped_basis(system: AssembledSystem, fmax_hz: float,
                   band_rtol: float = BAND_RTOL) -> UndampedBasis:
    """
    Return the viscous-equivalent first-order system on a basis of undamped modes.

    In the undamped modes of ``K v = omega^2 M v`` (right vectors V, ``V^-1`` their
    left ones; :func:`tirecav_core.assembly._undamped_modes`, shared with
    :meth:`AssembledSystem.viscous_equivalent`), ``x = z + G2 u`` with ``z = V eta``,
    the state of ``continuous(system)`` is exactly::

        eta' = v + Bz u,     v' = -Omega^2 eta - Gamma v + Bv u,     y = Cz eta + Ds u

    with ``Gamma = V^-1 M^-1 C V`` (C: the viscous equivalent, coupled mapping),
    ``Bz = -Gamma g2``, ``Bv = V^-1 M^-1 B - Omega^2 g2 + Gamma^2 g2``,
    ``g2 = V^-1 G2``, ``Cz = Cx V``: the stiffness and mass are diagonal, only the
    (light) damping couples the modes. The modes up to ``fmax_hz``, and those above whose
    in-band remainder ``|Cz| (|Bv| w^2 / (Om^2 |Om^2 - w^2|) + w |Bz| / |Om^2 - w^2|)``
    at ``w = 2 pi fmax_hz`` exceeds ``band_rtol`` times the static gain of the channel
    group (forces or moments), are kept; the others (d) are residualized (their
    derivatives set to zero, singular perturbation: Kokotovic, Khalil and O'Reilly,
    *Singular Perturbation Methods in Control*, 1986, ch. 2): ``v_d = -Bz_d u``,
    ``eta_d = Omega_d^-2 ((Bv_d + Gamma_dd Bz_d) u - Gamma_dk v_k)``. The kept modes
    then feel ``+ Gamma_kd Bz_d u`` and the output gains ``-Cz_d Omega_d^-2 Gamma_dk v_k``
    and the static part of the residualized ones: the static gain is exact, and what is
    lost is the dynamics of the residualized modes (the in-band remainder above) and
    their damping coupling's frequency dependence. Cost: one n x n undamped
    eigen-decomposition instead of the 2n x 2n first-order one.

    Parameters
    ----------
    system : AssembledSystem
        Second-order system; its undamped eigenvalues must be real and positive.
    fmax_hz : float
        Highest undamped frequency always kept [Hz], > 0.
    band_rtol : float
        Relative remainder above which a mode beyond ``fmax_hz`` stays.

    """
    if not (fmax_hz > 0.0):
        raise TirecavError(f'undamped_basis: fmax_hz must be positive, got {fmax_hz!r}')
    proj = ModalProjection.of(system)
    sc, w2, V, Vinv = proj.sc, proj.w2, proj.V, proj.Vinv
    gamma, bm, g2, Cz = proj.gamma, proj.bm, proj.g2, proj.Cz
    n_in = system.B.shape[1]
    Bz = -gamma @ g2
    Bv = bm - w2[:, None] * g2 - gamma @ Bz
    G2 = sc[:, None] * (V @ g2)
    G3 = sc[:, None] * (V @ (gamma @ g2))
    Ds = system.D + Cz @ g2
    # static gain per channel group, the scale of the remainder
    eta0 = (Bv + gamma @ Bz) / w2[:, None]
    H0 = np.abs(Cz @ eta0 + Ds)
    scale = np.zeros_like(H0)
    for g in (np.arange(min(3, H0.shape[0])), np.arange(3, H0.shape[0])):
        if g.size:
            scale[g] = H0[g].max(axis=0)
    wb = 2.0 * np.pi * fmax_hz
    kept = w2 <= wb * wb
    gap = np.maximum(np.abs(w2 - wb * wb), 1e-300)
    rem = np.abs(Cz)[:, :, None] * (
        np.abs(Bv)[None] * (wb * wb / (w2 * gap))[None, :, None]
        + np.abs(Bz)[None] * (wb / gap)[None, :, None])
    share = (rem / np.maximum(scale, 1e-300)[:, None, :]).max(axis=(0, 2))
    kept |= share > band_rtol
    if proj.gamma_loss is not None and system.material_rate is not None:
        # the loss on the material's rate (viscous_equivalent): a modal stiffness
        # gamma_loss V^-1 (Omega R) V beside diag(w2), which fixed_basis takes
        Kt = proj.gamma_loss @ proj.project_rate(system.material_rate)
        Kt[np.diag_indices_from(Kt)] += w2
        return fixed_basis(system, proj, Kt, gamma, kept)
    k = np.flatnonzero(kept)
    d = np.flatnonzero(~kept)
    nk = k.size
    g_kk = gamma[np.ix_(k, k)]
    g_kd = gamma[np.ix_(k, d)]
    g_dk = gamma[np.ix_(d, k)]
    g_dd = gamma[np.ix_(d, d)]
    A = np.zeros((2 * nk, 2 * nk))
    A[:nk, nk:] = np.eye(nk)
    A[nk:, :nk] = -np.diag(w2[k])
    A[nk:, nk:] = -g_kk
    B = np.vstack([Bz[k], Bv[k] + g_kd @ Bz[d]])
    inv_w2d = 1.0 / w2[d]
    eta_d = inv_w2d[:, None] * (Bv[d] + g_dd @ Bz[d])           # per unit input
    out_v = -(Cz[:, d] * inv_w2d[None, :]) @ g_dk                # velocity output
    C = np.hstack([Cz[:, k], out_v])
    D = Ds + Cz[:, d] @ eta_d
    Vd = V[:, d]
    X = -sc[:, None] * ((Vd * inv_w2d[None, :]) @ g_dk)
    S_static = np.vstack([sc[:, None] * (Vd @ eta_d), -sc[:, None] * (Vd @ Bz[d])])
    # modes the damping couples, directly or through others: one small eigen-problem each
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components
    w_k = np.sqrt(w2[k])
    d_k = np.abs(np.diag(g_kk))
    link = np.abs(g_kk) > CLUSTER_RTOL * (np.abs(w_k[:, None] - w_k[None, :])
                                          + d_k[:, None] + d_k[None, :])
    _, label = connected_components(csr_matrix(link), directed=False)
    clusters = tuple(np.flatnonzero(label == c) for c in range(label.max() + 1))
    return UndampedBasis(A=A, B=B, C=C, D=D, G2=G2, G3=G3, Vk=sc[:, None] * V[:, k],
                         X=X, Lk=Vinv[k] / sc[None, :],
                         S_static=S_static.reshape(-1, n_in), clusters=clusters,
                         freq_hz=np.sqrt(w2) / (2.0 * np.pi), kept=kept)


class ModalProjection(NamedTuple):
    """
    A second-order system's matrices in a fixed basis of undamped modes.

    With the diagonal scaling ``sc`` (``M`` to unit diagonal), ``(w2, V, V^-1)`` of the
    scaled pencil and ``Y = V^-1 Ms^-1``: ``gamma = Y C V`` (plus the loss factors'
    viscous equivalent at the material's frequencies, the basis frequencies of a
    standing tire: ``gamma_loss``, None without loss),
    ``bm = Y B``, ``g2 = Y B_acc``, ``Cz = Cx V``.
    """

    sc: NDArray
    w2: NDArray
    V: NDArray
    Vinv: NDArray
    Y: NDArray
    gamma: NDArray
    bm: NDArray
    g2: NDArray
    Cz: NDArray
    gamma_loss: Optional[NDArray] = None

    @classmethod
    def of(cls, system: AssembledSystem) -> 'ModalProjection':
        """Return the projection of ``system`` on its own undamped modes."""
        from tirecav_core.assembly import _undamped_modes, material_w2
        sc = _mass_scaling(system)
        S = sc[:, None] * sc[None, :]
        w2, V, Vinv, Y = _undamped_modes(system.M * S, system.K * S)
        if np.iscomplexobj(w2):
            raise TirecavError('undamped_basis: the undamped system has complex eigenvalues')
        # Y = V^-1 Ms^-1 serves the loss, the damping and the inputs
        gamma = _sandwich(Y, system.C * S, V)
        gamma_loss = None
        if np.any(system.K_loss):
            # the coupled mapping of AssembledSystem.viscous_equivalent, in modal form:
            # E = V^-1 M^-1 K_loss V becomes E_jk / sqrt(omega_j omega_k) at the
            # material's frequencies (assembly.material_w2)
            w = np.sqrt(material_w2(w2, V, Vinv, system.material_rate, sc))
            gamma_loss = _sandwich(Y, system.K_loss * S, V) / np.sqrt(np.outer(w, w))
            gamma = gamma + gamma_loss
        return cls(sc=sc, w2=w2, V=V, Vinv=Vinv, Y=Y, gamma=gamma,
                   bm=Y @ (sc[:, None] * system.B), g2=Y @ (sc[:, None] * system.B_acc),
                   Cz=(system.Cx * sc[None, :]) @ V, gamma_loss=gamma_loss)

    def project(self, X: NDArray) -> NDArray:
        """Return ``Y (sc X sc) V`` of a physical matrix X (a stiffness or damping term)."""
        return _sandwich(self.Y, X * (self.sc[:, None] * self.sc[None, :]), self.V)

    def project_rate(self, R: NDArray) -> NDArray:
        """Return ``V^-1 (sc^-1 R sc) V`` of a map of coordinates to coordinates (a rate)."""
        return _sandwich(self.Vinv, R * (self.sc[None, :] / self.sc[:, None]), self.V)


def _mass_scaling(system: AssembledSystem) -> NDArray:
    """Return the diagonal scaling that brings M to unit diagonal."""
    m = np.abs(np.diag(system.M))
    return np.where(m > 0, 1.0 / np.sqrt(np.where(m > 0, m, 1.0)), 1.0)


def fixed_basis(system: AssembledSystem, proj: ModalProjection, Kt: NDArray,
                gamma: NDArray, kept: NDArray) -> UndampedBasis:
    """
    Return the first-order system of :func:`undamped_basis` in a basis it does not own.

    The basis ``proj`` is the undamped modes of another system with the same mass
    matrix, inputs and outputs (the standing tire, for the tire at a speed), so that the
    modal stiffness ``Kt = Y K V`` is not diagonal; ``gamma = Y C V`` (with the loss
    factors' equivalent) as in :class:`ModalProjection`. The derivation of
    :func:`undamped_basis` with ``Omega^2`` replaced by ``Kt``: ``Bv = bm - Kt g2 - gamma
    Bz``; the residualized modes d (those not in ``kept``) satisfy ``Kt_dd eta_d = -Kt_dk
    eta_k - gamma_dk v_k + (Bv_d + gamma_dd Bz_d) u`` and ``v_d = -Bz_d u`` (their
    derivatives set to zero: the static gain stays exact), which the kept modes' equations
    and the outputs take in. Cost: one solve with ``Kt_dd`` and the products, no
    eigen-decomposition.
    """
    sc, V, Vinv = proj.sc, proj.V, proj.Vinv
    n_in = system.B.shape[1]
    g2 = proj.g2
    Bz = -gamma @ g2
    Bv = proj.bm - Kt @ g2 - gamma @ Bz
    Cz = proj.Cz
    G2 = sc[:, None] * (V @ g2)
    G3 = sc[:, None] * (V @ (gamma @ g2))
    Ds = system.D + Cz @ g2
    k = np.flatnonzero(kept)
    d = np.flatnonzero(~kept)
    nk = k.size
    if d.size:
        rhs = np.hstack([-Kt[np.ix_(d, k)], -gamma[np.ix_(d, k)],
                         Bv[d] + gamma[np.ix_(d, d)] @ Bz[d]])
        sol = linalg.solve(Kt[np.ix_(d, d)], rhs, check_finite=False)
        P, Q, R = sol[:, :nk], sol[:, nk:2 * nk], sol[:, 2 * nk:]
        K_kd, g_kd = Kt[np.ix_(k, d)], gamma[np.ix_(k, d)]
        Kk = Kt[np.ix_(k, k)] + K_kd @ P
        Gk = gamma[np.ix_(k, k)] + K_kd @ Q
        Bk = Bv[k] + g_kd @ Bz[d] - K_kd @ R
        Vd = sc[:, None] * V[:, d]
        C = np.hstack([Cz[:, k] + Cz[:, d] @ P, Cz[:, d] @ Q])
        D = Ds + Cz[:, d] @ R
        Vz = sc[:, None] * V[:, k] + Vd @ P
        X = Vd @ Q
        S_static = np.vstack([Vd @ R, -Vd @ Bz[d]])
    else:
        Kk, Gk, Bk = Kt, gamma, Bv
        C, D = np.hstack([Cz, np.zeros_like(Cz)]), Ds
        Vz = sc[:, None] * V
        X = np.zeros_like(Vz)
        S_static = np.zeros((2 * V.shape[0], n_in))
    A = np.zeros((2 * nk, 2 * nk))
    A[:nk, nk:] = np.eye(nk)
    A[nk:, :nk] = -Kk
    A[nk:, nk:] = -Gk
    B = np.vstack([Bz[k], Bk])
    # coupled by damping or by stiffness (CLUSTER_RTOL of the gap in omega or omega^2)
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components
    w2k = np.abs(np.diag(Kk))
    w_k = np.sqrt(w2k)
    d_k = np.abs(np.diag(Gk))
    link = ((np.abs(Gk) > CLUSTER_RTOL * (np.abs(w_k[:, None] - w_k[None, :])
                                          + d_k[:, None] + d_k[None, :]))
            | (np.abs(Kk) > CLUSTER_RTOL * (np.abs(w2k[:, None] - w2k[None, :])
                                            + (w_k * d_k)[:, None] + (w_k * d_k)[None, :])))
    _, label = connected_components(csr_matrix(link), directed=False)
    clusters = tuple(np.flatnonzero(label == c) for c in range(label.max() + 1))
    return UndampedBasis(A=A, B=B, C=C, D=D, G2=G2, G3=G3, Vk=sc[:, None] * V[:, k],
                         X=X, Lk=Vinv[k] / sc[None, :],
                         S_static=S_static.reshape(-1, n_in), clusters=clusters,
                         freq_hz=np.sqrt(proj.w2) / (2.0 * np.pi), kept=kept, Vz=Vz)


def continuous(system: AssembledSystem) -> Tuple[NDArray, NDArray, NDArray, NDArray]:
    """
    Real first-order state-space ``(A, B, C, D)`` of the viscous-equivalent system.

    The state is ``s = [z; v]`` with ``z = x - M^-1 B_acc u`` and
    ``v = z' + M^-1 C M^-1 B_acc u`` (module docstring): no input derivative appears.

    Parameters
    ----------
    system : AssembledSystem
        Second-order system; its loss factors are replaced by modal viscous damping
        (:meth:`AssembledSystem.viscous_equivalent`).

    Returns
    -------
    A : ndarray, shape (2n, 2n)
        State matrix [1/s].
    B : ndarray, shape (2n, n_in)
        Input matrix.
    C : ndarray, shape (n_out, 2n)
        Output matrix.
    D : ndarray, shape (n_out, n_in)
        Feed-through, ``D + Cx M^-1 B_acc``.

    """
    A, Bs, Cs, Ds, _, _ = _first_order(system)
    return A, Bs, Cs, Ds


def _hold_integrals(lam: NDArray, dt: float) -> Tuple[NDArray, NDArray, NDArray]:
    """
    Return ``phi = exp(lam dt)``, ``g0 = int_0^dt exp(lam s) ds`` and ``g1``.

    ``g1 = int_0^dt exp(lam (dt - s)) s / dt ds`` weights the end-of-interval sample of a
    linearly interpolated input (Franklin, Powell and Workman, *Digital Control of
    Dynamic Systems*, 3rd ed., 1998, sec. 6.3.2): ``g0 = dt phi_1(x)``,
    ``g1 = dt phi_2(x)`` with ``x = lam dt``, ``phi_1 = (e^x - 1) / x``,
    ``phi_2 = (e^x - 1 - x) / x^2``; Taylor series for small ``|x|``.
    """
    x = lam * dt
    phi = np.exp(x)
    small = np.abs(x) < _SERIES
    xs = np.where(small, 1.0, x)
    em1 = np.expm1(xs)
    phi1 = np.where(small, 1.0 + x / 2.0 + x * x / 6.0 + x ** 3 / 24.0, em1 / xs)
    phi2 = np.where(small, 0.5 + x / 6.0 + x * x / 24.0 + x ** 3 / 120.0,
                    (em1 - xs) / (xs * xs))
    return phi, dt * phi1, dt * phi2


#: Input samples one interval of each hold weighs (oldest first, the last is the new one).
HOLD_SAMPLES = {'zoh': 2, 'foh': 2, 'cubic': 4}
#: Largest Lebesgue constant of the cubic hold's stencil on its interval (the held input
#: stays within this factor of the largest sample): 1.63 for regular stamps, 1.94 with
#: intervals 1.4, 0.6 and 1 dt; an interval much longer than the two before it (3.05 at
#: twice their length, a lost sample) or two stamps very close together (386 at 1e-3 dt)
#: exceed it, and that interval takes the first-order hold instead.
CUBIC_LEBESGUE_MAX = 2.5
#: Terms of the phi_k power series (|lam dt| <= pi / 2: the last term is below 1e-20).
_PHI_TERMS = 26
#: ``_PHI_COEF[m, k - 1] = 1 / (m + k)!``: phi_k(x) = sum_m x^m _PHI_COEF[m, k - 1].
_PHI_COEF = np.array([[1.0 / math.factorial(m + k) for k in range(1, 5)]
                      for m in range(_PHI_TERMS)])


def _phi_functions(x: NDArray, k_max: int) -> NDArray:
    """
    Return ``phi_k(x) = sum_m x^m / (m + k)!`` for k = 1 .. k_max, shape (k_max, size).

    One matrix product of the powers of x with the coefficients (no cancellation: the
    series converges absolutely, |x| <= pi / 2 here).
    """
    x = np.asarray(x, dtype=complex).reshape(-1)
    powers = np.empty((x.size, _PHI_TERMS), dtype=complex)
    powers[:, 0] = 1.0
    powers[:, 1:] = x[:, None]
    np.cumprod(powers, axis=1, out=powers)
    if k_max > _PHI_COEF.shape[1]:
        raise TirecavError(f'_phi_functions: k_max {k_max} > {_PHI_COEF.shape[1]}')
    return (powers @ _PHI_COEF[:, :k_max]).T


def lagrange_nodes(dt: float, previous: Sequence[float] = ()) -> NDArray:
    """
    Return the hold's sample instants relative to the interval start, in units of ``dt``.

    ``previous`` are the earlier intervals [s], oldest first (for the cubic hold: the
    two before the current one); the nodes are ``t_{n-3}, t_{n-2}, t_{n-1}, t_n`` for
    ``previous = (t_{n-2} - t_{n-3}, t_{n-1} - t_{n-2})`` and ``dt = t_n - t_{n-1}``.
    """
    back = np.cumsum(np.asarray(previous, dtype=float)[::-1])[::-1] if len(previous) else []
    return np.concatenate([-np.asarray(back) / dt, [0.0, 1.0]])


def lebesgue_constant(nodes: NDArray) -> float:
    """Return ``max over sigma in [0, 1] of sum_p |l_p(sigma)|`` for the hold's nodes."""
    nodes = np.asarray(nodes, dtype=float)
    coef = np.linalg.inv(np.vander(nodes, nodes.size, increasing=True))
    sigma = np.linspace(0.0, 1.0, 65)
    return float(np.abs(np.vander(sigma, nodes.size, increasing=True) @ coef).sum(axis=1).max())


def lagrange_weights(lam: NDArray, dt: float, nodes: NDArray) -> Tuple[NDArray, NDArray]:
    """
    Weights of a Lagrange hold: ``int_0^dt exp(lam (dt - s)) l_p(s / dt) ds``, and slopes.

    ``l_p`` is the Lagrange basis polynomial of ``nodes`` (units of dt, the interval is
    [0, 1]); with ``int_0^dt exp(lam (dt - s)) (s / dt)^j ds = dt j! phi_(j+1)(lam dt)``
    the weight of sample p is ``dt sum_j a_jp j! phi_(j+1)(lam dt)`` for
    ``l_p(sigma) = sum_j a_jp sigma^j``. Power series of phi_k: valid for
    ``|lam dt| <= pi / 2`` (:data:`STIFF`; stiffer modes take the trapezoidal rule).

    Returns
    -------
    weights : ndarray, complex, shape (P, m)
        Per sample p (oldest first) and mode.
    slope : ndarray, shape (P,)
        ``d/dt`` of the interpolant at the new sample per unit of sample p [1/s].

    """
    nodes = np.asarray(nodes, dtype=float)
    P = nodes.size
    coef = np.linalg.inv(np.vander(nodes, P, increasing=True))      # a[j, p]
    phis = _phi_functions(lam * dt, P)
    integrals = dt * np.array([math.factorial(j) for j in range(P)])[:, None] * phis
    weights = coef.T @ integrals
    slope = np.array([sum(j * coef[j, p] for j in range(1, P)) for p in range(P)]) / dt
    return weights, slope


@dataclass(frozen=True)
class ModalStateSpace:
    """
    Continuous state-space in diagonal complex modal form.

    ``q_k' = lam_k q_k + b_k u``, ``y = Re(c diag(weight) q) + D u``; the first-order
    state is ``s = Re(V diag(weight) q) + S_static u`` and ``q = W s``.

    Attributes
    ----------
    lam : ndarray, complex, shape (m,)
        One eigenvalue per real mode or conjugate pair (Im >= 0) [1/s], sorted by
        damped frequency.
    weight : ndarray, shape (m,)
        2 for a conjugate pair, 1 for a real mode.
    b : ndarray, complex, shape (m, n_in)
        Modal input matrix ``(V^-1 Bs)``.
    c : ndarray, complex, shape (n_out, m)
        Modal output matrix ``Cs V``.
    D : ndarray, shape (n_out, n_in)
        Feed-through, including the static correction of dropped modes.
    V : ndarray, complex, shape (2n, m)
        Right eigenvectors (columns) of the kept modes.
    W : ndarray, complex, shape (m, 2n)
        Matching rows of ``V^-1``.
    S_static : ndarray, shape (2n, n_in)
        Quasi-static first-order state of the dropped modes per unit input.
    G2, G3 : ndarray, shape (n, n_in)
        ``M^-1 B_acc`` and ``M^-1 C M^-1 B_acc`` (physical coordinates, module docstring).
    state_labels : tuple of str
        Labels of the n physical coordinates x.
    input_names, output_names : tuple of str
        Channels of u and y.
    fmax_hz : float
        Reduction limit [Hz] (``inf``: complete).

    """

    lam: NDArray
    weight: NDArray
    b: NDArray
    c: NDArray
    D: NDArray
    V: NDArray
    W: NDArray
    S_static: NDArray
    G2: NDArray
    G3: NDArray
    state_labels: Tuple[str, ...]
    input_names: Tuple[str, ...]
    output_names: Tuple[str, ...]
    fmax_hz: float = np.inf
    _cache: 'OrderedDict' = field(default_factory=OrderedDict, repr=False, compare=False)
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False, compare=False)

    @classmethod
    def from_system(cls, system: AssembledSystem, basis_fmax_hz: Optional[float] = None,
                    band_rtol: float = BAND_RTOL) -> 'ModalStateSpace':
        """
        Build the modal form of ``continuous(system)``.

        Parameters
        ----------
        system : AssembledSystem
            Second-order system (loss factors become viscous damping).
        basis_fmax_hz : float, optional
            None (default): the exact decomposition of the complete first-order matrix.
            A frequency [Hz]: the damped modes in the basis of the undamped modes up to
            it (plus the undamped modes above it whose in-band remainder exceeds
            ``band_rtol``), the other undamped modes residualized
            (:func:`undamped_basis`); an approximation whose error
            ``docs/time-domain.md`` states, for systems too large to decompose whole.
        band_rtol : float
            With ``basis_fmax_hz``: relative remainder at ``basis_fmax_hz`` above which
            an undamped mode beyond it stays in the basis.

        """
        if basis_fmax_hz is not None:
            basis = undamped_basis(system, basis_fmax_hz, band_rtol)
            return cls._from_first_order(system, basis.A, basis.B, basis.C, basis.D,
                                         basis.G2, basis.G3, basis)
        A, Bs, Cs, Ds, G2, G3 = _first_order(system)
        return cls._from_first_order(system, A, Bs, Cs, Ds, G2, G3)

    @classmethod
    def _from_first_order(cls, system: AssembledSystem, A: NDArray, Bs: NDArray,
                          Cs: NDArray, Ds: NDArray, G2: NDArray, G3: NDArray,
                          basis: Optional[UndampedBasis] = None) -> 'ModalStateSpace':
        """
        Decompose ``s' = A s + Bs u``, ``y = Cs s + Ds u`` into the modal form.

        ``basis`` maps the state of A to the physical first-order state and back, and
        holds the quasi-static state of what A leaves out (None: A is in the physical
        state itself).
        """
        if basis is None:
            lam_all, V_bal, W_bal, scale = _decompose(A)
        else:
            # block diagonal up to CLUSTER_RTOL: one eigen-problem per cluster of modes
            nk = basis.Vk.shape[1]
            lam_all = np.empty(2 * nk, dtype=complex)
            V_bal = np.zeros((2 * nk, 2 * nk), dtype=complex)
            W_bal = np.zeros((2 * nk, 2 * nk), dtype=complex)
            scale = np.ones(2 * nk)
            cluster_of = np.empty(2 * nk, dtype=np.int64)      # the cluster of a state slot
            for label, c in enumerate(basis.clusters):
                ii = np.concatenate([c, c + nk])
                cluster_of[ii] = label
                lam_c, V_c, W_c, s_c = _decompose(A[np.ix_(ii, ii)])
                lam_all[ii] = lam_c
                V_bal[np.ix_(ii, ii)] = V_c * s_c[:, None]
                W_bal[np.ix_(ii, ii)] = W_c / s_c[None, :]
        keep = lam_all.imag >= 0.0
        n_pair = int(np.sum(lam_all.imag > 0.0))
        if n_pair != int(np.sum(lam_all.imag < 0.0)):
            raise TirecavError('statespace: eigenvalues of the real state matrix are not in '
                               'conjugate pairs')
        idx = np.flatnonzero(keep)
        lam = lam_all[idx]
        order = np.lexsort((lam.real, np.abs(lam.imag), np.abs(lam)))
        idx = idx[order]
        lam = lam_all[idx]
        V = V_bal[:, idx] * scale[:, None]
        W = W_bal[idx] / scale[None, :]
        real = lam.imag == 0.0
        weight = np.where(real, 1.0, 2.0)
        b = W @ Bs
        c = Cs @ V
        if basis is not None:
            V, W = _to_physical(basis, V, W, cluster_of[idx])
        # A real eigenvalue has a real eigenvector; drop the rounding residue of inv().
        lam = np.where(real, lam.real, lam)
        V[:, real] = V[:, real].real
        W[real] = W[real].real
        b[real] = b[real].real
        c[:, real] = c[:, real].real
        S_static = (basis.S_static if basis is not None
                    else np.zeros((V.shape[0], Bs.shape[1])))
        return cls(lam=lam, weight=weight, b=b, c=c, D=Ds, V=V, W=W,
                   S_static=S_static, G2=G2, G3=G3,
                   state_labels=tuple(system.state_labels),
                   input_names=tuple(system.input_names),
                   output_names=tuple(system.output_names))

    @property
    def n_modes(self) -> int:
        """Return the number of modal coordinates (pairs count once)."""
        return self.lam.size

    @property
    def n_states(self) -> int:
        """Return the number of real first-order states the modes represent."""
        return int(np.sum(self.weight))

    @property
    def freq_hz(self) -> NDArray:
        """Return the damped frequencies ``Im(lam) / 2 pi`` [Hz]."""
        return self.lam.imag / (2.0 * np.pi)

    def frf(self, freq_hz: NDArray) -> NDArray:
        """
        Frequency response ``y / u`` of the continuous system.

        Parameters
        ----------
        freq_hz : array_like, shape (n_f,)
            Frequencies [Hz].

        Returns
        -------
        ndarray, complex, shape (n_f, n_out, n_in)
            ``sum_k w_k / 2 [c_k b_k / (i omega - lam_k) + conj] + D``.

        """
        s = 2j * np.pi * np.atleast_1d(np.asarray(freq_hz, dtype=float))
        cw = self.c * (0.5 * self.weight)
        r = 1.0 / (s[:, None] - self.lam[None, :])
        rc = 1.0 / (s[:, None] - np.conj(self.lam)[None, :])
        # batched matrix products (BLAS) rather than a three-operand einsum
        out = np.matmul(cw[None] * r[:, None, :], self.b[None])
        out += np.matmul(np.conj(cw)[None] * rc[:, None, :], np.conj(self.b)[None])
        return out + self.D[None]

    def dc_gain(self) -> NDArray:
        """Return the static gain ``y / u`` at omega = 0, shape (n_out, n_in)."""
        return self.D + self._static_modal(np.ones(self.n_modes, dtype=bool))[0]

    def _static_modal(self, mask: NDArray) -> Tuple[NDArray, NDArray]:
        """Return the static output and first-order state of the modes in ``mask``."""
        lam = self.lam[mask]
        if np.any(np.abs(lam) == 0.0):
            raise TirecavError('statespace: a mode with lambda = 0 has no static response')
        q = -self.b[mask] / lam[:, None]
        w = self.weight[mask][:, None]
        y = np.real(self.c[:, mask] @ (w * q))
        s = np.real(self.V[:, mask] @ (w * q))
        return y, s

    def reduce(self, fmax_hz: float, rtol: float = 0.0,
               band_rtol: float = BAND_RTOL) -> 'ModalStateSpace':
        """
        Keep the modes up to ``fmax_hz``; move the static part of the others into D.

        A conjugate pair is kept when its damped frequency ``|Im lam| / 2 pi`` is at most
        ``fmax_hz``; a real (overdamped) mode when its corner frequency ``|lam| / 2 pi``
        is. Each dropped mode contributes ``Re(w c_k (-b_k / lam_k))`` to D (static
        correction), so the static gain is unchanged. A mode above ``fmax_hz`` is kept
        anyway when the part of its response that the static correction misses,
        ``w |c_k b_k| omega / (|lam_k| |i omega - lam_k|)`` at ``omega = 2 pi fmax_hz``,
        exceeds ``band_rtol`` times the channel's response scale (below): the stiff
        pseudo-modes that carry the mass-like residual of input accelerations have no
        static part at all and must stay.

        With ``rtol > 0``, an output entry ``c_ok`` of a kept mode whose largest
        possible contribution ``w |c_ok| |b_ka| / |Re lam_k|`` (its modal peak) is at
        most ``rtol`` times the largest response of the same input in the same output
        group (forces or moments) is set to zero and its static part moves into D. A
        mode left with no output keeps its state (it matters when controls switch and
        the mode becomes visible); the batch simulation skips the output of such modes
        and of outputs left with no mode.

        Parameters
        ----------
        fmax_hz : float
            Highest kept frequency [Hz], > 0 (``inf`` keeps every mode).
        rtol : float
            Relative threshold of negligible modes (0: none).
        band_rtol : float
            Relative in-band remainder above which a mode beyond ``fmax_hz`` is kept.

        """
        if not (fmax_hz > 0.0):
            raise TirecavError(f'reduce: fmax_hz must be positive, got {fmax_hz!r}')
        if not (rtol >= 0.0 and np.isfinite(rtol)):
            raise TirecavError(f'reduce: rtol must be finite and >= 0, got {rtol!r}')
        wmax = 2.0 * np.pi * fmax_hz
        real = self.lam.imag == 0.0
        keep = np.where(real, np.abs(self.lam) <= wmax, np.abs(self.lam.imag) <= wmax)
        if band_rtol is not None and np.any(~keep):
            scale = self._channel_scale(keep)
            rem = (self.weight[None, :, None] * np.abs(self.c)[:, :, None]
                   * np.abs(self.b)[None, :, :]) * wmax / (
                np.abs(self.lam) * np.abs(1j * wmax - self.lam))[None, :, None]
            share = (rem / np.maximum(scale, 1e-300)[:, None, :]).max(axis=(0, 2))
            keep |= share > band_rtol
        silent = np.zeros_like(keep)
        if rtol > 0.0:
            negligible = self._peak_share(keep) <= rtol            # (n_out, m)
            negligible[:, ~keep] = False
            silent = keep & np.all(negligible, axis=0)
        else:
            negligible = np.zeros(self.c.shape, dtype=bool)
        D = self.D
        S_static = self.S_static
        if np.any(~keep):
            y_drop, s_drop = self._static_modal(~keep)
            D = D + y_drop
            S_static = S_static + s_drop
        c = self.c.copy()
        if np.any(negligible):
            # static part of the removed output entries into D (DC gain unchanged)
            q_static = -self.b / self.lam[:, None]
            removed = np.where(negligible, c, 0.0) * self.weight[None, :]
            D = D + np.real(removed @ q_static)
            c[negligible] = 0.0
        # observable modes first (the batch simulation skips the output of the others)
        idx = np.concatenate([np.flatnonzero(keep & ~silent), np.flatnonzero(silent)])
        return replace(self, lam=self.lam[idx], weight=self.weight[idx], b=self.b[idx],
                       c=c[:, idx], D=D, V=self.V[:, idx], W=self.W[idx],
                       S_static=S_static, fmax_hz=min(fmax_hz, self.fmax_hz),
                       _cache=OrderedDict(), _lock=threading.Lock())

    def _channel_scale(self, mask: NDArray) -> NDArray:
        """
        Response scale of each channel, shape (n_out, n_in).

        The scale of input a in output group g (forces, the first three outputs, or
        moments) is the largest ``|H_oa|`` over o in g at omega = 0 and at the damped
        frequencies of the modes in ``mask``.
        """
        f = np.concatenate([[0.0], np.abs(self.freq_hz[mask])])
        H = np.abs(self.frf(f)).max(axis=0)
        groups = [np.arange(min(3, H.shape[0])), np.arange(3, H.shape[0])]
        scale = np.zeros_like(H)
        for g in groups:
            if g.size:
                scale[g] = H[g].max(axis=0)
        return scale

    def _peak_share(self, mask: NDArray) -> NDArray:
        """
        Largest modal peak of each output entry relative to its channel's scale.

        Returns shape (n_out, m), the largest over inputs. The peak bound is
        ``w |c_ok| |b_ka| / |Re lam_k|``; the scale is :meth:`_channel_scale` of the
        modes in ``mask``.
        """
        scale = self._channel_scale(mask)
        peak = (self.weight[None, :, None] * np.abs(self.c)[:, :, None]
                * np.abs(self.b)[None, :, :]) / np.maximum(np.abs(self.lam.real),
                                                           1e-300)[None, :, None]
        share = peak / np.maximum(scale, 1e-300)[:, None, :]
        return share.max(axis=2)

    def equilibrium(self, u: NDArray) -> NDArray:
        """
        Return the modal state at rest under the constant input ``u``.

        ``q_k = -b_k u / lam_k``; the output is then ``dc_gain() @ u``.
        """
        u = np.asarray(u, dtype=float).reshape(-1)
        if np.any(self.lam == 0.0):
            raise TirecavError('statespace: a mode with lambda = 0 has no static equilibrium')
        return -(self.b @ u) / self.lam

    def output(self, q: NDArray, u: NDArray) -> NDArray:
        """Return the output ``Re(c diag(w) q) + D u`` of a modal state and input."""
        return (self.c @ (self.weight * q)).real + self.D @ np.asarray(u, dtype=float)

    def to_physical(self, q: NDArray, u: NDArray, du: Optional[NDArray] = None
                    ) -> Tuple[NDArray, NDArray]:
        """
        Return the physical coordinates ``(x, x')`` of a modal state.

        Parameters
        ----------
        q : ndarray, complex, shape (m,)
            Modal state.
        u, du : ndarray, shape (n_in,)
            Input and its time derivative [unit/s] (default zero) at the same instant.

        """
        n = len(self.state_labels)
        u = np.asarray(u, dtype=float).reshape(-1)
        du = np.zeros_like(u) if du is None else np.asarray(du, dtype=float).reshape(-1)
        s = np.real(self.V @ (self.weight * q)) + self.S_static @ u
        x = s[:n] + self.G2 @ u
        xd = s[n:] - self.G3 @ u + self.G2 @ du
        return x, xd

    def from_physical(self, x: NDArray, xd: NDArray, u: NDArray,
                      du: Optional[NDArray] = None) -> NDArray:
        """Return the modal state of the physical coordinates ``(x, x')`` (inverse map)."""
        u = np.asarray(u, dtype=float).reshape(-1)
        du = np.zeros_like(u) if du is None else np.asarray(du, dtype=float).reshape(-1)
        s = np.concatenate([x - self.G2 @ u, xd + self.G3 @ u - self.G2 @ du])
        q = self.W @ s
        return np.where(self.lam.imag == 0.0, q.real, q)

    def discretize(self, dt: float, method: str = 'foh',
                   previous: Sequence[float] = ()) -> 'DiscreteModal':
        """
        Exact discretization of every mode for the sample interval ``dt``.

        ``cubic`` interpolates the input on each interval with the Lagrange cubic through
        the last four samples (causal: the new sample and the three before it); ``foh``
        linearly between the last two (exact for piecewise-linear inputs, no
        half-sample delay); ``zoh`` holds it constant. The state at the samples is the
        exact response to the interpolated input. Against a sampled sine the hold's
        error is that of the interpolation: ``1 - sinc^2(f / fs)``, about
        ``(omega dt)^2 / 12``, for the first-order hold (a droop of the dynamic part,
        0.8 % at 500 Hz and 10 kHz), about ``0.026 (omega dt)^4`` for the cubic one. The
        result is cached by ``(dt, method, previous)``, so intervals that repeat cost one
        dictionary look-up.

        Modes with ``|lam| dt > pi / 2`` (natural frequency above a quarter of the
        sampling rate, far above the band of a road signal) are integrated with the
        trapezoidal rule under ``foh`` and ``cubic`` instead: such a mode is quasi-static
        in the band, and when it carries an input-acceleration path (the stiff
        pseudo-modes of the mass-like residual) the exact response to a piecewise-linear
        input is dominated by the impulses of its second derivative at the samples, an
        image error of about ``(f_mode / fs)^2`` of the mode's contribution. The
        trapezoidal rule maps the imaginary axis onto the unit circle: no phase error
        and a magnitude error of ``(omega dt)^2 / 12`` for in-band frequencies
        (Franklin, Powell and Workman, sec. 6.3.1).

        Parameters
        ----------
        dt : float
            Sample interval [s], > 0 and finite.
        method : str
            ``cubic``, ``foh`` or ``zoh``.
        previous : sequence of float
            ``cubic`` only: the two intervals before this one [s], oldest first (default:
            both equal to ``dt``). When they make the stencil's Lebesgue constant exceed
            :data:`CUBIC_LEBESGUE_MAX` (very uneven stamps) the interval takes the
            first-order hold, in the same four-sample layout.

        """
        if method not in HOLD_SAMPLES:
            names = ', '.join(HOLD_SAMPLES)
            raise TirecavError(f'discretize: method must be one of {names}, got {method!r}')
        dt = float(dt)
        if not (np.isfinite(dt) and dt > 0.0):
            raise InputError(f'discretize: dt must be a positive finite time [s], got {dt!r}')
        previous = tuple(float(d) for d in previous)
        n_prev = HOLD_SAMPLES[method] - 2
        if previous and (len(previous) != n_prev
                         or not all(np.isfinite(d) and d > 0.0 for d in previous)):
            raise InputError(f'discretize: previous must be {n_prev} positive intervals [s] '
                             f'for the {method} hold, got {previous!r}')
        if previous and all(d == dt for d in previous):
            previous = ()
        key = (dt, method, previous)
        with self._lock:
            hit = self._cache.get(key)
            if hit is not None:
                self._cache.move_to_end(key)
                return hit
        stiff = np.abs(self.lam) * dt > STIFF
        if method == 'zoh':
            phi, g0, _ = _hold_integrals(self.lam, dt)
            weights = np.array([g0, np.zeros_like(g0)])
            slope = np.zeros(2)
        elif method == 'foh':
            phi, g0, g1 = _hold_integrals(self.lam, dt)
            weights = np.array([g0 - g1, g1])
            slope = np.array([-1.0, 1.0]) / dt
        else:
            nodes = lagrange_nodes(dt, previous or (dt,) * n_prev)
            if previous and lebesgue_constant(nodes) > CUBIC_LEBESGUE_MAX:
                # stamps too uneven for a cubic through them: linear on this interval
                phi, g0, g1 = _hold_integrals(self.lam, dt)
                weights = np.zeros((HOLD_SAMPLES[method], self.lam.size), dtype=complex)
                weights[-2], weights[-1] = g0 - g1, g1
                slope = np.zeros(HOLD_SAMPLES[method])
                slope[-2:] = np.array([-1.0, 1.0]) / dt
            else:
                phi = np.exp(self.lam * dt)
                weights, slope = lagrange_weights(np.where(stiff, 0.0, self.lam), dt, nodes)
        weights = np.asarray(weights, dtype=complex)
        if method != 'zoh' and np.any(stiff):
            # trapezoidal rule (Tustin) for modes above fs / 4: see the docstring
            lt = self.lam[stiff] * dt / 2.0
            phi[stiff] = (1.0 + lt) / (1.0 - lt)
            w = (dt / 2.0) / (1.0 - lt)
            weights[:, stiff] = 0.0
            weights[-2, stiff] = w
            weights[-1, stiff] = w
        beta = weights[:, :, None] * self.b[None, :, :]
        real = self.lam.imag == 0.0
        beta[:, real] = beta[:, real].real
        phi = np.where(real, phi.real, phi)
        disc = DiscreteModal(dt=dt, method=method, lam=self.lam, phi=phi, beta=beta,
                             cw=self.c * self.weight, D=self.D, slope=slope)
        with self._lock:
            self._cache[key] = disc
            while len(self._cache) > CACHE_SIZE:
                self._cache.popitem(last=False)
        return disc


@dataclass(frozen=True)
class DiscreteModal:
    """
    Exactly discretized modal system.

    ``q[n] = phi q[n-1] + sum_p beta[p] u[n - P + 1 + p]`` (per mode; P input samples,
    oldest first: 2 for the first-order and zero-order holds, ``u[n-1], u[n]``; 4 for the
    cubic hold, ``u[n-3] .. u[n]``), ``y[n] = Re(cw q[n]) + D u[n]``; q is the continuous
    modal state at the sample instants, so states carry over between discretizations of
    different ``dt``.

    Attributes
    ----------
    dt : float
        Sample interval [s].
    method : str
        ``cubic``, ``foh`` or ``zoh``.
    lam, phi : ndarray, complex, shape (m,)
        Continuous eigenvalues [1/s] and ``exp(lam dt)``.
    beta : ndarray, complex, shape (P, m, n_in)
        Input weights of the samples of an interval, oldest first.
    cw : ndarray, complex, shape (n_out, m)
        Output matrix with the pair weights folded in.
    D : ndarray, shape (n_out, n_in)
        Feed-through.
    slope : ndarray, shape (P,)
        Time derivative of the interpolated input at the new sample per unit of each
        sample [1/s] (for the state map of a control switch).

    """

    dt: float
    method: str
    lam: NDArray
    phi: NDArray
    beta: NDArray
    cw: NDArray
    D: NDArray
    slope: NDArray
    _blocked: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        # the P input weights side by side, so that a step is one product with the
        # stacked samples of the interval
        flat = np.ascontiguousarray(self.beta.transpose(1, 0, 2).reshape(self.beta.shape[1], -1))
        object.__setattr__(self, '_beta_flat', flat)

    @property
    def n_hold(self) -> int:
        """Return the number of input samples one interval weighs (P)."""
        return self.beta.shape[0]

    @property
    def n_inputs(self) -> int:
        """Return the number of inputs."""
        return self.D.shape[1]

    @property
    def active_outputs(self) -> NDArray:
        """Return the indices of the outputs that some mode reaches."""
        return np.flatnonzero(np.any(self.cw != 0.0, axis=1))

    @property
    def n_observable(self) -> int:
        """Return the number of leading modes with an output row (the others have none)."""
        nz = np.flatnonzero(np.any(self.cw != 0.0, axis=0))
        return int(nz[-1]) + 1 if nz.size else 0

    def equilibrium(self, u: NDArray) -> NDArray:
        """Return the modal state at rest under the constant input ``u``."""
        u = np.asarray(u, dtype=float).reshape(-1)
        b_sum = self.beta.sum(axis=0) @ u
        # Fixed point of the recursion: q = b_sum / (1 - phi), identical to -b u / lam.
        return b_sum / (1.0 - self.phi)

    def output(self, q: NDArray, u: NDArray) -> NDArray:
        """Return ``y = Re(cw q) + D u``."""
        return (self.cw @ q).real + self.D @ u

    def step(self, q: NDArray, *u: NDArray) -> Tuple[NDArray, NDArray]:
        """
        Advance one interval.

        Parameters
        ----------
        q : ndarray, complex, shape (m,)
            Modal state at the previous sample.
        *u : ndarray, shape (n_in,)
            The P input samples of the interval, oldest first, the new one last
            (``u_prev, u`` for the first-order hold).

        Returns
        -------
        q_new : ndarray, complex, shape (m,)
            State at the new sample.
        y : ndarray, shape (n_out,)
            Output at the new sample.

        """
        if len(u) != self.n_hold:
            raise InputError(f'step: the {self.method} hold takes {self.n_hold} input '
                             f'samples, got {len(u)}')
        q_new = self.phi * q + self._beta_flat @ np.concatenate(u)
        return q_new, (self.cw @ q_new).real + self.D @ u[-1]

    def frf(self, freq_hz: NDArray) -> NDArray:
        """
        Frequency response of the discrete system at ``z = exp(i omega dt)``.

        ``H(z) = sum_k 1/2 [cw_k (sum_p beta_pk z^(p - P + 2)) / (z - phi_k) + conj] + D``
        (the hold's input transfer is in the sum over the samples p).

        Returns
        -------
        ndarray, complex, shape (n_f, n_out, n_in)

        """
        z = np.exp(2j * np.pi * np.atleast_1d(np.asarray(freq_hz, dtype=float)) * self.dt)
        zz = z[:, None, None]
        P = self.n_hold
        num = sum(self.beta[p][None] * zz ** (p - P + 2) for p in range(P))
        numc = sum(np.conj(self.beta[p])[None] * zz ** (p - P + 2) for p in range(P))
        r = num / (zz - self.phi[None, :, None])
        rc = numc / (zz - np.conj(self.phi)[None, :, None])
        out = 0.5 * (np.einsum('ok,fka->foa', self.cw, r)
                     + np.einsum('ok,fka->foa', np.conj(self.cw), rc))
        return out + self.D[None]

    def to_real(self) -> Tuple[NDArray, NDArray, NDArray, NDArray]:
        """
        Real discrete state-space ``(Ad, Bd, Cd, Dd)`` of the same system.

        State: ``xi = q - beta[-1] u`` (so no input of the new sample enters it), one
        real state per real mode and ``[Re xi, Im xi]`` per pair, followed for a hold of
        P > 2 samples by the P - 2 previous inputs ``u[n-1], u[n-2], ...`` (each
        ``n_in`` states); for ``scipy.signal.dlsim`` with ``dt``. Use
        :meth:`real_state` for its initial state.
        """
        real = self.lam.imag == 0.0
        sizes = np.where(real, 1, 2)
        nm = int(np.sum(sizes))
        n_in = self.n_inputs
        P = self.n_hold
        nd = (P - 2) * n_in
        ns = nm + nd
        # xi[n+1] = phi xi[n] + (phi beta[-1] + beta[-2]) u[n] + sum_{d>=1} beta[-2-d] u[n-d]
        G = [self.phi[:, None] * self.beta[-1] + self.beta[-2]]
        G += [self.beta[-2 - d] for d in range(1, P - 1)]
        Ad = np.zeros((ns, ns))
        Bd = np.zeros((ns, n_in))
        Cd = np.zeros((self.cw.shape[0], ns))
        i = 0
        for k in range(self.phi.size):
            a, bb = self.phi[k].real, self.phi[k].imag
            rows = [i] if real[k] else [i, i + 1]
            if real[k]:
                Ad[i, i] = a
                Cd[:, i] = self.cw[:, k].real
            else:
                Ad[i:i + 2, i:i + 2] = [[a, -bb], [bb, a]]
                Cd[:, i] = self.cw[:, k].real
                Cd[:, i + 1] = -self.cw[:, k].imag
            parts = [np.real, np.imag][:len(rows)]
            for r, part in zip(rows, parts):
                Bd[r] = part(G[0][k])
                for d in range(1, P - 1):
                    cols = slice(nm + (d - 1) * n_in, nm + d * n_in)
                    Ad[r, cols] = part(G[d][k])
            i += len(rows)
        if nd:
            Bd[nm:nm + n_in] = np.eye(n_in)
            for d in range(1, P - 2):
                Ad[nm + d * n_in:nm + (d + 1) * n_in,
                   nm + (d - 1) * n_in:nm + d * n_in] = np.eye(n_in)
        Dd = self.D + (self.cw @ self.beta[-1]).real
        return Ad, Bd, Cd, Dd

    def real_state(self, q: NDArray, u: NDArray, history: Sequence[NDArray] = ()
                   ) -> NDArray:
        """
        Return the state of :meth:`to_real` for the modal state ``q`` at input ``u``.

        ``history`` are the P - 2 inputs before ``u``, oldest first (default: ``u``
        repeated, the input at rest before the first sample).
        """
        u = np.asarray(u, dtype=float).reshape(-1)
        xi = q - self.beta[-1] @ u
        real = self.lam.imag == 0.0
        parts = []
        for k in range(xi.size):
            parts.append([xi[k].real] if real[k] else [xi[k].real, xi[k].imag])
        hist = list(history) if len(history) else [u] * (self.n_hold - 2)
        parts += [np.asarray(h, dtype=float).reshape(-1) for h in hist[::-1]]
        return np.concatenate(parts) if parts else np.zeros(0)

    def output_basis(self) -> Tuple[NDArray, NDArray, NDArray]:
        """
        Return the active outputs as multiples of a subset of them: ``(E, cz, Dz)``.

        A tire symmetric across its width gives the moment about x as a fixed multiple of
        F_z on every mode the centred patch reaches, so at rest one of the two active
        outputs is the other times the lever arm. In output order, an output whose row
        is a combination ``c`` of the rows kept before it is computed as that
        combination of the kept outputs, when the combination's error cannot show: the
        bound of the residual row's response, ``sum_k |cw_ok - (c cw_b)_k| g_ka +
        |D_oa - (c D_b)_a|`` with the modal gain bound ``g_ka = sum_p |beta_pka| /
        (1 - |phi_k|)`` (the largest response of mode k on the unit circle), is at most
        ``OUTPUT_RANK_RTOL`` (rounding level) of the same bound of the output's own row,
        for every input. Every other output is kept. A kept output comes out of the same
        row as before.

        Returns
        -------
        E : ndarray, shape (n_act, r)
            ``y_act = E z``; a kept output's row is a unit vector.
        cz : ndarray, complex, shape (r, n_observable)
        Dz : ndarray, shape (r, n_in)

        """
        k = self.n_observable
        act = self.active_outputs
        cw = self.cw[act, :k]
        D = self.D[act]
        gain = (np.abs(self.beta[:, :k, :]).sum(axis=0)
                / np.maximum(1.0 - np.abs(self.phi[:k]), 1e-300)[:, None])   # (k, n_in)
        g = gain.max(axis=1)
        kept: list = []
        E = np.zeros((act.size, act.size))
        for o in range(act.size):
            if kept:
                A = np.hstack([cw[kept] * g, D[kept]])
                b = np.concatenate([cw[o] * g, D[o]])
                c = np.linalg.lstsq(A.T, b, rcond=None)[0].real
                d_cw = np.abs(cw[o] - c @ cw[kept])
                d_D = np.abs(D[o] - c @ D[kept])
                err = d_cw @ gain + d_D
                own = np.abs(cw[o]) @ gain + np.abs(D[o])
                if np.all(err <= OUTPUT_RANK_RTOL * own):
                    E[o, :len(kept)] = c
                    continue
            E[o, len(kept)] = 1.0
            kept.append(o)
        return E[:, :len(kept)], cw[kept], D[kept]

    def _block_matrices(self, L: int) -> Tuple[NDArray, NDArray, NDArray, NDArray, NDArray]:
        """
        Return the matrices of the blocked simulation for blocks of ``L`` samples.

        For a block with start state ``Q`` and input window of ``L + P - 1`` samples (the
        P - 2 before the block's start sample, the start sample, shared with the previous
        block, and the L new ones), the combinations z of the active outputs
        (:meth:`output_basis`, ``y_act = E z``) at samples 1..L are
        ``[Re Q, Im Q] @ P + window @ T`` and the end state is ``phi^L Q + window @ E``.
        Step j (1..L) weighs window samples ``j - 1 .. j + P - 2`` with ``beta[0..P-1]``.
        Returns ``(Er, Pm, T, phiL, E_out)``.
        """
        hit = self._blocked.get(L)
        if hit is not None:
            return hit
        m = self.phi.size
        n_in = self.n_inputs
        H = self.n_hold
        nw = L + H - 1
        j = np.arange(L + 1)
        # powers by the exponential, not repeated products: phi^j = exp(j log phi)
        pw = np.exp(np.outer(j, np.log(self.phi.astype(complex))))   # (L+1, m)
        pw[:, self.lam.imag == 0.0] = pw[:, self.lam.imag == 0.0].real
        # end state: E[i] = sum over steps jj and samples p with jj - 1 + p = i of
        # phi^(L - jj) beta[p]
        E = np.zeros((nw, m, n_in), dtype=complex)
        steps = np.arange(1, L + 1)
        for p in range(H):
            E[steps - 1 + p] += pw[L - steps][:, :, None] * self.beta[p][None]
        E = E.transpose(0, 2, 1).reshape(nw * n_in, m)
        # interleaved [re, im] columns: the product viewed as complex is the end state
        Er = np.empty((nw * n_in, 2 * m))
        Er[:, 0::2] = E.real
        Er[:, 1::2] = E.imag
        # free response at samples 1..L of the observable modes on the output
        # combinations z: Re(cz phi^j Q), rows interleaved to match the [re, im] view
        k_obs = self.n_observable
        E_out, cw, Dz = self.output_basis()
        n_act = cw.shape[0]
        cwp = cw[None, :, :k_obs] * pw[1:, None, :k_obs]           # (L, n_z, k_obs)
        Pm = np.empty((2 * k_obs, L * n_act))
        Pm[0::2] = cwp.real.transpose(2, 0, 1).reshape(k_obs, L * n_act)
        Pm[1::2] = -cwp.imag.transpose(2, 0, 1).reshape(k_obs, L * n_act)
        # forced response: Markov parameters h[p][d] = Re(cw phi^d beta[p])
        h = [np.einsum('ok,dk,ka->doa', cw, pw[:L, :k_obs], self.beta[p][:k_obs]).real
             for p in range(H)]
        T = np.zeros((nw, n_in, L, n_act))
        # output of step jj (column jj - 1) gets h[p][d] from step jj - d at window
        # sample jj - d - 1 + p, for d = 0 .. jj - 1
        for d in range(L):
            jj = np.arange(d + 1, L + 1)
            for p in range(H):
                T[jj - d - 1 + p, :, jj - 1, :] += h[p][d].T[None]
        T[np.arange(1, L + 1) + H - 2, :, np.arange(L), :] += Dz.T[None]
        T = T.reshape(nw * n_in, L * n_act)
        phiL = pw[L]
        out = (Er, Pm, T, phiL, E_out)
        self._blocked[L] = out
        return out

    def simulate(self, u: NDArray, q0: Optional[NDArray] = None,
                 return_state: bool = False, block: int = BLOCK,
                 history: Optional[NDArray] = None):
        """
        Simulate a regularly sampled input record.

        Parameters
        ----------
        u : ndarray, shape (N,) or (N, n_in)
            Inputs at the samples ``t = n dt``.
        q0 : ndarray, complex, shape (m,), optional
            Modal state at sample 0 (default: the static equilibrium of ``u[0]``).
        return_state : bool
            Also return the modal state at the last sample.
        block : int
            Samples per block (tuning only; results agree to rounding).
        history : ndarray, shape (P - 2, n_in), optional
            Inputs at the P - 2 samples before ``u[0]``, oldest first (cubic hold;
            default ``u[0]`` repeated, the input at rest before the record).

        Returns
        -------
        y : ndarray, shape (N, n_out)
            Outputs; ``y[0] = Re(cw q0) + D u[0]``.
        q : ndarray, complex, shape (m,)
            State at the last sample (only with ``return_state``).

        Notes
        -----
        Each mode is an independent first-order recursion, so the record is cut into
        blocks of ``block`` samples: the end state of every block is one matrix product
        of the block's inputs, a scan over blocks carries the states, and the outputs
        of all blocks are two more matrix products (free response of the block-start
        states and the block-local convolution with the Markov parameters). The cost per
        sample is about ``2 n_in m + 4 n_out m + 2 n_in n_out block`` multiply-adds in
        BLAS, against a Python-level loop per sample for ``scipy.signal.dlsim``.

        """
        u = np.asarray(u, dtype=float)
        if u.ndim == 1:
            u = u[:, None]
        n_in = self.n_inputs
        if u.ndim != 2 or u.shape[1] != n_in:
            raise InputError(f'simulate: u must have shape (N, {n_in}), got {u.shape}')
        if not np.all(np.isfinite(u)):
            raise InputError('simulate: u contains NaN or infinite values')
        N = u.shape[0]
        n_out = self.cw.shape[0]
        y = np.empty((N, n_out))
        if N == 0:
            return (y, q0) if return_state else y
        n_hist = self.n_hold - 2
        if history is None:
            history = np.repeat(u[:1], n_hist, axis=0)
        history = np.asarray(history, dtype=float).reshape(n_hist, n_in)
        ue = np.ascontiguousarray(np.vstack([history, u]))    # sample n is ue[n + n_hist]
        q = self.equilibrium(u[0]) if q0 is None else np.asarray(q0, dtype=complex).copy()
        y[0] = self.output(q, u[0])
        L = int(block)
        n_blocks = (N - 1) // L
        m = self.phi.size
        nw = L + self.n_hold - 1
        if n_blocks > 0:
            Er, Pm, T, phiL, E_out = self._block_matrices(L)
            k_obs = self.n_observable
            act = self.active_outputs
            rest = np.setdiff1d(np.arange(n_out), act)
            E_all = np.zeros((n_out, E_out.shape[1]))
            E_all[act] = E_out
            if not return_state:
                # modes without an output only matter for the final state
                m = k_obs
                Er = Er[:, :2 * m]
                q = q[:m].copy()
                phiL = phiL[:m]
            # an input that is zero over the whole record (no hub motion measured, say)
            # adds exact zeros: its rows of the window products are left out
            live = np.flatnonzero(np.any(ue != 0.0, axis=0))
            uw = ue
            if live.size < n_in:
                rows_of = (np.arange(nw)[:, None] * n_in + live[None, :]).ravel()
                Er, T = Er[rows_of], T[rows_of]
                uw = np.ascontiguousarray(ue[:, live])
            n_live = live.size
            row = uw.strides[0]
            for b0 in range(0, n_blocks, CHUNK_BLOCKS):
                nb = min(CHUNK_BLOCKS, n_blocks - b0)
                start = b0 * L
                win = np.lib.stride_tricks.as_strided(
                    uw[start:], shape=(nb, nw, n_live), strides=(L * row, row, uw.strides[1]),
                    writeable=False).reshape(nb, nw * n_live)
                Rc = (win @ Er).view(complex)
                # block-start states: Q[0] = q, Q[b + 1] = phi^L Q[b] + Rc[b] (per mode)
                # (a loop over blocks, vectorised over modes, is much faster here than
                # one complex lfilter per mode)
                Q = np.empty((nb, m), dtype=complex)
                for k in range(nb):
                    Q[k] = q
                    q = phiL * q + Rc[k]
                Z = Q[:, :k_obs].view(float) @ Pm
                Z += win @ T
                rows = slice(start + 1, start + 1 + nb * L)
                # every output at once (the silent ones get zero rows, then D u below)
                np.matmul(Z.reshape(nb * L, E_all.shape[1]), E_all.T, out=y[rows])
                if rest.size:
                    y[rows, rest] = u[rows] @ self.D[rest].T
        if not return_state and n_blocks > 0 and N > 1 + n_blocks * L:
            q = np.concatenate([q, np.zeros(self.phi.size - q.size, dtype=complex)])
        H = self.n_hold
        for n in range(1 + n_blocks * L, N):
            q, y[n] = self.step(q, *ue[n + n_hist - H + 1:n + n_hist + 1])
        return (y, q) if return_state else y
