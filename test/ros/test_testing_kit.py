"""
``tirecav_ros.testing`` (issue 13): the kit users write their integration tests with.

Everything runs for real: the node's console script in a domain of its own, the samples
over DDS at the paced rate, the fixtures through the installed pytest plugin. The
wrenches are compared with the engine run offline on the same samples
(``Simulator.run``, the batch path of the stepping engine the node steps).
"""

from importlib.metadata import entry_points
import socket
import warnings

import numpy as np
import pytest

from tirecav_core.errors import ParameterError, TirecavWarning
from tirecav_core.parameters import ModelConfig
from tirecav_ros import testing
from tirecav_ros.testing import COARSE_MODEL, run_node

RATE_HZ = 1000.0
N = 1500


def road(n=N, rate_hz=RATE_HZ):
    t = np.arange(n) / rate_hz
    rng = np.random.default_rng(13)
    return 1e-3 * np.sin(2 * np.pi * 30.0 * t) + 2e-4 * rng.standard_normal(n)


def offline(z, rate_hz=RATE_HZ, params=COARSE_MODEL, slope=None):
    """Return Simulator.run of the samples, with the node's times (integer ns)."""
    from tirecav_core.simulation import Simulator
    sim = Simulator(ModelConfig.from_params(dict(params)), case='deformed',
                    background=False, switchable=False)
    stamps = testing.T0_NS + np.round(np.arange(z.size) * 1e9 / rate_hz).astype(np.int64)
    return np.asarray(sim.run((stamps - stamps[0]) / 1e9, z, slope=slope).wrench)


#: The node steps sample by sample, the offline engine integrates runs of samples at
#: once (same equations, sums taken in another order): round-off of the recursion, as
#: between Simulator.run over one record and over pieces of it (2e-8 N on about 1e3 N
#: measured), bounded here by 1e-9 of the largest value.
STEP_VS_BATCH = 1e-9


def test_the_plugin_is_registered_as_pytest11():
    """The installed package declares the plugin; pytest has loaded its fixtures."""
    names = {ep.name: ep.value for ep in entry_points(group='pytest11')}
    assert names.get('tirecav') == 'tirecav_ros.testing'


@pytest.mark.dds
def test_run_node_returns_the_wrenches_in_input_order(tirecav_run_node):
    """``run_node``: an (N, 6) array equal to the engine's wrenches for the same samples."""
    z = road()
    got = tirecav_run_node(z, RATE_HZ, params=COARSE_MODEL)
    want = offline(z)
    assert got.shape == (N, 6) and np.all(np.isfinite(got))
    np.testing.assert_allclose(got, want, rtol=0.0,
                               atol=STEP_VS_BATCH * np.abs(want).max())


@pytest.mark.dds
def test_a_namespace_and_a_rejected_sample(tirecav_run_node):
    """In ``/fl``; a NaN height gets no wrench: its row is NaN, with a warning."""
    z = road(400)
    z[100] = np.nan
    with pytest.warns(TirecavWarning, match='1 of 400 samples got no wrench'):
        got = tirecav_run_node(z, RATE_HZ, params=dict(COARSE_MODEL), namespace='/fl')
    assert np.isnan(got[100]).all()
    assert np.isfinite(np.delete(got, 100, axis=0)).all()


@pytest.mark.dds
def test_parameters_reach_the_node(tmp_path):
    """``params`` go to the node: no cavity gives the in-vacuo engine's wrenches."""
    z = road(500)
    params = {**COARSE_MODEL, 'cavity.enabled': False}
    with warnings.catch_warnings():
        warnings.simplefilter('error', TirecavWarning)
        got = run_node(z, RATE_HZ, params=params, log_dir=str(tmp_path))
    want = offline(z, params=params)
    np.testing.assert_allclose(got, want, rtol=0.0,
                               atol=STEP_VS_BATCH * np.abs(want).max())
    coupled = offline(z)
    assert np.abs(coupled - want).max() > 1e3 * STEP_VS_BATCH * np.abs(want).max()
    assert (tmp_path / 'spindle_loads_node.log').exists()


@pytest.mark.dds
def test_a_road_slope_reaches_the_node(tirecav_run_node):
    """``slope=``: each sample's slope goes with it; the engine's wrenches with the slope."""
    z = road(600)
    beta = 2e-3 * np.sin(2 * np.pi * 8.0 * np.arange(z.size) / RATE_HZ)
    got = tirecav_run_node(z, RATE_HZ, params=COARSE_MODEL, slope=beta)
    want = offline(z, params={**COARSE_MODEL, 'contact.slope_input': True}, slope=beta)
    np.testing.assert_allclose(got, want, rtol=0.0,
                               atol=STEP_VS_BATCH * np.abs(want).max())
    # quasi-static F_x = -(W - R_x) beta at 8 Hz, far below the fore-aft modes
    assert np.abs(want[:, 0]).max() > 0.5 * 4000.0 * 2e-3


def test_the_domain_is_free_and_held(tirecav_domain_id):
    """The fixture's domain is locked: the next caller gets another one."""
    with testing.free_domain() as other:
        assert other != tirecav_domain_id


def test_a_domain_with_a_participant_is_skipped():
    """A domain whose first unicast discovery port is bound is not handed out."""
    with testing.free_domain() as first:
        pass
    port = testing._PB + testing._DG * first + testing._D1
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(('0.0.0.0', port))
        with testing.free_domain() as domain:
            assert domain != first


@pytest.mark.parametrize('args, name', [
    (([[1.0, 2.0]], 1000.0), 'road'),
    (([], 1000.0), 'road'),
    (([0.0], 0.0), 'rate_hz'),
    (([0.0], float('nan')), 'rate_hz'),
    (([0.0], 1000.0, ['cavity.enabled']), 'params'),
    (([0.0], 1000.0, None, '/bad ns'), 'namespace'),
], ids=['2-d', 'empty', 'zero-rate', 'nan-rate', 'params-list', 'namespace'])
def test_bad_arguments_name_themselves(args, name):
    """Bad arguments raise ParameterError naming the argument, before any process."""
    with pytest.raises(ParameterError, match=name):
        run_node(*args)


@pytest.mark.dds
def test_the_example_of_the_docs_passes_as_a_users_test(tmp_path):
    """The example of docs/testing-kit.md, copied into a user's directory, passes."""
    import os
    import re
    import subprocess
    import sys
    docs = os.path.join(os.path.dirname(__file__), '..', '..', 'docs', 'testing-kit.md')
    with open(docs, encoding='utf-8') as f:
        example = re.search(r'```python\n(.*?)```', f.read(), re.S).group(1)
    (tmp_path / 'test_my_pipeline.py').write_text(example)
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    proc = subprocess.run([sys.executable, '-m', 'pytest', '-q', '-p', 'no:cacheprovider',
                           'test_my_pipeline.py'], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert '1 passed' in proc.stdout
