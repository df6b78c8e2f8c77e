"""
Four spindle-loads nodes, one per wheel (namespaces fl, fr, rl, rr), for system ROS 2.

Usage::

    ros2 launch tirecav_ros spindle_loads.launch.py [params_file:=FILE]

Every wheel reads the same parameters file (default: the installed
``share/tirecav_ros/config/tire_195_65R15.yaml``). Its ``spindle_loads`` section is read
here and handed to each node as a parameter dictionary, so that a user's file keyed
``spindle_loads:`` (which matches only ``/spindle_loads``, not ``/fl/spindle_loads``)
works as well as the default ``/**/spindle_loads:``. Each wheel gets its own ``frame_id``
(``<wheel>_wheel_hub``) and ``wheel_joint`` (``<wheel>_wheel_joint``); its topics are
``/<wheel>/road_height``, ``/<wheel>/spindle_wrench`` and so on. fr and rr run with
``output.wheel_side: right``: their tire is the mirror image of the left-hand one
(docs/architecture.md), so every wheel publishes in the same vehicle-aligned frame.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

PACKAGE = 'tirecav_ros'
EXECUTABLE = 'spindle_loads_node'
NODE_NAME = 'spindle_loads'
PARAMS_FILE = 'tire_195_65R15.yaml'
WHEELS = ('fl', 'fr', 'rl', 'rr')


def default_params_file() -> str:
    """Return the installed default parameters file."""
    return os.path.join(get_package_share_directory(PACKAGE), 'config', PARAMS_FILE)


def _wheel_nodes(context, *args, **kwargs) -> list:
    """Create one node per wheel from the parameters file chosen at launch time."""
    from tirecav_core.parameters import load_parameters_file
    path = LaunchConfiguration('params_file').perform(context)
    shared = load_parameters_file(path, NODE_NAME)
    nodes = []
    for wheel in WHEELS:
        params = dict(shared)
        params['frame_id'] = f'{wheel}_wheel_hub'
        params['wheel_joint'] = f'{wheel}_wheel_joint'
        params['output.wheel_side'] = 'right' if wheel.endswith('r') else 'left'
        nodes.append(Node(package=PACKAGE, executable=EXECUTABLE, name=NODE_NAME,
                          namespace=wheel, parameters=[params], output='screen',
                          emulate_tty=True,
                          # one BLAS thread per node: four nodes share the cores
                          additional_env={'OMP_NUM_THREADS': '1',
                                          'OPENBLAS_NUM_THREADS': '1'}))
    return nodes


def generate_launch_description() -> LaunchDescription:
    """Return the launch description: the params_file argument and four wheels."""
    return LaunchDescription([
        DeclareLaunchArgument('params_file', default_value=default_params_file(),
                              description='ROS 2 parameters file shared by the wheels'),
        OpaqueFunction(function=_wheel_nodes),
    ])
