"""ROS 2 side of cbharl_sim: nodes and graph names. Everything outside this subpackage is pure Python and never imports rclpy."""
