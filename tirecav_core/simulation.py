"""
The stepping engine shared by the node and by batch replay.

A :class:`Simulator` holds the reduced modal state-space (``statespace.py``) of every
control variant the node may switch to, and integrates road samples with the exact
cubic-hold discretization of each interval. :meth:`Simulator.step` takes one
sample (the node); :meth:`Simulator.run` takes a record and gives the same numbers,
vectorised over runs of regularly spaced samples.

Bad-input rules (one status per sample; ``docs/time-domain.md``):

``ok``
    Integrated normally.
``rejected_nonfinite``
    A stamp, height, hub displacement or wheel angle is NaN, infinite or not a number:
    the sample is dropped, the state is unchanged, the wrench is the last one (zeros
    before the first sample).
``rejected_stamp``
    The stamp is not later than the last accepted one (by at least 1 ns): dropped as
    above.
``reset_gap``
    The interval exceeds ``max_gap_s``: the state is reset to the static equilibrium of
    this sample's input, which becomes the new start (no transient is invented over
    the gap).
``loss_of_contact``
    The total normal contact force ``W + k eps`` (static load W, held-patch stiffness k,
    ``eps = road - hub``) is no longer compressive, i.e. ``W / k + eps <= 0``: the tire
    would leave the road. The road input is replaced by ``hub - W / k`` (zero normal
    force), the wrench is computed with it and the sample is flagged; a linear model
    cannot describe the flight phase.

Intervals are measured in whole nanoseconds (the resolution of ROS stamps), so that
equal intervals share one cached discretization and :meth:`Simulator.run` reproduces
:meth:`Simulator.step` exactly.
"""

from __future__ import annotations

from concurrent.futures import Future, InvalidStateError
from dataclasses import dataclass, field
import math
import time
from typing import Any, Dict, List, Mapping, Optional, Tuple

import numpy as np
from numpy.typing import NDArray

from tirecav_core.errors import InputError, ParameterError
from tirecav_core.parameters import ModelConfig, REGISTRY
from tirecav_core.statespace import HOLD_SAMPLES, ModalStateSpace
from tirecav_core.status import Status, STEP_STATUSES
# Re-exported: the variant vocabulary lived here before it had a module of its own.
from tirecav_core.variants import (_grid_order, Combo, combo_of,  # noqa: F401
                                   mirror_modal, mirror_partners, mirror_transform,
                                   SILENT_RTOL, Variant, VariantBuildError, VariantFactory,
                                   VariantKey, VariantStore)

#: The run-time parameters the simulator switches between.
RUNTIME_CONTROLS = ('cavity.enabled', 'controls.secondary_cavities.enabled',
                    'controls.acoustic_damping.enabled', 'controls.acoustic_damping.loss_factor')
#: Step statuses (:class:`~tirecav_core.status.Status`, str-valued);
#: :attr:`BatchResult.status` holds their indices.
STATUSES: Tuple[Status, ...] = STEP_STATUSES
OK, REJECTED_NONFINITE, REJECTED_STAMP, RESET_GAP, LOSS_OF_CONTACT = range(5)
#: Resolution of the sample intervals [s] (ROS stamps count nanoseconds).
NS = 1e-9
#: Input hold of the time integration (``ModalStateSpace.discretize``): the causal
#: Lagrange cubic through the last four samples (``docs/time-domain.md``, section 5).
HOLD = 'cubic'
#: Input samples before the previous one that the hold weighs.
N_HISTORY = HOLD_SAMPLES[HOLD] - 2
#: A step at a substituted wheel angle or speed looks for the asked variant in the store
#: again after this long [s] (or as soon as this process takes in any variant): one
#: store lookup per 20 ms of stream instead of one per sample.
MISS_RECHECK_S = 0.02


@dataclass(frozen=True)
class StepResult:
    """
    Outcome of one sample.

    Attributes
    ----------
    wrench : ndarray, shape (6,)
        fx, fy, fz [N], mx, my, mz [N m] applied by the tire to the hub about the
        spindle point, as a perturbation about :attr:`Simulator.preload`; always finite.
    status : str
        One of :data:`STATUSES`.
    message : str
        Explanation for any status other than ``ok`` (empty otherwise).

    """

    wrench: NDArray
    status: str
    message: str = ''


@dataclass(frozen=True)
class BatchResult:
    """
    Outcome of :meth:`Simulator.run`.

    Attributes
    ----------
    t : ndarray, shape (N,)
        The stamps as given [s].
    wrench : ndarray, shape (N, 6)
        Wrench per sample (as in :class:`StepResult`) [N, N m].
    status : ndarray of int8, shape (N,)
        Index into :data:`STATUSES` per sample.
    events : list of (int, str, str)
        ``(index, status, message)`` for every sample whose status is not ``ok``.

    """

    t: NDArray
    wrench: NDArray
    status: NDArray
    events: List[Tuple[int, str, str]] = field(default_factory=list)

    def status_names(self) -> NDArray:
        """Return the status of every sample as text."""
        return np.asarray(STATUSES, dtype=object)[self.status]


