"""
Model parameters: one registry, validated frozen dataclasses, ROS 2 parameters files.

Every parameter has one entry in :data:`REGISTRY` (name, type, default, unit, range,
whether it may change while the node runs). The command line, the parameters files and
the node's parameter descriptors are all generated from it, so a name, a unit or a range
is stated exactly once.

Parameters files use the ROS 2 format::

    spindle_loads:
      ros__parameters:
        tire:
          width: 0.195

Nested keys flatten to dotted names (``tire.width``), as ``rclpy`` does.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
import math
import re
from types import MappingProxyType
from typing import Any, Iterable, Mapping, Optional, Sequence

from tirecav_core.errors import ParameterError

NODE_NAME = 'spindle_loads'
INF = math.inf


@dataclass(frozen=True)
class ParameterSpec:
    """
    Declaration of one parameter.

    Attributes
    ----------
    name : str
        Dotted name, e.g. ``tire.width``.
    kind : str
        One of ``float``, ``int``, ``bool``, ``str``, ``float_list``.
    default : Any
        Default value (Table 2.1 of the seed for the tire).
    unit : str
        SI unit in brackets form used in descriptions, e.g. ``m``; ``-`` if none.
    description : str
        One line of text; the unit is appended.
    low, high : float
        Allowed range for numbers (for lists: of each element).
    low_open, high_open : bool
        Whether the bound itself is excluded.
    choices : tuple of str
        Allowed values of a ``str`` parameter (empty: any).
    runtime : bool
        True if the value may change while the node runs (all others are read-only).

    """

    name: str
    kind: str
    default: Any
    unit: str
    description: str
    low: float = -INF
    high: float = INF
    low_open: bool = False
    high_open: bool = False
    choices: tuple = ()
    runtime: bool = False

    def range_text(self) -> str:
        """Human-readable accepted range, e.g. ``(0, 0.5)``."""
        if self.kind == 'bool':
            return 'true or false'
        if self.kind == 'str':
            return ' | '.join(self.choices) if self.choices else 'any text'
        lo = '(' if self.low_open else '['
        hi = ')' if self.high_open else ']'
        text = f'{lo}{_fmt(self.low)}, {_fmt(self.high)}{hi}'
        if self.kind == 'float_list':
            text = 'list of numbers in ' + text
        return text + ('' if self.unit == '-' else f' {self.unit}')

    def validate(self, value: Any) -> Any:
        """
        Return ``value`` converted to this parameter's type, or raise ParameterError.

        Parameters
        ----------
        value : Any
            Candidate value (from YAML, a ``-p`` override or a parameter service).

        """
        if self.kind == 'bool':
            if isinstance(value, bool):
                return value
            raise ParameterError(self.name, f'expected true or false, got {value!r}')
        if self.kind == 'str':
            if not isinstance(value, str):
                raise ParameterError(self.name, f'expected text, got {value!r}')
            if self.choices and value not in self.choices:
                raise ParameterError(
                    self.name, f'expected one of {self.range_text()}, got {value!r}')
            return value
        if self.kind == 'float_list':
            if isinstance(value, (str, bytes)) or not isinstance(value, Iterable):
                raise ParameterError(self.name, f'expected a list of numbers, got {value!r}')
            return tuple(self._number(v, float) for v in value)
        return self._number(value, float if self.kind == 'float' else int)

    def _number(self, value: Any, typ: type) -> Any:
        if isinstance(value, str) and _NUMBER.fullmatch(value.strip()):
            # YAML 1.1 (PyYAML) reads '75.0e6' as text; ROS 2 reads it as a double.
            value = float(value)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(
                self.name, f'expected a number in {self.range_text()}, got {value!r}')
        if typ is int and not float(value).is_integer():
            raise ParameterError(self.name, f'expected a whole number, got {value!r}')
        x = typ(value)
        if not math.isfinite(x):
            raise ParameterError(
                self.name, f'expected a finite number in {self.range_text()}, got {value!r}')
        below = x <= self.low if self.low_open else x < self.low
        above = x >= self.high if self.high_open else x > self.high
        if below or above:
            raise ParameterError(
                self.name, f'out of range: expected {self.range_text()}, got {value!r}')
        return x


_NUMBER = re.compile(r'[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?')


def _fmt(x: float) -> str:
    if x == INF:
        return 'inf'
    if x == -INF:
        return '-inf'
    return f'{x:g}'


def _p(name: str, kind: str, default: Any, unit: str, description: str, **kw: Any):
    return ParameterSpec(name, kind, default, unit, description, **kw)


_POS = {'low': 0.0, 'low_open': True}

#: Every parameter of the model and the node, in file order.
REGISTRY: Mapping[str, ParameterSpec] = MappingProxyType({s.name: s for s in [
    # Tire geometry and material: seed Table 2.1 (195/65 R15).
    _p('tire.width', 'float', 0.195, 'm', 'Tread band width L_T', high=2.0, **_POS),
    _p('tire.tread_width', 'float', 0.15, 'm',
       'Width of the tread that touches the road, centred on the band (0: the whole band '
       'width tire.width)', low=0.0, high=2.0),
    _p('tire.outer_radius', 'float', 0.318, 'm', 'Tread band (shell) radius a',
       high=2.0, **_POS),
    _p('tire.rim_radius', 'float', 0.191, 'm', 'Rim radius b (inner cavity wall)',
       high=2.0, **_POS),
    _p('tire.thickness', 'float', 0.015, 'm', 'Shell thickness h', high=0.5, **_POS),
    _p('tire.spindle_offset', 'float', 0.05, 'm',
       'Axial distance d from the inboard bead to the spindle point', low=0.0, high=2.0),
    _p('tire.youngs_modulus', 'float', 40.0e6, 'Pa', "Shell Young's modulus E",
       high=1e12, **_POS),
    _p('tire.bending_modulus', 'float', 5.0e6, 'Pa',
       'Bending modulus E_b of the band, D = E_b h^3 / (12 (1 - nu^2)): a belted band is '
       'far softer in bending than in its plane (0: E, the isotropic shell)', low=0.0,
       high=1e12),
    _p('tire.density', 'float', 1350.0, 'kg/m^3', 'Shell density', high=1e5, **_POS),
    _p('tire.loss_factor', 'float', 0.03, '-', 'Structural loss factor eta (E(1+i eta))',
       low=0.0, high=1.0, high_open=True),
    _p('tire.poisson_ratio', 'float', 0.4, '-', 'Poisson ratio nu', low=0.0, high=0.5,
       low_open=True, high_open=True),
    _p('tire.inflation_pressure', 'float', 2.2e5, 'Pa',
       'Inflation (gauge) pressure: band prestress, sidewall stiffness, gas density',
       low=0.0, high=2e6),
    # Sidewalls (docs/model.md 7): an elastic foundation between the band and the rim.
    _p('tire.sidewall.model', 'str', 'membrane', '-',
       'Sidewalls: none (band pinned at the beads, the seed) or membrane (pressurised '
       'sidewalls as a foundation, band edges free to move)',
       choices=('none', 'membrane')),
    _p('tire.sidewall.bulge', 'float', 0.0375, 'm',
       'Axial bulge of each sidewall arc beyond the bead-to-belt chord', high=0.5, **_POS),
    _p('tire.sidewall.radial_stiffness', 'float', 1.0e5, 'N/m^2',
       'Material radial stiffness of both sidewalls per unit circumference', low=0.0,
       high=1e10),
    _p('tire.sidewall.tangential_stiffness', 'float', 2.0e4, 'N/m^2',
       'Material tangential stiffness of both sidewalls per unit circumference', low=0.0,
       high=1e10),
    # Cavity gas.
    _p('cavity.enabled', 'bool', True, '-',
       'Couple the air cavity (false: in vacuo tire)', runtime=True),
    _p('cavity.speed_of_sound', 'float', 0.0, 'm/s',
       'Speed of sound of the cavity gas (0: from cavity.temperature)', low=0.0,
       high=5000.0),
    _p('cavity.density', 'float', 0.0, 'kg/m^3',
       'Density of the cavity gas (0: from cavity.temperature and tire.inflation_pressure)',
       low=0.0, high=1000.0),
    _p('cavity.temperature', 'float', 293.15, 'K', 'Temperature of the cavity gas',
       low=1.0, high=2000.0),
    _p('cavity.outer_radius', 'float', 0.0, 'm',
       'Outer cavity wall (inner liner) radius (0: band inner surface, '
       'tire.outer_radius - tire.thickness / 2)', low=0.0, high=2.0),
    _p('cavity.boundary_layer_losses', 'bool', True, '-',
       'Viscous and thermal boundary-layer losses on the cavity walls (Kirchhoff)'),
    _p('cavity.loaded_geometry', 'bool', True, '-',
       'Deformed tire: the cavity modes see the statically flattened band (split of p = 1)'),
    # Contact patch.
    _p('contact.mode', 'str', 'load', '-',
       'How the static contact is stated: load (contact.static_load) or depth '
       '(contact.static_depth)', choices=('load', 'depth')),
    _p('contact.static_load', 'float', 4000.0, 'N',
       'Static wheel load carried by the patch (contact.mode load)', high=1e6, **_POS),
    _p('contact.static_depth', 'float', 0.01, 'm',
       'Static contact depth h_bar (tread deflection at the patch centre; contact.mode '
       'depth)', **_POS, high=0.5),
    _p('contact.enabled', 'bool', True, '-',
       'Tire on the road (false: free tire driven by the point force)'),
    _p('contact.slope_input', 'bool', False, '-',
       'Deformed tire: take the effective road slope beta as the input road-slope (the '
       'road_slope topic; road features give F_x and M_y); builds the antisymmetric modes '
       'at rest as well, about twice the states'),
    # Point force of the free tire (seed 2.10).
    _p('excitation.axial_fraction', 'float', 0.5, '-',
       'Axial position of the point force as a fraction of the width', low=0.0, high=1.0,
       low_open=True, high_open=True),
    _p('excitation.angle_deg', 'float', 0.0, 'deg',
       'Angle of the point force from the contact-patch centre, about +y',
       low=-360.0, high=360.0),
    # Mode sets.
    _p('model.structure_fmax_hz', 'float', 1800.0, 'Hz',
       'Keep shell modes below this frequency', high=20000.0, **_POS),
    _p('model.max_axial_order', 'int', 9, '-', 'Largest axial order m of shell modes',
       low=1, high=200),
    _p('model.max_circ_order', 'int', 45, '-',
       'Largest circumferential order n of shell modes', low=1, high=200),
    _p('model.residual_axial_order', 'int', 2000, '-',
       'Axial orders summed for the static (residual-flexibility) correction',
       low=1, high=100000),
    _p('model.cavity_fmax_hz', 'float', 1500.0, 'Hz',
       'Keep acoustic cavity modes below this frequency', high=20000.0, **_POS),
    _p('model.cavity_max_circ_order', 'int', 12, '-',
       'Largest circumferential order p of cavity modes', low=0, high=200),
    _p('model.contact_points', 'int', 24, '-',
       'Gauss points across the contact patch (circumferential)', low=2, high=400),
    # Rolling (docs/model.md 11).
    _p('rolling.speed', 'float', 0.0, 'm/s',
       'Forward speed V: the tire turns at V over the effective rolling radius (band and '
       'cavity air in the space-fixed frame; 0: standstill)', low=-100.0, high=100.0),
    # Outputs.
    _p('output.rim_pressure_path', 'bool', True, '-',
       'Add the cavity pressure on the rim to the spindle wrench'),
    _p('output.wheel_side', 'str', 'left', '-',
       'Side of the car: right mirrors the tire across the x-z plane (fy, mx, mz negated)',
       choices=('left', 'right')),
    # Controls (seed Chapter 4).
    _p('controls.secondary_cavities.enabled', 'bool', False, '-',
       'Rim-mounted secondary cavities (tubes with screens) active', runtime=True),
    _p('controls.secondary_cavities.angles_deg', 'float_list', (0.0, 90.0), 'deg',
       'Tube mouth angles th_j0 on the wheel, from the patch centre at wheel angle 0',
       low=-360.0, high=360.0),
    _p('controls.secondary_cavities.axial_fraction', 'float', 0.5, '-',
       'Axial position of the tube mouths as a fraction of the width', low=0.0, high=1.0,
       low_open=True, high_open=True),
    _p('controls.secondary_cavities.length', 'float', 0.368, 'm',
       'Tube length L_j (closed far end)', high=10.0, **_POS),
    _p('controls.secondary_cavities.radius', 'float', 0.02, 'm',
       'Tube cross-section radius r_j', high=1.0, **_POS),
    _p('controls.secondary_cavities.modes', 'int', 4, '-',
       'Acoustic modes kept per tube', low=1, high=50),
    _p('controls.secondary_cavities.screen.model', 'str', 'resistive', '-',
       'Screen impedance model at the tube mouth',
       choices=('none', 'resistive', 'perforate')),
    _p('controls.secondary_cavities.screen.resistance_rho_c', 'float', 0.02, '-',
       'Resistive screen: resistance as a fraction of rho c', low=0.0, high=100.0),
    _p('controls.secondary_cavities.screen.thickness', 'float', 0.00075, 'm',
       'Perforate screen thickness t', high=0.1, **_POS),
    _p('controls.secondary_cavities.screen.hole_radius', 'float', 0.00075, 'm',
       'Perforate screen hole radius', high=0.1, **_POS),
    _p('controls.secondary_cavities.screen.open_area', 'float', 0.20, '-',
       'Perforate screen open-area ratio (POA)', low=0.0, high=1.0, low_open=True),
    _p('controls.acoustic_damping.enabled', 'bool', False, '-',
       'Acoustic damping screens in the cavity active', runtime=True),
    _p('controls.acoustic_damping.loss_factor', 'float', 0.03, '-',
       'Acoustic loss factor of the cavity modes with damping screens',
       low=0.0, high=1.0, runtime=True),
    # Node.
    _p('wheel_joint', 'str', 'wheel_joint', '-',
       'Name of the wheel joint in sensor_msgs/JointState'),
    _p('frame_id', 'str', 'wheel_hub', '-', 'frame_id of the published wrench'),
    _p('max_gap_s', 'float', 0.05, 's',
       'Largest input interval integrated; longer gaps reset the state', high=3600.0,
       **_POS),
    _p('qos_depth', 'int', 1000, '-', 'History depth of the input and output topics',
       low=1, high=100000),
    _p('qos_history', 'str', 'keep_last', '-',
       'History of the input and output topics: keep_last (qos_depth samples, the oldest '
       'overwritten) or keep_all (a full reader holds its reliable writer back)',
       choices=('keep_last', 'keep_all')),
    _p('variant_cache_dir', 'str', '', '-',
       'Folder of the on-disk store of built control variants, shared by every node of '
       'the same tire (empty: $ROS_HOME/tirecav/variants)'),
    _p('variants_before_subscribing', 'bool', False, '-',
       'Build every control variant (one build per core) before the road_height '
       'subscription exists, instead of in the background while the node streams'),
    _p('diagnostics_period_s', 'float', 1.0, 's', 'Period of /diagnostics', high=3600.0,
       **_POS),
    _p('reduction.fmax_hz', 'float', 1000.0, 'Hz',
       'Keep state-space modes below this frequency (plus the static correction)',
       high=20000.0, **_POS),
    _p('reduction.angle_step_deg', 'float', 15.0, 'deg',
       'Wheel-angle grid of the precomputed rotating-tube models', high=90.0, **_POS),
    _p('reduction.speed_step_kmh', 'float', 5.0, 'km/h',
       'Speed grid of the precomputed rolling models (a speed from joint_states takes the '
       'nearest multiple, or rolling.speed itself)', high=100.0, **_POS),
]})


#: The seed's model (pinned band, 10 mm depth, ambient gas, no losses; seed Table 2.1):
#: the parameters that differ from the defaults, as in ``config/seed_molisani_2004.yaml``.
SEED_PRESET: Mapping[str, Any] = MappingProxyType({
    'tire.width': 0.195, 'tire.outer_radius': 0.318, 'tire.rim_radius': 0.191,
    'tire.thickness': 0.015, 'tire.spindle_offset': 0.05, 'tire.youngs_modulus': 75.0e6,
    'tire.bending_modulus': 0.0,
    'tire.density': 1350.0, 'tire.loss_factor': 0.03, 'tire.poisson_ratio': 0.4,
    'tire.sidewall.model': 'none',
    # inert with the band pinned at the beads; stated so that the preset file and the
    # preset stay one model whatever the real tire's sidewalls become
    'tire.sidewall.bulge': 0.04, 'tire.sidewall.radial_stiffness': 1.0e5,
    'tire.sidewall.tangential_stiffness': 2.0e4, 'tire.inflation_pressure': 2.2e5,
    'tire.tread_width': 0.0,
    'cavity.speed_of_sound': 343.0,
    'cavity.density': 1.21,
    'cavity.outer_radius': 0.318,
    'cavity.boundary_layer_losses': False,
    'cavity.loaded_geometry': False,
    'contact.mode': 'depth',
    'contact.static_depth': 0.01,
})


def spec(name: str) -> ParameterSpec:
    """Return the spec of ``name`` or raise ParameterError for an unknown name."""
    try:
        return REGISTRY[name]
    except KeyError:
        close = [n for n in REGISTRY if n.split('.')[-1] == name.split('.')[-1]]
        hint = f' (did you mean {close[0]}?)' if close else ''
        raise ParameterError(name, f'unknown parameter{hint}') from None


def defaults() -> dict:
    """Return a flat dict of every parameter's default value."""
    return {n: s.default for n, s in REGISTRY.items()}


