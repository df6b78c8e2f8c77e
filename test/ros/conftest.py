"""Fixtures of the DDS tests (helpers in ros_harness.py): a domain, a ROS world, processes."""

from typing import List, Sequence

import pytest

from ros_harness import next_domain_id, NodeProcess, Ros, ros_env, SMALL, write_params


@pytest.fixture(autouse=True)
def variant_store(tmp_path, monkeypatch):
    """Give every test an empty variant store (nodes in this process and children)."""
    path = tmp_path / 'variants'
    monkeypatch.setenv('TIRECAV_VARIANT_CACHE', str(path))
    return path


@pytest.fixture
def domain_id() -> int:
    """Return this test's own ROS_DOMAIN_ID."""
    return next_domain_id()


@pytest.fixture
def ros(domain_id):
    """Yield this test's ROS world (context, executor, probe) and tear it down."""
    world = Ros(domain_id)
    yield world
    world.close()


@pytest.fixture
def start_process(domain_id, tmp_path):
    """Return ``start(argv, name)`` that runs a node process in this test's domain."""
    started: List[NodeProcess] = []

    def start(argv: Sequence[str], name: str = 'node') -> NodeProcess:
        p = NodeProcess(argv, ros_env(domain_id), str(tmp_path / f'{name}.log'))
        started.append(p)
        return p
    yield start
    for p in started:
        p.stop()


@pytest.fixture(scope='session')
def small_params(tmp_path_factory):
    """Return a parameters file (section ``/**``) with the coarse SMALL mode set."""
    return write_params(str(tmp_path_factory.mktemp('params') / 'small.yaml'), SMALL)
