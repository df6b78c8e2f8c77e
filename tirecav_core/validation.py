"""
The seed's Chapter 2-3 results, recomputed.

Every quantitative claim of the seed is set beside the computed value (used by
``tirecav report``; pure numpy).
"""

from __future__ import annotations

from typing import Dict, List, Sequence

import numpy as np
from numpy.typing import NDArray

from tirecav_core.cavity import cavity_modes, speed_of_sound_for_frequency
from tirecav_core.model import build_model
from tirecav_core.parameters import ModelConfig
from tirecav_core.seed import CLAIMS, match_table_2_2
from tirecav_core.shell import shell_modes


def peak_in(freq_hz: NDArray, magnitude: NDArray, lo: float, hi: float):
    """Return (frequency, value) of the largest magnitude within [lo, hi]."""
    sel = (freq_hz >= lo) & (freq_hz <= hi)
    i = np.flatnonzero(sel)[np.argmax(magnitude[sel])]
    return float(freq_hz[i]), float(magnitude[i])


def cavity_peak(system, inp: str, f010_hz: float, span: float = 0.15,
                output: str = 'fz'):
    """
    Return (frequency [Hz], magnitude) of the largest |output| within f010 (1 +- span).

    A 3001-point scan locates the peak; a bounded scalar search refines it to 1e-7 Hz.
    """
    return peak_between(system, inp, f010_hz * (1 - span), f010_hz * (1 + span), output)


def peak_between(system, inp: str, lo_hz: float, hi_hz: float, output: str = 'fz'):
    """
    Return (frequency [Hz], magnitude) of the largest |output / inp| in [lo_hz, hi_hz].

    A 3001-point scan locates the peak; a bounded scalar search refines it to 1e-7 Hz.
    """
    from scipy.optimize import minimize_scalar
    f = np.linspace(lo_hz, hi_hz, 3001)
    H = np.abs(system.frf(f, inputs=[inp], outputs=[output])[:, 0, 0])
    i = int(np.argmax(H))
    lo, hi = f[max(i - 1, 0)], f[min(i + 1, f.size - 1)]
    res = minimize_scalar(
        lambda x: -abs(system.frf([x], inputs=[inp], outputs=[output])[0, 0, 0]),
        bounds=(lo, hi), method='bounded', options={'xatol': 1e-7})
    return float(res.x), float(-res.fun)


def cavity_split(config: ModelConfig) -> Dict[str, float]:
    """
    Return the coupled p = 1 cavity peaks of the loaded tire and their split [Hz].

    Vertical: the largest |F_z| per unit vertical hub displacement near f_010; fore-aft:
    the largest |F_x| per unit fore-aft hub displacement (``hub-x``) there
    (:func:`cavity_peak`, +-15 % of the rigid-wall f_010). The split is vertical minus
    fore-aft: positive when the fore-aft peak lies below (Sakata 1990 via the seed,
    ch. 1; Choi and Bolton, INTER-NOISE 2020).

    Returns
    -------
    dict
        ``cavity_peak_vertical_hz``, ``cavity_peak_fore_aft_hz``, ``cavity_split_hz``.

    """
    model = build_model(config, 'deformed', fore_aft=True)
    f010 = float(model.cavity.freq_hz[1])
    f_z, _ = cavity_peak(model.system, 'hub', f010, output='fz')
    f_x, _ = cavity_peak(model.system, 'hub-x', f010, output='fx')
    return {'cavity_peak_vertical_hz': f_z, 'cavity_peak_fore_aft_hz': f_x,
            'cavity_split_hz': f_z - f_x}


def local_maxima(freq_hz: NDArray, magnitude: NDArray):
    """Return the frequencies and values of the strict local maxima."""
    i = np.flatnonzero((magnitude[1:-1] > magnitude[:-2])
                       & (magnitude[1:-1] > magnitude[2:])) + 1
    return freq_hz[i], magnitude[i]


def pair_separation(freq_hz: NDArray, power: NDArray, apart_hz: float = 8.0) -> float:
    """
    Return the distance [Hz] of the two highest local maxima at least ``apart_hz`` apart.

    The rolling tire's cavity pair in a spectrum or a frequency response: the highest
    maximum, and the highest of the others that is not a neighbour of it.
    """
    f, m = local_maxima(np.asarray(freq_hz), np.asarray(power))
    order = np.argsort(m)[::-1]
    first = f[order[0]]
    return float(abs(first - next(f[k] for k in order[1:] if abs(f[k] - first) > apart_hz)))


def model_pair_separation(family, speed: float, freq_hz: NDArray, output: str = 'fz',
                          inp: str = 'road') -> float:
    """
    Return the model's own cavity-pair separation [Hz] at ``speed`` [m/s].

    :func:`pair_separation` of ``|H|`` of ``output`` per ``inp`` of ``family``
    (``rolling.SpeedFamily``, the speed variants' algebra) at that speed, over
    ``freq_hz`` (which must hold the pair). It is 2 f_rot to first order only: the
    static split and the band's pull widen it by 2-4 Hz over 50-100 km/h on the default
    tire.
    """
    modal = family.at_speed(speed)
    H = modal.frf(np.asarray(freq_hz, dtype=float))
    return pair_separation(freq_hz, np.abs(H[:, modal.output_names.index(output),
                                             modal.input_names.index(inp)]))


def spindle_curves(config: ModelConfig, freq_hz: NDArray) -> Dict[str, NDArray]:
    """
    Return |F_z| and |M_x| of the free (per N) and deformed (per m of road) tire.

    Keys ``{free,deformed}_{vacuo,coupled}_{fz,mx}``; the seed's "horizontal moment M_y"
    is M_x of the wheel frame (the seed's y is our forward x).
    """
    out = {}
    for case, inp in (('free', 'force'), ('deformed', 'road')):
        for tag, cfg in (('vacuo', config.replace(cavity__enabled=False)),
                         ('coupled', config)):
            H = build_model(cfg, case).system.frf(freq_hz, inputs=[inp],
                                                  outputs=['fz', 'mx'])[:, :, 0]
            out[f'{case}_{tag}_fz'] = np.abs(H[:, 0])
            out[f'{case}_{tag}_mx'] = np.abs(H[:, 1])
    return out


