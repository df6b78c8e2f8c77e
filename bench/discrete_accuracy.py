"""
Accuracy of the node's discrete model against the frequency-domain engine, by depth.

Run ``.venv/bin/python bench/discrete_accuracy.py [--fs 10000] [--band 500]``. Default
tire, deformed, both controls on, 10 Hz to ``--band``, viscous equivalent on both sides.
For every channel above 1e-3 of its group's scale (forces, moments) the largest dB and
degree errors are printed
per band of depth below that channel's peak (0 to -20 dB, -20 to -40, -40 to -60, below),
split into:

- reduction: continuous FRF of the reduced model (what the node runs) against the
  complete modal FRF (equal to the engine to 3e-9, ``test_statespace.py``);
- hold: discrete FRF of the reduced model (the Simulator's cubic hold, trapezoidal rule
  above fs / 4) against its own continuous FRF; the first-order hold beside it;
- total: discrete reduced model (cubic hold) against the complete continuous FRF.

Then, for the default tire without controls, the error of |fz / road| of the node's
discrete model against the complete continuous FRF at 60 and 150 Hz, the cavity peak
and 300 Hz, for both holds at 1, 2, 5 and 10 kHz.
"""

import argparse

import numpy as np

from tirecav_core.model import build_model
from tirecav_core.parameters import ModelConfig
from tirecav_core.simulation import HOLD, SILENT_RTOL
from tirecav_core.statespace import ModalStateSpace

BANDS = ((0.0, -20.0), (-20.0, -40.0), (-40.0, -60.0), (-60.0, -400.0))


def by_depth(H, ref, scale, group):
    """Return {band: (max dB error, max degree error)} of H against ref."""
    res = {}
    for o, i in zip(*np.nonzero(scale > 1e-3 * group)):
        depth = 20.0 * np.log10(np.abs(ref[:, o, i]) / scale[o, i])
        ratio = H[:, o, i] / ref[:, o, i]
        db = np.abs(20.0 * np.log10(np.abs(ratio)))
        deg = np.abs(np.degrees(np.angle(ratio)))
        for hi, lo in BANDS:
            sel = (depth <= hi) & (depth > lo)
            if np.any(sel):
                a, b = res.get((hi, lo), (0.0, 0.0))
                res[(hi, lo)] = (max(a, db[sel].max()), max(b, deg[sel].max()))
    return res


def main() -> None:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--fs', type=float, default=10000.0, help='sampling rate [Hz]')
    parser.add_argument('--band', type=float, default=500.0, help='highest frequency [Hz]')
    args = parser.parse_args()
    cfg = ModelConfig.default().with_values({'controls.secondary_cavities.enabled': True,
                                             'controls.acoustic_damping.enabled': True})
    complete = ModalStateSpace.from_system(build_model(cfg).system)
    reduced = complete.reduce(cfg.values['reduction.fmax_hz'])
    f = np.linspace(10.0, args.band, 981)
    dt = 1.0 / args.fs
    H = complete.frf(f)
    scale = np.abs(H).max(axis=0)
    group = np.zeros_like(scale)
    group[:3] = scale[:3].max(axis=0)
    group[3:] = scale[3:].max(axis=0)
    Hr = reduced.frf(f)
    Hd = reduced.discretize(dt, HOLD).frf(f)
    rows = [('reduction', by_depth(Hr, H, scale, group)),
            (f'hold ({HOLD}, the Simulator)', by_depth(Hd, Hr, scale, group)),
            ('hold (first order)', by_depth(reduced.discretize(dt, 'foh').frf(f), Hr, scale,
                                            group)),
            ('total', by_depth(Hd, H, scale, group))]
    print(f'fs = {args.fs:g} Hz, 10-{args.band:g} Hz, {reduced.n_modes} of {complete.n_modes} '
          'modes; '
          'largest error per depth below the channel peak [dB / deg]')
    print('| part | ' + ' | '.join(f'{hi:g} to {lo:g} dB' if lo > -400 else f'below {hi:g} dB'
                                   for hi, lo in BANDS) + ' |')
    print('|---|' + '---|' * len(BANDS))
    for name, res in rows:
        cells = [f'{res[b][0]:.3f} / {res[b][1]:.2f}' if b in res else '-' for b in BANDS]
        print(f'| {name} | ' + ' | '.join(cells) + ' |')
    peak_table()


def peak_table() -> None:
    """Print the |fz / road| errors of the default tire at four frequencies and rates."""
    cfg = ModelConfig.default()
    complete = ModalStateSpace.from_system(build_model(cfg).system)
    reduced = complete.reduce(cfg.values['reduction.fmax_hz'], rtol=SILENT_RTOL)
    fz = list(complete.output_names).index('fz')
    scan = np.linspace(150.0, 300.0, 3001)
    f_cav = float(scan[np.argmax(np.abs(complete.frf(scan)[:, fz, 0]))])
    freqs = [60.0, 150.0, f_cav, 300.0]
    exact = np.abs(complete.frf(freqs)[:, fz, 0])
    print('\ndefault tire, |fz / road| of the model the node runs against the engine [%], '
          f'cavity peak {f_cav:.1f} Hz')
    print('| fs | hold | ' + ' | '.join(f'{x:.1f} Hz' for x in freqs) + ' |')
    print('|---|---|' + '---|' * len(freqs))
    for fs in (1000.0, 2000.0, 5000.0, 10000.0):
        for hold in (HOLD, 'foh'):
            got = np.abs(reduced.discretize(1.0 / fs, hold).frf(freqs)[:, fz, 0])
            cells = [f'{100.0 * (g / e - 1.0):+.2f}' for g, e in zip(got, exact)]
            print(f'| {fs:g} | {hold} | ' + ' | '.join(cells) + ' |')


if __name__ == '__main__':
    main()
