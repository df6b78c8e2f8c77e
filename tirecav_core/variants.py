"""
Control variants of the reduced modal model: keys, building, an on-disk store.

A *variant* is the reduced modal system (:class:`~tirecav_core.statespace.ModalStateSpace`)
of one combination of the run-time controls (cavity coupled, secondary cavities,
acoustic damping with its loss factor) and, when the tubes open into a coupled cavity,
of one wheel angle of a grid (the mouths turn with the wheel while the patch stays
where it is). :class:`VariantFactory` builds them (assembly, eigen-decomposition,
reduction), by reflection where the grid allows it (:func:`mirror_transform`), and
keeps them; :meth:`VariantFactory.request` builds in the background and returns
futures.

Where the background work runs matters to a real-time stream in the same process: an
assembly is mostly interpreter work, and a thread doing it takes the interpreter lock
from the thread that steps the model, whatever its CPU priority. ``builder='process'``
builds in a separate process (``python -m tirecav_core.variant_builder``, lowest CPU
priority), which hands each variant back through a :class:`VariantStore` on disk: the
stepping process only maps the finished arrays into memory. The store is keyed by the
configuration and by the code that builds, so every process with the same tire (the four
wheels of a car, the next start of a node) shares what any of them built, each variant
built once under a file lock.
"""

from __future__ import annotations

from collections import deque, OrderedDict
from concurrent.futures import Future
from dataclasses import dataclass, replace
import fcntl
import functools
import hashlib
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from typing import (Any, Deque, Dict, Iterable, List, Mapping, NamedTuple, Optional,
                    Sequence, Tuple)

import numpy as np
from numpy.typing import NDArray

from tirecav_core.errors import TirecavError
from tirecav_core.parameters import ModelConfig
from tirecav_core.statespace import ModalStateSpace

#: Modes whose largest output contribution is below this share of the channel's response
#: keep their state but no output row (``ModalStateSpace.reduce(rtol=...)``).
SILENT_RTOL = 1e-6

#: Version of the store's layout; part of every store scope.
STORE_FORMAT = 1

#: Builds that run at once on one store, across processes (the builders of the four
#: wheels of a car share a store). One: with one per core (two here) the nodes' KEEP_ALL
#: reader stalled past the writer's blocking time and a BEST_EFFORT source lost samples
#: while two builders ran (test_realtime.py, on a quiet machine), although the builders
#: run SCHED_IDLE; with one, both passed.
BUILD_SLOTS = 1

#: Age [s] past which a temporary folder of the store is a killed builder's leftover: a
#: variant is written in well under a second (every file of it renews the folder's time).
STALE_TMP_S = 600.0

#: How often a builder waiting for a build slot tries every slot again [s].
SLOT_POLL_S = 0.02

#: Assembled systems with more coordinates than this are decomposed in the basis of
#: their undamped modes up to ``reduction.fmax_hz`` (``ModalStateSpace.from_system(...,
#: basis_fmax_hz=...)``): the two variants of one wheel angle of the real tire with the
#: tubes (1124 coordinates, the two symmetry families coupled) in 3.8 s of CPU against
#: 33.7 s for the whole 2n x 2n eigen-problems (``bench/bench_variant.py``), the FRF
#: within 2e-7 of the channel scale of the exact one over 10-500 Hz
#: (``docs/time-domain.md`` section 4a). The default tire without tubes (680
#: coordinates, the laminated band) takes it too: 0.53 s of CPU against 3.05 s for the
#: exact decomposition, the FRF within 5.3e-7 of the channel scale (without the cavity,
#: 665 coordinates: 0.21 s against 1.89 s, 3e-15). Smaller systems (the seed's, 261
#: coordinates; 524 with the tubes) take the exact decomposition, which costs them
#: little: a first-order problem of 1200 x 1200 takes about a second.
BASIS_MIN_STATES = 600

#: Speed families (:meth:`VariantFactory._family`) a factory keeps.
FAMILIES_KEPT = 2

#: Parameters that never change a variant beyond its key (node plumbing, the run-time
#: controls and the speed, which the key holds): left out of the store scope, so that
#: nodes configured at different speeds share the variants of every speed.
NODE_ONLY = ('wheel_joint', 'frame_id', 'max_gap_s', 'qos_depth', 'qos_history',
             'diagnostics_period_s', 'variant_cache_dir', 'output.wheel_side',
             'cavity.enabled',
             'controls.secondary_cavities.enabled', 'controls.acoustic_damping.enabled',
             'controls.acoustic_damping.loss_factor', 'rolling.speed',
             'reduction.speed_step_kmh')

#: Arrays of a ModalStateSpace kept in the store (V and W, the large ones, are mapped).
_ARRAYS = ('lam', 'weight', 'b', 'c', 'D', 'V', 'W', 'S_static', 'G2', 'G3')
_MAPPED = ('V', 'W')


class VariantBuildError(TirecavError):
    """A variant could not be built (the message names the variant and the cause)."""


class Combo(NamedTuple):
    """One combination of the run-time controls."""

    cavity: bool
    tubes: bool
    damping: bool
    #: Acoustic loss factor [-] when ``damping``, else None.
    loss_factor: Optional[float]


class VariantKey(NamedTuple):
    """
    A combination of the run-time controls, its grid angle if turning, and its speed.

    The speed is held in integer mm/s so that keys compare exactly; it is a point of the
    speed grid of :meth:`VariantFactory.speed_key` (a multiple of
    ``reduction.speed_step_kmh`` or the configured ``rolling.speed``).
    """

    cavity: bool
    tubes: bool
    damping: bool
    #: Acoustic loss factor [-] when ``damping``, else None.
    loss_factor: Optional[float]
    #: Index into the wheel-angle grid (angle ``index * 2 pi / n_angles``), or None for
    #: a combination that does not depend on the wheel angle.
    angle_index: Optional[int]
    #: Forward speed the variant is built at [mm/s] (``rolling.speed``).
    speed_mm_s: int = 0

    @classmethod
    def of(cls, combo: Combo, angle_index: Optional[int] = None,
           speed_mm_s: int = 0) -> 'VariantKey':
        """Return the key of ``combo`` at grid index ``angle_index`` and a speed [mm/s]."""
        return cls(*combo, angle_index, int(speed_mm_s))

    @property
    def speed(self) -> float:
        """Return the forward speed of the variant [m/s]."""
        return self.speed_mm_s / 1000.0

    @property
    def combo(self) -> Combo:
        """Return the control combination."""
        return Combo(self.cavity, self.tubes, self.damping, self.loss_factor)

    def name(self) -> str:
        """Return a file-system name of the key (e.g. ``110_0.03_a5``)."""
        flags = ''.join('1' if f else '0' for f in (self.cavity, self.tubes, self.damping))
        loss = 'none' if self.loss_factor is None else repr(float(self.loss_factor))
        angle = 'none' if self.angle_index is None else f'a{int(self.angle_index)}'
        speed = f'_v{int(self.speed_mm_s)}' if self.speed_mm_s else ''
        return f'{flags}_{loss}_{angle}{speed}'

    def to_json(self) -> list:
        """Return the key as a JSON list."""
        return [bool(self.cavity), bool(self.tubes), bool(self.damping),
                None if self.loss_factor is None else float(self.loss_factor),
                None if self.angle_index is None else int(self.angle_index),
                int(self.speed_mm_s)]

    @classmethod
    def from_json(cls, value: list) -> 'VariantKey':
        """Return the key of :meth:`to_json`."""
        cavity, tubes, damping, loss, index, *speed = value
        return cls(bool(cavity), bool(tubes), bool(damping),
                   None if loss is None else float(loss), None if index is None else int(index),
                   int(speed[0]) if speed else 0)