def flatten(tree: Mapping, prefix: str = '') -> dict:
    """Flatten nested mappings into dotted names, as rclpy reads parameters files."""
    flat = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            flat.update(flatten(value, name + '.'))
        else:
            flat[name] = value
    return flat


def parse_override(text: str) -> tuple:
    """
    Parse one ``NAME:=VALUE`` override (the ``ros2 run ... -p`` syntax).

    The value is read as YAML, so ``0.2``, ``true``, ``[0.0, 90.0]`` and ``perforate``
    have their natural types.
    """
    import yaml
    match = re.fullmatch(r'\s*([A-Za-z_][\w.]*)\s*:=(.*)', text)
    if match is None:
        raise ParameterError(text, 'expected NAME:=VALUE')
    name, raw = match.group(1), match.group(2).strip()
    try:
        value = yaml.safe_load(raw) if raw else ''
    except yaml.YAMLError as exc:
        raise ParameterError(name, f'cannot read value {raw!r}: {exc}') from None
    return name, value


def read_parameters_tree(path: str) -> Mapping:
    """Return the YAML tree of a ROS 2 parameters file (node sections at the top)."""
    import yaml
    try:
        with open(path, encoding='utf-8') as f:
            tree = yaml.safe_load(f)
    except OSError as exc:
        raise ParameterError('--config', f'cannot read {path}: {exc.strerror}') from None
    except yaml.YAMLError as exc:
        raise ParameterError('--config', f'{path} is not valid YAML: {exc}') from None
    if not isinstance(tree, Mapping):
        raise ParameterError('--config', f'{path}: expected a mapping of node names')
    return tree


