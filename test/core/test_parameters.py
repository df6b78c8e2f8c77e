"""Parameter registry, ROS 2 parameters files, overrides, size strings."""

import math

from conftest import SEED
import pytest

from tirecav_core.errors import ParameterError
from tirecav_core.parameters import (load_parameters_file, ModelConfig, parse_override,
                                     REGISTRY, TireParameters)


def test_default_config_file_matches_registry(tmp_path):
    """config/tire_195_65R15.yaml carries every registry default (Table 2.1 for the tire)."""
    import os
    path = os.path.join(os.path.dirname(__file__), '..', '..', 'config', 'tire_195_65R15.yaml')
    values = load_parameters_file(path)
    assert set(values) == set(REGISTRY)
    for name, spec in REGISTRY.items():
        default = spec.default
        value = tuple(values[name]) if isinstance(default, tuple) else values[name]
        assert value == default, name
    assert ModelConfig.from_yaml(path).tire == TireParameters()


def test_seed_table_2_1_is_the_seed_preset():
    """The seed preset's tire is seed Table 2.1 (shipped transcription)."""
    import os
    import yaml
    import tirecav_core
    path = os.path.join(os.path.dirname(tirecav_core.__file__), 'data', 'seed_table_2_1.yaml')
    with open(path) as f:
        table = yaml.safe_load(f)
    # Table 2.1 gives neither sidewalls nor a tread width: the seed's band is pinned and
    # its patch spans the whole band (tread_width 0); its shell is isotropic (E_b = E);
    # the sidewall values the preset states are inert with pinned edges
    assert TireParameters(**table, sidewall_model='none', tread_width=0.0,
                          bending_modulus=0.0, sidewall_bulge=0.04) == SEED.tire


def test_overrides_have_yaml_types():
    """-p NAME:=VALUE parses like ros2 run: numbers, booleans, lists, text."""
    assert parse_override('tire.width:=0.2') == ('tire.width', 0.2)
    assert parse_override('cavity.enabled:=false') == ('cavity.enabled', False)
    assert parse_override('controls.secondary_cavities.angles_deg:=[45.0, 135.0]') == (
        'controls.secondary_cavities.angles_deg', [45.0, 135.0])
    cfg = ModelConfig.from_yaml(None, ['controls.secondary_cavities.screen.model:=perforate',
                                       'controls.secondary_cavities.angles_deg:=[45, 135]'])
    assert cfg.secondary_cavities.screen.model == 'perforate'
    assert cfg.secondary_cavities.angles_deg == (45.0, 135.0)


def test_parameters_file_sections(tmp_path):
    """A file for another node, or /**, and a wrong layout give clear errors."""
    p = tmp_path / 'p.yaml'
    p.write_text('/**:\n  ros__parameters:\n    tire:\n      width: 0.2\n')
    assert ModelConfig.from_yaml(str(p)).tire.width == 0.2
    p.write_text('/fl/spindle_loads:\n  ros__parameters:\n    tire.width: 0.21\n')
    assert ModelConfig.from_yaml(str(p)).tire.width == 0.21
    p.write_text('other_node:\n  ros__parameters:\n    tire:\n      width: 0.2\n')
    with pytest.raises(ParameterError, match='no section'):
        ModelConfig.from_yaml(str(p))
    p.write_text('spindle_loads: [1, 2\n')
    with pytest.raises(ParameterError, match='not valid YAML'):
        ModelConfig.from_yaml(str(p))


@pytest.mark.parametrize('text, match', [
    ('tire.widht:=0.2', 'tire.widht: unknown parameter'),
    ('tire.width:=abc', r'tire.width: expected a number in \(0, 2\] m'),
    ('tire.width:=.nan', 'tire.width: expected a finite number'),
    ('model.max_axial_order:=2.5', 'whole number'),
    ('cavity.enabled:=1', 'expected true or false'),
    ('controls.secondary_cavities.screen.model:=foam', 'expected one of none'),
    ('controls.secondary_cavities.angles_deg:=[0, .nan]', 'finite'),
    ('tire.width', 'expected NAME:=VALUE'),
], ids=['unknown', 'text', 'nan', 'fraction', 'bool', 'choice', 'nan-list', 'syntax'])
def test_bad_overrides(text, match):
    """Every bad value names the parameter and the accepted range."""
    with pytest.raises(ParameterError, match=match):
        ModelConfig.from_yaml(None, [text])


def test_size_string():
    """'195/65 R15' gives Table 2.1 geometry within the 1 mm rounding of the seed."""
    t = TireParameters.from_size('195/65 R15')
    ref = TireParameters()
    assert t.width == pytest.approx(ref.width)
    assert t.rim_radius == pytest.approx(ref.rim_radius, abs=1e-3)
    assert t.outer_radius == pytest.approx(ref.outer_radius, abs=1e-3)
    assert math.isclose(t.outer_radius - t.rim_radius, 0.65 * 0.195)
    with pytest.raises(ParameterError, match='size'):
        TireParameters.from_size('195-65-15')