def _finite(value: Any) -> Optional[float]:
    """Return ``float(value)`` if it is a finite real number, else None."""
    if isinstance(value, bool):
        return None
    try:
        x = float(value)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


class Simulator:
    """
    Spindle wrench from road samples, one exact interval at a time.

    Parameters
    ----------
    config : ModelConfig
        Model and node configuration. Read: ``max_gap_s``, ``reduction.fmax_hz``,
        ``reduction.angle_step_deg`` and the initial values of :data:`RUNTIME_CONTROLS`.
    case : str
        ``deformed`` (inputs road height and hub displacement [m]) or ``free`` (point
        force [N] and hub displacement [m]; no contact rule).

    background : bool
        Build the rotating-tube variants (the wheel-angle grids) in the background
        (default) instead of in the constructor; every other control combination is
        built in the constructor either way.
    switchable : bool
        Prepare every control combination for run-time switches (default, the node).
        False prepares only the configured one (with its wheel-angle grid): batch
        replay, which never switches; :meth:`set_controls` then builds on demand.
    missing_angle : str
        What a step does when the wheel-angle grid variant it needs is not built yet:
        ``build`` it there and then (default: results never depend on timing), or use
        the ``nearest`` grid angle built so far (the node: a real-time stream must not
        wait seconds for an eigen-decomposition while the background fills the grid).
        Substitutions are counted in :attr:`grid_substitutions`, the largest angle
        offset they used in :attr:`grid_substitution_max_deg`; with no angle of the
        combination built yet, the step builds one.
    factory : VariantFactory, optional
        Where the variants come from (default: a new one with ``builder`` and
        ``store``); the node passes one that builds in a separate process.
    builder, store
        Passed to a new :class:`~tirecav_core.variants.VariantFactory`.

    Notes
    -----
    Every combination of ``cavity.enabled`` x ``controls.secondary_cavities.enabled`` x
    ``controls.acoustic_damping.enabled`` is prepared for the configured acoustic loss
    factor in the constructor; the rotating-tube grids follow in the background (a step
    or switch that needs one not built yet builds it itself, so results never depend
    on timing). Variants that depend on the wheel angle (tubes in
    a coupled cavity) are built on a grid of ``n = ceil(360 /
    reduction.angle_step_deg)`` equally spaced angles and the nearest grid angle is used
    (error bound in ``docs/time-domain.md``).

    """

    def __init__(self, config: ModelConfig, case: str = 'deformed', *,
                 background: bool = True, switchable: bool = True,
                 missing_angle: str = 'build', factory: Optional[VariantFactory] = None,
                 builder: str = 'thread', store: Optional[VariantStore] = None) -> None:
        if missing_angle not in ('build', 'nearest'):
            raise ParameterError('missing_angle', f"expected 'build' or 'nearest', got "
                                 f'{missing_angle!r}')
        self._missing_angle = missing_angle
        #: Steps that used a neighbouring grid angle (``missing_angle='nearest'``; one
        #: per regular run of :meth:`run`), counted on the stepping thread only.
        self.grid_substitutions = 0
        #: Largest wheel-angle offset of those substitutions [deg].
        self.grid_substitution_max_deg = 0.0
        #: Steps that used a variant of another grid speed than the one asked for
        #: (``missing_angle='nearest'`` while it is built), and the largest speed offset
        #: they used [m/s].
        self.speed_substitutions = 0
        self.speed_substitution_max = 0.0
        self._config = config
        self._case = case
        values = config.values
        self.max_gap_s = float(values['max_gap_s'])
        self.factory = factory if factory is not None else VariantFactory(
            config, case, store=store, builder=builder)
        self.fmax_hz = self.factory.fmax_hz
        self.n_angles = self.factory.n_angles
        self.angle_step_rad = self.factory.angle_step_rad
        #: Effective rolling radius r_e [m]: a wheel speed [rad/s] times r_e is the speed.
        from tirecav_core.model import rolling_radius_of
        self.rolling_radius = rolling_radius_of(config, case)
        #: The variants take the effective road slope as their third input
        #: (``contact.slope_input``): :meth:`step` and :meth:`run` pass it on.
        self.road_slope = self.factory.road_slope
        # speed-grid point [mm/s] the steps ask for, and the (combo, speed) requested
        self._speed_mm = self.factory.speed_key()
        self._speed_asked: set = set()
        #: Misses of the stepping lookups: key -> (stand-in, factory generation, time to
        #: look again), so that a run at a substituted angle or speed neither stats the
        #: store nor scans the built variants every sample (:data:`MISS_RECHECK_S`).
        self._misses: Dict[VariantKey, Tuple[Variant, int, float]] = {}
        self._speed_seen: Optional[int] = None
        self._speed_last: Optional[float] = None
        self._background = background
        self._switchable = switchable
        self._prepared: set = set()
        self._controls = {
            'cavity.enabled': config.cavity.enabled,
            'controls.secondary_cavities.enabled': config.secondary_cavities.enabled,
            'controls.acoustic_damping.enabled': config.acoustic_damping.enabled,
            'controls.acoustic_damping.loss_factor': config.acoustic_damping.loss_factor,
        }
        # Loss of contact is judged by force: the normal force W + k eps of the static
        # state stops being compressive at eps = -W / k (StaticContact.release_depth).
        from tirecav_core.model import release_depth
        self._h_bar = release_depth(config) if case == 'deformed' else None
        self._turning = self._dependent(self._combo_key(self._controls))
        # (id of a modal system, interval [ns]) -> (that system, its regular discretization)
        self._regular: Dict[tuple, tuple] = {}
        self._last_angle = 0.0
        self._prepare(config.acoustic_damping.loss_factor, all_combinations=True)
        self._variant = self._lookup(self._controls, 0.0)
        self._pending: Optional[Dict[str, Any]] = None
        self.reset()

    # ------------------------------------------------------------------ variants

    def _combo_key(self, controls: Mapping[str, Any]) -> Combo:
        return combo_of(controls)

    def _prepare(self, loss: float, all_combinations: bool) -> None:
        """
        Make the variants with acoustic loss factor ``loss`` (and, first, all others).

        The variant of the current controls and every combination that does not turn
        with the wheel are built here (one small eigen-problem each, so that switching
        the cavity or the acoustic damping is immediate from the first sample); the
        wheel-angle grids follow in the background when ``background`` is set (a step
        or a switch that needs a variant not built yet builds it itself, so results
        never depend on timing), otherwise here as well.
        """
        combos = []
        for cavity in (True, False):
            for tubes in (True, False):
                combos.append(Combo(cavity, tubes, True, float(loss)))
                if all_combinations:
                    combos.append(Combo(cavity, tubes, False, None))
        current = self._combo_key(self._controls)
        if not self._switchable:
            combos = [c for c in combos if c == current] or [current]
        combos.sort(key=lambda c: c != current)
        self._prepared.update(combos)
        factory = self.factory
        first = [factory.key(combos[0])] if all_combinations else []
        now = first + [factory.key(c) for c in combos if not factory.dependent(c)]
        # angle by angle, so that the combinations that differ only in their loss factors
        # share one undamped decomposition (assembly._undamped_modes), and the reflected
        # angles after the decomposed ones (mirror_partners, VariantFactory.build_order)
        grids = [VariantKey.of(c, j) for j in factory.build_order()
                 for c in combos if factory.dependent(c)]
        later = [k for k in grids if k not in now]
        factory.build_now(list(dict.fromkeys(now)), later=later if self._background else ())
        if self._background:
            factory.request(later)
        else:
            for key in later:
                factory.get(key)

    def wait_ready(self, timeout: Optional[float] = None) -> bool:
        """
        Wait until every queued variant is built; return whether it finished in time.

        Parameters
        ----------
        timeout : float, optional
            Longest wait [s] (None: no limit).

        """
        return self.factory.wait_ready(timeout)

    @property
    def background_errors(self) -> List[Tuple[VariantKey, str]]:
        """Return ``(key, message)`` of every background build that failed."""
        return list(self.factory.background_errors)

    @property
    def mirrored(self) -> List[VariantKey]:
        """Return the keys built by reflection of their mirror partner."""
        return list(self.factory.mirrored)

    def prepare_loss_factor(self, value: float) -> None:
        """
        Assemble the variants for a new acoustic loss factor (off the hot path).

        Call it from any thread before :meth:`set_controls` switches to the value;
        :meth:`step` keeps running on the current variant meanwhile.

        Parameters
        ----------
        value : float
            ``controls.acoustic_damping.loss_factor`` [-].

        """
        target = self._with_loss(value)
        self._prepare_combos(target)
        self._lookup(target, self._last_angle)

    def _with_loss(self, value: float) -> Dict[str, Any]:
        value = REGISTRY['controls.acoustic_damping.loss_factor'].validate(value)
        return dict(self._controls, **{'controls.acoustic_damping.enabled': True,
                                       'controls.acoustic_damping.loss_factor': value})

    def _prepare_combos(self, controls: Mapping[str, Any]) -> None:
        """Queue the variants of the loss factor of ``controls`` if they are new."""
        combo = self._combo_key(controls)
        if combo.damping and combo not in self._prepared:
            self._prepare_background(combo.loss_factor)

    def _prepare_background(self, loss: float) -> None:
        """Request every variant of a new loss factor in the background."""
        combos = [Combo(cavity, tubes, True, float(loss))
                  for cavity in (True, False) for tubes in (True, False)]
        if not self._switchable:
            current = self._combo_key(self._with_loss(loss))
            combos = [c for c in combos if c == current]
        self._prepared.update(combos)
        keys = [self.factory.key(c) for c in combos if not self.factory.dependent(c)]
        keys += [VariantKey.of(c, j) for j in self.factory.build_order()
                 for c in combos if self.factory.dependent(c)]
        if self._background:
            self.factory.request(keys)
        else:
            for key in keys:
                self.factory.get(key)

    def request(self, controls: Mapping[str, Any], wheel_angle: float = 0.0) -> Future:
        """
        Prepare a switch to ``controls`` in the background; return a future of readiness.

        The future's result is True once :meth:`is_ready` holds for ``controls`` at
        ``wheel_angle`` [rad] (a switch then needs no assembly); it raises
        :class:`~tirecav_core.variants.VariantBuildError` when the variant could not be
        built. Nothing is built in the calling thread.
        """
        merged = dict(self._controls)
        merged.update(controls)
        self._prepare_combos(merged)
        combo = self._combo_key(merged)
        factory = self.factory
        if factory.dependent(combo) and self._missing_angle == 'nearest':
            keys = factory.grid_keys(combo, self._speed_mm)
            # nearest the wheel first; ready with the first one built
            index = factory.angle_index(wheel_angle)
            keys.sort(key=lambda k: abs(math.remainder(
                (k.angle_index - index) * self.angle_step_rad, 2.0 * math.pi)))
            return _first_of(factory.request(keys, first=True))
        key = self._key(combo, wheel_angle, self._speed_mm)
        return _first_of(factory.request([key], first=True))

    def _angle_index(self, angle_rad: float) -> int:
        """Return the nearest grid index of a wheel angle [rad]."""
        return self.factory.angle_index(angle_rad)

    def _dependent(self, combo: tuple) -> bool:
        """Return whether a combination depends on the wheel angle (tubes, coupled)."""
        return self.factory.dependent(combo)

    def _key(self, combo: Combo, angle_rad: float, speed_mm: int) -> VariantKey:
        """Return the key of ``combo`` at a wheel angle [rad] and grid speed [mm/s]."""
        index = self.factory.angle_index(angle_rad) if self._dependent(combo) else None
        return VariantKey.of(combo, index, speed_mm)

    def _lookup(self, controls: Mapping[str, Any], angle_rad: float,
                count: bool = False, speed_mm: Optional[int] = None) -> Variant:
        """
        Return the variant of ``controls`` at a wheel angle and grid speed.

        ``count``: a step's lookup (substitutions are counted). ``speed_mm`` defaults
        to the speed the steps ask for.
        """
        combo = self._combo_key(controls)
        factory = self.factory
        speed_mm = self._speed_mm if speed_mm is None else speed_mm
        key = self._key(combo, angle_rad, speed_mm)
        if self._missing_angle == 'nearest' and (
                key.angle_index is not None or speed_mm != factory.speed_key()):
            miss = self._misses.get(key)
            now = time.monotonic()
            if miss is not None and miss[1] == factory.generation and now < miss[2]:
                hit = miss[0]
            else:
                hit = self._find(key, combo, angle_rad, speed_mm)
                if hit is not None and hit.key != key:
                    self._misses[key] = (hit, factory.generation, now + MISS_RECHECK_S)
                else:
                    self._misses.pop(key, None)
            if hit is not None:
                if count and hit.key.angle_index != key.angle_index:
                    self.grid_substitutions += 1
                    off = abs(math.remainder(angle_rad - hit.angle_rad, 2.0 * math.pi))
                    self.grid_substitution_max_deg = max(self.grid_substitution_max_deg,
                                                         math.degrees(off))
                if count and hit.key.speed_mm_s != speed_mm:
                    self.speed_substitutions += 1
                    self.speed_substitution_max = max(
                        self.speed_substitution_max,
                        abs(hit.key.speed_mm_s - speed_mm) / 1000.0)
                return hit
        return factory.get(key)

    def _find(self, key: VariantKey, combo: Combo, angle_rad: float,
              speed_mm: int) -> Optional[Variant]:
        """Return variant ``key`` if stored, else the nearest built one (None: none)."""
        factory = self.factory
        # in the store (another node, an earlier run, `tirecav variants`): read it now,
        # so that what the steps compute does not depend on timing
        hit = factory.stored(key)
        if hit is None and speed_mm != factory.speed_key():
            # a speed the constructor did not prepare: in the background, or here
            # when there is none (then results never depend on timing either)
            if self._background:
                self._ask_speed(combo, speed_mm, angle_rad)
            else:
                hit = factory.get(key)
        if hit is None:
            hit = factory.nearest_built(combo, angle_rad, speed_mm)
        return hit

    def _ask_speed(self, combo: Combo, speed_mm: int, angle_rad: float,
                   came_from: Optional[int] = None) -> None:
        """
        Request the variants of ``combo`` at a grid speed and its neighbours, in the background.

        The grid speed first (the whole wheel-angle grid of a turning combination, nearest
        the wheel first), then the one beyond it in the direction the speed moved from
        ``came_from`` (a ramp finds it built), both before anything queued, then the one
        behind. Each (combination, speed) is requested once.
        """
        factory = self.factory
        index = factory.angle_index(angle_rad)
        side = 1.0 if came_from is None or speed_mm >= came_from else -1.0
        step = factory.speed_step
        order = [speed_mm, factory.speed_key(speed_mm / 1000.0 + side * step),
                 factory.speed_key(speed_mm / 1000.0 - side * step)]
        first, later = [], []
        for rank, mm in enumerate(order):
            if (combo, mm) in self._speed_asked:
                continue
            self._speed_asked.add((combo, mm))
            keys = factory.grid_keys(combo, mm)
            if self._dependent(combo):
                keys.sort(key=lambda k: abs(math.remainder(
                    (k.angle_index - index) * self.angle_step_rad, 2.0 * math.pi)))
            (first if rank < 2 else later).extend(keys)
        try:
            if first:
                factory.request(first, first=True)
            if later:
                factory.request(later)
        except VariantBuildError:       # factory closed: the nearest built stays in use
            pass

    def grid_progress(self, controls: Optional[Mapping[str, Any]] = None) -> Tuple[int, int]:
        """
        Return ``(built, total)`` grid angles of a control combination (default: active).

        ``(0, 0)`` for a combination that does not depend on the wheel angle.
        """
        merged = dict(self._controls)
        merged.update(controls or {})
        return self.factory.grid_progress(self._combo_key(merged), self._speed_mm)

    def is_ready(self, controls: Mapping[str, Any], wheel_angle: float = 0.0) -> bool:
        """
        Return whether switching to ``controls`` at ``wheel_angle`` [rad] needs no assembly.

        ``controls`` holds the run-time parameters (missing ones keep their current
        values). With ``missing_angle='nearest'`` a rotating-tube combination is ready
        once any angle of its grid is built.
        """
        merged = dict(self._controls)
        merged.update(controls)
        combo = self._combo_key(merged)
        if self._dependent(combo) and self._missing_angle == 'nearest':
            return self.grid_progress(merged)[0] > 0
        return self.factory.built(self._key(combo, wheel_angle, self._speed_mm)) is not None

    @property
    def variants(self) -> Mapping[VariantKey, Variant]:
        """Return a snapshot of the variants built so far, by key."""
        return self.factory.variants

    def close(self) -> None:
        """Stop the background building (the simulator still steps what is built)."""
        self.factory.close()

    # ------------------------------------------------------------------ controls

    @property
    def controls(self) -> Mapping[str, Any]:
        """Return the values of the four run-time parameters (as last set)."""
        return dict(self._controls)

    @property
    def preload(self) -> NDArray:
        """Return the static wrench on the hub, shape (6,) [N, N m]."""
        return self._variant.preload.copy()

    @property
    def variant(self) -> Variant:
        """Return the variant in use."""
        return self._variant

    def set_controls(self, values: Mapping[str, Any]) -> None:
        """
        Change run-time controls; the change takes effect at the next step.

        States of coordinates present in both variants are carried over through the
        physical coordinates of the assembled systems; coordinates only in the new
        variant start at their static equilibrium.

        Parameters
        ----------
        values : mapping
            Some of :data:`RUNTIME_CONTROLS` with their new values.

        Raises
        ------
        ParameterError
            For an unknown name or an invalid value; nothing changes then.

        """
        new = dict(self._controls)
        for name, value in values.items():
            if name not in RUNTIME_CONTROLS:
                raise ParameterError(name, f'not a run-time control; expected one of '
                                     f'{", ".join(RUNTIME_CONTROLS)}')
            new[name] = REGISTRY[name].validate(value)
        if new['controls.acoustic_damping.enabled']:
            self.prepare_loss_factor(new['controls.acoustic_damping.loss_factor'])
        self._controls = new
        self._turning = self._dependent(self._combo_key(new))
        target = self._lookup(new, self._last_angle)   # built now if not ready yet
        if self._t is None:
            self._variant = target
            self._pending = None
        else:
            self._pending = new

    def _switch(self, target: Variant) -> None:
        """Carry the state of the current variant over to ``target``."""
        old = self._variant
        if target.modal is old.modal:
            self._variant = target
            return
        if self._t is not None:
            self._q = map_state(old.modal, target.modal, self._q, self._u, self._slope_now())
        self._variant = target

    # ------------------------------------------------------------------ stepping

    def reset(self) -> None:
        """Forget the state: the next accepted sample starts at static equilibrium."""
        self._t: Optional[float] = None
        self._q: Optional[NDArray] = None
        self._u: Optional[NDArray] = None
        # the input's time derivative at the last sample is slope @ window (computed when a
        # switch needs it): the hold's slope weights and the samples of the last interval
        self._slope: Optional[NDArray] = None
        self._window: Tuple[NDArray, ...] = ()
        # the N_HISTORY inputs before the previous one (oldest first) and the intervals
        # [ns] ending at each of them and at the previous one (None: at rest before a
        # start, taken equal to the next interval)
        self._uh: Tuple[NDArray, ...] = ()
        self._dh: Tuple[Optional[int], ...] = ()
        self._y = np.zeros(len(self._variant.modal.output_names))

    def _inputs(self, road: float, hub: float,
                slope: float = 0.0) -> Tuple[NDArray, int, str]:
        """Return the (clipped) input vector, status and message of valid numbers."""
        tail = (slope,) if self.road_slope else ()
        if self._h_bar is not None and self._h_bar + (road - hub) <= 0.0:
            clipped = hub - self._h_bar
            msg = (f'loss of contact: normal force W + k (road - hub) is not compressive '
                   f'(W / k + road - hub = {self._h_bar + road - hub:.6g} m <= 0); road '
                   f'clipped from {road:.6g} m to {clipped:.6g} m')
            # (without contact there is no traction for the road plane to turn)
            return np.array([clipped, hub] + [0.0] * len(tail)), LOSS_OF_CONTACT, msg
        return np.array((road, hub) + tail), OK, ''

    def step(self, t: float, road: float, hub: float = 0.0,
             wheel_angle: float = 0.0, speed: Optional[float] = None,
             slope: float = 0.0) -> StepResult:
        """
        Integrate one sample.

        Parameters
        ----------
        t : float
            Stamp [s] (seconds since any fixed origin; keep it small enough that
            nanoseconds are resolved, e.g. relative to the first sample).
        road : float
            Road height under the patch [m] (``free`` case: point force [N]).
        hub : float
            Hub vertical displacement [m].
        wheel_angle : float
            Wheel angle phi [rad] (positive rolling forward).
        speed : float, optional
            Forward speed V [m/s] (None: ``rolling.speed``). The variant of the nearest
            grid speed is used (:meth:`VariantFactory.speed_key`); a change of grid speed
            carries the state over as a control switch does.
        slope : float
            Effective forward road slope beta [rad] (:mod:`tirecav_core.enveloping`);
            used when the variants take it (:attr:`road_slope`), else ignored.

        Returns
        -------
        StepResult

        """
        if not self.road_slope:
            slope = 0.0                 # not an input of these variants: ignored
        vals = [_finite(v) for v in (t, road, hub, wheel_angle,
                                     0.0 if speed is None else speed, slope)]
        if any(v is None for v in vals):
            names = ('stamp', 'road', 'hub', 'wheel_angle', 'speed', 'slope')
            bad = ', '.join(f'{n}={x!r}' for n, x, v in zip(
                names, (t, road, hub, wheel_angle, speed, slope), vals) if v is None)
            return StepResult(self._y.copy(), STATUSES[REJECTED_NONFINITE],
                              f'not a finite number: {bad}')
        t, road, hub, angle = vals[:4]
        slope = vals[5]
        self._last_angle = angle
        self._set_speed(speed)
        dt_ns = None
        if self._t is not None:
            dt_ns = int(round((t - self._t) / NS))
            if dt_ns <= 0:
                return StepResult(self._y.copy(), STATUSES[REJECTED_STAMP],
                                  f'stamp {t!r} s is not later than the last accepted '
                                  f'stamp {self._t!r} s')
        u, code, msg = self._inputs(road, hub, slope)
        if self._pending is not None:
            controls, self._pending = self._pending, None
            self._switch(self._lookup(controls, angle, count=True))
        elif self._turning or self._variant.key.speed_mm_s != self._speed_mm:
            self._switch(self._lookup(self._controls, angle, count=True))
        # (otherwise the variant in use is the one of the controls: set_controls or the
        # pending switch above put it there)
        modal = self._variant.modal
        if dt_ns is not None and dt_ns * NS > self.max_gap_s:
            gap = (f'interval {dt_ns * NS:.6g} s > max_gap_s {self.max_gap_s:g} s: state '
                   'reset to the static equilibrium')
            msg = gap + ('; ' + msg if msg else '')
            code = RESET_GAP
            dt_ns = None
        if dt_ns is None:
            q = modal.equilibrium(u)
            y = modal.output(q, u)
            self._slope, self._window = None, ()
            self._uh = (u,) * N_HISTORY
            self._dh = (None,) * N_HISTORY
        else:
            disc = self._discretize(modal, dt_ns)
            window = self._uh + (self._u, u)
            q, y = disc.step(self._q, *window)
            self._slope, self._window = disc.slope, window
            self._uh = window[1:-1]
            self._dh = (self._dh + (dt_ns,))[1:]
        self._t, self._q, self._u, self._y = t, q, u, y
        return StepResult(y.copy(), STATUSES[code], msg)

    def _set_speed(self, speed: Optional[float]) -> None:
        """
        Ask for the grid speed nearest ``speed`` [m/s] (None: ``rolling.speed``).

        With ``missing_angle='nearest'`` (the node) a new grid speed of a given ``speed``
        also requests its neighbours in the background (:meth:`_ask_speed`), so that a
        speed that keeps moving finds the next one built (a run that never states a
        speed builds none).
        """
        self._speed_last = self.factory.configured_speed if speed is None else float(speed)
        before, self._speed_mm = self._speed_mm, self.factory.speed_key(speed)
        if (self._missing_angle == 'nearest' and self._background and speed is not None
                and self._speed_mm != self._speed_seen):
            self._speed_seen = self._speed_mm
            self._ask_speed(self._combo_key(self._controls), self._speed_mm,
                            self._last_angle, before)

    @property
    def speed(self) -> float:
        """Return the speed of the variant in use [m/s] (a grid speed)."""
        return self._variant.key.speed

    @property
    def speed_requested(self) -> float:
        """Return the speed of the last step [m/s] (``rolling.speed`` before any)."""
        return (self.factory.configured_speed if self._speed_last is None
                else self._speed_last)

    def _discretize(self, modal: ModalStateSpace, dt_ns: int):
        """Return the discretization of the interval ``dt_ns`` after the held history."""
        if all(d is None or d == dt_ns for d in self._dh):
            key = (id(modal), dt_ns)
            hit = self._regular.get(key)
            if hit is None or hit[0] is not modal:
                if len(self._regular) > 64:
                    self._regular.clear()
                hit = self._regular[key] = (modal, modal.discretize(dt_ns * NS, HOLD))
            return hit[1]
        previous = tuple(dt_ns if d is None else d for d in self._dh)
        return modal.discretize(dt_ns * NS, HOLD, previous=tuple(d * NS for d in previous))

    def _slope_now(self) -> NDArray:
        """Return the time derivative of the held input at the last sample [1/s]."""
        if self._slope is None:
            return np.zeros_like(self._u)
        return sum(w * uk for w, uk in zip(self._slope, self._window))

    def run(self, t: NDArray, road: NDArray, hub: Optional[NDArray] = None,
            wheel_angle: Optional[NDArray] = None,
            speed: Optional[NDArray] = None,
            slope: Optional[NDArray] = None) -> BatchResult:
        """
        Integrate a record; the same numbers as :meth:`step` called sample by sample.

        Runs of accepted samples with one interval and one variant are simulated with
        :meth:`tirecav_core.statespace.DiscreteModal.simulate`; the simulator's state
        afterwards is the state after the last accepted sample, as with :meth:`step`.

        Parameters
        ----------
        t, road : array_like, shape (N,)
            Stamps [s] and road heights [m] (``free``: forces [N]).
        hub, wheel_angle : array_like, shape (N,), optional
            Hub displacements [m] and wheel angles [rad] (default zero).
        speed : array_like, shape (N,), optional
            Forward speeds [m/s] (default ``rolling.speed``); runs split where the grid
            speed changes.
        slope : array_like, shape (N,), optional
            Effective road slopes [rad] (default zero; used when :attr:`road_slope`).

        Returns
        -------
        BatchResult

        """
        t = _as_record('t', t)
        N = t.size
        road = _as_record('road', road, N)
        hub = np.zeros(N) if hub is None else _as_record('hub', hub, N)
        angle = (np.zeros(N) if wheel_angle is None
                 else _as_record('wheel_angle', wheel_angle, N))
        vel = None if speed is None else _as_record('speed', speed, N)
        beta = (_as_record('slope', slope, N) if slope is not None and self.road_slope
                else np.zeros(N))                # ignored without the input
        wrench = np.empty((N, len(self._variant.modal.output_names)))
        status = np.zeros(N, dtype=np.int8)
        events: List[Tuple[int, str, str]] = []
        finite = (np.isfinite(t) & np.isfinite(road) & np.isfinite(hub) & np.isfinite(angle)
                  & np.isfinite(beta))
        if vel is not None:
            finite &= np.isfinite(vel)
            grid = self.factory.speed_keys(np.where(np.isfinite(vel), vel, 0.0))
        else:
            grid = None

        def one(k: int) -> StepResult:
            return self.step(t[k], road[k], hub[k], angle[k],
                             None if vel is None else vel[k], beta[k])
        n = 0
        while n < N:
            # a run needs: no pending switch, a valid previous sample, then samples that
            # are finite, advance by one common interval <= max_gap_s, keep the variant
            if self._pending is not None or self._t is None or not finite[n]:
                self._record(n, one(n), wrench, status, events)
                n += 1
                continue
            dt_ns = int(round((t[n] - self._t) / NS))
            if (dt_ns <= 0 or dt_ns * NS > self.max_gap_s
                    or any(d is not None and d != dt_ns for d in self._dh)):
                # (a block also needs the hold's earlier intervals equal to its own)
                self._record(n, one(n), wrench, status, events)
                n += 1
                continue
            end = self._run_end(t, finite, angle, n, dt_ns, grid)
            if end - n < 2:
                self._record(n, one(n), wrench, status, events)
                n += 1
                continue
            if vel is not None:
                self._set_speed(float(vel[end - 1]))
            self._run_block(t, (road, hub, beta), angle, n, end, dt_ns, wrench, status,
                            events)
            n = end
        return BatchResult(t=t, wrench=wrench, status=status, events=events)

    def _run_end(self, t: NDArray, finite: NDArray, angle: NDArray, n: int,
                 dt_ns: int, grid: Optional[NDArray] = None) -> int:
        """Return the end (exclusive) of the regular run starting at sample ``n``."""
        N = t.size
        combo = self._combo_key(self._controls)
        dependent = self._dependent(combo)
        stop = N
        bad = np.flatnonzero(~finite[n:])
        if bad.size:
            stop = n + int(bad[0])
        if stop - n < 2:
            return stop
        steps = np.rint(np.diff(np.concatenate([[self._t], t[n:stop]])) / NS)
        irregular = np.flatnonzero(steps != dt_ns)
        if irregular.size:
            stop = n + int(irregular[0])
        if dependent and stop > n:
            idx = np.rint(angle[n:stop] / self.angle_step_rad).astype(np.int64) % self.n_angles
            change = np.flatnonzero(idx != idx[0])
            if change.size:
                stop = n + int(change[0])
        if grid is not None and stop > n:
            change = np.flatnonzero(grid[n:stop] != grid[n])
            if change.size:
                stop = n + int(change[0])
        return stop

    def _run_block(self, t, inputs, angle, n, end, dt_ns, wrench, status, events) -> None:
        """Simulate the regular run ``n:end`` in one batch (``inputs``: road, hub, slope)."""
        self._switch(self._lookup(self._controls, float(angle[n]), count=True))
        modal = self._variant.modal
        disc = modal.discretize(dt_ns * NS, HOLD)
        u = np.column_stack([x[n:end] for x in inputs[:3 if self.road_slope else 2]])
        code = np.zeros(end - n, dtype=np.int8)
        if self._h_bar is not None:
            lost = self._h_bar + (u[:, 0] - u[:, 1]) <= 0.0
            if np.any(lost):
                for k in np.flatnonzero(lost):
                    uk, c, msg = self._inputs(*(float(x) for x in u[k]))
                    u[k] = uk
                    code[k] = c
                    events.append((n + int(k), STATUSES[c], msg))
        # the first row is the previous accepted sample (state and input known)
        uu = np.vstack([self._u[None], u])
        hist = np.array(self._uh).reshape(N_HISTORY, uu.shape[1])
        y, q = disc.simulate(uu, q0=self._q, return_state=True, history=hist)
        wrench[n:end] = y[1:]
        status[n:end] = code
        self._t = float(t[end - 1])
        self._last_angle = float(angle[end - 1])
        self._q = q
        window = tuple(r.copy() for r in np.vstack([hist, uu])[-disc.n_hold:])
        self._slope, self._window = disc.slope, window
        self._uh = window[1:-1]
        self._dh = (dt_ns,) * N_HISTORY
        self._u = uu[-1].copy()
        self._y = y[-1].copy()

    def _record(self, n: int, result: StepResult, wrench: NDArray, status: NDArray,
                events: list) -> None:
        wrench[n] = result.wrench
        code = STATUSES.index(result.status)
        status[n] = code
        if code != OK:
            events.append((n, result.status, result.message))


