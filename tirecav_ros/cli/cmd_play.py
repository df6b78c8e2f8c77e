"""
``tirecav play``: publish the topics of a bag with rclpy, in real time or scaled.

The stand-in for ``ros2 bag play`` where no ros2cli is installed. Messages are published
in bag order at their log times (scaled by ``--rate``), each one the CDR record of the
bag turned into an rclpy message by ``rclpy.serialization.deserialize_message``; QoS
RELIABLE, KEEP_LAST 1000, VOLATILE. ``--clock [HZ]`` publishes the bag time on
``/clock`` (rosgraph_msgs/msg/Clock) at HZ per second of wall time (default 40, as
``ros2 bag play --clock``) and always just before the first message and the last, so a
node with ``use_sim_time`` sees the same time source. When rclpy cannot keep up with the
bag's message rate, playback falls behind; it never drops a message.
Topic names: a bag holds absolute names (``/road_height``), read as names relative to the
root of the recording. ``--namespace NS`` re-roots them under NS (``/road_height`` is
published as ``/fl/road_height``, for a node started with ``-r __ns:=/fl``); ``--remap
FROM:=TO`` (repeatable) publishes the bag topic FROM (a relative FROM is taken from the
root, like the bag's names) as TO (a relative TO resolves in NS), and the first matching
rule wins; ``/clock`` stays global. ``--wait-subscribers S`` waits up to S seconds for a
subscriber on every ``road_height`` topic of the bag (every data topic when it has none),
then up to :data:`SETTLE_S` more for the others, before it starts: a node's side inputs
and its ``road_slope`` subscription exist before its ``road_height`` one, and a default
node does not read the ``road_slope`` its bag may carry (named at the start, played
anyway). At the end the player waits until every
subscriber has acknowledged every message (RELIABLE) before it exits.
"""

import argparse

from tirecav_core.errors import InputError, ParameterError
from tirecav_ros import names

QOS_DEPTH = 1000
#: After the ``road_height`` topics are matched, how long the other topics may still take
#: to be matched before the play starts without them [s].
SETTLE_S = 1.0


def register(subparsers) -> None:
    """Add the ``play`` subcommand."""
    parser = subparsers.add_parser(
        'play', help='publish the topics of a bag in real time (rclpy)',
        description='Publish the messages of a bag with rclpy at their recorded times, '
                    'optionally with /clock, like ros2 bag play.')
    parser.add_argument('bag', metavar='BAG', help='bag directory or .mcap file')
    parser.add_argument('--rate', type=float, default=1.0, metavar='F',
                        help='playback speed factor (default 1)')
    parser.add_argument('--clock', type=float, nargs='?', const=40.0, default=None,
                        metavar='HZ', help='publish /clock at HZ (default 40 when given)')
    parser.add_argument('--loop', action='store_true', help='play the bag again and again')
    parser.add_argument('--topics', nargs='+', default=None, metavar='TOPIC',
                        help='publish only these topics (default: all)')
    parser.add_argument('--namespace', default='/', metavar='NS',
                        help='publish the bag topics under this namespace '
                             '(e.g. /fl for a node started with -r __ns:=/fl)')
    parser.add_argument('-r', '--remap', action='append', default=[], metavar='FROM:=TO',
                        help='publish bag topic FROM as TO (repeatable)')
    parser.add_argument('--wait-subscribers', type=float, default=0.0, metavar='S',
                        help='wait up to S seconds for a subscriber on each road_height '
                             'topic (every topic when there is none), then up to 1 s for '
                             'the others')
    parser.add_argument('--ack-timeout', type=float, default=30.0, metavar='S',
                        help='wait up to S seconds at the end for acknowledgements')
    parser.set_defaults(func=run)


def _message_class(msgtype: str):
    """Import the rclpy message class of a type such as ``geometry_msgs/msg/Point``."""
    import importlib
    parts = msgtype.split('/')
    if len(parts) != 3 or parts[1] != 'msg':
        raise InputError(f'cannot publish messages of type {msgtype!r}')
    try:
        return getattr(importlib.import_module(f'{parts[0]}.msg'), parts[2])
    except (ImportError, AttributeError):
        raise InputError(f'message type {msgtype} is not installed for rclpy') from None


def _stream(path: str, topics):
    """Yield ``(topic, log_ns, cdr bytes)`` in bag order, reading block by block."""
    import heapq

    from tirecav_ros import bags

    with bags.BagReader(path) as bag:
        for block in bag.blocks(topics):
            items = []
            for topic, b in block.items():
                for i in range(b.order.size):
                    items.append((int(b.order[i]), topic, int(b.log_ns[i]), b, i))
            heapq.heapify(items)
            while items:
                _, topic, log, b, i = heapq.heappop(items)
                s = int(b.start[i])
                yield topic, log, b.data[s:s + int(b.length[i])].tobytes()