def load_parameters_file(path: str, node_name: str = NODE_NAME) -> dict:
    """
    Read a ROS 2 parameters file and return the flat parameters of ``node_name``.

    The node's section may be named after the node (with or without a leading slash or
    namespace) or ``/**``; sections for other nodes are ignored.
    """
    tree = read_parameters_tree(path)
    flat: dict = {}
    matched = False
    for key, section in tree.items():
        base = str(key).rstrip('/').split('/')[-1]
        if key in ('/**', '**') or base == node_name:
            if not isinstance(section, Mapping) or 'ros__parameters' not in section:
                raise ParameterError('--config', f'{path}: section {key!r} has no '
                                     'ros__parameters')
            flat.update(flatten(section['ros__parameters'] or {}))
            matched = True
    if not matched:
        raise ParameterError('--config', f'{path}: no section for node {node_name!r} '
                             'or /**')
    return flat


def validate_flat(values: Mapping, ignore: Sequence[str] = ('use_sim_time',)) -> dict:
    """Validate a flat mapping of names to values; return the converted values."""
    out = {}
    for name, value in values.items():
        if name in ignore:
            continue
        out[name] = spec(name).validate(value)
    return out


# --------------------------------------------------------------------------------------
# Typed, validated groups
# --------------------------------------------------------------------------------------


