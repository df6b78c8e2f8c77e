"""Tests of tirecav_core.variants: keys, the on-disk store, the builder process."""

import os

import numpy as np
import pytest

from tirecav_core.parameters import ModelConfig
from tirecav_core.variants import (Combo, scope_of, VariantBuildError, VariantFactory,
                                   VariantKey, VariantStore)

#: The small model of test_simulation.py: same code path, builds in about a second.
SMALL = {'model.structure_fmax_hz': 500.0, 'model.cavity_fmax_hz': 900.0,
         'reduction.fmax_hz': 600.0, 'reduction.angle_step_deg': 90.0,
         'controls.secondary_cavities.enabled': True}
TUBES = Combo(True, True, False, None)
F = np.linspace(10.0, 500.0, 60)


@pytest.fixture(scope='module')
def config():
    """Return the small configuration with the tubes on."""
    return ModelConfig.default().with_values(SMALL)


@pytest.fixture(scope='module')
def reference(config):
    """Return the grid of the tubes built in this thread, without a store."""
    factory = VariantFactory(config)
    return {k: factory.get(k) for k in factory.grid_keys(TUBES)}


class _CountingFactory(VariantFactory):
    """A factory that counts the variants it assembles itself."""

    builds = 0

    def _build(self, key):
        type(self).builds += 1
        return super()._build(key)


def assert_same_variant(a, b):
    """Two builds of one variant: equal FRFs and preloads."""
    # Same code, same single-threaded LAPACK: equal to rounding (1e-12 of the largest
    # entry allows for a different summation order in a reloaded array).
    Ha, Hb = a.modal.frf(F), b.modal.frf(F)
    assert np.max(np.abs(Ha - Hb)) <= 1e-12 * np.max(np.abs(Hb))
    np.testing.assert_allclose(a.preload, b.preload, rtol=1e-12, atol=0.0)
    assert a.angle_rad == b.angle_rad and a.modal.state_labels == b.modal.state_labels


def test_key_names_and_json_round_trip():
    """A key has one file name and survives JSON; the combination is its first four."""
    key = VariantKey(True, False, True, 0.03, None)
    assert key.name() == '101_0.03_none'
    assert VariantKey.from_json(key.to_json()) == key
    grid = VariantKey.of(TUBES, 5)
    assert grid.combo == TUBES and grid[:4] == tuple(TUBES) and grid.name() == '110_none_a5'


def test_scope_follows_the_model_not_the_node_plumbing(config):
    """The store scope changes with the tire, not with frame_id or the run-time controls."""
    base = scope_of(config, 'deformed')
    assert scope_of(config.with_values({'frame_id': 'x', 'qos_depth': 10}), 'deformed') == base
    assert scope_of(config.with_values({'cavity.enabled': False}), 'deformed') == base
    assert scope_of(config.with_values({'tire.width': 0.205}), 'deformed') != base
    assert scope_of(config, 'free') != base


def test_store_round_trip_maps_the_eigenvectors(config, reference, tmp_path):
    """A stored variant loads equal to the built one; V and W are read-only maps."""
    factory = VariantFactory(config, store=VariantStore(str(tmp_path)))
    key = VariantKey.of(TUBES, 0)
    loaded = factory.get(key)
    assert_same_variant(loaded, reference[key])
    assert isinstance(loaded.modal.V, np.memmap) and not loaded.modal.V.flags.writeable
    assert factory.store.contains(factory.scope, key)
    again = VariantStore(str(tmp_path)).load(factory.scope, key)
    assert_same_variant(again, reference[key])