@dataclass(frozen=True)
class Variant:
    """
    One built control variant.

    Attributes
    ----------
    key : VariantKey
        Its controls and grid angle.
    angle_rad : float
        Wheel angle the model was built at [rad].
    modal : ModalStateSpace
        Reduced continuous modal system.
    preload : ndarray, shape (6,)
        Static wrench of the model [N, N m].

    """

    key: VariantKey
    angle_rad: float
    modal: ModalStateSpace
    preload: NDArray


def combo_of(controls: Mapping[str, Any]) -> Combo:
    """Return the combination of a mapping of the four run-time controls."""
    damping = bool(controls['controls.acoustic_damping.enabled'])
    loss = float(controls['controls.acoustic_damping.loss_factor']) if damping else None
    return Combo(bool(controls['cavity.enabled']),
                 bool(controls['controls.secondary_cavities.enabled']), damping, loss)


# ---------------------------------------------------------------------------- the store

@functools.lru_cache(maxsize=1)
def code_digest() -> str:
    """Return a digest of the code and data that build variants (this package's files)."""
    root = os.path.dirname(os.path.abspath(__file__))
    h = hashlib.sha256()
    for folder, dirs, files in sorted(os.walk(root)):
        dirs[:] = sorted(d for d in dirs if d != '__pycache__')
        for name in sorted(files):
            if name.endswith(('.py', '.yaml', '.csv')):
                path = os.path.join(folder, name)
                h.update(os.path.relpath(path, root).encode())
                with open(path, 'rb') as f:
                    h.update(f.read())
    h.update(f'numpy {np.__version__}'.encode())
    return h.hexdigest()


def scope_of(config: ModelConfig, case: str,
             basis_min_states: int = BASIS_MIN_STATES) -> str:
    """
    Return the store scope of a configuration: a digest of what shapes its variants.

    Every parameter but :data:`NODE_ONLY`, the case, the reduction tolerance, the size
    above which the undamped-mode basis is used, the store format and
    :func:`code_digest` enter it, so a changed tire or a changed build never
    reads a stale variant. The store holds left-hand wheels only: a right-hand one is the
    same variant with its outputs mirrored (:func:`side_variant`), so the four wheels of
    a car share one scope.
    """
    values = {k: (list(v) if isinstance(v, (list, tuple)) else v)
              for k, v in sorted(config.values.items()) if k not in NODE_ONLY}
    text = json.dumps({'values': values, 'case': case, 'silent_rtol': SILENT_RTOL,
                       'basis_min_states': int(basis_min_states),
                       'format': STORE_FORMAT, 'code': code_digest()}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def default_store_root() -> str:
    """
    Return the default store folder.

    ``$TIRECAV_VARIANT_CACHE`` when set, else ``$ROS_HOME/tirecav/variants`` (ROS_HOME
    defaulting to ``~/.ros``, as for ROS logs).
    """
    if os.environ.get('TIRECAV_VARIANT_CACHE'):
        return os.environ['TIRECAV_VARIANT_CACHE']
    ros_home = os.environ.get('ROS_HOME') or os.path.join(os.path.expanduser('~'), '.ros')
    return os.path.join(ros_home, 'tirecav', 'variants')


class VariantStore:
    """
    Built variants on disk, one folder per store scope and key; safe across processes.

    Each variant is a folder of ``.npy`` arrays and a ``meta.json``, written to a
    temporary name and renamed into place, so a reader sees a variant whole or not at
    all. The eigenvector arrays (``V``, ``W``, most of a variant's size) are mapped
    read-only on load: processes that load the same variant share its pages, which the
    kernel may drop and read again. :meth:`lock` serialises the building of one key
    across processes (``fcntl.flock``).

    Parameters
    ----------
    root : str
        Folder of the store (created when missing).
    slots : int
        Builds this process takes part in at once, across processes (:meth:`build_turn`;
        default :data:`BUILD_SLOTS`, more only while no stream runs on the machine).

    """

    def __init__(self, root: str, slots: int = BUILD_SLOTS) -> None:
        self.slots = max(1, int(slots))
        self.root = os.path.abspath(root)
        try:
            os.makedirs(self.root, exist_ok=True)
        except OSError as exc:
            raise TirecavError(f'variant store {self.root!r}: {exc.strerror}') from None

    def path(self, scope: str, key: VariantKey) -> str:
        """Return the folder of ``key`` in ``scope``."""
        return os.path.join(self.root, scope, key.name())

    def contains(self, scope: str, key: VariantKey) -> bool:
        """Return whether ``key`` is stored."""
        return os.path.isfile(os.path.join(self.path(scope, key), 'meta.json'))

    def load(self, scope: str, key: VariantKey) -> Optional[Variant]:
        """Return the stored variant ``key``, or None when it is not stored (or unreadable)."""
        folder = self.path(scope, key)
        try:
            with open(os.path.join(folder, 'meta.json'), encoding='utf-8') as f:
                meta = json.load(f)
            arrays = {name: np.load(os.path.join(folder, f'{name}.npy'),
                                    mmap_mode='r' if name in _MAPPED else None)
                      for name in _ARRAYS}
            preload = np.load(os.path.join(folder, 'preload.npy'))
        except (OSError, ValueError, KeyError):
            return None
        modal = ModalStateSpace(state_labels=tuple(meta['state_labels']),
                                input_names=tuple(meta['input_names']),
                                output_names=tuple(meta['output_names']),
                                fmax_hz=float(meta['fmax_hz']), **arrays)
        return Variant(key=key, angle_rad=float(meta['angle_rad']), modal=modal,
                       preload=preload)

    def save(self, scope: str, variant: Variant) -> None:
        """
        Store ``variant`` (a no-op when another process stored it first).

        It is written into a temporary folder and renamed into place, so a reader sees
        all of it or nothing. Temporary folders that a killed builder left behind (none
        changed for :data:`STALE_TMP_S`) go first.
        """
        final = self.path(scope, variant.key)
        if self.contains(scope, variant.key):
            return
        os.makedirs(os.path.dirname(final), exist_ok=True)
        self._remove_stale(os.path.dirname(final))
        tmp = tempfile.mkdtemp(prefix='.tmp-', dir=os.path.dirname(final))
        try:
            modal = variant.modal
            for name in _ARRAYS:
                np.save(os.path.join(tmp, f'{name}.npy'), np.asarray(getattr(modal, name)))
            np.save(os.path.join(tmp, 'preload.npy'), np.asarray(variant.preload))
            meta = {'key': variant.key.to_json(), 'angle_rad': variant.angle_rad,
                    'state_labels': list(modal.state_labels),
                    'input_names': list(modal.input_names),
                    'output_names': list(modal.output_names),
                    'fmax_hz': float(modal.fmax_hz)}
            with open(os.path.join(tmp, 'meta.json'), 'w', encoding='utf-8') as f:
                json.dump(meta, f)
            try:
                os.rename(tmp, final)
            except OSError:         # stored by another process meanwhile
                if not self.contains(scope, variant.key):
                    raise
        finally:
            if os.path.isdir(tmp):
                shutil.rmtree(tmp, ignore_errors=True)

    @staticmethod
    def _remove_stale(folder: str) -> None:
        """Remove the temporary folders in ``folder`` unchanged for :data:`STALE_TMP_S`."""
        now = time.time()
        try:
            names = [n for n in os.listdir(folder) if n.startswith('.tmp-')]
        except OSError:
            return
        for name in names:
            path = os.path.join(folder, name)
            try:
                stale = now - os.path.getmtime(path) > STALE_TMP_S
            except OSError:         # renamed into place or removed meanwhile
                continue
            if stale:
                shutil.rmtree(path, ignore_errors=True)

    def build_turn(self) -> '_FileLock':
        """
        Return one of the store's :attr:`slots` building slots, taken (all processes).

        While every slot is taken, all are tried again every :data:`SLOT_POLL_S`: a builder
        that blocked on one of them would leave another idle when that one came free
        first (measured: four nodes' builders on two slots left a core idle for 31 of
        the 150 CPU seconds of their start).
        """
        paths = [os.path.join(self.root, f'.building.{i}.lock') for i in range(self.slots)]
        while True:
            for path in paths:
                lock = _FileLock(path)
                if lock.acquire(False):
                    return lock
            time.sleep(SLOT_POLL_S)

    def lock(self, scope: str, key: VariantKey, blocking: bool = True) -> Optional['_FileLock']:
        """
        Take the building lock of ``key``; return it (a context manager) or None.

        With ``blocking=False``, None means another process holds it (it is building).
        """
        os.makedirs(os.path.join(self.root, scope), exist_ok=True)
        lock = _FileLock(os.path.join(self.root, scope, key.name() + '.lock'))
        return lock if lock.acquire(blocking) else None


class _FileLock:
    """An exclusive ``flock`` on a file, released by :meth:`release` or on exit."""

    def __init__(self, path: str) -> None:
        self._fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)

    def acquire(self, blocking: bool) -> bool:
        try:
            fcntl.flock(self._fd, fcntl.LOCK_EX | (0 if blocking else fcntl.LOCK_NB))
        except BlockingIOError:
            os.close(self._fd)
            self._fd = -1
            return False
        return True

    def release(self) -> None:
        if self._fd >= 0:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = -1

    def __enter__(self) -> '_FileLock':
        return self

    def __exit__(self, *exc: Any) -> None:
        self.release()


