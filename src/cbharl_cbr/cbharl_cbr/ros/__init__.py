"""ROS 2 side of cbharl_cbr. Everything outside this subpackage is pure Python and never imports rclpy."""