def point_accelerance(config: ModelConfig, freq_hz: NDArray) -> Dict[str, NDArray]:
    """
    Return |radial acceleration / force| at the drive point of the free tire [1/kg].

    Modal sum of the retained shell modes (as the seed's Fig. 2.13), in vacuo and
    coupled.
    """
    x = config.excitation.axial_fraction * config.tire.width
    return _drive_point_accelerance(config, freq_hz, 'free', x,
                                    np.deg2rad(config.excitation.angle_deg))


def loaded_point_accelerance(config: ModelConfig, freq_hz: NDArray) -> Dict[str, NDArray]:
    """
    Return |radial acceleration / force| at the top of the loaded tire [1/kg].

    The seed's deformed-tire accelerance (Figs. 2.19 and 3.17: the point x = L_T / 2,
    theta = 0 of the seed, whose angle runs from the top of the tire, theta = pi here):
    hub and patch held, radial point force and response at the same point. Modal sum of
    the dynamic coordinates as :func:`point_accelerance`, in vacuo and coupled.
    """
    return _drive_point_accelerance(config, freq_hz, 'deformed', 0.5 * config.tire.width,
                                    np.pi)


def _drive_point_accelerance(config, freq_hz, case, x, th) -> Dict[str, NDArray]:
    return {tag: _accelerance_at(build_model(cfg, case, prune=False), freq_hz, x, th)
            for tag, cfg in (('vacuo', config.replace(cavity__enabled=False)),
                             ('coupled', config))}


def _accelerance_at(model, freq_hz: NDArray, x: float, th: float) -> NDArray:
    """Return |a / F| [1/kg] of a built model at the radial point force (x, th)."""
    st = model.structure
    b = st.dynamic_load(st.point_force(x, th))
    n = model.system.n_states
    force = np.zeros((n, 1))
    force[:st.n_dynamic, 0] = b
    read = np.zeros((1, n))
    read[0, :st.n_dynamic] = b
    H = model.system.transfer(freq_hz, force, read)[:, 0, 0]
    return np.abs((2 * np.pi * freq_hz) ** 2 * H)


#: Measured structural peak frequencies [Hz] of the 195/65 R15 (Yamauchi and Akiyoshi
#: 2002, as the seed reports them: section 2.4 for the free tire's point accelerance, 2.5
#: for the loaded one), with what the seed says each is.
MEASURED_PEAKS = {
    'free': ((107.0, 'radial (1,3), seed 2.4'), (142.0, 'radial (1,0), seed 2.4')),
    'loaded': ((35.0, 'low-frequency peak, seed 2.5 (the mounting, the seed suspects)'),),
}
#: Measured cavity peaks [Hz] of the same tire: free (seed 3.4), loaded (seed 2.5, 3.5).
MEASURED_CAVITY = {'free': 238.0, 'loaded': 230.0}


def hub_accelerance(config: ModelConfig, freq_hz: NDArray) -> Dict[str, NDArray]:
    """
    Return |hub acceleration / hub force| of the loaded tire, road held [1/kg].

    The vertical driving-point accelerance at the spindle with the hub free to move (what
    Sakata et al. 1990 measured on a car, seed ch. 1): the hub moves by z_h, the tire
    answers with F_z = K(omega) z_h, the force that drives the massless hub is -F_z, so
    ``|a / F| = omega^2 / |K|``. Its peaks are the loaded tire's modes with the hub free
    (the zeros of K; the peaks of F_z per road, hub held, are its dips); at omega -> 0 it
    is ``omega^2 / k`` with k the stiffness of the held patch. In vacuo and coupled.
    """
    out = {}
    omega2 = (2 * np.pi * np.asarray(freq_hz, dtype=float)) ** 2
    for tag, cfg in (('vacuo', config.replace(cavity__enabled=False)), ('coupled', config)):
        system = build_model(cfg, 'deformed').system
        H = system.frf(freq_hz, inputs=['hub'], outputs=['fz'])[:, 0, 0]
        out[tag] = omega2 / np.abs(H)
    return out


def cavity_peaks(config: ModelConfig) -> Dict[str, float]:
    """
    Return the coupled (0,1,0) cavity peak [Hz] of the spindle F_z, free and loaded.

    Free: per unit point force; loaded: per unit road height (:func:`cavity_peak`).
    """
    out = {}
    for case, inp in (('free', 'force'), ('loaded', 'road')):
        model = build_model(config, 'free' if case == 'free' else 'deformed')
        out[case] = cavity_peak(model.system, inp, float(model.cavity.freq_hz[1]))[0]
    return out


def measured_peak_rows(freq_hz: NDArray, magnitude: NDArray, case: str,
                       span: float = 0.25) -> List[dict]:
    """
    Set each measured peak of ``case`` beside the model's nearest local maximum.

    The model's peak is the local maximum of ``magnitude`` nearest the measured
    frequency within +-``span`` of it (None if there is none).
    """
    fp, _ = local_maxima(np.asarray(freq_hz), np.asarray(magnitude))
    rows = []
    for f_meas, what in MEASURED_PEAKS[case]:
        near = fp[np.abs(fp - f_meas) <= span * f_meas]
        f_model = float(near[np.argmin(np.abs(near - f_meas))]) if near.size else None
        rows.append({'case': case, 'peak': what, 'measured_hz': f_meas,
                     'model_hz': f_model,
                     'residual': None if f_model is None else f_model / f_meas - 1.0})
    return rows


def modal_amplitudes(config: ModelConfig, freq_hz: NDArray,
                     labels=('s:cos:m1:n4:b0', 's:cos:m1:n1:b0', 's:cos:m1:n1:b1')
                     ) -> Dict[str, NDArray]:
    """Return |q_j| per unit point force for the named shell modes (seed Fig. 2.10)."""
    model = build_model(config.replace(cavity__enabled=False), 'free', prune=False)
    sys_ = model.system
    idx = [sys_.state_labels.index(lab) for lab in labels]
    read = np.zeros((len(idx), sys_.n_states))
    read[np.arange(len(idx)), idx] = 1.0
    H = sys_.transfer(freq_hz, sys_.B[:, :1], read)[:, :, 0]
    return {lab: np.abs(H[:, i]) for i, lab in enumerate(labels)}