def _build(cls, prefix: str, values: Mapping):
    kwargs = {}
    for f in fields(cls):
        if f.metadata.get('skip'):
            continue
        name = f.metadata.get('name', f'{prefix}{f.name}')
        kwargs[f.name] = values[name] if name in values else REGISTRY[name].default
    return cls(**kwargs)


def _check_fields(obj: Any, prefix: str) -> None:
    for f in fields(obj):
        name = f.metadata.get('name', f'{prefix}{f.name}')
        value = REGISTRY[name].validate(getattr(obj, f.name))
        object.__setattr__(obj, f.name, value)


@dataclass(frozen=True)
class TireParameters:
    """
    Geometry and material of the tread band (seed Table 2.1, SI units).

    Attributes
    ----------
    width : float
        Tread band width L_T [m] (the section width).
    tread_width : float
        Width of the tread that touches the road [m], centred on the band, 0 < w <= L_T;
        0 stands for L_T (the seed's patch spans the whole band). See
        :attr:`contact_width`.
    outer_radius : float
        Shell radius a [m].
    rim_radius : float
        Rim radius b [m], b < a.
    thickness : float
        Shell thickness h [m], h < a - b.
    spindle_offset : float
        Axial distance d from the inboard bead (x = 0) to the spindle point [m].
    youngs_modulus : float
        E [Pa]: the membrane stiffness E h / (1 - nu^2).
    bending_modulus : float
        E_b [Pa] of the bending stiffness D = E_b h^3 / (12 (1 - nu^2)); 0: E (the
        isotropic shell). See :attr:`bending_ratio`.
    density : float
        Shell density [kg/m^3].
    loss_factor : float
        Structural loss factor eta [-]: stiffness E (1 + i eta).
    poisson_ratio : float
        nu [-], in (0, 0.5).
    inflation_pressure : float
        Gauge pressure p_i [Pa].
    sidewall_model : str
        ``none``: the band is pinned at the beads (shear diaphragm, the seed);
        ``membrane``: the band's edges slide (u = 0, v' = w' = 0) and the pressurised
        sidewalls hold it as an elastic foundation, the band carries the inflation
        prestress (``docs/model.md`` 7).
    sidewall_bulge : float
        Axial bulge of each sidewall arc beyond its bead-to-belt chord [m].
    sidewall_radial_stiffness, sidewall_tangential_stiffness : float
        Material part of the foundation of both sidewalls per unit circumference
        [N/m^2].

    """

    width: float = 0.195
    tread_width: float = 0.15
    outer_radius: float = 0.318
    rim_radius: float = 0.191
    thickness: float = 0.015
    spindle_offset: float = 0.05
    youngs_modulus: float = 40.0e6
    bending_modulus: float = 5.0e6
    density: float = 1350.0
    loss_factor: float = 0.03
    poisson_ratio: float = 0.4
    inflation_pressure: float = 2.2e5
    sidewall_model: str = field(default='membrane', metadata={'name': 'tire.sidewall.model'})
    sidewall_bulge: float = field(default=0.0375, metadata={'name': 'tire.sidewall.bulge'})
    sidewall_radial_stiffness: float = field(
        default=1.0e5, metadata={'name': 'tire.sidewall.radial_stiffness'})
    sidewall_tangential_stiffness: float = field(
        default=2.0e4, metadata={'name': 'tire.sidewall.tangential_stiffness'})

    def __post_init__(self) -> None:
        _check_fields(self, 'tire.')
        if self.rim_radius >= self.outer_radius:
            raise ParameterError(
                'tire.rim_radius', f'must be smaller than tire.outer_radius '
                f'({self.outer_radius:g} m), got {self.rim_radius:g} m')
        if self.thickness >= self.outer_radius - self.rim_radius:
            raise ParameterError(
                'tire.thickness', 'must be smaller than the section height '
                f'{self.outer_radius - self.rim_radius:g} m, got {self.thickness:g} m')
        if self.tread_width > self.width:
            raise ParameterError(
                'tire.tread_width', f'must not exceed the band width tire.width '
                f'({self.width:g} m), got {self.tread_width:g} m')

    @property
    def bending_ratio(self) -> float:
        """Return E_b / E: the band's bending stiffness against the isotropic shell's."""
        if self.bending_modulus > 0.0:
            return self.bending_modulus / self.youngs_modulus
        return 1.0

    @property
    def contact_width(self) -> float:
        """Return the axial extent of the contact patch [m]: the tread, or the whole band."""
        return self.tread_width if self.tread_width > 0.0 else self.width

    @classmethod
    def from_params(cls, values: Mapping) -> 'TireParameters':
        """Build from a flat mapping of dotted names (missing names take defaults)."""
        return _build(cls, 'tire.', values)

    @classmethod
    def from_yaml(cls, path: str, overrides: Sequence[str] = ()) -> 'TireParameters':
        """Build from a ROS 2 parameters file plus ``NAME:=VALUE`` overrides."""
        return ModelConfig.from_yaml(path, overrides).tire

    @classmethod
    def from_size(cls, size: str, **kwargs: float) -> 'TireParameters':
        """
        Build from an ISO metric size string such as ``'195/65 R15'`` (seed App. A).

        The width is the section width, the section height is width x aspect ratio, the
        rim radius is half the rim diameter [in] and the outer radius is rim radius plus
        section height. Material and the remaining geometry take Table 2.1 values unless
        given as keyword arguments.
        """
        match = re.fullmatch(r'\s*(?:P|LT)?(\d{3})\s*/\s*(\d{2,3})\s*Z?R\s*(\d{2}(?:\.\d)?)\s*',
                             size, flags=re.IGNORECASE)
        if match is None:
            raise ParameterError('size', f"expected a size such as '195/65 R15', got {size!r}")
        width = int(match.group(1)) * 1e-3
        aspect = int(match.group(2)) / 100.0
        rim = float(match.group(3)) * 0.0254 / 2.0
        values = {'width': width, 'rim_radius': rim, 'outer_radius': rim + aspect * width}
        values.update(kwargs)
        return cls(**values)


