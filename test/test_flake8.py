"""ament_flake8 over the whole package (ROS 2 settings: 99 columns, single quotes)."""

import os

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PATHS = ['tirecav_core', 'tirecav_ros', 'test', 'bench', 'launch', 'setup.py', '.ci']


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    """The code follows the ROS 2 flake8 style."""
    main_with_errors = pytest.importorskip('ament_flake8.main').main_with_errors
    rc, errors = main_with_errors(argv=[os.path.join(ROOT, p) for p in PATHS])
    assert rc == 0, 'Found %d code style errors / warnings:\n' % len(errors) + \
        '\n'.join(errors)
