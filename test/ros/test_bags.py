"""Tests of the bag modules: bulk CDR, MCAP writing and streaming reads, bad bags."""

import os
from pathlib import Path

import numpy as np
import pytest

from tirecav_core.enveloping import CamParameters, envelope_profile
from tirecav_core.errors import InputError
from tirecav_core.parameters import ModelConfig
from tirecav_core.road import contact_length, iso8608_profile, rolling_radius, wheel_angle
from tirecav_ros import bags, mcap_writer
from tirecav_ros.cli import main
from tirecav_ros.cli.cmd_static import static_state

FRAMES = ['', 'a', 'map', 'odom', 'wheel_hub', 'abcdefgh']


@pytest.fixture(scope='module')
def store():
    """Return the rosbags type store of ROS 2 Jazzy."""
    return bags.typestore()


def _header(store, ns, frame_id):
    t = store.types
    return t['std_msgs/msg/Header'](
        stamp=t['builtin_interfaces/msg/Time'](sec=ns // 10 ** 9, nanosec=ns % 10 ** 9),
        frame_id=frame_id)


def _vec(store, cls, x, y, z):
    return store.types[cls](x=float(x), y=float(y), z=float(z))


@pytest.mark.parametrize('frame_id', FRAMES, ids=[f'frame{len(f)}' for f in FRAMES])
def test_bulk_cdr_equals_rosbags_serializer(store, frame_id):
    """Bulk records equal rosbags' serialize_cdr byte for byte (every padding case)."""
    rng = np.random.default_rng(len(frame_id))
    n = 7
    stamps = rng.integers(0, 2 ** 40, n)
    xyz = rng.normal(size=(n, 3))
    wrench = rng.normal(size=(n, 6))
    pos = rng.normal(size=n)
    joint = 'wheel_joint' + frame_id
    point_rows = bags.encode_point_stamped(stamps, xyz, frame_id)
    wrench_rows = bags.encode_wrench_stamped(stamps, wrench, frame_id)
    joint_rows = bags.encode_joint_state(stamps, pos, joint, frame_id)
    rate = rng.normal(size=n)
    rate_rows = bags.encode_joint_state(stamps, pos, joint, frame_id, velocity=rate)
    t = store.types
    for i in range(n):
        h = _header(store, int(stamps[i]), frame_id)
        msgs = [
            (t[bags.POINT_STAMPED](header=h, point=_vec(store, 'geometry_msgs/msg/Point',
                                                        *xyz[i])), point_rows[i]),
            (t[bags.VECTOR3_STAMPED](header=h, vector=_vec(
                store, 'geometry_msgs/msg/Vector3', *xyz[i])), point_rows[i]),
            (t[bags.WRENCH_STAMPED](header=h, wrench=t['geometry_msgs/msg/Wrench'](
                force=_vec(store, 'geometry_msgs/msg/Vector3', *wrench[i, :3]),
                torque=_vec(store, 'geometry_msgs/msg/Vector3', *wrench[i, 3:]))),
             wrench_rows[i]),
            (t[bags.JOINT_STATE](header=h, name=[joint], position=np.array([pos[i]]),
                                 velocity=np.zeros(0), effort=np.zeros(0)), joint_rows[i]),
            (t[bags.JOINT_STATE](header=h, name=[joint], position=np.array([pos[i]]),
                                 velocity=np.array([rate[i]]), effort=np.zeros(0)),
             rate_rows[i]),
        ]
        for msg, row in msgs:
            assert bytes(store.serialize_cdr(msg, msg.__msgtype__)) == row.tobytes()
    # Reading by offset returns exactly what was encoded (bit-equal doubles).
    s, v, slow = bags.decode_records(bags.POINT_STAMPED, point_rows)
    np.testing.assert_array_equal(s, stamps)
    np.testing.assert_array_equal(v, xyz[:, 2])
    assert not slow.any()
    s, v, slow = bags.decode_records(bags.WRENCH_STAMPED, wrench_rows)
    np.testing.assert_array_equal(v, wrench)
    assert not slow.any()
    s, v, slow = bags.decode_records(bags.JOINT_STATE, joint_rows, joint)
    np.testing.assert_array_equal(v, pos)
    assert not slow.any()
    s, v, slow = bags.decode_records(bags.JOINT_STATE, rate_rows, joint, field='velocity')
    np.testing.assert_array_equal(v, rate)
    assert not slow.any()
    s, v, slow = bags.decode_records(bags.JOINT_STATE, rate_rows, joint)
    np.testing.assert_array_equal(v, pos)
    # no velocity sequence: NaN, the node keeps its speed
    assert np.all(np.isnan(bags.decode_records(bags.JOINT_STATE, joint_rows, joint,
                                               field='velocity')[1]))


def test_decode_matches_rosbags_and_rclpy_records(store):
    """Offsets read records from rclpy's serializer (junk padding, extra bytes) too."""
    from geometry_msgs.msg import PointStamped
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    rows, expect = [], []
    for k, frame in enumerate(FRAMES):
        m = JointState()
        m.header.stamp.sec, m.header.stamp.nanosec = 5 + k, 7
        m.header.frame_id = frame
        m.name = ['left', 'wheel_joint']
        m.position = [0.25, 1.0 + k]
        m.velocity = [2.0]
        rows.append(np.frombuffer(serialize_message(m), np.uint8))
        expect.append(1.0 + k)
    for row, value in zip(rows, expect):
        s, v, _ = bags.decode_records(bags.JOINT_STATE, row[None])
        assert v[0] == value
        # velocity of the second joint: the sequence is shorter than the names
        s, v, _ = bags.decode_records(bags.JOINT_STATE, row[None], field='velocity')
        assert np.isnan(v[0])
        s, v, _ = bags.decode_records(bags.JOINT_STATE, row[None], 'left', field='velocity')
        assert v[0] == 2.0
    p = PointStamped()
    p.header.frame_id = 'map'
    p.header.stamp.sec = 9
    p.point.z = -0.125
    row = np.frombuffer(serialize_message(p), np.uint8)[None]
    s, v, slow = bags.decode_records(bags.POINT_STAMPED, row)
    assert (s[0], v[0], slow[0]) == (9 * 10 ** 9, -0.125, False)
    # A joint state without the wheel joint reads as NaN (the node ignores it).
    m = JointState()
    m.name = ['other']
    m.position = [3.0]
    s, v, _ = bags.decode_records(bags.JOINT_STATE,
                                  np.frombuffer(serialize_message(m), np.uint8)[None])
    assert np.isnan(v[0])


def _rosbags_reference(path, store, topics, rows_per_topic, stamps):
    from rosbags.rosbag2 import StoragePlugin, Writer
    w = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    w.open()
    conns = [w.add_connection(t, typ, typestore=store,
                              offered_qos_profiles=[mcap_writer.offered_qos()])
             for t, typ in topics]
    for i in range(stamps.size):
        for c, rows in zip(conns, rows_per_topic):
            w.write(c, int(stamps[i]), rows[i].tobytes())
    w.close()


def _before_metadata(data):
    """Return an MCAP file's bytes up to its first Metadata record (opcode 0x0C)."""
    pos = 8                                      # magic
    while pos < len(data):
        op, length = data[pos], int.from_bytes(data[pos + 1:pos + 9], 'little')
        if op == 0x0C:
            return data[:pos]
        pos += 9 + length
    raise AssertionError('no metadata record')


def test_bulk_mcap_file_equals_rosbags_writer(tmp_path, store):
    """
    The bulk writer produces rosbags' own file byte for byte (3 chunks).

    Up to the metadata record, which differs only by ``ros_distro`` (rosbags writes its
    own name, this package the distribution rosbag2 writes); the summaries are equal.
    """
    n = 9000          # 27,000 records of 75..91 bytes: about 2.2 MiB, three chunks
    stamps = np.arange(n, dtype=np.int64) * 250_000 + 3
    rng = np.random.default_rng(4)
    road = rng.normal(size=n) * 1e-3
    angle = np.cumsum(np.full(n, 1e-3))
    ours = tmp_path / 'ours' / 'bag'
    ref = tmp_path / 'ref' / 'bag'
    bags.write_input_bag(str(ours), stamps, road, wheel_angle=angle)
    xyz = np.zeros((n, 3))
    xyz[:, 2] = road
    topics = [('/hub_displacement', bags.VECTOR3_STAMPED),
              ('/joint_states', bags.JOINT_STATE), ('/road_height', bags.POINT_STAMPED)]
    os.makedirs(ref.parent)
    _rosbags_reference(ref, store, topics,
                       [bags.encode_point_stamped(stamps, np.zeros((n, 3))),
                        bags.encode_joint_state(stamps, angle),
                        bags.encode_point_stamped(stamps, xyz)], stamps)
    a = (ours / 'bag.mcap').read_bytes()
    b = (ref / 'bag.mcap').read_bytes()
    assert len(a) > 2 * 2 ** 20
    assert _before_metadata(a) == _before_metadata(b)
    from mcap.reader import make_reader
    summaries = [make_reader(open(p, 'rb')).get_summary()
                 for p in (ours / 'bag.mcap', ref / 'bag.mcap')]
    assert summaries[0].statistics == summaries[1].statistics
    assert summaries[0].chunk_indexes == summaries[1].chunk_indexes
    assert summaries[0].channels == summaries[1].channels
    import yaml
    meta = [yaml.safe_load((d / 'metadata.yaml').read_text()) for d in (ours, ref)]
    assert meta[0]['rosbag2_bagfile_information'].pop('ros_distro') == 'jazzy'
    assert meta[1]['rosbag2_bagfile_information'].pop('ros_distro') == 'rosbags'
    assert meta[0] == meta[1]
    assert sorted(os.listdir(ours.parent)) == ['bag']        # no temporary left behind


def test_road_bag_read_back_by_anyreader_and_rclpy(tmp_path, store):
    """A `tirecav road` bag has the right types, counts, stamps and values."""
    from geometry_msgs.msg import PointStamped, Vector3Stamped
    from rclpy.serialization import deserialize_message
    from rosbags.highlevel import AnyReader
    from sensor_msgs.msg import JointState
    out = tmp_path / 'road'
    rc = main(['road', '--iso-class', 'D', '--speed-kmh', '54', '--duration', '0.5',
               '--rate-hz', '2000', '--seed', '3', '--hub-zero', '--start-time', '2.5',
               '--out', str(out)])
    assert rc == 0
    # Independent: the profile the command should have written (same core calls: the
    # default tandem cams of the default tire over the Fourier-interpolated road).
    a, h = 0.318, 0.01
    prof, eff = envelope_profile(iso8608_profile('D', 15.0, 0.5, 2000.0, seed=3),
                                 'cams', CamParameters.for_tire(a, contact_length(a, h)),
                                 band_limited=True)
    # rolling without slip at a - h_bar / 3, h_bar the depth the load-set contact found
    r_e = rolling_radius(a, static_state(ModelConfig.default())['static_depth_m'])
    angle = wheel_angle(prof.distance, r_e)
    stamps = 2_500_000_000 + np.arange(1000) * 500_000      # 0.5 ms steps, exact in ns
    types = {'road_height': PointStamped, 'hub_displacement': Vector3Stamped,
             'joint_states': JointState, 'road_slope': Vector3Stamped}
    seen = {t: [] for t in types}
    with AnyReader([out], default_typestore=store) as reader:
        conns = {c.topic: c for c in reader.connections}
        # Absolute names, as ros2 bag record writes them.
        assert {t: (c.msgtype, c.msgcount) for t, c in conns.items()} == {
            '/road_height': (bags.POINT_STAMPED, 1000),
            '/hub_displacement': (bags.VECTOR3_STAMPED, 1000),
            '/joint_states': (bags.JOINT_STATE, 1000),
            '/road_slope': (bags.VECTOR3_STAMPED, 1000)}
        for conn, log_ns, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            topic = conn.topic.lstrip('/')
            ros = deserialize_message(bytes(raw), types[topic])
            stamp = msg.header.stamp.sec * 10 ** 9 + msg.header.stamp.nanosec
            assert stamp == log_ns
            assert ros.header.stamp.sec * 10 ** 9 + ros.header.stamp.nanosec == stamp
            if topic == 'road_height':
                assert ros.point.z == msg.point.z
                seen[topic].append((stamp, msg.point.z))
            elif topic == 'hub_displacement':
                seen[topic].append((stamp, ros.vector.z))
            elif topic == 'road_slope':
                assert ros.vector.x == msg.vector.x
                seen[topic].append((stamp, ros.vector.x))
            else:
                assert list(ros.name) == ['wheel_joint'] == list(msg.name)
                assert ros.velocity[0] == msg.velocity[0]
                seen[topic].append((stamp, ros.position[0], ros.velocity[0]))
    road = np.array(seen['road_height'])
    np.testing.assert_array_equal(road[:, 0], stamps)
    np.testing.assert_array_equal(road[:, 1], prof.z)          # doubles copied exactly
    np.testing.assert_array_equal(np.array(seen['hub_displacement'])[:, 1], 0.0)
    slope = np.array(seen['road_slope'])
    np.testing.assert_array_equal(slope[:, 0], stamps)
    np.testing.assert_array_equal(slope[:, 1], eff.slope)       # the cams' slope
    joint = np.array(seen['joint_states'])
    np.testing.assert_array_equal(joint[:, 1], angle)
    # 54 km/h: the wheel speed 15 m/s / r_e (differences of the distance: round-off)
    np.testing.assert_allclose(joint[:, 2], 15.0 / r_e, rtol=1e-9)


def _bag_by_hand(path, store, messages, storage='mcap'):
    """Write ``(topic, msgtype, log_ns, cdr bytes)`` with rosbags' per-message writer."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    w = Writer(path, version=9, storage_plugin=plugin)
    w.open()
    conns = {}
    for topic, msgtype, _, _ in messages:
        if topic not in conns:
            conns[topic] = w.add_connection(topic, msgtype, typestore=store)
    for topic, _, log_ns, data in messages:
        w.write(conns[topic], int(log_ns), data)
    w.close()


def _point(stamp, z, frame=''):
    return bags.encode_point_stamped([stamp], [[0.0, 0.0, z]], frame)[0].tobytes()


def _joint(stamp, angle, name='wheel_joint'):
    return bags.encode_joint_state([stamp], [angle], name)[0].tobytes()


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'], ids=['mcap', 'sqlite3'])
def test_inputs_latest_hub_and_angle_in_bag_order(tmp_path, store, storage):
    """Hub and angle are the latest finite values before each road message."""
    nan = float('nan')
    R, H, J = '/road_height', 'hub_displacement', 'joint_states'    # old relative names
    P, V, S = bags.POINT_STAMPED, bags.VECTOR3_STAMPED, bags.JOINT_STATE
    msgs = [
        (R, P, 10, _point(10, 0.1)),                 # before any hub / angle: zeros
        (H, V, 15, _point(15, 0.002)),
        (J, S, 15, _joint(15, 1.5)),
        (R, P, 20, _point(20, 0.2, 'long_frame')),   # irregular layout: per-message path
        (H, V, 25, _point(25, nan)),                 # ignored, as the node ignores it
        (J, S, 25, _joint(25, 9.0, 'other')),        # joint not named: ignored
        (R, P, 30, _point(30, nan)),                 # kept: the simulator rejects it
        (H, V, 30, _point(30, 0.004)),               # same log time, after the road
        (R, P, 40, _point(40, 0.4)),
    ]
    path = tmp_path / 'bag'
    _bag_by_hand(path, store, msgs, storage)
    inp = bags.read_inputs(str(path))
    np.testing.assert_array_equal(inp.stamp_ns, [10, 20, 30, 40])
    np.testing.assert_array_equal(inp.road[[0, 1, 3]], [0.1, 0.2, 0.4])
    assert np.isnan(inp.road[2])
    np.testing.assert_array_equal(inp.hub, [0.0, 0.002, 0.002, 0.004])
    np.testing.assert_array_equal(inp.wheel_angle, [0.0, 1.5, 1.5, 1.5])
    np.testing.assert_allclose(inp.time_s(), [0.0, 1e-8, 2e-8, 3e-8], rtol=1e-12)
    assert inp.counts['hub_nonfinite'] == 1 and inp.counts['joint_missing'] == 1


def test_blocks_are_bounded_by_a_chunk(tmp_path):
    """Streaming reads hold one MCAP chunk (about 1 MiB) of raw records at a time."""
    n = 20000
    path = tmp_path / 'bag'
    bags.write_input_bag(str(path), np.arange(n) * 10 ** 6, np.zeros(n),
                         wheel_angle=np.zeros(n))
    sizes = []
    with bags.BagReader(str(path)) as bag:
        for block in bag.blocks(list(bags.WheelTopics.resolve().types())):
            buffers = {id(b.data): b.data.size for b in block.values()}
            sizes.append(sum(buffers.values()))
    assert len(sizes) >= 4
    # rosbags closes a chunk at the first record past 2^20 bytes (records < 100 bytes).
    assert max(sizes) <= 2 ** 20 + 100


def test_output_bag_copies_inputs_and_places_wrenches(tmp_path, store):
    """The output holds the inputs byte for byte and one wrench after each accepted road."""
    from rosbags.highlevel import AnyReader
    n = 3000
    stamps = 10 ** 9 + np.arange(n, dtype=np.int64) * 10 ** 6
    rng = np.random.default_rng(2)
    road = rng.normal(size=n)
    src = tmp_path / 'in'
    bags.write_input_bag(str(src), stamps, road, wheel_angle=np.arange(n) * 0.01)
    inp = bags.read_inputs(str(src))
    accepted = np.ones(n, dtype=bool)
    accepted[[5, 17, 2999]] = False
    wrench = rng.normal(size=(n, 6))
    wrench[5] = np.nan                  # a rejected row's content is never written
    dst = tmp_path / 'out'
    counts = bags.write_output_bag(str(src), str(dst), inp, accepted, wrench, 'hub')
    assert counts == {'/hub_displacement': n, '/joint_states': n, '/road_height': n,
                      '/spindle_wrench': n - 3}
    with AnyReader([src], default_typestore=store) as r:
        inputs = [(c.topic, t, bytes(d)) for c, t, d in r.messages()]
    with AnyReader([dst], default_typestore=store) as r:
        output = [(c.topic, t, bytes(d)) for c, t, d in r.messages()]
    assert [m for m in output if m[0] != '/spindle_wrench'] == inputs
    expect = iter(np.flatnonzero(accepted))
    for k, (topic, log_ns, data) in enumerate(output):
        if topic != '/spindle_wrench':
            continue
        i = next(expect)
        assert output[k - 1][0] == '/road_height' and output[k - 1][1] == log_ns
        msg = store.deserialize_cdr(data, bags.WRENCH_STAMPED)
        assert msg.header.frame_id == 'hub'
        assert msg.header.stamp.sec * 10 ** 9 + msg.header.stamp.nanosec == stamps[i]
        f, m = msg.wrench.force, msg.wrench.torque
        assert [f.x, f.y, f.z, m.x, m.y, m.z] == wrench[i].tolist()
    s, w, _ = bags.read_wrenches(str(dst))
    np.testing.assert_array_equal(w, wrench[accepted])
    np.testing.assert_array_equal(s, stamps[accepted])


def _bad_bags(tmp_path, store):
    good = tmp_path / 'good'
    n = 20000
    bags.write_input_bag(str(good), np.arange(n) * 10 ** 6, np.zeros(n))
    mcap = good / 'good.mcap'
    data = mcap.read_bytes()
    out = {}
    trunc = tmp_path / 'truncated'
    trunc.mkdir()
    (trunc / 'metadata.yaml').write_text((good / 'metadata.yaml').read_text()
                                         .replace('good.mcap', 'truncated.mcap'))
    # Cut inside the first chunk (about 1 MiB): nothing to recover. A cut after complete
    # chunks is replayed up to them (test_truncated_bags.py).
    (trunc / 'truncated.mcap').write_bytes(data[:100_000])
    out['truncated'] = trunc
    rnd = tmp_path / 'random.mcap'
    rnd.write_bytes(np.random.default_rng(0).integers(0, 256, 5000, dtype=np.uint8)
                    .tobytes())
    out['random'] = rnd
    flipped = bytearray(data)
    flipped[len(data) // 3:len(data) // 3 + 64] = bytes(64)
    corrupt = tmp_path / 'corrupt.mcap'
    corrupt.write_bytes(bytes(flipped))
    out['corrupt'] = corrupt
    nohub = tmp_path / 'noroad'
    _bag_by_hand(nohub, store, [(bags.HUB_TOPIC, bags.VECTOR3_STAMPED, 1, _point(1, 0.0))])
    out['missing-topic'] = nohub
    wrong = tmp_path / 'wrongtype'
    _bag_by_hand(wrong, store, [(bags.ROAD_TOPIC, bags.VECTOR3_STAMPED, 1, _point(1, 0.0))])
    out['wrong-type'] = wrong
    from rosbags.rosbag2 import StoragePlugin, Writer
    empty = tmp_path / 'empty'
    w = Writer(empty, version=9, storage_plugin=StoragePlugin.MCAP)
    w.open()
    w.add_connection(bags.ROAD_TOPIC, bags.POINT_STAMPED, typestore=store)
    w.close()
    out['empty'] = empty
    out['no-such-bag'] = tmp_path / 'nothing'
    return out


BAD = ['truncated', 'random', 'corrupt', 'missing-topic', 'wrong-type', 'empty',
       'no-such-bag']
MATCH = {'truncated': 'truncated|corrupt|not a readable', 'random': 'not a readable',
         'corrupt': 'corrupt|truncated|not a readable', 'missing-topic': 'no /road_height',
         'wrong-type': 'expected geometry_msgs/msg/PointStamped',
         'empty': 'no messages', 'no-such-bag': 'no such bag'}


@pytest.mark.parametrize('kind', BAD, ids=BAD)
def test_bad_bags_raise_input_error(tmp_path, store, kind):
    """Unusable bags raise InputError with a message that says what is wrong."""
    path = _bad_bags(tmp_path, store)[kind]
    with pytest.raises(InputError, match=MATCH[kind]):
        bags.read_inputs(str(path))


def test_writer_leaves_nothing_on_error(tmp_path):
    """A failing write removes its temporary directory; an existing --out is refused."""
    target = tmp_path / 'bag'
    with pytest.raises(InputError, match='non-finite'):
        bags.write_input_bag(str(target), [0, 1], [0.0, float('inf')])
    with pytest.raises(RuntimeError):
        with bags.BagWriter(str(target), [(bags.ROAD_TOPIC, bags.POINT_STAMPED)]) as w:
            w.write_rows(bags.ROAD_TOPIC, [1], bags.encode_point_stamped([1], [[0, 0, 0]]))
            raise RuntimeError('interrupted')
    assert os.listdir(tmp_path) == []
    Path(target).mkdir()
    with pytest.raises(InputError, match='exists already'):
        bags.write_input_bag(str(target), [0, 1], [0.0, 0.0])


def test_import_csv_writes_bag_and_rejects_bad_rows(tmp_path, capsys):
    """`tirecav import-csv`: a good file gives a bag; a bad row exits 2 naming its line."""
    good = tmp_path / 'good.csv'
    good.write_text('distance_m,z_mm\n0,0.5\n1,1.5\n2,-0.5\n', encoding='utf-8')
    out = tmp_path / 'good'
    assert main(['import-csv', str(good), '--out', str(out), '--speed-kmh', '36',
                 '--elevation-unit', 'mm', '--enveloping', 'none']) == 0
    inp = bags.read_inputs(str(out))
    # 1 m at 10 m/s: 0.1 s steps, exact in integer nanoseconds; mm -> m is exact here.
    np.testing.assert_array_equal(inp.stamp_ns, [0, 100_000_000, 200_000_000])
    np.testing.assert_allclose(inp.road, [5e-4, 1.5e-3, -5e-4], rtol=1e-15)
    r_e = rolling_radius(0.318, static_state(ModelConfig.default())['static_depth_m'])
    np.testing.assert_allclose(inp.wheel_angle, [0.0, 1.0 / r_e, 2.0 / r_e], rtol=1e-15)
    np.testing.assert_allclose(inp.wheel_rate, 10.0 / r_e, rtol=1e-12)
    bad = tmp_path / 'bad.csv'
    bad.write_text('0,0\n1,0\n# note\n2;0\n', encoding='utf-8')
    capsys.readouterr()
    assert main(['import-csv', str(bad), '--out', str(tmp_path / 'bad'),
                 '--speed-kmh', '36', '--elevation-unit', 'm']) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'line 4' in err[0]
    assert not (tmp_path / 'bad').exists()