def claims(config: ModelConfig) -> List[dict]:
    """Return the seed's quantitative claims of Chapters 2-3 beside computed values."""
    rows = []
    tire, gas = config.tire, config.cavity
    cav = cavity_modes(tire, gas, 400.0, 2)
    k010 = cav.labels().index('a:q0:p1:l0:cos')
    f010 = float(cav.freq_hz[k010])
    R = cav.radial(np.array([tire.rim_radius, tire.outer_radius]))[:, k010]
    c_seed = speed_of_sound_for_frequency(CLAIMS['cavity_010_hz'][0], tire)
    model_d = build_model(config, 'deformed')
    contact = model_d.contact

    def add(name, seed, computed, unit, note):
        rows.append({'claim': name, 'seed': seed, 'computed': computed, 'unit': unit,
                     'note': note})

    add('contact patch boundary (h = 10 mm), from the top', CLAIMS['patch_boundary_deg'][0],
        180.0 - contact.half_angle_deg, 'deg', 'arccos((a - h)/a), seed 2.24')
    add('(0,1,0) cavity frequency', CLAIMS['cavity_010_hz'][0], f010, 'Hz',
        f'exact roots, c = {gas.speed_of_sound:g} m/s; the seed value needs '
        f'c = {c_seed:.1f} m/s')
    add('(0,1,0) measured (Yamauchi and Akiyoshi 2002)', CLAIMS['cavity_measured_hz'][0],
        f010, 'Hz', 'same computed mode')
    add('quarter-wave tube length c / (4 f_010)', CLAIMS['quarter_wave_length_m'][0],
        gas.speed_of_sound / (4 * f010), 'm', 'configured gas')
    add('wavelength at f_010', CLAIMS['wavelength_m'][0], gas.speed_of_sound / f010, 'm',
        'configured gas')
    add('radial variation of Psi_010 from a to b', CLAIMS['radial_variation_010'][0],
        float(1 - R[0] / R[1]), '-', 'R(b)/R(a) of the exact radial function')
    modes = shell_modes(tire, config.model, 450.0)
    types = modes.mode_type

    def mode_hz(m, n, typ):
        sel = [i for i in range(len(modes)) if modes.m[i] == m and modes.n[i] == n
               and types[i] == typ and modes.family[i] == 0]
        return float(modes.freq_hz[sel[0]])
    add('free tire measured resonance, radial (1,3)', 107.0, mode_hz(1, 3, 'radial'), 'Hz',
        'seed p. 47, measured')
    add('free tire measured resonance, radial (1,0)', 142.0, mode_hz(1, 0, 'radial'), 'Hz',
        'seed p. 47, measured; (1,0) is absent from Table 2.2')
    f = np.arange(20.0, 400.0, 0.1)
    free = build_model(config, 'free')
    Hf = np.abs(free.system.frf(f, inputs=['force'], outputs=['fz'])[:, 0, 0])
    fp, hp = local_maxima(f, Hf)
    add('free tire F_z: peaks at the (1,1) modes and the cavity',
        'radial (1,1) 121.0, tangential (1,1) 356.2', ', '.join(f'{x:.1f}' for x in fp),
        'Hz', 'local maxima of abs(F_z) per N, coupled')
    Hd = np.abs(model_d.system.frf(f, inputs=['road'], outputs=['fz'])[:, 0, 0])
    fc, hc = cavity_peak(model_d.system, 'road', f010)
    fpd, hpd = local_maxima(f, Hd)
    outside = (fpd < 0.9 * f010) | (fpd > 1.1 * f010)
    add('deformed tire: cavity peak dominates abs(F_z) (20-400 Hz)', 'dominates',
        f'{20 * np.log10(hc / hpd[outside].max()):.1f} dB above the largest structural '
        'peak', 'dB', f'cavity peak {hc:.3g} N/m at {fc:.1f} Hz')
    for case, inp in (('free', 'force'), ('deformed', 'road')):
        levels = []
        for eta in (0.03, 0.06):
            m = build_model(config.replace(tire__loss_factor=eta), case)
            levels.append(cavity_peak(m.system, inp, f010)[1])
        add(f'{case} tire: shell loss factor 0.03 -> 0.06 at the cavity peak',
            'barely lowers it', f'-{20 * np.log10(levels[0] / levels[1]):.1f} dB', 'dB',
            'undamped gas: the shell is the only loss at the coupled resonance')
    add('static wheel load at h = 10 mm', 'not given', contact.wheel_load, 'N',
        'bead reactions of the static field; no inflation prestress in the shell')
    return rows


def table_2_2(config: ModelConfig) -> List[dict]:
    """Return seed Table 2.2 beside the computed modes."""
    return match_table_2_2(shell_modes(config.tire, config.model, 450.0))


# ---------------------------------------------------------------- the measured table
#: The measured references of the real 195/65 R15 (docs/validation.md, "The real tire
#: against measured references"): name -> (low, high) [SI units]. A point reference has
#: low == high; a band is met anywhere inside it.
MEASURED_TABLE = {
    'free_cavity_hz': (238.0, 238.0),
    'free_structural_low_hz': (107.0, 107.0),
    'free_structural_high_hz': (142.0, 142.0),
    'loaded_cavity_hz': (230.0, 230.0),
    'loaded_low_peak_hz': (35.0, 35.0),
    'vertical_stiffness_n_per_m': (150e3, 300e3),
    'stiffness_ratio_2_6_to_1_8': (1.1, 1.7),
    'patch_length_m': (0.100, 0.170),
    'cavity_split_hz': (2.0, 14.0),
}
#: The rows of :data:`MEASURED_TABLE` that are frequencies of peaks.
FREQUENCY_ROWS = ('free_cavity_hz', 'free_structural_low_hz', 'free_structural_high_hz',
                  'loaded_cavity_hz', 'loaded_low_peak_hz')
#: Inflation pressures of the stiffness ratio [Pa] (Rhyne 2005).
RATIO_PRESSURES = (1.8e5, 2.6e5)
#: Frequency step of the accelerance scans [Hz] (as ``tirecav report``).
ACCELERANCE_STEP_HZ = 0.25


def residual(value: float, reference) -> float:
    """
    Return the relative residual of ``value`` against a reference (low, high).

    A point reference (low == high) gives ``value / low - 1``; a band gives 0 inside it
    and the relative distance to the nearer bound outside (``value / high - 1`` above,
    ``value / low - 1`` below). None for a missing value.
    """
    if value is None:
        return None
    lo, hi = reference
    if value > hi:
        return float(value / hi - 1.0)
    if value < lo:
        return float(value / lo - 1.0)
    return 0.0


