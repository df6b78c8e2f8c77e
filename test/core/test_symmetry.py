"""Mirror symmetry of the loaded tire about the patch plane, as the assembled model keeps it."""

import numpy as np

from tirecav_core.model import build_model
from tirecav_core.parameters import ModelConfig


def test_loaded_real_tire_keeps_the_two_families_apart():
    """
    No matrix entry couples a sin-type (odd) coordinate to a cos-type (even) one.

    The tire, its static deflection on a flat road and the patch are symmetric about
    the plane through the patch centre (theta -> -theta), so the odd and even families
    decouple exactly (no tolerance: a round-off entry, such as the ~1e-17 the
    flattened-liner quadrature left, still joins the families); the road drives only
    the even one, so pruning keeps the even family alone.
    """
    cfg = ModelConfig.default()
    full = build_model(cfg, prune=False).system
    odd = np.array(['sin' in label.split(':') for label in full.state_labels])
    for name in ('M', 'C', 'K', 'K_loss'):
        cross = getattr(full, name)[np.ix_(odd, ~odd)]
        assert not np.any(cross), f'{name}: {np.count_nonzero(cross)} odd-even entries'
    pruned = build_model(cfg).system
    assert not any('sin' in label.split(':') for label in pruned.state_labels)
    assert pruned.n_states == int(np.sum(~odd))