def _as_record(name: str, values: Any, n: Optional[int] = None) -> NDArray:
    """Return a 1-D float array, or raise InputError naming the argument."""
    try:
        arr = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f'run: {name} must be an array of numbers') from None
    if arr.ndim != 1:
        raise InputError(f'run: {name} must be one-dimensional, got shape {arr.shape}')
    if n is not None and arr.size != n:
        raise InputError(f'run: {name} has {arr.size} samples, expected {n} (as t)')
    return arr


def _first_of(futures: List[Future]) -> Future:
    """Return a future that is True when the first of ``futures`` succeeds, else fails."""
    out: Future = Future()
    remaining = [len(futures)]

    def done(f: Future) -> None:
        if out.done():
            return
        if f.exception() is None:
            try:
                out.set_result(True)
            except InvalidStateError:       # set by another callback meanwhile
                pass
            return
        remaining[0] -= 1
        if remaining[0] == 0:
            try:
                out.set_exception(f.exception())
            except InvalidStateError:
                pass
    if not futures:
        out.set_result(True)
    for f in futures:
        f.add_done_callback(done)
    return out


def map_state(old: ModalStateSpace, new: ModalStateSpace, q: NDArray, u: NDArray,
              du: NDArray) -> NDArray:
    """
    Carry a modal state from one variant to another through the physical coordinates.

    ``(x, x')`` of the old system at input ``u`` (slope ``du`` [1/s] of the current
    interval) are copied coordinate by coordinate (matched by state label); coordinates
    only in the new system take their static equilibrium under ``u``. Returns the new
    modal state.
    """
    x_old, xd_old = old.to_physical(q, u, du)
    if old.state_labels == new.state_labels:
        return new.from_physical(x_old, xd_old, u, du)
    x_new, xd_new = new.to_physical(new.equilibrium(u), u, np.zeros_like(u))
    index = {label: i for i, label in enumerate(old.state_labels)}
    for j, label in enumerate(new.state_labels):
        i = index.get(label)
        if i is not None:
            x_new[j] = x_old[i]
            xd_new[j] = xd_old[i]
    return new.from_physical(x_new, xd_new, u, du)
