"""
Secondary cavities: rim-mounted quarter-wave tubes with screens at their mouths.

Each tube j (seed 4.1-4.10, App. F; model-notes item 9) is a straight waveguide of
length L_j and cross-section radius r_j (area A_j = pi r_j^2, volume V_j = A_j L_j) with
a closed far end. Its mouth is a disc on the rim r = b at the axial position
``x_j = axial_fraction * L_T`` and the angle ``th_j = th_j0 + phi`` (the tubes turn with
the wheel angle phi). The seed's piston source (4.3-4.4) becomes one coordinate per
tube, ``zeta_j`` [m]: the displacement of the air at the mouth *into the tube*, shared
by both faces of the screen (continuity of velocity, seed 4.6). Conventions of
``coupling.py``: acoustic states are modal pressures [Pa] obeying
``N_k / (rho c^2) (P_k'' + omega_k^2 P_k) + int psi_k a_n dS = source`` with a_n the wall
acceleration along the normal out of the air (Fahy and Gardonio, *Sound and Structural
Vibration*, 2007, eq. 7.14 in modal form). Derivation and signs: ``docs/controls.md``.

Main cavity (mode k, shape psi_k, ``psi_kj = psi_k(b, x_j, th_j)``)::

    N_k / (rho c^2) (P_k'' + omega_k^2 P_k) + S_k^T q'' + sum_j A_j psi_kj zeta_j'' = ...
    P_0 = -(rho c^2 / V) (s0 . q + sum_j A_j zeta_j)

(zeta_j > 0 moves the mouth wall away from the main air: its volume grows by A_j zeta_j
and its uniform pressure falls). Tube j (modes ``cos(i pi xi / L_j)``, i = 1..N, xi from
the mouth; ``N_i = A_j L_j / 2``)::

    A_j L_j / (2 rho c^2) (T_i'' + (i pi c / L_j)^2 T_i) - A_j zeta_j'' = 0
    T_0 = +(rho c^2 / V_j) A_j zeta_j                    (gas spring of the tube, i = 0)

Piston (screen plus the air slug at the mouth, seed 4.6 with ``Z_s = R_s + i omega m_s``)::

    A_j (m_s + m_res) zeta_j'' + A_j R_s zeta_j' = A_j (p_main(mouth) - p_tube(0))
    p_main(mouth) = sum_k psi_kj P_k + P_0,   p_tube(0) = sum_i T_i + T_0

``m_s`` holds the screen's mass reactance and the end correction ``rho delta`` of the
mouth radiating into the cavity (a flanged piston, delta = 8 r_j / (3 pi); Kinsler et
al., *Fundamentals of Acoustics*, 4th ed., 2000, sec. 7.5); ``m_res`` is the
static (mode-acceleration) correction of the truncated tube modes i > N,
``(2 rho L_j / pi^2) sum_{i > N} 1 / i^2`` (exact: ``rho L_j / 3`` for all i >= 1). The
shell feels the tube through P_0 only: ``K += (rho c^2 / V) s0 A^T``; the wrench gets
``uniform_output * P_0``. The tube air's own momentum on the wheel is neglected
(``docs/controls.md`` estimates it).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Callable, Tuple
import warnings

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tirecav_core.assembly import Builder
from tirecav_core.errors import ParameterError, TirecavWarning
from tirecav_core.parameters import ModelConfig, ScreenParameters

#: Name of the builder block holding every tube's states.
BLOCK = 'secondary'
#: End correction of a flanged circular piston per unit radius, 8 / (3 pi): the
#: low-frequency radiation mass of a baffled piston (Rayleigh; Kinsler et al.,
#: *Fundamentals of Acoustics*, 4th ed., 2000, sec. 7.5; 0.61 r is the unflanged value).
FLANGED_END_CORRECTION = 8.0 / (3.0 * math.pi)
#: Dynamic viscosity of air at 20 degC [Pa s] (seed App. F: about 18e-6; 1.81e-5 from
#: the standard property tables).
AIR_VISCOSITY = 1.81e-5

_PREFIX = 'controls.secondary_cavities.'


# --------------------------------------------------------------------------------------
# Screen impedance (seed 4.6, App. F)
# --------------------------------------------------------------------------------------


def screen_impedance(screen: ScreenParameters, density: float, speed_of_sound: float,
                     omega: ArrayLike) -> NDArray:
    """
    Specific acoustic impedance of the screen alone, per unit mouth velocity.

    Models (time convention exp(+i omega t)):

    - ``none``: 0;
    - ``resistive``: ``R = resistance_rho_c * rho c`` (a wire mesh: no mass reactance);
    - ``perforate``: Ingard and Ising (1967), seed F.1 times rho c, for holes of diameter
      d = 2 r_h in a plate of thickness t with open-area ratio sigma::

          Z = sqrt(8 mu rho omega) (1 + t / d) / sigma + i omega rho (t + 8 d / (3 pi)) / sigma

      the viscous boundary-layer resistance of the holes (grows as sqrt(omega)) and the
      hole air mass with an end correction 8 r_h / (3 pi) on each face, both referred to
      the mean velocity over the mouth (divided by sigma). Linear (no velocity-dependent
      term); valid while the viscous layer sqrt(2 mu / (rho omega)) is thinner than r_h.

    Parameters
    ----------
    screen : ScreenParameters
        The screen.
    density : float
        Gas density rho [kg/m^3].
    speed_of_sound : float
        c [m/s].
    omega : array_like
        Angular frequencies [rad/s], >= 0.

    Returns
    -------
    ndarray, complex, shape of omega
        Z_s [Pa s/m] (pressure drop per unit velocity).

    """
    omega = np.abs(np.asarray(omega, dtype=float))
    if screen.model == 'none':
        return np.zeros(omega.shape, dtype=complex)
    if screen.model == 'resistive':
        return np.full(omega.shape, screen.resistance_rho_c * density * speed_of_sound,
                       dtype=complex)
    resistance, mass = _perforate(screen, density)
    return resistance * np.sqrt(omega) + 1j * omega * mass


def _perforate(screen: ScreenParameters, density: float) -> Tuple[float, float]:
    """Return (R / sqrt(omega) [Pa s^0.5 / m], surface mass [kg/m^2]) of seed F.1."""
    d = 2.0 * screen.hole_radius
    sigma = screen.open_area
    t = screen.thickness
    resistance = math.sqrt(8.0 * AIR_VISCOSITY * density) * (1.0 + t / d) / sigma
    mass = density * (t + 8.0 * d / (3.0 * math.pi)) / sigma
    return resistance, mass


# --------------------------------------------------------------------------------------
# One tube
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Tube:
    """
    One secondary cavity: a closed quarter-wave tube with a screen at its mouth.

    Attributes
    ----------
    index : int
        Tube number j (order of ``angles_deg``).
    angle_rad : float
        Mouth angle th_j = th_j0 + phi [rad] about +y from the contact-patch centre.
    axial_position : float
        Mouth centre x_j [m] from the inboard bead.
    length, radius : float
        L_j and r_j [m].
    modes : int
        Closed-closed tube modes kept, i = 1..modes.
    density, speed_of_sound : float
        Gas rho [kg/m^3] and c [m/s] (the cavity gas).
    screen : ScreenParameters
        Screen at the mouth.

    """

    index: int
    angle_rad: float
    axial_position: float
    length: float
    radius: float
    modes: int
    density: float
    speed_of_sound: float
    screen: ScreenParameters

    @property
    def area(self) -> float:
        """Cross-section A_j = pi r_j^2 [m^2]."""
        return math.pi * self.radius ** 2

    @property
    def volume(self) -> float:
        """Tube volume V_j = A_j L_j [m^3]."""
        return self.area * self.length

    @property
    def end_correction(self) -> float:
        """Mouth end correction delta = 8 r_j / (3 pi) [m] (flanged piston)."""
        return FLANGED_END_CORRECTION * self.radius

    @property
    def mode_omega(self) -> NDArray:
        """Closed-closed tube mode frequencies i pi c / L_j, i = 1..modes [rad/s]."""
        return np.arange(1, self.modes + 1) * math.pi * self.speed_of_sound / self.length

    @property
    def residual_mass(self) -> float:
        """
        Surface mass of the truncated tube modes i > modes [kg/m^2].

        ``(2 rho L / pi^2) sum_{i > N} 1 / i^2`` with ``sum_{i >= 1} 1 / i^2 = pi^2 / 6``:
        the low-frequency limit of the truncated modes' pressure at the mouth,
        ``T_i = -A zeta'' / (N_i omega_i^2 / (rho c^2))`` (mode-acceleration method).
        """
        head = float(np.sum(1.0 / np.arange(1, self.modes + 1) ** 2))
        return 2.0 * self.density * self.length / math.pi ** 2 * (math.pi ** 2 / 6.0 - head)

    @property
    def tuning_omega(self) -> float:
        """Return the reference (tuning) frequency 2 pi c / (4 L_j) [rad/s]."""
        return 2.0 * math.pi * self.speed_of_sound / (4.0 * self.length)

    def screen_impedance(self, omega: ArrayLike) -> NDArray:
        """Return the screen's specific impedance Z_s(omega) [Pa s/m] (seed F.1)."""
        return screen_impedance(self.screen, self.density, self.speed_of_sound, omega)

    @property
    def surface_mass(self) -> float:
        """
        Constant surface mass of the piston [kg/m^2].

        Screen mass reactance (perforate) plus the mouth end correction rho delta plus
        the truncated tube modes: ``m_s + m_res`` of the piston equation.
        """
        screen_mass = 0.0
        if self.screen.model == 'perforate':
            screen_mass = _perforate(self.screen, self.density)[1]
        return screen_mass + self.density * self.end_correction + self.residual_mass

    @property
    def resistance(self) -> float:
        """Screen resistance at the tuning frequency [Pa s/m] (carried in C)."""
        return float(self.screen_impedance(self.tuning_omega).real)

    def frequency_term(self) -> Callable[[float], complex]:
        """
        Return ``g(omega) = i omega A_j (R(omega) - R(omega_t))`` [N/m] for the piston.

        The difference between the exact sqrt(omega) resistance of a perforate and the
        value at the tuning frequency carried in C; zero for the other screens.
        """
        area = self.area
        r_t = self.resistance
        if self.screen.model != 'perforate':
            return lambda omega: 0.0
        coef = _perforate(self.screen, self.density)[0]

        def g(omega: float) -> complex:
            return 1j * omega * area * (coef * math.sqrt(abs(omega)) - r_t)
        return g

    def labels(self) -> list:
        """Return the state labels: tube modes ``t:j:i`` then the piston ``t:j:zeta``."""
        j = self.index
        return [f't:{j}:{i}' for i in range(1, self.modes + 1)] + [f't:{j}:zeta']

    def matrices(self) -> Tuple[NDArray, NDArray, NDArray]:
        """
        Mass, damping and stiffness of the tube against a zero-pressure mouth.

        States ``[T_1 .. T_N, zeta]`` (tube modal pressures [Pa], piston displacement
        [m]); the piston row is the force balance ``A m zeta'' + A R zeta' + A p_tube(0)
        = A p_mouth`` with ``p_mouth = 0`` (the main-cavity terms are couplings added by
        :func:`add_secondary_cavities`). The screen resistance is its value at the
        tuning frequency.

        Returns
        -------
        tuple of ndarray, shape (N + 1, N + 1)
            M, C, K. The tube-mode rows are volume accelerations [m^3/s^2], the piston
            row a force [N].

        """
        n = self.modes
        rc2 = self.density * self.speed_of_sound ** 2
        area = self.area
        M = np.zeros((n + 1, n + 1))
        C = np.zeros((n + 1, n + 1))
        K = np.zeros((n + 1, n + 1))
        m_t = area * self.length / (2.0 * rc2)                 # N_i / (rho c^2)
        idx = np.arange(n)
        M[idx, idx] = m_t
        K[idx, idx] = m_t * self.mode_omega ** 2
        M[idx, n] = -area                                       # - A phi_i(0) zeta''
        M[n, n] = area * self.surface_mass
        C[n, n] = area * self.resistance
        K[n, idx] = area                                        # A p_tube(0), modes
        K[n, n] = area * area * rc2 / self.volume               # A T_0, the gas spring
        return M, C, K


