"""
``tirecav replay``: run the model over a bag offline and write the output bag.

Reads ``road_height`` (and ``hub_displacement``, ``joint_states`` if present) with
:func:`tirecav_ros.bags.read_inputs`: for each road message the latest hub displacement
and wheel angle that precede it in bag order, as the node holds them when a player
feeds it the bag. :meth:`tirecav_core.simulation.Simulator.run` steps the same engine
the node steps, with the time relative to the first road stamp, as the node does. The
output bag (:func:`tirecav_ros.bags.write_output_bag`) holds one ``spindle_wrench`` per
accepted road sample (rejected ones, non-finite or with a stamp that does not
increase, give none, exactly like the node) plus copies of the inputs. The same input
and parameters give a bit-identical output bag.

``--plot FILE`` writes one PNG with three panels of F_z: spectrogram, PSD (Welch) and
third-octave band levels in dB re 1 N (IEC 61260-1 base-10 bands).
"""

import argparse
import time

from tirecav_ros.cli.common import add_config_args, ensure_parent, load_config

REJECTED = ('rejected_nonfinite', 'rejected_stamp')


def register(subparsers) -> None:
    """Add the ``replay`` subcommand."""
    parser = subparsers.add_parser(
        'replay', help='run the model over a bag offline; write spindle_wrench to a bag',
        description='Offline replay of an input bag through the stepping engine the node '
                    'uses; writes an MCAP bag with spindle_wrench plus the inputs.')
    parser.add_argument('bag', metavar='IN_BAG', help='input bag (directory or .mcap)')
    parser.add_argument('--out', required=True, metavar='OUT_BAG',
                        help='output bag directory to create (must not exist)')
    parser.add_argument('--csv', metavar='FILE', default=None,
                        help='also write t, stamp, status and the wrench of every '
                             'published sample to CSV')
    parser.add_argument('--plot', metavar='FILE', default=None,
                        help='PNG with the F_z spectrogram, PSD and third-octave levels')
    parser.add_argument('--case', default='deformed', choices=('deformed', 'free'),
                        help='tire case of the simulator (default deformed)')
    add_config_args(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Replay the bag; return the exit status."""
    import numpy as np

    from tirecav_core.errors import InputError
    from tirecav_core.simulation import Simulator
    from tirecav_ros import bags

    config = load_config(args)
    for path in (args.csv, args.plot):
        if path:
            ensure_parent(path)
    t0 = time.perf_counter()
    inputs = bags.read_inputs(args.bag, wheel_joint=config.values['wheel_joint'])
    t1 = time.perf_counter()
    # A replay never switches controls: only the configured variant (and its
    # wheel-angle grid when tubes are on) is built, in this thread.
    sim = Simulator(config, case=args.case, background=False, switchable=False)
    t_setup = time.perf_counter()
    res = sim.run(inputs.time_s(), inputs.road, inputs.hub, inputs.wheel_angle)
    t2 = time.perf_counter()
    # Status names ('ok', 'rejected_stamp', ...); BatchResult stores indices.
    names = res.status_names() if hasattr(res, 'status_names') else res.status
    status = np.asarray(names).astype(str)
    wrench = np.asarray(res.wrench, dtype=float)
    if wrench.shape != (inputs.road.size, 6) or status.shape != (inputs.road.size,):
        raise InputError(f'simulator returned wrench {wrench.shape} and status '
                         f'{status.shape} for {inputs.road.size} samples')
    accepted = ~np.isin(status, REJECTED)
    counts = bags.write_output_bag(args.bag, args.out, inputs, accepted, wrench,
                                   frame_id=config.values['frame_id'])
    t3 = time.perf_counter()
    if args.csv:
        _write_csv(args.csv, inputs, status, wrench, accepted)
    if args.plot:
        _plot(args.plot, inputs.time_s()[accepted], wrench[accepted, 2])
    _summary(args, inputs, status, wrench, accepted, counts, res,
             (t0, t1, t_setup, t2, t3))
    return 0


def _summary(args, inputs, status, wrench, accepted, counts, res, marks) -> None:
    import numpy as np

    names, freq = np.unique(status, return_counts=True)
    t0, t1, t_setup, t2, t3 = marks
    print(f'{args.bag}: {inputs.road.size} road_height, {inputs.counts["hub_displacement"]} '
          f'hub_displacement, {inputs.counts["joint_states"]} joint_states messages')
    ignored = {k: inputs.counts[k] for k in ('hub_nonfinite', 'joint_nonfinite',
                                             'joint_missing') if inputs.counts[k]}
    if ignored:
        print('ignored (as the node ignores them): ' +
              ', '.join(f'{k} {v}' for k, v in ignored.items()))
    print('status: ' + ', '.join(f'{n} {c}' for n, c in zip(names, freq)))
    events = list(getattr(res, 'events', []) or [])
    for index, state, message in events[:5]:
        print(f'  sample {index}: {state}: {message}')
    if len(events) > 5:
        print(f'  ... {len(events) - 5} more events')
    fz = wrench[accepted, 2]
    if fz.size:
        print(f'F_z: rms {np.sqrt(np.mean(fz ** 2)):.4g} N, peak {np.max(np.abs(fz)):.4g} N')
    duration = (inputs.stamp_ns[-1] - inputs.stamp_ns[0]) / 1e9
    work = (t1 - t0) + (t3 - t_setup)        # bag I/O and the run, without the set-up
    speed = (f'; {duration / work:.1f}x real time without the set-up'
             if work > 0 and duration > 0 else '')
    print(f'time: read {t1 - t0:.2f} s, model set-up {t_setup - t1:.2f} s, run '
          f'{t2 - t_setup:.2f} s, write {t3 - t2:.2f} s{speed}')
    print(f'wrote {args.out}: ' + ', '.join(f'{t} {c}' for t, c in counts.items()))


def _write_csv(path, inputs, status, wrench, accepted) -> None:
    from tirecav_core.errors import InputError
    from tirecav_ros.cli.common import write_csv

    idx = accepted.nonzero()[0]
    cols = {'t_s': inputs.time_s()[idx].tolist(), 'stamp_ns': inputs.stamp_ns[idx].tolist(),
            'status': status[idx].tolist()}
    for k, name in enumerate(('fx_n', 'fy_n', 'fz_n', 'mx_nm', 'my_nm', 'mz_nm')):
        cols[name] = wrench[idx, k].tolist()
    try:
        write_csv(path, cols)
    except OSError as exc:
        raise InputError(f'cannot write {path}: {exc.strerror}') from None


def third_octave_levels(freq_hz, psd, f_max_hz):
    """
    Third-octave band levels of a one-sided PSD, in dB re 1 N.

    Base-10 bands (IEC 61260-1:2014): centres ``10^(k/10)`` Hz, edges
    ``f_c 10^(+-1/20)``; the band power is the PSD integrated over the band
    (trapezoid on the Welch grid).

    Parameters
    ----------
    freq_hz, psd : ndarray
        Frequencies [Hz] and one-sided PSD [N^2/Hz].
    f_max_hz : float
        Highest upper band edge allowed [Hz].

    Returns
    -------
    centres : ndarray
        Band centre frequencies [Hz].
    level_db : ndarray
        ``10 log10(P_band / 1 N^2)`` [dB re 1 N].

    """
    import numpy as np

    df = freq_hz[1] - freq_hz[0]
    centres, levels = [], []
    for k in range(10, 50):
        fc = 10.0 ** (k / 10.0)
        lo, hi = fc * 10.0 ** (-0.05), fc * 10.0 ** 0.05
        if hi > f_max_hz:
            break
        if hi - lo < 2.0 * df:
            continue
        grid = np.linspace(lo, hi, 64)
        power = np.trapezoid(np.interp(grid, freq_hz, psd), grid)
        centres.append(fc)
        levels.append(10.0 * np.log10(max(power, 1e-300)))
    return np.array(centres), np.array(levels)


def _plot(path, t, fz) -> None:
    import numpy as np
    from scipy import signal

    from tirecav_core.errors import InputError
    from tirecav_ros.cli.common import pyplot

    if t.size < 64:
        raise InputError(f'--plot: need at least 64 published samples, got {t.size}')
    fs = (t.size - 1) / (t[-1] - t[0])
    nper = int(min(4096, 2 ** np.floor(np.log2(t.size / 4))))
    plt = pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(8, 10))
    f, tt, sxx = signal.spectrogram(fz, fs=fs, nperseg=nper, noverlap=nper // 2)
    axes[0].pcolormesh(tt + t[0], f, 10 * np.log10(np.maximum(sxx, 1e-30)), shading='auto')
    axes[0].set(xlabel='time [s]', ylabel='frequency [Hz]',
                title='F_z spectrogram [dB re 1 N^2/Hz]')
    f, pxx = signal.welch(fz, fs=fs, nperseg=nper)
    axes[1].semilogy(f, np.maximum(pxx, 1e-30))
    axes[1].set(xlabel='frequency [Hz]', ylabel='PSD [N^2/Hz]', title='F_z PSD (Welch)')
    centres, levels = third_octave_levels(f, pxx, fs / 2)
    axes[2].bar(np.arange(centres.size), levels)
    axes[2].set_xticks(np.arange(centres.size))
    axes[2].set_xticklabels([f'{c:.3g}' for c in centres], rotation=90)
    axes[2].set(xlabel='third-octave band centre [Hz]', ylabel='level [dB re 1 N]',
                title='F_z third-octave band levels')
    fig.tight_layout()
    try:
        fig.savefig(path, dpi=100)
    except OSError as exc:
        raise InputError(f'cannot write {path}: {exc.strerror}') from None
    finally:
        plt.close(fig)
