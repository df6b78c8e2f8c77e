"""
Benchmark: offline replay of a 60 s, 10 kHz bag (600,000 road samples) end to end.

Writes an ISO 8608 class C input bag (72 km/h, enveloped, hub and wheel angle topics:
1.8 million messages), then replays it as ``tirecav replay`` does and prints the time
spent reading the bag, in the model (simulator set-up and ``Simulator.run``) and writing
the output bag, the real-time factor, the bag sizes and the peak memory: the process's
maximum resident set size, and the peak of Python / numpy allocations (tracemalloc)
during the bag reading and writing alone (which stream one MCAP chunk at a time).

The model is the default tire, set up as ``tirecav replay`` sets it up: only the
configured control combination (no variants for switches a replay never makes). The
set-up is reported apart from the run.

Run: ``.venv/bin/python bench/bench_replay.py [--duration S] [--rate-hz R]``.
"""

import argparse
import os
import resource
import shutil
import sys
import tempfile
import time
import tracemalloc


def _size(path):
    return sum(os.path.getsize(os.path.join(path, f)) for f in os.listdir(path))


def _rss_mib():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main(argv=None) -> int:
    """Run the benchmark and print its figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--duration', type=float, default=60.0, help='bag duration [s]')
    parser.add_argument('--rate-hz', type=float, default=10000.0, help='road rate [Hz]')
    args = parser.parse_args(argv)

    import numpy as np

    from tirecav_core.parameters import ModelConfig
    from tirecav_core.road import (contact_length, iso8608_profile, rolling_radius,
                                   wheel_angle)
    from tirecav_core.simulation import Simulator
    from tirecav_ros import bags

    work = tempfile.mkdtemp(prefix='bench_replay.')
    try:
        config = ModelConfig.default()
        a, h = config.tire.outer_radius, config.contact.static_depth
        t0 = time.perf_counter()
        prof = iso8608_profile('C', 20.0, args.duration, args.rate_hz, seed=1,
                               envelope_length_m=contact_length(a, h))
        src = os.path.join(work, 'in')
        bags.write_input_bag(src, bags.seconds_to_ns(prof.t + 1.0), prof.z,
                             wheel_angle=wheel_angle(prof.distance, rolling_radius(a, h)),
                             write_hub=True)
        t_gen = time.perf_counter() - t0
        n = prof.t.size
        rss_before = _rss_mib()

        t0 = time.perf_counter()
        inputs = bags.read_inputs(src)
        t1 = time.perf_counter()
        sim = Simulator(config, case='deformed', background=False, switchable=False)
        t2 = time.perf_counter()
        res = sim.run(inputs.time_s(), inputs.road, inputs.hub, inputs.wheel_angle)
        t3 = time.perf_counter()
        accepted = ~np.isin(np.asarray(res.status_names()).astype(str),
                            ('rejected_nonfinite', 'rejected_stamp'))
        out = os.path.join(work, 'out')
        counts = bags.write_output_bag(src, out, inputs, accepted, np.asarray(res.wrench))
        t4 = time.perf_counter()
        rss_after = _rss_mib()

        # Memory of the streaming bag I/O alone (tracemalloc sees numpy buffers too).
        shutil.rmtree(out)
        tracemalloc.start()
        inputs = bags.read_inputs(src)
        _, peak_read = tracemalloc.get_traced_memory()
        tracemalloc.reset_peak()
        base, _ = tracemalloc.get_traced_memory()
        bags.write_output_bag(src, out, inputs, accepted, np.asarray(res.wrench))
        _, peak_write = tracemalloc.get_traced_memory()
        tracemalloc.stop()

        total = t4 - t0
        print(f'bench_replay: {n} road samples ({args.duration:g} s at {args.rate_hz:g} Hz), '
              f'{3 * n} input messages, output {sum(counts.values())} messages')
        print(f'  input bag {_size(src) / 2 ** 20:.1f} MiB, output bag '
              f'{_size(out) / 2 ** 20:.1f} MiB (generation {t_gen:.2f} s)')
        print(f'  read   {t1 - t0:6.2f} s')
        print(f'  model  {t3 - t1:6.2f} s  (set-up {t2 - t1:.2f} s, run {t3 - t2:.2f} s, '
              f'{sim.variant.modal.lam.size} complex modes)')
        print(f'  write  {t4 - t3:6.2f} s')
        print(f'  total  {total:6.2f} s  = {args.duration / total:.1f}x real time; '
              f'without the set-up {total - (t2 - t1):.2f} s = '
              f'{args.duration / (total - (t2 - t1)):.1f}x (target >= 10x)')
        print(f'  peak RSS {rss_after:.0f} MiB (before the replay {rss_before:.0f} MiB)')
        print(f'  tracemalloc peak: read {peak_read / 2 ** 20:.1f} MiB, write '
              f'{(peak_write - base) / 2 ** 20:.1f} MiB above the decoded inputs')
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
