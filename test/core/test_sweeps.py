"""Tests of the design-sweep grids and the grouping of their points (sweeps.py)."""

import pytest

from tirecav_core.errors import ParameterError
from tirecav_core.parameters import ModelConfig
from tirecav_core.sweeps import (baseline_config, order_points, parse_grid, point_config,
                                 structure_key, sweep_points)


def test_grid_is_linspace_with_both_ends():
    """START:STOP:COUNT gives COUNT evenly spaced values, both ends included."""
    g = parse_grid('controls.secondary_cavities.length=0.3:0.4:5')
    assert g.name == 'controls.secondary_cavities.length'
    assert g.values == pytest.approx((0.3, 0.325, 0.35, 0.375, 0.4), abs=1e-15)
    assert parse_grid('contact.static_load=4000:5000:1').values == (4000.0,)


@pytest.mark.parametrize('text,match', [
    ('tire.width=0.2:0.3', 'NAME=START:STOP:COUNT'),
    ('tire.width', 'NAME=START:STOP:COUNT'),
    ('tire.nothing=1:2:2', 'is not a parameter'),
    ('contact.mode=1:2:2', 'a grid needs a number'),
    ('tire.width=a:0.3:2', 'expected numbers'),
    ('tire.width=0.2:0.3:0', 'COUNT >= 1'),
], ids=['two-fields', 'no-spec', 'unknown', 'text-parameter', 'not-a-number', 'count-0'])
def test_bad_grid_names_the_option(text, match):
    """A malformed grid raises ParameterError naming --grid and what was expected."""
    with pytest.raises(ParameterError, match=match):
        parse_grid(text)


def test_points_are_the_product_first_grid_slowest():
    """The product of the grids in order, the first grid varying slowest."""
    a = parse_grid('controls.secondary_cavities.length=0.3:0.4:2')
    b = parse_grid('contact.static_load=3000:5000:3')
    points = sweep_points([a, b])
    assert [(p[a.name], p[b.name]) for p in points] == [
        (0.3, 3000.0), (0.3, 4000.0), (0.3, 5000.0), (0.4, 3000.0), (0.4, 4000.0),
        (0.4, 5000.0)]
    with pytest.raises(ParameterError, match='two grids'):
        sweep_points([a, a])


def test_a_control_grid_switches_the_control_on_and_the_baseline_off():
    """A tube grid turns the tubes on; the baseline has both controls off."""
    cfg = ModelConfig.default()
    p = point_config(cfg, {'controls.secondary_cavities.radius': 0.01})
    assert p.values['controls.secondary_cavities.enabled'] is True
    assert p.values['controls.acoustic_damping.enabled'] is False
    base = baseline_config(p)
    assert base.values['controls.secondary_cavities.enabled'] is False
    assert base.values['controls.secondary_cavities.radius'] == 0.01
    load = point_config(cfg, {'contact.static_load': 3000.0})
    assert load.values['controls.secondary_cavities.enabled'] is False


def test_points_sharing_a_structure_are_submitted_together():
    """Points are grouped by tire, truncation and contact; the tube values do not split."""
    cfg = ModelConfig.default()
    points = sweep_points([parse_grid('controls.secondary_cavities.length=0.3:0.4:3'),
                           parse_grid('contact.static_load=3000:5000:2')])
    configs = [point_config(cfg, p) for p in points]
    order = order_points(configs, 'deformed')
    keys = [structure_key(configs[i], 'deformed') for i in order]
    assert sorted(order) == list(range(6))
    assert keys[:3] == [keys[0]] * 3 and keys[3:] == [keys[3]] * 3 and keys[0] != keys[3]
    assert order == [0, 2, 4, 1, 3, 5]
    # The free tire has no contact: every point shares one structure, order unchanged.
    assert order_points(configs, 'free') == list(range(6))
