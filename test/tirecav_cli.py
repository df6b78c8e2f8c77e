"""Run the installed ``tirecav`` console script as a user does (shared by the CLI tests)."""

import os
import subprocess
import sys

#: The console script of the environment running the tests (``make`` installs it).
EXE = os.path.join(os.path.dirname(sys.executable), 'tirecav')
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def run_tirecav(*args, timeout=300):
    """Run ``tirecav ARGS`` from the repository root; return the CompletedProcess."""
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', MPLBACKEND='Agg')
    return subprocess.run([EXE, *args], capture_output=True, text=True, env=env,
                          timeout=timeout, cwd=ROOT)
