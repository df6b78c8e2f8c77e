"""
Batch simulation speed: blocked modal simulation against scipy.signal.dlsim.

The default tire (deformed, both controls on, wheel angle 0) is reduced as the
Simulator reduces it, discretized with the Simulator's hold at 10 kHz and driven by a
band-limited road.
Printed: seconds of simulated road per second of compute for the blocked simulation (road
input, hub still: the zero input's rows are left out), for the same with a hub motion as
well, for
the same with every active output computed from its own row (``OUTPUT_RANK_RTOL`` 0: the
baseline of the output combinations, ``DiscreteModal.output_basis``) and
for ``scipy.signal.dlsim`` on the same discrete system (real block-diagonal form), their
ratio, the agreement of the two outputs, the per-sample ``step`` time and the cost of
discretizing an interval not seen before (jittered stamps).

Usage: ``.venv/bin/python bench/bench_batch.py [--seconds S] [--dlsim-seconds S]
[--blas-threads N] [--speed-kmh V] [--default [--slope]]``. ``--slope`` (with
``--default``) also builds the variant with the road-slope input
(``contact.slope_input``) and prints its rate with road and slope live against the
variant without it, road only, in the same process. ``--speed-kmh`` builds the rolling tire
(``rolling.speed``; ``docs/model.md`` 11): both circumferential families, the gyroscopic
and convective terms. ``--default`` takes the default file as it is (tubes and damping
off) and its variant as the node and the replay build it (``VariantFactory``: at a speed,
the standing tire's basis, ``docs/time-domain.md`` 4b).

BLAS runs single-threaded by default (``OPENBLAS_NUM_THREADS=1``, set before numpy is
imported): the matrix products here are medium-sized, and on a shared 2-core machine a
second BLAS thread that is not scheduled in time stalls every product (measured: a 1 s
record took 48 ms with two threads under load against 1.6 ms with one).
"""

import argparse
import os
import platform
import time
import warnings

FS = 10000.0


def road(n: int, seed: int = 0):
    """Return a band-limited road height record [m] (sines plus smoothed noise)."""
    import numpy as np
    rng = np.random.default_rng(seed)
    t = np.arange(n) / FS
    noise = np.convolve(rng.normal(size=n), np.ones(10) / 10, mode='same')
    return 2e-3 * np.sin(2 * np.pi * 11 * t) + 2e-4 * np.sin(2 * np.pi * 230 * t) + \
        5e-5 * noise


