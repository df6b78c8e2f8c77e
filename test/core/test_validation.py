"""The measured-reference helpers of ``tirecav report`` (issue 14)."""

import numpy as np
import pytest

from tirecav_core import validation
from tirecav_core.parameters import ModelConfig
from tirecav_ros.cli.cmd_static import static_state


@pytest.fixture(scope='module')
def seed():
    return ModelConfig.from_yaml('config/seed_molisani_2004.yaml')


def test_hub_accelerance_low_frequency_limit(seed):
    """
    At omega -> 0 the in vacuo hub accelerance of the loaded tire is omega^2 / k_held.

    k_held is the static stiffness of the held patch from the static solve
    (``tirecav static``: the bead reactions of the static field per unit compression).
    The band's inertia adds a relative (f / f_1)^2 ~ (1 / 100)^2 = 1e-4 at 1 Hz, so
    1e-3 bounds it with margin. Coupled, the closed cavity's gas spring (the (0,0,0)
    mode, compressed by the volume the band gives up) stiffens the tire: the accelerance
    lies below.
    """
    f = np.array([0.5, 1.0])
    acc = validation.hub_accelerance(seed, f)
    k = abs(static_state(seed)['contact_stiffness_n_per_m'])
    expect = (2 * np.pi * f) ** 2 / k
    np.testing.assert_allclose(acc['vacuo'], expect, rtol=1e-3)
    assert np.all(acc['coupled'] < acc['vacuo'])


def test_measured_peak_rows_pick_the_nearest_maximum():
    """A synthetic curve with known maxima: the nearest one within the span, else none."""
    f = np.arange(20.0, 300.0, 0.5)
    curve = sum(1.0 / (1.0 + ((f - fk) / 2.0) ** 2) for fk in (40.0, 110.0, 150.0, 236.0))
    rows = validation.measured_peak_rows(f, curve, 'free')
    got = {r['measured_hz']: r['model_hz'] for r in rows}
    assert got == {107.0: 110.0, 142.0: 150.0}
    assert rows[0]['residual'] == pytest.approx(110.0 / 107.0 - 1.0)
    rows = validation.measured_peak_rows(f, curve, 'loaded')
    assert rows[0]['model_hz'] == 40.0
    # 40 Hz lies 14 % from 35 Hz: outside a 10 % span.
    rows = validation.measured_peak_rows(f, curve, 'loaded', span=0.1)
    assert rows[0]['model_hz'] is None and rows[0]['residual'] is None