def measured_table(config: ModelConfig) -> Dict[str, dict]:
    """
    Return every quantity of the measured table, with its reference and residual.

    - ``free_cavity_hz``, ``loaded_cavity_hz``: :func:`cavity_peaks`;
    - ``free_structural_*_hz``: the local maxima of the coupled point accelerance at the
      drive point (60-200 Hz) nearest 107 and 142 Hz (:func:`measured_peak_rows`);
    - ``loaded_low_peak_hz``: the local maximum of the coupled vertical hub accelerance
      (hub free, road held; 10-80 Hz) nearest 35 Hz;
    - ``vertical_stiffness_n_per_m``: dW/dh with the patch free to grow
      (:func:`tirecav_core.contact.vertical_stiffness`) at the configured load;
    - ``stiffness_ratio_2_6_to_1_8``: the same stiffness at 2.6 and 1.8 bar;
    - ``patch_length_m``: the flat patch's length (``StaticContact.patch_length``);
    - ``cavity_split_hz``: :func:`cavity_split`.

    Returns
    -------
    dict
        name -> ``{'model': value, 'measured': (low, high), 'residual': r}`` (SI units).

    """
    from tirecav_core.contact import vertical_stiffness
    from tirecav_core.model import _structure
    values = {}
    cav = cavity_peaks(config)
    values['free_cavity_hz'] = cav['free']
    values['loaded_cavity_hz'] = cav['loaded']
    low, high = free_structural_peaks(config)
    values['free_structural_low_hz'] = low
    values['free_structural_high_hz'] = high
    f_hub = np.arange(10.0, 80.0 + 1e-9, ACCELERANCE_STEP_HZ)
    system = build_model(config, 'deformed').system
    H = system.frf(f_hub, inputs=['hub'], outputs=['fz'])[:, 0, 0]
    hub = (2 * np.pi * f_hub) ** 2 / np.abs(H)
    values['loaded_low_peak_hz'] = measured_peak_rows(f_hub, hub, 'loaded')[0]['model_hz']
    stiff = []
    for p in (None,) + RATIO_PRESSURES:
        cfg = config if p is None else config.with_values({'tire.inflation_pressure': p})
        _, contact = _structure(cfg.tire, cfg.model, cfg.contact)
        stiff.append(vertical_stiffness(cfg.tire, cfg.model, contact.patch.half_angle))
        if p is None:
            values['patch_length_m'] = contact.patch_length
    values['vertical_stiffness_n_per_m'] = stiff[0]
    values['stiffness_ratio_2_6_to_1_8'] = stiff[2] / stiff[1]
    values['cavity_split_hz'] = cavity_split(config)['cavity_split_hz']
    return {name: {'model': values[name], 'measured': ref,
                   'residual': residual(values[name], ref)}
            for name, ref in MEASURED_TABLE.items()}


def table_score(table: Dict[str, dict]) -> Dict[str, float]:
    """
    Return the sums of the absolute residuals of a :func:`measured_table`.

    ``frequency``: over :data:`FREQUENCY_ROWS`; ``all``: over every row (a missing peak
    counts 1, i.e. 100 %).
    """
    def total(names):
        return float(sum(1.0 if table[n]['residual'] is None else abs(table[n]['residual'])
                         for n in names))
    return {'frequency': total(FREQUENCY_ROWS), 'all': total(MEASURED_TABLE)}


def calibration_grid(config: ModelConfig, grid: Dict[str, Sequence[float]]) -> List[dict]:
    """
    Return the measured table at every point of a product grid of parameters.

    ``grid`` maps dotted parameter names to their values; the points are the product
    (the first name varying slowest), each the starting configuration with the point's
    values. Each row holds the point, its table and its :func:`table_score`; the inputs
    are chosen by the score of the whole table, never by one row.
    """
    import itertools
    names = list(grid)
    rows = []
    for point in itertools.product(*(grid[n] for n in names)):
        values = dict(zip(names, (float(v) for v in point)))
        table = measured_table(config.with_values(values))
        rows.append({'point': values, 'table': table, 'score': table_score(table)})
    return rows


def patch_sweep(config: ModelConfig, grid: Dict[str, Sequence[float]]) -> List[dict]:
    """
    Return the static contact at every point of a product grid (cheap: statics only).

    Per point: the patch length [m], the integrated contact force [N], the depth [m],
    the mean, peak and lowest contact pressures [Pa] and the tangent stiffness dW/dh
    [N/m] at the configured load.
    """
    import itertools
    from tirecav_core.contact import vertical_stiffness
    from tirecav_core.model import _structure
    names = list(grid)
    rows = []
    for point in itertools.product(*(grid[n] for n in names)):
        values = dict(zip(names, (float(v) for v in point)))
        cfg = config.with_values(values)
        _, c = _structure(cfg.tire, cfg.model, cfg.contact)
        rows.append({'point': values, 'patch_length_m': c.patch_length,
                     'load_n': float(c.contact_force[2]),
                     'static_depth_m': c.static_depth, 'mean_pressure_pa': c.mean_pressure,
                     'peak_pressure_pa': c.peak_pressure,
                     'min_pressure_pa': c.min_pressure,
                     'vertical_stiffness_n_per_m': vertical_stiffness(
                         cfg.tire, cfg.model, c.patch.half_angle)})
    return rows


def free_structural_peaks(config: ModelConfig, coupled: bool = True):
    """
    Return the free tire's point-accelerance maxima nearest 107 and 142 Hz [Hz].

    The local maxima of |a / F| at the drive point on a 0.25 Hz grid over 60-200 Hz
    (:func:`measured_peak_rows`, within 25 % of each measured peak; None if there is
    none), coupled with the gas or in vacuo.
    """
    f = np.arange(60.0, 200.0 + 1e-9, ACCELERANCE_STEP_HZ)
    cfg = config if coupled else config.replace(cavity__enabled=False)
    rows = measured_peak_rows(f, _point_accelerance(cfg, f), 'free')
    return rows[0]['model_hz'], rows[1]['model_hz']


def _point_accelerance(config: ModelConfig, freq_hz: NDArray) -> NDArray:
    """Return |a / F| at the free tire's drive point [1/kg] (as :func:`point_accelerance`)."""
    x = config.excitation.axial_fraction * config.tire.width
    th = np.deg2rad(config.excitation.angle_deg)
    return _accelerance_at(build_model(config, 'free', prune=False), freq_hz, x, th)


#: Tread rubber in series with the patch (docs/validation.md): modulus [Pa], depth [m].
TREAD_RUBBER = (5.0e6, 0.008)


