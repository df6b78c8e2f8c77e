<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tirecav_ros</name>
  <version>0.1.0</version>
  <description>
    Coupled tire structure / air-cavity model that turns road excitation into spindle
    forces and moments in real time, with switchable cavity-resonance controls
    (rim-mounted secondary cavities with screens, acoustic damping screens).
  </description>
  <maintainer email="tirecav@example.com">tirecav maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-mcap-pip</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <!-- pyuff (UFF dataset 58 export of tirecav frf) and pyfar (IEC 61260-1 bands of
       tirecav_ros.analysis) have no rosdep key: they are installed from PyPI through
       setup.py (install_requires, the uff extra) or requirements.lock. -->

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-mcap-ros2-support-pip</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
