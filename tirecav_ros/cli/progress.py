"""
Progress of the long commands (study, report, replay, road, fleet) on standard error.

A :class:`Progress` is a tqdm bar over the named stages of a command: the stage being
worked on, how many are done, the time elapsed (refreshed twice a second from a thread
while a long stage runs, since the model's solvers report nothing while they work). It
is shown only when standard error is a terminal and ``--quiet`` was not given, so pipes,
log files and CI see only the command's own lines; the bar is removed when the command
ends (``leave=False``) and the results are printed after it.
"""

import argparse
import sys
import threading
from typing import Optional, Sequence

#: How often the bar is redrawn while a stage runs [s].
REFRESH_S = 0.5


def add_quiet_arg(parser: argparse.ArgumentParser) -> None:
    """Add ``-q/--quiet`` (no progress bar) to a subcommand."""
    parser.add_argument('-q', '--quiet', action='store_true',
                        help='no progress bar on standard error')


def shown(quiet: bool, stream=None) -> bool:
    """Return whether a progress bar is shown: a terminal and not ``--quiet``."""
    stream = sys.stderr if stream is None else stream
    try:
        return not quiet and stream.isatty()
    except (AttributeError, ValueError):     # a closed or replaced stream
        return False


class Progress:
    """
    A progress bar over the stages of a command.

    Parameters
    ----------
    command : str
        Name shown before the stage (``tirecav study``).
    stages : sequence of str
        Names of the stages, in order (their number is the bar's total).
    quiet : bool
        ``--quiet``: never show the bar.
    unit : str
        What the bar counts (``stage``; ``bag`` for the tasks of ``tirecav fleet``).

    """

    def __init__(self, command: str, stages: Sequence[str], quiet: bool = False,
                 unit: str = 'stage') -> None:
        from tqdm import tqdm
        self.command = command
        self.enabled = shown(quiet)
        self.bar = tqdm(total=len(stages), desc=command, file=sys.stderr, leave=False,
                        disable=not self.enabled, unit=unit, dynamic_ncols=True,
                        bar_format='{desc}{n_fmt}/{total_fmt} ' + unit + 's |{bar}| '
                                   '{elapsed}')
        self._current: Optional[str] = None
        self._stop = threading.Event()
        self._ticker: Optional[threading.Thread] = None
        if self.enabled:
            self._ticker = threading.Thread(target=self._tick, daemon=True,
                                            name='tirecav-progress')
            self._ticker.start()

    def _tick(self) -> None:
        while not self._stop.wait(REFRESH_S):
            self.bar.refresh()

    def stage(self, name: str) -> 'Progress':
        """Start the stage ``name`` (the previous one is counted as done)."""
        if self._current is not None:
            self.bar.update(1)
        self._current = name
        self.bar.set_description(f'{self.command}: {name}', refresh=True)
        return self

    def advance(self, name: str) -> 'Progress':
        """Count one item done, ``name``, when items finish in any order (tasks)."""
        self.bar.update(1)
        self.bar.set_description(f'{self.command}: {name}', refresh=True)
        return self

    def close(self) -> None:
        """Count the last stage, remove the bar and stop the refresh thread."""
        self._stop.set()
        if self._ticker is not None:
            self._ticker.join()
        if self._current is not None:
            self.bar.update(1)
            self._current = None
        self.bar.close()

    def __enter__(self) -> 'Progress':
        return self

    def __exit__(self, *exc) -> None:
        self.close()
