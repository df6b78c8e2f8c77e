"""
FRF exchange files of ``tirecav frf``: Universal File Format dataset 58 and MATLAB.

UFF dataset 58 ("function at nodal DOF") is the exchange format of modal and NVH tools.
:func:`write_uff` writes one record per output channel and input through ``pyuff``:
function type 4 (frequency response function), response node 1 (the spindle point) in
directions 1-6 (x, y, z, rotation about x, y, z of the wheel frame), reference node
:data:`REFERENCE_NODES` of the input in direction :data:`REFERENCE_DIRS` (3, z: the
vertical road, hub and the radial point force; 1, x: the fore-aft hub), complex double
ordinates. The units are carried both as labels
(``N``, ``N m``; ``N``, ``m``; ``Hz``) and as the dataset's specific data types and unit
exponents (record 8 to 10: reaction force over excitation force or displacement, length
exponent 1 for the moments).

The dataset's fixed format limits what an ASCII file holds: the ordinates are written
with 12 significant digits (field E20.11) and the abscissa with 6 (E13.5), whether the
grid is even (minimum and increment) or uneven (one abscissa per value).

:func:`write_mat` writes a MATLAB 5 file (``scipy.io.savemat``) with ``freq_hz`` (n_f),
``H`` (n_f x 6 x n_in, complex double), the names of the outputs and inputs and their
units as character arrays, the case and whether the cavity is modelled.
"""

from typing import Dict, Sequence

import numpy as np

from tirecav_core.assembly import WRENCH
from tirecav_core.errors import InputError
from tirecav_ros.cli.common import ensure_parent

#: Unit of each input of the model.
INPUT_UNITS = {'force': 'N', 'road': 'm', 'hub': 'm', 'hub-x': 'm', 'road-slope': 'rad'}
#: Reference node of each input in the UFF records.
REFERENCE_NODES = {'force': 2, 'road': 3, 'hub': 4, 'hub-x': 4, 'road-slope': 3}
#: Direction of each input in the UFF records (1 = x, 3 = z of the wheel frame, 5 = the
#: rotation about y: the road plane's slope).
REFERENCE_DIRS = {'force': 3, 'road': 3, 'hub': 3, 'hub-x': 1, 'road-slope': 5}
#: Response node of the spindle point in the UFF records.
SPINDLE_NODE = 1
#: UFF specific data types (dataset 58, records 8-10).
UFF_FREQUENCY, UFF_DISPLACEMENT, UFF_REACTION_FORCE, UFF_EXCITATION_FORCE = 18, 8, 9, 13
#: UFF function type of a frequency response function (dataset 58, record 6).
UFF_FRF = 4


def output_unit(output: str) -> str:
    """Return the unit of a wrench component: ``N`` for forces, ``N m`` for moments."""
    return 'N' if output.startswith('f') else 'N m'


def _even(freq_hz: np.ndarray) -> bool:
    if freq_hz.size < 2:
        return True
    step = np.diff(freq_hz)
    return bool(step[0] > 0 and np.allclose(step, step[0], rtol=1e-9, atol=0.0))


def write_uff(path: str, freq_hz: np.ndarray, H: np.ndarray, inputs: Sequence[str],
              case: str, cavity: bool) -> int:
    """
    Write the FRFs as UFF dataset 58 records; return the number of records.

    Parameters
    ----------
    path : str
        File to create (replaced if it exists).
    freq_hz : ndarray, shape (n_f,)
        Frequencies [Hz], increasing or as given.
    H : ndarray, shape (n_f, 6, n_in)
        Spindle wrench per unit input [N/N, N m/N, N/m, N m/m], outputs in
        :data:`~tirecav_core.assembly.WRENCH` order.
    inputs : sequence of str
        Names of the inputs (keys of :data:`INPUT_UNITS`).
    case : str
        ``free`` or ``deformed``.
    cavity : bool
        Whether the air cavity is modelled.

    """
    import pyuff

    freq_hz = np.asarray(freq_hz, dtype=float)
    even = _even(freq_hz)
    if freq_hz.size == 1:
        # pyuff takes the increment from the first two abscissae even for one value: an
        # even record of one point with a nominal increment of 1 Hz.
        x = np.array([freq_hz[0], freq_hz[0] + 1.0])
    else:
        x = freq_hz
    ensure_parent(path)
    try:
        records = []
        for k, name in enumerate(inputs):
            unit = INPUT_UNITS[name]
            for i, out in enumerate(WRENCH):
                record = pyuff.prepare_58(
                    binary=0, id1=f'tirecav frf: {out} per {name}',
                    id2=f'{case} tire, {"coupled cavity" if cavity else "in vacuo"}',
                    id3=f'spindle {out} [{output_unit(out)}] per {name} [{unit}]',
                    id4='NONE', id5='NONE', func_type=UFF_FRF, ver_num=0,
                    load_case_id=0, rsp_ent_name='spindle', rsp_node=SPINDLE_NODE,
                    rsp_dir=i + 1, ref_ent_name=name, ref_node=REFERENCE_NODES[name],
                    ref_dir=REFERENCE_DIRS[name], abscissa_spacing=1 if even else 0,
                    abscissa_spec_data_type=UFF_FREQUENCY, abscissa_axis_units_lab='Hz',
                    ordinate_spec_data_type=UFF_REACTION_FORCE,
                    ordinate_len_unit_exp=0 if i < 3 else 1, ordinate_force_unit_exp=1,
                    ordinate_axis_units_lab=output_unit(out),
                    orddenom_spec_data_type=(UFF_EXCITATION_FORCE if unit == 'N'
                                             else UFF_DISPLACEMENT),
                    orddenom_len_unit_exp=1 if unit == 'm' else 0,
                    orddenom_force_unit_exp=1 if unit == 'N' else 0,
                    orddenom_axis_units_lab=unit,
                    data=np.ascontiguousarray(H[:, i, k], dtype=complex), x=x)
                record['ordinate_axis_lab'] = out
                record['orddenom_axis_lab'] = name
                record['abscissa_axis_lab'] = 'frequency'
                records.append(record)
        pyuff.UFF(path).write_sets(records, mode='overwrite')
    except OSError as exc:
        raise InputError(f'--uff: cannot write {path}: {exc.strerror}') from None
    return len(records)


def write_mat(path: str, freq_hz: np.ndarray, H: np.ndarray, inputs: Sequence[str],
              case: str, cavity: bool) -> Dict[str, object]:
    """
    Write the FRFs as a MATLAB 5 file; return what was saved.

    Parameters are those of :func:`write_uff`. The variables: ``freq_hz`` (n_f x 1),
    ``H`` (n_f x 6 x n_in, complex), ``outputs`` and ``inputs`` (names),
    ``output_units`` and ``input_units``, ``case``, ``cavity`` (0 or 1).
    """
    from scipy.io import savemat

    data = {'freq_hz': np.asarray(freq_hz, dtype=float).reshape(-1, 1),
            'H': np.asarray(H, dtype=complex),
            'outputs': np.array(WRENCH, dtype=object),
            'output_units': np.array([output_unit(o) for o in WRENCH], dtype=object),
            'inputs': np.array(list(inputs), dtype=object),
            'input_units': np.array([INPUT_UNITS[n] for n in inputs], dtype=object),
            'case': case, 'cavity': int(bool(cavity)),
            'description': 'spindle wrench per unit input, e^{+i w t} convention'}
    ensure_parent(path)
    try:
        savemat(path, data, do_compression=False, oned_as='column')
    except OSError as exc:
        raise InputError(f'--mat: cannot write {path}: {exc.strerror}') from None
    return data
