"""
ROS parameter adapters of the node: registry entries as rclpy declares and documents them.

Plain rclpy message types only: no node, no physics. Each entry of
:data:`tirecav_core.parameters.REGISTRY` becomes one parameter with a descriptor that
carries its unit, accepted range and whether it may change at run time; the Markdown
table in docs/node.md is generated from the same registry.
"""

from __future__ import annotations

import math
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

from tirecav_core.errors import InputError
from tirecav_core.parameters import ParameterSpec, REGISTRY

#: The parameters that may change while the node runs (all others are read-only).
RUNTIME_PARAMETERS = tuple(name for name, s in REGISTRY.items() if s.runtime)


def descriptor_for(s: ParameterSpec) -> ParameterDescriptor:
    """
    Return the ParameterDescriptor of one registry entry.

    The description carries the unit in brackets and the accepted range; numbers get a
    ``floating_point_range`` or ``integer_range`` (inclusive, as ROS defines it: an
    exclusive bound is enforced by the node's on-set callback); everything but the
    run-time parameters is read-only.
    """
    unit = '' if s.unit == '-' else f' [{s.unit}]'
    d = ParameterDescriptor(
        name=s.name,
        description=f'{s.description}{unit}',
        additional_constraints=f'accepted: {s.range_text()}',
        read_only=not s.runtime)
    if s.kind in ('float', 'float_list') and (math.isfinite(s.low) or math.isfinite(s.high)):
        d.floating_point_range = [FloatingPointRange(
            from_value=float(s.low), to_value=float(s.high), step=0.0)]
    elif s.kind == 'int':
        d.integer_range = [IntegerRange(from_value=int(s.low), to_value=int(s.high), step=1)]
    return d


def ros_default(s: ParameterSpec) -> Any:
    """Return the registry default in the type rclpy declares it with."""
    if s.kind == 'float_list':
        return [float(v) for v in s.default]
    if s.kind == 'float':
        return float(s.default)
    return s.default


def plain_value(value: Any) -> Any:
    """Return an rclpy parameter value as plain Python (arrays become lists)."""
    if isinstance(value, (str, bytes, bool, int, float)) or value is None:
        return value
    try:
        return list(value)
    except TypeError:
        return value


def parameter_table() -> str:
    """
    Return the Markdown table of every node parameter, generated from the registry.

    Columns: name, type, default, unit, accepted range, whether it may change at run
    time, description. docs/node.md embeds this table (a test keeps them equal).
    """
    rows = ['| parameter | type | default | unit | accepted | run time | description |',
            '|---|---|---|---|---|---|---|']
    for name, s in REGISTRY.items():
        default = s.default
        if s.kind == 'float_list':
            default = '[' + ', '.join(f'{v:g}' for v in default) + ']'
        else:
            default = value_text(default)
        accepted = s.range_text()
        if s.unit != '-' and accepted.endswith(' ' + s.unit):
            accepted = accepted[:-len(s.unit) - 1]
        cells = [f'`{name}`', s.kind, default, s.unit, accepted,
                 'yes' if s.runtime else 'no', s.description]
        rows.append('| ' + ' | '.join(c.replace('|', '\\|') for c in cells) + ' |')
    return '\n'.join(rows) + '\n'


def update_parameter_table(path: str) -> bool:
    """
    Replace the generated parameter table of a Markdown file (docs/node.md).

    The table sits between ``<!-- parameters:begin ... -->`` and
    ``<!-- parameters:end -->``; returns whether the file changed.
    """
    with open(path, encoding='utf-8') as f:
        text = f.read()
    try:
        begin = text.index('-->', text.index('<!-- parameters:begin')) + 4
        end = text.index('<!-- parameters:end -->')
    except ValueError:
        raise InputError(f'{path}: no <!-- parameters:begin/end --> markers') from None
    new = text[:begin] + parameter_table() + text[end:]
    if new != text:
        with open(path, 'w', encoding='utf-8') as f:
            f.write(new)
    return new != text


def kind_text(kind: str) -> str:
    """Return how a parameter of registry kind ``kind`` is written, for error messages."""
    return {'float': 'floating-point number (write 1.0, not 1)', 'int': 'whole number',
            'bool': 'true or false', 'str': 'text',
            'float_list': 'list of floating-point numbers'}[kind]


def value_text(value: Any) -> str:
    """Return a parameter value as a parameters file writes it (true, 0.03, text)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    return f'{value:g}' if isinstance(value, float) else str(value)