@dataclass(frozen=True)
class CavityParameters:
    """
    Air cavity gas (seed Chapter 3).

    Attributes
    ----------
    enabled : bool
        Couple the cavity (false: in vacuo).
    speed_of_sound : float
        c [m/s].
    density : float
        rho_0 [kg/m^3].

    """

    enabled: bool = True
    speed_of_sound: float = 0.0
    density: float = 0.0
    temperature: float = 293.15
    outer_radius: float = 0.0
    boundary_layer_losses: bool = True
    loaded_geometry: bool = True

    def __post_init__(self) -> None:
        _check_fields(self, 'cavity.')

    def resolved(self, tire: 'TireParameters') -> 'CavityParameters':
        """
        Return a copy with the gas state and the liner radius filled in.

        ``speed_of_sound`` and ``density`` left at 0 follow from ``temperature`` and the
        tire's inflation pressure (ideal air, ``cavity.gas_properties``); an
        ``outer_radius`` of 0 is the band's inner surface ``a - h / 2``.
        """
        from dataclasses import replace
        from tirecav_core.cavity import gas_properties, ZERO_CELSIUS_K
        c, rho = gas_properties(self.temperature - ZERO_CELSIUS_K, tire.inflation_pressure)
        liner = self.outer_radius or tire.outer_radius - 0.5 * tire.thickness
        if not tire.rim_radius < liner <= tire.outer_radius + 0.5 * tire.thickness:
            raise ParameterError(
                'cavity.outer_radius', f'must lie between tire.rim_radius '
                f'({tire.rim_radius:g} m) and the band, got {liner:g} m')
        return replace(self, speed_of_sound=self.speed_of_sound or c,
                       density=self.density or rho, outer_radius=liner)


