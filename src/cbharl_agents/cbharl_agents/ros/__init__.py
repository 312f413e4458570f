"""ROS 2 side of cbharl_agents. Everything outside this subpackage is pure Python and never imports rclpy."""
