"""
Benchmark of tirecav_core.cavity: mode set, root search and shape evaluation.

Run ``.venv/bin/python bench/bench_cavity.py``; prints the median of repeated runs.
"""

import platform

import numpy as np

from timing import median_s
from tirecav_core.cavity import cavity_modes, cross_product_roots
from tirecav_core.parameters import CavityParameters, TireParameters


def main() -> None:
    """Print the timings."""
    tire, gas = TireParameters(), CavityParameters()
    modes = cavity_modes(tire, gas, 1500.0, 12)
    print(f'python {platform.python_version()} on {platform.machine()}, '
          f'{platform.processor() or "cpu"}')
    t = median_s(lambda: cavity_modes(tire, gas, 1500.0, 12), 50)
    print(f'cavity_modes(default, 1500 Hz, p <= 12): {len(modes)} modes, '
          f'{t * 1e3:.2f} ms (median of 50)')
    big = cavity_modes(tire, gas, 5000.0, 40)
    t = median_s(lambda: cavity_modes(tire, gas, 5000.0, 40), 10)
    print(f'cavity_modes(default, 5000 Hz, p <= 40): {len(big)} modes, '
          f'{t * 1e3:.2f} ms (median of 10)')
    t = median_s(lambda: cross_product_roots(12, tire.rim_radius, tire.outer_radius, 50),
                 20)
    print(f'cross_product_roots(p=12, 50 roots): {t * 1e3:.2f} ms (median of 20)')
    rng = np.random.default_rng(0)
    n = 10000
    r = rng.uniform(tire.rim_radius, tire.outer_radius, n)
    x = rng.uniform(0.0, tire.width, n)
    th = rng.uniform(0.0, 2.0 * np.pi, n)
    t = median_s(lambda: modes.shape(r, x, th), 10)
    print(f'shape at {n} points x {len(modes)} modes: {t * 1e3:.2f} ms (median of 10)')


if __name__ == '__main__':
    main()