def test_a_save_removes_what_a_killed_builder_left_and_nothing_else(
        config, reference, tmp_path):
    """
    A temporary folder unchanged for STALE_TMP_S goes with the next save.

    A recent one (a build being written now) and the stored variants stay.
    """
    import time

    from tirecav_core.variants import STALE_TMP_S
    store = VariantStore(str(tmp_path))
    factory = VariantFactory(config, store=store)
    first, second = factory.grid_keys(TUBES)[:2]
    store.save(factory.scope, reference[first])
    folder = os.path.dirname(store.path(factory.scope, first))
    old, recent = (os.path.join(folder, name) for name in ('.tmp-old', '.tmp-recent'))
    for path in (old, recent):
        os.makedirs(path)
        with open(os.path.join(path, 'V.npy'), 'wb') as f:
            f.write(b'partial')
    then = time.time() - STALE_TMP_S - 60.0
    os.utime(old, (then, then))
    store.save(factory.scope, reference[second])
    assert not os.path.exists(old) and os.path.isdir(recent)
    for key in (first, second):
        assert_same_variant(store.load(factory.scope, key), reference[key])


def test_a_second_factory_loads_instead_of_building(config, tmp_path):
    """Everything the first factory built, a second one on the same store only loads."""
    store = VariantStore(str(tmp_path))
    _CountingFactory.builds = 0
    first = _CountingFactory(config, store=store)
    for key in first.grid_keys(TUBES):
        first.get(key)
    assert _CountingFactory.builds == 4
    second = _CountingFactory(config, store=VariantStore(str(tmp_path)))
    for key in second.grid_keys(TUBES):
        second.get(key)
    assert _CountingFactory.builds == 4


def test_builder_process_builds_the_grid_equal_to_this_thread(config, reference):
    """
    builder='process': every requested key arrives through the store, as built here.

    The process builds in the order given; half the 90 deg grid is reflections there too.
    """
    factory = VariantFactory(config, builder='process')
    try:
        keys = factory.grid_keys(TUBES)
        futures = factory.request(keys)
        assert factory.wait_ready(300.0)
        for key, future in zip(keys, futures):
            assert_same_variant(future.result(), reference[key])
            assert factory.built(key) is future.result()
        assert factory.request(keys[:1])[0].result() is futures[0].result()
        root = factory.store.root
    finally:
        factory.close()
    assert not os.path.exists(root), 'the temporary store outlived the factory'


def test_a_builder_process_that_dies_fails_its_keys_and_is_restarted(
        config, reference, tmp_path):
    """Killed mid-queue, its unanswered keys fail with the reason; a new request works."""
    factory = VariantFactory(config, store=VariantStore(str(tmp_path)), builder='process')
    try:
        keys = factory.grid_keys(TUBES)
        futures = factory.request(keys)
        factory._process._proc.kill()
        factory.wait_ready(60.0)
        failed = [f for f in futures if f.exception() is not None]
        for f in failed:
            with pytest.raises(VariantBuildError, match='builder process ended'):
                f.result()
        assert len(failed) == len(factory.background_errors)
        # failed keys may be asked for again: a new process builds them
        retry = VariantFactory(config, store=factory.store, builder='process')
        try:
            for key, future in zip(keys, retry.request(keys)):
                assert_same_variant(future.result(timeout=300.0), reference[key])
        finally:
            retry.close()
    finally:
        factory.close()


def test_a_right_hand_wheel_shares_the_left_hand_store(config, reference, tmp_path):
    """
    A right-hand factory loads the left-hand variants and mirrors their outputs.

    Equal to the modal system of the right-hand assembly (build_model mirrors fy, mx,
    mz of the outputs): FRF to 1e-12 of its largest entry (the same decomposition; only
    signs differ), preload exactly mirrored; and the store scope is the same.
    """
    from tirecav_core.model import build_model
    from tirecav_core.statespace import ModalStateSpace
    from tirecav_core.variants import SILENT_RTOL
    right_cfg = config.with_values({'output.wheel_side': 'right'})
    assert scope_of(right_cfg, 'deformed') == scope_of(config, 'deformed')
    store = VariantStore(str(tmp_path))
    left = VariantFactory(config, store=store)
    key = VariantKey.of(TUBES, 1)
    left.get(key)
    _CountingFactory.builds = 0
    right = _CountingFactory(right_cfg, store=store).get(key)
    assert _CountingFactory.builds == 0
    model = build_model(right_cfg.with_values({'cavity.enabled': True}),
                        wheel_angle_rad=right.angle_rad)
    direct = ModalStateSpace.from_system(model.system).reduce(left.fmax_hz, rtol=SILENT_RTOL)
    H, Hd = right.modal.frf(F), direct.frf(F)
    assert np.max(np.abs(H - Hd)) <= 1e-12 * np.max(np.abs(Hd))
    np.testing.assert_array_equal(right.preload, model.preload)


