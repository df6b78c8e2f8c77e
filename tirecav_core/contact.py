"""
Contact patch: road-conforming prescribed displacement, static field, patch motion.

Geometry (seed 2.21-2.27 with the angle origin at the patch centre, model-notes item 4):
the tread flattens onto the road plane at distance a - h_bar from the axis, so the patch
is |theta| < theta_p with ``cos theta_p = (a - h_bar) / a`` (14.4 deg for h_bar = 10 mm
on the default tire) over the full width, and a point of the patch moves radially by::

    d(theta) = (a - h_bar) / cos(theta) - a        (negative: inward)

Rather than fitting a modal series to d over the patch alone (seed 2.29-2.31, which
ignores the stiffness of the rest of the shell), the contact pressure p(x, theta) is
solved so that the shell's radial displacement equals d on the patch in the weak sense:
p is expanded in Legendre polynomials ``psi_i = P_r(theta / theta_p) P_s(2 x / L - 1)``
and ``int psi_i (w - d) dA = 0`` for every i (a Lagrange-multiplier field; Zienkiewicz
and Taylor, *The Finite Element Method*, vol. 1, ch. 11). ``structure.py`` solves the
constrained statics with the large static basis.

Linearised about h_bar, a change eps of the compression (eps = road - hub) prescribes
``delta d = -eps / cos(theta)`` on the fixed patch; the field per unit eps is the
constraint mode, whose bead reaction is the static feed-through and whose inertia drives
the patch-held (fixed-interface) modes. Loss of contact is h_bar + eps <= 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.polynomial import legendre
from numpy.typing import NDArray

from tirecav_core.errors import ParameterError
from tirecav_core.parameters import ContactParameters, TireParameters
from tirecav_core.spindle import radial_unit

#: Legendre orders of the contact pressure (circumferential, axial).
PRESSURE_ORDERS = (6, 3)
#: Axial quadrature points over the width.
AXIAL_POINTS = 16


@dataclass(frozen=True)
class Patch:
    """
    Quadrature and pressure basis of the contact patch.

    Attributes
    ----------
    half_angle : float
        theta_p [rad].
    x, theta : ndarray, shape (n_q,)
        Quadrature points [m], [rad].
    area : ndarray, shape (n_q,)
        Quadrature weights including the surface element a dtheta dx [m^2].
    basis : ndarray, shape (n_c, n_q)
        Pressure functions psi_i at the points [-].
    weights : ndarray, shape (n_c, n_q)
        ``basis * area``: ``weights @ f`` is ``int psi_i f dA``.

    """

    half_angle: float
    x: NDArray
    theta: NDArray
    area: NDArray
    basis: NDArray
    weights: NDArray
    theta_nodes: NDArray
    theta_weights: NDArray
    x_nodes: NDArray
    x_weights: NDArray

    @property
    def parity(self) -> NDArray:
        """Return 0 for pressure functions even in theta, 1 for odd ones (per row)."""
        n_th, n_x = PRESSURE_ORDERS
        return np.repeat(np.arange(n_th) % 2, n_x)

    def constraint_matrix(self, modes) -> NDArray:
        """
        Return ``G_ij = int psi_i w_j dA`` over the patch for shell modes [m^2 per coord].

        Uses the tensor structure: ``psi = P_r(theta) P_s(x)`` and
        ``w_j = W_j sin(l_j x) T_j(n_j theta)``, so G factorises into a circumferential
        and an axial quadrature per distinct (n, family) and m.
        """
        n_th, n_x = PRESSURE_ORDERS
        t_ref = self.theta_nodes / self.half_angle
        x_ref = 2.0 * self.x_nodes / (self.x_nodes[-1] + self.x_nodes[0]) - 1.0
        P_t = np.array([legendre.legval(t_ref, np.eye(n_th)[r]) for r in range(n_th)])
        P_x = np.array([legendre.legval(x_ref, np.eye(n_x)[s]) for s in range(n_x)])
        keys, inv = np.unique(np.stack([modes.n, modes.family]), axis=1,
                              return_inverse=True)
        nth = np.multiply.outer(self.theta_nodes, keys[0])
        ang = np.where(keys[1] == 1, np.sin(nth), np.cos(nth))          # (n_t, n_keys)
        circ = (P_t * self.theta_weights) @ ang                          # (n_th, n_keys)
        # exact zeros of the symmetric quadrature: odd integrands over (-theta_p, theta_p)
        circ[np.not_equal.outer(np.arange(n_th) % 2, keys[1])] = 0.0
        m_u, m_inv = np.unique(modes.m, return_inverse=True)
        lam = m_u * np.pi / modes.tire.width
        axial = (P_x * self.x_weights) @ np.sin(np.multiply.outer(self.x_nodes, lam))
        G = (circ[:, None, inv.ravel()] * axial[None, :, m_inv.ravel()]) * modes.W
        return G.reshape(n_th * n_x, -1)


def half_angle(tire: TireParameters, static_depth: float) -> float:
    """Return the patch half-angle theta_p = arccos((a - h) / a) [rad] (seed 2.24)."""
    return float(np.arccos((tire.outer_radius - static_depth) / tire.outer_radius))


def contact_patch(tire: TireParameters, contact: ContactParameters,
                  n_points: int) -> Patch:
    """
    Return the patch quadrature for the static depth of ``contact``.

    Parameters
    ----------
    tire : TireParameters
        Geometry.
    contact : ContactParameters
        Static depth h_bar.
    n_points : int
        Gauss points across the patch (circumferential).

    """
    h = contact.static_depth
    section = tire.outer_radius - tire.rim_radius
    if not h < section:
        raise ParameterError('contact.static_depth', f'must be smaller than the section '
                             f'height {section:g} m, got {h:g} m')
    n_th, n_x = PRESSURE_ORDERS
    if n_points < n_th + 1:
        raise ParameterError('model.contact_points', f'expected at least {n_th + 1} for '
                             f'{n_th} pressure functions, got {n_points}')
    tp = half_angle(tire, h)
    gt, wt = legendre.leggauss(n_points)
    gx, wx = legendre.leggauss(AXIAL_POINTS)
    T, X = np.meshgrid(gt, gx, indexing='ij')
    WT, WX = np.meshgrid(wt, wx, indexing='ij')
    theta = (T * tp).ravel()
    x = (0.5 * tire.width * (X + 1.0)).ravel()
    area = (WT * tp * tire.outer_radius * WX * 0.5 * tire.width).ravel()
    basis = np.array([legendre.legval(T.ravel(), np.eye(n_th)[r])
                      * legendre.legval(X.ravel(), np.eye(n_x)[s])
                      for r in range(n_th) for s in range(n_x)])
    return Patch(half_angle=tp, x=x, theta=theta, area=area, basis=basis,
                 weights=basis * area, theta_nodes=gt * tp,
                 theta_weights=wt * tp * tire.outer_radius,
                 x_nodes=0.5 * tire.width * (gx + 1.0), x_weights=wx * 0.5 * tire.width)


def prescribed_displacement(tire: TireParameters, static_depth: float,
                            theta: NDArray) -> NDArray:
    """Return d(theta) = (a - h) / cos(theta) - a [m] (negative inward)."""
    return (tire.outer_radius - static_depth) / np.cos(theta) - tire.outer_radius


@dataclass(frozen=True)
class StaticContact:
    """
    Static contact state at h_bar and the constraint field of the patch motion.

    Attributes
    ----------
    patch : Patch
        Quadrature and pressure basis.
    static_depth : float
        h_bar [m].
    static_field : ndarray
        Static-basis coordinates of the static deformation.
    unit_field : ndarray
        Static-basis coordinates per unit eps [1/m x m].
    pressure_coefficients, unit_pressure_coefficients : ndarray
        Contact pressure amplitudes [Pa] (outward positive) at h_bar and per unit eps.
    preload : ndarray, shape (6,)
        Static wrench on the hub from the bead reactions [N, N m].
    contact_force : ndarray, shape (3,)
        Integrated contact pressure on the shell [N] (equals the preload force).

    """

    patch: Patch
    static_depth: float
    static_field: NDArray
    unit_field: NDArray
    pressure_coefficients: NDArray
    unit_pressure_coefficients: NDArray
    preload: NDArray
    contact_force: NDArray

    @classmethod
    def solve(cls, structure, contact: ContactParameters) -> 'StaticContact':
        """Solve the static contact of a Structure built with the patch held."""
        patch = structure.patch
        tire = structure.tire
        zero = np.zeros(structure.basis.m.size)
        even = patch.parity == 0          # d is even in theta: odd moments vanish exactly
        d = np.where(even, patch.weights @ prescribed_displacement(
            tire, contact.static_depth, patch.theta), 0.0)
        g = np.where(even, patch.weights @ (-1.0 / np.cos(patch.theta)), 0.0)
        field = structure.static_response(zero, d)
        unit = structure.static_response(zero, g)
        lam = structure.contact_forces(zero, d)
        lam_unit = structure.contact_forces(zero, g)
        preload = structure.output_basis @ field
        p_q = lam @ patch.basis
        e_r = np.stack([radial_unit(t) for t in patch.theta], axis=1)   # (3, n_q)
        force = e_r @ (p_q * patch.area)
        return cls(patch=patch, static_depth=contact.static_depth, static_field=field,
                   unit_field=unit, pressure_coefficients=lam,
                   unit_pressure_coefficients=lam_unit, preload=preload,
                   contact_force=force)

    @property
    def half_angle_deg(self) -> float:
        """Return theta_p [deg]."""
        return float(np.degrees(self.patch.half_angle))

    @property
    def wheel_load(self) -> float:
        """Return the static vertical wheel load [N] carried by the patch (positive up)."""
        return float(self.preload[2])

    def pressure(self, coefficients: NDArray = None) -> NDArray:
        """Return the contact pressure at the quadrature points [Pa] (outward positive)."""
        lam = self.pressure_coefficients if coefficients is None else coefficients
        return lam @ self.patch.basis

    @property
    def peak_pressure(self) -> float:
        """Return the largest contact pressure on the patch [Pa] (compressive positive)."""
        return float(np.max(-self.pressure()))

    def in_contact(self, eps: NDArray) -> NDArray:
        """Return True where the patch stays on the road: h_bar + eps > 0."""
        return self.static_depth + np.asarray(eps, dtype=float) > 0.0
