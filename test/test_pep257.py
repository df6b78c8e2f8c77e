"""ament_pep257 over the whole package (docstring conventions)."""

import os

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PATHS = ['tirecav_core', 'tirecav_ros', 'test', 'bench', 'launch', 'setup.py', '.ci']


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    """Docstrings follow the ROS 2 pep257 conventions."""
    main = pytest.importorskip('ament_pep257.main').main
    rc = main(argv=[os.path.join(ROOT, p) for p in PATHS])
    assert rc == 0, 'Found code style errors / warnings'