@dataclass(frozen=True)
class SecondaryBlock:
    """
    What :func:`add_secondary_cavities` put into the builder.

    Attributes
    ----------
    tubes : tuple of Tube
        The tubes at the wheel angle of the model.
    mouth_shapes : ndarray, shape (n_tubes, n_cavity)
        psi_k(b, x_j, th_j) of the dynamic cavity modes at each mouth [-].
    piston_index : ndarray of int
        Position of each tube's piston coordinate inside the block.
    block : str
        Builder block name.

    """

    tubes: Tuple[Tube, ...]
    mouth_shapes: NDArray
    piston_index: NDArray
    block: str = BLOCK


def tubes(config: ModelConfig, wheel_angle_rad: float = 0.0) -> Tuple[Tube, ...]:
    """
    Return the validated tubes of a configuration at a wheel angle.

    Parameters
    ----------
    config : ModelConfig
        ``controls.secondary_cavities.*``, the tire geometry and the cavity gas.
    wheel_angle_rad : float
        Wheel angle phi [rad]; the mouths sit at th_j0 + phi.

    Returns
    -------
    tuple of Tube

    Raises
    ------
    ParameterError
        A mouth wider than the rim (2 r_j > L_T, names ``...radius``), a mouth reaching
        past a bead (names ``...axial_fraction``), overlapping mouths or no tubes
        (``...angles_deg``), perforate holes wider than the mouth
        (``...screen.hole_radius``), a non-finite wheel angle.

    """
    sc = config.secondary_cavities
    width = config.tire.width
    b = config.tire.rim_radius
    if not math.isfinite(wheel_angle_rad):
        raise ParameterError('wheel_angle_rad', f'expected a finite angle [rad], got '
                             f'{wheel_angle_rad!r}')
    if 2.0 * sc.radius > width:
        raise ParameterError(
            _PREFIX + 'radius', f'the tube mouth (diameter {2.0 * sc.radius:g} m) must fit '
            f'on the rim width tire.width = {width:g} m, got radius {sc.radius:g} m')
    x_j = sc.axial_fraction * width
    if x_j - sc.radius < 0.0 or x_j + sc.radius > width:
        raise ParameterError(
            _PREFIX + 'axial_fraction', f'the mouth [{x_j - sc.radius:g}, '
            f'{x_j + sc.radius:g}] m reaches past a bead of the rim [0, {width:g}] m; got '
            f'{sc.axial_fraction:g}')
    if not sc.angles_deg:
        raise ParameterError(_PREFIX + 'angles_deg',
                             'secondary cavities are enabled but no tube angle is given')
    if sc.screen.model == 'perforate' and sc.screen.hole_radius >= sc.radius:
        raise ParameterError(
            _PREFIX + 'screen.hole_radius', f'perforate holes must be smaller than the '
            f'mouth radius {sc.radius:g} m, got {sc.screen.hole_radius:g} m')
    angles = np.deg2rad(np.asarray(sc.angles_deg, dtype=float))
    for i in range(len(angles)):
        for j in range(i):
            gap = 2.0 * b * abs(math.sin(0.5 * (angles[i] - angles[j])))
            if gap < 2.0 * sc.radius:
                raise ParameterError(
                    _PREFIX + 'angles_deg', f'mouths {j} and {i} at '
                    f'{sc.angles_deg[j]:g} and {sc.angles_deg[i]:g} deg overlap: their '
                    f'centres are {gap:g} m apart on the rim, less than the mouth '
                    f'diameter {2.0 * sc.radius:g} m')
    gas = config.cavity
    return tuple(Tube(index=j, angle_rad=float(th + wheel_angle_rad), axial_position=x_j,
                      length=sc.length, radius=sc.radius, modes=sc.modes,
                      density=gas.density, speed_of_sound=gas.speed_of_sound,
                      screen=sc.screen)
                 for j, th in enumerate(angles))


