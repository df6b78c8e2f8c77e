r"""
Measured road profiles from the text files profilometers write (``tirecav import-csv``).

What is read, and how it is decided (docs/roads-and-bags.md, "Measured profiles"):

- **Encoding**: ``--encoding`` (default UTF-8); a UTF-8 byte-order mark is dropped. A file
  that does not decode is refused with the hint to name its encoding (``latin-1``).
- **Fields**: separated by ``;``, tab, ``,`` or runs of white space; **decimal mark**
  ``.`` or ``,``. Unless given (``--delimiter``, ``--decimal``), both are detected from the
  first data rows: the first separator of ``; \t , space`` that splits every one of them
  into the same number (>= 2) of numeric fields with ``.`` decimals, else with ``,``.
- **Header**: lines starting with ``#`` and blank lines are skipped; one row of text may
  precede the data and names the columns.
- **Columns**: ``--x-column`` / ``--z-column`` by header name or 1-based index; by default
  the two columns of a two-column file, else the columns whose names say what they are
  (``distance``/``dist``/``s``/``x``/``station`` or ``time``/``t``; ``elevation``/
  ``z``/``height``/``profile``): refused when that is not unique.
- **Units**: from the header (``z_mm``, ``z [mm]``, ``height (um)``, ``distance_km``,
  ``t [ms]``) or the unit options; a header unit that contradicts an option is refused,
  and so is an elevation column whose unit is stated nowhere (millimetres read as metres
  make a 20 m road). Distance defaults to m and time to s.
- **Checks** (warnings, the import goes on): elevation steps or ranges no road has, and a
  profile whose content ends below the cavity band (about 200-240 Hz), which needs road
  input up to there: a distance profile at spacing dx driven at V holds content up to
  V / (2 dx) [Hz].
"""

from __future__ import annotations

import csv
import math
import re
from typing import List, NamedTuple, Optional, Sequence, Tuple

import numpy as np

from tirecav_core.errors import InputError, ParameterError
from tirecav_core.road import RoadProfile

LENGTH_UNITS = {'m': 1.0, 'km': 1e3, 'mm': 1e-3, 'um': 1e-6}
TIME_UNITS = {'s': 1.0, 'ms': 1e-3}
_UNIT_ALIASES = {'µm': 'um', 'μm': 'um', 'micron': 'um', 'microns': 'um', 'sec': 's'}
_X_NAMES = {'distance': ('distance', 'dist', 's', 'x', 'station', 'position', 'chainage'),
            'time': ('time', 't')}
_Z_NAMES = ('elevation', 'z', 'height', 'h', 'profile', 'elev')
_DELIMITERS = {'comma': ',', 'semicolon': ';', 'tab': '\t', 'space': None}
_DETECT = (';', '\t', ',', None)
_SAMPLE_ROWS = 20

#: Upper edge of the cavity band [Hz] (docs/cavity.md: about 200-240 Hz for passenger
#: tires); a profile should hold road content up to here.
CAVITY_BAND_TOP_HZ = 240.0
#: Largest elevation step between neighbouring samples a road plausibly has [m]: a kerb
#: (about 0.1-0.15 m). Steps beyond it mean another unit (mm read as m) or a glitch.
MAX_STEP_M = 0.15
#: Largest elevation range a profile plausibly spans [m]: more than grade changes over a
#: long measured run; beyond it the unit is the likelier explanation.
MAX_RANGE_M = 50.0


class CsvProfile(NamedTuple):
    """A profile read from a file, with what was decided and what looks wrong."""

    profile: RoadProfile
    delimiter: str
    decimal: str
    columns: Tuple[str, str]
    units: Tuple[str, str]
    warnings: List[str]


