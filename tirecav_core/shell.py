"""
Donnell-Mushtari modes of the simply supported (shear-diaphragm) tread band.

The tread band is a circular cylindrical shell of radius a, length L_T and thickness h
(seed 2.1, Fig. 2.1). For the mode shapes of ``docs/architecture.md`` (family ``cos``:
``u = U cos(l x) cos(n th)``, ``v = V sin(l x) sin(n th)``, ``w = W sin(l x) cos(n th)``,
w outward; family ``sin`` rotated by a quarter wave) the frequency equation is the
symmetric Donnell-Mushtari matrix of Leissa, *Vibration of Shells*, NASA SP-288 (1973),
eq. 2.18 with shear-diaphragm ends (model-notes item 1, replacing the seed's 2.2/2.4)::

    [[lam^2 + (1-nu) n^2/2,  -(1+nu) lam n/2,       -nu lam             ],
     [-(1+nu) lam n/2,        (1-nu) lam^2/2 + n^2,  n                   ],
     [-nu lam,                n,                     1 + k (lam^2+n^2)^2 ]] {U, V, W}
    = Omega^2 {U, V, W}

with ``lam = m pi a / L_T``, ``k = h^2 / (12 a^2)`` and
``Omega^2 = rho (1 - nu^2) a^2 omega^2 / E``. Its three eigenvalues per (m, n) are the
three branches (mostly radial, then the in-plane ones). The matrix is symmetric, so the
modes are orthogonal and modal mass and stiffness are diagonal (seed 2.15-2.16).
Modes are mass-normalised: ``rho h int (u^2 + v^2 + w^2) dA = 1`` [kg].
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import List, Optional, Tuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tirecav_core.errors import ParameterError
from tirecav_core.parameters import ModelParameters, TireParameters

FAMILIES = ('cos', 'sin')
COMPONENTS = ('axial', 'tangential', 'radial')


def dm_matrix(tire: TireParameters, m: ArrayLike, n: ArrayLike) -> NDArray:
    """
    Return the Donnell-Mushtari frequency matrices for arrays of (m, n).

    Parameters
    ----------
    tire : TireParameters
        Geometry and material.
    m, n : array_like of int
        Axial and circumferential orders (broadcast together).

    Returns
    -------
    ndarray, shape (..., 3, 3)
        Symmetric matrices whose eigenvalues are Omega^2 (Leissa 1973, eq. 2.18).

    """
    m, n = np.broadcast_arrays(np.asarray(m, float), np.asarray(n, float))
    nu = tire.poisson_ratio
    lam = m * np.pi * tire.outer_radius / tire.width
    k = tire.thickness ** 2 / (12.0 * tire.outer_radius ** 2)
    mat = np.empty(m.shape + (3, 3))
    mat[..., 0, 0] = lam ** 2 + 0.5 * (1.0 - nu) * n ** 2
    mat[..., 0, 1] = mat[..., 1, 0] = -0.5 * (1.0 + nu) * lam * n
    mat[..., 0, 2] = mat[..., 2, 0] = -nu * lam
    mat[..., 1, 1] = 0.5 * (1.0 - nu) * lam ** 2 + n ** 2
    mat[..., 1, 2] = mat[..., 2, 1] = n
    mat[..., 2, 2] = 1.0 + k * (lam ** 2 + n ** 2) ** 2
    return mat


def omega_scale(tire: TireParameters) -> float:
    """Return E / (rho (1 - nu^2) a^2) [1/s^2], so that omega^2 = scale * Omega^2."""
    return tire.youngs_modulus / (
        tire.density * (1.0 - tire.poisson_ratio ** 2) * tire.outer_radius ** 2)


@dataclass(frozen=True)
class ShellModes:
    """
    A set of mass-normalised Donnell-Mushtari modes.

    Attributes
    ----------
    tire : TireParameters
        The shell.
    m, n : ndarray of int
        Axial (1, 2, ...) and circumferential (0, 1, ...) orders.
    family : ndarray of int
        0 for ``cos``, 1 for ``sin`` (see the module docstring).
    branch : ndarray of int
        0, 1, 2: index of the eigenvalue of the (m, n) matrix in increasing order.
    omega : ndarray of float
        Natural angular frequencies [rad/s].
    U, V, W : ndarray of float
        Amplitudes of the axial, tangential and radial components [1/sqrt(kg)], scaled
        so the generalised mass is 1 kg.

    """

    tire: TireParameters
    m: NDArray
    n: NDArray
    family: NDArray
    branch: NDArray
    omega: NDArray
    U: NDArray
    V: NDArray
    W: NDArray

    def __len__(self) -> int:
        """Return the number of modes."""
        return int(self.m.size)

    @property
    def freq_hz(self) -> NDArray:
        """Return the natural frequencies [Hz]."""
        return self.omega / (2.0 * np.pi)

    @property
    def stiffness(self) -> NDArray:
        """Return the generalised stiffnesses omega^2 [N/m per kg]."""
        return self.omega ** 2

    @property
    def axial_wavenumber(self) -> NDArray:
        """Return l = m pi / L_T [1/m]."""
        return self.m * np.pi / self.tire.width

    @property
    def mode_type(self) -> List[str]:
        """Return the dominant displacement component of each mode."""
        amps = np.abs(np.stack([self.U, self.V, self.W]))
        return [COMPONENTS[i] for i in np.argmax(amps, axis=0)]

    def labels(self) -> List[str]:
        """Return one state label per mode, e.g. ``s:cos:m1:n1:b0``."""
        return [f's:{FAMILIES[f]}:m{m}:n{n}:b{b}'
                for f, m, n, b in zip(self.family, self.m, self.n, self.branch)]

    def subset(self, index: ArrayLike) -> 'ShellModes':
        """Return the modes selected by an index or boolean mask."""
        index = np.asarray(index)
        return ShellModes(self.tire, *(getattr(self, k)[index] for k in
                                       ('m', 'n', 'family', 'branch', 'omega', 'U', 'V',
                                        'W')))

    def _angular(self, theta: NDArray) -> Tuple[NDArray, NDArray]:
        """Return (cos-like, sin-like) angular factors per point and mode."""
        nth = np.multiply.outer(theta, self.n)
        c, s = np.cos(nth), np.sin(nth)
        fam = self.family.astype(bool)
        # family cos: w ~ cos(n th), v ~ sin(n th); family sin: w ~ sin(n th), v ~ -cos(n th)
        return np.where(fam, s, c), np.where(fam, -c, s)

    def displacement(self, x: ArrayLike, theta: ArrayLike) -> NDArray:
        """
        Mode shapes at points of the shell mid-surface.

        Parameters
        ----------
        x : array_like
            Axial positions from the inboard bead [m].
        theta : array_like
            Angles from the contact-patch centre about +y [rad] (broadcast with x).

        Returns
        -------
        ndarray, shape (3, n_points, n_modes)
            (u, v, w) per unit modal coordinate.

        """
        x, theta = np.broadcast_arrays(np.asarray(x, float).ravel(),
                                       np.asarray(theta, float).ravel())
        lx = np.multiply.outer(x, self.axial_wavenumber)
        ang_w, ang_v = self._angular(theta)
        ang_u = ang_w
        return np.stack([self.U * np.cos(lx) * ang_u, self.V * np.sin(lx) * ang_v,
                         self.W * np.sin(lx) * ang_w])

    def radial(self, x: ArrayLike, theta: ArrayLike) -> NDArray:
        """Return the radial component w, shape (n_points, n_modes)."""
        x, theta = np.broadcast_arrays(np.asarray(x, float).ravel(),
                                       np.asarray(theta, float).ravel())
        lx = np.multiply.outer(x, self.axial_wavenumber)
        ang_w, _ = self._angular(theta)
        return self.W * np.sin(lx) * ang_w

    def modal_mass_check(self) -> NDArray:
        """Return rho h int (u^2 + v^2 + w^2) dA per mode (1 for mass-normalised modes)."""
        t = self.tire
        circ = np.where(self.n == 0, 2.0 * np.pi, np.pi)
        amp2 = np.where(self.n == 0,
                        np.where(self.family == 0, self.U ** 2 + self.W ** 2, self.V ** 2),
                        self.U ** 2 + self.V ** 2 + self.W ** 2)
        return t.density * t.thickness * t.outer_radius * 0.5 * t.width * circ * amp2


def dm_modes(tire: TireParameters, m: ArrayLike, n: ArrayLike) -> ShellModes:
    """
    Return every mode of the given (m, n) pairs: 3 branches x 2 families (3 for n = 0).

    For n = 0 the matrix decouples into the torsional motion (V only, family ``sin``:
    ``v = -V sin(l x)``) and the axisymmetric (U, W) motion (family ``cos``).
    """
    m = np.asarray(m, dtype=int).ravel()
    n = np.asarray(n, dtype=int).ravel()
    if m.shape != n.shape:
        raise ParameterError('m, n', 'expected arrays of equal length')
    if np.any(m < 1) or np.any(n < 0):
        raise ParameterError('m, n', 'expected m >= 1 and n >= 0')
    vals, vecs = np.linalg.eigh(dm_matrix(tire, m, n))
    t = tire
    base = t.density * t.thickness * t.outer_radius * 0.5 * t.width
    scale = omega_scale(tire)
    rows = []
    for b in range(3):
        vec = vecs[:, :, b]
        dom = np.argmax(np.abs(vec), axis=1)
        sign = np.sign(vec[np.arange(m.size), dom])
        vec = vec * sign[:, None]
        omega = np.sqrt(np.maximum(vals[:, b], 0.0) * scale)
        for fam in (0, 1):
            if fam == 0:
                keep = (n > 0) | (np.abs(vec[:, 1]) < 0.5)      # n = 0: the (U, W) pair
            else:
                keep = (n > 0) | (np.abs(vec[:, 1]) >= 0.5)     # n = 0: torsion
            circ = np.where(n == 0, 2.0 * np.pi, np.pi)
            norm = 1.0 / np.sqrt(base * circ)
            rows.append((m[keep], n[keep], np.full(keep.sum(), fam), np.full(keep.sum(), b),
                         omega[keep], *(vec[keep, c] * norm[keep] for c in range(3))))
    cols = [np.concatenate([r[i] for r in rows]) for i in range(8)]
    order = np.lexsort((cols[3], cols[2], cols[1], cols[0], cols[4]))
    m_, n_, fam_, br_, om_, U, V, W = (c[order] for c in cols)
    # n = 0: the unused component is identically zero in that family
    U = np.where((n_ == 0) & (fam_ == 1), 0.0, U)
    W = np.where((n_ == 0) & (fam_ == 1), 0.0, W)
    V = np.where((n_ == 0) & (fam_ == 0), 0.0, V)
    return ShellModes(tire, m_.astype(int), n_.astype(int), fam_.astype(int),
                      br_.astype(int), om_, U, V, W)


def shell_modes(tire: TireParameters, model: Optional[ModelParameters] = None,
                fmax_hz: Optional[float] = None) -> ShellModes:
    """
    Return the retained shell modes: m <= M, n <= N, frequency <= fmax, sorted.

    Parameters
    ----------
    tire : TireParameters
        The shell.
    model : ModelParameters, optional
        Truncation (defaults: ``model.*`` of the registry).
    fmax_hz : float, optional
        Overrides ``model.structure_fmax_hz`` [Hz].

    """
    model = model or ModelParameters()
    fmax = model.structure_fmax_hz if fmax_hz is None else fmax_hz
    if not fmax > 0:
        raise ParameterError('fmax_hz', f'expected a positive frequency, got {fmax!r}')
    mm, nn = np.meshgrid(np.arange(1, model.max_axial_order + 1),
                         np.arange(0, model.max_circ_order + 1), indexing='ij')
    modes = dm_modes(tire, mm, nn)
    return modes.subset(modes.freq_hz <= fmax)
