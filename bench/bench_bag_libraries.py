"""
Benchmark: the bulk bag path beside the libraries' own per-message paths.

One input bag of ``--samples`` road samples (three messages each: hub displacement,
joint state, road height), written and read four ways, the figures printed:

- write: ``tirecav_ros.bags.write_input_bag`` (bulk CDR + bulk MCAP records) against
  rosbags' ``Writer`` fed the same CDR records one ``write`` call per message;
- read: ``tirecav_ros.bags.read_inputs`` (numbers by byte offset, chunk by chunk) against
  rosbags' ``Reader.messages`` with ``deserialize_cdr`` per message, and the mcap library's
  ``iter_decoded_messages`` with the ``mcap_ros2`` decoder, each taking the same numbers
  out (point.z, vector.z, the joint position).

Run: ``.venv/bin/python bench/bench_bag_libraries.py [--samples N]``.
"""

import argparse
import os
import shutil
import sys
import tempfile
import time


def _size(path):
    return sum(os.path.getsize(os.path.join(path, f)) for f in os.listdir(path))


def main(argv=None) -> int:
    """Run the benchmark and print its figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--samples', type=int, default=100_000,
                        help='road samples (3 messages each)')
    args = parser.parse_args(argv)

    import numpy as np

    from tirecav_ros import bags, mcap_writer

    n = args.samples
    stamps = 10 ** 9 + np.arange(n, dtype=np.int64) * 100_000
    road = 1e-3 * np.sin(np.arange(n) * 0.01)
    angle = np.arange(n) * 1e-3
    work = tempfile.mkdtemp(prefix='bench_bags.')
    try:
        ours = os.path.join(work, 'ours')
        t0 = time.perf_counter()
        bags.write_input_bag(ours, stamps, road, wheel_angle=angle)
        t_write = time.perf_counter() - t0

        from rosbags.rosbag2 import StoragePlugin, Writer
        store = bags.typestore()
        xyz = np.zeros((n, 3))
        parts = [bags.encode_point_stamped(stamps, xyz),
                 bags.encode_joint_state(stamps, angle)]
        xyz[:, 2] = road
        parts.append(bags.encode_point_stamped(stamps, xyz))
        topics = [('/hub_displacement', bags.VECTOR3_STAMPED),
                  ('/joint_states', bags.JOINT_STATE), ('/road_height', bags.POINT_STAMPED)]
        records = [[p[i].tobytes() for i in range(n)] for p in parts]  # not timed
        ref = os.path.join(work, 'rosbags')
        t0 = time.perf_counter()
        w = Writer(ref, version=9, storage_plugin=StoragePlugin.MCAP)
        w.open()
        conns = [w.add_connection(t, typ, typestore=store,
                                  offered_qos_profiles=[mcap_writer.offered_qos()])
                 for t, typ in topics]
        for i in range(n):
            log = int(stamps[i])
            for c, rec in zip(conns, records):
                w.write(c, log, rec[i])
        w.close()
        t_rosbags_write = time.perf_counter() - t0

        t0 = time.perf_counter()
        inp = bags.read_inputs(ours)
        t_read = time.perf_counter() - t0

        from rosbags.rosbag2 import Reader
        t0 = time.perf_counter()
        got = 0.0
        with Reader(ours) as r:
            for conn, _, raw in r.messages():
                msg = store.deserialize_cdr(raw, conn.msgtype)
                if conn.msgtype == bags.POINT_STAMPED:
                    got += msg.point.z
                elif conn.msgtype == bags.VECTOR3_STAMPED:
                    got += msg.vector.z
                else:
                    got += msg.position[0]
        t_rosbags_read = time.perf_counter() - t0

        from mcap.reader import make_reader
        from mcap_ros2.decoder import DecoderFactory
        t0 = time.perf_counter()
        got2 = 0.0
        with open(os.path.join(ours, 'ours.mcap'), 'rb') as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            for _, channel, _, msg in reader.iter_decoded_messages(log_time_order=True):
                if channel.topic == '/road_height':
                    got2 += msg.point.z
                elif channel.topic == '/hub_displacement':
                    got2 += msg.vector.z
                else:
                    got2 += msg.position[0]
        t_mcap_read = time.perf_counter() - t0
        # The three readers took the same numbers out.
        expect = float(np.sum(inp.road)) + float(np.sum(angle))
        assert abs(got - expect) <= 1e-9 * max(1.0, abs(expect)), (got, expect)
        assert abs(got2 - expect) <= 1e-9 * max(1.0, abs(expect)), (got2, expect)

        m = 3 * n
        print(f'bench_bag_libraries: {n} road samples, {m} messages, bag '
              f'{_size(ours) / 2 ** 20:.1f} MiB')

        def line(what, t):
            print(f'  {what:44s} {t:7.3f} s  {m / t / 1e6:6.2f} M msg/s')
        line('write: bags.write_input_bag (bulk)', t_write)
        line('write: rosbags Writer, one write per message', t_rosbags_write)
        line('read:  bags.read_inputs (bulk)', t_read)
        line('read:  rosbags Reader + deserialize_cdr', t_rosbags_read)
        line('read:  mcap iter_decoded_messages (mcap_ros2)', t_mcap_read)
        print(f'  bulk speed-up: write {t_rosbags_write / t_write:.0f}x, read '
              f'{t_rosbags_read / t_read:.0f}x (rosbags), {t_mcap_read / t_read:.0f}x (mcap)')
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