@dataclass(frozen=True)
class ContactParameters:
    """
    Contact patch (seed 2.2).

    Attributes
    ----------
    enabled : bool
        Tire on the road; false gives the free tire driven by a point force.
    static_depth : float
        Static contact depth h_bar [m] (``mode`` ``depth``).
    mode : str
        ``load``: the static state is found from ``static_load``; ``depth``: from
        ``static_depth``.
    static_load : float
        Static wheel load [N] (``mode`` ``load``).
    slope_input : bool
        The deformed tire's simulations take the effective road slope as an input
        (``build_model(..., road_slope=True)``).

    """

    enabled: bool = True
    static_depth: float = 0.01
    mode: str = 'load'
    static_load: float = 4000.0
    slope_input: bool = False

    def __post_init__(self) -> None:
        _check_fields(self, 'contact.')


@dataclass(frozen=True)
class ExcitationParameters:
    """
    Point force of the free tire (seed 2.10).

    Attributes
    ----------
    axial_fraction : float
        x_f / L_T [-].
    angle_deg : float
        theta_f [deg] from the contact-patch centre, positive about +y.

    """

    axial_fraction: float = 0.5
    angle_deg: float = 0.0

    def __post_init__(self) -> None:
        _check_fields(self, 'excitation.')


@dataclass(frozen=True)
class ModelParameters:
    """
    Mode-set truncation.

    Attributes
    ----------
    structure_fmax_hz : float
        Shell modes below this frequency are kept [Hz].
    max_axial_order, max_circ_order : int
        Largest m and n searched.
    residual_axial_order : int
        Axial orders summed for the static (residual-flexibility) correction.
    cavity_fmax_hz : float
        Cavity modes below this frequency are kept [Hz].
    cavity_max_circ_order : int
        Largest circumferential order p of cavity modes.
    contact_points : int
        Collocation points across the contact patch.

    """

    structure_fmax_hz: float = 1800.0
    max_axial_order: int = 9
    max_circ_order: int = 45
    residual_axial_order: int = 2000
    cavity_fmax_hz: float = 1500.0
    cavity_max_circ_order: int = 12
    contact_points: int = 24

    def __post_init__(self) -> None:
        _check_fields(self, 'model.')