def best_of(fn, repeat: int) -> float:
    """Return the shortest wall time of ``repeat`` calls [s]."""
    best = float('inf')
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def main() -> int:
    """Run the benchmark and print its figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--seconds', type=float, default=60.0,
                        help='simulated road for the blocked simulation [s]')
    parser.add_argument('--dlsim-seconds', type=float, default=1.0,
                        help='simulated road for the dlsim baseline [s]')
    parser.add_argument('--repeat', type=int, default=3, help='best of this many runs')
    parser.add_argument('--default', action='store_true',
                        help='the default file and its factory-built variant (not both '
                             'controls on)')
    parser.add_argument('--speed-kmh', type=float, default=0.0,
                        help='rolling speed of the tire [km/h] (default 0: standing)')
    parser.add_argument('--slope', action='store_true',
                        help='with --default: also the variant with the road-slope input')
    parser.add_argument('--blas-threads', default='1',
                        help='OPENBLAS_NUM_THREADS for this run (default 1)')
    args = parser.parse_args()
    os.environ['OPENBLAS_NUM_THREADS'] = str(args.blas_threads)
    import numpy as np
    from scipy import signal

    from tirecav_core.model import build_model
    from tirecav_core.parameters import ModelConfig
    from tirecav_core.simulation import HOLD, SILENT_RTOL
    from tirecav_core.statespace import ModalStateSpace
    warnings.simplefilter('ignore')
    if args.default:
        cfg = ModelConfig.default().replace(rolling__speed=args.speed_kmh / 3.6)
    else:
        cfg = ModelConfig.default().replace(controls__secondary_cavities__enabled=True,
                                            controls__acoustic_damping__enabled=True,
                                            rolling__speed=args.speed_kmh / 3.6)
    start = time.perf_counter()
    model = build_model(cfg)
    built = time.perf_counter() - start
    if args.default:
        from tirecav_core.variants import combo_of, VariantFactory
        factory = VariantFactory(cfg)
        red = factory.get(factory.key(combo_of({
            'cavity.enabled': True, 'controls.secondary_cavities.enabled': False,
            'controls.acoustic_damping.enabled': False,
            'controls.acoustic_damping.loss_factor': 0.03}))).modal
        modal_s = time.perf_counter() - start - built
    else:
        full = ModalStateSpace.from_system(model.system)
        modal_s = time.perf_counter() - start - built
        red = full.reduce(cfg.values['reduction.fmax_hz'], rtol=SILENT_RTOL)
    disc = red.discretize(1.0 / FS, HOLD)
    print(f'machine: {platform.node()} {platform.machine()}, {os.cpu_count()} CPUs, '
          f'python {platform.python_version()}, numpy {np.__version__}, BLAS threads '
          f'{args.blas_threads}')
    print(f'model: {model.system.n_states} coordinates, build {built:.2f} s, modal form '
          f'{modal_s:.2f} s; reduced to {red.n_modes} modes ({disc.n_observable} with an '
          f'output) below {cfg.values["reduction.fmax_hz"]:g} Hz; fs {FS:g} Hz, {HOLD} hold; '
          f'speed {args.speed_kmh:g} km/h (f_rot {model.spin_rad_s / (2 * np.pi):.2f} Hz)')

    n_long = int(args.seconds * FS)
    u_long = np.column_stack([road(n_long), np.zeros(n_long)])
    disc.simulate(u_long[:10000])                      # block matrices, warm caches
    t_long = best_of(lambda: disc.simulate(u_long), args.repeat)
    rate = args.seconds / t_long
    print(f'blocked simulate: {args.seconds:g} s of road in {t_long:.3f} s = '
          f'{rate:.0f} x real time ({n_long / t_long / 1e6:.2f} M samples/s)')
    # the same with a hub motion too: both inputs live (a zero input's rows are skipped)
    u_hub = u_long.copy()
    u_hub[:, 1] = 1e-4 * np.sin(2 * np.pi * 7.0 * np.arange(n_long) / FS)
    disc.simulate(u_hub[:10000])
    t_hub = best_of(lambda: disc.simulate(u_hub), args.repeat)
    print(f'with a hub motion as well (both inputs live): {args.seconds / t_hub:.0f} x real '
          f'time; road only / both {t_hub / t_long:.2f}')
    # baseline in the same process: every active output computed from its own row
    import tirecav_core.statespace as statespace
    E, _, _ = disc.output_basis()
    rtol, statespace.OUTPUT_RANK_RTOL = statespace.OUTPUT_RANK_RTOL, 0.0
    disc._blocked.clear()
    disc.simulate(u_long[:10000])
    t_all = best_of(lambda: disc.simulate(u_long), args.repeat)
    statespace.OUTPUT_RANK_RTOL = rtol
    disc._blocked.clear()
    print(f'outputs: {E.shape[0]} active, {E.shape[1]} computed (the others their '
          f'multiples); every active output computed: {args.seconds / t_all:.0f} x real '
          f'time; ratio {t_all / t_long:.2f}')
    if args.slope and args.default:
        sloped_cfg = cfg.with_values({'contact.slope_input': True})
        sf = VariantFactory(sloped_cfg)
        start = time.perf_counter()
        sred = sf.get(sf.key(combo_of({
            'cavity.enabled': True, 'controls.secondary_cavities.enabled': False,
            'controls.acoustic_damping.enabled': False,
            'controls.acoustic_damping.loss_factor': 0.03}))).modal
        s_build = time.perf_counter() - start
        sdisc = sred.discretize(1.0 / FS, HOLD)
        t = np.arange(n_long) / FS
        u_slope = np.column_stack([u_long, 2e-3 * np.sin(2 * np.pi * 3.0 * t)
                                   + 1e-4 * np.sin(2 * np.pi * 230.0 * t)])
        sdisc.simulate(u_slope[:10000])
        t_slope = best_of(lambda: sdisc.simulate(u_slope), args.repeat)
        print(f'with the slope input (contact.slope_input; variant {s_build:.2f} s, '
              f'{sred.n_modes} modes, {sdisc.n_observable} with an output), road and slope '
              f'live: {args.seconds / t_slope:.0f} x real time; against the variant without '
              f'it, road only: ratio {t_slope / t_long:.2f}')

    n_short = int(args.dlsim_seconds * FS)
    u = u_long[:n_short]
    Ad, Bd, Cd, Dd = disc.to_real()
    q0 = disc.equilibrium(u[0])
    x0 = disc.real_state(q0, u[0])
    t_ours = best_of(lambda: disc.simulate(u, q0=q0), args.repeat)
    t_dlsim = best_of(lambda: signal.dlsim((Ad, Bd, Cd, Dd, 1.0 / FS), u, x0=x0), 1)
    y = disc.simulate(u, q0=q0)
    _, y_ref, _ = signal.dlsim((Ad, Bd, Cd, Dd, 1.0 / FS), u, x0=x0)
    err = np.max(np.abs(y - y_ref)) / np.max(np.abs(y_ref))
    print(f'same {args.dlsim_seconds:g} s record ({Ad.shape[0]} real states): blocked '
          f'{t_ours * 1e3:.1f} ms, dlsim {t_dlsim * 1e3:.0f} ms, ratio '
          f'{t_dlsim / t_ours:.0f} x; dlsim real-time factor {args.dlsim_seconds / t_dlsim:.1f}')
    print(f'equality: max |y - y_dlsim| / max |y_dlsim| = {err:.2e} (required < 1e-9)')

    q = q0.copy()
    n_step = 20000
    start = time.perf_counter()
    H = disc.n_hold
    for k in range(H - 1, n_step):
        q, _ = disc.step(q, *u_long[k - H + 1:k + 1])
    per_step = (time.perf_counter() - start) / (n_step - H + 1)
    print(f'per-sample step: {per_step * 1e6:.1f} us')
    rng = np.random.default_rng(1)
    for hold in (HOLD, 'foh'):
        n_disc = 300
        start = time.perf_counter()
        for _ in range(n_disc):
            h = (1.0 + 0.02 * rng.uniform(-1.0, 1.0)) / FS
            prev = (h * 1.01, h * 0.99) if hold == 'cubic' else ()
            red.discretize(h, hold, previous=prev)
        per_disc = (time.perf_counter() - start) / n_disc
        print(f'discretization of a new interval ({hold} hold; a stream with jittered '
              f'stamps needs one per sample): {per_disc * 1e6:.0f} us')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