def real_tire_figures(config: ModelConfig) -> Dict[str, float]:
    """
    Return the figures docs/validation.md quotes beside the measured table (SI units).

    - ``band_mass_kg``: rho h 2 pi a L_T;
    - ``held_patch_stiffness_n_per_m``: the vertical bead force per unit compression with
      the patch held (the static feed-through of the road input);
    - ``one_dof_bounce_hz``: sqrt(k_held / m_band) / 2 pi, the band on the patch alone;
    - ``hub_held_bounce_hz``: the largest coupled |F_z / road| in 40-100 Hz, hub held
      (:func:`peak_between`);
    - ``top_accelerance_lowest_peak_hz``: the lowest local maximum of the coupled
      :func:`loaded_point_accelerance` (hub held) in 1-100 Hz (None: there is none);
    - ``static_depth_m``, ``patch_length_m``, ``mean/peak/min_pressure_pa``,
      ``mean_over_inflation`` (mean contact pressure / inflation pressure);
    - ``conforming_chord_m``: 2 sqrt(2 a h - h^2), the chord a fully conforming band
      would touch at the static depth h;
    - ``tread_layer_stiffness_n_per_m``: a tread rubber layer (:data:`TREAD_RUBBER`,
      E_t / t per unit area) over the flat patch area;
    - ``tread_series_stiffness_n_per_m``: that layer in series with the tangent
      stiffness dW/dh;
    - ``cavity_010_loss_factor``, ``cavity_010_width_hz``: Kirchhoff's wall losses of
      the (0,1,0) mode and its half-power width eta f.
    """
    from tirecav_core.cavity import boundary_layer_loss_factors, cavity_modes
    from tirecav_core.contact import vertical_stiffness
    from tirecav_core.model import _structure
    t = config.tire
    out = {'band_mass_kg': t.density * t.thickness * 2 * np.pi * t.outer_radius * t.width}
    structure, c = _structure(t, config.model, config.contact)
    k_held = float((structure.output_basis @ c.unit_field)[2])
    out['held_patch_stiffness_n_per_m'] = abs(k_held)
    out['one_dof_bounce_hz'] = float(np.sqrt(abs(k_held) / out['band_mass_kg'])
                                     / (2 * np.pi))
    system = build_model(config, 'deformed').system
    out['hub_held_bounce_hz'] = peak_between(system, 'road', 40.0, 100.0)[0]
    f = np.arange(1.0, 100.0 + 1e-9, ACCELERANCE_STEP_HZ)
    top = loaded_point_accelerance(config.replace(cavity__enabled=True), f)['coupled']
    fp, _ = local_maxima(f, top)
    out['top_accelerance_lowest_peak_hz'] = float(fp[0]) if fp.size else None
    h = c.static_depth
    a = t.outer_radius
    out.update({'static_depth_m': h, 'patch_length_m': c.patch_length,
                'mean_pressure_pa': c.mean_pressure, 'peak_pressure_pa': c.peak_pressure,
                'min_pressure_pa': c.min_pressure,
                'mean_over_inflation': c.mean_pressure / t.inflation_pressure,
                'conforming_chord_m': float(2 * np.sqrt(2 * a * h - h * h))})
    k_t = vertical_stiffness(t, config.model, c.patch.half_angle)
    area = c.patch_length * c.patch.x_weights.sum()
    k_rubber = TREAD_RUBBER[0] / TREAD_RUBBER[1] * area
    out['tread_layer_stiffness_n_per_m'] = k_rubber
    out['tread_series_stiffness_n_per_m'] = 1.0 / (1.0 / k_t + 1.0 / k_rubber)
    cav = cavity_modes(t, config.cavity, 400.0, 2)
    k010 = cav.labels().index('a:q0:p1:l0:cos')
    eta = float(boundary_layer_loss_factors(cav, config.cavity.temperature)[k010])
    out['cavity_010_loss_factor'] = eta
    out['cavity_010_width_hz'] = eta * float(cav.freq_hz[k010])
    return out


def seed_contact_figures(config: ModelConfig) -> Dict[str, float]:
    """
    Return the seed's static contact: wheel load [N] and the patch share in tension.

    The share is the fraction of a uniform grid over the patch (81 x 41 points) where
    the contact pressure pulls (``StaticContact.pressure_on_grid`` < 0).
    """
    from tirecav_core.model import _structure
    _, c = _structure(config.tire, config.model, config.contact)
    grid = c.pressure_on_grid()
    return {'wheel_load_n': c.wheel_load, 'tension_share': float(np.mean(grid < 0.0)),
            'static_depth_m': c.static_depth}


#: (pressure orders, static basis (m, n)) of :func:`pressure_basis_study`: the model's,
#: each pressure order grown by half, and that with the static basis's n grown by half.
PRESSURE_BASIS_CASES = (((6, 3), (60, 120)), ((9, 5), (60, 120)), ((9, 5), (60, 180)))


def pressure_basis_study(config: ModelConfig, cases=PRESSURE_BASIS_CASES) -> List[dict]:
    """
    Return the load-set static contact for other pressure and static bases.

    Per case ((n_theta, n_x) Legendre orders of the pressure, (m, n) of the static
    basis): the patch length [m], depth [m], tangent stiffness [N/m], the integrated
    contact force [N] and the mean, peak and lowest contact pressures [Pa]. The model
    itself uses the first case (``contact.PRESSURE_ORDERS``, ``structure.STATIC_*``).
    """
    from tirecav_core.contact import (contact_patch, find_patch, StaticContact,
                                      vertical_stiffness)
    from tirecav_core.structure import Structure
    t, m, contact = config.tire, config.model, config.contact
    rows = []
    for orders, static in cases:
        theta_p, depth = find_patch(t, contact, m, orders, tuple(static))
        patch = contact_patch(t, contact, m.contact_points, half_angle_rad=theta_p,
                              orders=orders)
        c = StaticContact.solve(Structure(t, m, patch, static_orders=tuple(static)),
                                contact, depth)
        rows.append({'orders': tuple(orders), 'static_orders': tuple(static),
                     'patch_length_m': c.patch_length, 'static_depth_m': c.static_depth,
                     'load_n': float(c.contact_force[2]),
                     'vertical_stiffness_n_per_m': vertical_stiffness(
                         t, m, theta_p, orders=orders, static_orders=tuple(static)),
                     'mean_pressure_pa': c.mean_pressure,
                     'peak_pressure_pa': c.peak_pressure,
                     'min_pressure_pa': c.min_pressure})
    return rows