@dataclass(frozen=True)
class ScreenParameters:
    """
    Screen at a tube mouth (seed 4.6, App. F).

    Attributes
    ----------
    model : str
        ``none``, ``resistive`` or ``perforate`` (Ingard-Ising).
    resistance_rho_c : float
        Resistive screen: R / (rho c) [-].
    thickness, hole_radius : float
        Perforate plate thickness and hole radius [m].
    open_area : float
        Perforate open-area ratio [-].

    """

    model: str = 'resistive'
    resistance_rho_c: float = 0.02
    thickness: float = 0.00075
    hole_radius: float = 0.00075
    open_area: float = 0.20

    def __post_init__(self) -> None:
        _check_fields(self, 'controls.secondary_cavities.screen.')


@dataclass(frozen=True)
class SecondaryCavityParameters:
    """
    Rim-mounted secondary cavities (seed 4.1-4.10).

    Attributes
    ----------
    enabled : bool
        Tubes active.
    angles_deg : tuple of float
        Mouth angles th_j0 [deg] at wheel angle 0.
    axial_fraction : float
        Mouth axial position x_j / L_T [-].
    length, radius : float
        Tube length L_j and cross-section radius r_j [m].
    modes : int
        Tube modes kept.
    screen : ScreenParameters
        Screen at each mouth.

    """

    enabled: bool = False
    angles_deg: tuple = (0.0, 90.0)
    axial_fraction: float = 0.5
    length: float = 0.368
    radius: float = 0.02
    modes: int = 4
    screen: ScreenParameters = field(default_factory=ScreenParameters,
                                     metadata={'skip': True})

    def __post_init__(self) -> None:
        for f in fields(self):
            if f.name != 'screen':
                name = f'controls.secondary_cavities.{f.name}'
                object.__setattr__(self, f.name, REGISTRY[name].validate(getattr(self, f.name)))


