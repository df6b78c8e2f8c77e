"""tirecav_ros: ROS 2 node and tools around the tirecav_core model."""
