"""The ROS plumbing every node uses: start-up and spinning, parameters, the container, file writers, the graph's names."""