def _split_name(name: str) -> Tuple[str, Optional[str]]:
    """Return ``(base name, unit)`` of a header field (unit None if it states none)."""
    text = name.strip().strip('"').strip()
    m = re.fullmatch(r'(.*?)\s*[\[(]\s*([^\])]+?)\s*[\])]\s*', text)
    if m:
        unit = _UNIT_ALIASES.get(m.group(2).lower(), m.group(2).lower())
        return m.group(1).strip().lower(), unit
    m = re.fullmatch(r'(.*?)[_ /]([A-Za-zµμ]+)', text)
    if m:
        unit = _UNIT_ALIASES.get(m.group(2).lower(), m.group(2).lower())
        if unit in LENGTH_UNITS or unit in TIME_UNITS:
            return m.group(1).strip().lower(), unit
    return text.lower(), None


def _number(text: str, decimal: str) -> float:
    t = text.strip().strip('"').strip()
    if decimal == ',':
        if '.' in t:
            raise ValueError(t)
        t = t.replace(',', '.')
    return float(t)


def _fields(line: str, delimiter: Optional[str]) -> List[str]:
    if delimiter is None:
        return line.split()
    return next(csv.reader([line], delimiter=delimiter))


def _numeric_row(fields: Sequence[str], decimal: str) -> bool:
    try:
        for f in fields:
            _number(f, decimal)
    except ValueError:
        return False
    return True


def _detect(rows: List[str], delimiter: Optional[str], decimal: Optional[str]
            ) -> Tuple[Optional[str], str]:
    """
    Return the delimiter and decimal mark that read the most leading sample rows.

    A candidate reads a row when it splits it into the first row's number (>= 2) of
    numeric fields. The candidate that reads the longest run of rows from the first
    wins (ties: ``.`` before ``,``, then in the order of :data:`_DETECT`), so a bad row
    further down is reported by its line rather than spoiling the detection.
    """
    delims = _DETECT if delimiter == 'auto' else (delimiter,)
    decimals = ('.', ',') if decimal is None else (decimal,)
    best, choice = 0, (None, '')
    for dec in decimals:
        for d in delims:
            if d == ',' and dec == ',':
                continue
            run = 0
            width = None
            for r in rows:
                f = _fields(r, d)
                if len(f) < 2 or (width is not None and len(f) != width) or \
                        not _numeric_row(f, dec):
                    break
                width = len(f)
                run += 1
            if run > best:
                best, choice = run, (d, dec)
    return choice


def _pick(header: Optional[List[str]], width: int, given: Optional[str],
          candidates: Sequence[str], what: str, option: str) -> int:
    """Return the 0-based index of a column chosen by name, index or header names."""
    names = [_split_name(h)[0] for h in header] if header else []
    if given is not None:
        text = str(given).strip()
        if text.isdigit():
            k = int(text) - 1
            if not 0 <= k < width:
                raise ParameterError(option, f'column {text} does not exist (the file has '
                                     f'{width} columns; indices start at 1)')
            return k
        exact = [i for i, h in enumerate(header or []) if h.strip().lower() == text.lower()]
        base = [i for i, n in enumerate(names) if n == text.lower()]
        hits = exact or base
        if len(hits) != 1:
            have = ', '.join(header) if header else 'no header row'
            raise ParameterError(option, f'no single column named {text!r} ({have})')
        return hits[0]
    if width == 2:
        return 0 if option == '--x-column' else 1
    hits = [i for i, n in enumerate(names) if n in candidates]
    if len(hits) != 1:
        have = ', '.join(header) if header else 'no header row'
        raise ParameterError(option, f'{width} columns and no single {what} column among '
                             f'them ({have}): choose it with {option} NAME or INDEX')
    return hits[0]


def _unit(header_unit: Optional[str], option: Optional[str], units: dict, what: str,
          option_name: str, default: Optional[str]) -> str:
    if header_unit is not None and header_unit not in units:
        raise InputError(f'{what} column: unit {header_unit!r} in the header is not one of '
                         f'{", ".join(units)}')
    if header_unit and option and header_unit != option:
        raise ParameterError(option_name, f'{option!r} contradicts the header, which says '
                             f'{header_unit!r}')
    unit = header_unit or option or default
    if unit is None:
        raise ParameterError(option_name, f'the unit of the {what} column is stated '
                             f'nowhere (header names such as z_mm, z [mm], z [um]): give '
                             f'{option_name} m, mm or um')
    return unit


