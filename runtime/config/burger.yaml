# tb3nav run parameters for a TurtleBot3 burger on ROS 2 Jazzy.
#   tb3nav run --model models/stage1.onnx --ros-args --params-file burger.yaml
# Radius, velocity limits and lidar offset come from the robot model (ROBOT_MODELS in
# tb3nav/core/contract.py); 0.0 for max_*/goal_tolerance_m means "the model's / contract's".
# Flags given to tb3nav run override these values. See docs/runtime.md.
/**/tb3nav:
  ros__parameters:
    robot_model: burger
    allow_robot_model_mismatch: false  # true: run a model trained for another robot model (warned)
    odom_frame: odom
    goal: ""                    # "X,Y" in the odom frame; empty: wait for goal_pose
    goal_tolerance_m: 0.0
    cmd_vel_stamped: true       # Jazzy bringup: TwistStamped; set false for Twist (Humble)
    cmd_vel_frame_id: base_footprint
    watchdog_rate_hz: 20.0      # with stale_timeout_s: a command is held at most 0.35 s on old data (< horizon_s)
    status_rate_hz: 1.0
    executor: events            # rclpy executor: events (C++ EventsExecutor where available) | single (Python)
    safety_enabled: true
    stale_timeout_s: 0.3        # zero command when no new scan or odom arrived for this long (receive time)
    stale_timeout_max_s: 1.0    # the scan timeout follows the lidar's measured period (1.5 periods) up to this
    collision_arc: true
    stop_distance_m: 0.0        # swept clearance (body to a return along the commanded arc) that stops forward motion; 0 = predicted contact
    release_distance_m: 0.01    # swept clearance needed to drive forward again
    horizon_s: 0.4              # how far ahead (s) the commanded motion is swept
    max_linear_m_s: 0.0
    max_angular_rad_s: 0.0
    clock_reset_s: 1.0          # stamps jumping back more than this = clock reset (accepted)
    lidar_check: true           # obstacle memory + lidar rules: lidar_unproven (ends: the first valid return), lidar_failed (ends: a scan that agrees with what is around), lidar_paused (ends: ambiguous_pause_s)
    scan_encoding: lds          # lds: 0.0/NaN = no return (LDS-01/02 drivers) | rep117: +inf none in range, -inf too close, NaN invalid
    escape_turn: true           # stopped by the guard and not turning: turn toward the open side
    escape_angular_rad_s: 0.0   # escape turn rate; 0 = the model's slowest turn (0.75 rad/s)
    shield: true                # blocked: drive the nearest clear action of the model's table instead of stopping
    map_yaml: ""                # Nav2 map YAML: plan goals on it and publish `plan`; empty: follow Nav2's `plan`
    plan_margin_m: 0.05         # global planner inflation beyond the robot radius
    lookahead_m: 0.8            # path following: the policy's goal is this far ahead on the path
    path_max_age_s: 5.0         # refuse a `plan` older than this (vs the odometry stamp)
    sparse_valid_fraction: 0.1  # fewer valid rays than this: sparse scan (open space or a blind lidar? see docs/runtime.md)
    open_space_max_linear_m_s: 0.1  # speed cap on sparse scans the obstacle memory cannot verify (open space)
    memory_window_m: 4.0        # remembered returns are kept within this of the robot (cleared by raytracing only)
    memory_resolution_m: 0.05   # one remembered return per cell of this size
    expect_range_m: 3.0         # a remembered return closer than this to the lidar must be seen
    lidar_fail_fraction: 0.6    # lidar_failed: this share of the rays that showed a return in the previous scan read none ...
    lidar_fail_min_rays: 8      # ... at least this many of them ...
    lidar_fail_min_span_deg: 30.0  # ... over at least this angle, and the valid rays fell to (1 - fraction) of the usual
    zero_clear_scans: 3         # a 0.0 clears a remembered return after this many healthy scans in a row ...
    protect_range_m: 0.5        # ... beyond this range; within it (a dark post up close reads 0.0 too) ...
    protect_scans: 25           # ... after this many (5 s at 5 Hz: a person who stood close and left never blocks for good)
    ambiguous_pause_s: 2.0      # lidar_paused: nothing in range and what was seen has gone: pause at most this, then open space
    allow_unproven: false       # true: drive (capped in open space) on a lidar that never showed a return (empty halls)
    ray_time_order: reversed    # each ray is placed at its own time's pose: reversed (LDS-01 driver) | forward
    frozen_scan_repeats: 3      # scan_frozen: bit-identical to this many scans while the robot moves (ends: a scan that differs, or a new goal)
    odom_frozen_s: 1.0          # commanded motion this long with no odometry pose change: odom_frozen
    progress_required_m: 0.5    # progress checker (Nav2's): move this far from the checkpoint pose ...
    progress_time_s: 20.0       # ... within this much driving, else stuck: the goal is dropped (ends: a new goal; 0 = off)
    max_stamp_skew_s: 0.5       # stamps further from the node clock are rejected (once the clocks agree); 0 = off
