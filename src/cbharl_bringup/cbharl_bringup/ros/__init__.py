"""ROS 2 side of cbharl_bringup: the graph monitor (an rclpy node) and the launcher that composes the parts. Everything outside this subpackage is pure Python and never imports rclpy."""