def read_profile(path: str, *, kind: str = 'distance', x_column: Optional[str] = None,
                 z_column: Optional[str] = None, delimiter: str = 'auto',
                 decimal: Optional[str] = None, encoding: str = 'utf-8',
                 distance_unit: Optional[str] = None, elevation_unit: Optional[str] = None,
                 time_unit: Optional[str] = None,
                 speed_mps: Optional[float] = None) -> CsvProfile:
    """
    Read a measured road profile from a delimited text file.

    Parameters
    ----------
    path : str
        The file.
    kind : str
        ``distance`` (the x column is a distance; needs ``speed_mps``) or ``time``.
    x_column, z_column : str, optional
        Column name (from the header) or 1-based index.
    delimiter : str
        ``auto``, ``comma``, ``semicolon``, ``tab`` or ``space`` (runs of white space).
    decimal : str, optional
        ``.`` or ``,`` (detected when not given).
    encoding : str
        Text encoding (a UTF-8 BOM is dropped).
    distance_unit, elevation_unit, time_unit : str, optional
        Units when the header does not state them (elevation: required then).
    speed_mps : float, optional
        Travel speed V [m/s].

    Returns
    -------
    CsvProfile
        The profile (times from 0 for distance data) and the warnings.

    Raises
    ------
    InputError, ParameterError
        A file that cannot be read or decoded, rows that are not numbers, columns or
        units that cannot be decided; each names the line or the option.

    """
    if kind not in _X_NAMES:
        raise ParameterError('--columns', f'expected distance or time, got {kind!r}')
    if delimiter != 'auto' and delimiter not in _DELIMITERS:
        raise ParameterError('--delimiter', f'expected auto, {", ".join(_DELIMITERS)}, got '
                             f'{delimiter!r}')
    if decimal not in (None, '.', ','):
        raise ParameterError('--decimal', f"expected '.' or ',', got {decimal!r}")
    delim = 'auto' if delimiter == 'auto' else _DELIMITERS[delimiter]
    if delim == ',' and decimal == ',':
        raise ParameterError('--decimal', "',' cannot be both the separator and the "
                             'decimal mark')
    enc = 'utf-8-sig' if encoding.lower().replace('_', '-') in ('utf-8', 'utf8') else encoding
    try:
        with open(path, encoding=enc, newline='') as f:
            lines = f.read().splitlines()
    except LookupError:
        raise ParameterError('--encoding', f'unknown encoding {encoding!r}') from None
    except UnicodeDecodeError as exc:
        raise InputError(f'{path}: not {encoding} text ({exc.reason} at byte {exc.start}); '
                         'name its encoding with --encoding (e.g. latin-1)') from None
    except OSError as exc:
        raise InputError(f'{path}: cannot read: {exc.strerror}') from None
    if lines and lines[0].startswith('\ufeff'):
        lines[0] = lines[0][1:]
    body = [(i + 1, ln) for i, ln in enumerate(lines)
            if ln.strip() and not ln.lstrip().startswith('#')]
    if len(body) < 2:
        raise InputError(f'{path}: need at least 2 data rows, found {len(body)} lines of '
                         'content')
    # The header is the first content line unless it reads as numbers with the settings
    # detected from the rows after it.
    sample = [ln for _, ln in body[1:1 + _SAMPLE_ROWS]]
    d, dec = _detect(sample, delim, decimal)
    if dec == '':
        raise InputError(f'{path}: line {body[1][0]}: cannot split the rows into numeric '
                         'fields (give --delimiter and --decimal)')
    first = _fields(body[0][1], d)
    header = None if _numeric_row(first, dec) else [f.strip() for f in first]
    rows = body[1:] if header is not None else body
    width = len(header) if header is not None else len(_fields(rows[0][1], d))
    xi = _pick(header, width, x_column, _X_NAMES[kind], kind, '--x-column')
    zi = _pick(header, width, z_column, _Z_NAMES, 'elevation', '--z-column')
    if xi == zi:
        raise ParameterError('--z-column', 'the x and elevation columns are the same column')
    x_units = LENGTH_UNITS if kind == 'distance' else TIME_UNITS
    hx = _split_name(header[xi])[1] if header else None
    hz = _split_name(header[zi])[1] if header else None
    ux = _unit(hx, distance_unit if kind == 'distance' else time_unit, x_units, kind,
               '--distance-unit' if kind == 'distance' else '--time-unit',
               'm' if kind == 'distance' else 's')
    uz = _unit(hz, elevation_unit, LENGTH_UNITS, 'elevation', '--elevation-unit', None)
    xs, zs = [], []
    for line, text in rows:
        fields = _fields(text, d)
        if len(fields) != width:
            raise InputError(f'{path}: line {line}: expected {width} fields, got '
                             f'{len(fields)}')
        try:
            a, b = _number(fields[xi], dec), _number(fields[zi], dec)
        except ValueError:
            raise InputError(f'{path}: line {line}: not a number: {text.strip()!r}') \
                from None
        if not (math.isfinite(a) and math.isfinite(b)):
            raise InputError(f'{path}: line {line}: non-finite value: {text.strip()!r}')
        if xs and a <= xs[-1]:
            raise InputError(f'{path}: line {line}: {kind} {fields[xi].strip()} does not '
                             f'increase (previous row: {xs[-1]:g})')
        xs.append(a)
        zs.append(b)
    x = np.asarray(xs) * x_units[ux]
    z = np.asarray(zs) * LENGTH_UNITS[uz]
    if kind == 'distance':
        if speed_mps is None:
            raise ParameterError('--speed-kmh', 'distance-elevation data need a travel '
                                 'speed')
        prof = RoadProfile(t=(x - x[0]) / speed_mps, z=z, distance=x - x[0],
                           speed_mps=speed_mps)
    else:
        dist = (x - x[0]) * speed_mps if speed_mps is not None else np.zeros_like(x)
        prof = RoadProfile(t=x, z=z, distance=dist, speed_mps=speed_mps or 0.0)
    names = (header[xi] if header else f'column {xi + 1}',
             header[zi] if header else f'column {zi + 1}')
    label = {None: 'space', '\t': 'tab', ',': 'comma', ';': 'semicolon'}[d]
    return CsvProfile(prof, label, dec, names, (ux, uz), profile_warnings(prof))


