# Robot node parameters for `--params-file` (ros2 run taskupdate_ros robot_node --ros-args
#   --params-file config/robot_params.yaml -p robot_id:=robot1 -p scenario:=<path>), or the launch file's
# params_file:=.  `/**` applies to every node; a node name (taskupdate_robot1) selects one robot.
# Doubles must be written with a decimal point (rclpy refuses 1 for a double).  -1.0: the default
# derived from step_period (docs/RELIABILITY.md, "Parameters").  `ros2 param describe` shows each one.
/**:
  ros__parameters:
    step_period: 0.2            # live: heartbeat and execution step, seconds
    mode: token                 # live: token | token+optimal
    liveness_timeout: -1.0      # live: max(3 s, 10 steps)
    token_retry: -1.0           # live: max(1 s, 5 steps)
    stall_timeout: -1.0         # live: liveness_timeout + 2 token_retry
    startup_grace: -1.0         # live: min(2 s, liveness_timeout)
    forget_after: -1.0          # live: max(30 s, 10 liveness_timeout)
    event_rate: 20.0            # live: invalid_message / error events per second
    wait_at_step: -1            # read-only: hold after N steps until a task arrives (-1: never)
    executor: sim               # read-only: sim | topic | nav2 (docs/EXECUTION.md)
    step_timeout_factor: 30.0   # read-only: a step's time bound = model cost x this, seconds (>= 2 s)
    return_factor: 2.0          # read-only: hand sub-tasks back when a re-plan costs more than this x the rest
