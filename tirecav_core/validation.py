"""
The seed's Chapter 2-3 results, recomputed.

Every quantitative claim of the seed is set beside the computed value (used by
``tirecav report``; pure numpy).
"""

from __future__ import annotations

from typing import Dict, List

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
    from scipy.optimize import minimize_scalar
    f = np.linspace(f010_hz * (1 - span), f010_hz * (1 + span), 3001)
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
    out = {}
    for tag, cfg in (('vacuo', config.replace(cavity__enabled=False)), ('coupled', config)):
        model = build_model(cfg, case, prune=False)
        st = model.structure
        b = st.dynamic_load(st.point_force(x, th))
        n = model.system.n_states
        force = np.zeros((n, 1))
        force[:st.n_dynamic, 0] = b
        read = np.zeros((1, n))
        read[0, :st.n_dynamic] = b
        H = model.system.transfer(freq_hz, force, read)[:, 0, 0]
        out[tag] = np.abs((2 * np.pi * freq_hz) ** 2 * H)
    return out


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