def profile_warnings(prof: RoadProfile) -> List[str]:
    """
    Return warnings for a profile no road gives or that misses the cavity band.

    See :data:`MAX_STEP_M`, :data:`MAX_RANGE_M` and :data:`CAVITY_BAND_TOP_HZ`.
    """
    out = []
    z = prof.z
    step = float(np.max(np.abs(np.diff(z)))) if z.size > 1 else 0.0
    span = float(np.ptp(z))
    if step > MAX_STEP_M:
        out.append(f'elevation steps of up to {step:.4g} m between neighbouring samples: '
                   f'more than a kerb ({MAX_STEP_M:g} m); check the elevation unit')
    if span > MAX_RANGE_M:
        out.append(f'elevation range {span:.4g} m: more than a road spans '
                   f'({MAX_RANGE_M:g} m); check the elevation unit')
    if prof.t.size > 1:
        dt = float(np.median(np.diff(prof.t)))
        nyquist = 0.5 / dt
        if nyquist < CAVITY_BAND_TOP_HZ:
            extra = ''
            if prof.speed_mps > 0.0:
                dx = prof.speed_mps * dt
                need = prof.speed_mps / (2.0 * CAVITY_BAND_TOP_HZ)
                extra = (f'; at {3.6 * prof.speed_mps:.4g} km/h the spacing {1e3 * dx:.3g} '
                         f'mm would have to be below {1e3 * need:.3g} mm')
            out.append(f'sample rate {1.0 / dt:.4g} Hz: the profile holds nothing above '
                       f'{nyquist:.4g} Hz, so the cavity band (about 200-240 Hz) gets no '
                       f'road input; it needs samples at kHz rates (5 kHz for the node, '
                       f'README){extra}. Resampling (--rate-hz) does not add that content')
    return out