def test_the_undamped_basis_grid_reflects_and_builds_in_a_process(config, tmp_path):
    """
    With the undamped-mode basis (basis_min_states=0) the grid behaves as the exact one.

    Reflected variants equal the basis decomposition of their own assembly (FRF to 1e-9
    of the largest entry: two decompositions' rounding, as for the exact grid), a builder
    process makes the same variants as this thread, and the store scope tells the two
    decompositions apart.
    """
    from tirecav_core.model import build_model
    from tirecav_core.statespace import ModalStateSpace
    from tirecav_core.variants import SILENT_RTOL
    here = VariantFactory(config, basis_min_states=0)
    grid = {k: here.get(k) for k in here.grid_keys(TUBES)}
    assert here.mirrored
    for key in here.mirrored:
        variant = grid[key]
        system = build_model(config, wheel_angle_rad=variant.angle_rad).system
        direct = ModalStateSpace.from_system(system, basis_fmax_hz=here.fmax_hz).reduce(
            here.fmax_hz, rtol=SILENT_RTOL)
        H, Hd = variant.modal.frf(F), direct.frf(F)
        assert np.max(np.abs(H - Hd)) <= 1e-9 * np.max(np.abs(Hd)), key
    assert scope_of(config, 'deformed', 0) != scope_of(config, 'deformed')
    factory = VariantFactory(config, store=VariantStore(str(tmp_path)), builder='process',
                             basis_min_states=0)
    try:
        keys = factory.grid_keys(TUBES)
        for key, future in zip(keys, factory.request(keys)):
            assert_same_variant(future.result(timeout=300.0), grid[key])
    finally:
        factory.close()


def test_build_now_in_a_builder_process_builds_the_start_up_keys_there(
        config, reference, tmp_path):
    """
    builder='process': the keys a caller waits for are built by the new process, not here.

    Equal to this thread's builds (:func:`assert_same_variant`), none assembled in this
    process, and the keys queued behind (``later``) arrive through the same process.
    """
    keys = [VariantKey.of(Combo(True, False, False, None)),
            VariantKey.of(Combo(False, True, False, None))]
    here = VariantFactory(config)
    expected = {k: here.get(k) for k in keys}
    _CountingFactory.builds = 0
    factory = _CountingFactory(config, store=VariantStore(str(tmp_path)), builder='process')
    try:
        grid = factory.grid_keys(TUBES)
        factory.build_now(keys, later=grid)
        assert _CountingFactory.builds == 0
        for key in keys:
            assert_same_variant(factory.built(key), expected[key])
        assert factory.wait_ready(300.0)
        for key in grid:
            assert_same_variant(factory.built(key), reference[key])
        assert _CountingFactory.builds == 0
    finally:
        factory.close()


def test_a_builder_process_of_other_code_fails_every_key_saying_so(config, tmp_path):
    """A builder whose store scope is not the factory's (code changed meanwhile) says so."""
    factory = VariantFactory(config, store=VariantStore(str(tmp_path)), builder='process')
    factory.scope = 'not-this-code'
    try:
        with pytest.raises(VariantBuildError, match='restart the node'):
            factory.build_now([VariantKey.of(Combo(True, False, False, None))])
    finally:
        factory.close()