def add_secondary_cavities(builder: Builder, block, config: ModelConfig,
                           wheel_angle_rad: float = 0.0) -> SecondaryBlock:
    """
    Add the tubes, their pistons and their couplings to the main cavity and the shell.

    Parameters
    ----------
    builder : Builder
        Holds the blocks ``structure`` and ``cavity`` already.
    block : CavityBlock
        What ``coupling.add_cavity`` returned (modes, gas stiffness, s0, outputs).
    config : ModelConfig
        Tubes, screen, gas and geometry.
    wheel_angle_rad : float
        Wheel angle phi [rad].

    Returns
    -------
    SecondaryBlock

    """
    tube_list = tubes(config, wheel_angle_rad)
    cav = block.dynamic
    b = config.tire.rim_radius
    g = block.gas_stiffness
    n_dyn = len(cav)
    theta = np.array([t.angle_rad for t in tube_list])
    x = np.array([t.axial_position for t in tube_list])
    psi = cav.shape(np.full(theta.shape, b), x, theta)          # (n_tubes, n_cav)

    sizes = [t.modes + 1 for t in tube_list]
    n = int(sum(sizes))
    M = np.zeros((n, n))
    C = np.zeros((n, n))
    K = np.zeros((n, n))
    labels = []
    piston = []
    start = 0
    for t, size in zip(tube_list, sizes):
        Mt, Ct, Kt = t.matrices()
        sl = slice(start, start + size)
        M[sl, sl] = Mt
        C[sl, sl] = Ct
        K[sl, sl] = Kt
        labels.extend(t.labels())
        piston.append(start + size - 1)
        start += size
    piston = np.asarray(piston)
    area = np.array([t.area for t in tube_list])
    # Main-cavity uniform pressure P_0 = -g (s0 . q + sum A_l zeta_l) at every mouth:
    # the piston rows carry -A_j P_0.
    K[np.ix_(piston, piston)] += g * np.outer(area, area)
    builder.add_block(BLOCK, labels, M=M, K=K, C=C)

    # Piston rows: -A_j sum_k psi_kj P_k (mouth pressure of the dynamic modes).
    k_pc = np.zeros((n, n_dyn))
    k_pc[piston] = -area[:, None] * psi
    builder.couple('K', BLOCK, 'cavity', k_pc)
    # Cavity rows: the mouth wall moving out of the main air, + A_j psi_kj zeta_j''.
    m_cp = np.zeros((n_dyn, n))
    m_cp[:, piston] = (area[:, None] * psi).T
    builder.couple('M', 'cavity', BLOCK, m_cp)
    # Shell <-> pistons through P_0: shell rows -s0 P_0, piston rows -A_j P_0.
    s0 = block.s0
    k_sp = np.zeros((s0.size, n))
    k_sp[:, piston] = g * np.outer(s0, area)
    builder.couple('K', 'structure', BLOCK, k_sp)
    builder.couple('K', BLOCK, 'structure', k_sp.T)
    # Static correction of the uniform pressure on the truncated shell modes.
    out = np.zeros((6, n))
    out[:, piston] = -g * np.outer(block.uniform_output, area)
    builder.add_output(BLOCK, out)
    # Patch-driven uniform pressure (deformed tire): P_0 per unit input.
    _add_uniform_inputs(builder, block, area, piston, n)
    # Exact sqrt(omega) resistance of a perforate (frequency domain only). Every tube has
    # the same screen, radius and length, so one term of rank n_tubes carries them all:
    # g(omega) E E^T with E selecting the pistons.
    if config.secondary_cavities.screen.model == 'perforate':
        E = np.zeros((n, piston.size))
        E[piston, np.arange(piston.size)] = 1.0
        builder.add_frequency_term(BLOCK, E, BLOCK, E.T, tube_list[0].frequency_term())
    return SecondaryBlock(tubes=tube_list, mouth_shapes=psi, piston_index=piston)


def _add_uniform_inputs(builder: Builder, block, area: NDArray, piston: NDArray,
                        n: int) -> None:
    """Add ``A_j P_0(u)`` to the piston rows for the input-driven part of P_0."""
    uniform_input = getattr(block, 'uniform_input', None)
    if uniform_input is None:
        if builder.input_names[0] != 'force':
            warnings.warn('secondary cavities: the cavity block gives no input-driven '
                          'uniform pressure (CavityBlock.uniform_input); the patch-driven '
                          'P_0 does not reach the tube mouths', TirecavWarning,
                          stacklevel=3)
        return
    for name, p0 in zip(builder.input_names, np.atleast_1d(uniform_input)):
        if p0 != 0.0:
            force = np.zeros(n)
            force[piston] = area * p0
            builder.add_input(BLOCK, name, force=force)