def run(args: argparse.Namespace) -> int:
    """Play the bag; return the exit status."""
    import math

    from tirecav_ros import bags

    if not (math.isfinite(args.rate) and args.rate > 0.0):
        raise ParameterError('--rate', f'expected a factor > 0, got {args.rate}')
    if args.clock is not None and not (math.isfinite(args.clock) and args.clock > 0.0):
        raise ParameterError('--clock', f'expected a frequency > 0 Hz, got {args.clock}')
    targets_of = published_names(args.namespace, args.remap)
    with bags.BagReader(args.bag) as bag:
        info = bag.topics
    if not info or sum(c for _, c in info.values()) == 0:
        raise InputError(f'{args.bag}: the bag has no messages')
    topics = sorted(info) if args.topics is None else [names.bag_name(t)
                                                       for t in args.topics]
    for topic in topics:
        if topic not in info:
            raise InputError(f'{args.bag}: no {topic} topic (topics: '
                             f'{", ".join(sorted(info))})')
    targets = {t: targets_of(t) for t in topics}
    if len(set(targets.values())) != len(targets):
        raise InputError(f'two bag topics would be published on one name: {targets}')
    classes = {t: _message_class(info[t][0]) for t in topics}
    return _play(args, topics, classes, targets)


def published_names(namespace: str, remaps):
    """
    Return ``name(bag_topic) -> published name`` for ``--namespace`` and ``--remap``.

    See the module text: remap rules first (FROM taken from the root, TO resolved in the
    namespace), else the bag name re-rooted under the namespace.
    """
    ns = names.namespace(namespace)
    rules = names.parse_remaps(remaps)

    def name(topic: str) -> str:
        topic = names.bag_name(topic)
        for rule in rules:
            if names.resolve(rule.source, '/') == topic:
                return names.resolve(rule.target, ns)
        return names.resolve(topic[1:], ns)
    return name


def _wait_subscribers(pubs, targets, timeout: float) -> None:
    """Wait for the road topics' subscribers (the error), then briefly for the others."""
    import sys
    import time
    road = [t for t in pubs if targets[t].rsplit('/', 1)[-1] == 'road_height'] or list(pubs)
    deadline = time.monotonic() + timeout
    while any(pubs[t].get_subscription_count() == 0 for t in road):
        if time.monotonic() > deadline:
            missing = [targets[t] for t in road if pubs[t].get_subscription_count() == 0]
            raise InputError(f'no subscriber on {", ".join(missing)} after {timeout:g} s')
        time.sleep(0.05)
    settle = min(time.monotonic() + SETTLE_S, max(deadline, time.monotonic()))
    while any(p.get_subscription_count() == 0 for p in pubs.values()):
        if time.monotonic() > settle:
            unread = [targets[t] for t, p in pubs.items() if p.get_subscription_count() == 0]
            print(f'tirecav play: no subscriber on {", ".join(unread)}: played unread',
                  file=sys.stderr)
            return
        time.sleep(0.05)


def _play(args, topics, classes, targets) -> int:
    import rclpy
    from rclpy.duration import Duration
    from rclpy.executors import ExternalShutdownException
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.serialization import deserialize_message
    from rosgraph_msgs.msg import Clock

    qos = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                     depth=QOS_DEPTH, durability=DurabilityPolicy.VOLATILE)
    context = rclpy.Context()
    rclpy.init(context=context)
    node = None
    try:
        node = rclpy.create_node('tirecav_player', context=context)
        pubs = {t: node.create_publisher(classes[t], targets[t], qos) for t in topics}
        clock_pub = node.create_publisher(Clock, '/clock', qos) if args.clock else None
        if args.wait_subscribers > 0.0:
            _wait_subscribers(pubs, targets, args.wait_subscribers)
        published = 0
        while True:
            published += _play_once(args, topics, classes, pubs, clock_pub,
                                    deserialize_message, Clock)
            if not args.loop or not context.ok():
                break
        for p in list(pubs.values()) + ([clock_pub] if clock_pub else []):
            p.wait_for_all_acked(Duration(seconds=args.ack_timeout))
        print(f'{args.bag}: published {published} messages on '
              + ', '.join(t if targets[t] == t else f'{t} as {targets[t]}' for t in topics))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown(context=context)
    return 0


def _play_once(args, topics, classes, pubs, clock_pub, deserialize, clock_cls) -> int:
    import time

    from builtin_interfaces.msg import Time

    def clock(ns: int) -> None:
        sec, nsec = divmod(ns, 1_000_000_000)
        clock_pub.publish(clock_cls(clock=Time(sec=sec, nanosec=nsec)))

    wall0 = None
    bag0 = 0
    last_clock = -1.0
    period = 1.0 / args.clock if args.clock else 0.0
    count = 0
    log = 0
    for topic, log, data in _stream(args.bag, topics):
        now = time.monotonic()
        if wall0 is None:
            wall0, bag0 = now, log
        target = wall0 + (log - bag0) * 1e-9 / args.rate
        if target > now:
            time.sleep(target - now)
            now = time.monotonic()
        if clock_pub is not None and (last_clock < 0.0 or now - last_clock >= period):
            clock(log)
            last_clock = now
        pubs[topic].publish(deserialize(data, classes[topic]))
        count += 1
    if clock_pub is not None and count:
        clock(log)
    return count