@dataclass(frozen=True)
class AcousticDampingParameters:
    """
    Acoustic damping screens in the cavity (seed 4.16).

    Attributes
    ----------
    enabled : bool
        Screens active.
    loss_factor : float
        Acoustic loss factor on the cavity modes [-] (about 2 zeta_A).

    """

    enabled: bool = False
    loss_factor: float = 0.03

    def __post_init__(self) -> None:
        _check_fields(self, 'controls.acoustic_damping.')


@dataclass(frozen=True)
class RollingParameters:
    """
    The rolling tire (``docs/model.md`` 11).

    Attributes
    ----------
    speed : float
        Forward speed V [m/s]; the wheel turns at ``Omega = V / r_e`` [rad/s] about +y
        (positive rolling forward), r_e the effective rolling radius.

    """

    speed: float = 0.0

    def __post_init__(self) -> None:
        _check_fields(self, 'rolling.')


@dataclass(frozen=True)
class ModelConfig:
    """
    Complete, validated configuration of the model (and of the node).

    Build it with :meth:`from_params`, :meth:`from_yaml` or :meth:`default`; derive
    variants with :meth:`replace` (same names as the parameters file).
    """

    tire: TireParameters
    cavity: CavityParameters
    contact: ContactParameters
    excitation: ExcitationParameters
    model: ModelParameters
    secondary_cavities: SecondaryCavityParameters
    acoustic_damping: AcousticDampingParameters
    rim_pressure_path: bool
    wheel_side: str
    rolling: RollingParameters
    values: Mapping = field(repr=False, compare=False)

    @classmethod
    def default(cls) -> 'ModelConfig':
        """Return the embedded default: the 195/65 R15 tire with sidewalls and inflation."""
        return cls.from_params({})

    @classmethod
    def seed(cls) -> 'ModelConfig':
        """Return the seed's model exactly: ``config/seed_molisani_2004.yaml`` (Table 2.1)."""
        return cls.from_params(SEED_PRESET)

    @classmethod
    def from_params(cls, values: Mapping) -> 'ModelConfig':
        """Build from a flat mapping of dotted names; unknown names are errors."""
        flat = defaults()
        flat.update(validate_flat(values))
        screen = _build(ScreenParameters, 'controls.secondary_cavities.screen.', flat)
        tubes = _build(SecondaryCavityParameters, 'controls.secondary_cavities.', flat)
        object.__setattr__(tubes, 'screen', screen)
        tire = _build(TireParameters, 'tire.', flat)
        contact = _build(ContactParameters, 'contact.', flat)
        section = tire.outer_radius - tire.rim_radius
        if not contact.static_depth < section:
            raise ParameterError('contact.static_depth', f'must be smaller than the section '
                                 f'height {section:g} m, got {contact.static_depth:g} m')
        return cls(
            tire=tire,
            cavity=_build(CavityParameters, 'cavity.', flat).resolved(tire),
            contact=contact,
            excitation=_build(ExcitationParameters, 'excitation.', flat),
            model=_build(ModelParameters, 'model.', flat),
            secondary_cavities=tubes,
            acoustic_damping=_build(AcousticDampingParameters, 'controls.acoustic_damping.',
                                    flat),
            rim_pressure_path=flat['output.rim_pressure_path'],
            wheel_side=flat['output.wheel_side'],
            rolling=_build(RollingParameters, 'rolling.', flat),
            values=MappingProxyType(flat),
        )

    @classmethod
    def from_yaml(cls, path: Optional[str] = None, overrides: Sequence[str] = (),
                  node_name: str = NODE_NAME) -> 'ModelConfig':
        """
        Build from a ROS 2 parameters file (or the defaults) plus overrides.

        Parameters
        ----------
        path : str, optional
            Parameters file; None uses the defaults.
        overrides : sequence of str
            ``NAME:=VALUE`` strings applied after the file.
        node_name : str
            Section of the file to read.

        """
        values = load_parameters_file(path, node_name) if path else {}
        for text in overrides:
            name, value = parse_override(text)
            values[name] = value
        return cls.from_params(values)

    def replace(self, **changes: Any) -> 'ModelConfig':
        """
        Return a copy with parameters changed, by dotted name written with ``__``.

        Example: ``cfg.replace(cavity__enabled=False, tire__loss_factor=0.06)``.
        """
        values = dict(self.values)
        for key, value in changes.items():
            values[key.replace('__', '.')] = value
        return ModelConfig.from_params(values)

    def with_values(self, values: Mapping) -> 'ModelConfig':
        """Return a copy with the given dotted-name parameters changed."""
        merged = dict(self.values)
        merged.update(values)
        return ModelConfig.from_params(merged)