def load_sweep(config: ModelConfig, loads=(2000.0, 4000.0, 6000.0)) -> List[dict]:
    """
    Return the patch length [m] and the coupled cavity split (:func:`cavity_split`) per load.

    Per static load [N] (``contact.static_load``): the patch length, the vertical and
    fore-aft cavity peaks and their split [Hz], and the split per kN [Hz/kN].
    """
    from tirecav_core.model import _structure
    rows = []
    for W in loads:
        cfg = config.with_values({'contact.static_load': float(W)})
        _, c = _structure(cfg.tire, cfg.model, cfg.contact)
        row = {'load_n': float(W), 'patch_length_m': c.patch_length}
        row.update(cavity_split(cfg))
        row['split_per_kn'] = row['cavity_split_hz'] / (float(W) / 1e3)
        rows.append(row)
    return rows


def hub_activity(config: ModelConfig, case: str = 'deformed') -> Dict[str, float]:
    """
    Return the largest Im(F_z / z_hub) relative to max |F_z / z_hub|, 1-1000 Hz [-, Hz].

    The hub's driving point absorbs power where Im(H) <= 0 (``test_sidewalls.py``
    ``test_passivity_with_sidewalls``); a positive value is activity. 400 log-spaced
    frequencies, as the test.
    """
    f = np.geomspace(1.0, 1000.0, 400)
    H = build_model(config, case).system.frf(f, inputs=['hub'], outputs=['fz'])[:, 0, 0]
    r = H.imag / np.abs(H).max()
    i = int(np.argmax(r))
    return {'max_imag_over_abs': float(r[i]), 'at_hz': float(f[i])}


def pointwise_contact(config: ModelConfig, element_deg: float = 1.0,
                      axial_strips: int = 8, static_orders: tuple = (60, 240),
                      theta_max_deg: float = 40.0) -> Dict[str, float]:
    """
    Return the unilateral static contact solved element by element (Signorini).

    An independent check of the patch of :func:`~tirecav_core.contact.find_patch` (a
    Legendre pressure field whose lowest end pressure vanishes): the tread is cut into
    elements of ``element_deg`` by ``axial_strips`` over ``|th| <= theta_max_deg``, the
    pressure is constant on each (mirror-symmetric in th, so the cos family of the
    static basis ``static_orders`` carries it), and the element-mean radial displacement
    must not enter the road: with the flexibility ``F = G K^-1 G^T`` (``G_ij =
    int_i w_j dA``) and the element-mean prescribed displacement ``d_i`` of the flat road
    at depth h, ``q >= 0``, ``g = F q + A d >= 0`` (A d: area times d, <= 0 where the
    undeformed band overlaps the road) and ``q . g = 0``: the minimum of ``q F q / 2 +
    q . A d`` over ``q >= 0`` (non-negative least squares on the Cholesky factor of F).
    The depth solves the load ``contact.static_load`` (Brent, 1e-10 m); the patch is
    not assumed anywhere: it is where q > 0.

    Returns
    -------
    dict
        ``depth_m``, ``load_n`` (vertical resultant of q), ``contact_end_deg`` (the
        outer edge of the last loaded element; the end lies within one element below
        it), ``patch_length_m`` (2 (a - h) tan of that edge), ``stiffness_n_per_m``
        (dW/dh, central difference of 1e-5 m with the patch free), ``max_penetration_m``
        (largest element-mean overlap, >= 0), ``complementarity_j`` (``sum q_i A_i
        g_i / A_i``, the work of the pressure on the gaps [J]), ``peak_pressure_pa``,
        ``elements``.

    """
    from scipy import linalg, optimize
    from tirecav_core.structure import Structure
    tire, model = config.tire, config.model
    st = Structure(tire, model, static_sets=True, static_orders=tuple(static_orders))
    b = st.basis
    cos = np.flatnonzero(b.family == 0)
    n, lam = b.n[cos], b.axial_wavenumber[cos]
    a = tire.outer_radius
    edges = np.radians(np.arange(0.0, theta_max_deg + 1e-9, element_deg))
    t1, t2 = edges[:-1], edges[1:]
    nn = np.where(n == 0, 1, n)
    # int over [t1, t2] and its mirror of cos(n th) a dth
    circ = np.where(n == 0, 2.0 * (t2 - t1)[:, None],
                    2.0 * (np.sin(np.outer(t2, n)) - np.sin(np.outer(t1, n))) / nn) * a
    offset = 0.5 * (tire.width - tire.contact_width)
    xe = offset + np.linspace(0.0, tire.contact_width, axial_strips + 1)
    x1, x2 = xe[:-1], xe[1:]
    ll = np.where(lam == 0, 1.0, lam)
    if b.sliding:                                       # w ~ cos(l x)
        ax = np.where(lam == 0, (x2 - x1)[:, None],
                      (np.sin(np.outer(x2, lam)) - np.sin(np.outer(x1, lam))) / ll)
    else:                                               # w ~ sin(l x)
        ax = (np.cos(np.outer(x1, lam)) - np.cos(np.outer(x2, lam))) / ll
    G = (circ[:, None, :] * ax[None, :, :] * b.W[cos]).reshape(-1, cos.size)
    area = np.outer(2.0 * (t2 - t1) * a, x2 - x1).ravel()
    F = (G / b.stiffness[cos]) @ G.T                    # inward q -> -(mean w) A
    chol = linalg.cholesky(F, lower=True)
    # element means of 1 / cos th (exact) and of cos th (the vertical share)
    sec = (np.log(1.0 / np.cos(t2) + np.tan(t2))
           - np.log(1.0 / np.cos(t1) + np.tan(t1))) / (t2 - t1)
    cos_mean = np.repeat((np.sin(t2) - np.sin(t1)) / (t2 - t1), axial_strips)

    def d_mean(h):
        return np.repeat((a - h) * sec - a, axial_strips)

    def solve(h):
        rhs = -area * d_mean(h)
        q, _ = optimize.nnls(chol.T, linalg.solve_triangular(chol, rhs, lower=True),
                             maxiter=50 * rhs.size)
        return q

    def load(q):
        return float(np.sum(q * area * cos_mean))

    W = config.contact.static_load
    h = optimize.brentq(lambda h: load(solve(h)) - W, 1e-4,
                        0.5 * (a - tire.rim_radius), xtol=1e-10)
    q = solve(h)
    gap = (F @ q + area * d_mean(h)) / area             # element-mean clearance [m]
    loaded = q.reshape(-1, axial_strips).max(axis=1) > 0.0
    end = float(np.degrees(t2[np.flatnonzero(loaded).max()]))
    dh = 1e-5
    k = (load(solve(h + dh)) - load(solve(h - dh))) / (2.0 * dh)
    return {'depth_m': float(h), 'load_n': load(q), 'contact_end_deg': end,
            'patch_length_m': float(2.0 * (a - h) * np.tan(np.radians(end))),
            'stiffness_n_per_m': float(k),
            'max_penetration_m': float(max(0.0, -gap.min())),
            'complementarity_j': float(np.sum(q * area * np.abs(gap))),
            'peak_pressure_pa': float(q.max()), 'elements': int(q.size)}


