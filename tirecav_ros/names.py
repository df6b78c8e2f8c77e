"""
Topic names resolved as ROS 2 resolves them: namespace, relative names, remapping.

The rules of rcl (``rcl_expand_topic_name``, ``rcl_remap_topic_name``; ROS 2 design
article "Topic and Service name mapping to DDS"), for the names this package uses:

- a name that starts with ``/`` is absolute and stays as it is;
- a relative name (``road_height``) is put under the namespace (``/fl`` gives
  ``/fl/road_height``, ``/`` gives ``/road_height``);
- a remap rule ``FROM:=TO`` applies to the name whose expansion equals the expansion of
  ``FROM`` (both relative to the same namespace); the result is the expansion of ``TO``.
  The first matching rule wins, as in rcl.

A name is tokens of letters, digits and underscores separated by single ``/``; a token
does not start with a digit; no trailing ``/``. The private form ``~`` and substitutions
(``{node}``) are not used by this package and are refused.

rosbag2 stores topics with their absolute names (``ros2 bag record`` writes
``/road_height``); a bag topic written without the leading ``/`` (older bags of this
package) is read as the absolute name under ``/``, which is what ``ros2 bag play``
publishing it from the root namespace gives.
"""

from __future__ import annotations

import re
from typing import NamedTuple, Sequence, Tuple

from tirecav_core.errors import ParameterError

_TOKEN = re.compile(r'[A-Za-z_][A-Za-z0-9_]*')


def _check(name: str, what: str, absolute_only: bool = False) -> str:
    text = str(name)
    body = text[1:] if text.startswith('/') else text
    if absolute_only and not text.startswith('/'):
        raise ParameterError(what, f'expected an absolute name starting with /, got '
                             f'{text!r}')
    if not body or not all(_TOKEN.fullmatch(t) for t in body.split('/')):
        raise ParameterError(what, f'{text!r} is not a valid ROS name (tokens of letters, '
                             'digits and _ separated by single /, not starting with a '
                             'digit, no trailing /)')
    return text


def namespace(text: str, what: str = '--namespace') -> str:
    """
    Validate a namespace and return it in absolute form (``/`` or ``/a/b``).

    A namespace without a leading ``/`` is taken from the root (``fl`` is ``/fl``), as
    launch's ``Node(namespace='fl')`` takes it; a trailing ``/`` is dropped.
    """
    text = '/' + str(text).strip().strip('/')
    return text if text == '/' else _check(text, what)


def resolve(name: str, ns: str = '/') -> str:
    """
    Return the fully qualified name of ``name`` in namespace ``ns``.

    Parameters
    ----------
    name : str
        Absolute (``/a/b``) or relative (``b``) topic name.
    ns : str
        Absolute namespace.

    Returns
    -------
    str
        The absolute name.

    """
    _check(name, f'topic {name!r}')
    if name.startswith('/'):
        return name
    return ('' if ns == '/' else ns) + '/' + name


def bag_name(topic: str) -> str:
    """Return the absolute name of a topic as stored in a bag (``/`` added if missing)."""
    return topic if topic.startswith('/') else '/' + topic


class Remap(NamedTuple):
    """One remap rule ``FROM:=TO`` as given (names expanded when it is applied)."""

    source: str
    target: str


def parse_remaps(rules: Sequence[str], what: str = '--remap') -> Tuple[Remap, ...]:
    """
    Parse ``FROM:=TO`` rules.

    Raises
    ------
    ParameterError
        A rule without ``:=``, or with a name that is not a valid ROS name.

    """
    out = []
    for rule in rules or ():
        source, sep, target = str(rule).partition(':=')
        if not sep:
            raise ParameterError(what, f'expected FROM:=TO, got {rule!r}')
        _check(source.strip(), what)
        _check(target.strip(), what)
        out.append(Remap(source.strip(), target.strip()))
    return tuple(out)


def remap(name: str, ns: str = '/', rules: Sequence[Remap] = ()) -> str:
    """
    Return the name a node in ``ns`` with the remap ``rules`` uses for ``name``.

    ``name`` is expanded in ``ns``; the first rule whose expanded ``FROM`` equals it
    gives the expansion of its ``TO``; without a match the expanded name is returned.
    """
    full = resolve(name, ns)
    for rule in rules:
        if resolve(rule.source, ns) == full:
            return resolve(rule.target, ns)
    return full