def side_variant(variant: Variant, side: str) -> Variant:
    """
    Return the variant of a left-hand wheel as the wheel of ``side`` sees it.

    A right-hand wheel is the mirror image of the left-hand one across the x-z plane
    (:func:`tirecav_core.model._mirror`): its assembled system differs only in the signs
    of the fy, mx and mz rows of the output matrices, which no step of the modal
    decomposition or of the reduction depends on, so the modal system is the same with
    those rows of ``c`` and ``D`` and of the preload negated.
    """
    if side == 'left':
        return variant
    from tirecav_core.model import MIRROR
    modal = variant.modal
    return Variant(key=variant.key, angle_rad=variant.angle_rad,
                   modal=replace(modal, c=MIRROR[:, None] * modal.c,
                                 D=MIRROR[:, None] * modal.D, _cache=OrderedDict(),
                                 _lock=threading.Lock()),
                   preload=MIRROR * np.asarray(variant.preload))


# ---------------------------------------------------------------------------- the factory

class VariantFactory:
    """
    Builds, keeps and hands out the control variants of one configuration.

    Parameters
    ----------
    config : ModelConfig
        The configuration; read: ``reduction.fmax_hz``, ``reduction.angle_step_deg``,
        ``controls.secondary_cavities.angles_deg`` and the model.
    case : str
        ``deformed`` or ``free`` (as :func:`tirecav_core.model.build_model`).
    store : VariantStore, optional
        Where built variants are kept across processes; variants found there are
        loaded instead of built.
    builder : str
        Where :meth:`request` builds: ``thread`` (a background thread of this process,
        lowest CPU priority) or ``process`` (a separate process, which needs no store:
        without one it uses a temporary store removed by :meth:`close`).
    basis_min_states : int
        Systems with more coordinates than this take the undamped-mode basis
        (:data:`BASIS_MIN_STATES`); a builder process gets the same value.

    Notes
    -----
    A combination depends on the wheel angle when its tubes open into a coupled cavity
    and the grid has more than one angle; its variants are built on ``n = ceil(360 /
    reduction.angle_step_deg)`` equally spaced angles. Variants of identical assembled
    systems share one modal system; half of a grid is made by reflection of the other
    half (:func:`mirror_partners`).

    """

    def __init__(self, config: ModelConfig, case: str = 'deformed', *,
                 store: Optional[VariantStore] = None, builder: str = 'thread',
                 basis_min_states: int = BASIS_MIN_STATES) -> None:
        if builder not in ('thread', 'process'):
            raise ValueError(f"builder: expected 'thread' or 'process', got {builder!r}")
        if int(basis_min_states) != basis_min_states or basis_min_states < 0:
            raise ValueError(f'basis_min_states: expected an integer >= 0, got '
                             f'{basis_min_states!r}')
        self.config = config
        self.case = case
        self.basis_min_states = int(basis_min_states)
        #: The wheel side of the outputs; variants are built left-handed (side_variant).
        self.side = config.wheel_side
        self._left_config = config.with_values({'output.wheel_side': 'left'})
        values = config.values
        self.fmax_hz = float(values['reduction.fmax_hz'])
        step = float(values['reduction.angle_step_deg'])
        self.n_angles = int(math.ceil(360.0 / step - 1e-9))
        self.angle_step_rad = 2.0 * math.pi / self.n_angles
        #: Speed grid step [m/s] (``reduction.speed_step_kmh``) and the configured speed.
        self.speed_step = float(values['reduction.speed_step_kmh']) / 3.6
        self.configured_speed = float(config.rolling.speed)
        #: The variants take the effective road slope (input ``road-slope``,
        #: ``contact.slope_input``; the deformed tire only).
        self.road_slope = bool(config.contact.slope_input) and case == 'deformed'
        self._mirror = mirror_partners(config.secondary_cavities.angles_deg, self.n_angles)
        self._own_store = None
        if store is None and builder == 'process':
            store = self._own_store = VariantStore(tempfile.mkdtemp(prefix='tirecav-variants-'))
        self.store = store
        self.scope = (scope_of(config, case, self.basis_min_states) if store is not None
                      else '')
        self._builder_kind = builder
        self._lock = threading.Lock()
        #: Counts the variants this factory has taken in (a stand-in chosen before the
        #: count changed may no longer be the nearest built one).
        self.generation = 0
        self._variants: Dict[VariantKey, Variant] = {}
        self._left: Dict[VariantKey, Variant] = {}     # as built and stored
        self._modal_by_digest: Dict[bytes, ModalStateSpace] = {}
        self._families: 'OrderedDict[Combo, Any]' = OrderedDict()
        self._digest_of: Dict[VariantKey, bytes] = {}
        self._futures: Dict[VariantKey, Future] = {}
        self._queue: Deque[VariantKey] = deque()
        self._thread: Optional[threading.Thread] = None
        self._process: Optional[_BuilderProcess] = None
        self._closed = False
        #: ``(key, message)`` of every background build that failed.
        self.background_errors: List[Tuple[VariantKey, str]] = []
        #: Keys built by reflection of their mirror partner.
        self.mirrored: List[VariantKey] = []

    # ------------------------------------------------------------------ keys

    def dependent(self, combo: Tuple) -> bool:
        """Return whether a combination depends on the wheel angle (tubes, coupled)."""
        return bool(combo[0] and combo[1] and self.n_angles > 1)

    def angle_index(self, angle_rad: float) -> int:
        """Return the nearest grid index of a wheel angle [rad]."""
        return int(round(angle_rad / self.angle_step_rad)) % self.n_angles

    def speed_key(self, speed: Optional[float] = None) -> int:
        """
        Return the speed-grid point nearest ``speed`` [m/s] as a key's ``speed_mm_s``.

        The grid is every multiple of ``reduction.speed_step_kmh`` plus the configured
        ``rolling.speed`` itself (so a run at the configured speed is exact); None is the
        configured speed.
        """
        if speed is None:
            chosen = self.configured_speed
        else:
            speed = float(speed)
            grid = round(speed / self.speed_step) * self.speed_step
            chosen = (self.configured_speed
                      if abs(speed - self.configured_speed) <= abs(speed - grid) else grid)
        return int(round(chosen * 1000.0))

    def speed_keys(self, speed: NDArray) -> NDArray:
        """Return :meth:`speed_key` of each speed [m/s] of an array (int64 mm/s)."""
        speed = np.asarray(speed, dtype=float)
        grid = np.round(speed / self.speed_step) * self.speed_step
        chosen = np.where(np.abs(speed - self.configured_speed) <= np.abs(speed - grid),
                          self.configured_speed, grid)
        return np.rint(chosen * 1000.0).astype(np.int64)

    def key(self, combo: Tuple, angle_rad: float = 0.0,
            speed: Optional[float] = None) -> VariantKey:
        """Return the key of ``combo`` at the grid angle and speed nearest the given ones."""
        combo = Combo(*combo)
        index = self.angle_index(angle_rad) if self.dependent(combo) else None
        return VariantKey.of(combo, index, self.speed_key(speed))

    def grid_keys(self, combo: Tuple, speed_mm_s: Optional[int] = None) -> List[VariantKey]:
        """Return the grid keys of a turning ``combo`` at a speed, in :meth:`build_order`."""
        combo = Combo(*combo)
        speed_mm_s = self.speed_key() if speed_mm_s is None else int(speed_mm_s)
        if not self.dependent(combo):
            return [VariantKey.of(combo, None, speed_mm_s)]
        return [VariantKey.of(combo, j, speed_mm_s) for j in self.build_order(speed_mm_s)]

    def build_order(self, speed_mm_s: int = 0) -> List[int]:
        """
        Return the grid indices in the order they are best built: decomposed ones first.

        Nearest to wheel angle 0 first (:func:`_grid_order`), the angles that are
        reflections of another (:meth:`_mirrored`: standing only) after every angle that
        is decomposed: a reflection needs its source, and a builder that took it before
        would wait for the source's build while holding one of the store's slots.
        """
        order = _grid_order(self.n_angles)
        if speed_mm_s != 0:
            return order
        rank = {j: i for i, j in enumerate(order)}

        def reflected(j: int) -> bool:
            partner = self._mirror.get(j)
            return partner is not None and partner[0] != j and rank[partner[0]] < rank[j]
        return [j for j in order if not reflected(j)] + [j for j in order if reflected(j)]

    # ------------------------------------------------------------------ lookups

    def built(self, key: VariantKey) -> Optional[Variant]:
        """Return the variant of ``key`` if it is built in this process, else None."""
        with self._lock:
            return self._variants.get(key)

    @property
    def variants(self) -> Mapping[VariantKey, Variant]:
        """Return a snapshot of the variants built so far, by key."""
        with self._lock:
            return dict(self._variants)

    def nearest_built(self, combo: Tuple, angle_rad: float,
                      speed_mm_s: Optional[int] = None) -> Optional[Variant]:
        """
        Return the built variant of ``combo`` nearest a wheel angle and speed, or None.

        Nearest in speed first (``speed_mm_s``, default the configured speed), then, of
        a turning combination, in wheel angle among those at that speed.
        """
        combo = tuple(combo)
        speed_mm_s = self.speed_key() if speed_mm_s is None else int(speed_mm_s)
        with self._lock:
            candidates = [v for k, v in self._variants.items() if k[:4] == combo]
        best, best_off = None, (math.inf, math.inf)
        for variant in candidates:
            off = (abs(variant.key.speed_mm_s - speed_mm_s),
                   0.0 if variant.key.angle_index is None else
                   abs(math.remainder(angle_rad - variant.angle_rad, 2.0 * math.pi)))
            if off < best_off:
                best, best_off = variant, off
        return best

    def grid_progress(self, combo: Tuple,
                      speed_mm_s: Optional[int] = None) -> Tuple[int, int]:
        """
        Return ``(built, total)`` grid angles of ``combo`` at a speed (default configured).

        ``(0, 0)`` for a combination that does not turn.
        """
        combo = tuple(combo)
        if not self.dependent(combo):
            return 0, 0
        speed_mm_s = self.speed_key() if speed_mm_s is None else int(speed_mm_s)
        with self._lock:
            built = sum(1 for k in self._variants
                        if k[:4] == combo and k.angle_index is not None
                        and k.speed_mm_s == speed_mm_s)
        return built, self.n_angles

    # ------------------------------------------------------------------ building

    def get(self, key: VariantKey) -> Variant:
        """Return variant ``key``, building it in this thread if it is not built yet."""
        hit = self.built(key)
        if hit is not None:
            return hit
        if self.store is None:
            return self._insert(self._build(key))
        found = self.store.load(self.scope, key)
        if found is not None:
            return self._insert(found)
        with self.store.lock(self.scope, key):
            return self.build_held(key)

    def stored(self, key: VariantKey) -> Optional[Variant]:
        """
        Return variant ``key`` if it is built here or in the store, else None (no build).

        A store read maps the large arrays: milliseconds, not an eigen-decomposition.
        """
        hit = self.built(key)
        if hit is not None or self.store is None:
            return hit
        if not self.store.contains(self.scope, key):
            return None
        found = self.store.load(self.scope, key)
        return None if found is None else self._insert(found)

    def try_get(self, key: VariantKey) -> Optional[Variant]:
        """Return variant ``key`` as :meth:`get`, or None if another process builds it now."""
        if self.store is None or self.built(key) is not None:
            return self.get(key)
        found = self.store.load(self.scope, key)
        if found is not None:
            return self._insert(found)
        lock = self.store.lock(self.scope, key, blocking=False)
        if lock is None:
            return None
        with lock:
            return self.build_held(key)

    def build_held(self, key: VariantKey) -> Variant:
        """
        Return variant ``key`` from the store, building and storing it first if missing.

        The caller holds the key's store lock (:meth:`VariantStore.lock`): :meth:`get`,
        :meth:`try_get`, or a builder process that takes the locks of every combination
        of one wheel angle at once.
        """
        found = self.store.load(self.scope, key)
        if found is None:
            self.store.save(self.scope, self._build(key))
            found = self.store.load(self.scope, key)
            if found is None:
                raise VariantBuildError(f'variant {key.name()}: stored but not readable in '
                                        f'{self.store.root}')
            self._share_stored(key, found)
        return self._insert(found)

    def build_now(self, keys: List[VariantKey], later: Sequence[VariantKey] = ()) -> None:
        """
        Build ``keys`` before returning, on both cores when there are several.

        ``later``: keys that will be requested next (:meth:`request`); a builder process
        started here gets them at once, so that its idle cores begin on them.

        The first goes alone (it fills the shared structure and coupling caches), then
        the rest on two threads: the eigen-decompositions release the interpreter lock,
        so a large variant (tubes) and the small ones overlap instead of queueing.
        """
        keys = [k for k in keys if self.built(k) is None]
        if not keys:
            return
        if self._builder_kind == 'process' and self._build_first_in_process(keys, later):
            return
        small = [k for k in keys if k.angle_index is None]
        lead = small[0] if small else keys[0]
        self.get(lead)
        rest = [k for k in keys if k != lead]
        if len(rest) < 2:
            for key in rest:
                self.get(key)
            return
        rest = [k for k in rest if k.angle_index is not None] + \
            [k for k in rest if k.angle_index is None]      # the long one starts first
        from concurrent.futures import ThreadPoolExecutor
        with ThreadPoolExecutor(max_workers=2, thread_name_prefix='tirecav-start') as pool:
            for future in [pool.submit(self.get, key) for key in rest]:
                future.result()

    def _build_first_in_process(self, keys: List[VariantKey],
                                later: Sequence[VariantKey] = ()) -> bool:
        """
        Have a new builder process build ``keys`` first and wait for them; return whether.

        Only before the process exists (a node's start, nothing streaming yet): it builds
        them at this process's priority (the builders of one store at once, each key
        once), then goes on at idle priority with
        what :meth:`request` queues. This process does no eigen-decomposition, and its
        memory never holds one (``docs/node.md``, memory). Keys found in the store are
        read here at once. False (nothing done) once the process runs: a running one
        builds at idle priority, and a later build that must finish before the caller goes
        on is made in this process, as by the other factories.
        """
        with self._lock:
            if self._process is not None and self._process.alive:
                return False
        missing = [k for k in keys if self.stored(k) is None]
        if missing:
            with self._lock:
                futures = [self._futures.setdefault(k, Future()) for k in missing]
                self._process = _BuilderProcess(self, now=missing)
            if later:
                self.request(later)
            for future in futures:
                future.result()         # a VariantBuildError names the key and the reason
        return True

    def request(self, keys: Iterable[VariantKey], first: bool = False) -> List[Future]:
        """
        Build ``keys`` in the background, in the order given; return one future per key.

        With ``first``, the keys go before everything queued so far (a control switch
        waiting for them), those queued already included.

        A key built already gets a finished future; a key requested before gets the
        same future as then. A future's result is the :class:`Variant`; a build that
        fails sets a :class:`VariantBuildError` and is recorded in
        :attr:`background_errors`.
        """
        out, new = [], []
        keys = list(keys)
        with self._lock:
            if self._closed:
                raise VariantBuildError('variant factory closed')
            if first:
                for key in reversed(keys):
                    if key in self._queue:
                        self._queue.remove(key)
            for key in keys:
                future = self._futures.get(key)
                if future is None:
                    future = self._futures[key] = Future()
                    hit = self._variants.get(key)
                    if hit is not None:
                        future.set_result(hit)
                    else:
                        new.append(key)
                        self._queue.append(key)
                out.append(future)
            if first:
                pending = [k for k in keys if not self._futures[k].done()]
                for key in reversed(pending):
                    if key in self._queue:
                        self._queue.remove(key)
                    self._queue.appendleft(key)
        if new or first:
            self._start(first=[k for k in keys if not self._futures[k].done()] if first
                        else ())
        return out

    def pending(self) -> int:
        """Return the number of requested variants not built (nor failed) yet."""
        with self._lock:
            return sum(1 for f in self._futures.values() if not f.done())

    def set_build_slots(self, slots: int) -> None:
        """
        Take part in ``slots`` of the store's builds at once, here and in the builder.

        :data:`BUILD_SLOTS` while a stream runs; one per core while nothing else runs
        on the machine (a node that builds before it subscribes, ``docs/node.md``).
        """
        if self.store is None:
            return
        self.store.slots = max(1, int(slots))
        with self._lock:
            process = self._process
        if process is not None:
            process.set_slots(self.store.slots)

    def wait_ready(self, timeout: Optional[float] = None) -> bool:
        """Wait until every requested variant is built or failed; return whether in time."""
        import concurrent.futures
        with self._lock:
            futures = [f for f in self._futures.values() if not f.done()]
        if not futures:
            return True
        done, not_done = concurrent.futures.wait(futures, timeout)
        return not not_done

    def close(self) -> None:
        """Stop the background builder and remove a temporary store."""
        with self._lock:
            self._closed = True
            self._queue.clear()
            process, self._process = self._process, None
        if process is not None:
            process.stop()
        with self._lock:
            for key, future in self._futures.items():
                if not future.done():
                    future.set_exception(VariantBuildError(f'variant {key.name()}: '
                                                           'factory closed'))
        if self._own_store is not None:
            shutil.rmtree(self._own_store.root, ignore_errors=True)

    # ------------------------------------------------------------------ internals

    def _share_stored(self, key: VariantKey, found: Variant) -> None:
        """After a build was stored: identical systems share the mapped copy, not ours."""
        with self._lock:
            digest = self._digest_of.pop(key, None)
            if digest is not None:
                self._modal_by_digest[digest] = found.modal

    def _insert(self, left: Variant) -> Variant:
        """Keep a left-hand variant; return (and hand out) it as this factory's side."""
        with self._lock:
            if left.key in self._variants:
                return self._variants[left.key]
            self._left[left.key] = left
            variant = self._variants[left.key] = side_variant(left, self.side)
            self.generation += 1
            future = self._futures.get(variant.key)
        if future is not None and not future.done():
            future.set_result(variant)
        return variant

    def _fail(self, key: VariantKey, message: str) -> None:
        with self._lock:
            self.background_errors.append((key, message))
            future = self._futures.get(key)
        if future is not None and not future.done():
            future.set_exception(VariantBuildError(f'variant {key.name()}: {message}'))

    def _config_of(self, combo: Tuple, speed: float = 0.0) -> ModelConfig:
        """Return the left-hand configuration of a control combination at a speed [m/s]."""
        cavity, tubes, damping, loss = combo
        changes = {'cavity.enabled': cavity, 'controls.secondary_cavities.enabled': tubes,
                   'controls.acoustic_damping.enabled': damping, 'rolling.speed': speed}
        if loss is not None:
            changes['controls.acoustic_damping.loss_factor'] = loss
        return self._left_config.with_values(changes)

    def _model(self, combo: Tuple, angle_rad: float, speed: float = 0.0):
        from tirecav_core.model import build_model
        return build_model(self._config_of(combo, speed), case=self.case,
                           wheel_angle_rad=angle_rad, road_slope=self.road_slope)

    def _family(self, combo: Tuple):
        """
        Return the :class:`~tirecav_core.rolling.SpeedFamily` of a combination (kept).

        Built once per combination that does not turn with the wheel, then every grid
        speed of it costs a matrix update and one damped decomposition; the last
        :data:`FAMILIES_KEPT` are kept (about 60 MB each for the real tire).
        """
        from tirecav_core.rolling import SpeedFamily, SpeedForm
        combo = Combo(*combo)
        with self._lock:
            hit = self._families.get(combo)
            if hit is not None:
                self._families.move_to_end(combo)
                return hit
        form = SpeedForm.build(self._config_of(combo), self.case, road_slope=self.road_slope)
        family = SpeedFamily(form, self.fmax_hz)
        with self._lock:
            family = self._families.setdefault(combo, family)
            while len(self._families) > FAMILIES_KEPT:
                self._families.popitem(last=False)
        return family

    def _build(self, key: VariantKey) -> Variant:
        """Assemble and decompose variant ``key`` (or reflect its partner)."""
        index = key.angle_index
        angle = 0.0 if index is None else index * self.angle_step_rad
        if index is None and key.speed_mm_s != 0:
            # a rolling speed of a combination that does not turn with the wheel: in the
            # standing tire's undamped basis (SpeedFamily), no assembly or undamped
            # decomposition per speed (the static state does not depend on the speed)
            family = self._family(key.combo)
            modal = family.at_speed(key.speed).reduce(self.fmax_hz, rtol=SILENT_RTOL)
            return Variant(key=key, angle_rad=0.0, modal=modal,
                           preload=np.asarray(family.form.preload, dtype=float))
        model = self._model(key.combo, angle, key.speed)
        digest = _digest(model.system)
        with self._lock:
            modal = self._modal_by_digest.get(digest)
        # (turning, the reflection th -> -th reverses the rotation: no mirror partner)
        if modal is None and index is not None and key.speed_mm_s == 0:
            modal = self._mirrored(key, model)
            if modal is not None:
                with self._lock:
                    self.mirrored.append(key)
        if modal is None:
            modal = None
            if model.system.n_states > self.basis_min_states:
                try:
                    modal = ModalStateSpace.from_system(model.system,
                                                        basis_fmax_hz=self.fmax_hz)
                except TirecavError:    # undamped modes not real: the exact way below
                    modal = None
            if modal is None:
                modal = ModalStateSpace.from_system(model.system)
            modal = modal.reduce(self.fmax_hz, rtol=SILENT_RTOL)
            with self._lock:
                modal = self._modal_by_digest.setdefault(digest, modal)
        with self._lock:
            self._digest_of[key] = digest
        return Variant(key=key, angle_rad=angle, modal=modal,
                       preload=np.asarray(model.preload, dtype=float))

    def _mirrored(self, key: VariantKey, model) -> Optional[ModalStateSpace]:
        """
        Return grid variant ``key`` as the reflection of a built one, or None.

        The mouths at grid angle k reflected through the patch centre (th -> -th) are
        the mouths at the partner angle m (:func:`mirror_partners`); the tire, the road
        and the cavity are symmetric about that plane, so the system at k is the system
        at m with the sine-type coordinates negated, the tubes renumbered and the
        antisymmetric wrench components negated. That is checked entry by entry on the
        assembled matrices (:func:`mirror_transform`); only then is the modal system at
        m transformed (:func:`mirror_modal`), exactly, instead of decomposed again. Of
        each pair the angle earlier in :func:`_grid_order` is decomposed and the other
        reflected from it (built first when it is not yet).
        """
        partner = self._mirror.get(key.angle_index)
        if partner is None or partner[0] == key.angle_index:
            return None
        rank = _grid_order(self.n_angles)
        if rank.index(partner[0]) > rank.index(key.angle_index):
            return None             # the pair's source, decomposed
        source_key = VariantKey.of(key.combo, partner[0], key.speed_mm_s)
        with self._lock:
            source = self._left.get(source_key)
        if source is None and self.store is not None:
            source = self.store.load(self.scope, source_key)
        if source is None:
            # The source first, whoever asks first and however many build at once: which
            # way a variant is made (and its last digits) never depends on timing.
            try:
                source = self.get(source_key)
            except Exception:       # the source's failure is its own key's to report
                return None
        source_system = self._model(key.combo, source.angle_rad, key.speed).system
        found = mirror_transform(source_system, model.system, partner[1])
        if found is None:
            return None
        return mirror_modal(source.modal, *found, model.system.state_labels)

    def _start(self, first=()) -> None:
        """Make sure the background builder is running (``first``: put those keys first)."""
        if self._builder_kind == 'process':
            with self._lock:
                process = self._process
                if process is None or not process.alive:
                    process = self._process = _BuilderProcess(self)
                keys = [k for k in self._queue if k not in first]
                self._queue.clear()
            # Stored already (another node or `tirecav variants` built them): read here,
            # at once; the builder runs at idle priority and a busy machine may give it
            # no core for many seconds.
            stored = [k for k in list(first) + keys if self.store.contains(self.scope, k)]
            if stored:
                threading.Thread(target=self._load_stored, args=(stored, process),
                                 daemon=True, name='tirecav-variants-load').start()
            process.submit([k for k in keys if k not in stored])
            rest = [k for k in first if k not in stored]
            if rest:
                process.submit(rest, first=True)
            return
        with self._lock:
            if self._thread is not None:
                return
            self._thread = threading.Thread(target=self._work, daemon=True,
                                            name='tirecav-variants')
            self._thread.start()

    def _load_stored(self, keys: List[VariantKey], process: '_BuilderProcess') -> None:
        """Insert stored variants (a thread); what cannot be read goes to the builder."""
        for key in keys:
            found = self.store.load(self.scope, key)
            if found is None:
                process.submit([key], first=True)
            else:
                self._insert(found)

    def _work(self) -> None:
        """Build queued variants (background thread, lowest CPU priority)."""
        try:
            # Linux schedules threads separately: the eigen-decompositions here must not
            # compete with a thread that steps the model in real time.
            os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), 19)
        except (AttributeError, OSError):
            pass
        while True:
            with self._lock:
                if not self._queue or self._closed:
                    self._thread = None
                    return
                key = self._queue.popleft()
            try:
                self.get(key)
            except Exception as exc:        # any failure must not end the thread
                # the queue goes on (a thread that died here would strand it); the step
                # that needs the variant builds it again and raises in its own thread
                self._fail(key, f'{type(exc).__name__}: {exc}')


