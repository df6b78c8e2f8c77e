r"""
A four-wheel car as the launch file and ``tirecav replay --wheels`` set it up.

One ``spindle_loads`` node per wheel, in namespace ``/<wheel>``; each reads its own
parameters from one ROS 2 parameters file, matched as rcl matches them, then gets its
wheel's ``frame_id``, ``wheel_joint`` and ``output.wheel_side``; all four listen to the
robot-wide ``/joint_states`` (one message with every wheel's joint), which is how
robot_state_publisher and ros2_control publish joint states.

Parameter-file matching (rcl; ``rclpy``'s ``_rclpy`` and rclcpp's ``parameter_map_from``
do the same, launch_ros' ``is_node_name_matched`` too): a section key is a node name,
given a leading ``/`` if it has none; ``/*`` in it matches one namespace token or the
node name (``(/\w+)``) and ``/**`` any number of them (``(/\w+)*``); the key must match
the node's fully qualified name as a whole. Every matching section applies, in file order,
so a later section overrides an earlier one. Nested keys (``fl: {spindle_loads: {...}}``)
are joined with ``/`` as rcl joins them.
"""

from __future__ import annotations

import re
from typing import Any, Dict, List, Mapping, Tuple

from tirecav_core.errors import ParameterError
from tirecav_core.parameters import read_parameters_tree

#: The wheels of the launch file and of ``tirecav replay --wheels``, in this order.
WHEELS = ('fl', 'fr', 'rl', 'rr')
#: The node's name (as in the launch file and the node's default).
NODE_NAME = 'spindle_loads'
#: The robot-wide joint-state topic every wheel's ``joint_states`` is remapped to.
JOINT_STATES = '/joint_states'


def wheel_parameters(wheel: str) -> Dict[str, Any]:
    """
    Return the parameters that make a node the given wheel.

    ``frame_id`` ``<wheel>_wheel_hub``, ``wheel_joint`` ``<wheel>_wheel_joint`` and
    ``output.wheel_side`` ``right`` for fr and rr: their tire is the mirror image of the
    left-hand one (docs/architecture.md), so every wheel publishes in the same
    vehicle-aligned frame.
    """
    if wheel not in WHEELS:
        raise ParameterError('--wheels', f'expected wheels among {", ".join(WHEELS)}, got '
                             f'{wheel!r}')
    return {'frame_id': f'{wheel}_wheel_hub', 'wheel_joint': f'{wheel}_wheel_joint',
            'output.wheel_side': 'right' if wheel.endswith('r') else 'left'}


def parse_wheels(text: str) -> Tuple[str, ...]:
    """Parse ``fl,fr,rl,rr`` (any non-empty subset, no repeats)."""
    wheels = tuple(w.strip() for w in str(text).split(',') if w.strip())
    if not wheels or len(set(wheels)) != len(wheels):
        raise ParameterError('--wheels', f'expected distinct wheels among '
                             f'{",".join(WHEELS)}, got {text!r}')
    for w in wheels:
        wheel_parameters(w)
    return wheels


def key_matches(key: str, node_fqn: str) -> bool:
    """Return whether a parameters-file section key matches a node, as rcl decides."""
    name = key if key.startswith('/') else '/' + key
    pattern = re.escape(name).replace(re.escape('/*'), r'(/\w+)')
    # re.escape turns '/**' into '/\*\*'; after the '/*' replacement the second star
    # is left as '\*': make it the repetition rcl's regex has there.
    pattern = pattern.replace(r'(/\w+)\*', r'(/\w+)*')
    return re.fullmatch(pattern, node_fqn) is not None


def _sections(tree: Mapping, prefix: str = '') -> List[Tuple[str, Mapping]]:
    """Return ``(node key, ros__parameters)`` of a parameters file, in file order."""
    out = []
    for key, value in tree.items():
        if not isinstance(value, Mapping):
            continue
        name = f'{prefix}/{str(key).strip("/")}' if prefix else str(key)
        if 'ros__parameters' in value:
            out.append((name, value['ros__parameters'] or {}))
        else:
            out.extend(_sections(value, name))
    return out


def _flatten(tree: Mapping, prefix: str = '') -> Dict[str, Any]:
    out: Dict[str, Any] = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            out.update(_flatten(value, name + '.'))
        else:
            out[name] = value
    return out


def node_parameters(path: str, node_fqn: str) -> Dict[str, Any]:
    """
    Return the flat parameters a parameters file gives the node ``node_fqn``.

    Parameters
    ----------
    path : str
        ROS 2 parameters file.
    node_fqn : str
        Fully qualified node name (``/fl/spindle_loads``).

    Returns
    -------
    dict
        Dotted parameter names -> values, matching sections applied in file order.

    Raises
    ------
    ParameterError
        Unreadable file, not YAML, not a parameters file, or no section for the node
        (the node would start on defaults without a word: refused here).

    """
    tree = read_parameters_tree(path)
    sections = _sections(tree)
    if not sections:
        raise ParameterError('--config', f'{path}: no section with ros__parameters')
    flat: Dict[str, Any] = {}
    matched = False
    for key, params in sections:
        if key_matches(key, node_fqn):
            if not isinstance(params, Mapping):
                raise ParameterError('--config', f'{path}: ros__parameters of {key!r} is '
                                     'not a mapping')
            flat.update(_flatten(params))
            matched = True
    if not matched:
        keys = ', '.join(k for k, _ in sections)
        raise ParameterError('--config', f'{path}: no section matches node {node_fqn} '
                             f'(sections: {keys}; /**/{NODE_NAME} matches every wheel)')
    return flat


def launch_parameters(path: str, wheel: str, variants_first: bool = True) -> Dict[str, Any]:
    """
    Return the parameters the launch file gives the node of ``wheel``.

    Its sections of the file at ``path`` (:func:`node_parameters`), its wheel's
    (:func:`wheel_parameters`), and ``variants_before_subscribing`` (the launch argument
    of that name, true by default): four nodes started together on one machine build
    every control variant before they subscribe, because once their four streams run,
    the builders, which take only idle CPU, get next to none (docs/node.md, start-up).
    """
    params = node_parameters(path, f'/{wheel}/{NODE_NAME}')
    params.update(wheel_parameters(wheel))
    params['variants_before_subscribing'] = bool(variants_first)
    return params
