"""
The ``tirecav`` command line: modes, FRFs, design studies, roads, bag replay, reports.

Each subcommand lives in a module ``cmd_<name>.py`` of this package that defines
``register(subparsers)``; the parser is assembled from those modules. Every command takes
``--config FILE`` (a ROS 2 parameters file) and any number of ``-p NAME:=VALUE``
overrides, as ``ros2 run ... --ros-args -p`` does. Bad input prints one line naming what
was wrong and exits with status 2.
"""

import argparse
import importlib
import pkgutil
import sys
from typing import Optional, Sequence
import warnings

from tirecav_core.errors import TirecavError, TirecavWarning

EXIT_USAGE = 2


def version() -> str:
    """Return the installed version of the tirecav_ros package (package.xml's)."""
    from importlib.metadata import PackageNotFoundError, version as dist_version
    try:
        return dist_version('tirecav_ros')
    except PackageNotFoundError:
        return 'unknown (not installed)'


def build_parser() -> argparse.ArgumentParser:
    """Assemble the parser from the ``cmd_*`` modules of this package."""
    parser = argparse.ArgumentParser(
        prog='tirecav',
        description='Coupled tire / air-cavity model: spindle loads from road excitation.')
    parser.add_argument('--version', action='version', version=f'%(prog)s {version()}')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND')
    sub.required = True
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda i: i.name):
        if info.name.startswith('cmd_'):
            module = importlib.import_module(f'{__name__}.{info.name}')
            module.register(sub)
    return parser


def _warning_printer(command: str, fallback):
    """Return a ``showwarning`` that prints tirecav's warnings as one line each."""
    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, TirecavWarning):
            print(f'tirecav {command}: warning: {message}', file=sys.stderr)
        else:
            fallback(message, category, filename, lineno, file, line)
    return show


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the command line; return the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _warning_printer(args.command, warnings.showwarning)
            status = args.func(args)
    except TirecavError as exc:
        print(f'tirecav {args.command}: error: {exc}', file=sys.stderr)
        return EXIT_USAGE
    except BrokenPipeError:
        return 0
    except KeyboardInterrupt:
        print(f'tirecav {args.command}: interrupted', file=sys.stderr)
        return 130
    return int(status or 0)


if __name__ == '__main__':
    sys.exit(main())