class _BuilderProcess:
    """
    The separate builder process of a factory and the thread that listens to it.

    Protocol (one JSON object a line): the factory sends ``{"config": values, "case":
    case, "store": root, "scope": scope, "now": [key, ...]}`` once (``now``: built
    first, at the priority the process starts with; ``scope``: the factory's, which the
    process must compute as well: its code is the same), then ``{"keys": [key, ...]}``;
    the process answers
    ``{"done": key}`` once a key is in the store, ``{"error": key, "message": text}``
    when it failed. A process that ends fails every key it had not answered.
    """

    def __init__(self, factory: VariantFactory, now: Sequence[VariantKey] = ()) -> None:
        self._factory = factory
        self._sent: List[VariantKey] = list(now)
        self._answered = set()
        self._io_lock = threading.Lock()
        env = dict(os.environ)
        self._proc = subprocess.Popen(
            [sys.executable, '-m', 'tirecav_core.variant_builder'],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=None, env=env,
            text=True, bufsize=1, close_fds=True)
        self._write({'config': jsonable_values(factory.config.values), 'case': factory.case,
                     'store': factory.store.root, 'slots': factory.store.slots,
                     'basis_min_states': factory.basis_min_states,
                     'scope': factory.scope, 'now': [k.to_json() for k in now]})
        self._listener = threading.Thread(target=self._listen, daemon=True,
                                          name='tirecav-variants-listener')
        self._listener.start()

    @property
    def alive(self) -> bool:
        return self._proc.poll() is None

    def _write(self, message: dict) -> None:
        with self._io_lock:
            try:
                self._proc.stdin.write(json.dumps(message) + '\n')
                self._proc.stdin.flush()
            except (BrokenPipeError, OSError, ValueError):
                pass            # the listener reports the process's end

    def set_slots(self, slots: int) -> None:
        self._write({'slots': int(slots)})

    def submit(self, keys: List[VariantKey], first: bool = False) -> None:
        if not keys:
            return
        with self._io_lock:
            self._sent.extend(keys)
        self._write({'first' if first else 'keys': [k.to_json() for k in keys]})

    def _listen(self) -> None:
        factory = self._factory
        for line in self._proc.stdout:
            try:
                message = json.loads(line)
                key = VariantKey.from_json(message.get('done') or message['error'])
            except (ValueError, KeyError, TypeError):
                continue
            self._answered.add(key)
            if 'done' in message:
                found = factory.store.load(factory.scope, key)
                if found is None:
                    factory._fail(key, f'not readable in {factory.store.root}')
                else:
                    factory._insert(found)
            else:
                factory._fail(key, str(message.get('message', 'failed')))
        status = self._proc.wait()
        with self._io_lock:
            lost = [k for k in self._sent if k not in self._answered]
        for key in lost:
            factory._fail(key, f'builder process ended (exit status {status})')

    def stop(self) -> None:
        try:
            self._proc.stdin.close()
        except OSError:
            pass
        try:
            self._proc.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait(timeout=5.0)


