"""
Exact acoustic modes of the rigid-walled annular tire cavity, and the cavity gas.

The cavity is the annular cylinder ``b < r < a``, ``0 < x < L_T`` (b = rim radius,
a = tread-band radius, L_T = width) with rigid walls (seed 3.23-3.24, App. D.1-D.3).
Separation of variables (seed D.4-D.10) gives the pressure modes::

    psi_qpl(r, x, theta) = R_pl(r) cos(q pi x / L_T) cos(p theta)   (orientation 'cos')
    psi_qpl(r, x, theta) = R_pl(r) cos(q pi x / L_T) sin(p theta)   (orientation 'sin', p >= 1)
    R_pl(r) = A J_p(k_pl r) + B Y_p(k_pl r)                          (seed D.10)
    omega_qpl^2 = c^2 (k_pl^2 + (q pi / L_T)^2)                      (seed D.14, exact form)

The radial wavenumbers ``k_pl`` are the exact roots of the Bessel cross-product (seed
D.11, not its approximation D.12)::

    J'_p(k a) Y'_p(k b) - Y'_p(k a) J'_p(k b) = 0

indexed ``l = 0, 1, 2, ...`` in increasing order. For ``p = 0`` the first eigenvalue is
``k = 0`` with ``R = 1``: the (0,0,0) mode is the uniform pressure (the gas spring of the
breathing motion), kept with ``omega = 0`` and flagged by :attr:`CavityModes.is_static`.
For ``p >= 1`` the lowest root (``l = 0``) is the circumferential mode with
``k ~ 2p / (a + b)``.

Radial shape and normalisation used here (see ``docs/cavity.md``): the b-based
combination ``R = Y'_p(k b) J_p(k r) - J'_p(k b) Y_p(k r)`` (exactly rigid at ``r = b``,
well conditioned also when the rim region is evanescent, ``k b < p``), scaled so that
``max |R|`` over ``[b, a]`` is 1 and ``R(a) > 0``; the static mode has ``R = 1``. The
modal norm ``Lambda = integral psi^2 dV`` (seed 3.28, D.16) is computed for exactly this
shape, without the ``rho c^2`` factor of seed D.15.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional, Tuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq
from scipy.special import jv, jvp, yv, yvp

from tirecav_core.errors import InputError, ParameterError
from tirecav_core.parameters import CavityParameters, TireParameters

#: Kelvin offset of the Celsius scale [K].
ZERO_CELSIUS_K = 273.15
#: Scan step of the root search as a fraction of the asymptotic root spacing pi / (a - b).
SCAN_POINTS_PER_SPACING = 32
#: Largest number of modes :func:`cavity_modes` agrees to compute (guards runaway inputs).
MAX_MODES = 50000
#: Largest number of roots :func:`cross_product_roots` agrees to compute.
MAX_ROOTS = 100000

_ORIENTATION_NAMES = ('cos', 'sin')


# --------------------------------------------------------------------------------------
# Bessel cross-product (seed D.11)
# --------------------------------------------------------------------------------------


def _bessel_derivatives(p: int, x: NDArray) -> Tuple[NDArray, NDArray]:
    """
    Return ``(J'_p(x), Y'_p(x))`` from ``Z'_p = (Z_{p-1} - Z_{p+1}) / 2`` (DLMF 10.6.1).

    For small ``x`` (``x << p``) ``Y_p(x) ~ -(p-1)! (2/x)^p / pi`` overflows to -inf and
    its derivative is large and positive (DLMF 10.7.4): Y' is then returned as +inf.
    """
    x = np.asarray(x, dtype=float)
    orders = np.array([p - 1.0, p + 1.0]).reshape((2,) + (1,) * x.ndim)
    with np.errstate(all='ignore'):
        jj = jv(orders, x)
        yy = yv(orders, x)
        dj = 0.5 * (jj[0] - jj[1])
        dy = 0.5 * (yy[0] - yy[1])
    return dj, np.where(np.isfinite(dy), dy, np.inf)


def _unit_pair(j: NDArray, y: NDArray) -> Tuple[NDArray, NDArray]:
    """Scale ``(J', Y')`` of one wall so that the larger magnitude is 1 (overflow-safe)."""
    big = ~np.isfinite(y)
    with np.errstate(all='ignore'):
        m = np.maximum(np.abs(j), np.abs(y))
        jn = np.where(big, 0.0, j / m)
        yn = np.where(big, np.sign(y), y / m)
    return jn, yn


def _cross_signed(k: ArrayLike, p: int, inner_radius: float,
                  outer_radius: float) -> NDArray:
    """
    Return D.11 with each wall's derivative pair scaled to unit size, at wavenumbers k.

    ``J'a Y'b - Y'a J'b`` divided by ``max(|J'a|, |Y'a|) max(|J'b|, |Y'b|)``: D.11 divided
    by a positive continuous function of k (J' and Y' never vanish together, their
    Wronskian is 2 / (pi x)), so it has the same roots and sign changes; it lies in
    [-2, 2] and stays finite where ``Y'_p(k b)`` overflows.
    """
    k = np.asarray(k, dtype=float)
    dj, dy = _bessel_derivatives(p, np.stack([k * outer_radius, k * inner_radius]))
    ja, ya = _unit_pair(dj[0], dy[0])
    jb, yb = _unit_pair(dj[1], dy[1])
    return ja * yb - ya * jb


def cross_product_residual(k: ArrayLike, p: int, inner_radius: float,
                           outer_radius: float) -> NDArray:
    """
    Relative residual of the characteristic equation D.11 of the annular cavity.

    Parameters
    ----------
    k : array_like
        Radial wavenumbers [1/m], >= 0.
    p : int
        Circumferential order, >= 0.
    inner_radius, outer_radius : float
        Rim radius b and tread-band radius a [m], 0 < b < a.

    Returns
    -------
    ndarray
        ``|J'_p(ka) Y'_p(kb) - Y'_p(ka) J'_p(kb)| / (m_a m_b)`` with
        ``m_a = max(|J'_p(ka)|, |Y'_p(ka)|)`` and ``m_b`` likewise at ``kb``: seed D.11
        with each wall's derivative pair scaled to unit size, in [0, 2] (0 at a root).
        The scaling keeps the measure finite and meaningful where ``Y'_p(kb)`` is huge
        (evanescent rim region) and one product is negligible. ``k = 0`` with ``p = 0`` is
        the uniform-pressure eigenvalue (R = 1) and gives 0.

    """
    p = _check_order(p, 'p')
    b, a = _check_radii(inner_radius, outer_radius)
    k = np.asarray(k, dtype=float)
    if not np.all(np.isfinite(k)) or np.any(k < 0.0):
        raise InputError(f'k: expected finite wavenumbers >= 0 [1/m], got {k!r}')
    res = np.abs(_cross_signed(np.where(k > 0.0, k, 1.0), p, b, a))
    if p == 0:
        return np.where(k > 0.0, res, 0.0)
    # p >= 1: k -> 0 is no eigenvalue (D.11 tends to (b/a)^p - (a/b)^p, not 0).
    return np.where(k > 0.0, res, 1.0)


def _scan_roots(p: int, b: float, a: float, k_stop: Optional[float] = None,
                n_roots: Optional[int] = None,
                points_per_spacing: int = SCAN_POINTS_PER_SPACING) -> NDArray:
    """
    Roots of D.11 by a sign-change scan on a uniform k grid, refined with brentq.

    The grid starts at ``p / a`` (Rayleigh quotient of the radial problem: every root
    satisfies ``k^2 > p^2 / a^2``) and steps by ``pi / (a - b) / points_per_spacing``,
    a fraction of the asymptotic spacing ``pi / (a - b)`` of consecutive roots. The scan
    stops once ``n_roots`` roots are found or the grid passes ``k_stop``. For ``p = 0``
    the eigenvalue ``k = 0`` is returned first.
    """
    h = math.pi / (a - b) / points_per_spacing
    roots = [0.0] if p == 0 else []
    k_lo = p / a if p > 0 else 1e-3 * h
    chunk = 256
    while True:
        if n_roots is not None and len(roots) >= n_roots:
            return np.asarray(roots[:n_roots])
        if k_stop is not None and k_lo > k_stop:
            return np.asarray([k for k in roots if k <= k_stop])
        n = chunk
        if k_stop is not None:
            n = max(1, min(chunk, int(math.ceil((k_stop - k_lo) / h))))
        ks = k_lo + h * np.arange(n + 1)
        g = _cross_signed(ks, p, b, a)
        for i in range(n):
            if g[i] == 0.0:
                roots.append(float(ks[i]))
            elif g[i] * g[i + 1] < 0.0:
                roots.append(brentq(lambda k: float(_cross_signed(k, p, b, a)),
                                    ks[i], ks[i + 1], xtol=1e-15 * ks[i + 1],
                                    rtol=4.0 * np.finfo(float).eps, maxiter=200))
        k_lo = float(ks[-1])


def cross_product_roots(p: int, inner_radius: float, outer_radius: float,
                        n_roots: int) -> NDArray:
    """
    First radial wavenumbers k_pl of the rigid annular cavity (exact roots of D.11).

    Parameters
    ----------
    p : int
        Circumferential order, >= 0.
    inner_radius, outer_radius : float
        Rim radius b and tread-band radius a [m], 0 < b < a.
    n_roots : int
        Number of wavenumbers wanted (l = 0 .. n_roots - 1), >= 0.

    Returns
    -------
    ndarray, shape (n_roots,)
        Increasing wavenumbers [1/m]; element l is k_pl. For ``p = 0`` element 0 is the
        uniform-pressure eigenvalue ``k = 0`` (R = 1), which D.11 does not contain.

    """
    p = _check_order(p, 'p')
    b, a = _check_radii(inner_radius, outer_radius)
    n_roots = _check_order(n_roots, 'n_roots')
    if n_roots > MAX_ROOTS:
        raise ParameterError('n_roots', f'at most {MAX_ROOTS}, got {n_roots}')
    return _scan_roots(p, b, a, n_roots=n_roots)


# --------------------------------------------------------------------------------------
# Modes
# --------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class CavityModes:
    """
    Modes of the rigid annular cavity, sorted by frequency (static mode first).

    Mode ``i`` is ``psi_i = R_i(r) cos(q_i pi x / L_T) Theta_i(theta)`` with
    ``Theta = cos(p theta)`` (orientation 0) or ``sin(p theta)`` (orientation 1) and
    ``R_i(r) = coef_j[i] J_p(k_i r) + coef_y[i] Y_p(k_i r)`` (seed D.10), scaled so that
    ``max |R_i|`` on ``[b, a]`` is 1 and ``R_i(a) > 0``. Angles are measured about +y
    from the contact-patch centre (docs/architecture.md).

    Attributes
    ----------
    q, p, l : ndarray of int
        Axial, circumferential and radial orders.
    orientation : ndarray of int
        0 = cos(p theta), 1 = sin(p theta) (only for p >= 1).
    k_radial : ndarray of float
        Radial wavenumber k_pl [1/m] (root of seed D.11; 0 for the static mode).
    omega : ndarray of float
        Natural angular frequency [rad/s], ``c sqrt(k_pl^2 + (q pi / L_T)^2)``.
    norm : ndarray of float
        ``Lambda = integral psi^2 dV`` over the cavity [m^3] (seed 3.28) for this shape.
    inner_radius, outer_radius, width : float
        b, a and L_T [m].
    speed_of_sound : float
        c [m/s].
    density : float
        rho_0 [kg/m^3].
    coef_j, coef_y : ndarray of float
        Coefficients A and B of the radial function (seed D.10) [-].

    """

    q: NDArray
    p: NDArray
    l: NDArray  # noqa: E741 (the seed's radial index)
    orientation: NDArray
    k_radial: NDArray
    omega: NDArray
    norm: NDArray
    inner_radius: float
    outer_radius: float
    width: float
    speed_of_sound: float
    density: float
    coef_j: NDArray
    coef_y: NDArray

    def __post_init__(self) -> None:
        n = len(self.q)
        for name in ('q', 'p', 'l', 'orientation', 'k_radial', 'omega', 'norm', 'coef_j',
                     'coef_y'):
            kind = int if name in ('q', 'p', 'l', 'orientation') else float
            value = np.array(getattr(self, name), dtype=kind)
            if value.shape != (n,):
                raise InputError(f'CavityModes.{name}: expected shape ({n},), '
                                 f'got {value.shape}')
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    def __len__(self) -> int:
        """Return the number of modes."""
        return len(self.q)

    @property
    def freq_hz(self) -> NDArray:
        """Natural frequencies [Hz]."""
        return self.omega / (2.0 * math.pi)

    @property
    def is_static(self) -> NDArray:
        """Flag the (0,0,0) uniform-pressure mode (omega = 0, the gas spring)."""
        return (self.q == 0) & (self.p == 0) & (self.l == 0)

    def labels(self) -> list:
        """Return one state label per mode, e.g. ``a:q0:p1:l0:cos``."""
        return [f'a:q{q}:p{p}:l{l}:{_ORIENTATION_NAMES[o]}'
                for q, p, l, o in zip(self.q, self.p, self.l, self.orientation)]  # noqa: E741

    def select(self, index: ArrayLike) -> 'CavityModes':
        """
        Return the modes picked by ``index`` (integer indices or a boolean mask).

        Parameters
        ----------
        index : array_like
            Indices into the mode list, or a boolean mask of length ``len(self)``.

        """
        idx = np.arange(len(self))[np.asarray(index)]
        return CavityModes(
            q=self.q[idx], p=self.p[idx], l=self.l[idx], orientation=self.orientation[idx],
            k_radial=self.k_radial[idx], omega=self.omega[idx], norm=self.norm[idx],
            inner_radius=self.inner_radius, outer_radius=self.outer_radius,
            width=self.width, speed_of_sound=self.speed_of_sound, density=self.density,
            coef_j=self.coef_j[idx], coef_y=self.coef_y[idx])

    def radial(self, r: ArrayLike) -> NDArray:
        """
        Radial functions R_pl(r) of every mode (seed D.10).

        Parameters
        ----------
        r : array_like
            Radii [m], > 0 (the modes live on ``[b, a]``; other radii give the analytic
            continuation of the Bessel combination).

        Returns
        -------
        ndarray, shape (n_r, n_modes)
            R_pl(r) [-].

        """
        r = _check_radius_values(r)
        return _finite(self._radial_unique(r, 0), 'radial shape', r)

    def radial_derivative(self, r: ArrayLike) -> NDArray:
        """
        Radial derivatives dR_pl/dr of every mode (zero at r = a and r = b).

        Parameters
        ----------
        r : array_like
            Radii [m], > 0.

        Returns
        -------
        ndarray, shape (n_r, n_modes)
            dR_pl/dr [1/m].

        """
        r = _check_radius_values(r)
        return _finite(self._radial_unique(r, 1), 'radial derivative', r)

    def _radial_unique(self, r: NDArray, derivative: int) -> NDArray:
        """Evaluate each distinct radial function once (cos/sin pairs and q share R)."""
        keys = np.stack([self.p, self.k_radial, self.coef_j, self.coef_y], axis=1)
        uniq, inverse = np.unique(keys, axis=0, return_inverse=True)
        out = _radial_eval(uniq[:, 0].astype(int), uniq[:, 1], uniq[:, 2], uniq[:, 3], r,
                           derivative)
        return out[:, np.ravel(inverse)]

    def shape(self, r: ArrayLike, x: ArrayLike, theta: ArrayLike) -> NDArray:
        """
        Mode shapes psi at points (r, x, theta), broadcast against each other.

        Parameters
        ----------
        r : array_like
            Radius [m], > 0.
        x : array_like
            Axial coordinate from the inboard bead [m].
        theta : array_like
            Angle about +y from the contact-patch centre [rad].

        Returns
        -------
        ndarray, shape (n_points, n_modes)
            psi [-] at the flattened broadcast points.

        """
        try:
            r, x, theta = np.broadcast_arrays(np.asarray(r, dtype=float),
                                              np.asarray(x, dtype=float),
                                              np.asarray(theta, dtype=float))
        except ValueError as exc:
            raise InputError(f'shape: r, x and theta do not broadcast: {exc}') from None
        r, x, theta = r.ravel(), x.ravel(), theta.ravel()
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(theta))):
            raise InputError('shape: x and theta must be finite')
        axial = np.cos(np.outer(x, self.q) * (math.pi / self.width))
        arg = np.outer(theta, self.p)
        circ = np.where(self.orientation == 1, np.sin(arg), np.cos(arg))
        return self.radial(r) * axial * circ

    def axial_factor(self, m: ArrayLike, sliding: bool = False) -> NDArray:
        """
        Axial overlap with the shell's radial modes, in closed form.

        Pinned band (``w ~ sin(m pi x / L)``, the seed):
        ``integral_0^L cos(q pi x / L) sin(m pi x / L) dx``
        ``= L m (1 - (-1)^(m+q)) / (pi (m^2 - q^2))`` for ``m != q``, 0 for ``m = q``
        (elementary; only ``m + q`` odd couples, seed Tables 3.1-3.2). Band on sidewalls
        (``w ~ cos(m pi x / L)``): orthogonality, ``L delta_mq`` (``L / 2`` for q > 0).

        Parameters
        ----------
        m : array_like of int
            Axial orders of the shell modes.
        sliding : bool
            True for the band on sidewalls.

        Returns
        -------
        ndarray, shape (n_m, n_modes)
            The integrals [m].

        """
        m = np.atleast_1d(np.asarray(m, dtype=float)).ravel()
        if not np.all(np.isfinite(m)) or not np.all(m == np.round(m)):
            raise InputError(f'axial_factor: expected whole axial orders m, got {m!r}')
        mm = m[:, None]
        qq = self.q[None, :].astype(float)
        if sliding:
            return np.where(mm == qq, np.where(qq == 0, 1.0, 0.5) * self.width, 0.0)
        odd = (np.abs(mm + qq) % 2) == 1
        den = np.where(odd, mm * mm - qq * qq, 1.0)
        return np.where(odd, 2.0 * self.width * mm / (math.pi * den), 0.0)


def _check_radius_values(r: ArrayLike) -> NDArray:
    r = np.atleast_1d(np.asarray(r, dtype=float)).ravel()
    if not np.all(np.isfinite(r)) or np.any(r <= 0.0):
        raise InputError(f'r: expected finite radii > 0 [m], got {r!r}')
    return r


def _finite(values: NDArray, what: str, r: NDArray) -> NDArray:
    if not np.all(np.isfinite(values)):
        bad = r[~np.all(np.isfinite(values), axis=1)]
        raise InputError(f'{what} overflows at r = {bad[:3]} m (far outside the cavity '
                         'or an extreme circumferential order)')
    return values


def _radial_eval(p: NDArray, k: NDArray, cj: NDArray, cy: NDArray, r: NDArray,
                 derivative: int) -> NDArray:
    """R (derivative 0) or dR/dr (derivative 1) at radii r for modes (p, k, cj, cy)."""
    kr = np.outer(r, k)
    pp = np.broadcast_to(p, kr.shape)
    with np.errstate(all='ignore'):
        if derivative == 0:
            jterm = jv(pp, kr)
            yterm = yv(pp, kr)
        else:
            jterm = jvp(pp, kr) * k
            yterm = yvp(pp, kr) * k
        yterm = np.where(cy != 0.0, cy * yterm, 0.0)
    return cj * jterm + yterm


def _radial_setup(p: int, k: float, b: float, a: float, l_index: int
                  ) -> Tuple[float, float, float]:
    """
    Coefficients (A, B) of the scaled radial function and its radial integral.

    Returns ``(A, B, I)`` with ``R = A J_p(k r) + B Y_p(k r)``, ``max |R| = 1`` on [b, a],
    ``R(a) > 0`` and ``I = integral_b^a R^2 r dr`` [m^2].
    """
    if k == 0.0:
        return 1.0, 0.0, 0.5 * (a * a - b * b)
    jb, yb = _unit_pair(*_bessel_derivatives(p, np.asarray(k * b)))
    cj, cy = float(yb), -float(jb)
    pa = np.array([p])
    ka = np.array([k])

    def rr(r, d=0):
        return _radial_eval(pa, ka, np.array([cj]), np.array([cy]),
                            np.atleast_1d(np.asarray(r, dtype=float)), d)[:, 0]

    # R has l interior nodes (Sturm); this grid resolves every extremum.
    grid = np.linspace(b, a, 32 * (l_index + 2) + 1)
    vals = rr(grid)
    i = int(np.argmax(np.abs(vals)))
    peak = abs(vals[i])
    if 0 < i < len(grid) - 1:
        d_lo, d_hi = rr(grid[i - 1], 1)[0], rr(grid[i + 1], 1)[0]
        if d_lo * d_hi < 0.0:
            r_star = brentq(lambda r: rr(r, 1)[0], grid[i - 1], grid[i + 1],
                            xtol=1e-15 * a, rtol=4.0 * np.finfo(float).eps)
            peak = max(peak, abs(rr(r_star)[0]))
    r_a = rr(a)[0]
    scale = math.copysign(1.0 / peak, r_a)
    cj *= scale
    cy *= scale
    ends = np.array([b, a])
    val = _radial_eval(pa, ka, np.array([cj]), np.array([cy]), ends, 0)[:, 0]
    der = _radial_eval(pa, ka, np.array([cj]), np.array([cy]), ends, 1)[:, 0]
    # Lommel integral: int r Z_p(kr)^2 dr = r^2/2 [Z_p'(kr)^2 + (1 - p^2/(kr)^2) Z_p(kr)^2]
    # (DLMF 10.22.5 with the recurrences 10.6.2), valid for any cylinder function Z_p.
    prim = 0.5 * ends ** 2 * ((der / k) ** 2 + (1.0 - (p / (k * ends)) ** 2) * val ** 2)
    return cj, cy, float(prim[1] - prim[0])


def cavity_modes(tire: TireParameters, cavity: CavityParameters, fmax_hz: float,
                 max_circ_order: int, max_axial_order: Optional[int] = None) -> CavityModes:
    """
    Every mode of the rigid annular cavity up to ``fmax_hz``, sorted by frequency.

    Parameters
    ----------
    tire : TireParameters
        Geometry: ``rim_radius`` b, ``outer_radius`` a, ``width`` L_T [m].
    cavity : CavityParameters
        Gas: ``speed_of_sound`` c [m/s] and ``density`` rho_0 [kg/m^3].
    fmax_hz : float
        Keep modes with natural frequency <= fmax_hz [Hz], > 0.
    max_circ_order : int
        Largest circumferential order p, >= 0.
    max_axial_order : int, optional
        Largest axial order q, >= 0; None: as many as fmax_hz allows.

    Returns
    -------
    CavityModes
        The static (0,0,0) mode first, then the others by increasing frequency (ties in
        the order q, p, l, orientation); both orientations for p >= 1.

    """
    if not (cavity.speed_of_sound and cavity.density and cavity.outer_radius):
        cavity = cavity.resolved(tire)
    b, a = _check_radii(tire.rim_radius, cavity.outer_radius)
    width = _positive(tire.width, 'tire.width')
    c, rho = _check_gas(cavity.speed_of_sound, cavity.density)
    fmax = _positive(fmax_hz, 'model.cavity_fmax_hz')
    pmax = _check_order(max_circ_order, 'model.cavity_max_circ_order')
    k_stop = 2.0 * math.pi * fmax / c
    qmax = int(math.floor(k_stop * width / math.pi))
    if max_axial_order is not None:
        qmax = min(qmax, _check_order(max_axial_order, 'max_axial_order'))
    # Upper estimate of the count (roots spaced about pi / (a - b)) before any work.
    per_p = (k_stop * (a - b) / math.pi + 2.0) * (qmax + 1)
    estimate = per_p * (2 * pmax + 1)
    if estimate > MAX_MODES:
        raise ParameterError(
            'model.cavity_fmax_hz', f'{fmax:g} Hz with c = {c:g} m/s and p <= {pmax} '
            f'would give about {estimate:.0f} modes (limit {MAX_MODES}); lower it')
    rows = []
    for p in range(pmax + 1):
        ks = _scan_roots(p, b, a, k_stop=k_stop)
        for l_index, k in enumerate(ks):
            cj, cy, radial_int = _radial_setup(p, float(k), b, a, l_index)
            for q in range(qmax + 1):
                omega = c * math.sqrt(k * k + (q * math.pi / width) ** 2)
                if omega > 2.0 * math.pi * fmax:
                    break
                axial = width if q == 0 else 0.5 * width
                circ = 2.0 * math.pi if p == 0 else math.pi
                for o in ((0,) if p == 0 else (0, 1)):
                    rows.append((omega, q, p, l_index, o, float(k),
                                 radial_int * axial * circ, cj, cy))
    rows.sort(key=lambda t: t[:5])
    cols = list(zip(*rows))
    return CavityModes(
        q=cols[1], p=cols[2], l=cols[3], orientation=cols[4], k_radial=cols[5],
        omega=cols[0], norm=cols[6], inner_radius=b, outer_radius=a, width=width,
        speed_of_sound=c, density=rho, coef_j=cols[7], coef_y=cols[8])


def blevins_frequency(q: int, p: int, l: int, tire: TireParameters,  # noqa: E741
                      speed_of_sound: float) -> float:
    """
    Approximate natural frequency of mode (q, p, l) by the seed's D.12 / D.14 [Hz].

    ``f = c / (2 pi) sqrt((l pi / (a - b))^2 + (2 p / (a + b))^2 + (q pi / L_T)^2)``:
    the thin-annulus approximation of the roots of D.11 (seed D.12, after Blevins,
    *Formulas for Natural Frequency and Mode Shape*, annular acoustic duct; stated by the
    seed for b > 0.5 a).

    Parameters
    ----------
    q, p, l : int
        Axial, circumferential and radial orders, >= 0.
    tire : TireParameters
        Geometry (a, b, L_T) [m].
    speed_of_sound : float
        c [m/s], > 0.

    Returns
    -------
    float
        Frequency [Hz].

    """
    q = _check_order(q, 'q')
    p = _check_order(p, 'p')
    l_index = _check_order(l, 'l')
    b, a = _check_radii(tire.rim_radius, tire.outer_radius)
    width = _positive(tire.width, 'tire.width')
    c = _positive(speed_of_sound, 'cavity.speed_of_sound')
    k = math.sqrt((l_index * math.pi / (a - b)) ** 2 + (2.0 * p / (a + b)) ** 2
                  + (q * math.pi / width) ** 2)
    return c * k / (2.0 * math.pi)


def speed_of_sound_for_frequency(target_hz: float, tire: TireParameters, q: int = 0,
                                 p: int = 1, l: int = 0) -> float:  # noqa: E741
    """
    Speed of sound that puts the exact mode (q, p, l) at ``target_hz``.

    ``omega = c sqrt(k_pl^2 + (q pi / L_T)^2)`` (seed D.14) is proportional to c for a
    fixed geometry, so ``c = 2 pi f / sqrt(k_pl^2 + (q pi / L_T)^2)`` exactly.

    Parameters
    ----------
    target_hz : float
        Wanted natural frequency [Hz], > 0.
    tire : TireParameters
        Geometry (a, b, L_T) [m].
    q, p, l : int
        Mode orders, >= 0, not the static (0, 0, 0) mode.

    Returns
    -------
    float
        c [m/s].

    """
    f = _positive(target_hz, 'target_hz')
    q = _check_order(q, 'q')
    p = _check_order(p, 'p')
    l_index = _check_order(l, 'l')
    if q == 0 and p == 0 and l_index == 0:
        raise ParameterError('l', 'the (0,0,0) mode has omega = 0 for every c')
    b, a = _check_radii(tire.rim_radius, tire.outer_radius)
    width = _positive(tire.width, 'tire.width')
    k = float(cross_product_roots(p, b, a, l_index + 1)[l_index])
    return 2.0 * math.pi * f / math.sqrt(k * k + (q * math.pi / width) ** 2)


# --------------------------------------------------------------------------------------
# Gas
# --------------------------------------------------------------------------------------


#: Prandtl number of air [-] (thermal layer delta_t = delta_v / sqrt(Pr)).
PRANDTL_AIR = 0.71


def air_viscosity(temperature_k: float) -> float:
    """
    Return the dynamic viscosity of air [Pa s] by Sutherland's law.

    ``mu = 1.716e-5 (T / 273.15)^1.5 (273.15 + 110.4) / (T + 110.4)`` (White, *Viscous
    Fluid Flow*, 3rd ed., 2006, eq. 1-36 and Table 1-2); 1.81e-5 Pa s at 20 degC.
    """
    t = _positive(temperature_k, 'cavity.temperature')
    return 1.716e-5 * (t / 273.15) ** 1.5 * (273.15 + 110.4) / (t + 110.4)


def boundary_layer_loss_factors(modes: 'CavityModes', temperature_k: float,
                                gamma: float = 1.4) -> NDArray:
    """
    Return the loss factor of each mode from the viscous and thermal wall layers.

    Kirchhoff's boundary-layer losses on rigid walls (Morse and Ingard, *Theoretical
    Acoustics*, 1968, sec. 6.4; Pierce, *Acoustics*, 1989, sec. 10-4): per unit wall
    area the time-averaged power is ``rho omega delta_v |u_t|^2 / 4`` (viscous, with the
    tangential particle velocity ``u_t = grad_t p / (rho omega)``) plus
    ``(gamma - 1) omega delta_t |p|^2 / (4 rho c^2)`` (thermal), with
    ``delta_v = sqrt(2 mu / (rho omega))`` and ``delta_t = delta_v / sqrt(Pr)``. Divided
    by omega times the energy ``int |p|^2 dV / (2 rho c^2)``::

        eta_k = [c^2 delta_v / omega^2 int |grad_t psi|^2 dS
                 + (gamma - 1) delta_t int psi^2 dS] / (2 int psi^2 dV)

    over the liner, the rim and both side walls, evaluated at the mode's own frequency
    (exact at each resonance; the layer loss grows as sqrt(omega) away from it). The
    static (0,0,0) mode gets 0.

    Parameters
    ----------
    modes : CavityModes
        Cavity modes (gas and geometry).
    temperature_k : float
        Gas temperature [K] (viscosity by Sutherland's law).
    gamma : float
        Ratio of specific heats [-].

    Returns
    -------
    ndarray, shape (n_modes,)
        Loss factors [-].

    """
    rho, c = modes.density, modes.speed_of_sound
    b, a, L = modes.inner_radius, modes.outer_radius, modes.width
    mu = air_viscosity(temperature_k)
    p = modes.p.astype(float)
    q = modes.q.astype(float)
    a_th = np.where(p == 0, 2.0 * np.pi, np.pi)                 # int cos^2(p th)
    a_th_d = np.where(p == 0, 0.0, np.pi) * p ** 2              # int (d/dth)^2
    a_x = np.where(q == 0, L, 0.5 * L)                          # int cos^2(q pi x / L)
    a_x_d = np.where(q == 0, 0.0, 0.5 * L) * (q * np.pi / L) ** 2
    R_w = modes.radial(np.array([b, a]))                        # (2, n)
    walls_p2 = sum(r * R_w[i] ** 2 for i, r in enumerate((b, a))) * a_x * a_th
    walls_g2 = sum(r * R_w[i] ** 2 * (a_x * a_th_d / r ** 2 + a_x_d * a_th)
                   for i, r in enumerate((b, a)))
    gx, gw = np.polynomial.legendre.leggauss(48)
    r = 0.5 * (a - b) * (gx + 1.0) + b
    w = 0.5 * (a - b) * gw
    R = modes.radial(r)
    dR = modes.radial_derivative(r)
    sides_p2 = 2.0 * (w * r) @ R ** 2 * a_th                    # two side walls, cos^2(0) = 1
    sides_g2 = 2.0 * ((w * r) @ dR ** 2 * a_th + (w / r) @ R ** 2 * a_th_d)
    omega = np.where(modes.omega > 0, modes.omega, 1.0)
    delta_v = np.sqrt(2.0 * mu / (rho * omega))
    delta_t = delta_v / math.sqrt(PRANDTL_AIR)
    eta = (c ** 2 * delta_v / omega ** 2 * (walls_g2 + sides_g2)
           + (gamma - 1.0) * delta_t * (walls_p2 + sides_p2)) / (2.0 * modes.norm)
    return np.where(modes.omega > 0, eta, 0.0)


def gas_properties(temperature_c: float, gauge_pressure_pa: float = 0.0,
                   ambient_pressure_pa: float = 101325.0, gamma: float = 1.4,
                   gas_constant: float = 287.05) -> Tuple[float, float]:
    """
    Speed of sound and density of the cavity gas (ideal gas).

    ``c = sqrt(gamma R T)`` (independent of pressure) and ``rho = p_abs / (R T)`` with
    ``T = temperature_c + 273.15`` [K] and ``p_abs = ambient + gauge`` (e.g. Kinsler et
    al., *Fundamentals of Acoustics*, 4th ed., eq. 5.6.6; inflation raises rho, not c).

    Parameters
    ----------
    temperature_c : float
        Gas temperature [degC], > -273.15.
    gauge_pressure_pa : float
        Inflation (gauge) pressure [Pa]; the absolute pressure must stay > 0.
    ambient_pressure_pa : float
        Ambient pressure [Pa], > 0.
    gamma : float
        Ratio of specific heats [-], > 0 (1.4 for air).
    gas_constant : float
        Specific gas constant R [J/(kg K)], > 0 (287.05 for dry air).

    Returns
    -------
    tuple of float
        (c [m/s], rho [kg/m^3]).

    """
    t_c = _finite_number(temperature_c, 'temperature_c')
    t_k = t_c + ZERO_CELSIUS_K
    if t_k <= 0.0:
        raise ParameterError('temperature_c', f'must be above -273.15 degC, got {t_c:g}')
    gauge = _finite_number(gauge_pressure_pa, 'gauge_pressure_pa')
    ambient = _positive(ambient_pressure_pa, 'ambient_pressure_pa')
    gamma = _positive(gamma, 'gamma')
    r_gas = _positive(gas_constant, 'gas_constant')
    p_abs = ambient + gauge
    if p_abs <= 0.0:
        raise ParameterError('gauge_pressure_pa', f'absolute pressure {p_abs:g} Pa '
                             f'(ambient {ambient:g} + gauge {gauge:g}) must be > 0')
    return math.sqrt(gamma * r_gas * t_k), p_abs / (r_gas * t_k)


def gas_temperature_c(speed_of_sound: float, gamma: float = 1.4,
                      gas_constant: float = 287.05) -> float:
    """
    Temperature of the ideal gas with speed of sound c: ``c^2 / (gamma R) - 273.15``.

    Parameters
    ----------
    speed_of_sound : float
        c [m/s], > 0.
    gamma : float
        Ratio of specific heats [-], > 0.
    gas_constant : float
        Specific gas constant [J/(kg K)], > 0.

    Returns
    -------
    float
        Temperature [degC].

    """
    c = _positive(speed_of_sound, 'cavity.speed_of_sound')
    return c * c / (_positive(gamma, 'gamma') * _positive(gas_constant, 'gas_constant')) \
        - ZERO_CELSIUS_K


# --------------------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------------------


def _finite_number(value: float, name: str) -> float:
    if isinstance(value, bool):
        raise ParameterError(name, f'expected a number, got {value!r}')
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(name, f'expected a number, got {value!r}') from None
    if not math.isfinite(x):
        raise ParameterError(name, f'expected a finite number, got {value!r}')
    return x


def _positive(value: float, name: str) -> float:
    x = _finite_number(value, name)
    if x <= 0.0:
        raise ParameterError(name, f'expected a number > 0, got {value!r}')
    return x


def _check_order(value: int, name: str) -> int:
    if isinstance(value, bool):
        raise ParameterError(name, f'expected a whole number >= 0, got {value!r}')
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(name, f'expected a whole number >= 0, got {value!r}') from None
    if not math.isfinite(x) or not x.is_integer() or x < 0:
        raise ParameterError(name, f'expected a whole number >= 0, got {value!r}')
    return int(x)


def _check_radii(inner_radius: float, outer_radius: float) -> Tuple[float, float]:
    b = _positive(inner_radius, 'tire.rim_radius')
    a = _positive(outer_radius, 'tire.outer_radius')
    if b >= a:
        raise ParameterError('tire.rim_radius', f'must be smaller than tire.outer_radius '
                             f'({a:g} m), got {b:g} m')
    return b, a


def _check_gas(speed_of_sound: float, density: float) -> Tuple[float, float]:
    return (_positive(speed_of_sound, 'cavity.speed_of_sound'),
            _positive(density, 'cavity.density'))
