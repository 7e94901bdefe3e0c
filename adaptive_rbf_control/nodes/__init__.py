"""The ROS 2 nodes of adaptive_rbf_control."""