def jsonable_values(values: Mapping) -> dict:
    """Return parameter ``values`` as a plain dict (JSON, pickle), sequences as lists."""
    return {k: (list(v) if isinstance(v, (list, tuple)) else v) for k, v in values.items()}


def _grid_order(n: int) -> List[int]:
    """Return grid indices 0, 1, n-1, 2, n-2, ...: nearest to wheel angle 0 first."""
    order = [0]
    for k in range(1, n // 2 + 1):
        order.append(k)
        if n - k != k:
            order.append(n - k)
    return order


def _digest(system) -> bytes:
    """Return a digest of an AssembledSystem's matrices and labels (identical systems)."""
    h = hashlib.sha256()
    for k in ('M', 'C', 'K', 'K_loss', 'B', 'B_acc', 'Cx', 'D'):
        a = np.ascontiguousarray(getattr(system, k), dtype=float)
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    if system.material_rate is not None:
        h.update(np.ascontiguousarray(system.material_rate, dtype=float).tobytes())
    h.update('\n'.join(system.state_labels + system.input_names
                       + system.output_names).encode())
    return h.digest()


# ---------------------------------------------------------------------------- reflection

#: Agreement of two assembled matrices entry by entry, relative to the geometric mean of
#: the row and column scales (the entries of mirrored systems differ by rounding only).
MIRROR_RTOL = 1e-9


def mirror_partners(angles_deg, n_angles: int) -> Dict[int, Tuple[int, Tuple[int, ...]]]:
    """
    Pair the wheel-angle grid indices whose tube mouths are mirror images.

    Parameters
    ----------
    angles_deg : sequence of float
        Mouth angles th_j0 [deg] at wheel angle 0.
    n_angles : int
        Grid size; grid index k is the wheel angle ``2 pi k / n_angles``.

    Returns
    -------
    dict
        ``k -> (m, perm)``: the mouths at grid angle k reflected through the patch centre
        (``th -> -th``) are the mouths at grid angle m, tube j at k landing on tube
        ``perm[j]`` at m. Indices whose reflection is off the grid are absent.

    """
    th = np.deg2rad(np.asarray(list(angles_deg), dtype=float))
    out: Dict[int, Tuple[int, Tuple[int, ...]]] = {}
    if th.size == 0 or n_angles < 2 or not np.all(np.isfinite(th)):
        return out
    step = 2.0 * math.pi / n_angles
    for k in range(n_angles):
        reflected = -(th + k * step)
        for i in range(th.size):
            # tube 0 lands on tube i: th_0 + m step = -(th_0 + k step) - ... mod 2 pi
            x = (reflected[0] - th[i]) / step
            m = int(round(x))
            if abs(x - m) > 1e-9:
                continue
            m %= n_angles
            at_m = th + m * step
            d = np.abs(np.angle(np.exp(1j * (reflected[:, None] - at_m[None, :]))))
            hit = d < 1e-9
            if np.all(hit.sum(axis=1) == 1) and np.all(hit.sum(axis=0) == 1):
                out[k] = (m, tuple(int(j) for j in np.argmax(hit, axis=1)))
                break
    return out


#: Inputs that the reflection x -> -x (through the patch centre) negates: the fore-aft
#: hub displacement and the effective road slope.
MIRRORED_INPUTS = frozenset({'hub-x', 'road-slope'})


def mirror_transform(source, target, perm: Tuple[int, ...]
                     ) -> Optional[Tuple[NDArray, NDArray, NDArray, NDArray]]:
    """
    Return the reflection that maps AssembledSystem ``source`` onto ``target``, or None.

    ``x_target[i] = sign[i] x_source[idx[i]]``: a coordinate labelled ``...:sin...``
    (sine-type shell and cavity coordinates, odd about the patch centre) changes sign,
    tube ``perm[j]`` of the target is tube j of the source, every other coordinate is
    kept. The reflection x -> -x turns a fore-aft input into its negative (``hub-x``;
    ``road-slope``: a road rising ahead rises behind), so each input has a sign ``P``
    too (:data:`MIRRORED_INPUTS`). With ``T`` that signed permutation, the check is
    ``T M_s T^T = M_t`` (and C, K, K_loss), ``T B_s P = B_t`` (and B_acc),
    ``Cx_t = S Cx_s T^T`` and ``D_t = S D_s P`` with one sign ``S`` per output, entry by
    entry to :data:`MIRROR_RTOL`.

    Returns
    -------
    idx, sign : ndarray, shape (n,)
        The signed permutation.
    out_sign : ndarray, shape (n_out,)
        ``S``.
    in_sign : ndarray, shape (n_in,)
        ``P``.

    """
    if (source.input_names != target.input_names
            or source.output_names != target.output_names):
        return None
    tube_of = {int(p): j for j, p in enumerate(perm)}        # target tube -> source tube
    index = {label: i for i, label in enumerate(source.state_labels)}
    idx = np.empty(len(target.state_labels), dtype=np.int64)
    sign = np.ones(len(target.state_labels))
    for i, label in enumerate(target.state_labels):
        parts = label.split(':')
        if parts[0] == 't' and len(parts) > 1 and parts[1].isdigit():
            j = tube_of.get(int(parts[1]))
            if j is None:
                return None
            parts[1] = str(j)
        j = index.get(':'.join(parts))
        if j is None:
            return None
        idx[i] = j
        if 'sin' in parts:
            sign[i] = -1.0
    if len(set(idx.tolist())) != idx.size or idx.size != len(source.state_labels):
        return None
    for name in ('M', 'C', 'K', 'K_loss'):
        a = getattr(source, name)[np.ix_(idx, idx)] * np.outer(sign, sign)
        if not _agree(a, getattr(target, name)):
            return None
    in_sign = np.array([-1.0 if name in MIRRORED_INPUTS else 1.0
                        for name in source.input_names])
    for name in ('B', 'B_acc'):
        if not _agree(sign[:, None] * getattr(source, name)[idx] * in_sign[None, :],
                      getattr(target, name)):
            return None
    cx = source.Cx[:, idx] * sign[None, :]
    out_sign = np.ones(cx.shape[0])
    for o in range(cx.shape[0]):
        row_s = np.concatenate([cx[o], source.D[o] * in_sign])
        row_t = np.concatenate([target.Cx[o], target.D[o]])
        if not _agree(row_s[None], row_t[None]):
            if not _agree(-row_s[None], row_t[None]):
                return None
            out_sign[o] = -1.0
    return idx, sign, out_sign, in_sign


def _agree(a: NDArray, b: NDArray) -> bool:
    """Return whether two matrices agree entry by entry to :data:`MIRROR_RTOL`."""
    if a.shape != b.shape:
        return False
    if a.size == 0:
        return True
    mag = np.maximum(np.abs(a), np.abs(b))
    scale = np.sqrt(mag.max(axis=1)[:, None] * mag.max(axis=0)[None, :])
    return bool(np.all(np.abs(a - b) <= MIRROR_RTOL * scale))


def mirror_modal(modal: ModalStateSpace, idx: NDArray, sign: NDArray, out_sign: NDArray,
                 in_sign: NDArray, state_labels) -> ModalStateSpace:
    """
    Return the modal system of the reflected assembly (:func:`mirror_transform`).

    With ``T`` the signed permutation and ``T1 = diag(T, T)`` on the first-order state
    ``[z; v]``: ``V' = T1 V``, ``W' = W T1^T``, ``S_static' = T1 S_static``,
    ``G2' = T G2``, ``G3' = T G3``, ``c' = S c``, ``D' = S D``, each input column times
    its sign ``P`` (``in_sign``: ``S_static P``, ``G P``, ``D P``); the eigenvalues are
    unchanged and the modal input matrix ``b = W Bs`` becomes ``b P``.
    """
    n = idx.size
    idx1 = np.concatenate([idx, idx + n])
    sign1 = np.concatenate([sign, sign])
    p = np.asarray(in_sign, dtype=float)[None, :]
    return replace(modal, V=sign1[:, None] * modal.V[idx1], W=modal.W[:, idx1] * sign1[None, :],
                   S_static=sign1[:, None] * modal.S_static[idx1] * p,
                   G2=sign[:, None] * modal.G2[idx] * p, G3=sign[:, None] * modal.G3[idx] * p,
                   c=out_sign[:, None] * modal.c, D=out_sign[:, None] * modal.D * p,
                   b=np.array(modal.b) * p, lam=np.array(modal.lam),
                   state_labels=tuple(state_labels),
                   _cache=OrderedDict(), _lock=threading.Lock())