def group_error(H: NDArray, H_ref: NDArray) -> float:
    """
    Return the largest error of H against H_ref relative to its channel group's scale.

    H and H_ref: (frequencies, 6 outputs, inputs). The scale of an (output, input) pair
    is the largest ``|H_ref|`` over the band and over the outputs of its group (forces,
    moments) for that input, so that a structurally zero channel is judged against the
    forces or moments beside it.
    """
    sc = np.abs(H_ref).max(axis=0)
    group = np.zeros_like(sc)
    group[:3] = sc[:3].max(axis=0)
    group[3:] = sc[3:].max(axis=0)
    return float(np.max(np.abs(H - H_ref).max(axis=0) / np.maximum(group, 1e-300)))


def speed_time_domain_errors(config: ModelConfig, kmh: float,
                             freq_hz: NDArray = None) -> Dict[str, float]:
    """
    Return the time domain's FRF errors at a speed (``docs/time-domain.md`` 4b).

    At ``kmh`` on the controls of ``config``, over ``freq_hz`` (default 10-500 Hz,
    0.25 Hz), shares of the channel-group scale (:func:`group_error`):
    ``family_vs_complex`` and ``own_vs_complex``: the variant as the factory builds it
    (the standing tire's basis, ``rolling.SpeedFamily``, reduced as the node reduces it)
    and each speed's own undamped basis (``from_system(..., basis_fmax_hz)``), against
    the frequency-domain model with the loss factors as complex stiffness;
    ``family_vs_viscous``: the same variant against the per-frequency solve of its own
    damping model (``SpeedForm.viscous_at_speed``).
    """
    from tirecav_core.rolling import SpeedFamily, SpeedForm
    from tirecav_core.statespace import ModalStateSpace
    from tirecav_core.variants import SILENT_RTOL
    f = np.arange(10.0, 500.0, 0.25) if freq_hz is None else np.asarray(freq_hz, float)
    fmax = float(config.values['reduction.fmax_hz'])
    cfg = config.with_values({'rolling.speed': kmh / 3.6})
    system = build_model(cfg).system
    H_complex = system.frf(f)
    form = SpeedForm.build(config, 'deformed')
    family = SpeedFamily(form, fmax).at_speed(kmh / 3.6).reduce(fmax, rtol=SILENT_RTOL)
    own = ModalStateSpace.from_system(system, basis_fmax_hz=fmax).reduce(
        fmax, rtol=SILENT_RTOL)
    H_family = family.frf(f)
    return {'speed_kmh': float(kmh),
            'family_vs_complex': group_error(H_family, H_complex),
            'own_vs_complex': group_error(own.frf(f), H_complex),
            'family_vs_viscous': group_error(
                H_family, form.viscous_at_speed(kmh / 3.6).frf(f))}


def membrane_patch_figures(config: ModelConfig,
                           measured_length_m: Sequence[float] = (0.100, 0.170)
                           ) -> Dict[str, float]:
    """
    Return the tension-on-foundation figures of the patch (docs/validation.md).

    A membrane of tension ``T = p a`` on a radial foundation k_r leaves a flat road
    tangentially at the half-length c where ``h = c^2 / (2 a) + c lambda / a``,
    ``lambda = sqrt(T / k_r)``. From the model's static contact (depth h, patch length
    2c): ``lambda_m`` and ``foundation_n_per_m3`` (``T / lambda^2``) that law asks for;
    ``n2_hz``, the band's m = 0, n = 2 radial mode (the largest |W| of that order), and
    ``n2_foundation_n_per_m3``, ``rho t omega^2 (1 + 1/n^2) - (n^2 - 1) T / a^2`` at it
    (the foundation a ring of tension T moving inextensionally at that frequency has);
    ``tension_n_per_m``; ``measured_mean_over_inflation``: the load over ``L x`` the
    tread width for the measured lengths, in units of the inflation pressure.
    """
    from tirecav_core.model import _structure
    from tirecav_core.structure import Structure
    t = config.tire
    _, c = _structure(t, config.model, config.contact)
    a, h, p = t.outer_radius, c.static_depth, t.inflation_pressure
    T = p * a
    half = 0.5 * c.patch_length
    lam = a * (h - half ** 2 / (2.0 * a)) / half
    b = Structure(t, config.model, static_sets=True, static_orders=(4, 40)).basis
    n = 2
    sel = np.flatnonzero((b.m == 0) & (b.n == n) & (b.family == 0))
    i = sel[np.argmax(np.abs(b.W[sel]))]
    w = 2.0 * np.pi * float(b.freq_hz[i])
    width = c.patch.x_weights.sum()
    W = float(c.contact_force[2])
    return {'tension_n_per_m': T, 'depth_m': h, 'half_length_m': half, 'lambda_m': lam,
            'foundation_n_per_m3': T / lam ** 2, 'n2_hz': w / (2.0 * np.pi),
            'n2_foundation_n_per_m3': (t.density * t.thickness * w ** 2 * (1.0 + 1.0 / n ** 2)
                                       - (n ** 2 - 1) * T / a ** 2),
            'measured_mean_over_inflation': [W / (L * width) / p
                                             for L in measured_length_m]}


