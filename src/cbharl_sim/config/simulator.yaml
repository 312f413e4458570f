# Parameters of the simulator node: --ros-args --params-file <this file>.
simulator:
  ros__parameters:
    mode: lockstep
    rate_hz: 20.0
