"""cbharl-launch: the package that starts the cbharl graph (the ROS convention for a system's bringup)."""