def residualized_remainder(system, fmax_hz: float, freq_hz: NDArray) -> NDArray:
    """
    Return the summed dynamic remainder of the modes ``undamped_basis`` residualizes.

    Independent of the basis path's code: from the undamped modal data
    (``statespace.ModalProjection``), mode j's response ``Cz_j (Bv_j + i w Bz_j) /
    (Om_j^2 - w^2)`` minus its static part ``Cz_j Bv_j / Om_j^2`` (what residualizing it
    keeps), in magnitude, summed over the residualized modes: shape
    ``(n_freq, n_out, n_in)`` (``docs/time-domain.md`` 4a).
    """
    from tirecav_core.statespace import ModalProjection, undamped_basis
    p = ModalProjection.of(system)
    Bz = -p.gamma @ p.g2
    Bv = p.bm - p.w2[:, None] * p.g2 - p.gamma @ Bz
    d = ~undamped_basis(system, fmax_hz).kept
    w = 2.0 * np.pi * np.asarray(freq_hz, dtype=float)[:, None]
    w2 = p.w2[d][None, :]
    gap = np.abs(w2 - w * w)
    static_part = w * w / (w2 * gap)                   # |1/(Om^2 - w^2) - 1/Om^2|
    rate_part = w / gap
    Cz = np.abs(p.Cz[:, d])
    return (np.einsum('oj,fj,ji->foi', Cz, static_part, np.abs(Bv[d]))
            + np.einsum('oj,fj,ji->foi', Cz, rate_part, np.abs(Bz[d])))


def tube_basis_errors(config: ModelConfig, cases=((0.0, False), (105.0, False),
                                                  (15.0, False), (15.0, True)),
                      freq_hz: NDArray = None) -> List[dict]:
    """
    Return the undamped-mode basis's errors on the tire with tubes (``time-domain.md`` 4a).

    Per ``(wheel angle [deg], acoustic damping)``, over ``freq_hz`` (default 10-500 Hz,
    1 Hz), shares of the channel-group scale (:func:`group_error`) against the complete
    exact decomposition: ``basis`` (the basis path), ``bound`` (the summed remainder of
    the residualized modes, :func:`residualized_remainder`), ``basis_reduced`` and
    ``exact_reduced`` (both after the factory's ``reduce``); ``eig`` the largest relative
    distance of an exact eigenvalue below 400 Hz to the basis's, and the counts below
    400 Hz of both.
    """
    from tirecav_core.statespace import ModalStateSpace
    from tirecav_core.variants import SILENT_RTOL
    f = np.arange(10.0, 501.0, 1.0) if freq_hz is None else np.asarray(freq_hz, float)
    cfg = config.with_values({'controls.secondary_cavities.enabled': True})
    fmax = float(cfg.values['reduction.fmax_hz'])
    out = []
    for angle_deg, damping in cases:
        system = build_model(cfg.with_values({'controls.acoustic_damping.enabled': damping}),
                             wheel_angle_rad=np.deg2rad(angle_deg)).system
        complete = ModalStateSpace.from_system(system)
        basis = ModalStateSpace.from_system(system, basis_fmax_hz=fmax)
        H = complete.frf(f)
        low = complete.lam[np.abs(complete.lam) < 2 * np.pi * 400.0]
        near = np.min(np.abs(low[:, None] - basis.lam[None, :]), axis=1)
        out.append({
            'angle_deg': float(angle_deg), 'damping': bool(damping),
            'coordinates': int(system.n_states),
            'basis': group_error(basis.frf(f), H),
            'bound': group_error(H + residualized_remainder(system, fmax, f), H),
            'basis_reduced': group_error(basis.reduce(fmax, rtol=SILENT_RTOL).frf(f), H),
            'exact_reduced': group_error(complete.reduce(fmax, rtol=SILENT_RTOL).frf(f), H),
            'eig': float(np.max(near / np.abs(low))), 'modes_below_400_hz': int(low.size),
            'basis_modes_below_400_hz': int(np.sum(np.abs(basis.lam) < 2 * np.pi * 400.0))})
    return out


def speed_family_response_errors(family, kmh: float, half_step_kmh: float = 2.5,
                                 freq_hz: NDArray = None) -> Dict[str, float]:
    """
    Return the standing tire's basis at a speed against the exact decomposition, on the FRF.

    ``family``: a ``rolling.SpeedFamily``. Over ``freq_hz`` (default 10-500 Hz, 0.5 Hz),
    every input and output, as shares of the channel-group scale (:func:`group_error`):
    ``family_vs_exact``, the family at ``kmh`` against the exact (complete)
    decomposition of the system assembled there; ``half_step_down`` and ``half_step_up``,
    the family at ``kmh`` -+ ``half_step_kmh`` against itself at ``kmh``: the speed
    grid's own error in the response (``docs/time-domain.md`` 4b).
    """
    from tirecav_core.statespace import ModalStateSpace
    f = np.arange(10.0, 500.0, 0.5) if freq_hz is None else np.asarray(freq_hz, float)
    v, half = kmh / 3.6, half_step_kmh / 3.6
    H = family.at_speed(v).frf(f)
    exact = ModalStateSpace.from_system(family.form.at_speed(v, prune=False)).frf(f)
    return {'speed_kmh': float(kmh), 'family_vs_exact': group_error(H, exact),
            'half_step_down': group_error(family.at_speed(v - half).frf(f), H),
            'half_step_up': group_error(family.at_speed(v + half).frf(f), H)}


def speed_family_errors(family, kmh: float, half_step_kmh: float = 2.5,
                        fmax_hz: float = 500.0, reference=None) -> List[dict]:
    """
    Return the standing tire's basis at a speed against the exact decomposition, by mode.

    ``family``: a ``rolling.SpeedFamily``. Per mode of the exact (complete) decomposition
    of the system assembled at ``kmh`` below ``fmax_hz``: its frequency [Hz], ``error``
    (distance to the family's nearest frequency, relative) and ``shift`` (that family
    mode's frequency change over half a speed step either way, the larger, by nearest
    frequency; relative): the speed grid's own error in that mode
    (``docs/time-domain.md`` 4b). ``reference``: another ``SpeedFamily`` to take the
    reference modes from instead (the same family with every mode kept isolates the
    basis's truncation from the loss mapping, ``docs/validation.md``).
    """
    from tirecav_core.statespace import ModalStateSpace
    v, half = kmh / 3.6, half_step_kmh / 3.6

    def positive(lam):
        return lam.imag[lam.imag > 0.0]
    fam = positive(family.at_speed(v).lam)
    moved = [positive(family.at_speed(v + dv).lam) for dv in (-half, half)]
    exact = positive(reference.at_speed(v).lam if reference is not None else
                     ModalStateSpace.from_system(family.form.at_speed(v, prune=False)).lam)
    out = []
    for x in exact[exact < 2.0 * np.pi * fmax_hz]:
        j = int(np.argmin(np.abs(fam - x)))
        shift = max(float(np.min(np.abs(m - fam[j]))) for m in moved)
        out.append({'freq_hz': float(x / (2.0 * np.pi)), 'error': float(abs(fam[j] - x) / x),
                    'shift': shift / float(x)})
    return out
