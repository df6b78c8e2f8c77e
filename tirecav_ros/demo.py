"""
Demo: the node on a random road, a cavity control switched on half-way, F_z spectra.

``python -m tirecav_ros.demo --out DIR`` (run by ``make demo``):

1. starts ``spindle_loads_node`` as a subprocess on the default tire
   (config/tire_195_65R15.yaml);
2. feeds it, in real time, an ISO 8608 class B road at 60 km/h sampled at 2 kHz
   (``tirecav_core.road.iso8608_profile``, seed 1, enveloped by the tire's tandem cams,
   ``tirecav_core.enveloping``). The suspension follows the long waves, so the road is
   sent relative to the hub: its content below 4 Hz is removed (exact for the periodic
   harmonic sum);
3. half-way through, switches a cavity control through the parameter service
   (``/spindle_loads/set_parameters``, as ``ros2 param set`` does): acoustic damping by
   default, or the secondary cavities;
4. records every wrench and writes, in DIR, ``fz_spectrum.png`` (F_z power spectral
   density before and after the switch), ``fz_spectrum.csv``, ``wrench.csv`` (the time
   series) and ``summary.json``, and prints where they went and the change of the F_z
   level in the cavity band [dB].

DDS stays on this machine (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` is forced); the
domain is ``ROS_DOMAIN_ID`` if set, else one derived from the process id, so a demo does
not talk to other nodes of the machine.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import subprocess
import sys
import time
from typing import List, Optional, Sequence

import numpy as np

from tirecav_core.errors import InputError, ParameterError, TirecavError

#: Controls the demo can switch on half-way (parameter names).
CONTROLS = {'acoustic_damping': 'controls.acoustic_damping.enabled',
            'secondary_cavities': 'controls.secondary_cavities.enabled'}
#: Where the cavity peak is searched for (largest |H_fz,road| of the model) [Hz].
CAVITY_SEARCH_HZ = (190.0, 250.0)
#: Half-width of the cavity band around the peak whose F_z level is reported [Hz].
CAVITY_HALF_BAND_HZ = 5.0
#: Content of the road below this frequency is followed by the suspension [Hz].
HUB_FOLLOWS_BELOW_HZ = 4.0
#: Samples sent but not yet answered, at most (below the QoS depth of 1000).
WINDOW = 800
#: Skipped after the start and after the switch before the spectra [s].
SETTLE_S = 0.3
#: Wheel-angle grid of the rotating-tube variants [deg]. The demo sends no joint_states,
#: so the wheel stays at angle 0 and only the first grid angle is used; a coarse grid
#: keeps the simulator's background assembly of the others (minutes at the default 5 deg)
#: from competing with the real-time stream.
ANGLE_STEP_DEG = 90.0

_REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def default_config_path() -> str:
    """Return the default parameters file (source tree, else the installed share dir)."""
    path = os.path.join(_REPO, 'config', 'tire_195_65R15.yaml')
    if os.path.exists(path):
        return path
    from ament_index_python.packages import get_package_share_directory
    return os.path.join(get_package_share_directory('tirecav_ros'), 'config',
                        'tire_195_65R15.yaml')


def road_input(config_path: str, iso_class: str, speed_kmh: float, duration_s: float,
               rate_hz: float, seed: int = 1) -> np.ndarray:
    """
    Return the road height relative to the hub [m], one sample per 1 / rate_hz.

    ISO 8608 profile (:func:`tirecav_core.road.iso8608_profile`) enveloped by the tire's
    tandem cams (:mod:`tirecav_core.enveloping`, the effective height), with the
    harmonics below :data:`HUB_FOLLOWS_BELOW_HZ` removed.
    """
    from tirecav_core.enveloping import CamParameters, envelope_profile
    from tirecav_core.parameters import ModelConfig
    from tirecav_core.road import iso8608_profile
    cfg = ModelConfig.from_yaml(config_path)
    profile = iso8608_profile(iso_class, speed_kmh / 3.6, duration_s, rate_hz, seed=seed)
    profile, _ = envelope_profile(profile, 'cams', CamParameters.from_config(cfg),
                                  band_limited=True)
    z = profile.z
    spec = np.fft.rfft(z)
    freq = np.fft.rfftfreq(z.size, 1.0 / rate_hz)
    spec[freq < HUB_FOLLOWS_BELOW_HZ] = 0.0
    return np.fft.irfft(spec, z.size)


def cavity_peak_hz(config_path: str) -> float:
    """
    Return the cavity peak of the model: the largest |H_fz,road| in the search band [Hz].

    Frequency-domain solution of the assembled system (``AssembledSystem.frf``) on a
    1 Hz grid, refined to 0.25 Hz.
    """
    from tirecav_core.model import build_model
    from tirecav_core.parameters import ModelConfig
    system = build_model(ModelConfig.from_yaml(config_path), 'deformed').system

    def best(f):
        h = system.frf(f, inputs=['road'], outputs=['fz'], method='direct')[:, 0, 0]
        return float(f[np.argmax(np.abs(h))])
    f0 = best(np.arange(CAVITY_SEARCH_HZ[0], CAVITY_SEARCH_HZ[1] + 0.5, 1.0))
    return best(np.arange(f0 - 1.0, f0 + 1.125, 0.25))


class _Client:
    """The demo's node: publishes the road, records wrenches, calls parameter services."""

    def __init__(self, domain_id: int) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        from geometry_msgs.msg import PointStamped, WrenchStamped
        from rcl_interfaces.srv import SetParameters
        from tirecav_ros.spindle_loads_node import stream_qos
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node('tirecav_demo', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        qos = stream_qos(1000)
        self.road = self.node.create_publisher(PointStamped, 'road_height', qos)
        self.received: List = []
        self.node.create_subscription(WrenchStamped, 'spindle_wrench',
                                      self.received.append, qos)
        self.set_client = self.node.create_client(SetParameters,
                                                  '/spindle_loads/set_parameters')
        from diagnostic_msgs.msg import DiagnosticArray
        self.diagnostics: List = []
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self.diagnostics.append,
                                      10)
        # The executor spins on its own thread (rclpy.spin-style: several ready callbacks
        # per wait); the main thread paces the road and polls.
        import threading
        self._thread = threading.Thread(target=self._spin, daemon=True, name='demo-spin')
        self._thread.start()

    def _spin(self) -> None:
        from rclpy.executors import ExternalShutdownException
        try:
            self.executor.spin()
        except ExternalShutdownException:
            pass

    def spin_until(self, predicate, timeout: float, what: str) -> None:
        end = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > end:
                raise InputError(f'demo: timed out after {timeout:g} s waiting for {what}')
            time.sleep(0.001)

    def set_parameter(self, name: str, value) -> None:
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter
        request = SetParameters.Request(parameters=[Parameter(name, value=value)
                                                    .to_parameter_msg()])
        future = self.set_client.call_async(request)
        self.spin_until(future.done, 10.0, f'setting {name}')
        result = future.result().results[0]
        if not result.successful:
            raise ParameterError(name, f'the node refused the change: {result.reason}')

    def wait_active(self, name: str, value, timeout: float) -> None:
        """Wait until the node's diagnostics report the control ``name`` active."""
        from tirecav_ros.conversions import values_of
        text = ('true' if value else 'false') if isinstance(value, bool) else f'{value:.6g}'
        self.diagnostics.clear()

        def active() -> bool:
            for msg in self.diagnostics:
                for st in msg.status:
                    v = values_of(st.values)
                    if v.get(f'active.{name}') == text and v.get('controls_pending') == '0':
                        return True
            return False
        self.spin_until(active, timeout, f'{name} to become active')

    def close(self) -> None:
        import rclpy
        self.executor.shutdown(timeout_sec=1.0)
        self._thread.join(timeout=5.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def stop_process(proc: subprocess.Popen, timeout: float = 10.0) -> None:
    """Stop a node process as Ctrl-C does (SIGINT), killing it after ``timeout`` [s]."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _domain_id() -> int:
    text = os.environ.get('ROS_DOMAIN_ID', '')
    if text.strip():
        return int(text)
    return 1 + os.getpid() % 101


def run(out_dir: str, control: str = 'acoustic_damping', duration_s: float = 6.0,
        rate_hz: float = 2000.0, iso_class: str = 'B', speed_kmh: float = 60.0,
        config_path: Optional[str] = None) -> dict:
    """
    Run the demo; return the summary (also written to ``summary.json``).

    Parameters
    ----------
    out_dir : str
        Directory of the output files.
    control : str
        ``acoustic_damping`` or ``secondary_cavities``: switched on half-way.
    duration_s : float
        Length of the real-time stream [s].
    rate_hz : float
        Road sampling rate [Hz].
    iso_class : str
        ISO 8608 road class.
    speed_kmh : float
        Travel speed [km/h].
    config_path : str, optional
        Parameters file (default: config/tire_195_65R15.yaml).

    """
    from tirecav_ros import conversions
    from tirecav_ros.cli.common import ensure_parent, pyplot, write_csv, write_json
    if control not in CONTROLS:
        raise ParameterError('--control', f'expected one of {sorted(CONTROLS)}, got '
                             f'{control!r}')
    if not (math.isfinite(duration_s) and 1.0 <= duration_s <= 60.0):
        raise ParameterError('--duration', f'expected 1 to 60 s, got {duration_s!r}')
    if not (math.isfinite(rate_hz) and 2.0 * CAVITY_SEARCH_HZ[1] < rate_hz <= 20000.0):
        raise ParameterError('--rate', f'expected {2 * CAVITY_SEARCH_HZ[1]:g} to 20000 Hz, '
                             f'got {rate_hz!r}')
    config_path = config_path or default_config_path()
    ensure_parent(os.path.join(out_dir, 'x'))
    z = road_input(config_path, iso_class, speed_kmh, duration_s, rate_hz)
    n = z.size
    period_ns = round(1e9 / rate_hz)
    half = n // 2

    domain = _domain_id()
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    log_path = os.path.join(out_dir, 'node.log')
    started = time.monotonic()
    with open(log_path, 'wb') as log:
        proc = subprocess.Popen(
            [sys.executable, '-m', 'tirecav_ros.spindle_loads_node', '--ros-args',
             '--params-file', config_path, '-p', 'diagnostics_period_s:=0.2',
             '-p', f'reduction.angle_step_deg:={ANGLE_STEP_DEG}'],
            env=env, stdout=log, stderr=subprocess.STDOUT)
        client = None
        try:
            client = _Client(domain)
            f_cav = cavity_peak_hz(config_path)       # while the node builds its model
            client.spin_until(
                lambda: (client.road.get_subscription_count() >= 1
                         and client.node.count_publishers('/spindle_wrench') >= 1
                         and client.set_client.service_is_ready()),
                30.0, 'the node to start (see node.log)')
            startup_s = time.monotonic() - started
            time.sleep(0.2)
            t0_ns = time.time_ns()
            switch_sent = None
            switch_wait_s = 0.0
            wall0 = time.perf_counter()
            i = 0
            while i < n:
                if proc.poll() is not None:
                    raise InputError(f'demo: the node exited with status {proc.returncode} '
                                     f'(see {log_path})')
                if i == half and switch_sent is None:
                    client.spin_until(lambda: len(client.received) >= i, 10.0,
                                      'the wrenches before the switch')
                    paused = time.perf_counter()
                    client.set_parameter(CONTROLS[control], True)
                    client.wait_active(CONTROLS[control], True, 45.0)
                    switch_sent = i
                    switch_wait_s = time.perf_counter() - paused
                    wall0 += switch_wait_s                    # keep the real-time pace
                due = min(n, int((time.perf_counter() - wall0) * rate_hz) + 1)
                if switch_sent is None:
                    due = min(due, half)
                while i < due and i - len(client.received) < WINDOW:
                    client.road.publish(conversions.road_msg(t0_ns + i * period_ns, z[i]))
                    i += 1
                time.sleep(0.0005)
            stream_s = time.perf_counter() - wall0
            client.spin_until(lambda: len(client.received) >= n, 20.0, 'all wrenches')
        finally:
            if client is not None:
                client.close()
            stop_process(proc)

    stamps = np.array([conversions.stamp_to_ns(m.header.stamp) for m in client.received])
    expected = t0_ns + np.arange(n) * period_ns
    if stamps.size != n or not np.array_equal(stamps, expected):
        raise InputError(f'demo: expected {n} wrenches stamped like the inputs, got '
                         f'{stamps.size}')
    wrench = np.array([conversions.msg_to_wrench(m) for m in client.received])
    t = (stamps - t0_ns) * 1e-9
    fz = wrench[:, 2]

    from tirecav_ros.analysis import band_power_db, welch_psd
    settle = int(SETTLE_S * rate_hz)
    nper = min(1024, (half - settle) // 2)
    f_b, p_b, welch = welch_psd(fz[settle:half], rate_hz, nperseg=nper)
    _, p_a, _ = welch_psd(fz[half + settle:], rate_hz, nperseg=nper)
    _, r_b, _ = welch_psd(z[settle:half], rate_hz, nperseg=nper)
    _, r_a, _ = welch_psd(z[half + settle:], rate_hz, nperseg=nper)
    band = (f_cav - CAVITY_HALF_BAND_HZ, f_cav + CAVITY_HALF_BAND_HZ)
    before = band_power_db(f_b, p_b, band)
    after = band_power_db(f_b, p_a, band)
    wide = [band_power_db(f_b, p, CAVITY_SEARCH_HZ) for p in (p_b, p_a)]
    # The two halves see different stretches of road: the change of the transmissibility
    # (F_z PSD over road PSD) removes that difference.
    trans_change = (after - before) - (band_power_db(f_b, r_a, band)
                                       - band_power_db(f_b, r_b, band))

    png = os.path.join(out_dir, 'fz_spectrum.png')
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ax.semilogy(f_b, p_b, label=f'before: {control} off')
    ax.semilogy(f_b, p_a, label=f'after: {control} on')
    ax.axvspan(*band, color='0.85', label=f'cavity band {band[0]:g}-{band[1]:g} Hz')
    ax.set_xlim(0, min(600.0, rate_hz / 2))
    ax.set_xlabel('frequency [Hz]')
    ax.set_ylabel('PSD of F_z [N^2/Hz]')
    ax.set_title(f'Spindle F_z, ISO 8608 class {iso_class} at {speed_kmh:g} km/h: '
                 f'{after - before:+.1f} dB at the cavity peak')
    ax.grid(True, which='both', alpha=0.3)
    ax.legend()
    fig.text(0.5, 0.005, welch.describe(), ha='center', va='bottom', fontsize=7)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    fig.savefig(png, dpi=120)
    plt.close(fig)
    csv_path = os.path.join(out_dir, 'fz_spectrum.csv')
    write_csv(csv_path, {'freq_hz': f_b.tolist(), 'psd_fz_before_N2_per_hz': p_b.tolist(),
                         'psd_fz_after_N2_per_hz': p_a.tolist(),
                         'psd_road_before_m2_per_hz': r_b.tolist(),
                         'psd_road_after_m2_per_hz': r_a.tolist()})
    wrench_path = os.path.join(out_dir, 'wrench.csv')
    columns = {'t_s': t.tolist(), 'road_m': z.tolist()}
    for k, name in enumerate(('fx_N', 'fy_N', 'fz_N', 'mx_Nm', 'my_Nm', 'mz_Nm')):
        columns[name] = wrench[:, k].tolist()
    write_csv(wrench_path, columns)
    summary = {
        'control': CONTROLS[control], 'switched_at_s': float(t[half]),
        'road': {'iso8608_class': iso_class, 'speed_kmh': speed_kmh, 'rate_hz': rate_hz,
                 'duration_s': duration_s, 'samples': int(n),
                 'high_pass_hz': HUB_FOLLOWS_BELOW_HZ},
        'cavity_peak_hz': f_cav, 'cavity_band_hz': list(band),
        'fz_wide_band_hz': list(CAVITY_SEARCH_HZ),
        'fz_wide_band_change_db': wide[1] - wide[0],
        'fz_band_level_before_db': before, 'fz_band_level_after_db': after,
        'fz_band_change_db': after - before,
        'welch': welch.as_dict(),
        'transmissibility_band_change_db': trans_change,
        'node_startup_s': startup_s, 'stream_wall_s': stream_s,
        'switch_wait_s': switch_wait_s,
        'files': {'spectrum_png': png, 'spectrum_csv': csv_path, 'wrench_csv': wrench_path,
                  'node_log': log_path},
    }
    write_json(summary, os.path.join(out_dir, 'summary.json'))
    return summary


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the demo from the command line; return the exit status."""
    parser = argparse.ArgumentParser(prog='python -m tirecav_ros.demo',
                                     description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--out', default='out/demo', help='output directory')
    parser.add_argument('--control', default='acoustic_damping', choices=sorted(CONTROLS),
                        help='cavity control switched on half-way')
    parser.add_argument('--duration', type=float, default=6.0, help='stream length [s]')
    parser.add_argument('--rate', type=float, default=2000.0, help='road sampling rate [Hz]')
    parser.add_argument('--config', default=None, help='parameters file')
    args = parser.parse_args(argv)
    try:
        s = run(args.out, args.control, args.duration, args.rate, config_path=args.config)
    except TirecavError as exc:
        print(f'tirecav demo: error: {exc}', file=sys.stderr)
        return 2
    print(f'node up in {s["node_startup_s"]:.1f} s; streamed {s["road"]["samples"]} road '
          f'samples at {s["road"]["rate_hz"]:g} Hz in {s["stream_wall_s"]:.1f} s; '
          f'{s["control"]} switched on at t = {s["switched_at_s"]:.2f} s')
    lo, hi = s['cavity_band_hz']
    print(f'F_z level in the cavity band {lo:g}-{hi:g} Hz (peak {s["cavity_peak_hz"]:g} Hz): '
          f'{s["fz_band_level_before_db"]:.1f} dB -> {s["fz_band_level_after_db"]:.1f} dB '
          f're 1 N^2 ({s["fz_band_change_db"]:+.1f} dB; transmissibility '
          f'{s["transmissibility_band_change_db"]:+.1f} dB; '
          f'{CAVITY_SEARCH_HZ[0]:g}-{CAVITY_SEARCH_HZ[1]:g} Hz: '
          f'{s["fz_wide_band_change_db"]:+.1f} dB)')
    for key, path in s['files'].items():
        print(f'{key}: {path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
