"""
Published values of the source dissertation used for validation.

L. Molisani, *A Coupled Tire Structure-Acoustic Cavity Model*, Virginia Tech (2004):
Table 2.2 (shell natural frequencies, 0-400 Hz) is shipped as ``data/seed_table_2_2.csv``
(transcribed from the OCR'd text: figures are lost and the table glyphs were read as
digits). Scalar claims of the text are collected in :data:`CLAIMS`.
"""

import csv
import os
from typing import Dict, List

DATA = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'data')

#: Quantitative statements of the seed (value, unit, where).
CLAIMS: Dict[str, tuple] = {
    'patch_boundary_deg': (165.6, 'deg', 'p. 27: theta_p for h_bar = 0.01 m, from the top'),
    'cavity_010_hz': (232.6, 'Hz', 'Ch. 4: the (0,1,0) cavity mode used for tuning'),
    'cavity_measured_hz': (238.0, 'Hz', 'Ch. 3: measured cavity resonance'),
    'quarter_wave_length_m': (0.368, 'm', 'Ch. 4: optimum secondary cavity length'),
    'wavelength_m': (1.475, 'm', 'Ch. 4: acoustic wavelength at the cavity resonance'),
    'radial_variation_010': (0.025, '-', 'Ch. 3: variation of Psi_010 across the radius'),
}


def table_2_2() -> List[dict]:
    """Return seed Table 2.2: rows with ``m``, ``n``, ``freq_hz``, ``type``."""
    with open(os.path.join(DATA, 'seed_table_2_2.csv'), encoding='utf-8') as f:
        rows = [line for line in f if not line.startswith('#')]
    return [{'m': int(r['m']), 'n': int(r['n']), 'freq_hz': float(r['freq_hz']),
             'type': r['type']} for r in csv.DictReader(rows)]


def match_table_2_2(modes) -> List[dict]:
    """
    Pair each Table 2.2 entry with the computed mode of the same (m, n) and type.

    Parameters
    ----------
    modes : ShellModes
        Computed modes (family ``cos`` is used; ``sin`` has the same frequencies).

    Returns
    -------
    list of dict
        Seed row plus ``computed_hz``, ``computed_type``, ``deviation`` (relative).

    """
    types = modes.mode_type
    out = []
    for row in table_2_2():
        best = None
        for i in range(len(modes)):
            if (modes.m[i], modes.n[i], modes.family[i]) != (row['m'], row['n'], 0):
                continue
            if types[i] != row['type']:
                continue
            gap = abs(modes.freq_hz[i] - row['freq_hz'])
            if best is None or gap < abs(modes.freq_hz[best] - row['freq_hz']):
                best = i
        entry = dict(row)
        if best is None:
            entry.update(computed_hz=float('nan'), computed_type='missing',
                         deviation=float('nan'))
        else:
            f = float(modes.freq_hz[best])
            entry.update(computed_hz=f, computed_type=types[best],
                         deviation=(f - row['freq_hz']) / row['freq_hz'])
        out.append(entry)
    return out
