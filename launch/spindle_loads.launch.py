"""
Four spindle-loads nodes, one per wheel (namespaces fl, fr, rl, rr), for system ROS 2.

Usage::

    ros2 launch tirecav_ros spindle_loads.launch.py [params_file:=FILE]
        [variants_before_subscribing:=false]

Every wheel reads the same parameters file (default: the installed
``share/tirecav_ros/config/tire_195_65R15.yaml``), each its own parameters: the sections
that match the node's fully qualified name (``/fl/spindle_loads`` ...) with rcl's rules,
in file order (:func:`tirecav_ros.wheels.node_parameters`), so ``/fl/spindle_loads`` and
``/rr/spindle_loads`` sections give those wheels their own values and ``/**/spindle_loads``
gives every wheel the same. Each wheel then gets its ``frame_id`` (``<wheel>_wheel_hub``),
``wheel_joint`` (``<wheel>_wheel_joint``) and side (fr and rr: ``output.wheel_side:
right``, so every wheel publishes in the same vehicle-aligned frame); its topics are
``/<wheel>/road_height``, ``/<wheel>/spindle_wrench`` and so on, and ``joint_states`` is
remapped to the robot-wide ``/joint_states``. The four nodes build every control variant
before they subscribe (``variants_before_subscribing``, :func:`tirecav_ros.wheels.
launch_parameters`; about 40 s on an empty store on two cores, seconds on a filled one).
``tirecav replay --wheels fl,fr,rl,rr`` runs the same set-up offline.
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
JOINT_STATES = '/joint_states'


def default_params_file() -> str:
    """Return the installed default parameters file."""
    return os.path.join(get_package_share_directory(PACKAGE), 'config', PARAMS_FILE)


def _wheel_nodes(context, *args, **kwargs) -> list:
    """Create one node per wheel from the parameters file chosen at launch time."""
    from tirecav_ros import wheels
    path = LaunchConfiguration('params_file').perform(context)
    first = LaunchConfiguration('variants_before_subscribing').perform(context)
    nodes = []
    for wheel in WHEELS:
        params = wheels.launch_parameters(path, wheel,
                                          first.strip().lower() in ('true', '1', 'yes'))
        nodes.append(Node(package=PACKAGE, executable=EXECUTABLE, name=NODE_NAME,
                          namespace=wheel, parameters=[params], output='screen',
                          remappings=[('joint_states', JOINT_STATES)],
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
        DeclareLaunchArgument('variants_before_subscribing', default_value='true',
                              description='build every control variant before subscribing '
                              '(false: subscribe at once, build in the background)'),
        OpaqueFunction(function=_wheel_nodes),
    ])
